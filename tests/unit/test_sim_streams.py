"""The in-memory HAL streams satisfy the HAL protocols and behave like cables and UDP."""

from __future__ import annotations

import pytest

from hal import ByteStream, Datagram, DeviceError
from sim_backend.streams import DatagramNet, SimDevices, pipe


def test_pipe_is_a_bidirectional_ordered_byte_stream() -> None:
    a, b = pipe("sim://host", "sim://device")
    assert isinstance(a, ByteStream) and isinstance(b, ByteStream)
    a.write(b"$CCCFQ,SRC*3A\r\n")
    a.write(b"more")
    assert b.read(5) == b"$CCCF" and b.read() == b"Q,SRC*3A\r\nmore" and b.read() == b""
    b.write(b"reply")
    assert a.read() == b"reply"
    b.close()
    assert a.write(b"lost") == 4  # the far end is gone: the bytes go nowhere
    with pytest.raises(DeviceError, match="sim://device"):
        b.read()


def test_datagram_net_delivers_by_address_and_drops_when_full() -> None:
    net = DatagramNet()
    host = net.bind("sim://host", ("10.0.0.1", 5601))
    arr = net.bind("sim://array", ("10.0.0.2", 5601))
    assert isinstance(host, Datagram)
    arr.send(b"TWA1...", ("10.0.0.1", 5601))
    arr.send(b"nobody", ("10.0.0.9", 1))
    assert host.recv() == (b"TWA1...", ("10.0.0.2", 5601)) and host.recv() is None
    host.maxlen = 2
    for _ in range(5):
        arr.send(b"x", ("10.0.0.1", 5601))
    assert len(host.queue) == 2 and host.dropped == 3
    with pytest.raises(DeviceError):
        net.bind("sim://again", ("10.0.0.1", 5601))


def test_sim_devices_open_by_uri() -> None:
    dev = SimDevices()
    a, _ = pipe("sim://modem1", "sim://modem1-emulator")
    dev.register_stream("modem1", a)
    assert dev.open_stream("sim://modem1") is a
    with pytest.raises(DeviceError, match="no simulated byte stream named 'gps'"):
        dev.open_stream("sim://gps")
    with pytest.raises(DeviceError, match="sim:// devices only"):
        dev.open_stream("serial:///dev/ttyUSB0")
