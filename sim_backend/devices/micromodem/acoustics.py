"""The acoustic side of the emulated Micro-Modem (``emulator.py``; issue 4, design.md, Devices).

:class:`ModemAcoustics`, a mixin of :class:`~.emulator.MicromodemEmulator`: what the modem puts
on the shared :mod:`.channel` (``$CATXP`` at the start; ``$CATXF`` and ``$CAXST`` version 6 at
the end) and what it reports of what it hears, in the §6 order of
``shared/reference/micromodem.md``: ``$CARXP``; for data ``$CACYC``, ``$CARXD``, ``$CACST``
version 6 (and ``$CATOA`` with ``TOA=1``, ``SNV=1``), the acknowledgement transmitted when
ACK was set; pings answered after the turnaround ``TAT``, ``$CAMPR`` with the one-way travel
time; mini-packets and acknowledgements; ``BAD_CRC`` and ``PACKET_TIMEOUT`` messages. A TOA
adds ``toa_jitter_std_s`` of detection noise."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING

from drivers.micromodem import protocol as p
from hal.rng import Rng
from sim_backend.devices.micromodem import EPOCH_DATE, EmulatorSettings, ModemFaults, split_local
from sim_backend.devices.micromodem.channel import AcousticChannel, Arrival, Transmission

_CST = p.CycleStats(
    version=6, mode=0, toa_s=0.0, clock_mode=0, mfd_peak=12000, mfd_pow_db=60, mfd_ratio=1400, spl_db=140,
    agn=120, shift_ainp=0, shift_ain=0, shift_mfd=0, shift_p2b=0, rate=0, src=0, dest=0, psk_error=0,
    packet_type=1, nframes=1, nbad_frames=0, snr_rss_db=20, snr_in_db=15.0, snr_out_db=14.0,
    snr_symbols_db=13.0, mse_db=-12.0, dqf=250, doppler_m_per_s=0.0, noise_stddev=40, carrier_hz=25000,
    bandwidth_hz=5000, toa_date=EPOCH_DATE,
)  # fmt: skip
_XST = p.TxStats(6, EPOCH_DATE, 0.0, 0, 0, 20, 5000, 25000, 0, 0, 0, False, 1, 1, 1, 0)


class ModemAcoustics:
    """Transmission and reception for :class:`~.emulator.MicromodemEmulator`, which holds the state."""

    if TYPE_CHECKING:
        node: int
        channel: AcousticChannel
        rng: Rng
        settings: EmulatorSettings
        faults: ModemFaults
        nvram: dict[str, str]
        stats: Counter[str]
        clock_set: bool
        _now: float
        _free_since: float | None
        _rx_ci: dict[int, int]
        _ping: tuple[int, float] | None

        @property
        def address(self) -> int: ...
        @property
        def clock_mode(self) -> int: ...
        def local_s(self, t: float) -> float: ...
        def _emit(self, s: p.Sentence) -> None: ...
        def _at(self, t: float, fn: Callable[[], None]) -> None: ...

    def _transmit(self, kind: str, start: float, duration: float, src: int, dest: int, *, cycle: int = 0,
                  rate: int = 0, ack: bool = False, nframes: int = 0, frames: tuple[bytes, ...] = (),
                  value: int = 0, nbytes: int = 0, txf: bool = True, then: Callable[[], None] | None = None) -> None:
        """Emit ``$CATXP`` at ``start``, put it on the channel; ``$CATXF`` (if ``txf``) and
        ``$CAXST`` (if ``XST=1``) at the end, then call ``then``."""
        tx = Transmission(self.node, kind, start, duration, cycle or self.channel.new_cycle(), src, dest, rate, ack,
                          nframes, frames, value)
        ptype = {"data": 1 if rate == 0 else 3}.get(kind, 2)

        def end() -> None:
            if txf:
                self._emit(p.TxFinished(nbytes))
            if self.nvram.get("XST") == "1":
                date, tod = split_local(self.local_s(start))
                self._emit(dataclasses.replace(_XST, date=date, time_of_day_s=tod, clock_mode=self.clock_mode,
                                               rate=rate, src=src, dest=dest, ack=ack, nframes_expected=nframes,
                                               nframes_sent=len(frames), packet_type=ptype, nbytes=nbytes))
            if then is not None:
                then()

        def begin() -> None:
            self._emit(p.TxStarted(nbytes))
            self.channel.transmit(tx)
            self.stats[f"tx_{kind}"] += 1
            self._at(tx.end_s, end)

        self._at(start, begin)

    # ------------------------------------------------------------------ acoustic reception
    def on_rx_start(self, arrival: Arrival) -> None:
        tx = arrival.tx
        if self.nvram.get("RXP") == "1" and not self.faults.silent:
            self._emit(p.RxStarted(1 if tx.kind == "data" and tx.rate > 0 else 0))

    def _cst(self, mode: int, toa_local: float, arr: Arrival, packet_type: int, nframes: int, nbad: int = 0) -> None:
        if self.nvram.get("CST") != "1":
            return
        date, sod = split_local(toa_local)
        snr = round(max(0.0, 40.0 - 20.0 * math.log10(max(arr.range_m, 10.0) / 10.0)), 1)
        tx = arr.tx
        self._emit(dataclasses.replace(_CST, mode=mode, toa_s=sod, toa_date=date, clock_mode=self.clock_mode,
                                       rate=tx.rate, src=tx.src, dest=tx.dest, packet_type=packet_type,
                                       nframes=nframes, nbad_frames=nbad, snr_rss_db=round(snr + 5.0),
                                       snr_in_db=snr, snr_out_db=max(0.0, snr - 1.0)))

    def on_rx_end(self, arrival: Arrival, ok: bool) -> None:
        tx, t = arrival.tx, self._now
        if self.faults.silent or not (tx.dest == self.address or (tx.dest == 0 and tx.kind in ("ci", "data", "mini"))):
            return
        toa = self.local_s(arrival.start_s) + self.rng.normal(0.0, self.settings.toa_jitter_std_s)
        tat = float(self.nvram.get("TAT", "50")) / 1000.0
        if not ok:
            self.stats["rx_bad"] += 1
            self._rx_ci.pop(tx.src, None)
            self._emit(p.ModemMessage("BAD_CRC", 0))
            return self._cst(1, toa, arrival, 1, tx.nframes, tx.nframes)
        self.stats[f"rx_{tx.kind}"] += 1
        if tx.kind == "ci":
            self._rx_ci[tx.src] = tx.cycle
            self._emit(p.CycleInitReport(0, tx.src, tx.dest, tx.rate, tx.ack, tx.nframes))
            self._cst(0, toa, arrival, 2, 0)
            pto = float(self.nvram.get("PTO", "10"))
            self._at(t + pto, lambda: self._packet_timeout(tx.src, tx.cycle))
        elif tx.kind == "data":
            if tx.rate == 0 and self._rx_ci.pop(tx.src, None) != tx.cycle:
                self.stats["rx_data_without_ci"] += 1
                return
            if tx.rate > 0:
                self._emit(p.CycleInitReport(0, tx.src, tx.dest, tx.rate, tx.ack, len(tx.frames)))
            for i, frame in enumerate(tx.frames, start=1):
                self._emit(p.RxData(tx.src, tx.dest, tx.ack, i, frame))
            self._cst(0, toa, arrival, 1 if tx.rate == 0 else 3, len(tx.frames))
            if self.nvram.get("TOA") == "1" and self.nvram.get("SNV") == "1":
                mm1_mode = (2 if self._free_since is None else 0) | (1 if self.clock_set else 0)
                self._emit(p.TimeOfArrival(split_local(toa, 4)[1], mm1_mode))
            if tx.ack:
                self._transmit("ack", arrival.end_s + tat, self.settings.mini_s, self.address, tx.src,
                               nframes=len(tx.frames))
        elif tx.kind == "ping":
            self._emit(p.PingReceived(tx.src, tx.dest))
            self._cst(0, toa, arrival, 2, 0)
            self._transmit("ping_reply", arrival.end_s + tat, self.settings.mini_s, self.address, tx.src)
        elif tx.kind == "ping_reply":
            ping = self._ping
            if ping is not None and ping[0] == tx.src:
                self._ping = None
                owtt = ((toa - ping[1]) - (self.settings.mini_s + tat)) / 2.0
                self._emit(p.PingReply(tx.src, self.address, round(owtt, 4)))
        elif tx.kind == "mini":
            self._emit(p.MiniPacketReceived(tx.src, tx.dest, tx.value))
            self._cst(0, toa, arrival, 2, 0)
        elif tx.kind == "ack":
            for i in range(1, tx.nframes + 1):
                self._emit(p.Ack(tx.src, self.address, i, True))
            self._cst(0, toa, arrival, 2, 0)

    def _packet_timeout(self, src: int, cycle: int) -> None:
        if self._rx_ci.get(src) == cycle:
            del self._rx_ci[src]
            self._emit(p.ModemMessage("PACKET_TIMEOUT", 0))
