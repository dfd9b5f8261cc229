"""The same seed gives the same log, byte for byte (design.md, Time)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario


def test_same_seed_same_log_bytes(tmp_path: Path) -> None:
    sc = replace(load_scenario("claytor-lake"), duration_s=400.0, seed=7)
    a = run_scenario(sc, tmp_path / "a").log_path
    b = run_scenario(sc, tmp_path / "b").log_path
    c = run_scenario(replace(sc, seed=8), tmp_path / "c").log_path
    assert a is not None and b is not None and c is not None
    data = a.read_bytes()
    assert len(data) > 100_000
    assert data == b.read_bytes()
    assert data != c.read_bytes()
