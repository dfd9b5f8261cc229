"""``cotrack emulate array --dest udp://127.0.0.1:5601 --control tcp://127.0.0.1:5600
--bearing-deg 30 --snr-db 5 [--duration S] [--pace 1.0] [--freq-hz 10000] ...``: the towed-array
emulator on real sockets for a bench (hardware-in-loop), paced against the host clock.

A static array (front element at the origin, axis north) hears a source at the paper's
bearing ``--bearing-deg`` (math.md 2.1: 0 broadside, -90 bow endfire; on the starboard side)
and ``--range-m``, with per-element SNR ``--snr-db`` per complex sample at the power-on rate
(the emulator's reference band). Data goes over UDP to ``--dest`` (streaming from power-on,
unless ``--wait-start``); ``--control`` is a TCP listening address answering the TWA1 control
protocol, one client at a time (a new connection replaces the old one), so the host may
``SET DEST`` elsewhere, change the rate, LO, gain, block, ``STOP`` and ``START``.

Time: host time from ``hal.linux.MonotonicClock`` (the only wall-clock reader), scaled by
``--pace`` (2: twice real time); UTC stamps start at the host's UTC, PPS-locked at pace 1
(at any other pace the array clock runs fast or slow, so the PPS flag is cleared).
This file is bench tooling: it uses the ``socket`` module directly for the listening socket.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
from urllib.parse import urlsplit

import numpy as np

from drivers.hydrophone_array.protocol import SampleFormat
from hal.hal import DeviceError
from hal.linux.clock import MonotonicClock
from hal.linux.devices import LinuxDevices
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, EmulatorConfig, EmulatorFaults, Truth
from sim_backend.devices.hydrophone_array.signal import ArrayFaults, ArrayGeometry

STEP_HOST_S = 0.01  # host seconds between emulator steps


class PacedClock:
    """The emulator's ``Clock``: host monotonic time x ``pace`` (s), UTC from the host's UTC at start."""

    def __init__(self, host: MonotonicClock, pace: float) -> None:
        self.host, self.pace = host, pace
        self.utc0_s = host.utc_s()

    def now_s(self) -> float:
        return self.host.now_s() * self.pace

    def utc_s(self) -> float:
        return self.utc0_s + self.now_s()


class SocketStream:
    """An accepted TCP connection as a non-blocking ``ByteStream``; EOF raises ``DeviceError``."""

    def __init__(self, sock: socket.socket, uri: str) -> None:
        self.sock, self.uri = sock, uri
        sock.setblocking(False)

    def read(self, max_bytes: int = 4096) -> bytes:
        try:
            data = self.sock.recv(max_bytes)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise DeviceError(f"{self.uri}: {exc}") from exc
        if not data:
            raise DeviceError(f"{self.uri}: connection closed by the host")
        return data

    def write(self, data: bytes) -> int:
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise DeviceError(f"{self.uri}: {exc}") from exc
        return len(data)

    def fileno(self) -> int | None:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


def _host_port(uri: str, scheme: str) -> tuple[str, int]:
    parts = urlsplit(uri)
    if parts.scheme != scheme or parts.hostname is None or parts.port is None:
        raise ValueError(f"{uri}: expected {scheme}://HOST:PORT")
    return parts.hostname, parts.port


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="cotrack emulate array", description=__doc__.split("\n\n")[0])
    p.add_argument("--dest", default="udp://127.0.0.1:5601", help="where the data goes (udp://HOST:PORT)")
    p.add_argument("--control", default="tcp://127.0.0.1:5600", help="control listening address ('' for none)")
    p.add_argument("--bearing-deg", type=float, default=30.0, help="paper bearing h of the source, deg")
    p.add_argument("--range-m", type=float, default=100.0, help="range of the source, m")
    p.add_argument("--snr-db", type=float, default=5.0, help="SNR per element per complex sample, dB")
    p.add_argument("--freq-hz", type=float, default=10_000.0, help="source tone frequency, Hz")
    p.add_argument("--source", choices=("tone", "noise"), default="tone", help="tone, or band-limited noise")
    p.add_argument("--rate", type=int, default=512, help="power-on complex sample rate, Hz")
    p.add_argument("--lo-hz", type=float, help="power-on LO, Hz (default: freq - rate/4)")
    p.add_argument("--block", type=int, default=128, help="power-on samples per datagram")
    p.add_argument("--gain-db", type=float, default=20.0, help="power-on analog gain, dB")
    p.add_argument("--format", choices=("int16", "float32"), default="int16", help="sample format")
    p.add_argument("--elements", type=int, default=8)
    p.add_argument("--spacing", type=float, default=0.074, help="element spacing, m")
    p.add_argument("--sound-speed", type=float, default=1480.0, help="m/s")
    p.add_argument("--dropout", type=float, default=0.0, help="fault: datagram loss probability")
    p.add_argument("--crc-errors", type=float, default=0.0, help="fault: corrupted datagram probability")
    p.add_argument("--garbage", type=float, default=0.0, help="fault: garbage datagram probability")
    p.add_argument("--wait-start", action="store_true", help="stream only after START")
    p.add_argument("--duration", type=float, default=0.0, help="host seconds to run (0: until Ctrl-C)")
    p.add_argument("--pace", type=float, default=1.0, help="emulated seconds per host second")
    p.add_argument("--seed", type=int, default=1)
    return p.parse_args(argv)


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    try:
        dest = _host_port(a.dest, "udp")
        listen = _host_port(a.control, "tcp") if a.control else None
        if not (a.pace > 0 and a.range_m > 0 and a.rate > 0 and a.block > 0):
            raise ValueError("--pace, --range-m, --rate and --block must be positive")
        data = LinuxDevices().open_datagram("udp://0.0.0.0:0")
    except (ValueError, DeviceError) as exc:
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return 2
    host = MonotonicClock()
    clock = PacedClock(host, a.pace)
    cfg = EmulatorConfig(
        geometry=ArrayGeometry(a.elements, a.spacing, a.sound_speed), tone_hz=a.freq_hz, source=a.source,
        reference_band_hz=float(a.rate), tow_length_m=0.0, rate_hz=a.rate, block=a.block, gain_db=a.gain_db,
        lo_hz=a.lo_hz if a.lo_hz is not None else max(0.0, a.freq_hz - a.rate / 4.0),
        sample_format=SampleFormat.FLOAT32 if a.format == "float32" else SampleFormat.INT16)
    faults = EmulatorFaults(stream=ArrayFaults(dropout_prob=a.dropout, crc_error_prob=a.crc_errors,
                                               garbage_prob=a.garbage), pps_lost=a.pace != 1.0)
    emu = ArrayEmulator(cfg, data, clock, np.random.default_rng(a.seed), lambda _r: a.snr_db, faults,
                        dest=dest, streaming=not a.wait_start)
    h = math.radians(a.bearing_deg)
    src_n, src_e = -a.range_m * math.sin(h), a.range_m * math.cos(h)  # sin h = -e_a . l, starboard
    server: socket.socket | None = None
    if listen is not None:
        server = socket.create_server(listen, reuse_port=False)
        server.setblocking(False)
    print(f"array emulator: data to {dest[0]}:{dest[1]}, control on {a.control or '(none)'}, "
          f"h {a.bearing_deg:g} deg, SNR {a.snr_db:g} dB per sample, pace {a.pace:g}", file=sys.stderr, flush=True)
    try:
        while not (a.duration > 0 and host.now_s() >= a.duration):
            if server is not None:
                try:
                    conn, peer = server.accept()
                    emu.control.connect(SocketStream(conn, f"tcp://{peer[0]}:{peer[1]}"))
                except BlockingIOError:
                    pass
            t = clock.now_s()
            emu.observe(Truth(t, 0.0, 0.0, 0.0, src_n, src_e))
            try:
                emu.step(t)
            except DeviceError as exc:
                print(f"cotrack: emulator: {exc}", file=sys.stderr)
            host.sleep(STEP_HOST_S)
    except KeyboardInterrupt:
        pass
    finally:
        emu.control.drop()
        if server is not None:
            server.close()
        data.close()
    print(f"array emulator: {emu.datagrams_sent} datagrams sent, {emu.control.commands} commands",
          file=sys.stderr)
    return 0
