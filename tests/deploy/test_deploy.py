"""deploy/ (issue 10): the systemd unit verifies without a word and its exposure is at most 3.0;
deploy/install.sh --root installs the flight profile (no simulator) and the unit it installed
verifies; uninstall.sh removes it; the udev rules give the four stable names.

systemd-analyze verify exits 0 even on errors (peers.md §5.2): any output is a failure. The
install test skips the download of the dependencies (``--pip-args --no-deps``) and lends the
flight venv this venv's numpy, scipy, yaml, serial, pymavlink and orjson through PYTHONPATH (links to
those packages only: the simulator must stay out of reach)."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
UNIT = DEPLOY / "cotrack.service"
FLIGHT_COMMANDS = {"run", "probe", "config", "keygen"}
SIM_COMMANDS = {"sim", "bench", "emulate", "benchmark", "scenario", "plot"}
DEPS = ("numpy", "numpy.libs", "scipy", "scipy.libs", "yaml", "_yaml", "serial", "pymavlink", "lxml", "fastcrc",
        "orjson")


def _analyze(*args: str) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("systemd-analyze")
    assert exe, "systemd-analyze is needed (apt-get install systemd; .ci/run installs it)"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120)


def _verify_silently(unit_text: str, tmp: Path) -> None:
    path = tmp / "cotrack.service"
    path.write_text(unit_text)
    res = _analyze("verify", str(path))
    assert res.stdout == "" and res.stderr == "", f"systemd-analyze verify said:\n{res.stdout}{res.stderr}"


def test_the_unit_verifies_without_a_word(tmp_path: Path) -> None:
    cotrack = Path(sys.executable).with_name("cotrack")
    _verify_silently(UNIT.read_text().replace("/opt/cotrack/venv/bin/cotrack", str(cotrack)), tmp_path)


def test_the_verifier_would_see_a_broken_unit(tmp_path: Path) -> None:
    bad = UNIT.read_text().replace("Restart=on-failure", "Restart=sometimes")
    with pytest.raises(AssertionError, match="restart"):
        _verify_silently(bad.replace("/opt/cotrack/venv/bin/cotrack", str(Path(sys.executable))), tmp_path)


def test_the_security_exposure_is_at_most_3() -> None:
    res = _analyze("security", "--offline=yes", str(UNIT))
    m = re.search(r"Overall exposure level for cotrack\.service: (\d+\.\d+)", res.stdout + res.stderr)
    assert m, res.stdout + res.stderr
    assert float(m.group(1)) <= 3.0
    text = UNIT.read_text()
    for key in ("Type=notify", "WatchdogSec=", "Restart=on-failure", "User=cotrack", "NoNewPrivileges=yes",
                "ProtectSystem=strict", "ReadWritePaths=/var/lib/cotrack", "PrivateTmp=yes", "SupplementaryGroups="):
        assert key in text


def _deps_dir(tmp: Path) -> Path:
    """Links to this venv's third-party packages only (not vehicle, drivers, hal, sim_backend)."""
    site = Path(importlib.util.find_spec("numpy").origin).parents[1]  # type: ignore[arg-type,union-attr]
    out = tmp / "deps"
    out.mkdir()
    for name in DEPS:
        for cand in (site / name, *site.glob(f"{name}*.so")):
            if cand.exists():
                (out / cand.name).symlink_to(cand)
    return out


def test_install_into_a_root_then_uninstall(tmp_path: Path) -> None:
    root = tmp_path / "root"
    env = {**os.environ, "PYTHONPATH": str(_deps_dir(tmp_path))}
    env.pop("VIRTUAL_ENV", None)
    res = subprocess.run([str(DEPLOY / "install.sh"), "--root", str(root), "--pip-args", "--no-deps",
                          "--python", sys.executable],
                         capture_output=True, text=True, timeout=300, env=env, cwd="/")
    assert res.returncode == 0, res.stdout + res.stderr
    venv = root / "opt/cotrack/venv"
    unit = root / "etc/systemd/system/cotrack.service"
    for f in (unit, root / "etc/udev/rules.d/99-cotrack.rules", root / "usr/lib/sysusers.d/cotrack.conf",
              root / "usr/lib/tmpfiles.d/cotrack.conf", root / "etc/cotrack/vehicle.yaml",
              root / "etc/cotrack/vehicle.example.yaml", venv / "bin/cotrack"):
        assert f.is_file(), f
    for d in ("var/lib/cotrack", "var/log/cotrack", "etc/cotrack"):
        assert (root / d).is_dir() and not (root / d).stat().st_mode & stat.S_IRWXO
    key = root / "etc/cotrack/team.key"
    assert not key.stat().st_mode & stat.S_IRWXO and len(bytes.fromhex(key.read_text().strip())) == 32
    passwd, group = (root / "etc/passwd").read_text(), (root / "etc/group").read_text()
    assert re.search(r"^cotrack:x:\d+:\d+:.*:/var/lib/cotrack:/usr/sbin/nologin$", passwd, re.M)
    assert re.search(r"^dialout:x:\d+:.*\bcotrack\b", group, re.M)
    # the flight venv holds no simulator, and cotrack lists only the flight commands
    probe = subprocess.run([str(venv / "bin/python"), "-c", "import sim_backend"], capture_output=True, env=env,
                           cwd="/")
    assert probe.returncode != 0
    assert not list(venv.glob("lib/python*/site-packages/sim_backend"))
    out = subprocess.run([str(venv / "bin/cotrack"), "--help"], capture_output=True, text=True, env=env, cwd="/")
    listed = set(re.findall(r"^  ([a-z-]+) ", out.stdout, re.M))
    assert {"run", "probe", "config"} <= listed <= FLIGHT_COMMANDS and not listed & SIM_COMMANDS, out.stdout
    # the config as the vehicle will read it, its key file at the root's copy (as if chrooted)
    check = tmp_path / "vehicle.yaml"
    check.write_text((root / "etc/cotrack/vehicle.yaml").read_text().replace("/etc/cotrack/", f"{root}/etc/cotrack/"))
    chk = subprocess.run([str(venv / "bin/cotrack"), "config", "check", str(check)], capture_output=True, text=True,
                         env=env, cwd="/")
    assert chk.returncode == 0, chk.stderr
    _verify_silently(unit.read_text().replace("/opt/cotrack/venv", str(venv)), tmp_path)
    res = subprocess.run([str(DEPLOY / "uninstall.sh"), "--root", str(root), "--purge"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert not (root / "opt/cotrack").exists() and not unit.exists() and not (root / "etc/cotrack").exists()
    assert "cotrack" not in (root / "etc/passwd").read_text()
    assert not re.search(r"^dialout:.*cotrack", (root / "etc/group").read_text(), re.M)


def test_the_udev_rules_name_the_four_devices_by_vendor_product_and_serial() -> None:
    names = set()
    for line in (DEPLOY / "99-cotrack.rules").read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        pairs = [p.strip() for p in line.split(",")]
        keys = {}
        for p in pairs:
            m = re.fullmatch(r'([A-Z]+(?:\{[a-zA-Z]+\})?)(==|\+=|=)"([^"]*)"', p)
            assert m, f"bad rule field {p!r}"
            keys[m.group(1)] = (m.group(2), m.group(3))
        assert keys["SUBSYSTEM"] == ("==", "tty")
        for k in ("ATTRS{idVendor}", "ATTRS{idProduct}", "ATTRS{serial}"):
            assert keys[k][0] == "==" and keys[k][1]
        assert re.fullmatch(r"[0-9a-f]{4}", keys["ATTRS{idVendor}"][1])
        assert keys["GROUP"] == ("=", "dialout") and keys["MODE"] == ("=", "0660") and keys["TAG"] == ("+=", "systemd")
        op, link = keys["SYMLINK"]
        assert op == "+=" and link.startswith("cotrack/")
        names.add(link.removeprefix("cotrack/"))
    assert names == {"modem", "gps", "compass", "autopilot"}
