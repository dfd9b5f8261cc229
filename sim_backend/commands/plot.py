"""``cotrack plot RUN_DIR``: (re)draw the figures of a run from its log.

It says what the log held: the records, where the log ends (its last complete record) and
every line it skipped, by reason with the first line numbers; a log with garbage in it is
drawn from what is readable, with a warning. A run without ``metrics.json`` (killed before
the end) gets one, as ``cotrack metrics`` makes it. Exit 2 for a directory without a log, a
log without a single record or a directory that cannot be written; 1 when writing fails.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sim_backend.commands.metrics import check_run_dir, score
from vehicle.commands import Command, parser


def _main(argv: list[str]) -> int:
    p = parser("plot", "Draw tracks.png, speeds.png and estimates.png from a run directory's log.")
    p.add_argument("run_dir", type=Path)
    a = p.parse_args(argv)
    problem = check_run_dir(a.run_dir)
    if problem:
        print(f"cotrack: error: {problem}", file=sys.stderr)
        return 2
    from sim_backend import run_dir
    from sim_backend.plots import draw_run
    from vehicle.log import LogReport

    report = LogReport(str(a.run_dir / run_dir.LOG_NAME))
    try:
        figures = draw_run(a.run_dir, report)
    except RuntimeError as exc:  # matplotlib missing
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"cotrack: error: {a.run_dir}: cannot write the figures: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(report.summary())
    if report.records == 0:
        print(f"cotrack: error: {report.path}: no complete record; the figures are empty", file=sys.stderr)
        return 2
    if report.skipped_lines:
        print(f"cotrack: warning: {report.path}: {report.skipped_lines} lines skipped; the figures show "
              "the records that could be read", file=sys.stderr)
    for f in figures:
        print(f)
    if not (a.run_dir / run_dir.METRICS_NAME).exists():
        if not (a.run_dir / run_dir.SCENARIO_NAME).is_file():
            print(f"cotrack: warning: {a.run_dir}: no metrics.json, and no {run_dir.SCENARIO_NAME} to score "
                  "the run from", file=sys.stderr)
            return 0
        return score(a.run_dir, quiet=True)
    return 0


COMMAND = Command("plot", "(re)draw the figures of a run from its log", _main)
