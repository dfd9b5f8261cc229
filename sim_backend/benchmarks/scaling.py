"""``cotrack benchmark scaling``: CPU per simulated hour against the team size (issue 11).

For N = 2, 3, 4, 6, 8 vehicles (``Scenario.with_vehicles``: extra vehicles start abeam of the last)
and each simulation level, the scenario is run for ``duration_s`` simulated seconds, the log to an
in-memory stream; every run of every cell is one case of :func:`~.timing.best_of` (interleaved
rounds, best CPU and best wall). Levels (``sim_backend/runner.py``):

* ``topic``: state packets and bearings at topic level (``--comms fast``);
* ``modem``: emulated Micro-Modems on the wire (the default mission);
* ``signal``: ``modem`` with the towed arrays at signal fidelity (raw samples, the real driver);
* ``wire``: ``modem`` with GPS, compass (``--nav wire``) and the autopilot (``--autopilot mavlink``)
  through their emulators and the real drivers.

Each cell: CPU seconds per simulated hour, its ratio to N = 2 at the same level (linear in N would
be N / 2), the real-time factor in CPU time, and wall seconds per simulated hour. A second table
books one instrumented run per level at N = 2 and N = 8 to its parts (:mod:`.ledger`: the control
law, the estimator, drivers, emulators, the log, ...), so that the growth can be read part by part.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, replace
from typing import Any

from hal.linux.clock import HostStopwatch
from sim_backend.benchmarks.ledger import PARTS, Ledger, instrument, shares
from sim_backend.benchmarks.timing import Timing, best_of, header
from sim_backend.runner import Simulation
from sim_backend.scenario import Scenario, load_scenario
from vehicle.log import LogWriter

TEAM_SIZES = (2, 3, 4, 6, 8)
TARGET_RATIO_8 = 4.5  # 8 AUVs against 2, modem and topic level


@dataclass(frozen=True)
class Level:
    name: str
    comms: str = "modem"
    fidelity: str = "bearing"
    nav: str = "topic"
    autopilot: str = "topic"


LEVELS = {lv.name: lv for lv in (Level("topic", comms="fast"), Level("modem"), Level("signal", fidelity="signal"),
                                 Level("wire", nav="wire", autopilot="mavlink"))}


def team(sc: Scenario, n: int, duration_s: float) -> Scenario:
    """``sc`` with ``n`` vehicles (every vehicle's config naming the whole team) and ``duration_s``."""
    out = sc.with_vehicles(n) if n != len(sc.vehicles) else sc
    out = replace(out, vehicle=replace(out.vehicle, team=[v.id for v in out.vehicles]))
    return replace(out, duration_s=duration_s)


def simulate(sc: Scenario, level: Level, ledger: Ledger | None = None) -> Simulation:
    """One mission at ``level``, the log to memory; with ``ledger``, instrumented (:mod:`.ledger`)."""
    sim = Simulation(sc, LogWriter(stream=io.StringIO()), level.comms, level.fidelity, level.nav, level.autopilot)
    undo = instrument(sim, ledger) if ledger is not None else None
    try:
        sim.run()
    finally:
        sim.close()
        if undo is not None:
            undo()
    return sim


def _cell(sc: Scenario, level: Level) -> Any:
    return lambda: simulate(sc, level) and None


def breakdown(sc: Scenario, level: Level) -> tuple[float, dict[str, float]]:
    """CPU seconds of one instrumented run and their split into :data:`~.ledger.PARTS`."""
    ledger = Ledger()
    t0 = HostStopwatch.process_cpu_s()
    simulate(sc, level, ledger)
    total = HostStopwatch.process_cpu_s() - t0
    return total, shares(ledger, total)


def run(scenario: str = "claytor-lake", duration_s: float = 600.0, rounds: int = 3,
        levels: tuple[str, ...] = tuple(LEVELS), sizes: tuple[int, ...] = TEAM_SIZES,
        parts: bool = True) -> str:
    base = load_scenario(scenario)
    unknown = [lv for lv in levels if lv not in LEVELS]
    if unknown:
        raise ValueError(f"unknown level {unknown[0]!r}; have {sorted(LEVELS)}")
    hours = duration_s / 3600.0
    cases = {f"{lv}/{n}": _cell(team(base, n, duration_s), LEVELS[lv]) for lv in levels for n in sizes}
    t = best_of(cases, rounds)
    lines = [header(f"scaling: scenario {base.name!r}, {duration_s:.0f} s simulated per run, log to memory", rounds),
             "CPU s per simulated hour (ratio to N = 2 at the same level; linear would be N/2) | "
             "real-time factor in CPU time | wall s per simulated hour", ""]
    lines.append(f"{'level':<8}" + "".join(f"{f'N = {n}':>26}" for n in sizes))
    for lv in levels:
        ref: Timing = t[f"{lv}/{sizes[0]}"]
        cells = []
        for n in sizes:
            c = t[f"{lv}/{n}"]
            cells.append(f"{c.cpu_s / hours:7.2f} ({c.cpu_s / ref.cpu_s:4.2f}x) {duration_s / c.cpu_s:5.0f}x "
                         f"{c.wall_s / hours:5.1f}")
        lines.append(f"{lv:<8}" + "".join(f"{x:>26}" for x in cells))
    if 8 in sizes and 2 in sizes:
        for lv in (x for x in ("topic", "modem") if x in levels):
            r = t[f"{lv}/8"].cpu_s / t[f"{lv}/2"].cpu_s
            lines.append(f"target: 8 vehicles <= {TARGET_RATIO_8:g} x the CPU of 2 at {lv} level: {r:.2f} x, "
                         f"{'met' if r <= TARGET_RATIO_8 else 'NOT met'}")
    if parts:
        lines += _parts_table(base, levels, duration_s, (sizes[0], sizes[-1]))
    return "\n".join(lines) + "\n"


def _parts_table(base: Scenario, levels: tuple[str, ...], duration_s: float, sizes: tuple[int, int]) -> list[str]:
    hours = duration_s / 3600.0
    cols = [(lv, n) for lv in levels for n in sizes]
    split = {c: breakdown(team(base, c[1], duration_s), LEVELS[c[0]]) for c in cols}
    lines = ["", "where the CPU goes: one instrumented run per column (wrappers add about 1 us a call), "
             "CPU s per simulated hour", f"{'part':<24}" + "".join(f"{f'{lv} N={n}':>14}" for lv, n in cols)]
    for part in PARTS:
        lines.append(f"{part:<24}" + "".join(f"{split[c][1][part] / hours:>14.2f}" for c in cols))
    lines.append(f"{'total':<24}" + "".join(f"{split[c][0] / hours:>14.2f}" for c in cols))
    return lines
