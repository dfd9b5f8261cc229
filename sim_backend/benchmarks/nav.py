"""``cotrack benchmark nav``: what the navigation filter (``vehicle/navigation/``) gets right,
in whole claytor-lake missions at modem level (the emulated Micro-Modems give the OWTT ranges).

1. **Submerged** (the vehicles surface only at the start, for ``mission.surface_start_s``, then
   stay down: no periodic and no uncertainty-triggered surfacing): the navigation error
   against truth, RMS over the mission and final (the mean over its last 60 s), per vehicle
   and averaged over seeds, with dead reckoning alone, with OWTT ranging between the AUVs
   (split covariance intersection, the default; and treated as independent, to show what that
   costs in consistency), and with a topside node; in the shipped current (0.036 m/s) and in
   0.35 m/s; and with a 2 % sound-speed error (channel 1450.4 m/s, vehicles assuming 1480),
   the sound speed fixed or estimated. ``NEES``: mean normalized position error (2 for a
   consistent filter; below: conservative; far above: overconfident); ``in 3 sd``: the
   smallest fraction of time, over vehicles and seeds, that the error is inside the filter's
   own 3-sigma ellipse.
2. **Acceptance in a 0.35 m/s current**: claytor-lake as shipped (its 300 s surfacing) with
   the vehicle defaults, seeds 1-5, without and with the topside node: the core acceptance
   (``sim_backend.metrics.acceptance``), the closest approach, the source error, the
   navigation RMS and the current's error.
3. **Surfacing defaults**: the issue's case, 0.17 m/s for 2400 s, the scenario's surfacing
   replaced by the vehicle config's (``mission.surface_*``) in several settings: surfacings
   per vehicle, time at GPS depth, navigation RMS and worst error, source error, closest
   approach, passes.

The topside node sits at (150, -150) m drifting at (0.03, 0.02) m/s with a 1.5 m GPS. The
strong current is 0.35 m/s toward the east (across the transit).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hal.linux.clock import HostStopwatch
from sim_backend.metrics import acceptance, compute_metrics
from sim_backend.nav_metrics import compute_nav_metrics
from sim_backend.runner import run_scenario
from sim_backend.scenario import Scenario, TopsideSpec, load_scenario
from vehicle.config.vehicle_config import MissionConfig

TOPSIDE = TopsideSpec(id=9, north_m=150.0, east_m=-150.0, drift_north_mps=0.03, drift_east_mps=0.02, gps_std_m=1.5)
STRONG_CURRENT = (0.0, 0.35)
ISSUE_CURRENT = (-0.12, 0.12)  # 0.17 m/s toward the south-east
SLOW_SOUND_SPEED = 1480.0 * 0.98  # the channel's truth, 2 % below what the vehicles assume

Transform = Callable[[Scenario], Scenario]


def _nav(**kw: Any) -> Transform:
    return lambda sc: replace(sc, vehicle=replace(sc.vehicle, navigation=replace(sc.vehicle.navigation, **kw)))


def _mission(**kw: Any) -> Transform:
    return lambda sc: replace(sc, vehicle=replace(sc.vehicle, mission=replace(sc.vehicle.mission, **kw)))


def _current(cn: float, ce: float) -> Transform:
    return lambda sc: replace(sc, current_north_mps=cn, current_east_mps=ce)


def _topside(sc: Scenario) -> Scenario:
    return replace(sc, topside=TOPSIDE)


def _slow_channel(sc: Scenario) -> Scenario:
    return replace(sc, comms=replace(sc.comms, sound_speed_mps=SLOW_SOUND_SPEED))


SUBMERGED = _mission(surface_every_s=0.0, surface_nav_std_m=0.0)
DEFAULTS = MissionConfig()


def _vehicle_surfacing(**kw: Any) -> Transform:
    """The scenario's surfacing replaced by the vehicle config's defaults, then ``kw``."""
    keys = ("surface_every_s", "surface_for_s", "surface_start_s", "surface_nav_std_m", "surface_gps_s",
            "surface_timeout_s")
    return _mission(**{**{k: getattr(DEFAULTS, k) for k in keys}, **kw})


@dataclass(frozen=True)
class Case:
    label: str
    transforms: tuple[Transform, ...]


def _apply(sc: Scenario, case: Case) -> Scenario:
    for f in case.transforms:
        sc = f(sc)
    return sc


def _mean(values: list[float]) -> float:
    good = [v for v in values if math.isfinite(v)]
    return sum(good) / len(good) if good else math.nan


class _Runner:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.missions = 0

    def run(self, sc: Scenario) -> tuple[dict[str, Any], dict[int, dict[str, Any]]]:
        self.missions += 1
        res = run_scenario(sc, self.tmp / f"m{self.missions}", comms="modem")
        assert res.log_path is not None
        m = compute_metrics(res.log_path, sc.duration_s, sc.vehicle.control.standoff_m)
        nm = compute_nav_metrics(res.log_path, (sc.current_north_mps, sc.current_east_mps))
        res.log_path.unlink()
        return m, nm


def _submerged_table(runner: _Runner, base: Scenario, seeds: int) -> list[str]:
    dr = _nav(use_ranges=False)
    cases = [
        Case("DR alone", (dr,)),
        Case("ranging between AUVs", ()),
        Case("  ... as independent", (_nav(teammate_fusion="independent"),)),
        Case("topside node", (_topside,)),
        Case("0.35 m/s: DR alone", (_current(*STRONG_CURRENT), dr)),
        Case("0.35 m/s: AUV ranging", (_current(*STRONG_CURRENT),)),
        Case("0.35 m/s: topside", (_current(*STRONG_CURRENT), _topside)),
        Case("2 % c: topside, c fixed", (_slow_channel, _topside, _nav(sound_speed="fixed"))),
        Case("2 % c: topside, c estim.", (_slow_channel, _topside)),
        Case("2 % c: AUVs, c fixed", (_slow_channel, _nav(sound_speed="fixed"))),
    ]
    rows = [f"1. claytor-lake submerged after a {DEFAULTS.surface_start_s:.0f} s surface start, "
            f"{base.duration_s:.0f} s, seeds 1..{seeds} (means); navigation error against truth, m",
            "",
            f"{'case':<26} {'v1 rms':>6} {'final':>6} {'v2 rms':>6} {'final':>6} {'NEES':>6} {'in 3sd':>6} "
            f"{'cur err':>7} {'cur sd':>6} {'c est':>6} {'c sd':>5}",
            f"{'':<26} {'m':>6} {'m':>6} {'m':>6} {'m':>6} {'':>6} {'':>6} {'m/s':>7} {'m/s':>6} {'m/s':>6} {'m/s':>5}"]
    for case in cases:
        per: dict[int, dict[str, list[float]]] = {}
        for seed in range(1, seeds + 1):
            _, nm = runner.run(replace(_apply(SUBMERGED(base), case), seed=seed))
            for vid, d in nm.items():
                acc = per.setdefault(vid, {})
                for k in ("rms_m", "final_m", "nees", "within_3sigma", "current_error_mps", "current_std_mps",
                          "sound_speed_mps", "sound_speed_std_mps"):
                    acc.setdefault(k, []).append(d[k])
        v = [per[k] for k in sorted(per)][:2]
        allv = [x for acc in per.values() for x in acc["within_3sigma"]]
        rows.append(f"{case.label:<26} {_mean(v[0]['rms_m']):6.1f} {_mean(v[0]['final_m']):6.1f} "
                    f"{_mean(v[1]['rms_m']):6.1f} {_mean(v[1]['final_m']):6.1f} "
                    f"{_mean([x for a in v for x in a['nees']]):6.2f} {min(allv):6.2f} "
                    f"{_mean([x for a in v for x in a['current_error_mps']]):7.3f} "
                    f"{_mean([x for a in v for x in a['current_std_mps']]):6.3f} "
                    f"{_mean([x for a in v for x in a['sound_speed_mps']]):6.0f} "
                    f"{_mean([x for a in v for x in a['sound_speed_std_mps']]):5.1f}")
    return rows


def _acceptance_table(runner: _Runner, base: Scenario) -> list[str]:
    rows = [f"2. claytor-lake as shipped (surfacing every {base.vehicle.mission.surface_every_s:.0f} s), "
            f"vehicle defaults, current {math.hypot(*STRONG_CURRENT):.2f} m/s; core acceptance",
            "",
            f"{'case':<10} {'seed':>4} {'pass':>5} {'closest':>7} {'src err':>7} {'nav rms':>7} {'cur err':>7}"
            "  failures",
            f"{'':<10} {'':>4} {'':>5} {'m':>7} {'m':>7} {'m':>7} {'m/s':>7}"]
    for label, extra in (("AUVs", ()), ("+ topside", (_topside,))):
        passed = 0
        for seed in range(1, 6):
            sc = replace(_apply(base, Case(label, (_current(*STRONG_CURRENT), *extra))), seed=seed)
            m, nm = runner.run(sc)
            fails = acceptance(m)
            passed += not fails
            rows.append(f"{label:<10} {seed:>4} {'yes' if not fails else 'no':>5} {m['min_standoff_m']:7.1f} "
                        f"{max(m['source_error_m'].values()):7.1f} {max(d['rms_m'] for d in nm.values()):7.1f} "
                        f"{max(d['current_error_mps'] for d in nm.values()):7.3f}  {'; '.join(fails)}")
        rows.append(f"{label:<10} {'all':>4} {passed:>3}/5")
    return rows


def _defaults_table(runner: _Runner, base: Scenario, seeds: int) -> list[str]:
    sc0 = replace(_current(*ISSUE_CURRENT)(base), duration_s=2400.0)
    d = DEFAULTS
    cases = [
        Case("never (main's default)", (_vehicle_surfacing(surface_every_s=0.0, surface_start_s=0.0,
                                                           surface_nav_std_m=0.0),)),
        Case(f"start {d.surface_start_s:.0f} s only",
             (_vehicle_surfacing(surface_every_s=0.0, surface_nav_std_m=0.0),)),
        Case("start + std > 5 m", (_vehicle_surfacing(surface_every_s=0.0, surface_nav_std_m=5.0),)),
        Case("start + std > 10 m", (_vehicle_surfacing(surface_every_s=0.0, surface_nav_std_m=10.0),)),
        Case("start + std > 20 m", (_vehicle_surfacing(surface_every_s=0.0, surface_nav_std_m=20.0),)),
        Case("defaults (+ every 1200 s)", (_vehicle_surfacing(),)),
    ]
    rows = [f"3. surfacing settings: claytor-lake, {math.hypot(*ISSUE_CURRENT):.2f} m/s current, 2400 s, "
            f"seeds 1..{seeds} (means; worst error: the largest)",
            "",
            f"{'surfacing':<26} {'surf./veh':>9} {'at GPS':>6} {'nav rms':>7} {'worst':>6} {'src err':>7} "
            f"{'closest':>7} {'pass':>5}",
            f"{'':<26} {'':>9} {'%':>6} {'m':>7} {'m':>6} {'m':>7} {'m':>7}"]
    for case in cases:
        surf, at, rms, worst, src, close, passed = [], [], [], [], [], [], 0
        for seed in range(1, seeds + 1):
            m, nm = runner.run(replace(_apply(sc0, case), seed=seed))
            surf += [v["surfacings"] for v in nm.values()]
            at += [100.0 * v["surface_fraction"] for v in nm.values()]
            rms += [v["rms_m"] for v in nm.values()]
            worst += [v["max_m"] for v in nm.values()]
            src += list(m["source_error_m"].values())
            close.append(m["min_standoff_m"])
            passed += not acceptance(m)
        rows.append(f"{case.label:<26} {_mean(surf):9.1f} {_mean(at):6.1f} {_mean(rms):7.1f} {max(worst):6.1f} "
                    f"{_mean(src):7.1f} {_mean(close):7.1f} {passed:>3}/{seeds}")
    return rows


def run(seeds: int = 3, scenario: str = "claytor-lake", sections: str = "123") -> str:
    base = load_scenario(scenario)
    watch = HostStopwatch()
    rows = [f"navigation benchmark: {scenario}, modem level; topside at ({TOPSIDE.north_m:.0f}, "
            f"{TOPSIDE.east_m:.0f}) m drifting ({TOPSIDE.drift_north_mps}, {TOPSIDE.drift_east_mps}) m/s", ""]
    with tempfile.TemporaryDirectory(prefix="cotrack-bench-nav-") as tmp:
        runner = _Runner(Path(tmp))
        if "1" in sections:
            rows += [*_submerged_table(runner, base, seeds), ""]
        if "2" in sections:
            rows += [*_acceptance_table(runner, base), ""]
        if "3" in sections:
            rows += [*_defaults_table(runner, base, seeds), ""]
        rows.append(f"wall time {watch.elapsed_s():.0f} s for {runner.missions} missions")
    return "\n".join(rows) + "\n"
