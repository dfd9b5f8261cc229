"""``cotrack benchmark setpoints``: which MAVLink setpoint serves a surge-speed + heading + depth
command best, measured on the real ArduSub SITL (``shared/sitl/ardusub``, speedup 5, a fresh
process and directory per form). The evidence behind ``drivers/autopilot_mavlink/NOTES.md``.

Every form runs the same steps (:mod:`sim_backend.devices.autopilot_mavlink.steps`: hold the
heading at 1 m, a 90 deg heading step for 15 s, 0 -> 1 m/s for 20 s, 1 -> 3 m for 40 s) through
cotrack's driver, which keeps the link (heartbeats, stream rates), sets the form's flight mode
and arms; the form's own messages go out at 5 Hz (autopilot time) from what the step asks for:

* ``posvel+yaw`` (the driver's own, :mod:`drivers.autopilot_mavlink.setpoints`): GUIDED,
  SET_POSITION_TARGET_LOCAL_NED position (a carrot advanced at the velocity) + velocity + yaw;
* ``vel+yaw``: GUIDED, SET_POSITION_TARGET_LOCAL_NED in BODY_NED, velocity (surge; vz from a
  depth P loop, 0.5 /s, at most 0.5 m/s) + yaw;
* ``vel+yaw_rate``: the same with a yaw rate from a heading P loop (1 /s, at most 30 deg/s);
* ``attitude``: GUIDED, SET_ATTITUDE_TARGET (yaw quaternion; thrust 0.5 - 0.25/m x depth error
  as the climb rate); it has no surge;
* ``manual``: ALT_HOLD, MANUAL_CONTROL (x = 1000 x speed open loop, r from a heading P loop,
  15 per deg) with SET_POSITION_TARGET_GLOBAL_INT for the depth (z only, ALT_HOLD's rule);
* ``condition_yaw``: GUIDED, MAV_CMD_CONDITION_YAW and MAV_CMD_DO_CHANGE_SPEED on each change
  (the speed only applies to waypoint navigation; no depth command).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from drivers.autopilot_mavlink import protocol as p
from drivers.mavlink.codec import Message
from hal.linux.clock import HostStopwatch
from sim_backend.devices.autopilot_mavlink.benches import Bench, RealTimeBench, bench_config, sitl_bench
from sim_backend.devices.autopilot_mavlink.sitl import find_ardusub
from sim_backend.devices.autopilot_mavlink.steps import StepResponse, connect, depth_step, heading_step, speed_step

M = mavlink2
SEND_PERIOD_S = 0.2
POS_IGN, ACC_IGN, YAW_IGN, RATE_IGN = 0b111, 0b111000000, 1024, 2048
DEPTH_ONLY_MASK = 0b110111111011  # SET_POSITION_TARGET_GLOBAL_INT: everything ignored but z


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class Ctx:
    bench: Bench
    last: dict[str, float]

    def target(self) -> tuple[float, float, float] | None:
        c = self.bench.cmd
        return None if c is None else (c[0], c[3], c[2])  # speed, heading, depth

    def heading_err(self, heading: float) -> float:
        att = self.bench.driver.attitude
        return _wrap(heading - att.heading_rad) if att is not None and math.isfinite(heading) else 0.0

    def depth_err(self, depth: float) -> float:
        g = self.bench.driver.gpos
        return depth - g.depth_m if g is not None else 0.0


def _vel_yaw(ctx: Ctx, rate: bool) -> list[Message]:
    t = ctx.target()
    if t is None:
        return []
    v, h, z = t
    vz = max(-0.5, min(0.5, 0.5 * ctx.depth_err(z)))
    r = max(-math.radians(30.0), min(math.radians(30.0), ctx.heading_err(h)))
    mask = POS_IGN | ACC_IGN | (YAW_IGN if rate else RATE_IGN)
    return [M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_BODY_NED, mask, 0, 0, 0, v, 0.0, vz,
                                                            0, 0, 0, _wrap(h) if not rate else 0.0, r if rate else 0.0)]


def _attitude(ctx: Ctx) -> list[Message]:
    t = ctx.target()
    if t is None:
        return []
    _v, h, z = t
    q = [math.cos(h / 2.0), 0.0, 0.0, math.sin(h / 2.0)]
    thrust = 0.5 - max(-0.5, min(0.5, 0.25 * ctx.depth_err(z)))
    return [M.MAVLink_set_attitude_target_message(0, 1, 1, 0b00000111, q, 0.0, 0.0, 0.0, thrust)]


def _manual(ctx: Ctx) -> list[Message]:
    t = ctx.target()
    if t is None:
        return []
    v, h, z = t
    r = max(-1000, min(1000, round(15.0 * math.degrees(ctx.heading_err(h)))))
    out = [M.MAVLink_manual_control_message(1, max(-1000, min(1000, round(1000.0 * v))), 0, 500, r, 0)]
    out.append(M.MAVLink_set_position_target_global_int_message(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                                DEPTH_ONLY_MASK, 0, 0, -z, 0, 0, 0, 0, 0, 0, 0, 0))
    return out


def _condition_yaw(ctx: Ctx) -> list[Message]:
    t = ctx.target()
    if t is None:
        return []
    v, h, _z = t
    out: list[Message] = []
    if ctx.last.get("heading") != h:
        ctx.last["heading"] = h
        err = ctx.heading_err(h)
        out.append(p.command_long(1, M.MAV_CMD_CONDITION_YAW, (math.degrees(h % (2 * math.pi)), 0.0,
                                                               1.0 if err >= 0 else -1.0, 0.0)))
    if ctx.last.get("speed") != v and v > 0:
        ctx.last["speed"] = v
        out.append(p.command_long(1, M.MAV_CMD_DO_CHANGE_SPEED, (1.0, v, -1.0, 0.0)))
    return out


@dataclass(frozen=True)
class Form:
    name: str
    mode: str
    send: Callable[[Ctx], list[Message]] | None  # None: the driver's own setpoints


FORMS = (
    Form("posvel+yaw", "GUIDED", None),
    Form("vel+yaw", "GUIDED", lambda c: _vel_yaw(c, rate=False)),
    Form("vel+yaw_rate", "GUIDED", lambda c: _vel_yaw(c, rate=True)),
    Form("attitude", "GUIDED", _attitude),
    Form("manual", "ALT_HOLD", _manual),
    Form("condition_yaw", "GUIDED", _condition_yaw),
)


def measure(form: Form, bench: RealTimeBench) -> dict[str, StepResponse] | str:
    if form.send is not None:
        ctx, send = Ctx(bench, {}), form.send

        def tick() -> None:
            if bench.driver.link_ok and bench.driver.state.value == "run":
                for m in send(ctx):
                    bench.driver.endpoint.send(m)

        bench.sched.every(SEND_PERIOD_S, tick, "form")
    if not connect(bench, 150.0):
        return f"did not connect: {dict(bench.driver.counters)}"
    return {"heading": heading_step(bench), "speed": speed_step(bench), "depth": depth_step(bench)}


def _f(x: float | None, spec: str) -> str:
    return "never" if x is None or not math.isfinite(x) else format(x, spec)


def run(forms: tuple[Form, ...] = FORMS) -> str:
    directory = find_ardusub()
    if directory is None:
        return "setpoint forms: not run: shared/sitl/ardusub/ardusub not found (or set COTRACK_ARDUSUB_DIR)\n"
    lines = ["setpoint forms on the ArduSub SITL (speedup 5; autopilot seconds; 'never': not within the band "
             "at the end of the window)",
             f"{'form':<15}{'mode':<10}{'hdg 5deg s':>11}{'hdg over':>9}{'spd 0.1 s':>10}{'spd err':>9}"
             f"{'dep 0.5m s':>11}{'dep err':>9}{'wall s':>8}{'CPU s':>7}"]
    for form in forms:
        watch = HostStopwatch()
        cpu0 = watch.process_cpu_s()
        bench = sitl_bench(directory, 5.0, bench_config(mode=form.mode, send_setpoints=form.send is None))
        try:
            r = measure(form, bench)
        finally:
            bench.close()
        if isinstance(r, str):
            lines.append(f"{form.name:<15}{form.mode:<10}{r}")
            continue
        h, s, d = r["heading"], r["speed"], r["depth"]
        lines.append(f"{form.name:<15}{form.mode:<10}{_f(h.settle_s, '.1f'):>11}{_f(h.overshoot, '.1f'):>9}"
                     f"{_f(s.settle_s, '.1f'):>10}{_f(s.final_error, '+.3f'):>9}{_f(d.settle_s, '.1f'):>11}"
                     f"{_f(d.final_error, '+.2f'):>9}{watch.elapsed_s():>8.0f}{watch.process_cpu_s() - cpu0:>7.1f}")
    return "\n".join(lines) + "\n"
