"""The physical ranges of :mod:`rmp_drake.scenario.limits`, field by field, in process.

Each range is checked at its edge: a value on the bound loads, one beyond it is refused
with a :class:`ScenarioError` naming the field. The sizes of the raw YAML tree are
refused before pydrake's typed loader runs, and the shipped scenarios are inside every
range.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable
from pathlib import Path

import pytest

import rmp_drake.scenario.io as scenario_io
from rmp_drake.scenario import limits
from rmp_drake.scenario.io import load_scenario, scenario_from_yaml
from rmp_drake.scenario.model import MovingSphere, Scenario
from rmp_drake.scenario.safe_yaml import ScenarioError
from rmp_drake.scenario.validation import validate_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios"
DEMO = load_scenario(SCENARIOS / "demo.yaml")
MOVING = load_scenario(SCENARIOS / "moving_obstacle.yaml")
PERCEPTION = load_scenario(SCENARIOS / "perception.yaml")
LINE = MovingSphere("ball", 0.05, "line", [0.36, -0.5, 0.3], [0.36, 0.5, 0.3], 4.0)


def _set(base: Scenario, change: Callable[[Scenario], None]) -> Scenario:
    scenario = copy.deepcopy(base)
    change(scenario)
    return scenario


def _sphere(**fields) -> Callable[[Scenario], None]:
    def change(s: Scenario) -> None:
        s.moving_obstacles = [MovingSphere(**{**LINE.__dict__, **fields})]

    return change


def _attr(path: str, value) -> Callable[[Scenario], None]:
    def change(s: Scenario) -> None:
        *parents, last = path.split(".")
        obj = s
        for part in parents:
            obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
        if last.isdigit():
            obj[int(last)] = value
        else:
            setattr(obj, last, value)

    return change


E = limits.MAX_EXTENT
# (field named in the error, base scenario, a change on the bound, a change beyond it)
EDGES = [
    ("table.p_WB[0]", DEMO, _attr("table.p_WB.0", E), _attr("table.p_WB.0", E * 1.001)),
    ("table.size[1]", DEMO, _attr("table.size.1", E), _attr("table.size.1", E * 1.001)),
    ("obstacles[0].p_WC[2]", DEMO, _attr("obstacles.0.p_WC.2", -E),
     _attr("obstacles.0.p_WC.2", -11.0)),
    ("obstacles[0].radius", DEMO, _attr("obstacles.0.radius", E),
     _attr("obstacles.0.radius", 1e300)),
    ("obstacles[1].length", DEMO, _attr("obstacles.1.length", E),
     _attr("obstacles.1.length", 10.5)),
    ("moving_obstacles[0].radius", MOVING, _sphere(radius=E), _sphere(radius=10.01)),
    ("moving_obstacles[0].p_WA[0]", MOVING, _sphere(p_WA=[E, 0, 0.3]),
     _sphere(p_WA=[1e308, 0, 0.3])),
    ("moving_obstacles[0].p_WB[2]", MOVING, _sphere(p_WB=[0, 0, -E]), _sphere(p_WB=[0, 0, -1e9])),
    ("moving_obstacles[0].period", MOVING, _sphere(period=3600.0), _sphere(period=3601.0)),
    ("moving_obstacles[0].period", MOVING, _sphere(period=1.0), _sphere(period=1e-300)),
    # Peak speed pi |B - A| / T: 1 m in 0.1 s is 31 m/s, in 0.4 s 7.9 m/s.
    ("moving_obstacles[0].period", MOVING, _sphere(period=0.4), _sphere(period=0.1)),
    ("perception.cameras[0].p_WC[0]", PERCEPTION, _attr("perception.cameras.0.p_WC.0", -E),
     _attr("perception.cameras.0.p_WC.0", 1e200)),
    ("perception.cameras[0].look_at[1]", PERCEPTION, _attr("perception.cameras.0.look_at.1", E),
     _attr("perception.cameras.0.look_at.1", 1e308)),
    ("perception.max_age", PERCEPTION, _attr("perception.max_age", 600.0),
     _attr("perception.max_age", 601.0)),
    ("duration", DEMO, _attr("duration", 600.0), _attr("duration", 1e308)),
    ("time_step", DEMO, _attr("time_step", 1e-4), _attr("time_step", 1e-308)),
    ("controller.control_period", DEMO, _attr("controller.control_period", 5e-4),
     _attr("controller.control_period", 1e-7)),
    ("targets[0].rpy_WT[2]", DEMO, _attr("targets.0.rpy_WT.2", 2 * math.pi),
     _attr("targets.0.rpy_WT.2", 90.0)),
    ("targets[0].q_ik[0]", DEMO, _attr("targets.0.q_ik.0", 10.0), _attr("targets.0.q_ik.0", 1e9)),
    ("q0[3]", DEMO, _attr("q0.3", -10.0), _attr("q0.3", -10.5)),
    ("targets[0].phase", DEMO, _attr("targets.0.phase", limits.MAX_PHASE),
     _attr("targets.0.phase", limits.MAX_PHASE + 1)),
    ("seed", DEMO, _attr("seed", limits.MAX_SEED), _attr("seed", 2**64)),
    ("seed", DEMO, _attr("seed", 0), _attr("seed", -1)),
    ("name", DEMO, _attr("name", "n" * 64), _attr("name", "n" * 65)),
    ("obstacles[0].name", DEMO, _attr("obstacles.0.name", "é" * 64),
     _attr("obstacles.0.name", "a\u202eb")),  # a right-to-left override: not printable
    ("targets[1].name", DEMO, _attr("targets.1.name", "left reach"),
     _attr("targets.1.name", "left\treach")),
    ("description", DEMO, _attr("description", "d" * 10_000), _attr("description", "d" * 10_001)),
]  # fmt: skip


@pytest.mark.parametrize(
    ("field", "base", "inside", "outside"), EDGES, ids=[f"{e[0]}-{i}" for i, e in enumerate(EDGES)]
)
def test_a_range_holds_its_bound_and_refuses_beyond(field, base, inside, outside):
    validate_scenario(_set(base, inside))
    with pytest.raises(ScenarioError) as error:
        validate_scenario(_set(base, outside))
    assert error.value.field == field, str(error.value)
    assert str(error.value).startswith(field), str(error.value)


def test_the_run_size_counts_samples_with_the_control_period():
    """The fixed-rate drive logs one sample per control step, not per time_step."""
    fine = _set(DEMO, _attr("duration", 500.0))  # 2 phases x 500 s / 4 ms = 250,000: fine
    validate_scenario(fine)
    with pytest.raises(ScenarioError, match=r"controller.control_period = 0.0005 s logs 2e\+06"):
        validate_scenario(_set(fine, _attr("controller.control_period", 5e-4)))
    with pytest.raises(ScenarioError, match=r"time_step = 0.0002 s logs 5e\+06"):
        continuous = _set(fine, _attr("controller.control_period", 0.0))
        validate_scenario(_set(continuous, _attr("time_step", 2e-4)))


def test_the_camera_images_are_counted():
    many = _set(PERCEPTION, _attr("duration", 500.0))  # 5 cameras x 10 Hz x 2 x 500 s
    with pytest.raises(ScenarioError, match=r"perception.cameras: render 5e\+04 images"):
        validate_scenario(many)


@pytest.mark.parametrize(
    ("field", "items"),
    [("obstacles", limits.MAX_OBSTACLES), ("targets", limits.MAX_TARGETS)],
)
def test_list_counts_are_refused_on_the_loaded_scenario_too(field, items):
    scenario = copy.deepcopy(DEMO)
    setattr(scenario, field, [copy.deepcopy(getattr(scenario, field)[0])] * (items + 1))
    with pytest.raises(ScenarioError, match=rf"^{field}: {items + 1} items; at most {items}"):
        validate_scenario(scenario)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("p_WT: [0.58, -0.15, 0.17]", "p_WT: [" + ", ".join(["0.1"] * 50_000) + "]",
         "targets[0].p_WT: 50000 values; at most 16"),
        ("name: cylinder_0", "name: " + "x" * 44_000, "obstacles[0].name: 44000 characters"),
        ("q0: [", "q0: [" + "0.0, " * 100, "q0: 114 values; at most 64"),
    ],
)  # fmt: skip
def test_tree_sizes_are_refused_before_the_typed_load(monkeypatch, old, new, message):
    loads = []
    monkeypatch.setattr(scenario_io, "yaml_load_typed", lambda **k: loads.append(k))
    text = (SCENARIOS / "demo.yaml").read_text()
    assert old in text
    with pytest.raises(ScenarioError, match=re.escape(message)):
        scenario_from_yaml(text.replace(old, new, 1), source="bad.yaml")
    assert loads == []  # refused on the raw tree: the typed loader never ran


def test_many_obstacles_are_refused_before_the_typed_load(monkeypatch):
    loads = []
    monkeypatch.setattr(scenario_io, "yaml_load_typed", lambda **k: loads.append(k))
    text = (SCENARIOS / "demo.yaml").read_text()
    cylinder = "- {name: c%d, p_WC: [0.5, 0.0, 0.1], radius: 0.01, length: 0.2}\n"
    many = "".join(cylinder % k for k in range(limits.MAX_OBSTACLES + 1))
    start, end = text.index("obstacles:\n") + len("obstacles:\n"), text.index("targets:")
    with pytest.raises(ScenarioError, match=r"obstacles: 201 items; at most 200"):
        scenario_from_yaml(text[:start] + many + text[end:], source="bad.yaml")
    assert loads == []


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_the_shipped_scenarios_are_inside_every_range(path):
    validate_scenario(load_scenario(path))
