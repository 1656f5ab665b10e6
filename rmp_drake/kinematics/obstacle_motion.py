"""Moving obstacles as a Drake source: their poses and spatial velocities as functions of
time, for a controller's ``obstacle_poses``/``obstacle_velocities`` inputs and, through a
SceneGraph source of its own, for the geometry that checks and shows them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem

from rmp_drake.kinematics.registrations import Obstacle

#: Render label of the moving geometry (a body index of no plant this size; the robot's
#: labels are its bodies' indices).
RENDER_LABEL = 32000
#: A motion: time (s) → the obstacle frame's pose ``X_WO`` and spatial velocity ``V_WO``
#: (angular velocity and the velocity of its origin, in world).
Motion = Callable[[float], tuple[RigidTransform, SpatialVelocity]]


class ObstacleMotion(LeafSystem):
    """Poses and spatial velocities of a list of obstacles, some moving with time.

    .. pydrake_system::

        name: ObstacleMotion
        output_ports:
        - obstacle_poses
        - obstacle_velocities
        - geometry_pose (when registered with a SceneGraph and something moves)

    ``obstacle_poses`` (``list[RigidTransform]``) and ``obstacle_velocities``
    (``list[SpatialVelocity]``) follow the order of ``obstacles``: the moving ones from
    their motion at the context's time, the others at their ``X_WO`` with zero velocity —
    what a controller built by :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder` reads
    (pass its ``task_maps.obstacles``). With ``scene_graph``, each moving obstacle's shape
    is registered (proximity, illustration and perception roles, the last with render
    label :data:`RENDER_LABEL`) on a frame of this system's own
    geometry source, posed by ``geometry_pose``: connect it to
    ``scene_graph.get_source_pose_port(system.source_id())``.

    Args:
        obstacles: The obstacles, in the order of the outputs.
        motions: ``{obstacle name: motion}`` for the moving ones.
        scene_graph: Register the moving obstacles' geometry with it (optional).
        geometry_names: ``{obstacle name: geometry name}`` (default: the obstacle's name).
        rgba: Illustration colour of the moving geometry.

    Raises:
        ValueError: naming a motion whose obstacle is not in ``obstacles`` (listing them),
            or a motion that gives a non-finite pose or velocity at ``t = 0``; an output
            evaluated at a time where a motion is not finite raises ``RuntimeError``.
    """

    def __init__(
        self,
        obstacles: list[Obstacle],
        motions: dict[str, Motion],
        scene_graph: SceneGraph | None = None,
        geometry_names: dict[str, str] | None = None,
        rgba: tuple[float, float, float, float] = (0.2, 0.45, 0.95, 0.9),
    ) -> None:
        super().__init__()
        names = [o.name for o in obstacles]
        for name in motions:
            if name not in names:
                raise ValueError(f"motion for {name!r}: no such obstacle; obstacles: {names}")
        self.obstacles = list(obstacles)
        self._moving = [(k, motions[o.name]) for k, o in enumerate(obstacles) if o.name in motions]
        for k, motion in self._moving:
            X, V = motion(0.0)
            values = np.concatenate([X.GetAsMatrix34().ravel(), V.get_coeffs()])
            if not np.all(np.isfinite(values)):
                raise ValueError(f"motion of {names[k]!r} is not finite at t = 0")
        self._static_poses = [o.X_WO for o in obstacles]
        time = {self.time_ticket()}
        self.DeclareAbstractOutputPort(
            "obstacle_poses",
            lambda: AbstractValue.Make(list(self._static_poses)),
            self._calc_poses,
            prerequisites_of_calc=time,
        )
        self.DeclareAbstractOutputPort(
            "obstacle_velocities",
            lambda: AbstractValue.Make([SpatialVelocity.Zero() for _ in obstacles]),
            self._calc_velocities,
            prerequisites_of_calc=time,
        )
        self._source_id = None
        self._frames = []
        if scene_graph is not None and self._moving:
            geometry_names = geometry_names or {}
            self._source_id = scene_graph.RegisterSource("obstacle_motion")
            for k, _ in self._moving:
                obstacle = obstacles[k]
                frame = scene_graph.RegisterFrame(
                    self._source_id, GeometryFrame(f"obstacle_motion::{obstacle.name}")
                )
                geometry = GeometryInstance(
                    RigidTransform(),
                    obstacle.shape,
                    geometry_names.get(obstacle.name, obstacle.name),
                )
                geometry.set_proximity_properties(ProximityProperties())
                illustration: IllustrationProperties = MakePhongIllustrationProperties(
                    np.asarray(rgba)
                )
                geometry.set_illustration_properties(illustration)
                # Rendered too, so that depth cameras see it (docs/perception.md).
                perception = PerceptionProperties()
                perception.AddProperty("label", "id", RenderLabel(RENDER_LABEL))
                perception.AddProperty("phong", "diffuse", Rgba(*rgba))
                geometry.set_perception_properties(perception)
                scene_graph.RegisterGeometry(self._source_id, frame, geometry)
                self._frames.append((k, frame))
            self.DeclareAbstractOutputPort(
                "geometry_pose",
                lambda: AbstractValue.Make(FramePoseVector()),
                self._calc_geometry_pose,
                prerequisites_of_calc=time,
            )

    def source_id(self):
        """The SceneGraph source id of the moving geometry (``None`` without one)."""
        return self._source_id

    def state_at(self, t: float) -> tuple[list[RigidTransform], list[SpatialVelocity]]:
        """Every obstacle's pose and spatial velocity at time ``t``."""
        poses = list(self._static_poses)
        velocities = [SpatialVelocity.Zero() for _ in poses]
        for k, motion in self._moving:
            X, V = motion(t)
            # One sum per obstacle proves it finite (a NaN or inf makes it non-finite).
            if not np.isfinite(X.GetAsMatrix34().sum() + V.get_coeffs().sum()):
                raise RuntimeError(
                    f"ObstacleMotion: the motion of {self.obstacles[k].name!r} is not finite "
                    f"at t = {t}"
                )
            poses[k], velocities[k] = X, V
        return poses, velocities

    def _calc_poses(self, context, output) -> None:
        output.set_value(self.state_at(context.get_time())[0])

    def _calc_velocities(self, context, output) -> None:
        output.set_value(self.state_at(context.get_time())[1])

    def _calc_geometry_pose(self, context, output) -> None:
        poses = self.state_at(context.get_time())[0]
        frames = FramePoseVector()
        for k, frame in self._frames:
            frames.set_value(frame, poses[k])
        output.set_value(frames)


def add_obstacle_motion(
    builder,
    obstacles: list[Obstacle],
    motions: dict[str, Motion],
    scene_graph: SceneGraph | None = None,
    geometry_names: dict[str, str] | None = None,
    controller=None,
) -> ObstacleMotion:
    """Adds an :class:`ObstacleMotion` to ``builder``, wired to the SceneGraph and controller.

    Args:
        builder: The DiagramBuilder.
        obstacles: The obstacles in the controller's order (``task_maps.obstacles``).
        motions: ``{obstacle name: motion}``.
        scene_graph: Register and pose the moving geometry in it (it must be in ``builder``).
        geometry_names: ``{obstacle name: geometry name}``.
        controller: A controller with ``obstacle_poses`` and ``obstacle_velocities``
            inputs to connect.

    Returns:
        The system.
    """
    system = builder.AddNamedSystem(
        "obstacle_motion", ObstacleMotion(obstacles, motions, scene_graph, geometry_names)
    )
    if scene_graph is not None and system.source_id() is not None:
        builder.Connect(
            system.GetOutputPort("geometry_pose"),
            scene_graph.get_source_pose_port(system.source_id()),
        )
    if controller is not None:
        for port in ("obstacle_poses", "obstacle_velocities"):
            builder.Connect(system.GetOutputPort(port), controller.GetInputPort(port))
    return system


__all__ = ["Motion", "ObstacleMotion", "add_obstacle_motion"]
