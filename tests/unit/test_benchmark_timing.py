"""The shared benchmark timing (sim_backend/benchmarks/timing.py) and the scaling table: how they
measure and what they print, never how fast anything is."""

from __future__ import annotations

import math

from sim_backend.benchmarks import scaling
from sim_backend.benchmarks.timing import Timing, best_of, ratio, repeat


def test_rounds_interleave_the_cases_and_keep_the_best() -> None:
    calls: list[str] = []
    cpu_burn = repeat(lambda: sum(range(2000)), 50)

    def case(name: str, work: int) -> object:
        def run() -> str:
            calls.append(name)
            for _ in range(work):
                cpu_burn()
            return name
        return run

    t = best_of({"a": case("a", 1), "b": case("b", 4)}, rounds=3, calls={"b": 10})
    assert calls == ["a", "b"] * 3
    assert t["a"].rounds == 3 and t["a"].result == "a" and t["b"].calls == 10
    assert t["b"].cpu_s > t["a"].cpu_s > 0.0 and t["a"].wall_s > 0.0
    assert abs(ratio(t["b"], t["a"]) - t["b"].cpu_s / 10 / t["a"].cpu_s) < 1e-12
    assert math.isnan(ratio(Timing(1.0, 1.0, 1), Timing(0.0, 0.0, 1)))  # no reference time: no ratio


def test_scaling_table_has_every_cell_and_the_parts() -> None:
    table = scaling.run(duration_s=20.0, rounds=1, levels=("topic",), sizes=(2, 3))
    assert "N = 2" in table and "N = 3" in table and "(1.00x)" in table
    for part in scaling.PARTS:
        assert part in table, part
    assert "topic N=3" in table and "best of 1 interleaved rounds" in table


def test_log_codec_table_compares_the_encoders() -> None:
    from sim_backend.benchmarks import log_codec

    table = log_codec.run(duration_s=30.0, rounds=1)
    for label in ("encode: json (standard library)", "encode: orjson", "decode: orjson.loads", "read_log", "x stdlib"):
        assert label in table, label


def test_the_ledger_books_the_safety_filter_and_lets_it_go() -> None:
    from vehicle import pilot

    original = pilot.filter_commands
    sc = scaling.team(scaling.load_scenario("claytor-lake"), 2, 60.0)
    total, split = scaling.breakdown(sc, scaling.LEVELS["topic"])
    assert pilot.filter_commands is original  # the module-level wrapper is undone
    assert split["safety filter"] > 0.0  # (the law starts later: the first minute is the search)
    assert abs(sum(split.values()) - total) < 1e-6 * max(1.0, total)
