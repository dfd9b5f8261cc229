"""The vehicle config: everything one AUV's flight software needs, validated at start-up.

``cotrack config --example`` prints this schema as a commented YAML file. Scenarios embed
the same mapping under their ``vehicle:`` key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vehicle.config.control_config import ControlConfig
from vehicle.config.failsafe_config import FailsafeConfig
from vehicle.config.schema import load_file, param
from vehicle.config.sections import DriverSections
from vehicle.config.service_config import ServiceConfig
from vehicle.estimation.bearing_model import NoiseModel

DEG = math.pi / 180.0
# positions in the local frame stay inside what the state packet carries (+-8192 m,
# vehicle/comms/state_packet.py), with a margin for the vehicles' motion around them
POSITION_LIMIT_M = 8000.0


@dataclass(frozen=True)
class ArrayConfig:
    elements: int = param(8, lo=2, hi=64, help="hydrophones in the uniform linear array")
    snapshots: int = param(16, lo=1, hi=4096, help="snapshots per bearing (K)")
    spacing_m: float = param(0.074, unit="m", lo=0.001, hi=10.0, help="element spacing d")
    design_freq_hz: float = param(10000.0, unit="Hz", lo=10.0, hi=200000.0, help="frequency of the tonal tracked")
    sound_speed_mps: float = param(1480.0, unit="m/s", lo=1300.0, hi=1700.0, help="sound speed at the array")
    floor_std_rad: float = param(0.5 * DEG, unit="rad", lo=0.0, hi=0.5, help="additive bearing std floor (sigma0)")
    eps: float = param(0.03, lo=0.0, hi=1.0, help="endfire regularizer of c(h) = 1/(cos^2 h + eps)")
    snr_ref_db: float = param(-10.0, unit="dB", lo=-60.0, hi=60.0, help="expected SNR per element at r_ref (objective)")
    r_ref_m: float = param(100.0, unit="m", lo=1.0, hi=100000.0, help="reference range of snr_ref_db")
    absorption_db_per_m: float = param(0.0, unit="dB/m", lo=0.0, hi=1.0, help="absorption (fresh water: ~0)")
    tow_length_m: float = param(0.0, unit="m", lo=0.0, hi=1000.0,
                                help="tow cable length: the array's front element trails this far behind the vehicle")
    max_abs_bearing_rad: float = param(75.0 * DEG, unit="rad", lo=0.1, hi=math.pi / 2,
                                       help="bearings nearer endfire than this are skipped (math.md 2.2)")

    def kappa_rad2(self) -> float:
        """kappa = 6/(K M (M^2 - 1) (2 pi d/lambda)^2) (math.md 2.4)."""
        lam = self.sound_speed_mps / self.design_freq_hz
        M = self.elements
        return 6.0 / (self.snapshots * M * (M * M - 1) * (2.0 * math.pi * self.spacing_m / lam) ** 2)

    def noise_model(self) -> NoiseModel:
        return NoiseModel(
            sigma0_rad2=self.floor_std_rad**2, kappa_rad2=self.kappa_rad2(), eps=self.eps,
            snr_ref_db=self.snr_ref_db, r_ref_m=self.r_ref_m, absorption_db_per_m=self.absorption_db_per_m,
            elements=self.elements, low_snr_correction=True,
        )


@dataclass(frozen=True)
class TrackerConfig:
    variant: str = param("robust", choices=("robust", "newton", "paper_literal", "ekf"),
                         help="GEKF update (paper eq. 4; math.md 1.4)")
    noise_source: str = param("measured", choices=("measured", "range_model"),
                              help="sigma from the measured SNR, or from the range law g(r) (math.md 2.5)")
    angular_variance_info: bool = param(False, help="keep the angular part of grad sigma in the GEKF (paper eq. 4); "
                                                    "false: only the radial part (math.md 3.3: the angular part is "
                                                    "not in the array data; chosen by cotrack benchmark estimator)")
    source_model: str = param("random_walk", choices=("random_walk", "constant_velocity", "auto"),
                              help="source motion: random walk, constant velocity, or auto (both run; the one "
                                   "whose recent bearings are likelier is reported)")
    bearing_correlation_s: float = param(2.0, unit="s", lo=0.0, hi=3600.0,
                                         help="assumed correlation time of the bearing errors (AR(1)): each bearing "
                                              "counts for (1 - a)/(1 + a) of a white one, a = exp(-dt/tau); 0: white")
    sound_speed_std_mps: float = param(20.0, unit="m/s", lo=0.0, hi=200.0,
                                       help="uncertainty of the sound speed the beamformer steers with: a bearing's "
                                            "variance grows by (std/c tan h)^2 (a scale error on sin h)")
    sound_speed_nominal_mps: float = param(1480.0, unit="m/s", lo=1300.0, hi=1700.0,
                                           help="the c that std is relative to")
    nav_uncertainty: bool = param(True, help="the growth of the own position's variance (navigation) adds to the "
                                             "source's: the estimate is relative to the own position")
    initial_range_m: float = param(150.0, unit="m", lo=1.0, hi=10000.0, help="range guess at the first bearing")
    initial_range_std_m: float = param(80.0, unit="m", lo=1.0, hi=10000.0, help="its standard deviation")
    initial_cross_std_m: float = param(10.0, unit="m", lo=0.1, hi=10000.0, help="cross-range std at the first bearing")
    process_noise_m2_per_s: float = param(0.02, unit="m2/s", lo=0.0, hi=100.0,
                                          help="random-walk drift of the source per axis")
    cv_process_noise_m2_per_s3: float = param(2e-4, unit="m2/s3", lo=0.0, hi=100.0,
                                              help="constant velocity: white-noise acceleration per axis (math.md 6.2)")
    initial_velocity_std_mps: float = param(0.25, unit="m/s", lo=0.001, hi=20.0,
                                            help="constant velocity: velocity std when the velocity is released")
    cv_release_pos_std_m: float = param(10.0, unit="m", lo=0.1, hi=10000.0,
                                        help="constant velocity: the velocity is held at 0 until the position "
                                             "std (sqrt of the trace) is below this")
    cv_hold_velocity_std_mps: float = param(0.1, unit="m/s", lo=0.001, hi=20.0,
                                            help="constant velocity: the velocity std while held (the filter is "
                                                 "then a random walk of this squared per second)")
    model_window_s: float = param(120.0, unit="s", lo=1.0, hi=86400.0,
                                  help="auto: half-life of the models' bearing log-likelihood comparison")
    model_switch_llr: float = param(6.0, lo=0.1, hi=1e6,
                                    help="auto: log-likelihood lead that switches the reported model")
    resolve_llr: float = param(12.0, lo=0.5, hi=1000.0,
                               help="log-likelihood ratio that resolves the port/starboard ambiguity")
    llr_cap: float = param(40.0, lo=1.0, hi=1e6, help="bound on the mirror log-likelihood ratio (allows reversal)")
    lost_after_s: float = param(600.0, unit="s", lo=0.0, hi=86400.0,
                                help="tracking with no usable own bearing for this long (the array running), "
                                     "the track is lost: the estimate is dropped and the vehicle searches or "
                                     "joins (0: never)")
    converged_max_std_m: float = param(10.0, unit="m", lo=0.0, hi=1000.0,
                                       help="the two mirror hypotheses within one sigma of each other, each with a "
                                            "position std below this, resolve the side as 'converged' (0: never)")
    min_updates_to_resolve: int = param(10, lo=1, hi=1000, help="bearings before the ambiguity may be resolved")
    resolve_min_turn_rad: float = param(30.0 * DEG, unit="rad", lo=0.0, hi=math.pi,
                                        help="heading change since the first bearing needed to resolve it by turns")
    fusion_gate_sigma: float = param(3.0, lo=0.5, hi=100.0, help="teammate estimates farther than this are dropped")
    fusion: str = param("ci", choices=("ci", "paper", "information"),
                        help="teammate estimates: covariance intersection, the paper's mean (eq. 5), or the "
                             "information sum (double counts correlated estimates)")
    unresolved_fusion_max_std_m: float = param(20.0, unit="m", lo=0.0, hi=10000.0,
                                               help="a teammate estimate whose side is unresolved is fused only "
                                                    "into an own estimate with a position std below this")
    ci_criterion: str = param("det", choices=("det", "trace"), help="covariance intersection minimizes det or trace")
    gate_reset_count: int = param(10, lo=1, hi=10000,
                                  help="after this many gated bearings in a row the covariance is inflated")
    restart_after_resets: int = param(3, lo=1, hi=1000,
                                      help="covariance inflations after which the tracker starts over")
    adopt_nll_margin: float = param(10.0, lo=0.0, hi=1e6,
                                    help="a gated-out teammate estimate that explains the own recent bearings "
                                         "better by this much negative log-likelihood replaces the own")
    bearing_memory: int = param(30, lo=1, hi=10000, help="recent bearings kept for that test")
    stale_estimate_s: float = param(60.0, unit="s", lo=1.0, hi=86400.0,
                                    help="with no own bearing for this long, a gated-out resolved teammate "
                                         "estimate replaces the own")
    min_range_m: float = param(3.0, unit="m", lo=0.0, hi=1000.0, help="estimates nearer the array are rejected")


@dataclass(frozen=True)
class ObserverConfig:
    gain: float = param(1.0, lo=0.01, hi=1.0, help="correction gain T Gamma_o in (0, 1]; 1 resets the copy")
    history_s: float = param(600.0, unit="s", lo=1.0, hi=86400.0, help="controls kept to propagate late packets")
    copy_std_m: float = param(3.0, unit="m", lo=0.0, hi=1000.0,
                              help="position std of a teammate copy at the stamp of its packet")
    copy_std_growth_mps: float = param(0.15, unit="m/s", lo=0.0, hi=10.0,
                                       help="least growth of that std per second since the packet (the observer "
                                            "learns a larger one from the packets)")
    copy_std_growth_max_mps: float = param(0.4, unit="m/s", lo=0.0, hi=10.0,
                                           help="most growth of that std the observer learns")
    unpredictable_growth_mps: float = param(
        1.5, unit="m/s", lo=0.0, hi=10.0,
        help="least growth of the std of a copy whose teammate may turn at any moment where this vehicle cannot "
             "predict it: last reported in transit or search (its first bearing turns it onto its circle) or tracking "
             "for less than young_track_s (its law on a fresh estimate); about the vehicles' top speed")
    young_track_s: float = param(120.0, unit="s", lo=0.0, hi=3600.0,
                                 help="a teammate's track is this long unpredictable after it first reports tracking "
                                      "(the turn from the detection edge onto the circle)")


@dataclass(frozen=True)
class CommsConfig:
    interval_s: float = param(20.0, unit="s", lo=1.0, hi=3600.0, help="each vehicle sends once per interval (TDMA)")
    max_packet_age_s: float = param(120.0, unit="s", lo=1.0, hi=3600.0, help="older packets are ignored")
    team_id: int = param(1, lo=0, hi=65535, help="team id bound into every packet's authentication tag")
    authenticate: bool = param(True, help="authenticate every packet with the team key (HMAC tag); a vehicle "
                                          "refuses to start without a key unless this is false")
    key_file: str = param("", help="team key file (best an absolute path; a relative one is taken from the "
                                   "process's working directory): 64 hex digits (32 bytes), one optional newline, "
                                   "not readable by other users; make one with 'cotrack keygen FILE' and give every "
                                   "vehicle a copy (the simulation writes its own for each run)")
    replay_window_s: float = param(120.0, unit="s", lo=1.0, hi=3600.0,
                                   help="packets stamped farther than this from the own clock are refused")
    sound_speed_mps: float = param(1480.0, unit="m/s", lo=1300.0, hi=1700.0,
                                   help="assumed sound speed for one-way travel-time ranging (the navigation's "
                                        "prior when it estimates it: navigation.sound_speed)")

    def validate(self) -> tuple[str, str, Any] | None:
        if not self.authenticate and self.key_file:
            return ("key_file", "no key file when authenticate is false (set one or the other)", self.key_file)
        return None


@dataclass(frozen=True)
class MissionConfig:
    transit_heading_rad: float = param(0.0, unit="rad", lo=-2 * math.pi, hi=2 * math.pi,
                                       help="straight-line heading until the first usable bearing (own or a "
                                            "teammate's) or transit_max_s")
    transit_speed_mps: float = param(1.2, unit="m/s", lo=0.0, hi=5.0, help="transit speed")
    max_duration_s: float = param(1800.0, unit="s", lo=1.0, hi=86400.0, help="the mission ends after this")
    region_center_n_m: float = param(0.0, unit="m", lo=-POSITION_LIMIT_M, hi=POSITION_LIMIT_M,
                                     help="operating region: circle centre, north")
    region_center_e_m: float = param(0.0, unit="m", lo=-POSITION_LIMIT_M, hi=POSITION_LIMIT_M,
                                     help="operating region: circle centre, east")
    region_radius_m: float = param(2000.0, unit="m", lo=1.0, hi=1e6, help="operating region radius")
    operating_depth_m: float = param(2.0, unit="m", lo=0.0, hi=500.0, help="depth while tracking")
    surface_every_s: float = param(1200.0, unit="s", lo=0.0, hi=86400.0,
                                   help="surface for a GPS fix this often (0: never); a backstop to surface_nav_std_m")
    surface_for_s: float = param(30.0, unit="s", lo=1.0, hi=3600.0, help="time at the surface per fix")
    surface_start_s: float = param(120.0, unit="s", lo=0.0, hi=86400.0,
                                   help="stay at the surface this long after the start (GPS while moving: "
                                        "the position, and the current from the track)")
    surface_nav_std_m: float = param(10.0, unit="m", lo=0.0, hi=1e5,
                                     help="surface for GPS when the navigation std (major axis) exceeds this "
                                          "(0: never)")
    surface_gps_s: float = param(10.0, unit="s", lo=1.0, hi=3600.0,
                                 help="... and stay up for this long with GPS, until the std is below half of it")
    surface_timeout_s: float = param(180.0, unit="s", lo=10.0, hi=86400.0,
                                     help="... giving up (and diving for as long again) if no fix comes in this time")
    transit_max_s: float = param(300.0, unit="s", lo=0.0, hi=86400.0,
                                 help="with no detection in the team after this much transit, or once the transit "
                                      "line runs away from the region's centre, search (0: never)")
    search_speed_mps: float = param(1.5, unit="m/s", lo=0.1, hi=5.0, help="search speed")
    search_spacing_m: float = param(300.0, unit="m", lo=10.0, hi=1e5,
                                    help="search: spacing of the expanding squares (below twice the detection range)")
    search_radius_m: float = param(1200.0, unit="m", lo=10.0, hi=1e6,
                                   help="search: half-width of the largest square around the region centre "
                                        "(kept inside the operating region)")
    join_stale_s: float = param(240.0, unit="s", lo=1.0, hi=86400.0,
                                help="a vehicle joining a teammate's track searches again when no resolved "
                                     "teammate estimate has arrived for this long")
    team_wait_s: float = param(120.0, unit="s", lo=0.0, hi=86400.0,
                               help="transit (the team's parallel lines) ends for nothing else until a packet has "
                                    "come from every teammate, or this long after the start: a vehicle that "
                                    "turns for its first bearing cannot keep clear of a teammate it has no copy of")
    wait_for_start: bool = param(False, help="stay in wait (stopped at the surface) until a ground station sends "
                                             "MAV_CMD_MISSION_START (the gcs_command topic; devices.telemetry)")


@dataclass(frozen=True)
class NavigationConfig:
    """The navigation filter (``vehicle/navigation/``): an EKF on (north, east, current north,
    current east, sound speed) driven by compass and speed through the water, corrected by GPS
    fixes and OWTT ranges."""

    period_s: float = param(0.5, unit="s", lo=0.01, hi=10.0, help="dead-reckoning (filter prediction) period")
    speed_std_mps: float = param(0.03, unit="m/s", lo=0.0, hi=5.0,
                                 help="error of the speed through the water (propeller model or log)")
    heading_std_rad: float = param(1.0 * DEG, unit="rad", lo=0.0, hi=1.0, help="error of the compass heading")
    dr_error_time_s: float = param(10.0, unit="s", lo=0.0, hi=86400.0,
                                   help="correlation time of those errors (how fast they stop averaging out)")
    current_prior_std_mps: float = param(0.3, unit="m/s", lo=0.0, hi=5.0,
                                         help="std of the water current (per axis) before the first estimate")
    current_change_mps_per_h: float = param(0.05, unit="m/s", lo=0.0, hi=10.0,
                                            help="how much the current may change in an hour (1 std, per axis)")
    max_current_mps: float = param(1.0, unit="m/s", lo=0.0, hi=5.0, help="bound on the current estimate")
    gps_uere_m: float = param(2.0, unit="m", lo=0.01, hi=100.0,
                              help="GPS horizontal error per axis at HDOP 1 (std of a fix = hdop * this)")
    gps_gate_probability: float = param(0.999, lo=0.5, hi=0.999999,
                                        help="chi-square gate on a fix's innovation (2 dof)")
    gps_reset_after: int = param(5, lo=1, hi=1000,
                                 help="after this many gated fixes in a row the position is reset to the next fix")
    use_ranges: bool = param(True, help="OWTT ranges to teammates and the topside node correct the position")
    range_gate_probability: float = param(0.999, lo=0.5, hi=0.999999,
                                          help="chi-square gate on a range's innovation (1 dof)")
    max_range_m: float = param(5000.0, unit="m", lo=1.0, hi=1e5, help="ranges beyond this are refused")
    max_sender_std_m: float = param(200.0, unit="m", lo=0.1, hi=1e5,
                                    help="ranges to a node less sure of its own position than this are skipped")
    teammate_fusion: str = param("split_ci", choices=("split_ci", "independent"),
                                 help="ranges to a submerged teammate, whose position error may be correlated "
                                      "with the own (a common current, earlier ranges): split covariance "
                                      "intersection, or treated as independent (overconfident; for comparison)")
    sound_speed: str = param("estimated", choices=("estimated", "fixed"),
                             help="estimated: in the filter state, learnt from ranges to nodes that know "
                                  "their position (topside, surfaced teammates); fixed: comms.sound_speed_mps")
    sound_speed_std_mps: float = param(20.0, unit="m/s", lo=0.0, hi=200.0,
                                       help="std of comms.sound_speed_mps (the prior of the estimate)")
    history_s: float = param(60.0, unit="s", lo=1.0, hi=3600.0,
                             help="own dead reckoning kept to place a late measurement at its time")


@dataclass(frozen=True)
class DynamicsConfig:
    speed_tau_s: float = param(3.0, unit="s", lo=0.01, hi=600.0, help="speed response time constant")
    yaw_tau_s: float = param(1.5, unit="s", lo=0.01, hi=600.0, help="yaw-rate response time constant")
    substep_s: float = param(0.2, unit="s", lo=0.001, hi=10.0, help="integration substep of the model")


@dataclass(frozen=True)
class DevicesConfig:
    """Device URIs (design.md, Devices). Empty: the device is not used (in simulation its
    data then arrives at topic level)."""

    modem: str = param("", help="WHOI Micromodem, e.g. serial:///dev/micromodem?baud=19200 or sim://v1/modem")
    array: str = param("", help="towed array data stream, e.g. udp://0.0.0.0:5601")
    array_control: str = param("", help="towed array control channel, e.g. tcp://192.168.2.20:5600")
    gps: str = param("", help="GPS receiver, e.g. serial:///dev/auv/gps?baud=9600")
    compass: str = param("", help="compass, e.g. serial:///dev/auv/compass?baud=19200")
    autopilot: str = param("", help="autopilot (MAVLink), e.g. udp://0.0.0.0:14550")
    telemetry: str = param("", help="ground-station telemetry (MAVLink 2 over UDP): udp://HOST:14550 sends to a "
                                    "ground station listening there, udpin://0.0.0.0:14550 listens for one; "
                                    "empty: off")
    wait_s: float = param(0.0, unit="s", lo=0.0, hi=86400.0,
                          help="cotrack run: a device missing at start is waited for this long (its driver "
                               "connects when it appears); 0: a missing device is an error at once")


@dataclass(frozen=True)
class VehicleConfig:
    """One AUV. ``id`` is its modem address; ``team`` lists every vehicle's id (own included)."""

    id: int = param(1, lo=1, hi=31, help="this vehicle's id (modem address)")
    role: str = param("auv", choices=("auv", "topside"),
                      help="auv: the tracking vehicle; topside: the support boat (GPS and modem, no array, "
                           "no controller), broadcasting its position in its TDMA slot")
    team: list[int] = param([1, 2], help="ids of every vehicle in the team, own included")
    datum_lat_deg: float = param(37.0622, unit="deg", lo=-90.0, hi=90.0, help="local NED datum latitude")
    datum_lon_deg: float = param(-80.6190, unit="deg", lo=-180.0, hi=180.0, help="local NED datum longitude")
    array: ArrayConfig = field(default_factory=ArrayConfig, metadata={"help": "towed array"})
    tracker: TrackerConfig = field(default_factory=TrackerConfig, metadata={"help": "source tracker (GEKF)"})
    control: ControlConfig = field(default_factory=ControlConfig, metadata={"help": "control law and safety margins"})
    observer: ObserverConfig = field(default_factory=ObserverConfig, metadata={"help": "team observer (eq. 6)"})
    comms: CommsConfig = field(default_factory=CommsConfig, metadata={"help": "state packets"})
    mission: MissionConfig = field(default_factory=MissionConfig, metadata={"help": "mission"})
    navigation: NavigationConfig = field(default_factory=NavigationConfig, metadata={"help": "navigation"})
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig,
                                     metadata={"help": "motion model (observer copies)"})
    devices: DevicesConfig = field(default_factory=DevicesConfig, metadata={"help": "device URIs"})
    drivers: DriverSections = field(default_factory=DriverSections,
                                    metadata={"help": "settings of each device's driver (one section per driver kind)"})
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig, metadata={"help": "failsafes"})
    service: ServiceConfig = field(default_factory=ServiceConfig,
                                   metadata={"help": "cotrack run: clock, run directory, stop, persistence"})

    def validate(self) -> tuple[str, str, Any] | None:
        if self.id not in self.team:
            return ("team", f"a list that contains this vehicle's id {self.id}", self.team)
        if len(set(self.team)) != len(self.team):
            return ("team", "distinct ids", self.team)
        return None


def load_vehicle_config(path: str | Path) -> VehicleConfig:
    """A vehicle's config file. It must set ``id`` itself: the default (1) is there for the
    example and for scenarios, and two vehicles started on an empty file would both be 1."""
    return load_file(VehicleConfig, path, required=("id",))
