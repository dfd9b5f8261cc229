"""``cotrack benchmark comms``: how the core mission degrades with packet loss and send interval
(issue 4).

For packet loss 0 / 30 / 50 % and a send interval of 10 / 20 / 60 s (each vehicle sends once
per interval, TDMA), the claytor-lake mission (``sim_backend/scenarios/claytor-lake.yaml``) is
run for ``seeds`` seeds with ``sim_backend.runner.run_scenario`` (the log to memory, the metrics
kept as it is written: ``RunResult.metrics``, the numbers of ``sim_backend.metrics.compute_metrics``)
and averaged over seeds: the separation of the lines of
sight from the source (target 90 deg), the broadside error and the source error (both averaged
over the vehicles), the fraction of packets received, and how many seeds pass the core
acceptance (``metrics.acceptance``). ``comms="modem"`` (the default) runs the emulated
Micro-Modems at wire level, with the 32-byte authenticated packet and rate-0 timing; ``"fast"``
the topic-level channel. At 1800 simulated seconds a run takes about 1.5 s of CPU at either level;
the table ends with the CPU and wall seconds of all the runs (an accuracy benchmark: no speed
figure to state against a reference).
"""

from __future__ import annotations

import math
from dataclasses import replace

from hal.linux.clock import HostStopwatch
from sim_backend.metrics import acceptance
from sim_backend.runner import run_scenario
from sim_backend.scenario import load_scenario

LOSSES = (0.0, 0.3, 0.5)
INTERVALS_S = (10.0, 20.0, 60.0)


def _mean(values: list[float]) -> float:
    good = [v for v in values if math.isfinite(v)]
    return sum(good) / len(good) if good else math.nan


def run(seeds: int = 3, comms: str = "modem", scenario: str = "claytor-lake", duration_s: float | None = None,
        losses: tuple[float, ...] = LOSSES, intervals_s: tuple[float, ...] = INTERVALS_S) -> str:
    base = load_scenario(scenario)
    if duration_s is not None:
        base = replace(base, duration_s=duration_s)
    watch = HostStopwatch()
    cpu0 = watch.process_cpu_s()
    head = (f"{'loss':>5} {'interval':>8} {'separation':>11} {'broadside err':>13} {'source err':>10} "
            f"{'received':>8} {'pass':>5}")
    rows = [f"comms benchmark: {scenario}, {base.duration_s:.0f} s simulated, comms={comms}, seeds 1..{seeds}",
            "separation: target 90 deg; broadside error <= 15 deg; source error <= 10 m (core acceptance)", "",
            head, f"{'':>5} {'s':>8} {'deg':>11} {'deg':>13} {'m':>10} {'':>8} {'':>5}"]
    for loss in losses:
        for interval in intervals_s:
            seps, broad, src, recv, passed = [], [], [], [], 0
            for seed in range(1, seeds + 1):
                sc = replace(base, seed=seed, comms=replace(base.comms, loss=loss, interval_s=interval))
                m = run_scenario(sc, None, comms=comms).metrics()
                seps.append(m["separation_deg"])
                broad.append(math.degrees(_mean(list(m["broadside_error_rad"].values()))))
                src.append(_mean(list(m["source_error_m"].values())))
                recv.append(m["packets_received"] / m["packets_sent"] if m["packets_sent"] else math.nan)
                passed += not acceptance(m)
            rows.append(f"{100 * loss:4.0f}% {interval:8.0f} {_mean(seps):11.1f} {_mean(broad):13.2f} "
                        f"{_mean(src):10.2f} {_mean(recv):8.2f} {passed:>3}/{seeds}")
    rows += ["", f"CPU time {watch.process_cpu_s() - cpu0:.1f} s, wall time {watch.elapsed_s():.1f} s for "
                 f"{len(losses) * len(intervals_s) * seeds} missions"]
    return "\n".join(rows) + "\n"
