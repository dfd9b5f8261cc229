"""Start-up stays light (issue 11): ``cotrack --help`` imports no command's dependencies, and a
mission at topic-level devices imports neither scipy, matplotlib nor pymavlink. Module lists, not
timings (design.md: speed targets live in benchmarks)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HEAVY = ("numpy", "scipy", "matplotlib", "pymavlink", "sim_backend.runner", "vehicle.topics")


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint('\\n'.join(sys.modules))"],
                         capture_output=True, text=True, timeout=120, check=True)
    return set(out.stdout.split())


def test_help_imports_no_command_dependency() -> None:
    mods = _modules_after("import contextlib, io\nfrom vehicle.cli import main\n"
                          "with contextlib.redirect_stdout(io.StringIO()):\n    main(['--help'])")
    assert not [m for m in HEAVY if m in mods]
    assert "sim_backend.commands.sim" not in mods


def test_a_short_mission_imports_no_scipy_matplotlib_or_pymavlink(tmp_path: Path) -> None:
    out = tmp_path / "run"
    mods = _modules_after("import contextlib, io\nfrom vehicle.cli import main\n"
                          "with contextlib.redirect_stdout(io.StringIO()):\n"
                          f"    assert main(['sim', 'claytor-lake', '--duration', '1', '--no-plots', '--quiet', "
                          f"'--nav', 'topic', '--autopilot', 'topic', '--out', {str(out)!r}]) == 0")
    assert "sim_backend.runner" in mods  # it did run
    assert not [m for m in mods if m.split(".")[0] in ("scipy", "matplotlib", "pymavlink")]


def test_help_reads_the_command_registry_once() -> None:
    # every read of the entry points scans every installed distribution's metadata (about 2 ms);
    # 'cotrack --help' loads each of the commands
    out = subprocess.run([sys.executable, "-c", "import contextlib, io, importlib.metadata as md\n"
                          "import vehicle.commands as c\nreads = []\nreal = c.entry_points\n"
                          "c.entry_points = lambda **k: reads.append(k) or real(**k)\n"
                          "from vehicle.cli import main\n"
                          "with contextlib.redirect_stdout(io.StringIO()):\n    main(['--help'])\nprint(len(reads))"],
                         capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["1"]
