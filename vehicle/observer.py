"""Team observer (paper eq. 6; math.md 4.2): every vehicle's copies of its teammates.

Between packets each copy is moved with the vehicle model (``vehicle.dynamics``) under the
command that the centralized law, evaluated on this vehicle's own estimates, gives for
that teammate. A packet from teammate j, stamped ``t_j``, is propagated from ``t_j`` to
now with the commands this vehicle computed for j over that interval, and the copy is
corrected ``q_hat <- q_hat - gamma_o (q_hat - y_tilde)`` (``gamma_o = 1`` resets it). This is
the Luenberger correction ``K = -Gamma_o C^T`` fired only on received components.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from vehicle.config.vehicle_config import ObserverConfig
from vehicle.dynamics import Dynamics, State, propagate
from vehicle.geometry import wrap_pi


@dataclass
class Copy:
    vehicle_id: int
    state: State
    t_s: float
    last_packet_t_s: float | None = None
    source: list[float] | None = None
    source_t_s: float | None = None
    controls: deque[tuple[float, float, float]] = field(default_factory=deque)  # (t_s, speed, yaw rate)


class TeamObserver:
    def __init__(self, cfg: ObserverConfig, dynamics: Dynamics) -> None:
        self.cfg = cfg
        self.dyn = dynamics
        self.copies: dict[int, Copy] = {}
        self.corrections = 0
        self.range_corrections = 0

    def init_copy(self, vehicle_id: int, state: State, t_s: float) -> None:
        self.copies[vehicle_id] = Copy(vehicle_id, state, t_s)

    def advance(self, vehicle_id: int, speed_cmd: float, yaw_rate_cmd: float, t_s: float, duration_s: float) -> None:
        """Apply the command computed at ``t_s`` for ``duration_s`` to the copy, and keep it."""
        c = self.copies[vehicle_id]
        c.controls.append((t_s, speed_cmd, yaw_rate_cmd))
        while c.controls and c.controls[0][0] < t_s - self.cfg.history_s:
            c.controls.popleft()
        c.state = propagate(c.state, speed_cmd, yaw_rate_cmd, duration_s, self.dyn)
        c.t_s = t_s + duration_s

    def replay(self, vehicle_id: int, state: State, t_from_s: float, t_to_s: float) -> State:
        """Propagate a reported state from its stamp to ``t_to_s`` with the stored commands."""
        c = self.copies[vehicle_id]
        t = t_from_s
        ctl = list(c.controls)
        for k, (tk, v, w) in enumerate(ctl):
            t_end = ctl[k + 1][0] if k + 1 < len(ctl) else t_to_s
            if t_end <= t:
                continue
            if tk > t:  # a gap before the first stored command: hold the reported motion
                state = propagate(state, state[3], state[4], tk - t, self.dyn)
                t = tk
            seg = min(t_end, t_to_s) - t
            if seg > 0.0:
                state = propagate(state, v, w, seg, self.dyn)
                t += seg
            if t >= t_to_s:
                break
        if t < t_to_s:
            state = propagate(state, state[3], state[4], t_to_s - t, self.dyn)
        return state

    def correct_range(self, vehicle_id: int, own_n: float, own_e: float, range_m: float) -> bool:
        """A measured range to a teammate (e.g. the modem's one-way travel time): one gradient
        step on ``1/2 (|d| - rho)^2``, ``d = q_hat_j - q_i`` (math.md 4.2). Returns False if
        there is no copy of that teammate yet or the geometry is degenerate."""
        c = self.copies.get(vehicle_id)
        if c is None or not (range_m >= 0.0):
            return False
        n, e, psi, v, w = c.state
        dn, de = n - own_n, e - own_e
        d = (dn * dn + de * de) ** 0.5
        if d < 1e-6:
            return False
        k = self.cfg.range_gain * (d - range_m) / d
        c.state = (n - k * dn, e - k * de, psi, v, w)
        self.range_corrections += 1
        return True

    def correct(self, vehicle_id: int, reported: State, stamp_s: float, now_s: float) -> State:
        """A packet from ``vehicle_id``: returns the corrected copy (also stored)."""
        c = self.copies[vehicle_id]
        y = self.replay(vehicle_id, reported, stamp_s, now_s)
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
        c.t_s = now_s
        c.last_packet_t_s = stamp_s
        self.corrections += 1
        return c.state
