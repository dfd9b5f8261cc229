"""``cotrack plot RUN_DIR``: (re)draw the figures of a run from its log."""

from __future__ import annotations

import sys
from pathlib import Path

from vehicle.commands import Command, parser


def _main(argv: list[str]) -> int:
    p = parser("plot", "Draw tracks.png, speeds.png and estimates.png from a run directory's log.")
    p.add_argument("run_dir", type=Path)
    a = p.parse_args(argv)
    if not (a.run_dir / "log.jsonl").is_file():
        print(f"cotrack: error: {a.run_dir}: no log.jsonl in this directory", file=sys.stderr)
        return 2
    from sim_backend.plots import draw_run

    try:
        for f in draw_run(a.run_dir):
            print(f)
    except RuntimeError as exc:
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return 1
    return 0


COMMAND = Command("plot", "(re)draw the figures of a run from its log", _main)
