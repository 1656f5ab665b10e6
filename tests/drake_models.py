"""Small robot models built from primitives, for the Drake-layer tests."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.kinematics.control_point import ControlPoint

ARM_DOF = 7
LINK_LENGTH = 0.12
OBSTACLES = {
    "obstacle_sphere": (Sphere(0.05), [0.35, 0.1, 0.3]),
    "obstacle_cylinder": (Cylinder(0.04, 0.5), [0.3, -0.25, 0.25]),
    "obstacle_box": (Box(0.1, 0.2, 0.1), [-0.3, 0.0, 0.4]),
}


def add_arm(
    plant: MultibodyPlant,
    prefix: str = "arm",
    dof: int = ARM_DOF,
    X_WBase: RigidTransform | None = None,
) -> list[str]:
    """Adds a ``dof``-joint arm with alternating joint axes (z, y, x, ...) from primitives.

    Each link has a non-trivial spatial inertia (COM offset, cylinder inertia) so the
    Appendix C test exercises every term. The last link carries a frame ``<prefix>_tool``.
    The first joint is 0.1 m above ``X_WBase`` (default: the world origin).

    Returns:
        The joint names.
    """
    rng = np.random.default_rng(7)
    parent = plant.world_body()
    X_PJ = (X_WBase or RigidTransform()) @ RigidTransform([0.0, 0.0, 0.1])
    axes = [[0, 0, 1], [0, 1, 0], [1, 0, 0]]
    names = []
    for i in range(dof):
        mass = 1.0 + 0.2 * i
        p_com = np.array([0.01 * rng.normal(), 0.01 * rng.normal(), LINK_LENGTH / 2])
        inertia = UnitInertia.SolidCylinder(0.03, LINK_LENGTH, [0, 0, 1]) * mass
        body = plant.AddRigidBody(
            f"{prefix}_link{i}", SpatialInertia.MakeFromCentralInertia(mass, p_com, inertia)
        )
        frame_on_parent = plant.AddFrame(
            FixedOffsetFrame(f"{prefix}_joint{i}_parent", parent.body_frame(), X_PJ)
        )
        joint = plant.AddJoint(
            RevoluteJoint(
                f"{prefix}_joint{i}", frame_on_parent, body.body_frame(), axes[i % 3], -2.5, 2.5
            )
        )
        joint.set_velocity_limits([-3.0], [3.0])
        names.append(joint.name())
        if plant.geometry_source_is_registered():
            X_BG = RigidTransform([0, 0, LINK_LENGTH / 2])
            shape = Cylinder(0.03, LINK_LENGTH)
            plant.RegisterCollisionGeometry(body, X_BG, shape, f"{prefix}_c{i}", CoulombFriction())
            plant.RegisterVisualGeometry(body, X_BG, shape, f"{prefix}_v{i}", [0.8, 0.5, 0.2, 1.0])
        parent = body
        X_PJ = RigidTransform([0.0, 0.0, LINK_LENGTH])
    plant.AddFrame(
        FixedOffsetFrame(f"{prefix}_tool", parent.body_frame(), RigidTransform([0, 0, LINK_LENGTH]))
    )
    return names


def arm_control_points(prefix: str = "arm", dof: int = ARM_DOF, radius: float = 0.04):
    """Two control points per link (base and middle) plus one at the tool."""
    points = [
        ControlPoint(f"{prefix}_link{i}", (0.0, 0.0, z), radius)
        for i in range(dof)
        for z in (0.0, LINK_LENGTH / 2)
    ]
    points.append(ControlPoint(f"{prefix}_link{dof - 1}", (0.0, 0.0, LINK_LENGTH), radius))
    return points


def make_arm_plant(time_step: float = 0.0, obstacles: bool = True):
    """Returns ``(builder, plant, scene_graph)``: one arm, obstacles anchored to the world."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    add_arm(plant)
    if obstacles:
        for name, (shape, p) in OBSTACLES.items():
            X = RigidTransform(p)
            plant.RegisterCollisionGeometry(plant.world_body(), X, shape, name, CoulombFriction())
            plant.RegisterVisualGeometry(plant.world_body(), X, shape, name, [0.2, 0.2, 0.8, 1])
    plant.Finalize()
    return builder, plant, scene_graph


#: Where :func:`make_two_arm_plant` mounts its arms (y of each base, m).
TWO_ARM_BASES = {"left": 0.15, "right": -0.15}
#: The fixed torso of :func:`make_two_arm_plant`: a box between the arms' bases.
TORSO_SIZE = (0.1, 0.12, 0.3)


def make_two_arm_plant(torso: bool = True):
    """Returns ``(builder, plant, scene_graph)``: two 7-joint test arms 0.3 m apart.

    The arms (``left_*``, ``right_*``) stand on the world at ``y = ±0.15``; with
    ``torso``, a box body ``torso`` welded to the world 0.25 m behind them (a fixed part
    of the robot with collision geometry), and a sphere obstacle on the world body.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    for name, y in TWO_ARM_BASES.items():
        add_arm(plant, name, X_WBase=RigidTransform([0.0, y, 0.0]))
    if torso:
        body = plant.AddRigidBody(
            "torso",
            SpatialInertia.MakeFromCentralInertia(
                5.0, [0, 0, 0], UnitInertia.SolidBox(*TORSO_SIZE)
            ),
        )
        plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform([-0.25, 0.0, 0.3]))
        plant.RegisterCollisionGeometry(
            body, RigidTransform(), Box(*TORSO_SIZE), "torso_c", CoulombFriction()
        )
        plant.RegisterVisualGeometry(
            body, RigidTransform(), Box(*TORSO_SIZE), "torso_v", [0.5, 0.5, 0.5, 1]
        )
        X = RigidTransform([0.4, 0.0, 0.5])
        plant.RegisterCollisionGeometry(
            plant.world_body(), X, Sphere(0.05), "obstacle_ball", CoulombFriction()
        )
    plant.Finalize()
    return builder, plant, scene_graph


def two_arm_control_points(radius: float = 0.04):
    """Both arms' control points (:func:`arm_control_points`), left then right."""
    return arm_control_points("left", radius=radius) + arm_control_points("right", radius=radius)
