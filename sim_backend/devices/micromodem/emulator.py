"""One emulated WHOI Micro-Modem on a HAL byte stream (issue 4; design.md, Devices).

It follows the §9 rules of ``shared/reference/micromodem.md`` (listed in the package
docstring) so that our driver and WHOI's ``acomms`` 3.1.1 (§7) both accept it. Sentence order
and timing follow §6 **[2]**: rate 0 sends a cycle-init mini-packet, then a 32-byte FSK data
packet (3.2 s on the air, §4 estimate **[U]**); rates 1-5 one PSK packet; with ``SNV=1``
cycle-inits and data leave on the modem's next PPS second (§5 **[S]**); pings and mini-packets
at once, ``$CAMPR`` after two one-way times plus the turnaround ``TAT``.

Clock: modem time = true UTC + a whole offset + ``pps_offset_s`` (+ ``drift`` over the fraction
of a second since the edge) while an external PPS disciplines it; without PPS it free-runs at
``drift``. ``$CCCLK`` sets the offset so the *next* edge reads the time sent (§2 **[S]**); an
unset clock starts at 2000-01-01 at boot. A TOA adds ``toa_jitter_std_s`` of detection noise.
Clock mode: the MM2 bit field (firmware >= 2.0.26038, §2 **[S]**), RTC source 2 once set, PPS
source 3 (EXT) while synchronised. Faults: :class:`ModemFaults`. Transmission and reception
(the channel side) are in :mod:`.acoustics`."""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from drivers.micromodem import protocol as p
from hal.clock import Clock
from hal.hal import DeviceError
from hal.rng import Rng
from hal.streams import ByteStream
from sim_backend.devices.micromodem import EmulatorSettings, ModemFaults, mangle_line
from sim_backend.devices.micromodem.acoustics import ModemAcoustics
from sim_backend.devices.micromodem.channel import AcousticChannel

FRAMES = (1, 3, 3, 2, 2, 8)  # frames per packet by rate, §4 [2]
FRAME_BYTES = (32, 64, 64, 256, 256, 256)
RTCEPOCH_DATE_S = 946684800  # an unset clock starts at 2000-01-01T00:00Z
DEFAULT_NVRAM = {
    "SRC": "1", "CST": "1", "XST": "1", "REV": "1", "RXP": "1", "TXP": "1", "TXF": "1", "SNV": "0",
    "TOA": "0", "CTO": "10", "DTO": "5", "PTO": "10", "CRL": "50", "TAT": "50", "TXD": "0", "ASD": "0",
    "BR1": "3", "MOD": "0", "AGC": "1",
}  # fmt: skip
_ECHOES = ("CACYC", "CATXD", "CACFG", "CACLK", "CAMPC", "CAMUC")


@dataclass
class _Tx:
    cyc: p.CycleInit
    cycle: int
    frames: list[bytes] = field(default_factory=list)
    waiting: int = 0  # the frame number asked for with $CADRQ, 0 if none


class MicromodemEmulator(ModemAcoustics):
    """``node`` is the position key on the channel; the modem address is NVRAM ``SRC``."""

    def __init__(self, node: int, clock: Clock, channel: AcousticChannel, rng: Rng,
                 stream: ByteStream | None = None, settings: EmulatorSettings | None = None,
                 faults: ModemFaults | None = None, nvram: dict[str, str] | None = None) -> None:
        self.node = node
        self.clock = clock
        self.channel = channel
        self.rng = rng
        self.settings = s = settings or EmulatorSettings()
        self.faults = faults or ModemFaults()
        self.nvram = {**DEFAULT_NVRAM, "SRC": str(node), **(nvram or {})}
        self.stream = stream
        self.splitter = p.LineSplitter()
        self.pps_offset_s = rng.normal(0.0, s.pps_offset_std_s)
        self.drift = rng.normal(0.0, s.drift_std_ppm) * 1e-6
        self.stats: Counter[str] = Counter()
        self._out = bytearray()
        self._lines = 0
        self._timers: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = 0
        self._now = clock.utc_s()
        channel.register(node, self)
        self._boot(self._now)

    # ------------------------------------------------------------------ clock
    @property
    def address(self) -> int:
        src = self.nvram.get("SRC", "")
        return int(src) if src.isdigit() else self.node

    @property
    def clock_mode(self) -> int:
        return (0 if self._free_since is not None else 3 << 2) | (2 if self.clock_set else 0)

    def local_s(self, t: float) -> float:
        """The modem's clock at true time ``t``."""
        base = t + self.pps_offset_s
        if self._free_since is None:
            return base + self._offset + self.drift * (base - math.floor(base))
        return base + self._offset + self.drift * (t - self._free_since)

    def _next_edge(self, t: float) -> float:
        """True time of the modem's first whole second after ``t`` plus the guard."""
        whole = math.floor(self.local_s(t + self.settings.sync_guard_s)) + 1
        if self._free_since is None:
            return whole - self._offset - self.pps_offset_s
        return (whole - self._offset - self.pps_offset_s + self.drift * self._free_since) / (1.0 + self.drift)

    def _tod(self, t: float) -> int:
        return math.floor(self.local_s(t)) % 86400

    def _boot(self, t: float) -> None:
        self._offset = RTCEPOCH_DATE_S - math.floor(t)
        self.clock_set = False
        self._free_since: float | None = None if self.settings.pps and not self.faults.pps_lost else t
        self._tx: _Tx | None = None
        self._rx_ci: dict[int, int] = {}
        self._ping: tuple[int, float] | None = None  # (dest, modem time the ping left)
        self._timers.clear()
        self._next_rev = t + self.settings.heartbeat_s
        self.stats["boots"] += 1
        self._emit(p.Revision(self._tod(t), "INIT", self.settings.firmware))

    # ------------------------------------------------------------------ stepping
    def attach(self, stream: ByteStream | None) -> None:
        """Plug the serial cable (again); ``None`` unplugs it."""
        self.stream = stream
        self.splitter = p.LineSplitter()

    def reboot(self) -> None:
        self._boot(self._now)

    def inject(self, data: bytes) -> None:
        self._out += data

    def _at(self, t: float, fn: Callable[[], None]) -> None:
        self._seq += 1
        heapq.heappush(self._timers, (t, self._seq, fn))

    def step(self, t: float) -> None:
        """Advance to true time ``t``: host input, due timers, the heartbeat. Output waits for :meth:`flush`."""
        self._now = t
        lost = self.faults.pps_lost or not self.settings.pps
        if lost != (self._free_since is not None):
            self._free_since = t if lost else None
        self._read_host(t)
        timers = self._timers
        while timers and timers[0][0] <= t + 1e-9:
            heapq.heappop(timers)[2]()
        if t >= self._next_rev:
            if self.nvram.get("REV") == "1":
                self._emit(p.Revision(self._tod(t), "AUV", self.settings.firmware))
            # the next beat after t in whole periods, computed (a loop of additions never ends
            # where t is so large that one period no longer changes it, e.g. 1e308)
            hb = self.settings.heartbeat_s
            self._next_rev += (math.floor((t - self._next_rev) / hb) + 1) * hb

    def next_due_s(self) -> float:
        """UTC of the next thing :meth:`step` does without host input: a timer or the heartbeat
        (``-inf``: output waits, or a fault setting changed the PPS state)."""
        if self._out or (self.faults.pps_lost or not self.settings.pps) != (self._free_since is not None):
            return -math.inf
        return min(self._timers[0][0], self._next_rev) if self._timers else self._next_rev

    def flush(self) -> None:
        if self._out and self.stream is not None:
            try:
                self.stream.write(bytes(self._out))
            except DeviceError:
                self.stream = None
        self._out.clear()

    def _read_host(self, t: float) -> None:
        if self.stream is None:
            return
        try:
            data = self.stream.read(4096)
        except DeviceError:
            self.stream = None
            return
        if not data or self.faults.silent:
            return
        for ev in self.splitter.feed(data):
            if isinstance(ev, p.LineError):
                self._err(t, 1, f"bad line {ev.kind.value}")
                continue
            try:
                sentence = p.parse_sentence(ev.raw)
            except p.ProtocolError as exc:
                self._err(t, 1, "bad checksum" if isinstance(exc, p.ChecksumError) else "bad sentence")
                continue
            self.stats["host_lines"] += 1
            self._command(sentence, t)

    def _emit(self, s: p.Sentence) -> None:
        f = self.faults
        if f.silent:
            return
        kind = f.mangle.pop(s.sentence_id, None) if f.mangle else None
        if kind == "empty_data" and isinstance(s, p.RxData):
            s, kind = dataclasses.replace(s, data=b""), None
        if s.sentence_id in _ECHOES and s.sentence_id in f.drop_echo:
            return
        line = p.encode(s)
        self._out += mangle_line(line, kind) if kind else line
        self._lines += 1
        if f.garbage_every and self._lines % f.garbage_every == 0:
            self._out += f.garbage

    def _err(self, t: float, number: int, message: str, module: str = "NMEA") -> None:
        self.stats[f"caerr_{module}"] += 1
        self._emit(p.ModemError(self._tod(t), module, number, message))

    # ------------------------------------------------------------------ host commands
    def _command(self, s: p.Sentence, t: float) -> None:
        nv = self.nvram
        if isinstance(s, p.ConfigQuery):
            names = list(nv) if s.name in ("ALL", "TOP") else [s.name]
            if not all(n in nv for n in names):
                return self._err(t, 3, "unknown parameter")
            for n in names:
                self._emit(p.ConfigValue(n, nv[n]))
        elif isinstance(s, p.ConfigSet):
            nv[s.name] = s.value
            self._emit(p.ConfigValue(s.name, s.value))
        elif isinstance(s, p.ClockSet):
            unset_local = self.local_s(t) - self._offset
            self._offset = round(s.utc.timestamp()) - (math.floor(unset_local) + 1)
            self.clock_set = True
            self._emit(p.ClockValue(s.utc))
        elif isinstance(s, p.CycleInit):
            self._cycle_init(s, t)
        elif isinstance(s, p.TxData):
            self._tx_data(s, t)
        elif isinstance(s, p.PingCommand):
            self._emit(p.PingEcho(s.src, s.dest))
            if self._ping is not None or self._tx is not None:
                return self._err(t, 3, "busy", "MPC")
            start = t + float(nv.get("TXD", "0")) / 1000.0
            ping = self._ping = (s.dest, self.local_s(start))
            self._transmit("ping", start, self.settings.mini_s, self.address, s.dest, txf=False)
            self._at(start + self.settings.ping_timeout_s, lambda: self._ping_timeout(ping))
        elif isinstance(s, p.MiniPacketSend):
            self._emit(p.MiniPacketEcho(s.src, s.dest, s.value))
            self._transmit("mini", t, self.settings.mini_s, self.address, s.dest, value=s.value, txf=False)
        elif isinstance(s, p.UnknownSentence) and s.sentence_id == "CCMSC":
            self._boot(t)  # MM1 reboot command (§2)
        else:
            self._err(t, 2, "unknown command")

    def _ping_timeout(self, ping: tuple[int, float]) -> None:
        if self._ping is ping:
            self._ping = None
            self.stats["ping_timeouts"] += 1

    def _start_time(self, t: float) -> float:
        if self.nvram.get("SNV") == "1":
            return self._next_edge(t)
        return t + float(self.nvram.get("TXD", "0")) / 1000.0

    def _cycle_init(self, c: p.CycleInit, t: float) -> None:
        if self._tx is not None:
            return self._err(t, 3, "busy", "CYC")
        self._emit(p.CycleInitReport(c.cmd, c.src, c.dest, c.rate, c.ack, c.nframes))
        if c.src != self.address:
            return self._err(t, 4, "third-party poll not emulated", "CYC")
        if c.rate >= len(FRAMES) or not 1 <= c.nframes <= FRAMES[c.rate]:
            return self._err(t, 5, "bad rate or frame count", "CYC")
        if self.faults.caerr_mid_cycle:
            self.faults.caerr_mid_cycle = False
            return self._err(t, 6, "injected fault", "CYC")
        tx = self._tx = _Tx(c, self.channel.new_cycle())
        if c.rate == 0:
            self._transmit("ci", self._start_time(t), self.settings.cycle_init_s, c.src, c.dest, cycle=tx.cycle,
                           ack=c.ack, nframes=c.nframes, then=lambda: self._after_ci(tx))
        else:
            self._request(tx, 1, t)

    def _after_ci(self, tx: _Tx) -> None:
        if self._tx is not tx:
            return
        if self.faults.stuck_drq:
            self.faults.stuck_drq = False
            self._tx = None  # no $CADRQ ever comes; the modem forgets the cycle
            return
        self._request(tx, 1, self._now)

    def _request(self, tx: _Tx, frame: int, t: float) -> None:
        c, f = tx.cyc, self.faults
        tx.waiting = frame
        self._emit(p.DataRequest(self._tod(t), c.src, c.dest, c.ack, FRAME_BYTES[c.rate], frame))
        if f.carev_mid_cycle:
            f.carev_mid_cycle = False
            self._emit(p.Revision(self._tod(t), "AUV", self.settings.firmware))
        if f.reboot_mid_cycle:
            f.reboot_mid_cycle = False
            return self._boot(t)
        self._at(t + float(self.nvram.get("DTO", "5")), lambda: self._drq_timeout(tx, frame))

    def _drq_timeout(self, tx: _Tx, frame: int) -> None:
        if self._tx is tx and tx.waiting == frame:
            self._emit(p.ModemError(self._tod(self._now), "DATA_TIMEOUT", frame))
            self._tx = None

    def _tx_data(self, d: p.TxData, t: float) -> None:
        tx = self._tx
        if tx is None or not tx.waiting:
            return self._err(t, 7, "no data request", "TXD")
        c = tx.cyc
        if len(d.data) > FRAME_BYTES[c.rate]:
            return self._err(t, 8, "frame too long", "TXD")
        self._emit(p.TxDataEcho(d.src, d.dest, d.ack, len(d.data)))
        tx.waiting = 0
        if d.data:
            tx.frames.append(d.data)
            if len(tx.frames) < c.nframes:
                return self._request(tx, len(tx.frames) + 1, t)
        if not tx.frames:
            self._tx = None
            return
        frames = tuple(tx.frames)
        self._transmit("data", self._start_time(t), self.settings.data_airtime_s[c.rate], c.src, c.dest,
                       cycle=tx.cycle, rate=c.rate, ack=c.ack or d.ack, nframes=len(frames), frames=frames,
                       nbytes=sum(map(len, frames)), then=lambda: self._tx_done(tx))

    def _tx_done(self, tx: _Tx) -> None:
        if self._tx is tx:
            self._tx = None
