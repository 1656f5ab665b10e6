"""What a :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps` has registered.

:class:`Registrations` holds the plant, the root and the registered frames, control
points, obstacles, control-point pairs and joints: what
:func:`~rmp_drake.kinematics.plan.make_plan` turns into an evaluation plan.
:class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps` checks each registration and
appends it here; the lists only grow, so their lengths identify the registrations
(:meth:`Registrations.key`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, RigidBody

from rmp_drake.kinematics.control_point import ControlPoint


@dataclass
class Obstacle:
    """An obstacle shape with a default pose (the pose may come from an input instead).

    Attributes:
        name: Unique name.
        shape: A ``pydrake.geometry`` shape (Sphere, Capsule, Cylinder, Box, HalfSpace).
        X_WO: Default pose in world.
    """

    name: str
    shape: object
    X_WO: RigidTransform = field(default_factory=RigidTransform)


@dataclass
class Registrations:
    """The registered task spaces of one RMP-tree over a MultibodyPlant.

    Attributes:
        plant: The finalized plant.
        root: Root velocity indices (increasing), or ``None``: every velocity.
        origin_frames: Frames whose origin is a space.
        axis_frames: ``(frame, axis index)`` of each frame-axis space.
        control_points: The control points.
        obstacles: The obstacles, in the order of the obstacle-pose input.
        distance_functions: The obstacles' analytic distances
            (:mod:`rmp_drake.geometry.shapes`), in registration order.
        joints: ``(name, velocity index)`` of each joint-coordinate space.
        point_pairs: ``(a, b)`` control-point indices of each pair-distance space.
    """

    plant: MultibodyPlant
    root: np.ndarray | None = None
    origin_frames: list[Frame] = field(default_factory=list)
    axis_frames: list[tuple[Frame, int]] = field(default_factory=list)
    control_points: list[ControlPoint] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    distance_functions: list = field(default_factory=list)
    joints: list[tuple[str, int]] = field(default_factory=list)
    point_pairs: list[tuple[int, int]] = field(default_factory=list)

    @property
    def nv(self) -> int:
        """The plant's number of velocities."""
        return self.plant.num_velocities()

    @property
    def nr(self) -> int:
        """The root dimension."""
        return self.nv if self.root is None else int(self.root.size)

    def key(self) -> tuple:
        """What identifies the registrations: a plan made for them is current while this
        key is unchanged (the lists only grow, so their lengths identify them)."""
        return (
            len(self.origin_frames),
            len(self.axis_frames),
            len(self.control_points),
            len(self.obstacles),
            len(self.joints),
            len(self.point_pairs),
        )

    def control_point_body(self, point: ControlPoint) -> RigidBody:
        """The plant body ``point`` is fixed to."""
        if point.model_instance is None:
            return self.plant.GetBodyByName(point.body)
        instance = self.plant.GetModelInstanceByName(point.model_instance)
        return self.plant.GetBodyByName(point.body, instance)
