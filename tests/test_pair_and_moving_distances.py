"""Robot-against-robot pair distances and distances to moving obstacles (docs/math.md
§1.6–§1.7): values against Drake, ``J`` and ``J̇v`` against finite differences, the
distance rate ``ṡ`` along a moving obstacle's path, and the kinematics system's ports."""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import (
    arm_control_points,
    make_arm_plant,
    make_two_arm_plant,
    two_arm_control_points,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity

from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.kinematics_system import RmpKinematics

NV = 14


@pytest.fixture(scope="module")
def two_arms():
    _, plant, scene_graph = make_two_arm_plant()
    maps = PlantTaskMaps(plant)
    maps.add_control_points(two_arm_control_points())
    C = len(maps.control_points)
    # Every left point against every right point, and a few pairs within one arm.
    pairs = [(a, b) for a in range(C // 2) for b in range(C // 2, C)] + [(0, 9), (3, 12)]
    maps.add_point_pairs(pairs)
    return plant, maps, pairs


def _spaces(plant, maps, context, q, v, **kwargs):
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    return maps.compute(context, **kwargs)


def test_pair_distance_value(two_arms):
    """s = ‖p_WA − p_WB‖ − r_a − r_b with the points from Drake's own kinematics."""
    plant, maps, pairs = two_arms
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.5, 1.5, NV)
    batch = _spaces(plant, maps, context, q, np.zeros(NV))["pair_distance"]
    world = plant.world_frame()
    for k, (a, b) in enumerate(pairs):
        p = []
        for c in (a, b):
            point = maps.control_points[c]
            frame = plant.GetBodyByName(point.body).body_frame()
            p.append(plant.CalcPointsPositions(context, frame, np.asarray(point.p_BC), world)[:, 0])
        r = maps.control_points[a].radius + maps.control_points[b].radius
        # Drake's kinematics and the batched ones (O(1) m): rounding of the chains,
        # ~1e-15; 1e-12 as in test_kinematics, far below any wrong term.
        assert batch.y[k, 0] == pytest.approx(np.linalg.norm(p[0] - p[1]) - r, abs=1e-12)


def test_pair_distance_derivatives_match_finite_differences(two_arms):
    """J = ∂s/∂q (both chains), ṡ = Jv, and J̇v = d²s/dt² along q + tv (the n̂ rate term)."""
    plant, maps, _ = two_arms
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(8)
    for _ in range(3):
        q, v = rng.uniform(-1.2, 1.2, NV), rng.normal(size=NV)
        exact = _spaces(plant, maps, context, q, v)["pair_distance"]

        def s(q_, context=context, v=v):
            return _spaces(plant, maps, context, q_, v)["pair_distance"].y

        h = 1e-5
        J_fd = np.stack([(s(q + h * e) - s(q - h * e)) / (2 * h) for e in np.eye(NV)], axis=-1)
        # Central differences, h = 1e-5 on O(1) kinematics: truncation ~h² ≈ 1e-10,
        # rounding ε/h ≈ 1e-11; 1e-7 is a safe bound.
        np.testing.assert_allclose(exact.J, J_fd, rtol=0, atol=1e-7)
        # ṡ from the map and J v: other products of the same O(1) terms.
        np.testing.assert_allclose(exact.yd, exact.J @ v, rtol=0, atol=1e-12)
        H = 1e-4
        second = (s(q + H * v) - 2 * exact.y + s(q - H * v)) / H**2
        # Second difference: truncation ~H²·|s''''| ≈ 1e-7, rounding ε/H² ≈ 2e-8. The n̂
        # rate term alone is O(0.1–1) here, so leaving it out would fail by far.
        np.testing.assert_allclose(exact.Jdot_v, second, rtol=0, atol=2e-5)
        curvature = exact.Jdot_v - _point_bias_difference(plant, maps, context, q, v)
        assert np.max(np.abs(curvature)) > 1e-2


def _point_bias_difference(plant, maps, context, q, v) -> np.ndarray:
    """``n̂·(J̇v_A − J̇v_B)`` alone (without the rate of n̂)."""
    spaces = _spaces(plant, maps, context, q, v)
    p, bias = spaces["point"].y, spaces["point"].Jdot_v
    a, b = np.array(maps.point_pairs).T
    d = p[a] - p[b]
    n = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.sum(n * (bias[a] - bias[b]), axis=1, keepdims=True)


def test_pair_distance_coincident_centres_stay_finite():
    """Two control points at one place: n̂ = x, no curvature term, a finite space."""
    _, plant, _ = make_arm_plant(obstacles=False)
    maps = PlantTaskMaps(plant)
    points = arm_control_points()
    maps.add_control_points([points[0], points[0]])
    maps.add_point_pairs([(0, 1)])
    context = plant.CreateDefaultContext()
    batch = _spaces(plant, maps, context, np.zeros(7), np.ones(7))["pair_distance"]
    for field in ("y", "yd", "J", "Jdot_v"):
        assert np.all(np.isfinite(getattr(batch, field))), field
    assert batch.y[0, 0] == pytest.approx(-2 * points[0].radius)


def test_pair_registration_errors():
    _, plant, _ = make_arm_plant(obstacles=False)
    maps = PlantTaskMaps(plant)
    maps.add_control_points(arm_control_points()[:3])
    for bad in [(0, 0), (0, 3), (-1, 1)]:
        with pytest.raises(ValueError, match=r"control-point pair.*\[0, 3\)"):
            maps.add_point_pairs([bad])
    assert maps.point_pairs == []


# ---- moving obstacles -------------------------------------------------------------------
OBSTACLE_SHAPES = [Box(0.1, 0.2, 0.15), Sphere(0.06), Cylinder(0.05, 0.3), Capsule(0.04, 0.2)]


def _rotation(w_t: np.ndarray) -> RotationMatrix:
    angle = np.linalg.norm(w_t)
    return RotationMatrix(AngleAxis(angle, w_t / angle)) if angle > 0 else RotationMatrix()


@pytest.fixture(scope="module")
def arm_and_obstacles():
    _, plant, _ = make_arm_plant(obstacles=False)
    maps = PlantTaskMaps(plant)
    maps.add_control_points(arm_control_points())
    for i, shape in enumerate(OBSTACLE_SHAPES):
        maps.add_obstacle(Obstacle(f"moving_{i}", shape))
    return plant, maps


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_distance_rate_along_a_moving_obstacle_path(arm_and_obstacles, seed):
    """ṡ = ∇φ·(ṗ_C − v_O − ω_O × (p_C − p_O)) equals the finite-difference rate of the
    distance along the arm's and the obstacles' paths (each obstacle on a circle, turning)
    to 1e-6, and differs from the static-obstacle rate."""
    plant, maps = arm_and_obstacles
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    q, v = rng.uniform(-1.2, 1.2, 7), rng.normal(size=7)
    O = len(OBSTACLE_SHAPES)
    centre = rng.uniform([0.0, -0.3, 0.2], [0.4, 0.3, 0.6], (O, 3))
    radius, rate = rng.uniform(0.05, 0.3, O), rng.uniform(0.5, 3.0, O)  # circle, rad/s
    w = rng.normal(size=(O, 3))  # turning at a constant rate as it goes round
    R0 = [_rotation(rng.normal(size=3)) for _ in range(O)]

    def path(t):
        """Poses and spatial velocities at time t (a circle in each obstacle's xy plane)."""
        X, V = [], []
        for o in range(O):
            c, s_ = np.cos(rate[o] * t), np.sin(rate[o] * t)
            p = centre[o] + radius[o] * np.array([c, s_, 0.0])
            p_dot = radius[o] * rate[o] * np.array([-s_, c, 0.0])
            X.append(RigidTransform(_rotation(w[o] * t) @ R0[o], p))
            V.append(SpatialVelocity(w[o], p_dot))
        return X, V

    def distance(t, moving=True):
        X, V = path(t)
        return _spaces(plant, maps, context, q + t * v, v, X_WO=X, V_WO=V if moving else None)[
            "distance"
        ]

    exact = distance(0.0)
    h = 1e-6
    fd = (distance(h).y - distance(-h).y) / (2 * h)
    # Central difference with h = 1e-6: truncation h²·|s'''|/6 ≲ 1e-11 (|s'''| ≲ 10² on
    # these paths, away from the distance's region changes), rounding ε·|s|/h ≈ 1e-10.
    # The requirement is 1e-6. Ambiguous pairs (nearly equidistant to two faces, where
    # s is not differentiable) would need h below the distance to the switch.
    np.testing.assert_allclose(exact.yd, fd, rtol=0, atol=1e-6)
    static = distance(0.0, moving=False)
    assert np.max(np.abs(static.yd - exact.yd)) > 1e-3  # the obstacle motion matters


def test_distance_bias_with_obstacles_at_constant_spatial_velocity(arm_and_obstacles):
    """J̇v = s̈ at v̇ = 0 when each obstacle moves with a constant spatial velocity
    (origin on a line, constant angular velocity): the obstacle-frame rate terms."""
    plant, maps = arm_and_obstacles
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(21)
    O = len(OBSTACLE_SHAPES)
    for _ in range(3):
        q, v = rng.uniform(-1.2, 1.2, 7), rng.normal(size=7)
        p0 = rng.uniform([0.0, -0.3, 0.2], [0.4, 0.3, 0.6], (O, 3))
        w, v_O = rng.normal(size=(O, 3)), rng.normal(size=(O, 3))
        R0 = [_rotation(rng.normal(size=3)) for _ in range(O)]
        V = [SpatialVelocity(w[o], v_O[o]) for o in range(O)]

        def distance(t, q=q, v=v, p0=p0, w=w, v_O=v_O, R0=R0, V=V):
            X = [RigidTransform(_rotation(w[o] * t) @ R0[o], p0[o] + v_O[o] * t) for o in range(O)]
            return _spaces(plant, maps, context, q + t * v, v, X_WO=X, V_WO=V)["distance"]

        exact = distance(0.0)
        H = 1e-4
        second = (distance(H).y - 2 * exact.y + distance(-H).y) / H**2
        # As for the pair distances: truncation ~H²·|s''''| and rounding ε/H² ≈ 2e-8; with
        # the obstacles' velocities s̈ reaches O(50) and s'''' grows with it, hence the
        # relative part (the frame-rate terms alone are O(1–10), far above it).
        np.testing.assert_allclose(exact.Jdot_v, second, rtol=1e-5, atol=2e-5)


def test_kinematics_system_obstacle_velocity_port(arm_and_obstacles):
    """``obstacle_velocities`` enters ṡ as in ``compute``; unconnected means static; a
    wrong count or a non-finite velocity is an error naming the port or obstacle."""
    plant, maps = arm_and_obstacles
    system = RmpKinematics(maps)
    context = system.CreateDefaultContext()
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-1, 1, 7), rng.normal(size=7)])
    system.GetInputPort("state").FixValue(context, x)
    X = [RigidTransform([0.2 * o, 0.1, 0.4]) for o in range(len(OBSTACLE_SHAPES))]
    system.GetInputPort("obstacle_poses").FixValue(context, AbstractValue.Make(X))
    static = system.GetOutputPort("task_spaces").Eval(context)["distance"].yd.copy()
    V = [SpatialVelocity(rng.normal(size=3), rng.normal(size=3)) for _ in X]
    system.GetInputPort("obstacle_velocities").FixValue(context, AbstractValue.Make(V))
    moving = system.GetOutputPort("task_spaces").Eval(context)["distance"]
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, x)
    expected = maps.compute(plant_context, X, V)["distance"]
    assert_equal_to_rounding(moving.yd, expected.yd)  # the system and compute(): rounding
    assert np.max(np.abs(moving.yd - static)) > 1e-3
    system.GetInputPort("obstacle_velocities").FixValue(context, AbstractValue.Make(V[:2]))
    with pytest.raises(RuntimeError, match="obstacle_velocities.*2 entries; expected 4"):
        system.GetOutputPort("task_spaces").Eval(context)
    V[1] = SpatialVelocity([np.nan, 0, 0], [0, 0, 0])
    system.GetInputPort("obstacle_velocities").FixValue(context, AbstractValue.Make(V))
    with pytest.raises(ValueError, match="'moving_1': non-finite spatial velocity"):
        system.GetOutputPort("task_spaces").Eval(context)
