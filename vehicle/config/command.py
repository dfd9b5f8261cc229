"""``cotrack config``: print a complete, commented vehicle config, or check one."""

from __future__ import annotations

import sys

from vehicle.commands import Command, check_file, parser
from vehicle.config.schema import example_yaml, load_file
from vehicle.config.vehicle_config import VehicleConfig

TITLE = """cotrack vehicle config: everything one AUV's flight software needs.
Units are in the key names and the comments; a number may also be given with an
explicit unit, e.g. "30 deg" or "2 kn". Check a file with: cotrack config check FILE
"""


def _main(argv: list[str]) -> int:
    p = parser("config", "Print an example vehicle config (--example) or validate one (check FILE).")
    p.add_argument("--example", action="store_true", help="print a complete, commented config")
    p.add_argument("action", nargs="?", choices=["check"], help="check: validate FILE")
    p.add_argument("file", nargs="?", help="the config file to check")
    a = p.parse_args(argv)
    if a.example:
        sys.stdout.write(example_yaml(VehicleConfig, TITLE))
        return 0
    if a.action == "check" and a.file:
        return check_file(a.file, lambda path: load_file(VehicleConfig, path),
                          lambda cfg: f"vehicle {cfg.id} of team {cfg.team}")
    p.print_usage(sys.stderr)
    return 2


COMMAND = Command("config", "print an example vehicle config, or check one", _main)
