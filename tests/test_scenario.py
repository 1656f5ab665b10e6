"""Tests of the scenario schema, its files in sims/scenarios/ and their validity checks."""

import copy
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import rmp_drake.benchmark.protocol as scenario_check
from rmp_drake.benchmark.protocol import TARGET_MARGIN, check_phase_reachable, check_scenario
from rmp_drake.scenario.io import load_scenario, save_scenario, scenario_from_yaml, scenario_to_yaml
from rmp_drake.scenario.model import (
    ARM_NAMES,
    CONTROLLER_KINDS,
    SCALINGS,
    ControllerConfig,
    Cylinder,
    Scenario,
    Target,
    required_fields,
    targets_by_phase,
)
from rmp_drake.scenario.safe_yaml import ScenarioError
from rmp_drake.scenario.validation import validate_scenario
from rmp_drake.simulation.reachability import point_box_distance, point_cylinder_distance
from rmp_drake.yumi.model import (
    YUMI_Q0,
    build_yumi_scene,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sims" / "scenarios"
ENVS = [f"env_{kind}_{i}" for kind in ("small", "large") for i in range(3)]


@pytest.fixture(scope="module")
def envs() -> dict[str, Scenario]:
    return {name: load_scenario(SCENARIOS / f"{name}.yaml") for name in ENVS}


@pytest.fixture(scope="module")
def demo() -> Scenario:
    return load_scenario(SCENARIOS / "demo.yaml")


def _minimal_yaml() -> str:
    return """
name: tiny
seed: 7
table: {name: table, p_WB: [0.25, 0.0, -0.025], size: [1.4, 1.4, 0.05]}
obstacles:
  - {name: c0, p_WC: [0.5, -0.1, 0.2], radius: 0.04, length: 0.4}
targets:
  - {name: t0, arm: right, p_WT: [0.65, -0.2, 0.25]}
q0: [-0.476, -0.374, -0.429, 0.741, -0.057, 0.326, 0.0,
     0.474, -0.374, 0.427, 0.741, 0.057, 0.326, 0.0]
"""


# ----------------------------------------------------------------------------
# The stored files.


def test_six_environments_as_specified(envs):
    for name, s in envs.items():
        assert s.name == name and s.mode == "trials" and s.duration == 5.0
        assert len(s.obstacles) == (4 if "small" in name else 2)
        assert len(s.targets) == 20
        assert sorted(t.phase for t in s.targets) == list(range(20))  # one target per trial
        arms = [t.arm for t in s.targets]
        assert arms.count("right") == 10 and arms.count("left") == 10
        np.testing.assert_array_equal(s.q0, np.round(YUMI_Q0, 5))
        assert all(len(t.q_ik) == 7 for t in s.targets)  # reachability certificates
        for c in s.obstacles:
            assert c.p_WC[2] == pytest.approx(c.length / 2)  # standing on the table
    seeds = [s.seed for s in envs.values()]
    assert len(set(seeds)) == 6
    small = [c.radius for n, s in envs.items() if "small" in n for c in s.obstacles]
    large = [c.radius for n, s in envs.items() if "large" in n for c in s.obstacles]
    assert max(small) < min(large)  # "smaller" and "large" obstacles
    # The environments differ from each other.
    positions = {tuple(s.targets[0].p_WT) for s in envs.values()}
    assert len(positions) == 6


def test_targets_beyond_the_obstacle_field(envs):
    for s in envs.values():
        x_far = max(c.p_WC[0] + c.radius for c in s.obstacles)
        beyond = [t.p_WT[0] > max(c.p_WC[0] for c in s.obstacles) for t in s.targets]
        assert all(beyond)
        # Most targets are even past the far surface of every cylinder.
        assert np.mean([t.p_WT[0] > x_far for t in s.targets]) > 0.5
        for t in s.targets:
            assert (t.p_WT[1] < 0) == (t.arm == "right")
            for c in s.obstacles:
                assert point_cylinder_distance(np.array(t.p_WT), c) >= TARGET_MARGIN
            assert point_box_distance(np.array(t.p_WT), s.table) >= TARGET_MARGIN


def test_environments_pass_validity_checks(envs, monkeypatch):
    # Every phase is reached by verifying its stored q_ik certificate (milliseconds), not
    # by an IK search (seconds): the search is never called.
    searches = []
    monkeypatch.setattr(scenario_check, "solve_targets_ik", lambda *a, **k: searches.append(a))
    for name, s in envs.items():
        assert check_scenario(s) == [], name
    assert searches == []


def test_ik_search_reaches_a_subset(envs):
    """A real IK search (not the stored certificate) for a deterministic subset."""
    for name in ("env_small_0", "env_large_0"):
        s = envs[name]
        scene = build_yumi_scene(s)
        for phase in (0, 1):
            assert check_phase_reachable(s, scene, phase, search=True) == [], (name, phase)


def test_demo_scenario(demo):
    assert demo.mode == "sequence"
    phases = targets_by_phase(demo)
    assert sorted(phases) == [0, 1]
    for targets in phases.values():
        assert sorted(t.arm for t in targets) == ["left", "right"]  # both arms at once
    first = {t.arm: t for t in phases[0]}
    assert len(first["right"].rpy_WT) == 3  # a full pose through the clutter
    assert any(len(t.rpy_WT) == 3 for t in phases[1])
    assert first["right"].p_WT[0] > max(c.p_WC[0] for c in demo.obstacles)
    assert check_scenario(demo) == []


@pytest.mark.parametrize("name", ENVS + ["demo"])
def test_round_trip(tmp_path, name):
    s = load_scenario(SCENARIOS / f"{name}.yaml")
    out = tmp_path / f"{name}.yaml"
    save_scenario(s, out)
    again = load_scenario(out)
    assert again == s
    assert scenario_to_yaml(again) == scenario_to_yaml(s)
    # The stored file is exactly what the saver writes (after its comment header).
    stored = (SCENARIOS / f"{name}.yaml").read_text()
    body = "".join(line + "\n" for line in stored.splitlines() if not line.startswith("#"))
    assert body == scenario_to_yaml(s)


def test_generation_is_reproducible(envs):
    """The generator's first draws reproduce a stored environment (same seed).

    env_small_1 because its first two targets cost only one rejected IK search
    (~4 s); the draws are sequential, so this covers obstacles, targets and q_ik.
    """
    spec = importlib.util.spec_from_file_location("make_scenarios", ROOT / "sims/make_scenarios.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    scenario, _ = module.make_env("env_small_1", num_targets=2)
    stored = envs["env_small_1"]
    assert scenario.obstacles == stored.obstacles
    assert scenario.targets == stored.targets[:2]
    with pytest.raises(ValueError, match="env_small_0"):  # lists the valid names
        module.make_env("env_medium_0")


# ----------------------------------------------------------------------------
# Schema: defaults, required fields, errors naming the field.


def test_defaults_and_required_fields():
    s = scenario_from_yaml(_minimal_yaml())
    assert s.controller == ControllerConfig("rmpflow", "none")
    assert (s.duration, s.time_step, s.mode) == (5.0, 0.002, "trials")
    assert s.targets[0].rpy_WT == [] and s.targets[0].phase == 0 and s.targets[0].q_ik == []
    assert isinstance(s.obstacles[0], Cylinder) and s.obstacles[0].radius == 0.04
    assert required_fields(Scenario) == ["name", "seed", "table", "obstacles", "targets", "q0"]
    assert required_fields(Target) == ["name", "arm", "p_WT"]
    assert required_fields(ControllerConfig) == []


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        # Unknown keys, at the top and nested.
        ("seed: 7", "seed: 7\ncolour: red", "colour"),
        ("arm: right,", "arm: right, colour: red,", r"targets\[0\]\.colour"),
        ("size: [1.4, 1.4, 0.05]}", "size: [1.4, 1.4, 0.05], mass: 3}", r"table\.mass"),
        # Missing required fields.
        ("seed: 7\n", "", "seed"),
        ("p_WT: [0.65, -0.2, 0.25]", "", r"targets\[0\]\.p_WT"),
        ("radius: 0.04, ", "", r"obstacles\[0\]\.radius"),
        # Wrong types.
        ("radius: 0.04", "radius: abc", r"obstacles\[0\]\.radius"),
        ("radius: 0.04", "radius: [0.04]", r"obstacles\[0\]\.radius"),
        ("radius: 0.04", "radius: true", r"obstacles\[0\]\.radius"),
        ("p_WT: [0.65, -0.2, 0.25]", "p_WT: 3", r"targets\[0\]\.p_WT"),
        ("p_WT: [0.65, -0.2, 0.25]", "p_WT: [0.65, x, 0.25]", r"targets\[0\]\.p_WT\[1\]"),
        ("seed: 7", "seed: 7.5", "seed"),
        ("name: tiny", "name: [tiny]", "name"),
        ("arm: right", "arm: 5", r"targets\[0\]\.arm"),
        (
            "table: {name: table, p_WB: [0.25, 0.0, -0.025], size: [1.4, 1.4, 0.05]}",
            "table: 3",
            "table",
        ),
        ("seed: 7", "seed: 7\nduration: soon", "duration"),
        ("seed: 7", "seed: 7\ncontroller: rmpflow", "controller"),
        # Semantic errors.
        ("arm: right", "arm: middle", r"targets\[0\]\.arm.*\['right', 'left'\]"),
        ("seed: 7", "seed: 7\ncontroller: {kind: magic}", r"controller\.kind.*pf_basic"),
        ("seed: 7", "seed: 7\ncontroller: {scaling: huge}", r"controller\.scaling.*'med'"),
        ("seed: 7", "seed: 7\nmode: random", r"mode.*'sequence'"),
        ("radius: 0.04", "radius: -0.04", r"obstacles\[0\]\.radius"),
        ("length: 0.4", "length: 0", r"obstacles\[0\]\.length"),
        ("p_WT: [0.65, -0.2, 0.25]", "p_WT: [0.65, -0.2]", r"targets\[0\]\.p_WT"),
        (
            "p_WT: [0.65, -0.2, 0.25]",
            "p_WT: [0.6, -0.2, 0.2], rpy_WT: [0, 1]",
            r"targets\[0\]\.rpy_WT",
        ),
        ("0.326, 0.0]", "0.326]", "q0"),
        ("name: c0", "name: table", r"obstacles\[0\]\.name.*duplicate"),
        ("seed: 7", "seed: 7\ntime_step: 0.0", "time_step"),
        ("seed: 7", "seed: 7\nduration: 0.001\ntime_step: 0.01", "time_step"),
        ("seed: 7", "seed: 7\ntargets: []", "targets"),
    ],
)
def test_bad_file_names_the_field(tmp_path, old, new, field):
    text = _minimal_yaml()
    assert old in text
    bad = text.replace(old, new, 1)
    if new.startswith("seed: 7\ntargets: []"):
        bad = bad.replace("targets:\n  - {name: t0, arm: right, p_WT: [0.65, -0.2, 0.25]}\n", "")
    path = tmp_path / "bad.yaml"
    path.write_text(bad)
    # The message is "<file>: <field path>: <what is wrong>".
    with pytest.raises(ScenarioError, match=rf": {field}") as info:
        load_scenario(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_two_targets_for_one_arm_in_a_phase_rejected():
    text = _minimal_yaml().replace(
        "targets:\n",
        "targets:\n  - {name: t1, arm: right, p_WT: [0.6, -0.1, 0.3]}\n",
    )
    with pytest.raises(ScenarioError, match=r"targets\[1\]\.phase.*at most one"):
        scenario_from_yaml(text)
    text = text.replace("p_WT: [0.6, -0.1, 0.3]}", "p_WT: [0.6, -0.1, 0.3], phase: 1}")
    assert len(targets_by_phase(scenario_from_yaml(text))) == 2


def test_not_yaml_and_not_a_mapping():
    with pytest.raises(ScenarioError, match="not valid YAML"):
        scenario_from_yaml("name: [unclosed")
    with pytest.raises(ScenarioError, match="expected a mapping"):
        scenario_from_yaml("- just\n- a list\n")


def test_validate_and_save_reject_bad_objects(tmp_path):
    s = scenario_from_yaml(_minimal_yaml())
    bad = copy.deepcopy(s)
    bad.targets[0].arm = "both"
    with pytest.raises(ScenarioError, match=r"targets\[0\]\.arm"):
        validate_scenario(bad)
    with pytest.raises(ScenarioError):
        save_scenario(bad, tmp_path / "x.yaml")
    assert not (tmp_path / "x.yaml").exists()
    assert set(ARM_NAMES) == {"right", "left"} and "pf_nonlinear" in CONTROLLER_KINDS
    assert SCALINGS == ("none", "low", "med", "high")


# ----------------------------------------------------------------------------
# The validity checks find real problems.


def test_checks_flag_bad_scenarios(envs):
    good = envs["env_large_0"]
    assert check_scenario(good, ik=False) == []

    inside = copy.deepcopy(good)
    c = inside.obstacles[0]
    inside.targets[0].p_WT = [c.p_WC[0], c.p_WC[1], c.length - 0.01]
    problems = check_scenario(inside, ik=False)
    assert any("from obstacle" in p for p in problems)

    blocking = copy.deepcopy(good)
    blocking.obstacles[0].p_WC = [0.35, -0.2, blocking.obstacles[0].length / 2]  # at the hand
    assert any(p.startswith("q0:") for p in check_scenario(blocking, ik=False))

    floating = copy.deepcopy(good)
    floating.obstacles[1].p_WC[2] += 0.05
    assert any("not on the table" in p for p in check_scenario(floating, ik=False))

    wrong_side = copy.deepcopy(good)
    wrong_side.targets[0].p_WT[1] = 0.2  # a right-arm target on the left
    assert any("wrong side" in p for p in check_scenario(wrong_side, ik=False))

    stale = copy.deepcopy(good)
    stale.targets[3].q_ik = list(np.asarray(stale.targets[3].q_ik) + 0.2)
    problems = check_scenario(stale, phases=[3])
    assert problems and "stored q_ik invalid" in problems[0]

    unreachable = copy.deepcopy(good)
    unreachable.targets[0].p_WT = [1.2, -0.2, 0.3]  # 1 m beyond the shoulder
    unreachable.targets[0].q_ik = []
    # No restarts: a failing search is the slow case (each guess runs to failure).
    problems = check_scenario(unreachable, phases=[0], restarts=0)
    assert any("no collision-free IK solution" in p for p in problems)

    assert check_scenario(Scenario()) != []  # default-constructed: invalid values


def test_point_distances():
    c = Cylinder("c", [0.0, 0.0, 0.2], 0.1, 0.4)
    assert point_cylinder_distance(np.array([0.3, 0, 0.2]), c) == pytest.approx(0.2)
    assert point_cylinder_distance(np.array([0.0, 0, 0.5]), c) == pytest.approx(0.1)
    assert point_cylinder_distance(np.array([0.0, 0, 0.2]), c) == pytest.approx(-0.1)
    assert point_cylinder_distance(np.array([0.4, 0, 0.8]), c) == pytest.approx(0.5)
