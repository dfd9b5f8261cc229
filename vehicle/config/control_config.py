"""The ``control:`` section of the vehicle config: the law (``gradient | rhc``), the safety
margins every law keeps (standoff, vehicle clearance), and the receding-horizon settings.
A horizon, weight or bound out of its range is a config error (file, key, expected, found)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from vehicle.config.schema import param

DEG = math.pi / 180.0


@dataclass(frozen=True)
class RhcConfig:
    """Receding-horizon control (math.md 5; paper eqs. 7-8, 10-11)."""

    horizon_steps: int = param(30, lo=2, hi=200, help="H: steps of the horizon")
    step_s: float = param(1.0, unit="s", lo=0.1, hi=30.0, help="T: length of one step of the plan")
    replan_s: float = param(4.0, unit="s", lo=0.05, hi=600.0,
                            help="the plan is solved again this often (warm start: the previous plan, shifted); "
                                 "between solves the vehicles follow it")
    max_iterations: int = param(20, lo=1, hi=10000, help="SPG iteration budget per solve")
    formation_max_iterations: int = param(
        60, lo=1, hi=10000,
        help="... in formation: a plan that turns a vehicle round to its slot takes more than 20 iterations, and a "
             "teammate predicts this vehicle's plan by solving it too (it parts from the plan this vehicle flies "
             "less often the nearer both solves get to the optimum)")
    tolerance: float = param(1e-4, lo=1e-12, hi=1.0,
                             help="stop when the projected gradient (inf-norm, scaled controls) is below this")
    estimation: str = param("information", choices=("information", "paper"),
                            help="information: predicted posterior information (math.md 5.1); "
                                 "paper: c1 det U^-1 per step, c2 det U^-1 at the end (paper eqs. 10-11)")
    tail_s: float = param(60.0, unit="s", lo=0.0, hi=3600.0,
                          help="terminal tail of the estimation cost: beyond the horizon each vehicle holds its "
                               "range, heading to the line of sight and speed about the source this long "
                               "(vehicle/control/rhc_tail.py); 0: none. Only with circulation: none (with the "
                               "field, the field sets the sense of rotation)")
    tail_step_s: float = param(10.0, unit="s", lo=0.1, hi=600.0, help="... sampled this often")
    turn_round_every: int = param(1, lo=0, hi=1000,
                                  help="while a vehicle goes round against the team, every this many solves a "
                                       "second solve starts from the plan in which it turns round; the lower plan is "
                                       "kept; 0: never. Only with the tail (circulation: none)")
    c1: float = param(1.0, lo=0.0, hi=1e6, help="weight of the stage estimation cost")
    c2: float = param(1.0, lo=0.0, hi=1e6, help="weight of the terminal estimation cost")
    standoff_weight: float = param(20.0, lo=0.0, hi=1e6, help="weight of the standoff penalty per step")
    clearance_weight: float = param(20.0, lo=0.0, hi=1e6, help="weight of the vehicle clearance penalty per step")
    circulation_weight: float = param(1.0, lo=0.0, hi=1e6,
                                      help="weight of following the circulation field (vehicle/control/guidance.py) "
                                           "per step, relative to the vehicle's information share")
    turn_weight: float = param(0.02, lo=0.0, hi=1e6, help="weight of (omega/omega_max)^2 per step")
    switch: str = param("none", choices=("none", "time", "quality"),
                        help="switch from estimation to formation: never, after switch_after_s of tracking, "
                             "or once the position std is below switch_std_m")
    switch_after_s: float = param(60.0, unit="s", lo=0.0, hi=86400.0, help="time switch: seconds of tracking")
    switch_std_m: float = param(5.0, unit="m", lo=0.01, hi=1e4, help="quality switch: largest position std")
    formation_distance_m: float = param(20.0, unit="m", lo=0.1, hi=1e4,
                                        help="formation: distance between consecutive vehicles")
    formation_distance_weight: float = param(10.0, lo=0.0, hi=1e6, help="c_d")
    formation_orientation_weight: float = param(5.0, lo=0.0, hi=1e6,
                                                help="c_o: baseline parallel to the source velocity")
    formation_velocity_weight: float = param(5.0, lo=0.0, hi=1e6,
                                             help="c_v: mean velocity at pi/2 to the source velocity")
    formation_speed_weight: float = param(0.1, lo=0.0, hi=1e6, help="c_s: (v - v_nominal)^2 per step")


@dataclass(frozen=True)
class ControlConfig:
    law: str = param("gradient", choices=("gradient", "rhc"),
                     help="gradient: descent on J (paper eq. 9); rhc: receding horizon (paper eqs. 7-8)")
    period_s: float = param(1.0, unit="s", lo=0.05, hi=60.0, help="control period T")
    variance_info: str = param("radial", choices=("full", "radial", "none"),
                               help="which variance information enters U in J (math.md 3.3)")
    prior_std_m: float = param(30.0, unit="m", lo=0.1, hi=1e5, help="fixed prior on the source in J")
    standoff_m: float = param(50.0, unit="m", lo=0.0, hi=10000.0, help="no vehicle comes nearer the source")
    standoff_uncertainty_sigmas: float = param(
        2.0, lo=0.0, hi=10.0,
        help="the standoff grows by this many std of the source's range from the vehicle (estimate covariance "
             "along the line of sight plus the own navigation std), uncapped")
    standoff_margin_m: float = param(25.0, unit="m", lo=0.0, hi=1000.0,
                                     help="the laws circle this far outside that (grown) standoff")
    standoff_weight: float = param(20.0, lo=0.0, hi=1e6, help="weight of the soft standoff term")
    standoff_open_mps: float = param(0.3, unit="m/s", lo=0.0, hi=5.0,
                                     help="a vehicle inside its grown standoff turns away and opens the range at "
                                          "least this fast (above the largest unknown current)")
    vehicle_clearance_m: float = param(10.0, unit="m", lo=0.0, hi=1000.0,
                                       help="no two vehicles come nearer each other (at one depth)")
    clearance_sigmas: float = param(2.0, lo=0.0, hi=10.0,
                                    help="the clearance grows by this many std of the two positions "
                                         "(navigation std, copy std since its last packet)")
    clearance_weight: float = param(20.0, lo=0.0, hi=1e6, help="weight of the soft clearance term")
    safety_horizon_s: float = param(24.0, unit="s", lo=1.0, hi=600.0,
                                    help="the safety filter checks standoff and clearance this far ahead")
    safety_step_s: float = param(2.0, unit="s", lo=0.1, hi=60.0, help="... at this spacing")
    rotation: str = param("clockwise", choices=("clockwise", "counterclockwise"),
                          help="the team's one sense of rotation around the source")
    circulation: str = param("field", choices=("field", "none"),
                             help="field: both laws follow the circulation field (one sense of rotation); "
                                  "none: the paper's cost alone, for comparison (J does not care in which sense "
                                  "a vehicle circles)")
    min_heading_curvature: float = param(0.3, lo=1e-6, hi=1e6,
                                         help="kappa_0: floor of the heading curvature in the turn law")
    speed_min_mps: float = param(0.8, unit="m/s", lo=0.0, hi=5.0, help="v_min")
    speed_max_mps: float = param(1.5, unit="m/s", lo=0.1, hi=5.0, help="v_max")
    speed_nominal_mps: float = param(1.15, unit="m/s", lo=0.0, hi=5.0, help="speed when the gradient is zero")
    yaw_rate_max_rad_s: float = param(6.0 * DEG, unit="rad/s", lo=0.001, hi=2.0, help="turn-rate limit")
    speed_gain: float = param(20.0, lo=0.0, hi=1e4, help="Gamma for speed: m/s per unit of d(cost)/d(along-track m)")
    lookahead_range_fraction: float = param(0.2, lo=0.0, hi=2.0,
                                            help="the lookahead distance is at least this fraction of the range")
    heading_time_constant_s: float = param(4.0, unit="s", lo=0.5, hi=600.0,
                                           help="tau_psi: time to close the heading step -G/curvature")
    max_heading_step_rad: float = param(1.5, unit="rad", lo=0.01, hi=math.pi, help="largest heading step per period")
    lookahead_s: float = param(9.0, unit="s", lo=0.0, hi=600.0, help="one-step lookahead of the heading gradient")
    rhc: RhcConfig = field(default_factory=RhcConfig, metadata={"help": "receding-horizon control (law: rhc)"})

    def validate(self) -> tuple[str, str, Any] | None:
        if self.speed_min_mps > self.speed_max_mps:
            return ("speed_min_mps", f"at most speed_max_mps = {self.speed_max_mps}", self.speed_min_mps)
        if not self.speed_min_mps <= self.speed_nominal_mps <= self.speed_max_mps:
            return ("speed_nominal_mps", f"within [{self.speed_min_mps}, {self.speed_max_mps}]",
                    self.speed_nominal_mps)
        if self.safety_step_s > self.safety_horizon_s:
            return ("safety_step_s", f"at most safety_horizon_s = {self.safety_horizon_s}", self.safety_step_s)
        if self.rhc.replan_s < self.period_s:
            return ("rhc.replan_s", f"at least period_s = {self.period_s}", self.rhc.replan_s)
        if self.rhc.replan_s > self.rhc.horizon_steps * self.rhc.step_s:
            return ("rhc.replan_s", f"at most the horizon, {self.rhc.horizon_steps * self.rhc.step_s:g} s",
                    self.rhc.replan_s)
        if 0.0 < self.rhc.tail_s < self.rhc.tail_step_s:
            return ("rhc.tail_step_s", f"at most tail_s = {self.rhc.tail_s:g} (or tail_s: 0 for no tail)",
                    self.rhc.tail_step_s)
        return None
