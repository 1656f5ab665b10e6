"""RmpLeafSystem's goal cache and the combiner: outputs follow their inputs exactly."""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import ARM_DOF, arm_control_points, make_arm_plant
from pydrake.math import RigidTransform, RollPitchYaw

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder


@pytest.fixture(scope="module")
def controller():
    _, plant, scene_graph = make_arm_plant()
    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("tool", "arm_tool")
    rmp.add_position_target("elbow", "arm_link3")
    rmp.add_control_points(arm_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_joint_limits()
    rmp.add_posture(0.1 * np.ones(ARM_DOF))
    rmp.add_damping()
    return rmp.build()


def _qdd(controller, context, X_WT, p_elbow, state):
    controller.GetInputPort("X_WT_tool").FixValue(context, X_WT)
    controller.GetInputPort("p_WT_elbow").FixValue(context, p_elbow)
    controller.GetInputPort("state").FixValue(context, state)
    return controller.GetOutputPort("desired_acceleration").Eval(context).copy()


def test_goal_changes_reach_the_output(controller):
    """The goals are cached per goal input: a new goal (pose or position) gives exactly
    the acceleration a fresh context computes with it; an unchanged goal, the same."""
    rng = np.random.default_rng(4)
    state = np.concatenate([0.3 * rng.normal(size=ARM_DOF), rng.normal(size=ARM_DOF)])
    X_a = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.2, 0.1, 0.5])
    X_b = RigidTransform(RollPitchYaw(-0.4, 0.0, 1.0), [0.1, -0.2, 0.4])
    p_a, p_b = np.array([0.1, 0.0, 0.4]), np.array([0.0, 0.2, 0.3])
    context = controller.CreateDefaultContext()
    first = _qdd(controller, context, X_a, p_a, state)
    for X_WT, p in ((X_b, p_a), (X_b, p_b), (X_a, p_a)):
        reused = _qdd(controller, context, X_WT, p, state)
        fresh = _qdd(controller, controller.CreateDefaultContext(), X_WT, p, state)
        assert np.array_equal(reused, fresh)
    assert np.array_equal(reused, first)
    assert not np.array_equal(_qdd(controller, context, X_b, p_b, state), first)


@pytest.mark.parametrize("port", ["X_WT_tool", "p_WT_elbow"])
def test_non_finite_goal_raises_naming_its_port(controller, port):
    context = controller.CreateDefaultContext()
    X_WT, p = RigidTransform([0.2, 0.1, 0.5]), np.array([0.1, 0.0, 0.4])
    if port == "p_WT_elbow":
        p = np.array([0.1, np.nan, 0.4])
    else:
        X_WT = RigidTransform(np.array([0.2, np.inf, 0.5]))
    with pytest.raises(RuntimeError, match=f"input port '{port}'"):
        _qdd(controller, context, X_WT, p, np.zeros(2 * ARM_DOF))
