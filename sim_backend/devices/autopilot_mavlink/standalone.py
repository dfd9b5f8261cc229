"""``cotrack emulate autopilot (--tcp HOST:PORT | --udp HOST:PORT [--peer HOST:PORT] | --pty PATH)
[--pace K] [--duration S] [--heading-deg H] [faults]``: the twin autopilot stand-alone, for a bench
(hardware-in-loop, a ground station, ``cotrack probe autopilot``).

The twin (:class:`~.emulator.AutopilotTwin`) and its body (:class:`~.sim_setup.TwinBody`, the
unicycle with the world's depth response) run the lockstep code paced against the host clock
(``hal.linux``): ``--pace K`` runs K simulated seconds per host second (as ArduSub's
``--speedup``; give the driver the same ``--clock-rate``). Links: ``--tcp`` listens and serves one
client at a time (as the SITL's ``tcp:5760``); ``--udp`` binds and answers whoever spoke last, or
sends to ``--peer`` from the start (as an autopilot sending to a GCS on 14550); ``--pty`` makes a
pty and links its slave at PATH (open it as ``pty://PATH`` or as a serial port). ``--duration``
is in host seconds (0: until Ctrl-C or SIGTERM). Faults as in ``AutopilotFaults``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import socket
import sys
from pathlib import Path
from types import FrameType

from hal.hal import DeviceError
from hal.linux.clock import MonotonicClock
from hal.linux.devices import LinuxDevices
from hal.rng import RngFactory
from hal.streams import ByteStream, Datagram
from sim_backend.clock import SimClock
from sim_backend.devices.autopilot_mavlink import AutopilotFaults, TwinSettings
from sim_backend.devices.autopilot_mavlink.emulator import AutopilotTwin
from sim_backend.devices.autopilot_mavlink.sim_setup import STEP_S, TwinBody
from sim_backend.devices.hydrophone_array.standalone import SocketStream
from sim_backend.devices.micromodem.standalone import PtyStream


class DatagramStream:
    """A UDP endpoint as the twin's byte stream: what arrives is read in order; what is written
    goes to the peer (given, or the last sender) as one datagram per write."""

    def __init__(self, dgram: Datagram, peer: tuple[str, int] | None) -> None:
        self.uri, self.dgram, self.peer, self._fixed = dgram.uri, dgram, peer, peer is not None

    def read(self, max_bytes: int = 65536) -> bytes:
        out = bytearray()
        while len(out) < max_bytes and (got := self.dgram.recv()) is not None:
            out += got[0]
            if not self._fixed:
                self.peer = got[1]
        return bytes(out)

    def write(self, data: bytes) -> int:
        if self.peer is not None:
            self.dgram.send(data, self.peer)
        return len(data)

    def fileno(self) -> int | None:
        return self.dgram.fileno()

    def close(self) -> None:
        self.dgram.close()


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, found {text!r}")
    return host, int(port)


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="cotrack emulate autopilot", description=__doc__.split("\n\n")[0])
    link = ap.add_mutually_exclusive_group(required=True)
    link.add_argument("--tcp", type=_host_port, help="listen here, e.g. 127.0.0.1:5760")
    link.add_argument("--udp", type=_host_port, help="bind here, e.g. 127.0.0.1:14551")
    link.add_argument("--pty", type=Path, help="make a pty and link its slave here")
    ap.add_argument("--peer", type=_host_port, help="with --udp: send to this address from the start")
    ap.add_argument("--pace", type=float, default=1.0, help="simulated seconds per host second")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after this many host seconds (0: never)")
    ap.add_argument("--heading-deg", type=float, default=0.0, help="heading at boot")
    ap.add_argument("--lat", type=float, default=37.0622, help="latitude of the start position, deg")
    ap.add_argument("--lon", type=float, default=-80.6190, help="longitude of the start position, deg")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--crc-garbage-every", type=int, default=0, help="every Nth frame with a broken CRC")
    ap.add_argument("--garbage-every-s", type=float, default=0.0, help="random bytes this often (sim s)")
    ap.add_argument("--latency-s", type=float, default=0.0, help="delay every byte out (sim s)")
    ap.add_argument("--reboot-at-s", type=float, default=math.inf, help="reboot once at this sim time")
    ap.add_argument("--heartbeat-loss", action="store_true", help="send no HEARTBEAT")
    return ap.parse_args(argv)


def main(argv: list[str]) -> int:
    a = parse_args(argv)
    if not (a.pace > 0 and math.isfinite(a.pace)) or a.latency_s < 0 or a.crc_garbage_every < 0:
        print("cotrack emulate autopilot: error: need --pace > 0, --latency-s >= 0, --crc-garbage-every >= 0",
              file=sys.stderr)
        return 2
    host = MonotonicClock()
    clock = SimClock(host.utc_s())
    body = TwinBody(math.radians(a.heading_deg))
    faults = AutopilotFaults(crc_garbage_every=a.crc_garbage_every, garbage_every_s=a.garbage_every_s,
                             latency_s=a.latency_s, reboot_at_s=a.reboot_at_s, heartbeat_loss=a.heartbeat_loss)
    twin = AutopilotTwin(clock, RngFactory(a.seed).stream("twin"), body.truth(), (a.lat, a.lon), TwinSettings(),
                         faults)
    body.command.source = twin.command
    twin.join_writes = False  # on a real link, a frame per write (a datagram each on UDP)
    server: socket.socket | None = None
    pty: PtyStream | None = None
    try:
        if a.tcp is not None:
            server = socket.create_server(a.tcp)
            server.setblocking(False)
            where = f"tcp://{a.tcp[0]}:{a.tcp[1]}"
        elif a.udp is not None:
            twin.attach(DatagramStream(LinuxDevices().open_datagram(f"udp://{a.udp[0]}:{a.udp[1]}"), a.peer))
            where = f"udp://{a.udp[0]}:{a.udp[1]}" + (f" -> {a.peer[0]}:{a.peer[1]}" if a.peer else "")
        else:
            pty = PtyStream(f"pty://{a.pty}")
            with contextlib.suppress(FileNotFoundError):
                a.pty.unlink()
            a.pty.symlink_to(pty.slave_name)
            twin.attach(pty)
            where = f"pty://{a.pty} ({pty.slave_name})"
    except (OSError, DeviceError) as exc:
        print(f"cotrack emulate autopilot: error: {exc}", file=sys.stderr)
        return 2
    print(f"autopilot twin (ArduSub subset, system 1) on {where}, pace {a.pace:g}", file=sys.stderr, flush=True)
    stop = [False]

    def on_signal(_sig: int, _frame: FrameType | None) -> None:
        stop[0] = True

    with contextlib.suppress(ValueError):  # not the main thread (a test runs it in one): Ctrl-C / duration
        signal.signal(signal.SIGTERM, on_signal)
    steps = 0
    try:
        while not stop[0] and not (0 < a.duration <= host.now_s()):
            if server is not None and twin.stream is None:
                with contextlib.suppress(BlockingIOError):
                    conn, peer = server.accept()
                    stream: ByteStream = SocketStream(conn, f"tcp://{peer[0]}:{peer[1]}")
                    twin.attach(stream)
            while (steps + 1) * STEP_S <= host.now_s() * a.pace:
                steps += 1
                clock.set(steps * STEP_S)
                body.step(STEP_S)
                twin.step()
            host.sleep(STEP_S / a.pace / 2.0)
    except KeyboardInterrupt:
        pass
    finally:
        if server is not None:
            server.close()
        if twin.stream is not None:
            twin.stream.close()
        if pty is not None:
            with contextlib.suppress(OSError):
                a.pty.unlink()
    print(f"stopped after {clock.now_s():.1f} simulated s: {dict(twin.counters)}", file=sys.stderr)
    return 0

