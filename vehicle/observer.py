"""Team observer (paper eq. 6; math.md 4.2): every vehicle's copies of its teammates.

Between packets each copy is moved with the vehicle model (``vehicle.dynamics``) under the
command that the centralized law, evaluated on this vehicle's own estimates, gives for
that teammate, in the water current this vehicle estimates for itself (the team is in
the same water). A packet from teammate j, stamped ``t_j``, is propagated from ``t_j`` to
now with the commands this vehicle computed for j over that interval, and the copy is
corrected ``q_hat <- q_hat - gamma_o (q_hat - y_tilde)`` (``gamma_o = 1`` resets it). This is
the Luenberger correction ``K = -Gamma_o C^T`` fired only on received components.

Every copy also carries how far it may be from the teammate: a position standard
deviation (m, per horizontal axis) that is ``copy_std_m`` at the packet's stamp and grows
linearly with the time since (the teammate's law runs on its own estimates and copies, so
its commands drift from the ones predicted here). The growth rate is learnt per teammate
from the packets: each correction measures how far the copy had drifted from the
teammate's report over its age; the rate is a running mean of those drift rates (weight
``1 - GROWTH_DECAY`` for the newest), kept within ``[copy_std_growth_mps,
copy_std_growth_max_mps]`` (a teammate whose commands this vehicle mispredicted keeps a
wider margin for a while; the bound keeps a run of surprises from growing the margins past
what the team can fly with). The control law keeps its
clearance from the copy inflated by that std (``vehicle.control.safety``).

That rate is learnt while the teammate's commands are predictable. A teammate may also turn
where nobody here can predict it: one last reported in transit or search turns onto its
circle at its first bearing, unknown here until its next packet, and one on a track younger
than ``young_track_s`` flies its law on a fresh estimate that every bearing moves (about the
turn from the detection edge onto the circle). For such a copy the safety filter
keeps clear with a std grown at least at ``unpredictable_growth_mps``, about the vehicles' top
speed (``guard_std_m``; the laws plan with the learnt one, which shapes their geometry): the clearance misses of family
seeds 5001-5100 (0.1-9.6 m) all came within 100 s of a first bearing, from copies 30-200 m
off while their learnt stds were 10-70 m.

OWTT ranges are not used here: with ``gamma_o = 1`` the next control step reset the copy
from the same packet, so a range step on the copy changed nothing (issue 7, item 11).
Ranges belong in the navigation filter; the ``range`` topic is still published and logged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from vehicle.config.vehicle_config import ObserverConfig
from vehicle.dynamics import Dynamics, State, propagate
from vehicle.geometry import wrap_pi

GROWTH_DECAY = 0.8  # weight of the previous rate when a packet brings a new drift rate
MIN_AGE_FOR_RATE_S = 5.0  # a correction this soon after the last says little about the rate


@dataclass
class Copy:
    vehicle_id: int
    state: State
    t_s: float
    last_packet_t_s: float | None = None  # stamp of the last packet used
    std_m: float = 0.0  # position std at std_t_s
    std_t_s: float = 0.0
    growth_mps: float = 0.0  # growth rate of that std
    controls: deque[tuple[float, float, float]] = field(default_factory=deque)  # (t_s, speed, yaw rate)
    tracking: bool = False  # the teammate's last packet said it flies the law on a track
    tracking_since_s: float = -math.inf  # stamp of the first packet of that track


def unpredictable(cfg: ObserverConfig, tracking: bool, tracking_since_s: float, t_s: float) -> bool:
    """Whether a vehicle whose last packet said ``tracking`` (on a track since ``tracking_since_s``)
    may turn at ``t_s`` where its teammates cannot predict it (module doc): in transit or search,
    or on a track younger than ``young_track_s``. The observer asks it of its copies, the pilot of
    its self-copy."""
    return not tracking or t_s - tracking_since_s < cfg.young_track_s


def guarded(cfg: ObserverConfig, std_m: float, growth_mps: float, age_s: float,
            is_unpredictable: bool) -> tuple[float, float]:
    """The (std m, growth m/s) the safety filter keeps clear of a copy with (module doc): the
    learnt ``std_m`` and ``growth_mps``, and for an unpredictable teammate at least ``copy_std_m``
    grown at ``unpredictable_growth_mps`` over ``age_s`` since its last packet. The observer
    asks it of its copies, the pilot of its self-copy."""
    if not is_unpredictable:
        return std_m, growth_mps
    return (max(std_m, cfg.copy_std_m + cfg.unpredictable_growth_mps * age_s),
            max(growth_mps, cfg.unpredictable_growth_mps))


class TeamObserver:
    def __init__(self, cfg: ObserverConfig, dynamics: Dynamics) -> None:
        self.cfg = cfg
        self.dyn = dynamics
        self.copies: dict[int, Copy] = {}
        self.corrections = 0

    def init_copy(self, vehicle_id: int, state: State, t_s: float) -> None:
        self.copies[vehicle_id] = Copy(vehicle_id, state, t_s, None, self.cfg.copy_std_m, t_s,
                                       self.cfg.copy_std_growth_mps)

    def note_tracking(self, vehicle_id: int, tracking: bool, stamp_s: float) -> None:
        """Teammate ``vehicle_id``'s packet stamped ``stamp_s`` said whether it flies the law on a track."""
        c = self.copies[vehicle_id]
        if tracking and not c.tracking:
            c.tracking_since_s = stamp_s
        c.tracking = tracking

    def unpredictable(self, vehicle_id: int, t_s: float) -> bool:
        """Whether the teammate may turn at any moment where this vehicle cannot predict it: last
        reported in transit or search (a first bearing turns it onto its circle, unknown here until
        its next packet), or on a track younger than ``young_track_s`` (its law on a fresh estimate
        that every bearing moves)."""
        c = self.copies[vehicle_id]
        return unpredictable(self.cfg, c.tracking, c.tracking_since_s, t_s)

    def pos_std_m(self, vehicle_id: int, t_s: float) -> float:
        """Position std of the copy at ``t_s``, m: ``copy_std_m`` at the last packet's stamp,
        growing linearly with the time since at the learnt rate (the laws plan with it)."""
        c = self.copies[vehicle_id]
        return c.std_m + c.growth_mps * max(0.0, t_s - c.std_t_s)

    def growth_mps(self, vehicle_id: int) -> float:
        """How fast that std grows now, m/s."""
        return self.copies[vehicle_id].growth_mps

    def guard_std_m(self, vehicle_id: int, t_s: float) -> float:
        """The std the safety filter keeps clear with, m: :meth:`pos_std_m`, and for an
        unpredictable teammate at least ``copy_std_m`` grown at ``unpredictable_growth_mps``
        since its last packet (module doc)."""
        return self._guarded(vehicle_id, t_s)[0]

    def guard_growth_mps(self, vehicle_id: int, t_s: float) -> float:
        """How fast that std grows at ``t_s``, m/s."""
        return self._guarded(vehicle_id, t_s)[1]

    def _guarded(self, vehicle_id: int, t_s: float) -> tuple[float, float]:
        c = self.copies[vehicle_id]
        since = c.std_t_s if c.last_packet_t_s is None else c.last_packet_t_s
        return guarded(self.cfg, self.pos_std_m(vehicle_id, t_s), c.growth_mps, max(0.0, t_s - since),
                       self.unpredictable(vehicle_id, t_s))

    def advance(self, vehicle_id: int, speed_cmd: float, yaw_rate_cmd: float, t_s: float, duration_s: float,
                current_n: float = 0.0, current_e: float = 0.0) -> None:
        """Apply the command computed at ``t_s`` for ``duration_s`` to the copy (in the given
        water current, m/s), and keep it."""
        c = self.copies[vehicle_id]
        c.controls.append((t_s, speed_cmd, yaw_rate_cmd))
        while c.controls and c.controls[0][0] < t_s - self.cfg.history_s:
            c.controls.popleft()
        c.state = propagate(c.state, speed_cmd, yaw_rate_cmd, duration_s, self.dyn, current_n, current_e)
        c.t_s = t_s + duration_s

    def replay(self, vehicle_id: int, state: State, t_from_s: float, t_to_s: float,
               current_n: float = 0.0, current_e: float = 0.0) -> State:
        """Propagate a reported state from its stamp to ``t_to_s`` with the stored commands."""
        c = self.copies[vehicle_id]
        cur = (current_n, current_e)
        t = t_from_s
        ctl = list(c.controls)
        for k, (tk, v, w) in enumerate(ctl):
            t_end = ctl[k + 1][0] if k + 1 < len(ctl) else t_to_s
            if t_end <= t:
                continue
            if tk > t:  # a gap before the first stored command: hold the reported motion
                state = propagate(state, state[3], state[4], tk - t, self.dyn, *cur)
                t = tk
            seg = min(t_end, t_to_s) - t
            if seg > 0.0:
                state = propagate(state, v, w, seg, self.dyn, *cur)
                t += seg
            if t >= t_to_s:
                break
        if t < t_to_s:
            state = propagate(state, state[3], state[4], t_to_s - t, self.dyn, *cur)
        return state

    def shift_frame(self, d_n: float, d_e: float) -> None:
        """The own navigation frame moved by (d_n, d_e) m (a GPS fix): the copies, in the
        teammates' dead-reckoning frames, which drift like the own in the same water, move with it."""
        for c in self.copies.values():
            n, e, psi, v, w = c.state
            c.state = (n + d_n, e + d_e, psi, v, w)

    def correct(self, vehicle_id: int, reported: State, stamp_s: float, now_s: float,
                current_n: float = 0.0, current_e: float = 0.0) -> State:
        """A packet from ``vehicle_id``: returns the corrected copy (also stored)."""
        c = self.copies[vehicle_id]
        y = self.replay(vehicle_id, reported, stamp_s, now_s, current_n, current_e)
        g = self.cfg.gain
        old = c.state
        dpsi = wrap_pi(old[2] - y[2])
        c.state = (
            old[0] - g * (old[0] - y[0]),
            old[1] - g * (old[1] - y[1]),
            wrap_pi(old[2] - g * dpsi),
            old[3] - g * (old[3] - y[3]),
            old[4] - g * (old[4] - y[4]),
        )
        # learn how fast this copy drifts: the miss over the age of the information it had
        if c.last_packet_t_s is not None:
            age = now_s - c.last_packet_t_s
            if age >= MIN_AGE_FOR_RATE_S:
                miss = ((old[0] - y[0]) ** 2 + (old[1] - y[1]) ** 2) ** 0.5
                learnt = GROWTH_DECAY * c.growth_mps + (1.0 - GROWTH_DECAY) * miss / age
                c.growth_mps = min(self.cfg.copy_std_growth_max_mps, max(self.cfg.copy_std_growth_mps, learnt))
        # the std after the correction: the packet's (grown to now) blended with the copy's
        std_packet = self.cfg.copy_std_m + c.growth_mps * max(0.0, now_s - stamp_s)
        std_copy = self.pos_std_m(vehicle_id, now_s)
        std_now = (1.0 - g) * std_copy + g * std_packet
        c.t_s = now_s
        c.last_packet_t_s = stamp_s
        c.std_m, c.std_t_s = std_now, now_s
        self.corrections += 1
        return c.state
