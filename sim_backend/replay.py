"""Replay (issue 10): ``replay://RUN_DIR/<device>`` feeds a run's raw device log back through the
real drivers on a simulated clock, with no world model; the vehicle's decisions come out the same.

What ``cotrack run`` recorded (``vehicle/onboard/rundir.py``): every chunk a driver read, with the
mission time of the read, in ``RUN_DIR/raw/<device>.jsonl`` (a second link of a driver as
``<device>.<channel>``: the array's datagrams are ``array.data``), the ``wake`` marks of the reads
its loop made on a readable descriptor, the config (``config.yaml``), the clock (``run.json`` and the
``clock`` topic) and the state it resumed from (``resumed-state.json``). Everything else the
vehicle computed follows from those, because its loop runs in frames (``hal.linux.loop``): tasks at
their nominal times, ready polls at the logged wake times.

* :class:`ReplayDevices` opens ``replay://RUN_DIR/NAME``: a stream returns, at each read, the bytes
  recorded for ``NAME`` up to now not yet returned; a datagram endpoint (``NAME.data``) one
  recorded datagram per ``recv``; what the driver writes is kept (``written``), not compared. The
  device errors of the run (``error:open``, ``error:read``, ``error:write``, recorded by
  ``vehicle/onboard/recording.py``) are raised at the same times.
* :class:`ReplayClock` is mission time with the recorded UTC offset, stepped where the log says.
* :func:`replay` rebuilds the vehicle from the config on that clock and runs the frames again:
  every deadline, and every wake mark (the driver's poll first, then the frame's tasks).
"""

from __future__ import annotations

import bisect
import heapq
import json
import math
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from hal.hal import DeviceError, Hal
from hal.rng import RngFactory
from vehicle import topics as T
from vehicle.bus import Bus
from vehicle.config.schema import load_file
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.log import LogWriter, read_log
from vehicle.main import Vehicle, build_vehicle
from vehicle.node import VehicleNode
from vehicle.onboard import persist
from vehicle.scheduler import Scheduler

SCHEME = "replay"


def _records(path: Path) -> list[tuple[float, str, bytes]]:
    if not path.is_file():
        return []
    return [(r.t_s, r.data["direction"], bytes.fromhex(r.data["data_hex"])) for r in read_log(path)]


class ReplayClock:
    """Mission time ``now_s`` set by the replay; UTC = mission time + the offset in force
    (``steps``: (mission time from which, offset), sorted)."""

    def __init__(self, t0_s: float, steps: list[tuple[float, float]]) -> None:
        self._t = t0_s
        self._times = [t for t, _o in steps]
        self._offsets = [o for _t, o in steps]

    def now_s(self) -> float:
        return self._t

    def utc_s(self) -> float:
        k = bisect.bisect_right(self._times, self._t) - 1
        return self._t + self._offsets[max(k, 0)]

    def set(self, t_s: float) -> None:
        if t_s < self._t:
            raise ValueError(f"replay clock cannot go back from {self._t} s to {t_s} s")
        self._t = t_s


_KEPT = ("rx", "error:read", "error:write", "wake", "woke")


class _Recording:
    """A link's recorded events (time, kind, bytes) in order. Outside a ready poll the link gives
    what is due by now (the marks skipped); during one (:meth:`gate`) only what lies between that
    poll's ``wake`` and ``woke`` marks, which is what that poll read in the run."""

    def __init__(self, uri: str, clock: ReplayClock, events: list[tuple[float, str, bytes]],
                 kinds: tuple[str, ...]) -> None:
        self.uri, self.clock = uri, clock
        self._events = deque(e for e in events if e[1] in kinds or e[1] in ("wake", "woke"))
        self._gated = False

    def gate(self, t_s: float) -> None:
        """A ready poll at ``t_s`` begins: the marks before its ``wake`` mark and the mark go."""
        ev = self._events
        while ev and ev[0][1] in ("wake", "woke") and ev[0][0] <= t_s + 1e-12:
            done = ev[0][1] == "wake" and abs(ev[0][0] - t_s) <= 1e-12
            ev.popleft()
            if done:
                break
        self._gated = True

    def ungate(self) -> None:
        """The ready poll is over: its ``woke`` mark goes (what it did not read stays)."""
        if self._events and self._events[0][1] == "woke":
            self._events.popleft()
        self._gated = False

    def _next(self) -> tuple[float, str, bytes] | None:
        """The next due event that is not a mark (marks outside a ready poll are skipped)."""
        ev, now = self._events, self.clock.now_s()
        while ev and ev[0][0] <= now + 1e-12:
            if ev[0][1] in ("wake", "woke"):
                if self._gated:
                    return None  # the end of what this ready poll read
                ev.popleft()
                continue
            return ev[0]
        return None


class ReplayStream(_Recording):
    def __init__(self, uri: str, clock: ReplayClock, events: list[tuple[float, str, bytes]]) -> None:
        super().__init__(uri, clock, events, ("rx", "error:read", "error:write"))
        self.written = bytearray()

    def read(self, max_bytes: int = 4096) -> bytes:
        out = bytearray()
        while len(out) < max_bytes and (e := self._next()) is not None:
            _t, what, data = e
            if what == "error:read":
                if out:
                    break  # the bytes before the error first
                self._events.popleft()
                raise DeviceError(f"{self.uri}: read failed (as in the run)")
            if what != "rx":
                break  # a write error: at the next write
            take = data[: max_bytes - len(out)]
            out += take
            if len(take) < len(data):
                self._events[0] = (_t, what, data[len(take):])
            else:
                self._events.popleft()
        return bytes(out)

    def write(self, data: bytes) -> int:
        e = self._next()
        if e is not None and e[1] == "error:write":
            self._events.popleft()
            raise DeviceError(f"{self.uri}: write failed (as in the run)")
        self.written += data
        return len(data)

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        pass  # the recording goes on: a driver that reopens reads on where it was


class ReplayDatagram(_Recording):
    def __init__(self, uri: str, clock: ReplayClock, events: list[tuple[float, str, bytes]],
                 addr: tuple[str, int]) -> None:
        super().__init__(uri, clock, events, ("rx", "error:read", "from"))
        self.addr = addr
        self.sender: tuple[str, int] = ("replay", 0)
        self.sent: list[tuple[bytes, tuple[str, int]]] = []

    def recv(self) -> tuple[bytes, tuple[str, int]] | None:
        while (e := self._next()) is not None and e[1] == "from":  # the sender of what follows
            self._events.popleft()
            host, _, port = e[2].decode("utf-8", "replace").rpartition(":")
            self.sender = (host, int(port) if port.isdigit() else 0)
        if e is None:
            return None
        self._events.popleft()
        if e[1] != "rx":
            raise DeviceError(f"{self.uri}: receive failed (as in the run)")
        return e[2], self.sender

    def send(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sent.append((data, addr))

    def local_address(self) -> tuple[str, int]:
        return self.addr

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        pass


class ReplayDevices:
    """The ``DeviceOpener`` of a replay: ``replay://RUN_DIR/NAME`` (module docstring). Each link is
    built once; reopening it (a driver's recovery) continues the recording."""

    def __init__(self, run_dir: Path, clock: ReplayClock, addresses: dict[str, tuple[str, int]]) -> None:
        self.run_dir, self.clock, self.addresses = run_dir, clock, addresses
        self.streams: dict[str, ReplayStream] = {}
        self.datagrams: dict[str, ReplayDatagram] = {}
        self.open_errors: dict[str, deque[float]] = {}

    def _name(self, uri: str) -> str:
        parts = urlsplit(uri)
        if parts.scheme != SCHEME:
            raise DeviceError(f"{uri}: a replay opens replay:// devices only")
        return Path(parts.path).name

    def links(self) -> list[tuple[str, _Recording]]:
        """(device name, link) of every link opened so far."""
        return [*self.streams.items(), *self.datagrams.items()]

    def _events(self, name: str) -> list[tuple[float, str, bytes]]:
        return _records(self.run_dir / "raw" / f"{name}.jsonl")

    def _open_failed(self, name: str, events: list[tuple[float, str, bytes]]) -> bool:
        """Did opening ``name`` fail at this time in the run? (each recorded failure once)"""
        now = self.clock.now_s()
        fails = self.open_errors.setdefault(name, deque(t for t, what, _d in events if what == "error:open"))
        while fails and fails[0] < now - 1e-9:
            fails.popleft()  # a failure of an open the replay did not make (the driver's timing differed)
        if fails and fails[0] <= now + 1e-12:
            fails.popleft()
            return True
        return False

    def open_stream(self, uri: str) -> ReplayStream:
        name = self._name(uri)
        events = self._events(name)
        if self._open_failed(name, events):
            raise DeviceError(f"{uri}: cannot open (as in the run)")
        if name not in self.streams:
            self.streams[name] = ReplayStream(uri, self.clock, events)
        return self.streams[name]

    def open_datagram(self, uri: str) -> ReplayDatagram:
        name = self._name(uri) + ".data"
        events = self._events(name)
        if self._open_failed(name, events):
            raise DeviceError(f"{uri}: cannot open (as in the run)")
        if name not in self.datagrams:
            self.datagrams[name] = ReplayDatagram(uri, self.clock, events, self.addresses.get(name, ("127.0.0.1", 0)))
        return self.datagrams[name]


@dataclass
class Replay:
    vehicle: Vehicle
    log_path: Path
    end_s: float
    frames: int


def replay_config(run_dir: Path) -> tuple[VehicleConfig, dict[str, Any]]:
    """The run's config with every device as ``replay://RUN_DIR/<kind>``, and its ``run.json``."""
    cfg = load_file(VehicleConfig, run_dir / "config.yaml")
    info = json.loads((run_dir / "run.json").read_text())
    devs: dict[str, Any] = {}
    for kind, uri in vars(cfg.devices).items():
        if isinstance(uri, str) and uri:
            devs[kind] = f"{SCHEME}://{run_dir.resolve()}/{kind.removesuffix('_control')}"
    return replace(cfg, devices=replace(cfg.devices, wait_s=0.0, **devs)), info


def _addresses(cfg: VehicleConfig, info: dict[str, Any]) -> dict[str, tuple[str, int]]:
    """The address each original datagram endpoint was bound to (the array driver sends it as SET DEST)."""
    out = {}
    for kind, uri in info.get("devices", {}).items():
        p = urlsplit(uri)
        if p.scheme == "udp" and p.hostname and p.port:
            out[f"{kind}.data"] = (p.hostname, p.port)
    return out


def replay(run_dir: Path, out_dir: Path, until_s: float | None = None) -> Replay:
    """Run the recorded vehicle again (module docstring); its log goes to ``out_dir/log.jsonl``."""
    cfg, info = replay_config(run_dir)
    t0 = float(info.get("t0_s", 0.0))
    steps = [(t0, float(info["utc_offset_s"]))]
    steps += [(r.t_s + 1e-9, r.data["utc_offset_s"]) for r in read_log(run_dir / "log.jsonl")
              if r.topic == "clock" and r.data["step_s"]]
    clock = ReplayClock(t0, steps)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / "log.jsonl"
    if log_path.exists():
        log_path.unlink()
    log = LogWriter(log_path)
    bus = Bus(f"v{cfg.id}", clock, log)
    sched = Scheduler(bus, strict=False)
    devices = ReplayDevices(run_dir, clock, _addresses(cfg, info))
    hal = Hal(clock, RngFactory(int(info.get("seed", 1))), devices)
    vehicle = build_vehicle(cfg, hal, bus, sched, str(run_dir / "config.yaml"))
    resumed = run_dir / "resumed-state.json"
    if info.get("resumed") and resumed.is_file() and isinstance(vehicle.node, VehicleNode):
        persist.resume(vehicle.node, json.loads(resumed.read_text()), "replayed resume")
    marks: set[tuple[float, int, str]] = set()  # (time, place among the frame's ready polls, driver)
    last = t0
    for path in sorted((run_dir / "raw").glob("*.jsonl")):
        for t, direction, data in _records(path):
            last = max(last, t)
            if direction == "wake":  # on each of the driver's links: once per driver
                marks.add((t, data[0] if data else 0, path.stem.split(".")[0]))
    wakes = sorted(marks)
    heapq.heapify(wakes)
    end = min(until_s if until_s is not None else math.inf, float(info.get("stop_t_s", last)))
    frames = 0
    while True:
        d = sched.next_deadline_s()
        w = wakes[0][0] if wakes else math.inf
        t = min(d, w)
        if t > end + 1e-9:
            break
        clock.set(t)
        while wakes and wakes[0][0] <= t:
            _t, _k, name = heapq.heappop(wakes)
            drv = vehicle.drivers.get(name)
            links = [ln for n, ln in devices.links() if n == name or n.startswith(name + ".")]
            if drv is not None:
                bus.publish(T.RAW, T.RawBytes(t, name, "wake", f"{_k:02x}"))
                for ln in links:
                    ln.gate(t)
                getattr(drv, "safe_poll", drv.poll)()
                for ln in links:
                    ln.ungate()
        sched.run_due(t)
        log.flush()
        frames += 1
    log.close()
    return Replay(vehicle, log_path, end, frames)


DECISIONS = ("command", "mission", "failsafe", "nav", "bearing", "source_estimate", "packet_rx", "range", "fusion")


def compare(original: Path, replayed: Path, until_s: float, topics: tuple[str, ...] = DECISIONS) -> list[str]:
    """The differences between two logs in ``topics`` up to ``until_s`` (empty: the same decisions)."""
    def pick(path: Path) -> dict[str, list[tuple[float, dict[str, Any]]]]:
        out: dict[str, list[tuple[float, dict[str, Any]]]] = {t: [] for t in topics}
        for r in read_log(path):
            if r.topic in out and r.t_s <= until_s and not (r.topic == "mission" and r.data["reason"] == "resumed"):
                out[r.topic].append((r.t_s, r.data))
        return out

    a, b = pick(original), pick(replayed)
    diffs = []
    for topic in topics:
        if len(a[topic]) != len(b[topic]):
            diffs.append(f"{topic}: {len(a[topic])} records in the run, {len(b[topic])} in the replay")
        for (ta, da), (tb, db) in zip(a[topic], b[topic]):
            if ta != tb or da != db:
                diffs.append(f"{topic} at t = {ta} s: run {da}, replay at {tb} s: {db}")
                break
    return diffs
