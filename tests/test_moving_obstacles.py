"""Moving obstacles end to end: the scenario field (strict validation, round trip), the
paths, the motion source (controller inputs and SceneGraph geometry), and a run of
``sims/scenarios/moving_obstacle.yaml``'s first phase."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from numerics import assert_equal_to_rounding
from pydrake.geometry import Box, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.kinematics.obstacle_motion import ObstacleMotion
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.scenario.io import (
    load_scenario,
    save_scenario,
    scenario_from_yaml,
    scenario_to_yaml,
)
from rmp_drake.scenario.model import MovingSphere
from rmp_drake.scenario.safe_yaml import ScenarioError
from rmp_drake.simulation.moving_spheres import (
    add_moving_spheres,
    moving_sphere_clearance,
    sphere_motion,
    sphere_position_velocity,
)
from rmp_drake.simulation.runner import run_scenario
from rmp_drake.yumi.model import (
    YUMI_Q0,
    add_yumi_with_scene,
)

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios"
NEW = ["crossing", "moving_obstacle"]

BASE = """
name: tiny
seed: 7
table: {name: table, p_WB: [0.25, 0.0, -0.025], size: [1.4, 1.4, 0.05]}
obstacles:
  - {name: c0, p_WC: [0.5, -0.1, 0.2], radius: 0.04, length: 0.4}
moving_obstacles:
  - {name: ball, radius: 0.05, path: line, p_WA: [0.4, -0.4, 0.3], p_WB: [0.4, 0.4, 0.3],
     period: 4.0}
  - {name: orbiter, radius: 0.04, path: circle, p_WA: [0.45, 0.0, 0.2],
     p_WB: [0.45, -0.15, 0.2], period: 5.0, axis: [0, 0, 1]}
targets:
  - {name: t0, arm: right, p_WT: [0.65, -0.2, 0.25]}
q0: [-0.476, -0.374, -0.429, 0.741, -0.057, 0.326, 0.0,
     0.474, -0.374, 0.427, 0.741, 0.057, 0.326, 0.0]
"""


@pytest.mark.parametrize("name", NEW)
def test_new_scenarios_round_trip(tmp_path, name):
    """The stored file is exactly what the saver writes (as for the benchmark files)."""
    s = load_scenario(SCENARIOS / f"{name}.yaml")
    save_scenario(s, tmp_path / "again.yaml")
    assert load_scenario(tmp_path / "again.yaml") == s
    stored = (SCENARIOS / f"{name}.yaml").read_text()
    body = "".join(line + "\n" for line in stored.splitlines() if not line.startswith("#"))
    assert body == scenario_to_yaml(s)


def test_moving_obstacles_field_is_optional_and_omitted_when_empty():
    s = scenario_from_yaml(BASE)
    assert [m.name for m in s.moving_obstacles] == ["ball", "orbiter"]
    assert s.moving_obstacles[0].axis == []
    assert "moving_obstacles" in scenario_to_yaml(s)
    without = dataclasses.replace(s, moving_obstacles=[])
    text = scenario_to_yaml(without)
    assert "moving_obstacles" not in text
    assert scenario_from_yaml(text) == without


@pytest.mark.parametrize(
    ("old", "new", "field", "match"),
    [
        ("path: line", "path: spiral", r"moving_obstacles\[0\]\.path", "valid values"),
        ("radius: 0.05", "radius: 0", r"moving_obstacles\[0\]\.radius", "> 0"),
        ("period: 4.0", "period: -1", r"moving_obstacles\[0\]\.period", "> 0"),
        ("period: 4.0", "period: 4.0, speed: 2", r"moving_obstacles\[0\]\.speed", "unknown"),
        ("radius: 0.05, ", "", r"moving_obstacles\[0\]\.radius", "missing required"),
        ("p_WB: [0.4, 0.4, 0.3]", "p_WB: [0.4, -0.4, 0.3]", r"\[0\]\.p_WB", "equals p_WA"),
        ("p_WB: [0.4, 0.4, 0.3]", "p_WB: [0.4, 0.4]", r"\[0\]\.p_WB", "expected 3 values"),
        ("period: 4.0}", "period: 4.0, axis: [0, 0, 1]}", r"\[0\]\.axis", "empty for a line"),
        ("axis: [0, 0, 1]", "axis: []", r"\[1\]\.axis", "expected 3 values"),
        ("axis: [0, 0, 1]", "axis: [0, 0, 0]", r"\[1\]\.axis", "must not be zero"),
        ("axis: [0, 0, 1]", "axis: [0, 1, 1]", r"\[1\]\.p_WB", "off the circle's plane"),
        ("name: orbiter", "name: c0", r"\[1\]\.name", "duplicate name 'c0'"),
        ("q0:", "controller: {kind: pf_basic}\nq0:", "moving_obstacles", "only the rmpflow"),
    ],
)
def test_moving_sphere_errors_name_the_field(old, new, field, match):
    assert old in BASE
    with pytest.raises(ScenarioError, match=match) as info:
        scenario_from_yaml(BASE.replace(old, new, 1))
    assert info.value.field is not None and re.search(field, info.value.field), info.value.field
    assert str(info.value).startswith(f"<string>: {info.value.field}")


@pytest.mark.parametrize("which", [0, 1])
def test_paths_and_their_velocities(which):
    """Line A → B → A at rest at the ends; circle at constant radius in its plane; the
    velocity is the path's derivative (central difference, 1e-7: h = 1e-5 on O(1) paths)."""
    sphere = scenario_from_yaml(BASE).moving_obstacles[which]
    A, B, T = np.array(sphere.p_WA), np.array(sphere.p_WB), sphere.period
    rng = np.random.default_rng(which)
    for t in rng.uniform(0, 3 * T, 20):
        p, v = sphere_position_velocity(sphere, t)
        h = 1e-5
        fd = (
            sphere_position_velocity(sphere, t + h)[0] - sphere_position_velocity(sphere, t - h)[0]
        ) / (2 * h)
        np.testing.assert_allclose(v, fd, rtol=0, atol=1e-7)
        if sphere.path == "circle":
            assert np.linalg.norm(p - A) == pytest.approx(np.linalg.norm(B - A), abs=1e-12)
            assert np.dot(p - A, sphere.axis) == pytest.approx(0, abs=1e-12)
        else:  # on the segment
            lam = np.dot(p - A, B - A) / np.dot(B - A, B - A)
            assert -1e-12 <= lam <= 1 + 1e-12
            np.testing.assert_allclose(p, A + lam * (B - A), atol=1e-12)
    start, v0 = sphere_position_velocity(sphere, 0.0)
    # At t = 0 the path's formula gives its end point, to rounding of the coordinates.
    assert_equal_to_rounding(start, A if sphere.path == "line" else B, scale=np.abs([A, B]).max())
    if sphere.path == "line":
        assert_equal_to_rounding(v0, np.zeros(3))
        np.testing.assert_allclose(sphere_position_velocity(sphere, T / 2)[0], B, atol=1e-12)
        speed = np.linalg.norm(sphere_position_velocity(sphere, T / 4)[1])
        assert speed == pytest.approx(math.pi * np.linalg.norm(B - A) / T)
    else:  # counter-clockwise about the axis
        p, v = sphere_position_velocity(sphere, 0.1)
        assert np.dot(np.cross(p - A, v), sphere.axis) > 0


def test_obstacle_motion_outputs_and_geometry():
    """Static obstacles keep their pose and zero velocity; moving ones follow their motion
    at the context's time, in the outputs and in the SceneGraph geometry."""
    scenario = scenario_from_yaml(BASE)
    ball = scenario.moving_obstacles[0]
    scenario = dataclasses.replace(scenario, moving_obstacles=[ball])
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    static = Obstacle("wall", Box(0.1, 0.1, 0.1), RigidTransform([1.0, 0.0, 0.0]))
    moving = Obstacle("ball", Sphere(ball.radius), sphere_motion(ball)(0.0)[0])
    source = add_moving_spheres(builder, scene_graph, scenario, [static, moving])
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetTime(1.3)
    source_context = source.GetMyContextFromRoot(context)
    poses = source.GetOutputPort("obstacle_poses").Eval(source_context)
    velocities = source.GetOutputPort("obstacle_velocities").Eval(source_context)
    p, v = sphere_position_velocity(ball, 1.3)
    assert poses[0].IsExactlyEqualTo(static.X_WO)
    np.testing.assert_array_equal(velocities[0].get_coeffs(), np.zeros(6))
    # The system's motion and the function: the same formulas, to rounding.
    assert_equal_to_rounding(poses[1].translation(), p)
    assert_equal_to_rounding(velocities[1].translational(), v)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    (gid,) = [g for g in inspector.GetAllGeometryIds() if inspector.GetName(g) == "obstacle::ball"]
    assert_equal_to_rounding(query.GetPoseInWorld(gid).translation(), p)
    with pytest.raises(ValueError, match="motion for 'ghost': no such obstacle"):
        ObstacleMotion([static], {"ghost": sphere_motion(ball)})


def test_moving_sphere_clearance_follows_the_sphere():
    """The clearance check poses the sphere at each logged time: a sphere parked on the
    right hand at one time and far away at another gives contact, then clearance."""
    hand = MovingSphere("ball", 0.05, "line", [0.35, -0.2, 0.3], [0.35, 1.5, 0.3], 20.0)
    scenario = dataclasses.replace(scenario_from_yaml(BASE), moving_obstacles=[hand])
    d = moving_sphere_clearance(scenario, np.array([0.0, 10.0]), np.tile(YUMI_Q0, (2, 1)))
    assert d[0] < 0 and d[1] > 0.1


@pytest.fixture(scope="module")
def first_phase():
    """``moving_obstacle.yaml``'s hold phase for 1.6 s: the ball passes the right hand at
    ~0.74 s (its path starts at rest at y = −0.5)."""
    scenario = load_scenario(SCENARIOS / "moving_obstacle.yaml")
    scenario = dataclasses.replace(
        scenario, duration=1.6, targets=[t for t in scenario.targets if t.phase == 0]
    )
    return scenario, run_scenario(scenario, quiet=True, plots=False, html=False)


def test_the_hands_dodge_the_sweeping_sphere(first_phase):
    """Both hands hold their ready positions; the ball sweeps through the right one: the
    right hand gives way (the controller sees the ball moving) and nothing touches."""
    scenario, result = first_phase
    clearance = moving_sphere_clearance(scenario, result.times, result.q)
    assert clearance.min() > 0.0 and result.collision_free
    assert clearance.min() < 0.05  # the ball did come close
    assert np.nanmax(result.errors["right_hold"][:, 0]) > 0.03  # the hand moved away
    assert np.all(np.isfinite(result.q))


def test_a_motion_that_is_not_finite_is_an_error():
    def bad(t):
        p = np.array([0.4, 0.0, 0.3]) if t < 1.0 else np.array([np.nan, 0.0, 0.3])
        return RigidTransform(p), SpatialVelocity(np.zeros(3), np.zeros(3))

    source = ObstacleMotion([Obstacle("ball", Sphere(0.05))], {"ball": bad})
    context = source.CreateDefaultContext()
    context.SetTime(0.5)
    assert source.GetOutputPort("obstacle_poses").Eval(context)[0].translation()[0] == 0.4
    context.SetTime(2.0)
    with pytest.raises(RuntimeError, match="motion of 'ball' is not finite at t = 2.0"):
        source.GetOutputPort("obstacle_velocities").Eval(context)
