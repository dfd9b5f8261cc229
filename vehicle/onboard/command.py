"""``cotrack run --config FILE``: the vehicle process on Linux (flight or bench profile)."""

from __future__ import annotations

import sys
from pathlib import Path

from vehicle.commands import Command, config_error_exit, parser
from vehicle.config.errors import ConfigError


def _main(argv: list[str]) -> int:
    p = parser("run", "Run one vehicle on its real devices (or a bench's): the flight profile.")
    p.add_argument("--config", required=True, type=Path, help="the vehicle config (cotrack config --example)")
    p.add_argument("--run-dir", default="", help="this run's directory (default: service.run_dir, else "
                                                 "STATE_DIR/runs/<UTC>-v<ID>)")
    p.add_argument("--state-dir", default="", help="where the state and the runs live (default: service.state_dir)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many mission seconds, as on SIGTERM (0: run until stopped)")
    a = p.parse_args(argv)
    if not a.duration >= 0.0:
        return config_error_exit(ConfigError("--duration", "duration", "a number of seconds >= 0", a.duration))
    from vehicle.config.schema import load_file  # yaml, numpy: not for 'cotrack --help'
    from vehicle.config.vehicle_config import VehicleConfig

    try:
        cfg = load_file(VehicleConfig, a.config)
        from vehicle.onboard.service import Service

        svc = Service(cfg, a.config, a.run_dir, a.state_dir, a.duration)
    except ConfigError as exc:
        return config_error_exit(exc)
    except OSError as exc:
        print(f"cotrack: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return svc.run()


COMMAND = Command("run", "run one vehicle on its devices (flight or bench profile)", _main)
