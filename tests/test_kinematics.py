"""PlantTaskMaps' vectorized kinematics against Drake's own Jacobians and bias accelerations.

Both evaluation paths (docs/math.md §1, :mod:`rmp_drake.kinematics.plan`) are checked:
the analytic one (revolute and prismatic joints: Jacobian columns from the joint axes)
on the YuMi, the test arm and a mixed revolute/prismatic arm with welded bodies, and the
general one (Drake's spatial Jacobians) on a plant with a universal joint.
"""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import add_arm
from numerics import assert_equal_to_rounding
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
    UniversalJoint,
    WeldJoint,
)

import rmp_drake.kinematics.plan as kinematics_plan
from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.yumi.model import (
    add_yumi,
    load_control_points,
    tcp_frame_name,
)

KV = JacobianWrtVariable.kV
# Positions and velocities are O(1) (links ≤ 0.5 m, |v| ≲ 3): the analytic and Drake's
# recursive evaluations differ by rounding, ~1e-15; 1e-12 absolute leaves ample margin
# while catching any wrong term (each is O(0.01) or more for these states).
TOL = 1e-12


def _inertia() -> SpatialInertia:
    return SpatialInertia.MakeFromCentralInertia(
        1.0, [0.01, 0.0, 0.05], UnitInertia.SolidBox(0.05, 0.05, 0.1)
    )


def mixed_arm() -> tuple[MultibodyPlant, list[ControlPoint], list[str]]:
    """Revolute, prismatic, revolute (offset joint frames), a welded tool; 4 DOF."""
    plant = MultibodyPlant(0.0)
    parent = plant.world_body()
    joints = [
        (RevoluteJoint, [0.3, 0.5, 0.8]),
        (PrismaticJoint, [1.0, 0.0, 0.0]),
        (RevoluteJoint, [0.0, 1.0, 0.0]),
        (PrismaticJoint, [0.0, 0.6, 0.8]),
    ]
    for i, (kind, axis) in enumerate(joints):
        body = plant.AddRigidBody(f"link{i}", _inertia())
        F = plant.AddFrame(
            FixedOffsetFrame(
                f"F{i}",
                parent.body_frame(),
                RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0, 0, 0.2]),
            )
        )
        M = plant.AddFrame(
            FixedOffsetFrame(
                f"M{i}",
                body.body_frame(),
                RigidTransform(RollPitchYaw(-0.2, 0.1, 0.4), [0.05, 0, 0]),
            )
        )
        plant.AddJoint(kind(f"joint{i}", F, M, np.asarray(axis) / np.linalg.norm(axis)))
        parent = body
    tool = plant.AddRigidBody("tool", _inertia())
    plant.AddJoint(
        WeldJoint("weld", parent.body_frame(), tool.body_frame(), RigidTransform([0, 0.1, 0.1]))
    )
    plant.AddFrame(
        FixedOffsetFrame(
            "tcp", tool.body_frame(), RigidTransform(RollPitchYaw(0.3, 0, 0), [0, 0, 0.05])
        )
    )
    plant.Finalize()
    points = [ControlPoint(f"link{i}", (0.02, -0.03, 0.1), 0.05) for i in range(4)]
    points.append(ControlPoint("tool", (0.0, 0.01, 0.04), 0.03))
    return plant, points, ["tcp", "link2"]


def universal_arm() -> tuple[MultibodyPlant, list[ControlPoint], list[str]]:
    """A universal joint (2 DOF, not revolute/prismatic) then a revolute one: general path."""
    plant = MultibodyPlant(0.0)
    link0 = plant.AddRigidBody("link0", _inertia())
    link1 = plant.AddRigidBody("link1", _inertia())
    plant.AddJoint(UniversalJoint("u", plant.world_frame(), link0.body_frame()))
    F = plant.AddFrame(FixedOffsetFrame("F", link0.body_frame(), RigidTransform([0, 0, 0.3])))
    plant.AddJoint(RevoluteJoint("r", F, link1.body_frame(), [0.0, 1.0, 0.0]))
    plant.AddFrame(FixedOffsetFrame("tip", link1.body_frame(), RigidTransform([0, 0, 0.2])))
    plant.Finalize()
    points = [
        ControlPoint("link0", (0, 0.02, 0.1), 0.05),
        ControlPoint("link1", (0.01, 0, 0.2), 0.04),
    ]
    return plant, points, ["tip"]


def chain_arm() -> tuple[MultibodyPlant, list[ControlPoint], list[str]]:
    plant = MultibodyPlant(0.0)
    add_arm(plant)
    plant.Finalize()
    points = [ControlPoint(f"arm_link{i}", (0.01, 0.0, 0.06), 0.04) for i in range(7)]
    return plant, points, ["arm_tool", "arm_link3"]


def yumi() -> tuple[MultibodyPlant, list[ControlPoint], list[str]]:
    plant = MultibodyPlant(0.0)
    add_yumi(plant)
    plant.Finalize()
    points = load_control_points()
    return plant, points, [tcp_frame_name("right"), tcp_frame_name("left")]


PLANTS = {"yumi": yumi, "arm": chain_arm, "mixed": mixed_arm, "universal": universal_arm}
ANALYTIC = {"yumi": True, "arm": True, "mixed": True, "universal": False}


@pytest.mark.parametrize("name", list(PLANTS))
def test_vector_spaces_match_drake(name):
    """Points and frame axes: y, J, ẏ = Jv and J̇v equal Drake's to 1e-12, on both paths."""
    plant, points, frames = PLANTS[name]()
    maps = PlantTaskMaps(plant)
    maps.add_control_points(points)
    for frame in frames:
        maps.add_frame_origin(frame)
        for axis in "xz":
            maps.add_frame_axis(frame, axis)
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    rng = np.random.default_rng(11)
    for _ in range(4):
        plant.SetPositions(context, rng.uniform(-1.5, 1.5, plant.num_positions()))
        v = rng.normal(size=plant.num_velocities())
        plant.SetVelocities(context, v)
        spaces = maps.compute(context)
        assert maps._plan.analytic is ANALYTIC[name]
        # Points: control points, then frame origins.
        expected = [
            (maps.control_point_body(p).body_frame(), np.asarray(p.p_BC, float)) for p in points
        ]
        expected += [(maps.frame(f), np.zeros(3)) for f in frames]
        got = [spaces["point"]] * len(points) + [spaces["origin"]] * len(frames)
        rows = list(range(len(points))) + list(range(len(frames)))
        for (frame, p), batch, k in zip(expected, got, rows, strict=True):
            p_W = plant.CalcPointsPositions(context, frame, p, world)[:, 0]
            J = plant.CalcJacobianTranslationalVelocity(context, KV, frame, p, world, world)
            bias = plant.CalcBiasTranslationalAcceleration(context, KV, frame, p, world, world)
            np.testing.assert_allclose(batch.y[k], p_W, rtol=0, atol=TOL)
            np.testing.assert_allclose(batch.J[k], J, rtol=0, atol=TOL)
            np.testing.assert_allclose(batch.yd[k], J @ v, rtol=0, atol=TOL)
            np.testing.assert_allclose(batch.Jdot_v[k], bias[:, 0], rtol=0, atol=TOL)
        # Axes a = R_WF e_i: J = −[a]× J_ω, J̇v = α_bias × a + ω × (ω × a).
        for f, frame_name in enumerate(frames):
            frame = maps.frame(frame_name)
            R = frame.CalcRotationMatrixInWorld(context).matrix()
            J_w = plant.CalcJacobianAngularVelocity(context, KV, frame, world, world)
            alpha = plant.CalcBiasSpatialAcceleration(
                context, KV, frame, np.zeros(3), world, world
            ).rotational()
            w = J_w @ v
            for j, i in enumerate((0, 2)):
                a, k = R[:, i], 2 * f + j
                np.testing.assert_allclose(spaces["axis"].y[k], a, rtol=0, atol=TOL)
                np.testing.assert_allclose(
                    spaces["axis"].J[k], -np.cross(a, J_w, axisb=0, axisc=0), rtol=0, atol=TOL
                )
                np.testing.assert_allclose(
                    spaces["axis"].Jdot_v[k],
                    np.cross(alpha, a) + np.cross(w, np.cross(w, a)),
                    rtol=0,
                    atol=TOL,
                )


def test_analytic_and_general_paths_agree(monkeypatch):
    """Forcing the general path on the YuMi gives the analytic path's spaces to rounding."""
    plant, points, frames = yumi()
    maps = PlantTaskMaps(plant)
    maps.add_control_points(points)
    maps.add_frame_origin(frames[0])
    maps.add_frame_axis(frames[1], "y")
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(5)
    plant.SetPositions(context, rng.uniform(-1, 1, 14))
    plant.SetVelocities(context, rng.normal(size=14))
    analytic = maps.compute(context)
    plan = maps._plan
    assert plan.analytic
    general = PlantTaskMaps(plant)
    general.add_control_points(points)
    general.add_frame_origin(frames[0])
    general.add_frame_axis(frames[1], "y")
    # Planned with no joint type eligible for the analytic path: Drake's Jacobians and
    # accelerations, the same registrations.
    monkeypatch.setattr(kinematics_plan, "_ANALYTIC_JOINTS", ())
    general._plan = kinematics_plan.make_plan(general.registrations)
    assert not general._plan.analytic
    other = general.compute(context)
    for key in ("point", "origin", "axis"):
        for field in ("y", "yd", "J", "Jdot_v"):
            np.testing.assert_allclose(
                getattr(analytic[key], field), getattr(other[key], field), rtol=0, atol=TOL
            )


def test_item_products_agree_with_per_item_products(monkeypatch):
    """The items in world from one all-bodies product (the YuMi's plan) equal the per-item
    products (the plan beyond ITEM_PRODUCT_MAX_ENTRIES) to rounding, and so the spaces."""
    plant, points, frames = yumi()

    def spaces():
        maps = PlantTaskMaps(plant)
        maps.add_control_points(points)
        maps.add_frame_origin(frames[0])
        maps.add_frame_axis(frames[1], "z")
        return maps, maps.compute(context)

    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(8)
    plant.SetPositions(context, rng.uniform(-1, 1, 14))
    plant.SetVelocities(context, rng.normal(size=14))
    maps, fast = spaces()
    assert maps._plan.item_entries is not None
    monkeypatch.setattr(kinematics_plan, "ITEM_PRODUCT_MAX_ENTRIES", 0)
    maps, slow = spaces()
    assert maps._plan.item_entries is None
    for key in ("point", "origin", "axis"):
        for field in ("y", "yd", "J", "Jdot_v"):
            # 4-term dot products summed in another order: a few ulps of the largest
            # entry (~1 m, 1/s).
            assert_equal_to_rounding(getattr(fast[key], field), getattr(slow[key], field))


def test_point_positions_and_distances_are_computes_values():
    """The sampler's query gives compute()'s point positions and obstacle distances at any
    velocity (distances do not depend on it), to rounding: another entry point to the
    same formulas."""
    plant, points, _ = yumi()
    maps = PlantTaskMaps(plant)
    maps.add_control_points(points)
    maps.add_obstacle(Obstacle("box", Box(0.2, 0.3, 0.1), RigidTransform([0.4, 0.1, 0.2])))
    maps.add_obstacle(Obstacle("can", Cylinder(0.05, 0.3), RigidTransform([0.3, -0.2, 0.3])))
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(3):
        plant.SetPositions(context, rng.uniform(-1, 1, 14))
        plant.SetVelocities(context, rng.normal(size=14))
        spaces = maps.compute(context)
        p_W, s = maps.point_positions_and_distances(context)
        assert_equal_to_rounding(p_W, spaces["point"].y)
        assert_equal_to_rounding(s, spaces["distance"].y.reshape(len(points), 2))


def test_joint_spaces_alone_need_no_posed_body():
    # Only joint and configuration spaces: the plan poses no body at all.
    plant, _, _ = chain_arm()
    maps = PlantTaskMaps(plant)
    maps.add_joints()
    context = plant.CreateDefaultContext()
    q = np.linspace(-0.5, 0.5, plant.num_positions())
    v = np.linspace(1.0, 2.0, plant.num_velocities())
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    spaces = maps.compute(context)
    assert maps._plan.bodies == []
    np.testing.assert_array_equal(spaces["joint"].y[:, 0], q)
    np.testing.assert_array_equal(spaces["configuration"].yd[0], v)
