"""The onboard process (issue 10): one vehicle on the Linux HAL.

Start: the devices are checked (:mod:`.devicecheck`), the persisted state is loaded
(:mod:`.persist`), the clock is a :class:`~hal.linux.clock.LoopClock` (mission time resumed,
paced on a bench), the run directory opened (:mod:`.rundir`), the drivers and the node built by
the composition root (``vehicle/main.py``) on the same scheduler as in simulation, and
``READY=1`` sent. The loop (:class:`~hal.linux.loop.Loop`) then waits in ``selectors`` on the
drivers' descriptors until the next deadline; a readable descriptor runs its driver's poll at
once (marked ``wake`` in the raw log for replay).

After every frame: the log is flushed, a UTC step is looked for (``clock`` topic and an event),
task exceptions and log reports become ``event`` messages; after every wait the systemd
watchdog is pinged (at half ``WATCHDOG_USEC``). Every ``persist_period_s`` the mission state
is saved; every ``status_period_s`` a ``STATUS=`` line and an ``event`` say how it goes.

Stop: SIGTERM or SIGINT (or ``--duration``) commands ``service.stop_action`` through the
failsafe, keeps the loop running ``stop_grace_s`` so the drivers send it, then closes the
drivers, saves the state, sends ``STOPPING=1``, flushes and closes the logs: exit status 0.
A device still missing ``devices.wait_s`` after start stops the process with status 2.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from hal.hal import Hal
from hal.linux.clock import LoopClock
from hal.linux.devices import LinuxDevices, check_present
from hal.linux.loop import Loop, Watch
from hal.linux.notify import Notifier
from hal.rng import RngFactory
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.config.errors import Described
from vehicle.config.schema import ConfigError
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.main import build_vehicle
from vehicle.node import VehicleNode
from vehicle.onboard import persist
from vehicle.onboard.devicecheck import missing_devices
from vehicle.onboard.recording import RecordingDevices, device_names
from vehicle.onboard.rundir import RunLog, choose_run_dir, copy_config, prune_runs, write_run_info
from vehicle.scheduler import Scheduler

EXIT_OK, EXIT_USAGE = 0, 2
LATE_WARN_S, LATE_CLEAR_S = 5.0, 1.0  # mission s behind the clock: warned once, then cleared


def _with_tlog(cfg: VehicleConfig, run_dir: Path) -> VehicleConfig:
    """With ground-station telemetry on and no tlog configured, the telemetry driver writes the
    MAVLink tlog of everything it sends and receives to ``RUN_DIR/telemetry.tlog``."""
    section: Any = cfg.drivers.get("telemetry")
    wanted = bool(cfg.devices.telemetry) and section is not None and hasattr(section, "tlog_path")
    if not wanted or section.tlog_path:
        return cfg
    run_dir.mkdir(parents=True, exist_ok=True)
    tlog = dataclasses.replace(section, tlog_path=str(run_dir / "telemetry.tlog"))
    return dataclasses.replace(cfg, drivers=cfg.drivers.replace("telemetry", tlog))


class Service:
    def __init__(self, cfg: VehicleConfig, config_path: Path, run_dir: str = "", state_dir: str = "",
                 duration_s: float = 0.0, notifier: Notifier | None = None) -> None:
        sc = cfg.service
        self.cfg, self.sc = cfg, sc
        self.config_path = config_path
        self.notifier = notifier or Notifier()
        self.duration_s = duration_s
        self.exit_code = EXIT_OK
        self.stop_reason = ""
        self.stop_at_s: float | None = None
        self._signal: str = ""
        self._wake_frame_s, self._wake_index = -1.0, 0
        self._late = False
        # a stop asked for while the drivers are being built is carried out as soon as the loop runs
        self._old_handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        self.missing = missing_devices(cfg)
        if self.missing and cfg.devices.wait_s <= 0.0:
            m = self.missing[0]
            raise ConfigError(str(config_path), m.key, "a device that is there (or devices.wait_s > 0)",
                              Described(f"{m.uri}: {m.why}"))
        self.state_dir = Path(state_dir or sc.state_dir)
        self.state_path = self.state_dir / f"state-v{cfg.id}.json"
        probe = LoopClock(sc.pace, sc.utc_epoch_s or None)
        state, self.resume_note = (None, "resume switched off")
        if sc.resume:
            state, self.resume_note = persist.load(self.state_path, cfg, probe.utc_s(), sc.resume_max_age_s)
        t0 = max(0.0, probe.utc_s() - float(state["mission_start_utc_s"])) if state else 0.0
        self.clock = clock = LoopClock(sc.pace, probe.utc_epoch_s, t0)
        runs_dir = Path(sc.runs_dir) if sc.runs_dir else self.state_dir / "runs"
        self.pruned = prune_runs(runs_dir, sc.runs_max_mb * 1e6)
        self.run_dir = choose_run_dir(runs_dir, run_dir or sc.run_dir, cfg.id, clock.utc_s())
        cfg = self.cfg = _with_tlog(cfg, self.run_dir)
        self.log = RunLog(self.run_dir, sc.csv_topics, sc.min_free_mb)
        copy_config(config_path, self.run_dir)
        self.bus = bus = Bus(f"v{cfg.id}", clock, self.log)
        self.sched = Scheduler(bus, strict=False)
        seed = int.from_bytes(os.urandom(4), "big") & 0x7FFFFFFF
        self.devices = RecordingDevices(LinuxDevices(), bus, device_names(cfg.devices))
        self.hal = Hal(clock, RngFactory(seed), self.devices)
        self.vehicle = build_vehicle(cfg, self.hal, bus, self.sched, str(config_path))
        self.node = self.vehicle.node
        self.resumed = state is not None
        if state is not None and isinstance(self.node, VehicleNode):
            persist.resume(self.node, state, self.resume_note)
            persist.save(self.run_dir / "resumed-state.json", state)  # what a replay of this run starts from
        self.start_s = clock.now_s()
        self.info: dict[str, Any] = {
            "vehicle_id": cfg.id, "config": str(config_path), "pid": os.getpid(), "host": socket.gethostname(),
            "profile": sc.profile, "pace": sc.pace, "utc_epoch_s": clock.utc_epoch_s, "t0_s": t0,
            "utc_offset_s": clock.utc_offset_s, "started_utc_s": clock.utc_s(), "resumed": self.resumed,
            "resume": self.resume_note, "seed": seed, "state_file": str(self.state_path),
            "devices": {k: v for k, v in vars(cfg.devices).items() if isinstance(v, str) and v},
        }
        write_run_info(self.run_dir, self.info)
        self.loop = Loop(self.sched, clock)
        for drv in self.vehicle.drivers.values():
            self.loop.watch(Watch(drv.name, drv.filenos, self._ready_callback(drv), self._progress(drv)))
        self.sched.every(sc.persist_period_s, self._persist, "service.persist", phase_s=sc.persist_period_s)
        self.sched.every(sc.status_period_s, self._status, "service.status", phase_s=min(1.0, sc.status_period_s))
        self.sched.every(sc.disk_check_period_s, self._check_disk, "service.disk")
        if self.missing:
            self.sched.every(min(1.0, cfg.devices.wait_s), self._check_waited, "service.wait_devices",
                             phase_s=min(1.0, cfg.devices.wait_s))
        self.loop.after_frame.append(self._after_frame)
        self.loop.after_frame.append(self.notifier.watchdog)  # a loop busy with frames is alive too
        self.loop.after_wait.append(self.notifier.watchdog)

    # ------------------------------------------------------------------ events
    def event(self, level: str, component: str, text: str) -> None:
        self.bus.publish(T.EVENT, T.ServiceEvent(self.clock.now_s(), level, component, text))
        if level != "debug":
            print(f"cotrack run: v{self.cfg.id}: {level}: {component}: {text}", file=sys.stderr, flush=True)

    def _ready_callback(self, drv: Any) -> Any:
        def ready() -> None:
            # A ready poll is bracketed by ``wake`` and ``woke`` marks on each of the driver's raw logs,
            # with its place among the frame's ready polls (one hex byte): a replay polls the drivers
            # of one frame in the same order (their topics overlap) and gives this poll exactly the
            # bytes read between the marks (a periodic poll of the same frame reads what comes after).
            now = self.clock.now_s()
            self._wake_index = self._wake_index + 1 if now == self._wake_frame_s else 0
            self._wake_frame_s = now
            mark = f"{min(self._wake_index, 255):02x}"
            links = self.devices.links_of(drv.name)
            for name in links:
                self.bus.publish(T.RAW, T.RawBytes(now, name, "wake", mark))
            try:
                getattr(drv, "safe_poll", drv.poll)()  # the drivers' own exception guard (drivers/base.py)
            except Exception as exc:  # a driver bug must not stop the vehicle (its periodic poll goes on)
                self.sched.errors.append(f"driver.{drv.name} (ready): {exc!r}")
            for name in links:
                self.bus.publish(T.RAW, T.RawBytes(now, name, "woke", mark))
        return ready

    @staticmethod
    def _progress(drv: Any) -> Any:
        return lambda: drv.rx_bytes + sum(drv.counters.values())

    # ------------------------------------------------------------------ periodic
    def _after_frame(self) -> None:
        step = self.clock.check_step()
        if step:
            self.bus.publish(T.CLOCK, T.ClockInfo(self.clock.now_s(), self.clock.utc_offset_s, self.clock.pace, step))
            self.event("warning", "clock", f"UTC stepped by {step:+.3f} s; mission time unaffected")
        while self.sched.errors:
            self.event("error", "scheduler", self.sched.errors.pop(0).strip().splitlines()[-1][:500])
        while self.log.reports:
            level, text = self.log.reports.pop(0)
            self.event(level, "log", text)
        self._check_late()
        self.log.flush()

    def _check_late(self) -> None:
        """A loop short of CPU runs its deadlines late, its mission time behind the (paced) clock:
        the devices' times (GPS UTC, arrivals) then look that far ahead. Said once per spell."""
        lag_s = self.loop.stats.lag_s
        if not self._late and lag_s > LATE_WARN_S:
            self._late = True
            self.event("warning", "service", f"the loop runs {lag_s:.1f} s behind its deadlines (short of CPU at "
                                             f"pace {self.clock.pace:g}?): device times look that far ahead")
        elif self._late and lag_s < LATE_CLEAR_S:
            self._late = False
            self.event("info", "service", f"the loop has caught up (the most it was behind: "
                                          f"{self.loop.stats.max_lag_s:.1f} s)")

    def _persist(self) -> None:
        try:
            if isinstance(self.node, VehicleNode):  # a topside node has no mission state to resume
                persist.save(self.state_path, persist.snapshot(self.node))
        except OSError as exc:
            self.event("error", "persist", f"{self.state_path}: {exc.strerror or exc}")

    def _status(self) -> None:
        node = self.node
        nav = self.bus.latest(T.NAV)
        where = f"nav {nav.source} std {nav.pos_std_m:.0f} m" if nav else "no navigation"
        states = ", ".join(f"{d.name} {d.state.value}" for d in self.vehicle.drivers.values())
        if isinstance(node, VehicleNode):
            text = (f"v{self.cfg.id} {node.mission.phase}: {where}; {node.tracker.updates} bearings used, "
                    f"{node.link.received} packets in, {node.link.sent} out; devices: {states or 'none'}; "
                    f"failsafe: {node.failsafe.summary()}")
        else:
            text = (f"topside {self.cfg.id}: {where}; {node.link.received} packets in, {node.link.sent} out; "
                    f"devices: {states or 'none'}")
        self.notifier.status(text)
        self.bus.publish(T.EVENT, T.ServiceEvent(self.clock.now_s(), "info", "status", text))
        self.bus.publish(T.HEALTH, self.log.health(self.clock.now_s()))

    def _check_disk(self) -> None:
        self.log.check_disk()

    def _check_waited(self) -> None:
        """Devices missing at start: say when one appears (its driver connects on its own);
        ``devices.wait_s`` after start, a device still missing stops the process (status 2)."""
        if not self.missing:
            return
        still = [m for m in self.missing if check_present(m.uri) is not None]
        for m in self.missing:
            if m not in still:
                self.event("info", "devices", f"{m.key}: {m.uri} appeared")
        self.missing = still
        if still and self.clock.now_s() - self.start_s >= self.cfg.devices.wait_s and not self.stop_reason:
            for m in still:
                self.event("error", "devices", f"{self.config_path}: {m.key}: {m.uri} did not appear within "
                                               f"devices.wait_s = {self.cfg.devices.wait_s:g} s ({m.why})")
            self.exit_code = EXIT_USAGE
            self.begin_stop("device missing")

    # ------------------------------------------------------------------ stop
    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self._signal = signal.Signals(signum).name

    def begin_stop(self, reason: str) -> None:
        if self.stop_reason:
            return
        self.stop_reason = reason
        self.info["stop_t_s"] = self.clock.now_s()  # the last frame before the stop (a replay ends there)
        # the stop's frame: now, but never past a deadline not yet run (a poll's tick passed in a
        # frame is taken as seen, and that poll, left with a due tick behind it, would never run
        # again: no driver would send the stop, and the loop would spin on that deadline)
        self.clock.set_frame(min(self.clock.real_now_s(), self.sched.next_deadline_s()))
        if isinstance(self.node, VehicleNode):  # a topside node commands nothing: it only stops
            fs = self.node.failsafe
            fs.request_stop(self.sc.stop_action)
            last = self.bus.latest(T.COMMAND)
            cmd = T.Command(self.clock.now_s(), 0.0, 0.0, last.depth_m if last else 0.0, self.node.mission.phase)
            self.bus.publish(T.COMMAND, fs.filter(cmd))
        self.stop_at_s = self.clock.now_s() + self.sc.stop_grace_s
        self.event("info", "service", f"stopping ({reason}): {self.sc.stop_action}")
        self.notifier.stopping(f"stopping ({reason})")
        self.log.flush()

    def _until(self) -> bool:
        if self._signal and not self.stop_reason:
            self.begin_stop(self._signal)
        if self.duration_s > 0 and not self.stop_reason and self.clock.real_now_s() - self.start_s >= self.duration_s:
            self.begin_stop("duration")
        return self.stop_at_s is not None and self.clock.real_now_s() >= self.stop_at_s

    def run(self) -> int:
        rfd, wfd = os.pipe()
        os.set_blocking(wfd, False)
        old_wakeup = signal.set_wakeup_fd(wfd)
        self.loop.wakeup_fd(rfd)
        clock = self.clock
        self.bus.publish(T.CLOCK, T.ClockInfo(clock.now_s(), clock.utc_offset_s, clock.pace, 0.0))
        self.event("info", "service", f"started: run directory {self.run_dir}; {self.resume_note}")
        for gone in self.pruned:
            self.event("info", "service", f"deleted the old run directory {gone} (service.runs_max_mb)")
        for m in self.missing:
            self.event("warning", "devices", f"{m.key}: {m.uri}: {m.why}; waiting up to {self.cfg.devices.wait_s:g} s")
        self.log.flush()
        self.notifier.ready(f"v{self.cfg.id} running, run directory {self.run_dir}")
        try:
            self.loop.run(self._until)
        finally:
            signal.set_wakeup_fd(old_wakeup)
            for s, h in self._old_handlers.items():
                signal.signal(s, h)
            os.close(rfd)
            os.close(wfd)
            self._finish()
        return self.exit_code

    def _finish(self) -> None:
        for drv in self.vehicle.drivers.values():
            try:
                drv.close()
            except Exception as exc:  # closing must not hide the rest of the shutdown
                self.event("warning", "service", f"closing {drv.name}: {exc!r}")
        self._persist()
        self.event("info", "service", f"stopped ({self.stop_reason or 'loop ended'}), exit status {self.exit_code}")
        self.log.flush()
        self.log.close()
        self.info.update(stopped_utc_s=self.clock.utc_s(), stop_reason=self.stop_reason, exit_status=self.exit_code,
                         end_t_s=self.clock.now_s(), loop=vars(self.loop.stats))
        write_run_info(self.run_dir, self.info)
        self.notifier.close()
