"""The scenario's optional ``perception`` section: loading, writing, errors naming the
field, and the stored ``perception.yaml`` (generated from ``demo.yaml``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from rmp_drake.scenario.io import (
    load_scenario,
    scenario_from_yaml,
    scenario_to_yaml,
)
from rmp_drake.scenario.model import (
    DepthCamera,
    Perception,
    required_fields,
)
from rmp_drake.scenario.safe_yaml import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sims" / "scenarios"

MINIMAL = """
name: tiny
seed: 7
table: {name: table, p_WB: [0.25, 0.0, -0.025], size: [1.4, 1.4, 0.05]}
obstacles:
  - {name: c0, p_WC: [0.5, -0.1, 0.2], radius: 0.04, length: 0.4}
targets:
  - {name: t0, arm: right, p_WT: [0.65, -0.2, 0.25]}
q0: [-0.476, -0.374, -0.429, 0.741, -0.057, 0.326, 0.0,
     0.474, -0.374, 0.427, 0.741, 0.057, 0.326, 0.0]
perception:
  cameras:
    - {name: top, p_WC: [0.0, 0.0, 1.0], look_at: [0.5, 0.0, 0.1]}
"""


def test_perception_is_optional_and_its_defaults():
    assert scenario_from_yaml(MINIMAL.split("perception:")[0]).perception is None
    assert (
        scenario_from_yaml(MINIMAL.split("perception:")[0] + "perception: null\n").perception
        is None
    )
    s = scenario_from_yaml(MINIMAL)
    assert s.perception == Perception(
        cameras=[DepthCamera("top", [0.0, 0.0, 1.0], [0.5, 0.0, 0.1])], table="known"
    )
    camera = s.perception.cameras[0]
    assert (camera.width, camera.height, camera.fov_y, camera.rate) == (320, 240, 1.0, 10.0)
    assert camera.depth_range == [0.1, 3.0]
    assert required_fields(Perception) == ["cameras"]
    assert required_fields(DepthCamera) == ["name", "p_WC", "look_at"]
    # Written back only when set, and read back equal.
    assert "perception" not in scenario_to_yaml(scenario_from_yaml(MINIMAL.split("perception:")[0]))
    assert scenario_from_yaml(scenario_to_yaml(s)) == s


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("look_at: [0.5, 0.0, 0.1]}", "look_at: [0.5, 0.0, 0.1], zoom: 2}", r"cameras\[0\]\.zoom"),
        ("name: top, ", "", r"cameras\[0\]\.name"),
        (
            "cameras:\n    - {name: top, p_WC: [0.0, 0.0, 1.0], look_at: [0.5, 0.0, 0.1]}",
            "table: seen",
            r"perception\.cameras",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]",
            "look_at: [0.0, 0.0, 0.1]",
            r"cameras\[0\]\.look_at.*straight",
        ),
        ("look_at: [0.5, 0.0, 0.1]", "look_at: [0.0, 0.0, 1.0]", r"cameras\[0\]\.look_at.*equals"),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1], width: 0}",
            r"cameras\[0\]\.width",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1], width: 99999}",
            r"cameras\[0\]\.width",
        ),
        ("look_at: [0.5, 0.0, 0.1]}", "look_at: [0.5, 0.0, 0.1], rate: 0}", r"cameras\[0\]\.rate"),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1], fov_y: 3.5}",
            r"cameras\[0\]\.fov_y",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1], depth_range: [2, 1]}",
            r"cameras\[0\]\.depth_range",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1], depth_range: [1]}",
            r"cameras\[0\]\.depth_range",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n  table: floating",
            r"perception\.table.*'known', 'seen'",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n  voxel_size: 0.5",
            r"perception\.voxel_size",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n  clear_after: 0",
            r"perception\.clear_after",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n  max_age: -1",
            r"perception\.max_age",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n  representation: mesh",
            r"perception\.representation.*'points', 'grid'",
        ),
        (
            "look_at: [0.5, 0.0, 0.1]}",
            "look_at: [0.5, 0.0, 0.1]}\n    - {name: top, p_WC: [1, 0, 1], look_at: [0, 0, 0.5]}",
            r"cameras\[1\]\.name.*duplicate",
        ),
        (
            "perception:",
            "controller: {kind: pf_basic}\nperception:",
            r"perception: only the rmpflow",
        ),
        (
            "perception:\n  cameras:\n    - {name: top, p_WC: [0.0, 0.0, 1.0],"
            " look_at: [0.5, 0.0, 0.1]}",
            "perception: 3",
            r"perception: expected a mapping",
        ),
    ],
)
def test_bad_perception_names_the_field(tmp_path, old, new, field):
    assert old in MINIMAL
    path = tmp_path / "bad.yaml"
    path.write_text(MINIMAL.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=field):
        load_scenario(path)


def test_stored_perception_scenario_is_the_demo_seen_through_cameras():
    s = load_scenario(SCENARIOS / "perception.yaml")
    demo = load_scenario(SCENARIOS / "demo.yaml")
    assert s.perception is not None and demo.perception is None
    for name in ("table", "obstacles", "targets", "q0", "controller", "mode", "duration"):
        assert getattr(s, name) == getattr(demo, name), name
    # The stored file is exactly what its generator writes.
    spec = importlib.util.spec_from_file_location(
        "make_perception_scenario", ROOT / "sims" / "make_perception_scenario.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.make_perception() == s
    stored = (SCENARIOS / "perception.yaml").read_text()
    body = "".join(line + "\n" for line in stored.splitlines() if not line.startswith("#"))
    assert body == scenario_to_yaml(s)


def test_demo_perception_flag_runs_the_perception_scenario(monkeypatch):
    from rmp_drake import cli

    seen = []
    monkeypatch.setattr(cli, "_run", lambda path, args: seen.append(path) or 0)
    assert cli.main(["demo", "--perception"]) == 0
    assert cli.main(["demo"]) == 0
    assert seen == [SCENARIOS / "perception.yaml", None]
