"""A run directory (``cotrack sim --out DIR``): what is in it, and every way writing it fails.

Contents: ``scenario.yaml`` (the resolved scenario, written before the mission starts, so
that the run can be scored from its directory alone), ``run.json`` (the command line and the
simulation levels, also written first), ``log.jsonl`` (every bus message,
``vehicle/log.py``), ``metrics.json`` and the figures.

Failures are :class:`OutputError`: one line naming the path and what the file system said,
and an exit status. The rule, the same for every command: **2** when the output cannot be
set up before any work is done (an ``--out`` under a file, on a read-only file system, not
writable, or no room for ``scenario.yaml``); **1** when the work started and writing failed
on the way (the disk filled during the run, or while writing the metrics or the figures).

:func:`recompute_metrics` scores a run, torn or complete, from ``scenario.yaml`` and the
log: a run cut short (a kill -9, a full disk) is scored over what it logged, with
``complete: false`` and ``log_end_s``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import yaml

from sim_backend.metrics import compute_metrics
from sim_backend.nav_metrics import navigation_summary
from sim_backend.scenario import Scenario
from vehicle.config.schema import load_file, to_plain
from vehicle.log import LogReport, LogWriter

LOG_NAME = "log.jsonl"
METRICS_NAME = "metrics.json"
SCENARIO_NAME = "scenario.yaml"
RUN_NAME = "run.json"
EXIT_SETUP = 2
EXIT_RUNTIME = 1
_TAIL_BYTES = 1 << 16


class OutputError(Exception):
    """``path: what: reason``; ``exit_status`` 2 (could not set up) or 1 (failed on the way)."""

    def __init__(self, path: Path | str, what: str, reason: str, exit_status: int) -> None:
        self.path, self.what, self.reason, self.exit_status = str(path), what, reason, exit_status
        super().__init__(f"{path}: {what}: {reason}")


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def prepare(out: Path) -> Path:
    """Create the run directory ``out`` (and its parents); :class:`OutputError` (status 2)
    for a path that is a file or under one, or that cannot be created or written."""
    blocker = next((p for p in (out, *out.parents) if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        where = "is a file" if blocker == out else f"is under {blocker}, which is a file"
        raise OutputError(out, "cannot be the run directory", where, EXIT_SETUP)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(out, "cannot create the run directory", _reason(exc), EXIT_SETUP) from None
    if not os.access(out, os.W_OK | os.X_OK):
        reason = "read-only file system" if _read_only(out) else "permission denied"
        raise OutputError(out, "cannot write into the run directory", reason, EXIT_SETUP)
    return out


def _read_only(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def open_log(out: Path) -> LogWriter:
    """A fresh ``out/log.jsonl`` (an old one is replaced); :class:`OutputError` (status 2)."""
    path = out / LOG_NAME
    try:
        path.unlink(missing_ok=True)
        return LogWriter(path)
    except OSError as exc:
        raise OutputError(path, "cannot open the log", _reason(exc), EXIT_SETUP) from None


def write_text(path: Path, text: str, exit_status: int) -> None:
    """Write ``path`` whole or not at all (a new file renamed over the old one)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise OutputError(path, "cannot write", _reason(exc), exit_status) from None


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def write_scenario(out: Path, scenario: Scenario, command: str) -> Path:
    """``out/scenario.yaml``: the resolved scenario (seed, duration and team size as run)."""
    head = f"# the resolved scenario of this run ({command});\n# cotrack metrics DIR scores the run from it\n"
    path = out / SCENARIO_NAME
    # libyaml's emitter where pyyaml has it: the same text (tested), a fifth of the CPU
    text = yaml.dump(to_plain(scenario), Dumper=_DUMPER, sort_keys=False, width=100)
    write_text(path, head + text, EXIT_SETUP)
    return path


def write_run_info(out: Path, argv: list[str], comms: str, fidelity: str, nav: str = "topic",
                   autopilot: str = "topic", telemetry: str = "") -> Path:
    """``out/run.json``: how the run was started (what ``scenario.yaml`` cannot say); ``telemetry``
    the ground-station URI of ``--telemetry`` ("" none)."""
    path = out / RUN_NAME
    info = {"command": ["cotrack", "sim", *argv], "comms": comms, "fidelity": fidelity, "nav": nav,
            "autopilot": autopilot, "telemetry": telemetry}
    write_text(path, json.dumps(info, indent=2) + "\n", EXIT_SETUP)
    return path


def _read_json(path: Path) -> dict[str, Any]:
    try:
        loaded = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return loaded if isinstance(loaded, dict) else {}


def finite(obj: Any) -> Any:
    """metrics.json stays strict JSON: a NaN becomes null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite(v) for v in obj]
    return obj


def write_metrics(out: Path, metrics: dict[str, Any]) -> Path:
    path = out / METRICS_NAME
    write_text(path, json.dumps(finite(metrics), indent=2) + "\n", EXIT_RUNTIME)
    return path


def describe(m: dict[str, Any]) -> list[str]:
    """The metrics a person reads first, as the lines ``cotrack sim`` and ``metrics`` print."""
    sep = m["separation_rad"]
    return [
        f"  separation {math.degrees(sep):.1f} deg, broadside error "
        + ", ".join(f"v{k} {math.degrees(v):.1f} deg" for k, v in m["broadside_error_rad"].items()),
        "  source error " + ", ".join(f"v{k} {v:.1f} m" for k, v in m["source_error_m"].items())
        + f", closest approach {m['min_standoff_m']:.1f} m (standoff {m['standoff_m']:g} m)",
        f"  packets {m['packets_received']} received of {m['packets_sent']} sent, "
        f"{m['packet_bytes']} bytes each; fusion events "
        + ", ".join(f"v{k} {v}" for k, v in m["fusion_events"].items()),
    ]


def load_run_scenario(run_dir: Path) -> Scenario:
    """The scenario a run directory records (``ConfigError`` if missing or broken)."""
    return load_file(Scenario, run_dir / SCENARIO_NAME)


def log_end_s(log_path: Path) -> float | None:
    """The time of the last complete record, read from the end of the log (no full pass)."""
    with open(log_path, "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        fh.seek(max(0, size - _TAIL_BYTES))
        lines = fh.read().split(b"\n")
    for raw in reversed(lines[1:-1] if size > _TAIL_BYTES else lines[:-1]):
        try:
            row = json.loads(raw)
        except ValueError:
            continue
        if isinstance(row, list) and len(row) >= 3 and isinstance(row[0], (int, float)) \
                and not isinstance(row[0], bool) and math.isfinite(row[0]):
            return float(row[0])
    return None


def recompute_metrics(run_dir: Path, report: LogReport | None = None) -> dict[str, Any]:
    """The metrics of a run from its directory alone (``scenario.yaml`` + ``log.jsonl``).

    A complete run is scored as ``cotrack sim`` scores it. A torn one (its log ends before the
    scenario's duration) is scored over what it logged: the last-20 % and last-50 % windows are
    taken of the logged time, and ``complete`` is false. Wall-clock figures are null (the
    wall time of the original run is not in the log); ``comms``, ``fidelity`` and ``nav`` come from
    ``run.json`` (or an earlier ``metrics.json``)."""
    sc = load_run_scenario(run_dir)
    report = report if report is not None else LogReport(str(run_dir / LOG_NAME))
    log_path = run_dir / LOG_NAME
    end = log_end_s(log_path)
    complete = end is not None and end >= sc.duration_s - 1.0
    window = sc.duration_s if complete or end is None else max(end, 1e-9)
    m = compute_metrics(log_path, window, sc.vehicle.control.standoff_m, report)
    info = _read_json(run_dir / RUN_NAME) or _read_json(run_dir / METRICS_NAME)
    return {"scenario": sc.name, "seed": sc.seed, "comms": info.get("comms"), "fidelity": info.get("fidelity"),
            "nav": info.get("nav", "topic"), "autopilot": info.get("autopilot", "topic"),
            "duration_s": sc.duration_s, "wall_s": None, "realtime_factor": None,
            "complete": complete, "log_end_s": end, "recomputed_from_log": True,
            "log_skipped_lines": dict(sorted(report.skipped.items())), **m,
            "navigation": navigation_summary(log_path, (sc.current_north_mps, sc.current_east_mps))}
