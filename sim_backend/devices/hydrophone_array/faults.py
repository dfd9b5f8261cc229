"""Fault injection for the towed-array emulator (``emulator.py``, design.md, Devices).

* :class:`EmulatorFaults`: the typed faults of one emulated array: the stream faults of
  ``signal.ArrayFaults`` (applied datagram by datagram), ``ERR`` answers and dropped control
  connections, a muted (silent) front end, lost PPS lock.
* :class:`FaultInjector`: applies the stream faults to one datagram at a time, with the state
  they carry across datagrams.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drivers.hydrophone_array.protocol import MIN_DATAGRAM_BYTES
from sim_backend.devices.hydrophone_array.signal import FAULT_COUNTERS, ArrayFaults


@dataclass(frozen=True, slots=True)
class EmulatorFaults:
    """Typed faults: ``stream`` per datagram; ``control_err_prob`` / ``control_drop_prob`` per
    command (answer ``ERR busy`` / close the connection instead); ``silent``: all-zero samples;
    ``pps_lost``: the PPS flag cleared and the array clock off by ``unlocked_offset_s``."""

    stream: ArrayFaults = field(default_factory=ArrayFaults)
    control_err_prob: float = 0.0
    control_drop_prob: float = 0.0
    silent: bool = False
    pps_lost: bool = False
    unlocked_offset_s: float = 0.0


class FaultInjector:
    """``ArrayFaults`` on one datagram at a time, with state across datagrams (a gap, a held
    datagram for reordering, the clock offset, the stuck value); same rules as ``signal.apply_faults``."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.counts = dict.fromkeys(FAULT_COUNTERS, 0)
        self.offset_ns = 0
        self.stuck: complex | None = None
        self._gap_left = 0
        self._held: bytes | None = None

    def before_encode(self, f: ArrayFaults, iq: np.ndarray) -> None:
        """Sample-level faults: a clock jump, a stuck channel (in place)."""
        if f.clock_jump_prob and self.rng.random() < f.clock_jump_prob:
            self.offset_ns += f.clock_jump_ns
            self.counts["clock_jumps"] += 1
        if f.stuck_channel is not None and f.stuck_channel < iq.shape[1]:
            self.stuck = complex(iq[0, f.stuck_channel]) if self.stuck is None else self.stuck
            iq[:, f.stuck_channel] = self.stuck
            self.counts["stuck"] += 1

    def network(self, f: ArrayFaults, data: bytes) -> list[bytes]:
        """What reaches the host for one datagram sent (possibly nothing, or several)."""
        n, u = self.counts, self.rng.random(6)
        if self._gap_left or (f.gap_prob and u[0] < f.gap_prob):
            if not self._gap_left:
                self._gap_left = max(f.gap_datagrams, 1)
                n["gaps"] += 1
            self._gap_left -= 1
            n["gap_datagrams"] += 1
            return []
        if u[1] < f.dropout_prob:
            n["dropped"] += 1
            return []
        if u[2] < f.crc_error_prob and len(data) > MIN_DATAGRAM_BYTES:
            bit = int(self.rng.integers(40 * 8, (len(data) - 4) * 8))
            buf = bytearray(data)
            buf[bit // 8] ^= 1 << (bit % 8)
            data = bytes(buf)
            n["crc_errors"] += 1
        out = [data, data] if u[3] < f.duplicate_prob else [data]
        n["duplicated"] += len(out) - 1
        if self._held is None and u[4] < f.reorder_prob:
            self._held, out = out[0], out[1:]
            n["reordered"] += 1
        elif self._held is not None:
            out.append(self._held)
            self._held = None
        if u[5] < f.garbage_prob:
            out.append(self.rng.bytes(int(self.rng.integers(1, f.garbage_max_bytes + 1))))
            n["garbage"] += 1
        return out
