"""Smoke test of ``cotrack benchmark rhc`` (the targets live in the printed table)."""

from __future__ import annotations

from sim_backend.benchmarks import rhc


def test_rhc_table_has_every_row() -> None:
    table = rhc.run(solves=2, calls=2, repeats=1)
    for label in ("SPG (cotrack)", "SPG, no field, 1 against", "L-BFGS-B, 20 iters", "L-BFGS-B, converged",
                  "target median <= 10 ms at N = 2",
                  "target median <= 40 ms at N = 4", "us/(N H)", "GradientLaw.commands", "us/vehicle"):
        assert label in table, label
    rows = [line.split() for line in table.splitlines()]
    assert {r[0] for r in rows if len(r) > 3 and r[1] == "SPG"} == {"2", "4"}
