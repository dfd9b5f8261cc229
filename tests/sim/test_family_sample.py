"""A small sample of the random mission family (issue 8 acceptance), with the default law.

The family's acceptance study (``cotrack study --family random --runs 200 --seed0 1001``, the
closing note's table) runs 200 missions; CI runs the first six of those seeds here. Every
one must keep the vehicle clearance and stay outside the standoff less 5 m; at least five of
the six must pass the whole core acceptance. Measured on seeds 5001-5100 the family passes
86 % and 7 of 100 missions miss the clearance (issue 8, open: not yet the 97 % and 100 % the
issue asks for), so one failure in six is within what the family does, and it names its
seed and reason.
"""

from __future__ import annotations

from pathlib import Path

from sim_backend.study import Task, run_task

SEEDS = range(1001, 1007)


def test_a_sample_of_the_random_family(tmp_path: Path) -> None:
    rows = [run_task(Task(k, seed, "family:random")) for k, seed in enumerate(SEEDS)]
    for r in rows:
        assert "clearance" not in r["reasons"] and "standoff" not in r["reasons"], r
    passed = [r for r in rows if r["passed"]]
    assert len(passed) >= len(rows) - 1, [(r["seed"], r["details"]) for r in rows if not r["passed"]]
