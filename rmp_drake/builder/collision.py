"""The collision-avoidance part of :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`.

:class:`CollisionDeclarations` is a part the builder holds: it registers obstacles (given,
or found in a SceneGraph) and the self-collision pairs on the builder's task maps, and
keeps what the collision kind needs at build time (the collision RMP, the
(control point, obstacle) distances the self-collision rule leaves out). The builder's
public methods check the builder's own state and delegate here. The collision kind
itself (every watched (control point, obstacle) distance under one leaf) is formed at
build time (:func:`~rmp_drake.builder.assembly.resolve_groups`).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform

from rmp_drake.builder.defaults import default_collision
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.geometry.limits import length_problem
from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids
from rmp_drake.kinematics.self_collision import (
    SelfCollisionPairs,
    fixed_parts,
    select_self_collision_pairs,
)
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.leaf_system import LeafGroup


def _check_pose(name: str, X_WO: RigidTransform) -> None:
    """A finite obstacle pose whose position is within ``MAX_LENGTH`` of the origin."""
    p, R = X_WO.translation(), X_WO.rotation().matrix()
    for i, v in enumerate(p):
        problem = length_problem(v)
        if problem is not None:
            raise ValueError(f"obstacle {name!r}: X_WO's translation[{i}] {problem}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"obstacle {name!r}: X_WO's rotation is not finite: {R.tolist()}")


def _check_shape_sizes(name: str, shape: object) -> None:
    """The sizes of a Sphere, Capsule, Cylinder or Box are lengths
    (:func:`~rmp_drake.geometry.limits.length_problem`)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere

    sizes: dict[str, float] = {}
    if isinstance(shape, Sphere):
        sizes = {"radius": shape.radius()}
    elif isinstance(shape, Capsule | Cylinder):
        sizes = {"radius": shape.radius(), "length": shape.length()}
    elif isinstance(shape, Box):
        sizes = {"width": shape.width(), "depth": shape.depth(), "height": shape.height()}
    for what, value in sizes.items():
        problem = length_problem(value)
        if problem is not None:
            raise ValueError(f"obstacle {name!r}: the {type(shape).__name__}'s {what} {problem}")


class CollisionDeclarations:
    """The collision declarations of one builder (see the module docstring). Every method
    validates everything it is given before it registers anything.

    Args:
        task_maps: The builder's task maps (the obstacles and pairs are registered there).
    """

    def __init__(self, task_maps: PlantTaskMaps) -> None:
        self.task_maps = task_maps
        self.plant = task_maps.plant
        #: The collision RMP of the obstacle and perceived distances (``None``:
        #: :func:`~rmp_drake.builder.defaults.default_collision`).
        self.leaf: LeafRmp | None = None
        #: The self-collision selection (``None`` until :meth:`add_self_collision`).
        self.self_collision: SelfCollisionPairs | None = None
        #: ``(control point, obstacle)`` distances left out of the collision kind.
        self.excluded_distances: set[tuple[int, int]] = set()

    def add_obstacle(self, name: str, shape: object, X_WO: RigidTransform | None) -> int:
        """Registers an obstacle; returns its index in ``obstacle_poses`` (see
        :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.add_obstacle`).

        Checks, naming the obstacle: a non-empty str name, a supported shape whose sizes
        are lengths (:func:`~rmp_drake.geometry.limits.length_problem`), and a finite
        pose within :data:`~rmp_drake.geometry.limits.MAX_LENGTH` of the origin."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"add_obstacle: name must be a non-empty str; got {name!r}")
        if X_WO is not None and not isinstance(X_WO, RigidTransform):
            raise ValueError(f"obstacle {name!r}: X_WO must be a RigidTransform; got {X_WO!r}")
        X_WO = X_WO or RigidTransform()
        _check_pose(name, X_WO)
        _check_shape_sizes(name, shape)
        return self.task_maps.add_obstacle(Obstacle(name, shape, X_WO))

    def scene_graph_obstacles(
        self, scene_graph: SceneGraph, prefix: str, anchored_only: bool
    ) -> list[tuple[str, object, RigidTransform]]:
        """``(name, shape, X_WO)`` of the proximity geometries
        :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.add_obstacles_from_scene_graph`
        adds, in name order, each checked (a free name, a supported shape)."""
        inspector = scene_graph.model_inspector()
        plant = self.plant
        context = plant.CreateDefaultContext()
        welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
        found, seen, moving = [], [], []
        # By name: the obstacles' order is their obstacle_poses order.
        for gid in proximity_geometry_ids(inspector):
            name = inspector.GetName(gid)
            seen.append(name)
            if not name.startswith(prefix):
                continue
            frame_id = inspector.GetFrameId(gid)
            if frame_id == inspector.world_frame_id():
                X_WF = RigidTransform()
            else:
                body = plant.GetBodyFromFrameId(frame_id)
                if body is None or (anchored_only and int(body.index()) not in welded):
                    moving.append(name)
                    continue
                X_WF = body.EvalPoseInWorld(context)
            found.append((name, inspector.GetShape(gid), X_WF @ inspector.GetPoseInFrame(gid)))
        if not found:
            detail = f" (not anchored: {sorted(moving)})" if moving else ""
            raise ValueError(
                f"no {'anchored ' if anchored_only else ''}proximity geometry name starts "
                f"with {prefix!r}{detail}; proximity geometries: {sorted(seen)}"
            )
        taken = {o.name for o in self.task_maps.obstacles}
        for name, shape, _ in found:
            if name in taken:
                raise ValueError(f"an obstacle named {name!r} exists already")
            try:
                from_drake_shape(shape)
            except (TypeError, ValueError) as error:
                raise ValueError(f"obstacle {name!r}: {error}") from None
        return found

    def add_self_collision(
        self,
        scene_graph: SceneGraph | None,
        q0: np.ndarray | None,
        selection: SelfCollisionPairs | None,
        leaf: LeafRmp | None,
        **rule,
    ) -> tuple[SelfCollisionPairs, LeafGroup | None]:
        """Selects the pairs (``rule``: the keyword arguments of
        :func:`~rmp_drake.kinematics.self_collision.select_self_collision_pairs`) unless
        ``selection`` is given, and registers the fixed parts and the pairs (see
        :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.add_self_collision`).

        Returns:
            The selection and the ``self_collision`` leaf group on its pairs (``None``
            when no pair is watched), for the builder to add.
        """
        if self.self_collision is not None:
            raise ValueError("add_self_collision was called already")
        tm = self.task_maps
        if selection is None:
            parts = fixed_parts(self.plant, scene_graph) if scene_graph is not None else []
            selection = select_self_collision_pairs(tm, parts, q0, **rule)
        elif selection.num_points != len(tm.control_points):
            raise ValueError(
                f"add_self_collision: the selection is for {selection.num_points} control "
                f"points; {len(tm.control_points)} are registered"
            )
        first = len(tm.obstacles)
        for part in selection.parts:
            tm.add_obstacle(part.obstacle)
        watched = set(selection.point_parts)
        self.excluded_distances |= {
            (c, first + p)
            for c in range(len(tm.control_points))
            for p in range(len(selection.parts))
            if (c, p) not in watched
        }
        self.self_collision = selection
        if not selection.pairs:
            return selection, None
        start = tm.add_point_pairs(selection.pairs)
        if leaf is None:
            radii = np.array([p.radius for p in tm.control_points])
            a, b = np.array(selection.pairs).T
            leaf = default_collision(np.maximum(radii[a], radii[b]), 1)
        indices = np.arange(start, start + len(selection.pairs))
        return selection, LeafGroup("self_collision", "pair_distance", indices, leaf)
