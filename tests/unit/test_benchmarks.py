"""Smoke tests of the benchmark tables (design.md, Tests: targets live in the printed
tables, so nothing here asserts a timing or an accuracy)."""

from __future__ import annotations

from sim_backend.benchmarks import estimator, sim_speed


def test_estimator_table_has_every_configuration() -> None:
    table = estimator.run(runs=3, steps=20, timing_calls=50)
    rows = [line.split() for line in table.splitlines()]
    labelled = {(r[0], r[1]) for r in rows if len(r) >= 2}
    for variant in estimator.VARIANTS:
        for ns in estimator.NOISE_SOURCES:
            assert (variant, ns) in labelled, (variant, ns)
    for fidelity in ("bearing", "signal"):  # angular variance information: b kept and b = 0, q = 0 and the tracker's
        assert sum(r[:2] in ([fidelity, "kept"], [fidelity, "0"]) for r in rows) == 4, fidelity
    for rule in ("none", "paper", "ci", "information"):  # fusion rules
        assert [rule] in [r[:1] for r in rows], rule
    for label in ("N(60m)", "no gate", "target:", "robust b = 0", "bound", "fusion rules", "angular variance",
                  "CV NEES4", "auto model selection", "plain-float 2-state EKF", "GEKF 2-state, b = 0",
                  "plain-float 4-state CV EKF", "GEKF 4-state CV", "x EKF"):
        assert label in table, label


def test_estimator_is_reproducible() -> None:
    def numbers() -> list[str]:
        text = estimator.run(runs=2, steps=10, sections=("variants", "angular", "fusion", "cv"))
        return [line for line in text.splitlines() if not line.startswith(("[", "Monte Carlo wall time"))]

    assert numbers() == numbers()


def test_sim_speed_table_on_a_short_mission() -> None:
    table = sim_speed.run("claytor-lake", repeats=1, duration_s=60.0, calls=20)
    for label in ("wall time of the mission", "simulated duration", "real-time factor", ">= 2500 x real time",
                  "GEKF predict + update <= 5 us", "x EKF", "CPU time of the mission", "objective evaluate, 2 vehicles",
                  "GradientLaw.commands, 2 vehicles", "bus publish + log write", "other",
                  "where the CPU goes, measured",
                  "safety filter", "control law", "scheduler, bus, runner"):
        assert label in table, label
    assert "60 s simulated" in table


def test_autopilot_cost_table_on_a_short_mission() -> None:
    from sim_backend.benchmarks import autopilot

    table = autopilot.run("claytor-lake", repeats=1, sitl=False, duration_s=60.0)
    for label in ("CPU time of the mission", "MAVLink messages per vehicle per simulated s",
                  "CPU s per simulated hour per vehicle", "pymavlink alone", "heading 90 deg: time to within 5 deg",
                  "speed 0 -> 1 m/s", "depth 1 -> 3 m", "not run (--no-sitl)"):
        assert label in table, label
