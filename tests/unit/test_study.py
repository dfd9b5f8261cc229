"""cotrack study (sim_backend/study.py, commands/study.py): the grid of tasks, the command
that re-runs a run, a worker that raises or dies is a failed run with its seed and the
study goes on, the summary table; and a small study on a local Dask cluster."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest

from sim_backend.commands.study import Progress, executor_factory, parse_vary, summary, write_csv
from sim_backend.overrides import apply_all, parse_pair
from sim_backend.study import Task, build_scenario, local_executor, make_tasks, rerun_command, run_study
from vehicle.config.schema import ConfigError


def test_grid_times_seeds_and_the_rerun_command() -> None:
    grid = [parse_vary("vehicle.control.law=gradient,rhc"), parse_vary("comms.loss=0.1,0.5")]
    tasks = make_tasks("family:random", range(10, 13), grid)
    assert len(tasks) == 2 * 2 * 3 and [t.index for t in tasks] == list(range(12))
    assert {t.overrides for t in tasks} == {(("vehicle.control.law", a), ("comms.loss", b))
                                           for a in ("gradient", "rhc") for b in (0.1, 0.5)}
    t = tasks[-1]
    cmd = rerun_command(t)
    assert cmd == ("cotrack sim family:random --seed 12 --comms fast --nav topic --autopilot topic "
                   "--set vehicle.control.law=rhc --set comms.loss=0.5")
    # the command names the same mission: rebuild it from the command's own pieces
    words = cmd.split()
    pairs = [parse_pair(words[i + 1]) for i, w in enumerate(words) if w == "--set"]
    from sim_backend.family import family_mission

    assert apply_all(family_mission(words[2], int(words[4])), pairs) == build_scenario(t)
    with pytest.raises(ConfigError):
        parse_vary("comms.loss")
    with pytest.raises(ConfigError):
        executor_factory("ssh://somewhere")


def _fake(t: Task) -> dict:
    """A stand-in mission: seed 3 raises, seed 5 kills its worker process, even seeds fail."""
    if t.seed == 3:
        raise RuntimeError("boom")
    if t.seed == 5:
        os._exit(7)
    return {"seed": t.seed, "passed": t.seed % 2 == 1, "reasons": "" if t.seed % 2 else "clearance",
            "details": "" if t.seed % 2 else "vehicles 4.0 m apart < 10 m", "min_vehicle_distance_m": 4.0 + t.seed,
            "min_standoff_m": 60.0}


def test_a_worker_that_raises_or_dies_is_a_failed_run_and_the_study_goes_on() -> None:
    tasks = make_tasks("family:random", range(1, 9), [])
    seen: list[tuple[int, int, int]] = []
    rows = run_study(tasks, local_executor, 2, lambda d, n, f: seen.append((d, n, f)), worker=_fake)
    assert [r["seed"] for r in rows] == list(range(1, 9))
    by = {r["seed"]: r for r in rows}
    assert by[3]["reasons"] == "crashed" and "boom" in by[3]["details"]
    assert by[5]["reasons"] == "crashed" and by[5]["details"] == "worker died"
    assert [s for s, r in by.items() if r["passed"]] == [1, 7]
    assert all("cotrack sim family:random --seed" in r["rerun"] for r in rows)
    assert seen[-1] == (8, 8, 6) and len(seen) == 8  # progress for every run, the failures counted
    text = summary(rows)
    assert "(base)" in text and "25.0%" in text and "worker died" in text
    assert "cotrack sim family:random --seed 5 --comms fast" in text


def test_csv_has_a_row_per_run_and_the_progress_bar_writes_lines(tmp_path: Path) -> None:
    rows = [dict(index=k, seed=k, passed=bool(k % 2), rerun=f"cotrack sim x --seed {k}") for k in range(3)]
    write_csv(tmp_path / "runs.csv", rows)
    lines = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith("index,seed,params,passed")
    out = io.StringIO()
    bar = Progress(10, out)
    for k in range(1, 11):
        bar(k, 10, 0)
    assert out.getvalue().count("\n") == 10 and "10/10 runs" in out.getvalue()


def test_a_small_study_on_a_local_dask_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as cluster:
        address = cluster.scheduler_address  # tcp://127.0.0.1:PORT
        make = executor_factory("dask://" + address[len("tcp://"):])
        tasks = make_tasks("claytor-lake", [1, 2], [parse_vary("duration_s=120")])
        rows = run_study(tasks, make, 2)
    assert [r["seed"] for r in rows] == [1, 2]
    for r in rows:
        assert r["reasons"] != "crashed", r
        assert r["packets_sent"] > 0 and r["min_vehicle_distance_m"] > 0.0
        assert r["rerun"].endswith("--set duration_s=120")
