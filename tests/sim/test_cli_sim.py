"""``cotrack sim``/``plot``/``scenario``/``config`` end to end, in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from vehicle.cli import main


def test_sim_writes_log_metrics_and_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["sim", "claytor-lake", "--seed", "3", "--duration", "300", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("seed", "duration_s", "wall_s", "realtime_factor", "vehicles", "separation_rad", "broadside_error_rad",
                "source_error_m", "estimate_disagreement_m", "speed_range_mps", "min_standoff_m", "standoff_m",
                "packets_sent", "packets_received", "fusion_events", "packet_bytes"):
        assert key in m, key
    assert m["seed"] == 3 and m["vehicles"] == [1, 2] and m["packet_bytes"] <= 32
    for fig in ("tracks.png", "speeds.png", "estimates.png"):
        assert (out / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (out / "tracks.png").unlink()
    assert main(["plot", str(out)]) == 0 and (out / "tracks.png").exists()
    assert "separation" in capsys.readouterr().out


def test_sim_with_more_vehicles_and_a_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "--example"]) == 0
    example = capsys.readouterr().out
    path = tmp_path / "my-scenario.yaml"
    path.write_text(example)
    data = yaml.safe_load(example)
    assert data["vehicle"]["control"]["standoff_m"] == 50.0
    out = tmp_path / "x"
    assert main(["sim", str(path), "--vehicles", "3", "--duration", "120", "--out", str(out), "--no-plots"]) == 0
    assert json.loads((out / "metrics.json").read_text())["vehicles"] == [1, 2, 3]


def test_config_example_is_valid_yaml(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--example"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["tracker"]["variant"] == "robust" and data["control"]["variance_info"] == "radial"


def test_plot_of_a_missing_run(tmp_path: Path) -> None:
    assert main(["plot", str(tmp_path / "nothing")]) == 2
