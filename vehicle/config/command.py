"""``cotrack config``: print a complete, commented vehicle config, or check one.

``config check FILE`` runs the checks a vehicle runs at start-up: the file (any broken or
hostile YAML is a one-line error, ``vehicle/config/yaml_file.py``), every value against the
schema, an explicit ``id``, and the team key file (present, a regular file, not readable by
other users, 64 hex digits: ``vehicle/comms/keyfile.py``) unless ``comms.authenticate`` is
false. Any problem: one line naming the file and the key, exit status 2.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from vehicle.commands import Command, check_file, parser
from vehicle.config.errors import ConfigError, Described

if TYPE_CHECKING:  # the config's modules are imported when the command runs (cotrack --help stays light)
    from vehicle.config.vehicle_config import VehicleConfig

TITLE = """cotrack vehicle config: everything one AUV's flight software needs.
Units are in the key names and the comments; a number may also be given with an
explicit unit, e.g. "30 deg" or "2 kn". Check a file with: cotrack config check FILE

A vehicle's file must set its own 'id' (no two vehicles may share one).

Team key: every packet carries an HMAC tag made with the team key, and a vehicle
refuses to start without one. Make a key once with 'cotrack keygen team.key' (64 hex
digits, mode 0600), copy the same file to every vehicle of the team, and set
comms.key_file to its path. To run without packet authentication (a bench test),
say so explicitly with comms.authenticate: false.
"""


def load_checked(path: str) -> VehicleConfig:
    """The vehicle config of ``path`` with its team key file checked (``ConfigError``)."""
    from vehicle.comms.keyfile import load_key
    from vehicle.config.vehicle_config import load_vehicle_config

    cfg = load_vehicle_config(path)
    if cfg.comms.authenticate:
        if not cfg.comms.key_file:
            raise ConfigError(path, "comms.key_file", "a team key file (make one with 'cotrack keygen FILE'), "
                              "or comms.authenticate: false to run without packet authentication",
                              Described("no key_file"))
        load_key(cfg.comms.key_file)
    return cfg


def _describe(cfg: VehicleConfig) -> str:
    auth = f"team key {cfg.comms.key_file}" if cfg.comms.authenticate else "packets NOT authenticated"
    return f"vehicle {cfg.id} of team {cfg.team}, {auth}"


def _main(argv: list[str]) -> int:
    p = parser("config", "Print an example vehicle config (--example) or validate one (check FILE).")
    p.add_argument("--example", action="store_true", help="print a complete, commented config")
    p.add_argument("action", nargs="?", choices=["check"], help="check: validate FILE")
    p.add_argument("file", nargs="?", help="the config file to check")
    a = p.parse_args(argv)
    if a.example:
        from vehicle.config.schema import example_yaml
        from vehicle.config.vehicle_config import VehicleConfig

        sys.stdout.write(example_yaml(VehicleConfig, TITLE))
        return 0
    if a.action == "check" and a.file:
        return check_file(a.file, load_checked, _describe)
    p.print_usage(sys.stderr)
    return 2


COMMAND = Command("config", "print an example vehicle config, or check one", _main)
