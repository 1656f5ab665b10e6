"""Self-collision: the pair rule from the model, ``add_self_collision`` on two plants, subtree
roots (one tree per arm) and their combination (docs/math.md §1.7–§1.8)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from drake_models import ARM_DOF, make_two_arm_plant, two_arm_control_points
from numerics import assert_equal_to_rounding
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.builder.subtrees import combine_subtree_controllers
from rmp_drake.kinematics.self_collision import (
    REASONS,
    _samples,
    select_self_collision_pairs,
)
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.scenario.io import load_scenario
from rmp_drake.simulation.runner import run_scenario
from rmp_drake.systems.drive import add_kinematic_drive
from rmp_drake.yumi.controller import YumiRmpParams
from rmp_drake.yumi.dual_arm import RobotSelfDistance
from rmp_drake.yumi.model import (
    YUMI_Q0,
    build_yumi_scene,
    load_control_points,
)

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios"

NV = 2 * ARM_DOF


def _arms(points: list) -> list[str]:
    """The arm of each of the YuMi's control points (the file lists the right arm's, then
    the left arm's)."""
    right, left = load_control_points(arm="right"), load_control_points(arm="left")
    assert points == right + left
    return ["right"] * len(right) + ["left"] * len(left)


ARMS = ("left", "right")


def _link(name: str) -> tuple[str, int]:
    """``"left_link3"`` → ``("left", 3)``."""
    arm, link = name.split("_link")
    return arm, int(link)


@pytest.fixture(scope="module")
def two_arms():
    return make_two_arm_plant()


def test_rule_on_two_arms_matches_the_topology(two_arms):
    """Same link, adjacent links (including each arm's first link and the torso, both on
    the world), same limb: the rule's reasons agree with the arms' link numbers."""
    _, plant, scene_graph = two_arms
    rmp = RmpFlowBuilder(plant)
    points = two_arm_control_points()
    rmp.add_control_points(points)
    selection = rmp.add_self_collision(scene_graph)
    watched = set(selection.pairs)
    reason_of = {
        (a, b): r for r, pairs in selection.excluded.items() for k, a, b in pairs if k == "points"
    }
    for a in range(len(points)):
        for b in range(a + 1, len(points)):
            (arm_a, i), (arm_b, j) = _link(points[a].body), _link(points[b].body)
            if arm_a != arm_b:  # two limbs: watched (none is always close here)
                assert (a, b) in watched
            elif i == j:
                assert reason_of[(a, b)] == "same link"
            elif abs(i - j) == 1:
                assert reason_of[(a, b)] == "adjacent links"
            else:
                assert reason_of[(a, b)] == "same limb"
    assert len(selection.pairs) == 15 * 15  # every left point against every right point
    # The torso (welded to the world) against the points: adjacent to each first link.
    assert [part.body for part in selection.parts] == ["torso"]
    for c, _ in selection.point_parts:
        assert _link(points[c].body)[1] > 0
    excluded_parts = [c for r, lst in selection.excluded.items() for k, c, _ in lst if k == "part"]
    assert sorted(_link(points[c].body)[1] for c in excluded_parts) == [0] * 4
    excluded = sum(len(v) for v in selection.excluded.values())
    assert excluded + len(watched) + len(selection.point_parts) == 30 * 29 // 2 + 30


def test_rule_within_limbs_and_always_close(two_arms):
    """``within_limbs`` watches the non-adjacent links of one arm, except the pairs that
    are closer than ``margin`` at q₀ and in every sample (checked on those samples)."""
    _, plant, scene_graph = two_arms
    maps = PlantTaskMaps(plant)
    points = two_arm_control_points()
    maps.add_control_points(points)
    # Two links apart, the top sphere of link i and the base sphere of link i + 2 are at
    # most 0.06 + 0.12 = 0.18 m apart (s ≤ 0.10 m with both radii): always closer than
    # a 0.12 m margin. Further apart, the middle joints can open them beyond it.
    margin = 0.12
    selection = select_self_collision_pairs(maps, within_limbs=True, samples=50, margin=margin)
    assert not selection.excluded["same limb"]
    close = [(a, b) for _, a, b in selection.excluded["always close"]]
    assert close
    context = plant.CreateDefaultContext()
    samples = _samples(plant, plant.GetDefaultPositions(), 50, 0)
    distances = []
    for q in samples:
        plant.SetPositions(context, q)
        p = maps.compute(context)["point"].y
        r = np.array([pt.radius for pt in points])
        distances.append(np.linalg.norm(p[:, None] - p[None], axis=2) - r[:, None] - r[None])
    distances = np.array(distances)
    for a, b in close:
        assert np.all(distances[:, a, b] < margin)
    for a, b in selection.pairs:
        assert np.any(distances[:, a, b] >= margin)
        assert selection.min_distance[selection.pairs.index((a, b))] == pytest.approx(
            distances[:, a, b].min()
        )


def test_rule_on_the_yumi():
    """The YuMi: both arms' 22 points against each other, and against the torso's three
    boxes except each arm's first link (adjacent to the torso); within one arm only the
    wrist's always-close pairs are left out."""
    scene = build_yumi_scene()
    rmp = RmpFlowBuilder(scene.plant)
    points = load_control_points()
    rmp.add_control_points(points)
    selection = rmp.add_self_collision(scene.scene_graph, YUMI_Q0)
    assert len(selection.pairs) == 22 * 22
    side = _arms(points)
    assert all(side[a] != side[b] for a, b in selection.pairs)
    assert sorted({part.body for part in selection.parts}) == ["yumi_body"]
    assert len(selection.parts) == 3
    first_links = {c for c, p in enumerate(points) if p.body.startswith("yumi_link_1")}
    assert {c for c, _ in selection.point_parts} == set(range(44)) - first_links
    assert selection.summary().startswith("484 point pairs and 120 point–part pairs watched")
    maps = PlantTaskMaps(scene.plant)
    maps.add_control_points(points)
    within = select_self_collision_pairs(maps, q0=YUMI_Q0, within_limbs=True)
    close = {(points[a].body, points[b].body) for _, a, b in within.excluded["always close"]}
    assert close == {
        (f"yumi_link_5_{s}", body)
        for s in "rl"
        for body in (f"yumi_link_7_{s}", f"gripper_{s}_base")
    }
    assert set(REASONS) == set(within.excluded)


def test_add_self_collision_errors(two_arms):
    _, plant, scene_graph = two_arms
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match="register control points first"):
        rmp.add_self_collision()
    rmp.add_control_points(two_arm_control_points())
    selection = rmp.add_self_collision()
    with pytest.raises(ValueError, match="called already"):
        rmp.add_self_collision()
    other = RmpFlowBuilder(plant)
    other.add_control_points(two_arm_control_points()[:10])
    with pytest.raises(ValueError, match="selection is for 30 control points; 10 are"):
        other.add_self_collision(selection=selection)


def _crossing_run(plant, scene_graph, builder, self_collision: bool, per_arm: bool = False):
    """Both test arms driven toward each other's side (their tools cross); returns the
    logged states and the smallest left–right control-point distance."""
    q0 = np.tile([0.0, 0.6, 0.0, 0.6, 0.0, 0.4, 0.0], 2)
    goals = {"left": [0.35, -0.2, 0.45], "right": [0.35, 0.2, 0.45]}

    def declare(rmp: RmpFlowBuilder, arms, posture) -> None:
        for arm in arms:
            rmp.add_position_target(arm, f"{arm}_tool")
        rmp.add_control_points(two_arm_control_points())
        if self_collision:
            rmp.add_self_collision(q0=q0)
        rmp.add_joint_limits()
        rmp.add_posture(posture)
        rmp.add_damping()

    if per_arm:
        subtrees = {}
        for arm in ARMS:
            joints = [f"{arm}_joint{i}" for i in range(ARM_DOF)]
            rmp = RmpFlowBuilder(plant, root_joints=joints)
            declare(rmp, [arm], q0[rmp.task_maps.root])
            subtrees[arm] = (rmp, rmp.build())
        controller = combine_subtree_controllers(subtrees, builder)
    else:
        rmp = RmpFlowBuilder(plant)
        declare(rmp, ARMS, q0)
        controller = rmp.build(builder)
    integrator = add_kinematic_drive(builder, plant, None, controller, 0.004, q0)
    logger = LogVectorOutput(integrator.GetOutputPort("state"), builder, 0.004)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    c = controller.GetMyContextFromRoot(context)
    for arm, p in goals.items():
        controller.GetInputPort(f"p_WT_{arm}").FixValue(c, np.asarray(p))
    simulator.AdvanceTo(2.0)
    states = logger.FindLog(context).data().T
    maps = PlantTaskMaps(plant)
    points = two_arm_control_points()
    maps.add_control_points(points)
    plant_context = plant.CreateDefaultContext()
    r = np.array([p.radius for p in points])
    closest = np.inf
    for x in states[::5]:
        plant.SetPositions(plant_context, x[:NV])
        p = maps.compute(plant_context)["point"].y
        d = np.linalg.norm(p[:15, None] - p[None, 15:], axis=2) - r[:15, None] - r[None, 15:]
        closest = min(closest, d.min())
    return states, closest


@pytest.mark.parametrize("per_arm", [False, True])
def test_self_collision_keeps_two_test_arms_apart(per_arm):
    """Tools sent across each other: without self-collision RMPs the arms' spheres
    interpenetrate; with them (one 14-D tree, or one tree per arm) they stay apart."""
    # The plant supplies kinematics only: it stays out of the simulated diagrams.
    _, plant, scene_graph = make_two_arm_plant(torso=False)
    _, without = _crossing_run(plant, scene_graph, DiagramBuilder(), self_collision=False)
    states, with_ = _crossing_run(plant, scene_graph, DiagramBuilder(), True, per_arm)
    assert without < -0.02
    assert with_ > 0.0
    assert np.all(np.isfinite(states))


# ---- subtree roots ------------------------------------------------------------------------
def test_subtree_root_spaces_are_the_root_columns(two_arms):
    """A subtree root keeps every ẏ and J̇v of the whole plant (the other arm's motion is
    external) and the root's columns of every J; joints and configuration are the root's."""
    _, plant, _ = two_arms
    points = two_arm_control_points()
    full = PlantTaskMaps(plant)
    sub = PlantTaskMaps(plant, root_joints=[f"left_joint{i}" for i in range(ARM_DOF)])
    for maps in (full, sub):
        maps.add_control_points(points)
        maps.add_point_pairs([(0, 20), (3, 29), (16, 25)])
        maps.add_frame_origin("right_tool")
        maps.add_joints([f"left_joint{i}" for i in (2, 5)])
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(6)
    plant.SetPositions(context, rng.uniform(-1, 1, NV))
    plant.SetVelocities(context, rng.normal(size=NV))
    a, b = full.compute(context), sub.compute(context)
    root = sub.root
    for key in ("point", "pair_distance", "origin", "joint"):
        # Two plans (all joints, the root's) of the same products: to rounding.
        assert_equal_to_rounding(a[key].y, b[key].y)
        assert_equal_to_rounding(a[key].yd, b[key].yd)
        assert_equal_to_rounding(a[key].Jdot_v, b[key].Jdot_v)
        assert_equal_to_rounding(a[key].J[:, :, root], b[key].J)
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    np.testing.assert_array_equal(b["configuration"].y[0], q[root])
    np.testing.assert_array_equal(b["configuration"].yd[0], v[root])
    assert b["configuration"].J.shape == (1, ARM_DOF, ARM_DOF)
    assert sub.points_moved_by_root().tolist() == [True] * 15 + [False] * 15
    with pytest.raises(ValueError, match="no 1-DOF joint named 'right_joint0' in the root"):
        sub.add_joints(["right_joint0"])
    with pytest.raises(ValueError, match="root joint 'elbow' is not a joint"):
        PlantTaskMaps(plant, root_joints=["elbow"])


def test_per_arm_trees_equal_the_joint_tree_without_coupling(two_arms):
    """Without leaves coupling the arms the root metric is block-diagonal, so one tree per
    arm resolves exactly the joint tree's q̈; a cross-arm self-collision pair in contact
    couples them, and the trees differ (the other arm is then a moving obstacle)."""
    _, plant, _ = two_arms
    q0 = np.zeros(NV)

    def declare(rmp, arms):
        for arm in arms:
            rmp.add_position_target(arm, f"{arm}_tool")
        rmp.add_control_points(two_arm_control_points())
        rmp.add_self_collision(q0=q0, samples=0)
        rmp.add_joint_limits()
        rmp.add_posture(np.zeros(rmp.task_maps.nr))
        rmp.add_damping()

    joint = RmpFlowBuilder(plant)
    declare(joint, ARMS)
    subtrees = {}
    for arm in ARMS:
        rmp = RmpFlowBuilder(plant, root_joints=[f"{arm}_joint{i}" for i in range(ARM_DOF)])
        declare(rmp, [arm])
        subtrees[arm] = (rmp, rmp.build())
    controllers = [joint.build(), combine_subtree_controllers(subtrees)]
    contexts = [c.CreateDefaultContext() for c in controllers]
    for c, ctx in zip(controllers, contexts, strict=True):
        c.GetInputPort("p_WT_left").FixValue(ctx, np.array([0.3, 0.3, 0.4]))
        c.GetInputPort("p_WT_right").FixValue(ctx, np.array([0.3, -0.3, 0.4]))

    def qdd(x):
        out = []
        for c, ctx in zip(controllers, contexts, strict=True):
            c.GetInputPort("state").FixValue(ctx, x)
            out.append(c.GetOutputPort("desired_acceleration").Eval(ctx).copy())
        return out

    rng = np.random.default_rng(3)
    apart = np.concatenate([rng.uniform(-0.3, 0.3, NV), rng.normal(size=NV)])
    a, b = qdd(apart)
    # Two resolves of the same block-diagonal system: equal to rounding (1e-9 relative
    # to q̈ of O(10–100)).
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    # Tilt both arms toward each other (joint 2 turns about x) until spheres overlap.
    bent = np.zeros(2 * NV)
    bent[2], bent[ARM_DOF + 2] = 0.55, -0.55
    bent[NV:] = rng.normal(size=NV)
    spaces = joint.task_maps
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, bent)
    assert spaces.compute(context)["pair_distance"].y.min() < 0.0
    a, b = qdd(bent)
    assert np.max(np.abs(a - b)) > 1e-3


def test_combine_subtree_controllers_errors(two_arms):
    _, plant, _ = two_arms

    def tree(joints):
        rmp = RmpFlowBuilder(plant, root_joints=joints)
        rmp.add_damping()
        return rmp, rmp.build()

    left = [f"left_joint{i}" for i in range(ARM_DOF)]
    right = [f"right_joint{i}" for i in range(ARM_DOF)]
    with pytest.raises(ValueError, match=r"share the velocity 0 \(left_joint0\)"):
        combine_subtree_controllers({"a": tree(left), "b": tree(left[:1])})
    with pytest.raises(
        ValueError, match=r"no subtree has the velocities \['13 \(right_joint6\)'\]"
    ):
        combine_subtree_controllers({"a": tree(left), "b": tree(right[:-1])})
    full = RmpFlowBuilder(plant)
    full.add_damping()
    with pytest.raises(ValueError, match="whole plant as its root"):
        combine_subtree_controllers({"a": (full, full.build())})
    combined = combine_subtree_controllers({"l": tree(left), "r": tree(right)}, DiagramBuilder())
    assert combined.GetInputPort("state").size() == 2 * NV
    assert combined.GetOutputPort("desired_acceleration").size() == NV
    assert combined.HasOutputPort("root_rmp_l") and combined.HasOutputPort("root_rmp_r")


def test_yumi_crossing_collides_without_self_collision_and_not_with_it():
    """``crossing.yaml`` (the forearms pass each other), its first 1.2 s: without
    self-collision RMPs the arms interpenetrate (SceneGraph, from ~0.25 s); with them
    (the YuMi default) they never touch and both hands reach their targets."""
    scenario = load_scenario(SCENARIOS / "crossing.yaml")
    scenario = dataclasses.replace(scenario, duration=1.2)
    distance = RobotSelfDistance(scenario)
    without = run_scenario(
        scenario, params=YumiRmpParams(self_collision=False), quiet=True, plots=False, html=False
    )
    assert distance.distances(without.q).arm_to_arm.min() < -0.01
    with_ = run_scenario(scenario, quiet=True, plots=False, html=False)
    d = distance.distances(with_.q)
    assert not d.contact and d.arm_to_arm.min() > 0.01
    assert all(r.reached for r in with_.targets) and with_.collision_free


def test_arm_distances_are_bounded_below_by_the_control_spheres():
    """The control spheres contain each body's collision geometry, so the SceneGraph
    arm-to-arm distance is at least the closest cross-arm sphere distance (both capped at
    the checker's 0.5 m query range) on random configurations."""
    scenario = load_scenario(SCENARIOS / "crossing.yaml")
    distance = RobotSelfDistance(scenario)
    scene = build_yumi_scene()
    maps = PlantTaskMaps(scene.plant)
    points = load_control_points()
    maps.add_control_points(points)
    side = _arms(points)
    right = [k for k, arm in enumerate(side) if arm == "right"]
    left = [k for k, arm in enumerate(side) if arm == "left"]
    r = np.array([p.radius for p in points])
    rng = np.random.default_rng(5)
    lo, hi = scene.plant.GetPositionLowerLimits(), scene.plant.GetPositionUpperLimits()
    q = YUMI_Q0 + 0.6 * rng.uniform(lo, hi, (30, 14))
    q = np.clip(q, lo, hi)
    d = distance.distances(q)
    context = scene.plant.CreateDefaultContext()
    for i, qi in enumerate(q):
        scene.plant.SetPositions(context, qi)
        p = maps.compute(context)["point"].y
        s = np.linalg.norm(p[right][:, None] - p[left][None], axis=2) - r[right][:, None]
        s -= r[left][None]
        assert d.arm_to_arm[i] >= min(s.min(), 0.5) - 1e-9
    assert np.any(d.arm_to_arm < 0.5)
