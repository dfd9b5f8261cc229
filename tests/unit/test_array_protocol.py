"""TWA1 wire protocol (drivers/hydrophone_array/PROTOCOL.md): byte-level vectors written by
hand from the table, round trips, every malformed input, and the control lines (reassembly is in
test_array_reassembly.py)."""

from __future__ import annotations

import json
import math
import struct
import zlib

import numpy as np
import pytest

from drivers.hydrophone_array import control as ctl
from drivers.hydrophone_array.protocol import (
    MAX_LO_HZ,
    MAX_RATE_HZ,
    MAX_T_NS,
    ArrayDatagram,
    DataFlags,
    ProtocolError,
    SampleFormat,
    decode_datagram,
    encode_datagram,
)


def build(*, magic: bytes = b"TWA1", version: int = 1, flags: int = 0, channels: int = 2, fmt: int = 1,
          seq: int = 0, t_ns: int = 0, rate: int = 8000, lo: float = 9000.0, samples: int | None = None,
          gain: int = 0, fs: float = 1e6, payload: bytes = b"", crc: int | None = None) -> bytes:
    """A datagram assembled field by field from the PROTOCOL.md table (not the module's Struct)."""
    if samples is None:
        samples = len(payload) // (channels * 2 * (2 if fmt == 1 else 4))
    head = (magic + struct.pack(">B", version) + struct.pack(">B", flags) + struct.pack(">B", channels)
            + struct.pack(">B", fmt) + struct.pack(">I", seq) + struct.pack(">Q", t_ns)
            + struct.pack(">I", rate) + struct.pack(">d", lo) + struct.pack(">H", samples)
            + struct.pack(">h", gain) + struct.pack(">f", fs))
    body = head + payload
    return body + struct.pack(">I", zlib.crc32(body) if crc is None else crc)


# ------------------------------------------------------------------ fixed vectors
INT16_HEADER_HEX = (
    "54574131"          # magic TWA1
    "01"                # version 1
    "06"                # flags: PPS locked | test signal
    "02"                # C = 2
    "01"                # format 1, int16
    "deadbeef"          # sequence
    "0123456789abcdef"  # t_ns
    "00001f40"          # 8000 Hz
    "40c28e0000000000"  # LO 9500.0 Hz (f64)
    "0002"              # S = 2
    "ff06"              # gain -250 = -2.50 dB
    "49742400"          # full scale 1e6 uPa (f32)
)
INT16_PAYLOAD_HEX = "0001ffff" "7fff8000" "00000100" "fffe0003"  # (1,-1) (32767,-32768) | (0,256) (-2,3)
INT16_COUNTS = np.array([[1 - 1j, 32767 - 32768j], [256j, -2 + 3j]])


def test_int16_vector_decodes_and_encodes_byte_exact() -> None:
    body = bytes.fromhex(INT16_HEADER_HEX + INT16_PAYLOAD_HEX)
    raw = body + struct.pack(">I", zlib.crc32(body))
    assert raw == build(flags=6, seq=0xDEADBEEF, t_ns=0x0123456789ABCDEF, lo=9500.0, gain=-250,
                        payload=bytes.fromhex(INT16_PAYLOAD_HEX))
    d = decode_datagram(raw)
    assert (d.version, d.flags, d.channels, d.sample_format, d.samples) == (1, 6, 2, 1, 2)
    assert (d.seq, d.t_ns, d.rate_hz, d.lo_hz, d.gain_cdb, d.full_scale_upa) == (
        0xDEADBEEF, 0x0123456789ABCDEF, 8000, 9500.0, -250, 1e6)
    assert d.pps_locked and d.test_signal and not d.clipped and d.gain_db == -2.5
    assert d.iq.dtype == np.complex64 and d.iq.shape == (2, 2)
    np.testing.assert_array_equal(d.iq, INT16_COUNTS / 32768.0)
    assert encode_datagram(d) == raw


def test_float32_vector_decodes_and_encodes_byte_exact() -> None:
    body = bytes.fromhex(
        "54574131" "01" "01" "01" "02" "00000000" "000000003b9aca00" "000003e8" "0000000000000000"
        "0002" "0000" "487a0000"          # S = 2, gain 0, full scale 2.56e5 uPa
        "3f000000" "be800000"             # sample 0: (0.5, -0.25)
        "3f800000" "bf800000")            # sample 1: (1.0, -1.0)
    raw = body + struct.pack(">I", zlib.crc32(body))
    d = decode_datagram(raw)
    assert (d.sample_format, d.channels, d.samples, d.t_ns, d.rate_hz, d.lo_hz) == (2, 1, 2, 10**9, 1000, 0.0)
    assert d.clipped and not d.pps_locked and d.full_scale_upa == 2.56e5
    np.testing.assert_array_equal(d.iq, np.array([[0.5 - 0.25j], [1.0 - 1.0j]], dtype=np.complex64))
    assert encode_datagram(d) == raw


@pytest.mark.parametrize("fmt", [1, 2])
@pytest.mark.parametrize("flags", [0, 1, 2, 4, 3, 5, 6, 7, 0xFA])
def test_every_flag_both_formats(fmt: int, flags: int) -> None:
    payload = (struct.pack(">4h", 100, -100, 7, 8) if fmt == 1 else struct.pack(">4f", 0.25, -0.5, 0.0, 1.0))
    raw = build(flags=flags, fmt=fmt, channels=2, payload=payload)
    d = decode_datagram(raw)
    assert d.flags == flags
    assert (d.clipped, d.pps_locked, d.test_signal) == (bool(flags & 1), bool(flags & 2), bool(flags & 4))
    assert encode_datagram(d) == raw
    assert DataFlags(flags) & DataFlags.CLIPPED == (flags & 1)


@pytest.mark.parametrize("fmt", [SampleFormat.INT16, SampleFormat.FLOAT32])
def test_round_trip_random(fmt: SampleFormat) -> None:
    rng = np.random.default_rng(3)
    iq = (rng.uniform(-0.9, 0.9, (97, 8)) + 1j * rng.uniform(-0.9, 0.9, (97, 8))).astype(np.complex64)
    d = ArrayDatagram(seq=2**32 - 1, t_ns=MAX_T_NS, rate_hz=MAX_RATE_HZ, lo_hz=MAX_LO_HZ, iq=iq, flags=7,
                      sample_format=int(fmt), gain_cdb=-32768, full_scale_upa=3.5)
    raw = encode_datagram(d)
    assert len(raw) == 44 + 97 * 8 * 2 * (2 if fmt == 1 else 4)
    e = decode_datagram(raw)
    assert (e.seq, e.t_ns, e.rate_hz, e.lo_hz, e.flags, e.gain_cdb, e.full_scale_upa) == (
        2**32 - 1, MAX_T_NS, MAX_RATE_HZ, MAX_LO_HZ, 7, -32768, 3.5)
    tol = 0.5 / 32768 if fmt == 1 else 0.0
    assert np.abs(e.iq.real - iq.real).max() <= tol and np.abs(e.iq.imag - iq.imag).max() <= tol
    assert encode_datagram(e) == raw


def test_int16_clipping_sets_flag_and_saturates() -> None:
    iq = np.array([[1.5 - 2.0j, 0.1]], dtype=np.complex64)
    d = decode_datagram(encode_datagram(ArrayDatagram(seq=0, t_ns=0, rate_hz=1, lo_hz=0.0, iq=iq, flags=0)))
    assert d.clipped
    assert d.iq[0, 0] == np.complex64(32767 / 32768 - 1j)


# ------------------------------------------------------------------ malformed datagrams
GOOD = build(payload=struct.pack(">4h", 1, 2, 3, 4))


def _flip(raw: bytes, index: int) -> bytes:
    b = bytearray(raw)
    b[index] ^= 0x10
    return bytes(b)


NAN_PAYLOAD = struct.pack(">4f", 0.0, math.nan, 0.0, 0.0)
BAD_CASES = {
    "empty bytes": (b"", "truncated"),
    "43 bytes": (GOOD[:43], "truncated"),
    "oversized": (GOOD + bytes(65508 - len(GOOD)), "oversized"),
    "magic": (build(magic=b"TWA2", payload=bytes(8)), "bad_magic"),
    "version 2": (build(version=2, payload=bytes(8)), "bad_version"),
    "version 0": (build(version=0, payload=bytes(8)), "bad_version"),
    "format 3": (build(fmt=3, samples=1, payload=bytes(8)), "bad_format"),
    "format 0": (build(fmt=0, samples=1, payload=bytes(8)), "bad_format"),
    "0 channels": (build(channels=0, samples=1, payload=b""), "bad_channels"),
    "0 samples": (build(samples=0, payload=b""), "empty"),
    "one byte short": (GOOD[:-5] + GOOD[-4:], "length_mismatch"),
    "one byte long": (build(samples=1, payload=bytes(9)), "length_mismatch"),
    "header says more": (build(samples=3, payload=bytes(8)), "length_mismatch"),
    "tail cut": (GOOD[:-1], "length_mismatch"),
    "payload bit": (_flip(GOOD, 41), "crc"),
    "header bit": (_flip(GOOD, 13), "crc"),
    "crc bit": (_flip(GOOD, len(GOOD) - 1), "crc"),
    "rate 0": (build(rate=0, payload=bytes(8)), "bad_field"),
    # header bounds (PROTOCOL.md): a valid CRC does not make an absurd value usable (issue 7, item 1)
    "65 channels": (build(channels=65, payload=bytes(65 * 4)), "bad_channels"),
    "rate above 10 MHz": (build(rate=10_000_001, payload=bytes(8)), "bad_field"),
    "rate 2^32-1": (build(rate=2**32 - 1, payload=bytes(8)), "bad_field"),
    "lo negative": (build(lo=-1.5, payload=bytes(8)), "bad_field"),
    "lo above 10 MHz": (build(lo=10_000_000.5, payload=bytes(8)), "bad_field"),
    "lo 4.1e157": (build(lo=4.1e157, payload=bytes(8)), "bad_field"),
    "lo 1e308": (build(lo=1e308, payload=bytes(8)), "bad_field"),
    "full scale below 1 uPa": (build(fs=0.5, payload=bytes(8)), "bad_field"),
    "full scale above 260 dB": (build(fs=1e14, payload=bytes(8)), "bad_field"),
    "full scale negative": (build(fs=-1e6, payload=bytes(8)), "bad_field"),
    "time after 2100": (build(t_ns=MAX_T_NS + 1, payload=bytes(8)), "bad_field"),
    "time 2^64-1": (build(t_ns=2**64 - 1, payload=bytes(8)), "bad_field"),
    "full scale 0": (build(fs=0.0, payload=bytes(8)), "bad_field"),
    "full scale nan": (build(fs=math.nan, payload=bytes(8)), "bad_field"),
    "lo nan": (build(lo=math.nan, payload=bytes(8)), "nonfinite"),
    "lo inf": (build(lo=-math.inf, payload=bytes(8)), "nonfinite"),
    "float nan": (build(fmt=2, channels=2, payload=NAN_PAYLOAD), "nonfinite"),
    "float inf": (build(fmt=2, channels=1, payload=struct.pack(">2f", math.inf, 0.0)), "nonfinite"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_malformed_datagram(case: str) -> None:
    raw, reason = BAD_CASES[case]
    with pytest.raises(ProtocolError) as err:
        decode_datagram(raw)
    assert err.value.reason == reason
    assert type(err.value) is not ProtocolError  # a specific subclass
    assert err.value.raw == raw
    assert raw[:16].hex() in str(err.value) and f"({len(raw)} bytes)" in str(err.value)
    assert len(str(err.value)) < 400  # the hex excerpt is truncated


def test_encoder_refuses_what_the_header_cannot_carry() -> None:
    iq = np.zeros((1, 1), np.complex64)
    for bad in (dict(seq=-1), dict(seq=2**32), dict(rate_hz=0), dict(lo_hz=math.nan), dict(gain_cdb=40000)):
        fields = dict(seq=0, t_ns=0, rate_hz=1, lo_hz=0.0) | bad
        with pytest.raises(ValueError):
            encode_datagram(ArrayDatagram(iq=iq, **fields))
    with pytest.raises(ValueError):
        big = np.zeros((2100, 8), np.complex64)  # 2100 x 8 int16 samples do not fit in 65507 bytes
        encode_datagram(ArrayDatagram(seq=0, t_ns=0, rate_hz=1, lo_hz=0.0, iq=big))
    with pytest.raises(ValueError):
        encode_datagram(ArrayDatagram(seq=0, t_ns=0, rate_hz=1, lo_hz=0.0, sample_format=2,
                                      iq=np.full((1, 1), np.nan, np.complex64)))


# ------------------------------------------------------------------ control lines
COMMANDS: dict[bytes, ctl.ControlCommand] = {
    b"PING\n": ctl.Ping(), b"START\n": ctl.Start(), b"STOP\n": ctl.Stop(), b"STATUS\n": ctl.QueryStatus(),
    b"SET DEST 10.0.0.2 5601\n": ctl.SetDest("10.0.0.2", 5601), b"SET LO 9500\n": ctl.SetLo(9500.0),
    b"SET LO 9500.25\n": ctl.SetLo(9500.25), b"SET RATE 8000\n": ctl.SetRate(8000),
    b"SET GAIN -3.25\n": ctl.SetGain(-3.25), b"SET BLOCK 256\n": ctl.SetBlock(256),
}


@pytest.mark.parametrize("line", sorted(COMMANDS))
def test_command_lines(line: bytes) -> None:
    assert ctl.encode_command(COMMANDS[line]) == line
    assert ctl.decode_command(line) == COMMANDS[line]
    assert ctl.decode_command(line[:-1] + b"\r\n") == COMMANDS[line]


BAD_COMMANDS = {
    b"\n": "bad_line",
    b"PING\x00\n": "bad_line",
    "PING \u00e9\n".encode(): "bad_line",
    b"SET BLOCK " + b"9" * 1100 + b"\n": "bad_line",
    b"RESET\n": "unknown_command",
    b"ping\n": "unknown_command",
    b"SET COLOR red\n": "unknown_command",
    b"SET LO\n": "bad_argument",
    b"SET DEST host\n": "bad_argument",
    b"SET LO abc\n": "bad_argument",
    b"SET LO nan\n": "bad_argument",
    b"SET LO -1\n": "bad_argument",
    b"SET RATE 0\n": "bad_argument",
    b"SET RATE 8000.5\n": "bad_argument",
    b"SET RATE 4294967296\n": "bad_argument",
    b"SET RATE 10000001\n": "bad_argument",
    b"SET LO 10000000.5\n": "bad_argument",
    b"SET LO 1e308\n": "bad_argument",
    b"SET GAIN 400\n": "bad_argument",
    b"SET BLOCK 0\n": "bad_argument",
    b"SET BLOCK 65536\n": "bad_argument",
    b"SET DEST h 0\n": "bad_argument",
    b"SET DEST h 65536\n": "bad_argument",
    b"SET DEST h -1\n": "bad_argument",
}


@pytest.mark.parametrize("line", sorted(BAD_COMMANDS))
def test_bad_command_lines(line: bytes) -> None:
    with pytest.raises(ProtocolError) as err:
        ctl.decode_command(line)
    assert err.value.reason == BAD_COMMANDS[line]
    assert line[:8].hex() in str(err.value)


def test_replies_and_status() -> None:
    assert ctl.encode_reply(ctl.PONG) == b"OK PONG\n" and ctl.decode_reply(b"OK PONG\n") == ctl.PONG
    assert ctl.encode_reply(ctl.OkReply()) == b"OK\n" and ctl.decode_reply(b"OK\r\n") == ctl.OkReply("")
    assert ctl.encode_reply(ctl.ErrReply("not streaming")) == b"ERR not streaming\n"
    assert ctl.decode_reply(b"ERR rate 3 Hz unsupported\n") == ctl.ErrReply("rate 3 Hz unsupported")
    for bad in (b"FOO\n", b"ERR\n", b"ERR  \n", b"OKAY\n", b"\n"):
        with pytest.raises(ProtocolError) as err:
            ctl.decode_reply(bad)
        assert err.value.reason in ("bad_reply", "bad_line")
    line = (b'OK {"streaming": true, "lo_hz": 9000.0, "rate_hz": 8000, "gain_db": 20, "block": 256,'
            b' "seq": 1234, "pps_locked": false, "extra": 1}\n')
    st = ctl.decode_status(line)
    assert st == ctl.ArrayStatus(True, 9000.0, 8000, 20.0, 256, 1234, False)
    assert ctl.decode_status(ctl.encode_status(st)) == st
    assert json.loads(ctl.encode_status(st)[3:]) == {
        "streaming": True, "lo_hz": 9000.0, "rate_hz": 8000, "gain_db": 20.0, "block": 256, "seq": 1234,
        "pps_locked": False}


STATUS_OK = {"streaming": True, "lo_hz": 0, "rate_hz": 1, "gain_db": 0, "block": 1, "seq": 0,
             "pps_locked": True}


def _status_line(**change: object) -> bytes:
    return b"OK " + json.dumps(STATUS_OK | change).encode() + b"\n"


@pytest.mark.parametrize("line", [
    b"OK {}\n", b"OK [1]\n", b"OK {not json\n", b"ERR busy\n", b"OK\n",
    _status_line(streaming=1), _status_line(rate_hz=True), _status_line(lo_hz=math.nan),
    _status_line(block=-1), _status_line(seq=1.5), _status_line(gain_db="3"),
])
def test_bad_status(line: bytes) -> None:
    with pytest.raises(ProtocolError) as err:
        ctl.decode_status(line)
    assert err.value.reason == "bad_status"


def test_line_buffer_splits_and_drops_overlong_lines() -> None:
    buf = ctl.LineBuffer(max_line_bytes=16)
    assert buf.feed(b"OK PO") == []
    assert buf.feed(b"NG\nOK\nERR x\nOK 1") == [b"OK PONG", b"OK", b"ERR x"]
    assert buf.feed(b"23456789012345678901") == [] and buf.overlong == 1
    assert buf.feed(b"still the same line\nOK\n") == [b"OK"]
    assert buf.overlong == 1 and buf.last_overlong.startswith(b"OK 1234")
