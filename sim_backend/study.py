"""Monte Carlo studies: many missions (seeds x parameter grid x a scenario or a mission
family), run through a ``concurrent.futures`` executor, one CSV row per run.

A run is a :class:`Task` (plain data, picklable, so any executor can ship it); the worker
(:func:`run_task`) builds the scenario from it, runs the mission, reads the metrics from the
log and judges the core acceptance (``sim_backend.metrics.core_acceptance``). Every row
carries the seed and the ``cotrack sim`` command line that re-runs it.

A run whose worker raises gets a failed row with the exception; a run whose worker process
dies (a ``BrokenProcessPool`` for every run in flight) is re-run alone in a fresh process,
and if that process dies too, its row says ``worker died``. The study goes on either way.
"""

from __future__ import annotations

import itertools
import math
import shlex
import shutil
import tempfile
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hal.linux.clock import HostStopwatch

CSV_FIELDS = ("index", "seed", "params", "passed", "reasons", "details", "vehicles", "min_vehicle_distance_m",
              "min_standoff_m", "standoff_m", "geometry_efficiency", "separation_deg", "broadside_max_deg",
              "source_error_max_m", "rmse_m", "bound_m", "info_nn", "info_ne", "info_ee", "packets_sent",
              "packets_received", "safety_overrides", "rhc_not_converged", "switch_time_s", "formation_distance_m",
              "formation_orientation_deg", "velocity_angle_deg", "family", "wall_s", "rerun")


@dataclass(frozen=True)
class Task:
    index: int
    seed: int
    scenario: str  # a scenario name or file, or family:NAME
    overrides: tuple[tuple[str, Any], ...] = ()
    comms: str = "fast"
    fidelity: str = "bearing"
    keep_log_dir: str = ""  # where to keep the run's directory when it fails ("" = nowhere)


@dataclass
class Row:
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return bool(self.values.get("passed"))


def rerun_command(t: Task) -> str:
    # the study's runs read the navigation and drive the vehicles at topic level (run_scenario's
    # defaults); cotrack sim's defaults are wire and mavlink, another mission (seed 3018: 21.7 m
    # clearance on the command line against 4.8 m in the study)
    parts = ["cotrack", "sim", t.scenario, "--seed", str(t.seed), "--comms", t.comms, "--nav", "topic",
             "--autopilot", "topic"]
    if t.fidelity != "bearing":
        parts += ["--fidelity", t.fidelity]
    for k, v in t.overrides:
        parts += ["--set", f"{k}={_fmt_value(v)}"]
    return " ".join(shlex.quote(p) for p in parts)


def _fmt_value(v: Any) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def build_scenario(t: Task) -> Any:
    from sim_backend.family import family_mission, is_family
    from sim_backend.overrides import apply_all
    from sim_backend.scenario import load_scenario

    if is_family(t.scenario):
        sc = family_mission(t.scenario, t.seed)
    else:
        sc = replace(load_scenario(t.scenario), seed=t.seed)
    return apply_all(sc, list(t.overrides), "--vary")


def _degrees(x: float) -> float:
    return math.degrees(x) if x is not None and math.isfinite(x) else math.nan


def run_task(t: Task) -> dict[str, Any]:
    """Run one mission and return its CSV row (see ``CSV_FIELDS``)."""
    from sim_backend.bounds import trajectory_bound
    from sim_backend.family import describe, is_family
    from sim_backend.metrics import compute_metrics, core_acceptance
    from sim_backend.runner import run_scenario

    watch = HostStopwatch()
    sc = build_scenario(t)
    tmp = Path(tempfile.mkdtemp(prefix="cotrack-study-"))
    try:
        res = run_scenario(sc, tmp, comms=t.comms, fidelity=t.fidelity)
        assert res.log_path is not None
        m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
        fails = core_acceptance(m, sc.vehicle.control.vehicle_clearance_m)
        bound = trajectory_bound(res.log_path, sc)
        counters: dict[str, int] = {}
        for node in res.nodes.values():
            for k, v in node.pilot.counters.items():
                counters[k] = counters.get(k, 0) + v
        errs = [e for e in m["source_error_m"].values() if e is not None and math.isfinite(e)]
        row = {
            "seed": t.seed, "passed": not fails, "reasons": ";".join(sorted({k for k, _ in fails})),
            "details": "; ".join(msg for _, msg in fails), "vehicles": len(m["vehicles"]),
            "min_vehicle_distance_m": m["min_vehicle_distance_m"], "min_standoff_m": m["min_standoff_m"],
            "standoff_m": m["standoff_m"], "geometry_efficiency": m["geometry_efficiency"],
            "separation_deg": m["separation_deg"],
            "broadside_max_deg": _degrees(max(m["broadside_error_rad"].values(), default=math.nan)),
            "source_error_max_m": max(errs) if errs else math.nan, "rmse_m": bound["rmse_m"],
            "bound_m": bound["bound_m"], "info_nn": bound["info"][0], "info_ne": bound["info"][1],
            "info_ee": bound["info"][2], "packets_sent": m["packets_sent"], "packets_received": m["packets_received"],
            "safety_overrides": counters.get("safety_overrides", 0),
            "rhc_not_converged": counters.get("rhc_not_converged", 0),
            "switch_time_s": m["switch_time_s"], "formation_distance_m": m["formation_distance_m"],
            "formation_orientation_deg": _degrees(m["formation_orientation_rad"]),
            "velocity_angle_deg": _degrees(m["velocity_angle_rad"]),
            "family": ";".join(f"{k}={v}" for k, v in describe(sc).items()) if is_family(t.scenario) else "",
        }
        if fails and t.keep_log_dir:
            dest = Path(t.keep_log_dir) / f"run{t.index:04d}-s{t.seed}"
            shutil.rmtree(dest, ignore_errors=True)
            shutil.copytree(tmp, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    row["wall_s"] = watch.elapsed_s()
    return row


def failed_row(t: Task, why: str) -> dict[str, Any]:
    return {"seed": t.seed, "passed": False, "reasons": "crashed", "details": why}


def make_tasks(scenario: str, seeds: Iterable[int], grid: list[tuple[str, list[Any]]], comms: str = "fast",
               fidelity: str = "bearing", keep_log_dir: str = "") -> list[Task]:
    """Every seed at every point of the grid (the product of the ``--vary`` lists)."""
    keys = [k for k, _ in grid]
    points = list(itertools.product(*[vals for _, vals in grid])) if grid else [()]
    tasks: list[Task] = []
    for point in points:
        for seed in seeds:
            tasks.append(Task(len(tasks), int(seed), scenario, tuple(zip(keys, point)), comms, fidelity, keep_log_dir))
    return tasks


def run_study(tasks: list[Task], executor_factory: Callable[[int], Executor], workers: int,
              progress: Callable[[int, int, int], None] | None = None,
              worker: Callable[[Task], dict[str, Any]] = run_task) -> list[dict[str, Any]]:
    """Run every task; returns the rows in task order (see the module for failures)."""
    rows: dict[int, dict[str, Any]] = {}
    failed = 0

    def finish(t: Task, row: dict[str, Any]) -> None:
        nonlocal failed
        row = {"index": t.index, "params": ";".join(f"{k}={_fmt_value(v)}" for k, v in t.overrides),
               "rerun": rerun_command(t), **row}
        rows[t.index] = row
        failed += not row.get("passed")
        if progress is not None:
            progress(len(rows), len(tasks), failed)

    def collect(futures: dict[Future[dict[str, Any]], Task]) -> list[Task]:
        broken = []
        for fut in as_completed(futures):
            t = futures[fut]
            try:
                finish(t, fut.result())
            except BrokenProcessPool:
                broken.append(t)
            except Exception as exc:  # the mission raised: a failed run, the study goes on
                tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
                finish(t, failed_row(t, f"worker raised {tb}"))
        return broken

    with executor_factory(workers) as ex:
        broken = collect({ex.submit(worker, t): t for t in tasks})
    for t in sorted(broken, key=lambda t: t.index):  # alone, so a dying worker names its run
        with executor_factory(1) as ex:
            again = collect({ex.submit(worker, t): t})
        if again:
            finish(t, failed_row(t, "worker died"))
    return [rows[t.index] for t in tasks]


def local_executor(workers: int) -> Executor:
    return ProcessPoolExecutor(max_workers=max(1, workers))
