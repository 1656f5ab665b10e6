"""The README's builder snippet, completed with a robot it was never tuned for, reaches.

The calls are the snippet's ("Using it in your own diagram"), every leaf at its builder
default: a pose target, control points, obstacles from SceneGraph, joint and velocity
limits, posture, damping, the computed-torque drive on a plant discretized at the 4 ms
control period. The robot is the 7-DOF test arm of ``drake_models`` (links 12 cm, 4 cm
control points), the target lies behind a sphere obstacle as seen from the start.
"""

from __future__ import annotations

import numpy as np
from drake_models import OBSTACLES, arm_control_points, make_arm_plant
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.systems.drive import add_computed_torque_drive

Q0 = np.array([0.0, 0.6, 0.0, 0.8, 0.0, 0.6, 0.0])
#: The control period (s): the plant's discrete step, so q̈ is sampled every 4 ms.
PERIOD = 0.004


def _segment_sphere_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Distance from ``c`` to the segment ``ab``."""
    t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(a + t * (b - a) - c))


def test_readme_snippet_reaches_past_an_obstacle_with_defaults():
    builder, plant, scene_graph = make_arm_plant(time_step=PERIOD)
    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("hand", frame="arm_tool")
    rmp.add_control_points(arm_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_self_collision(scene_graph)
    rmp.add_joint_limits()
    rmp.add_velocity_limits()
    rmp.add_posture(Q0)
    rmp.add_damping()
    controller = rmp.build(builder)
    add_computed_torque_drive(builder, plant, controller)
    diagram = builder.Build()

    # The target: 12 cm behind the sphere on the line from the start, so the straight
    # path passes through the obstacle; its orientation is one the arm can take there.
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, Q0)
    tool = plant.GetFrameByName("arm_tool")
    p_start = tool.CalcPoseInWorld(plant_context).translation()
    sphere, p_sphere = OBSTACLES["obstacle_sphere"]
    p_sphere = np.asarray(p_sphere, float)
    u = (p_sphere - p_start) / np.linalg.norm(p_sphere - p_start)
    p_target = p_sphere + 0.12 * u
    assert _segment_sphere_distance(p_start, p_target, p_sphere) < sphere.radius()
    R_WT = RotationMatrix(
        np.array([[-0.63, 0.76, 0.14], [0.52, 0.55, -0.66], [-0.57, -0.34, -0.74]])
    )  # (re-orthonormalized by RotationMatrix's projection below)
    X_WT = RigidTransform(RotationMatrix.ProjectToRotationMatrix(R_WT.matrix()), p_target)

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), Q0)
    controller.GetInputPort("X_WT_hand").FixValue(controller.GetMyContextFromRoot(context), X_WT)
    query_port = scene_graph.get_query_output_port()
    sg_context = scene_graph.GetMyContextFromRoot(context)
    inspector = scene_graph.model_inspector()
    clearance = np.inf
    for k in range(1, int(4.0 / PERIOD) + 1):
        simulator.AdvanceTo(k * PERIOD)
        query = query_port.Eval(sg_context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.05):
            names = inspector.GetName(pair.id_A), inspector.GetName(pair.id_B)
            if sum(n.startswith("obstacle") for n in names) == 1:
                clearance = min(clearance, pair.distance)

    X_WF = tool.CalcPoseInWorld(plant.GetMyContextFromRoot(context))
    position_error = np.linalg.norm(X_WF.translation() - p_target)
    angle_error = (X_WT.rotation().inverse() @ X_WF.rotation()).ToAngleAxis().angle()
    # Reached (the report's tolerances: 1 cm, 5°), without touching any obstacle.
    assert position_error < 0.01, position_error
    assert angle_error < np.radians(5.0), np.degrees(angle_error)
    assert clearance > 0.0, clearance
    # Settled at the target (the null space may still drift slowly toward the posture).
    V_WF = tool.CalcSpatialVelocityInWorld(plant.GetMyContextFromRoot(context))
    assert np.linalg.norm(V_WF.translational()) < 5e-3
