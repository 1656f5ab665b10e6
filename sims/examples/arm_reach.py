"""RMPflow on an arm it has never seen: the README's usage snippet as a complete script.

A 7-DOF arm is built from primitives (cylinder links, alternating joint axes, a ``tool``
frame at the tip), a sphere obstacle is placed between its start and its target, and the
controller is :class:`~rmp_drake.RmpFlowBuilder` with its defaults: a pose target on the
tool, collision control points along the links, joint limits, posture and damping. The
plant is driven by computed torque (Drake's ``InverseDynamics``) and simulated with
gravity; the script prints the tool's position and orientation errors and the smallest
clearance between the control points and the obstacle.

    PYTHONPATH=. python sims/examples/arm_reach.py [--duration 5] [--meshcat]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from pydrake.all import (
    AddMultibodyPlantSceneGraph,
    CoulombFriction,
    Cylinder,
    DiagramBuilder,
    FixedOffsetFrame,
    RevoluteJoint,
    RigidTransform,
    Simulator,
    SpatialInertia,
    Sphere,
    UnitInertia,
)

from rmp_drake import ControlPoint, RmpFlowBuilder, add_computed_torque_drive

DOF = 7
LINK_LENGTH = 0.15
LINK_RADIUS = 0.03
#: The start and the configuration whose tool pose is the target (reachable by design).
Q_START = np.array([0.0, 0.4, 0.0, 0.9, 0.0, 0.6, 0.0])
Q_TARGET = np.array([1.4, 0.5, 0.3, 0.8, -0.2, 0.5, 0.4])
#: The obstacle: a sphere on the tool's way from the start to the target.
OBSTACLE_CENTER = np.array([0.47, 0.10, 0.95])
OBSTACLE_RADIUS = 0.06


def add_arm(plant) -> list[ControlPoint]:
    """Adds a 7-DOF arm of cylinder links (joint axes z, y, x, z, y, x, z) to ``plant``.

    Each link has the inertia of a solid cylinder, a collision and a visual cylinder; the
    last carries the frame ``tool`` at its tip.

    Returns:
        The collision control points: two spheres per link and one at the tool.
    """
    axes = ([0, 0, 1], [0, 1, 0], [1, 0, 0])
    parent, X_PJ = plant.world_body(), RigidTransform([0.0, 0.0, 0.1])
    points = []
    for i in range(DOF):
        mass = 1.5 - 0.1 * i
        inertia = UnitInertia.SolidCylinder(LINK_RADIUS, LINK_LENGTH, [0, 0, 1])
        link = plant.AddRigidBody(
            f"link{i}",
            SpatialInertia.MakeFromCentralInertia(mass, [0, 0, LINK_LENGTH / 2], inertia * mass),
        )
        joint_frame = plant.AddFrame(
            FixedOffsetFrame(f"joint{i}_on_parent", parent.body_frame(), X_PJ)
        )
        joint = plant.AddJoint(
            RevoluteJoint(f"joint{i}", joint_frame, link.body_frame(), axes[i % 3], -2.6, 2.6)
        )
        joint.set_velocity_limits([-2.0], [2.0])
        X_BG = RigidTransform([0, 0, LINK_LENGTH / 2])
        shape = Cylinder(LINK_RADIUS, LINK_LENGTH)
        plant.RegisterCollisionGeometry(link, X_BG, shape, f"link{i}", CoulombFriction())
        plant.RegisterVisualGeometry(link, X_BG, shape, f"link{i}", [0.9, 0.6, 0.2, 1.0])
        points += [ControlPoint(f"link{i}", (0.0, 0.0, z), 0.04) for z in (0.0, LINK_LENGTH / 2)]
        parent, X_PJ = link, RigidTransform([0.0, 0.0, LINK_LENGTH])
    plant.AddFrame(
        FixedOffsetFrame("tool", parent.body_frame(), RigidTransform([0, 0, LINK_LENGTH]))
    )
    points.append(ControlPoint(f"link{DOF - 1}", (0.0, 0.0, LINK_LENGTH), 0.04))
    return points


def add_obstacle(plant) -> None:
    """A sphere fixed in the world, named ``obstacle_sphere`` (a SceneGraph proximity geometry)."""
    X_WO = RigidTransform(OBSTACLE_CENTER)
    sphere = Sphere(OBSTACLE_RADIUS)
    plant.RegisterCollisionGeometry(
        plant.world_body(), X_WO, sphere, "obstacle_sphere", CoulombFriction()
    )
    plant.RegisterVisualGeometry(
        plant.world_body(), X_WO, sphere, "obstacle_sphere", [0.2, 0.3, 0.8, 1]
    )


def target_pose(plant) -> RigidTransform:
    """The tool's pose at :data:`Q_TARGET` (reachable by construction)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q_TARGET)
    return plant.GetFrameByName("tool").CalcPoseInWorld(context)


@dataclass(frozen=True)
class Result:
    """What the run reached.

    Attributes:
        position_error: Tool position error at the end (m).
        angle_error: Tool orientation error at the end (rad).
        min_clearance: Smallest (surface to surface) distance between a control point
            and the obstacle over the run, sampled every 10 ms (m).
    """

    position_error: float
    angle_error: float
    min_clearance: float


def run(duration: float = 5.0, meshcat: bool = False) -> Result:
    """Builds the diagram (the README snippet, completed) and simulates ``duration`` s."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.004)  # 4 ms control
    points = add_arm(plant)
    add_obstacle(plant)
    plant.Finalize()

    rmp = RmpFlowBuilder(plant)
    goal_port = rmp.add_pose_target("hand", frame="tool")  # goal input X_WT_hand
    rmp.add_control_points(points)  # spheres on links
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_self_collision(scene_graph)  # robot against itself, pairs from the model
    rmp.add_joint_limits()
    rmp.add_velocity_limits()
    rmp.add_posture(Q_START)
    rmp.add_damping()
    controller = rmp.build(builder)  # state in, desired_acceleration out
    add_computed_torque_drive(builder, plant, controller)
    if meshcat:
        from pydrake.all import AddDefaultVisualization, StartMeshcat

        AddDefaultVisualization(builder, StartMeshcat())
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    X_WT = target_pose(plant)
    # Every goal input must be fixed (or connected) before the controller runs.
    controller.GetInputPort(goal_port).FixValue(controller.GetMyContextFromRoot(context), X_WT)
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, Q_START)

    tool = plant.GetFrameByName("tool")
    clearance = np.inf
    for t in np.arange(0.0, duration + 1e-9, 0.01):
        simulator.AdvanceTo(t)
        for point in points:
            body = plant.GetBodyByName(point.body)
            p_WC = body.EvalPoseInWorld(plant_context) @ np.asarray(point.p_BC)
            distance = np.linalg.norm(p_WC - OBSTACLE_CENTER) - OBSTACLE_RADIUS - point.radius
            clearance = min(clearance, float(distance))
    X_WTool = tool.CalcPoseInWorld(plant_context)
    error = X_WT.InvertAndCompose(X_WTool)
    return Result(
        position_error=float(np.linalg.norm(X_WTool.translation() - X_WT.translation())),
        angle_error=float(error.rotation().ToAngleAxis().angle()),
        min_clearance=clearance,
    )


def main(argv: list[str] | None = None) -> Result:
    """Runs the example and prints what it reached."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds")
    parser.add_argument("--meshcat", action="store_true", help="watch it on localhost")
    args = parser.parse_args(argv)
    result = run(args.duration, args.meshcat)
    print(
        f"after {args.duration:g} s: tool position error {1000 * result.position_error:.2f} mm, "
        f"orientation error {np.degrees(result.angle_error):.2f} deg; smallest clearance to "
        f"the obstacle {1000 * result.min_clearance:.1f} mm"
    )
    return result


if __name__ == "__main__":
    main()
