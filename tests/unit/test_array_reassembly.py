"""TWA1 reassembly (drivers/hydrophone_array/PROTOCOL.md, "Reassembly"): datagrams into
analysis blocks across sequence wrap, gaps, duplicates, reordering, parameter changes and
reboots, and the emulator's injected faults as the decoder and the reassembler count them."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from drivers.hydrophone_array.protocol import ArrayDatagram, ProtocolError, decode_datagram
from drivers.hydrophone_array.reassembly import Reassembler
from sim_backend.devices.hydrophone_array.signal import (
    ArrayFaults,
    ArrayGeometry,
    SignalScene,
    apply_faults,
    pack_datagrams,
    plane_wave_delays_s,
    synthesize,
)


def dgram(seq: int, start: int, n: int = 100, channels: int = 2, rate: int = 1000, lo: float = 0.0,
          t_ns: int | None = None, flags: int = 2, gain: int = 0) -> ArrayDatagram:
    """Samples carry their stream index: iq[s, c] = index + 1j c."""
    idx = np.arange(start, start + n)[:, None] + 1j * np.arange(channels)[None, :]
    t = start * 1_000_000_000 // rate if t_ns is None else t_ns
    return ArrayDatagram(seq=seq % 2**32, t_ns=t, rate_hz=rate, lo_hz=lo, iq=idx.astype(np.complex64),
                         flags=flags, gain_cdb=gain)


def feed_all(r: Reassembler, ds: list[ArrayDatagram]) -> list[np.ndarray]:
    return [b.iq for d in ds for b in r.feed(d)]


def test_reassembly_in_order_across_datagrams_and_u32_wrap() -> None:
    r = Reassembler(block_samples=256)
    ds = [dgram(2**32 - 3 + i, 100 * i) for i in range(10)]
    blocks = [b for d in ds for b in r.feed(d)]
    assert len(blocks) == 3 and r.counters["gaps"] == 0 and r.counters["seq_restarts"] == 0
    for k, b in enumerate(blocks):
        assert b.iq.shape == (256, 2) and b.t_ns == 256 * k * 1_000_000
        np.testing.assert_array_equal(b.iq[:, 0].real, np.arange(256 * k, 256 * (k + 1)))
    assert blocks[0].first_seq == 2**32 - 3 and blocks[1].first_seq == 2**32 - 1 and blocks[2].first_seq == 2


def test_a_gap_splits_the_window_and_keeps_the_sample_clock() -> None:
    """Issue 7 item 9: a gap drops the partial block only; the blocks after it carry their true
    sample index in the same epoch (the time stamps account for the datagram lost)."""
    r = Reassembler(block_samples=256)
    ds = [dgram(i, 100 * i) for i in range(12) if i != 3]
    out = [b for d in ds for b in r.feed(d)]
    c = r.counters
    assert c["gaps"] == 1 and c["lost_datagrams"] == 1 and c["bridged_gaps"] == 1 and c["window_resets"] == 0
    assert c["samples_discarded"] == 44  # 300 - 256 samples before the gap
    assert [int(b.iq[0, 0].real) for b in out] == [b.index for b in out] == [0, 400, 656, 912]
    assert len({b.epoch for b in out}) == 1
    for b in out:
        np.testing.assert_array_equal(np.diff(b.iq[:, 0].real), 1.0)  # never smeared across the gap


def test_a_gap_whose_time_stamps_do_not_fit_starts_a_new_epoch() -> None:
    r = Reassembler(block_samples=100, reorder_depth=0)
    ds = [dgram(i, 100 * i) for i in range(3)] + [dgram(i, 100 * i, t_ns=(100 * i + 50) * 10**6) for i in (4, 5)]
    out = [b for d in ds for b in r.feed(d)]
    c = r.counters
    assert c["gaps"] == 1 and c["bridged_gaps"] == 0 and c["window_resets"] == 1 and c["time_jumps"] == 0
    assert [b.index for b in out] == [0, 100, 200, 0, 100] and out[3].epoch == out[2].epoch + 1


def test_duplicates_dropped_and_small_reordering_recovered() -> None:
    r = Reassembler(block_samples=256, reorder_depth=4)
    order = [0, 1, 3, 2, 2, 5, 4, 1, 6, 8, 7, 9]
    blocks = feed_all(r, [dgram(i, 100 * i) for i in order])
    c = r.counters
    assert c["duplicates"] == 2 and c["gaps"] == 0 and c["reordered"] == 3
    assert len(blocks) == 3 and all(np.array_equal(np.diff(b[:, 0].real), np.ones(255)) for b in blocks)


def test_reordering_beyond_the_buffer_is_a_gap_then_late() -> None:
    r = Reassembler(block_samples=100, reorder_depth=2)
    feed_all(r, [dgram(i, 100 * i) for i in (0, 2, 3, 4, 1, 5)])
    c = r.counters
    assert c["gaps"] == 1 and c["lost_datagrams"] == 1 and c["late"] == 1 and c["blocks"] == 5
    r.feed(dgram(7, 700))
    assert r.waiting == 1
    assert len(r.flush()) == 1 and r.waiting == 0 and r.counters["gaps"] == 2


@pytest.mark.parametrize("change,counter", [
    (dict(channels=3), "channel_changes"), (dict(rate=2000), "rate_changes"), (dict(lo=1.0), "lo_changes"),
    (dict(gain=100), "gain_changes"), (dict(t_ns=10**12), "time_jumps"),
])
def test_parameter_changes_and_time_jumps_reset(change: dict[str, float], counter: str) -> None:
    r = Reassembler(block_samples=256)
    feed_all(r, [dgram(i, 100 * i) for i in range(3)])
    blocks = [b for b in r.feed(dgram(3, 300, **change))]  # type: ignore[arg-type]
    assert blocks == [] and r.counters[counter] == 1 and r.counters["window_resets"] == 1


def test_sequence_restart_after_reboot() -> None:
    r = Reassembler(block_samples=100)
    feed_all(r, [dgram(i, 100 * i) for i in range(1000, 1005)])
    blocks = feed_all(r, [dgram(i, 100 * i, t_ns=10**15 + i * 10**8) for i in range(3)])
    assert r.counters["seq_restarts"] == 1 and len(blocks) == 3
    feed_all(r, [dgram(i, 100 * i, t_ns=2 * 10**15 + i * 10**8) for i in range(2)])  # reboot into old numbers
    assert r.counters["seq_restarts"] == 2 and r.counters["duplicates"] == 0


def test_flags_over_a_block() -> None:
    r = Reassembler(block_samples=200)
    blocks = [b for d in (dgram(0, 0, flags=2), dgram(1, 100, flags=1 | 4)) for b in r.feed(d)]
    assert len(blocks) == 1 and blocks[0].clipped and blocks[0].test_signal and not blocks[0].pps_locked
    assert r.counters["clipped_blocks"] == 1


def test_injected_faults_are_seen_by_the_decoder_and_the_reassembler() -> None:
    tau = plane_wave_delays_s(0.3, ArrayGeometry())
    iq = synthesize(SignalScene(), tau, 256 * 300, np.random.default_rng(0)).iq
    clean = pack_datagrams(iq, rate_hz=8000, lo_hz=9000.0, t0_ns=10**18, first_seq=2**32 - 50)
    faults = ArrayFaults(dropout_prob=0.02, gap_prob=0.01, gap_datagrams=3, reorder_prob=0.05,
                         duplicate_prob=0.03, crc_error_prob=0.03, garbage_prob=0.03, stuck_channel=5,
                         clock_jump_prob=0.01)
    stream, injected = apply_faults(clean, faults, np.random.default_rng(1))
    assert apply_faults(clean, faults, np.random.default_rng(1))[0] == stream  # deterministic
    assert all(v > 0 for v in injected.values()), injected
    errors: Counter[str] = Counter()
    r = Reassembler()
    blocks = []
    for raw in stream:
        try:
            blocks += r.feed(decode_datagram(raw))
        except ProtocolError as err:
            errors[err.reason] += 1
    c = r.counters
    assert errors["crc"] == injected["crc_errors"]
    assert sum(errors.values()) == injected["crc_errors"] + injected["garbage"]
    assert c["duplicates"] == injected["duplicated"] and c["reordered"] >= injected["reordered"] - 1
    lost = injected["dropped"] + injected["gap_datagrams"] + injected["crc_errors"]
    assert lost - 3 <= c["lost_datagrams"] <= lost
    assert 1 <= c["time_jumps"] <= injected["clock_jumps"] and c["seq_restarts"] == 0
    assert blocks and all(np.ptp(b.iq[:, 5].real) == 0.0 for b in blocks)  # the stuck channel
