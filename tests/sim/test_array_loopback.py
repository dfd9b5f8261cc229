"""The stand-alone array emulator (``cotrack emulate array``) feeding the probe
(``cotrack probe array``) over real loopback sockets on 127.0.0.1: the probe binds an
ephemeral UDP port and tells the emulator with ``SET DEST`` over TCP; every bearing it prints
is within 3 sigma of the true one (issue 3, acceptance).

The emulator runs in a thread at pace 8 (8 emulated seconds per host second), so its clock
is not PPS-locked and the driver maps time by arrival. Both sides are bounded by
``--duration`` (host seconds) and the probe by ``--count``; the join is a hang guard only.
"""

from __future__ import annotations

import json
import math
import socket
import threading

import pytest

from drivers.hydrophone_array import probe
from hal.linux.clock import MonotonicClock
from sim_backend.devices.hydrophone_array import standalone


def _wait_listening(port: int, guard_s: float = 5.0) -> None:
    """Hang guard (host time): until the emulator thread accepts TCP connections on ``port``."""
    clock = MonotonicClock()
    while clock.now_s() < guard_s:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            clock.sleep(0.01)
    raise AssertionError(f"the emulator did not listen on port {port} within {guard_s} s")


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(("bearing_deg", "snr_db"), [(30.0, 0.0), (-50.0, -8.0)])
def test_emulator_to_probe_over_loopback_gives_the_true_bearing(bearing_deg: float, snr_db: float,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    port = _free_tcp_port()
    control = f"tcp://127.0.0.1:{port}"
    emu = threading.Thread(target=standalone.main, daemon=True, args=([
        "--dest", "udp://127.0.0.1:9", "--control", control, "--bearing-deg", str(bearing_deg),
        "--snr-db", str(snr_db), "--duration", "3.5", "--pace", "8", "--wait-start"],))
    emu.start()
    _wait_listening(port)
    try:
        rc = probe.main(["udp://127.0.0.1:0", "--control", control, "--duration", "3", "--count", "6", "--json"])
    finally:
        emu.join(timeout=15.0)
    assert rc == 0 and not emu.is_alive()
    out = capsys.readouterr()
    rows = [json.loads(line) for line in out.out.splitlines() if line.startswith("{")]
    assert len(rows) == 6, out.err
    h_true = math.radians(bearing_deg)
    for r in rows:
        assert {"t_s", "h_rad", "sigma_rad2", "snr_db", "freq_hz"} <= set(r)
        assert abs(r["h_rad"] - h_true) <= 3.0 * math.sqrt(r["sigma_rad2"]), r
        assert r["freq_hz"] == pytest.approx(10_000.0, abs=20.0) and r["detected"]
    assert "bad_datagrams" not in out.err
