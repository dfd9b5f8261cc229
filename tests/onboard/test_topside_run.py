"""``cotrack run`` with a topside node's config (``role: topside``: the support boat, a GPS
and a modem, no array, no controller; ``vehicle/onboard/service.py``). On the stand-alone
modem and GPS emulators (ptys): the node navigates on GPS, broadcasts its position in its
slot (the frames a teammate's modem hears on the same channel are authenticated topside
packets at that position), says how it goes in its own status line, has no mission state to
persist, stops cleanly on SIGTERM, its loop does not spin while it stops, and the run replays
to the same decisions (``cotrack replay``)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
from pathlib import Path

import serial
from proc import COTRACK, running, start, stop, wait_for

from vehicle.comms import state_packet as sp
from vehicle.comms.auth import PacketAuth
from vehicle.comms.keyfile import load_key, write_key
from vehicle.log import read_log

TOPSIDE_ID, AUV_ID = 9, 1
LAT_DEG, LON_DEG = 37.0630, -80.6200  # about 89 m north, 89 m west of the config's datum
DATUM = (37.0622, -80.619)
MAX_FRAMES_PER_S = 60  # the scheduler's deadlines (20 Hz driver polls, 2 Hz navigation, ...) with room


def _records(run: Path, topic: str) -> list[dict]:  # type: ignore[type-arg]
    log = run / "log.jsonl"
    return [r.data for r in read_log(log) if r.topic == topic] if log.exists() else []


def _rxd_lines(port: serial.Serial, buf: bytearray) -> list[str]:
    """The ``$CARXD`` lines the teammate's modem has put out so far (its bytes kept in ``buf``)."""
    buf += port.read(port.in_waiting or 1)
    return [ln.strip() for ln in buf.decode("ascii", "replace").split("\n")[:-1] if ln.startswith("$CARXD")]


def test_a_topside_node_runs_broadcasts_its_gps_position_and_stops_cleanly(tmp_path: Path) -> None:
    key = tmp_path / "team.key"
    write_key(key)
    pty = tmp_path / "pty"
    modems = start(["emulate", "modem", "--pty-dir", str(pty), "--ids", f"{AUV_ID},{TOPSIDE_ID}", "--duration", "60"],
                   tmp_path / "modem.out")
    gps = start(["emulate", "gps", "--pty-dir", str(pty), "--lat", str(LAT_DEG), "--lon", str(LON_DEG),
                 "--duration", "60"], tmp_path / "gps.out")
    cfg = tmp_path / "topside.yaml"
    cfg.write_text("\n".join([
        f"id: {TOPSIDE_ID}", "role: topside", f"team: [{AUV_ID}, {TOPSIDE_ID}]",
        f"datum_lat_deg: {DATUM[0]}", f"datum_lon_deg: {DATUM[1]}",
        "comms:", f"  key_file: {key}", "  interval_s: 2.0",
        "devices:", f"  modem: serial://{pty / f'modem{TOPSIDE_ID}'}?baud=19200",
        f"  gps: serial://{pty / 'gps'}?baud=9600",
        "service:", f"  state_dir: {tmp_path / 'state'}", "  status_period_s: 1.0", "  persist_period_s: 1.0"]) + "\n")
    run = tmp_path / "run"
    buf = bytearray()
    with running(modems, gps):
        wait_for(lambda: (pty / f"modem{AUV_ID}").exists() and (pty / "gps").exists(), 15.0, "the emulators' ptys")
        port = serial.Serial(str(pty / f"modem{AUV_ID}"), 19200, timeout=0)
        p = start(["run", "--config", str(cfg), "--run-dir", str(run)], tmp_path / "run.out")
        try:
            wait_for(lambda: len(_rxd_lines(port, buf)) >= 2, 40.0, "two topside frames heard by the teammate's modem")
            assert stop(p, signal.SIGTERM) == 0
        finally:
            stop(p)
            lines = _rxd_lines(port, buf)
            port.close()
    info = json.loads((run / "run.json").read_text())
    assert info["vehicle_id"] == TOPSIDE_ID and info["exit_status"] == 0 and info["stop_reason"] == "SIGTERM"
    assert not info["resumed"] and not (tmp_path / "state" / f"state-v{TOPSIDE_ID}.json").exists()
    assert info["loop"]["deadline_frames"] < MAX_FRAMES_PER_S * info["end_t_s"], info["loop"]
    events = _records(run, "event")
    assert not [e for e in events if e["level"] == "error"], events
    assert any(e["component"] == "status" and e["text"].startswith(f"topside {TOPSIDE_ID}: nav gps") for e in events)
    assert events[-1]["text"].startswith("stopped (SIGTERM), exit status 0")
    assert not _records(run, "command") and not _records(run, "mission")  # it commands nothing
    nav = _records(run, "nav")[-1]
    assert nav["source"] == "gps"
    # what the teammate heard: authenticated packets from the topside, flagged so, at its GPS position
    north_m = math.radians(LAT_DEG - DATUM[0]) * 6_371_000.0
    east_m = math.radians(LON_DEG - DATUM[1]) * 6_371_000.0 * math.cos(math.radians(DATUM[0]))
    auth = PacketAuth(load_key(key), 1, 120.0)
    frames = [bytes.fromhex(ln.split(",")[-1].split("*")[0]) for ln in lines]
    assert len(frames) >= 2 and all(ln.split(",")[1] == str(TOPSIDE_ID) for ln in lines)
    for wire in frames:
        payload, tag = PacketAuth.split(wire)
        pkt = sp.decode(payload, info["started_utc_s"])
        assert auth.check_tag(payload, tag, pkt.sender_id, pkt.stamp_utc_s) == "ok"
        assert pkt.sender_id == TOPSIDE_ID and pkt.flags & sp.FLAG_TOPSIDE and pkt.flags & sp.FLAG_AT_SURFACE
        assert math.hypot(pkt.north_m - north_m, pkt.east_m - east_m) < 15.0
    res = subprocess.run([COTRACK, "replay", str(run), "--out", str(tmp_path / "replay")], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert json.loads((tmp_path / "replay" / "replay.json").read_text())["same_decisions"]
