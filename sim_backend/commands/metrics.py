"""``cotrack metrics RUN_DIR``: recompute ``metrics.json`` of a run from its directory alone.

A run killed mid-mission (kill -9, a power cut, a full disk) has a log that ends early and
no ``metrics.json``; this scores what it logged (``complete: false``, ``log_end_s``) from
``scenario.yaml`` (written at the start of ``cotrack sim``) and ``log.jsonl``, and says how
the log ends and which lines it skipped. Exit 2 when the directory cannot be scored (no log,
no or a broken ``scenario.yaml``, not writable), 1 when writing ``metrics.json`` fails.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from vehicle.commands import Command, config_error_exit, parser

# what the command needs is imported when it runs (``cotrack --help`` lists it without numpy)


def check_run_dir(path: Path, writable: bool = True) -> str | None:
    """Why ``path`` cannot be read (or written) as a run directory, or ``None``."""
    from sim_backend import run_dir

    if not path.is_dir():
        return f"{path}: not a run directory"
    if not (path / run_dir.LOG_NAME).is_file():
        return f"{path}: no {run_dir.LOG_NAME} in this directory"
    if writable and not os.access(path, os.W_OK | os.X_OK):
        return f"{path}: cannot write into this run directory"
    return None


def score(path: Path, quiet: bool = False) -> int:
    """Recompute and write ``path/metrics.json``; print what the log held. An exit status."""
    from sim_backend import run_dir
    from sim_backend.run_dir import OutputError
    from vehicle.config.errors import ConfigError
    from vehicle.log import LogReport

    report = LogReport(str(path / run_dir.LOG_NAME))
    try:
        m = run_dir.recompute_metrics(path, report)
    except ConfigError as exc:
        return config_error_exit(exc)
    except OSError as exc:
        print(f"cotrack: error: {path / run_dir.LOG_NAME}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    if not quiet:
        print(report.summary())
    if report.records == 0:
        print(f"cotrack: error: {report.path}: no complete record to score", file=sys.stderr)
        return 2
    try:
        written = run_dir.write_metrics(path, m)
    except OutputError as exc:
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return exc.exit_status
    if not quiet:
        end = f"torn: the log ends at t = {m['log_end_s']} s of {m['duration_s']:g} s"
        state = "complete" if m["complete"] else end
        print(f"{m['scenario']} seed {m['seed']} ({state})")
        for line in run_dir.describe(m):
            print(line)
    print(f"  wrote {written}")
    return 0


def _main(argv: list[str]) -> int:
    p = parser("metrics", "Recompute metrics.json of a run (complete or torn) from its scenario.yaml and log.")
    p.add_argument("run_dir", type=Path)
    a = p.parse_args(argv)
    problem = check_run_dir(a.run_dir)
    if problem:
        print(f"cotrack: error: {problem}", file=sys.stderr)
        return 2
    return score(a.run_dir)


COMMAND = Command("metrics", "recompute metrics.json of a run (torn or complete) from its log", _main)
