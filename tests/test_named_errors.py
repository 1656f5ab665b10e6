"""Early, named errors in the core and the builder (issue 11): each error is raised where
the mistake is made, names the thing that is wrong and the valid choices, and a failed
registration leaves no trace."""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import ARM_DOF, arm_control_points, make_arm_plant
from pydrake.geometry import Box, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.systems.framework import DiagramBuilder

from rmp_drake import ControlPoint, RmpFlowBuilder
from rmp_drake.core import AffineMap, RmpRoot, SphereDistanceMap, TargetOffsetMap
from rmp_drake.core.leaves import AttractorRmp, CollisionRmp, JointLimitRmp, PostureRmp


@pytest.fixture(scope="module")
def arm():
    _, plant, scene_graph = make_arm_plant()
    return plant, scene_graph


# ---- core ----------------------------------------------------------------------------------


def test_attractor_needs_its_dimension():
    with pytest.raises(TypeError, match="dim"):
        AttractorRmp()


def test_add_child_leaf_dimension_mismatch_names_both():
    root = RmpRoot(dim=2)
    with pytest.raises(ValueError, match=r"'goal'.*AttractorRmp is 3-D.*space is 2-D"):
        root.add_child("goal", TargetOffsetMap([1.0, 0.0]), AttractorRmp(3))
    assert root.children == []  # nothing attached
    root.add_child("goal", TargetOffsetMap([1.0, 0.0]), AttractorRmp(2))  # the name is free


def test_add_child_map_input_dimension_mismatch():
    root = RmpRoot(dim=2)
    with pytest.raises(ValueError, match=r"TargetOffsetMap takes 3-D input but node 'root' is 2-D"):
        root.add_child("goal", TargetOffsetMap([1.0, 0.0, 0.0]), AttractorRmp(3))
    with pytest.raises(ValueError, match=r"SphereDistanceMap takes 3-D input"):
        root.add_child("walls", SphereDistanceMap(np.zeros((2, 3)), [0.1, 0.2]), CollisionRmp())


def test_leaf_and_node_instance_counts_must_agree():
    root = RmpRoot(dim=2)
    per_instance = CollisionRmp(influence_radius=[0.1, 0.2, 0.3])  # 3 instances
    with pytest.raises(ValueError, match=r"parameters for 3 instances but the node has 2"):
        root.add_child("walls", SphereDistanceMap(np.ones((2, 2)), [0.1, 0.2]), per_instance)
    node = root.add_child("walls", SphereDistanceMap(np.ones((2, 2)), [0.1, 0.2]))
    with pytest.raises(ValueError, match=r"node 'walls'.*3 instances but the node has 2"):
        node.policy = per_instance
    with pytest.raises(ValueError, match=r"node 'walls'.*is 2-D but the node's space is 1-D"):
        node.policy = AttractorRmp(2)


def test_map_instances_must_pair_with_the_parent():
    root = RmpRoot(dim=2)
    points = root.add_child("points", AffineMap(np.stack([np.eye(2)] * 3)))  # 3 instances
    with pytest.raises(ValueError, match=r"has 2 instances but node 'points' has 3"):
        points.add_child("goal", TargetOffsetMap(np.zeros((2, 2))), AttractorRmp(2))
    points.add_child("goal", TargetOffsetMap(np.zeros((3, 2))), AttractorRmp(2))


def test_normalized_distance_needs_positive_radii():
    with pytest.raises(ValueError, match="normalized=True divides by the radii"):
        SphereDistanceMap([[0.0, 0.0]], [0.0], normalized=True)


# ---- ControlPoint --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("link", (0.0, 0.1), 0.1), r"p_BC must be 3 values .* \(2 values\)"),
        (("link", (0.0, 0.1, np.nan), 0.1), r"p_BC\[2\] is nan"),
        (("link", (0.0, np.inf, 0.0), 0.1), r"p_BC\[1\] is inf"),
        (("link", (0.0, 0.0, 0.0), -0.1), r"radius must be finite and ≥ 0 \(m\); got -0.1"),
        (("link", (0.0, 0.0, 0.0), np.inf), r"radius must be finite"),
        (("link", (0.0, "a", 0.0), 0.1), r"p_BC\[1\] must be a number"),
        (("", (0.0, 0.0, 0.0), 0.1), r"ControlPoint.body must be a body name"),
        (("link", (0.0, 0.0, 0.0), 0.1, ""), r"model_instance must be None or"),
    ],
)
def test_control_point_is_validated_at_construction(args, message):
    with pytest.raises(ValueError, match=message):
        ControlPoint(*args)


def test_control_point_fields_are_normalized():
    point = ControlPoint("link", [0, 1, 2], 1)
    assert point.p_BC == (0.0, 1.0, 2.0) and point.radius == 1.0


def test_builder_takes_only_control_points_and_adds_nothing(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    good = ControlPoint("arm_link0", (0.0, 0.0, 0.0), 0.05)
    bad = ("arm_link1", (0.0, 0.1, 0.0), 0.05)  # the fields, not a ControlPoint
    with pytest.raises(ValueError, match=r"points\[1\] is a tuple, not a ControlPoint"):
        rmp.add_control_points([good, bad])
    with pytest.raises(ValueError, match=r"'no_body'.*valid bodies.*arm_link0"):
        rmp.add_control_points([good, ControlPoint("no_body", (0.0, 0.0, 0.0), 0.1)])
    assert rmp.task_maps.control_points == []
    with pytest.raises(ValueError, match=r"AttractorRmp is 3-D but the 'distance' space is 1-D"):
        rmp.add_control_points([good], leaf=AttractorRmp(3))
    assert rmp.task_maps.control_points == []


# ---- registrations leave no trace ------------------------------------------------------------


def test_failed_pose_target_leaves_no_trace(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match=r"target 'hand'.*no frame named 'tool'.*arm_tool"):
        rmp.add_pose_target("hand", frame="tool")
    with pytest.raises(
        ValueError, match=r"target 'hand': axes must be distinct names from x, y, z"
    ):
        rmp.add_pose_target("hand", frame="arm_tool", axes=("x", "w"))
    with pytest.raises(ValueError, match=r"axes must be distinct"):
        rmp.add_pose_target("hand", frame="arm_tool", axes="xx")
    with pytest.raises(
        ValueError, match=r"axis_leaf.*AttractorRmp is 2-D but the 'axis' space is 3-D"
    ):
        rmp.add_pose_target("hand", frame="arm_tool", axis_leaf=AttractorRmp(2))
    assert rmp.task_maps.origin_frames == [] and rmp.task_maps.axis_frames == []
    assert rmp.add_pose_target("hand", frame="arm_tool") == "X_WT_hand"  # the name was free
    with pytest.raises(
        ValueError, match=r"a target named 'hand' exists already; targets: \['hand'\]"
    ):
        rmp.add_position_target("hand", frame="arm_link3")
    assert len(rmp.task_maps.origin_frames) == 1


def test_failed_joint_registrations_leave_no_trace(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match=r"no 1-DOF joint named 'elbow'.*valid joints.*arm_joint0"):
        rmp.add_joint_limits(["arm_joint0", "elbow"])
    with pytest.raises(ValueError, match=r"JointLimitRmp: speed_scale must be > 0"):
        rmp.add_joint_limits(speed_scale=-1.0)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'lam'"):
        rmp.add_velocity_limits(lam=1.0)
    assert rmp.task_maps.joints == []
    assert rmp._groups == {}
    rmp.add_joint_limits()
    assert len(rmp.task_maps.joints) == ARM_DOF


def test_failed_obstacle_registration_leaves_no_trace(arm):
    plant, scene_graph = arm
    rmp = RmpFlowBuilder(plant)
    rmp.add_obstacle("obstacle_box", Sphere(0.1))
    with pytest.raises(ValueError, match=r"an obstacle named 'obstacle_box' exists already"):
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    assert [o.name for o in rmp.task_maps.obstacles] == ["obstacle_box"]


def test_prefix_is_a_prefix(arm):
    plant, scene_graph = arm
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match=r"no anchored proximity geometry name starts with '_b'.*"):
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix="_b")
    assert rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle_b") == ["obstacle_box"]
    with pytest.raises(ValueError, match=r"not anchored: \['arm_c0'"):
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix="arm_c")


def test_add_leaf_names_the_space_and_dimension(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    with pytest.raises(ValueError, match=r"unknown space 'joints'; valid: \['origin', 'axis'"):
        rmp.add_leaf("mine", "joints", np.arange(2), JointLimitRmp(-1.0, 1.0))
    with pytest.raises(ValueError, match=r"PostureRmp is 3-D but the 'configuration' space is 7-D"):
        rmp.add_leaf("mine", "configuration", np.array([0]), PostureRmp(np.zeros(3)))
    with pytest.raises(ValueError, match=r"indices must be a non-empty 1-D array"):
        rmp.add_leaf("mine", "joint", np.array([[0]]), JointLimitRmp(-1.0, 1.0))
    rmp.add_leaf("mine", "joint", np.array([0, 9]), JointLimitRmp(-1.0, 1.0))
    with pytest.raises(ValueError, match=r"'joint' instance 9 but the tree has 0"):
        rmp.build()


def test_collision_leaf_instances_are_checked_at_build(arm):
    plant, scene_graph = arm
    rmp = RmpFlowBuilder(plant)
    points = arm_control_points()
    rmp.add_control_points(points, leaf=CollisionRmp(influence_radius=np.full(4, 0.05)))
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    with pytest.raises(ValueError, match=rf"4 instances but the tree has {len(points)} control"):
        rmp.build()


def test_build_only_once(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    rmp.add_position_target("hand", "arm_tool")
    rmp.build()
    with pytest.raises(RuntimeError, match=r"build\(\) was called already.*new RmpFlowBuilder"):
        rmp.build()
    with pytest.raises(RuntimeError, match=r"add_damping: build\(\) was called already"):
        rmp.add_damping()


# ---- goal inputs -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def controller(arm):
    plant, _ = arm
    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("tool", "arm_tool")
    rmp.add_position_target("elbow", "arm_link3")
    rmp.add_joint_limits()
    rmp.add_posture(np.zeros(ARM_DOF))
    return rmp.build()


def _evaluate(controller, X_WT=None, p=None):
    context = controller.CreateDefaultContext()
    if X_WT is not None:
        controller.GetInputPort("X_WT_tool").FixValue(context, X_WT)
    if p is not None:
        controller.GetInputPort("p_WT_elbow").FixValue(context, p)
    controller.GetInputPort("state").FixValue(context, np.zeros(2 * ARM_DOF))
    return controller.GetOutputPort("desired_acceleration").Eval(context)


def _rotation_with(entry, value):
    R = np.eye(3)
    R[entry] = value
    return RotationMatrix(R)


@pytest.mark.parametrize(
    ("X_WT", "p", "message"),
    [
        (
            RigidTransform(_rotation_with((1, 0), np.nan), [0.2, 0.1, 0.5]),
            [0.1, 0.0, 0.4],
            r"X_WT_tool: rotation entry \(1, 0\) is NaN \(goal input port 'X_WT_tool' of attr",
        ),
        (
            RigidTransform([0.2, -np.inf, 0.5]),
            [0.1, 0.0, 0.4],
            r"X_WT_tool: translation entry \[1\] is -inf",
        ),
        (RigidTransform(), [0.1, 0.0, np.inf], r"p_WT_elbow\[2\] is inf \(goal input port"),
    ],
)
def test_non_finite_goals_name_the_port_and_the_entry(controller, X_WT, p, message):
    with pytest.raises(RuntimeError, match=message):
        _evaluate(controller, X_WT, np.asarray(p))


def test_unconnected_goal_names_the_port_and_what_to_do(controller):
    with pytest.raises(RuntimeError, match=r"goal input port 'p_WT_elbow' is neither connected"):
        _evaluate(controller, X_WT=RigidTransform())
    with pytest.raises(RuntimeError, match=r"'X_WT_tool' is neither connected.*RigidTransform"):
        _evaluate(controller, p=np.zeros(3))


def test_scene_graph_obstacles_come_in_name_order():
    # SceneGraph hands out its geometry ids as an unordered set whose order follows the
    # process's id counter; the obstacles' order is the obstacle_poses order, so it must
    # not: registered z, a, m (each a fresh plant, after other geometry was registered),
    # they come back a, m, z every time.
    for _ in range(3):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        for i, name in enumerate(["obstacle_z", "obstacle_a", "obstacle_m"]):
            X = RigidTransform([0.5 * i, 0.0, 0.0])
            plant.RegisterCollisionGeometry(
                plant.world_body(), X, Box(0.1, 0.1, 0.1), name, CoulombFriction()
            )
        plant.Finalize()
        rmp = RmpFlowBuilder(plant)
        names = rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
        assert names == ["obstacle_a", "obstacle_m", "obstacle_z"]
        assert [o.name for o in rmp.task_maps.obstacles] == names


def test_add_self_collision_after_build_is_refused_and_registers_nothing(arm):
    plant, scene_graph = arm
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(arm_control_points())
    rmp.add_damping()
    rmp.build()
    with pytest.raises(RuntimeError, match=r"add_self_collision: build\(\) was called already"):
        rmp.add_self_collision(scene_graph)
    assert rmp.task_maps.obstacles == [] and rmp.task_maps.point_pairs == []
