"""``run_dir.write_scenario`` writes with libyaml's emitter where pyyaml has it: the text must be
what pyyaml's own (pure Python) ``safe_dump`` writes, for every shipped scenario."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sim_backend import run_dir
from sim_backend.scenario import load_scenario
from vehicle.config.schema import to_plain

SHIPPED = sorted(p.stem for p in (Path(run_dir.__file__).parent / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("name", SHIPPED)
def test_scenario_yaml_is_pyyamls_text(name: str, tmp_path: Path) -> None:
    sc = load_scenario(name)
    path = run_dir.write_scenario(tmp_path, sc, "cotrack sim test")
    text = path.read_text()
    expected = yaml.safe_dump(to_plain(sc), sort_keys=False, width=100)
    assert text.endswith(expected) and text.startswith("# the resolved scenario")
    assert load_scenario(str(path)) == sc
