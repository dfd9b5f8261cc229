"""``cotrack replay RUN_DIR [--out DIR] [--until S]``: a ``cotrack run`` directory fed back through
the real drivers on a simulated clock (``sim_backend/replay.py``); prints whether the vehicle's
decisions (commands, mission phases, failsafes, bearings, estimates, packets, ranges) come out
the same. Exit status 0 if they do, 1 if not, 2 for a run directory that cannot be replayed."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sim_backend.replay import DECISIONS, compare, replay
from vehicle.commands import config_error_exit, parser
from vehicle.config.schema import ConfigError


def _main(argv: list[str]) -> int:
    p = parser("replay", "Feed a run's raw device log back through the real drivers; compare the decisions.")
    p.add_argument("run_dir", type=Path, help="a cotrack run directory (run.json, config.yaml, raw/, log.jsonl)")
    p.add_argument("--out", type=Path, help="where the replay's log goes (default RUN_DIR/replay)")
    p.add_argument("--until", type=float, help="stop at this mission time, s (default: where the run stopped)")
    a = p.parse_args(argv)
    for need in ("run.json", "config.yaml", "log.jsonl", "raw"):
        if not (a.run_dir / need).exists():
            print(f"cotrack: error: {a.run_dir}: no {need}: not a cotrack run directory", file=sys.stderr)
            return 2
    out = a.out or a.run_dir / "replay"
    try:
        res = replay(a.run_dir, out, a.until)
    except ConfigError as exc:
        return config_error_exit(exc)
    except (OSError, ValueError, KeyError) as exc:
        print(f"cotrack: error: {a.run_dir}: cannot replay: {exc}", file=sys.stderr)
        return 2
    diffs = compare(a.run_dir / "log.jsonl", res.log_path, res.end_s)
    summary = {"frames": res.frames, "end_t_s": res.end_s, "same_decisions": not diffs, "differences": diffs[:20]}
    (out / "replay.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"replayed {a.run_dir} to t = {res.end_s:.2f} s in {res.frames} frames: "
          + ("the same decisions (" + ", ".join(DECISIONS) + ")" if not diffs else f"{len(diffs)} differences"))
    for d in diffs[:20]:
        print("  " + d)
    return 0 if not diffs else 1
