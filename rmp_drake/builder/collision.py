"""The collision-avoidance declarations of
:class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`: control points, obstacles (given, or
from a SceneGraph), self-collision pairs and
perceived obstacles.

:class:`CollisionDeclarations` is a base class of the builder, which supplies the state
and checks these methods use (``plant``, ``task_maps``, ``_check_open``,
``_check_leaf``, ``_add_group`` and the collision fields set in its ``__init__``). The
collision kind itself (every watched (control point, obstacle) distance under one leaf)
is formed at build time (:func:`~rmp_drake.builder.assembly.resolve_groups`).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform

from rmp_drake.builder.defaults import default_collision
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.kinematics.control_point import ControlPoint as ValidatedControlPoint
from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids
from rmp_drake.kinematics.self_collision import (
    DEFAULT_SAMPLES,
    SelfCollisionPairs,
    fixed_parts,
    select_self_collision_pairs,
)
from rmp_drake.kinematics.task_maps import (
    ControlPoint,
    Obstacle,
)
from rmp_drake.systems.leaf_system import LeafGroup


class CollisionDeclarations:
    """The collision-avoidance part of :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`'s
    API (a base class of it; see the module docstring). Every method validates everything
    it is given before it registers anything."""

    # Supplied by RmpFlowBuilder.__init__:
    _collision_leaf: LeafRmp | None  # the collision RMP given to add_control_points
    _self_collision: SelfCollisionPairs | None  # add_self_collision's selection
    _excluded_distances: set[tuple[int, int]]  # (control point, obstacle) left out

    def add_control_points(self, points: list[ControlPoint], leaf: LeafRmp | None = None) -> None:
        """Adds collision control points; ``leaf`` sets the collision RMP for all pairs.

        Args:
            points: Spheres fixed on bodies
                (:class:`~rmp_drake.kinematics.control_point.ControlPoint`; points of the base class
                are checked the same way).
            leaf: 1-D collision RMP on every (control point, obstacle) distance (default
                :func:`~rmp_drake.builder.defaults.default_collision`: a
                :class:`CollisionRmp` whose radius of influence is each point's radius).
                With per-instance parameters it needs one per pair, point-major
                (checked by :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.build`).

        Raises:
            ValueError: naming the point (its index and field, or its unknown body,
                listing the plant's bodies) or a leaf that is not 1-D; nothing is added.
        """
        self._check_open("add_control_points")
        checked = []
        for i, point in enumerate(points):
            try:
                checked.append(ValidatedControlPoint.validated(point))
            except (ValueError, AttributeError) as error:
                raise ValueError(f"add_control_points: points[{i}]: {error}") from None
        if leaf is not None:
            self._check_leaf("add_control_points", leaf, "distance")
        self.task_maps.add_control_points(checked)
        if leaf is not None:
            self._collision_leaf = leaf

    def add_obstacle(self, name: str, shape: object, X_WO: RigidTransform | None = None) -> int:
        """Adds an obstacle shape (its pose may be changed through ``obstacle_poses``).

        Args:
            name: A name unique among the obstacles.
            shape: A ``pydrake.geometry`` Sphere, Capsule, Cylinder, Box or HalfSpace.
            X_WO: Its default pose in world (identity when omitted).

        Returns:
            Its index in the ``obstacle_poses`` input.

        Raises:
            ValueError: for a taken name or an unsupported shape; nothing is added.
        """
        self._check_open("add_obstacle")
        if X_WO is not None and not isinstance(X_WO, RigidTransform):
            raise ValueError(f"obstacle {name!r}: X_WO must be a RigidTransform; got {X_WO!r}")
        return self.task_maps.add_obstacle(Obstacle(name, shape, X_WO or RigidTransform()))

    def add_obstacles_from_scene_graph(
        self, scene_graph: SceneGraph, prefix: str = "", anchored_only: bool = True
    ) -> list[str]:
        """Adds SceneGraph proximity geometries as obstacles, at their current poses.

        They are added in the order of their names (so ``obstacle_poses`` has the same
        order in every process and every build).

        Args:
            scene_graph: The plant's SceneGraph (geometry already registered).
            prefix: Only geometries whose name starts with this string are added.
            anchored_only: Only geometries fixed to the world (welded to the world body
                or anchored).

        Returns:
            The names of the obstacles added.

        Raises:
            ValueError: when nothing matches (listing the proximity geometries' names),
                or for a name already taken or an unsupported shape; nothing is added.
        """
        self._check_open("add_obstacles_from_scene_graph")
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
        for name, shape, X_WO in found:
            self.add_obstacle(name, shape, X_WO)
        return [name for name, _, _ in found]

    def add_self_collision(
        self,
        scene_graph: SceneGraph | None = None,
        q0: np.ndarray | None = None,
        *,
        within_limbs: bool = False,
        samples: int = DEFAULT_SAMPLES,
        seed: int = 0,
        margin: float = 0.0,
        leaf: LeafRmp | None = None,
        selection: SelfCollisionPairs | None = None,
    ) -> SelfCollisionPairs:
        """Adds robot-against-robot collision avoidance between the registered control points.

        The watched pairs follow the exclusion rule of :mod:`rmp_drake.kinematics.self_collision`
        (same or adjacent links, same limb unless ``within_limbs``, always close at ``q0``
        and over ``samples`` random configurations), computed from the model. Each pair
        ``(a, b)`` is a ``pair_distance`` space ``s = ‖p_WA − p_WB‖ − r_a − r_b`` under the
        collision RMP (kind ``self_collision``). With ``scene_graph``, the proximity
        geometries of bodies welded to the world (a fixed torso) become obstacles too,
        appended to ``obstacle_poses`` in name order, watched by the ``collision``
        kind for the points the rule keeps.

        Register the control points first; points added later are not paired.

        Args:
            scene_graph: The plant's SceneGraph, to watch the fixed parts too.
            q0: The reference configuration (default: the plant's default positions).
            within_limbs: Also watch non-adjacent links of one limb (one arm).
            samples: Random configurations of the always-close test.
            seed: Their seed.
            margin: The always-close threshold (m).
            leaf: The 1-D collision RMP on every pair (default
                :func:`~rmp_drake.builder.defaults.default_collision` with each pair's
                larger radius, as for obstacles).
            selection: A selection made before for the same control points and fixed
                parts (e.g. on another plant of the same robot), used as it is instead
                of applying the rule again (the rule's arguments are then ignored).

        Returns:
            The watched and excluded pairs.

        Raises:
            ValueError: without control points, when called twice, or for a
                ``selection`` made for another number of control points.
        """
        if self._self_collision is not None:
            raise ValueError("add_self_collision was called already")
        tm = self.task_maps
        if selection is None:
            parts = fixed_parts(self.plant, scene_graph) if scene_graph is not None else []
            selection = select_self_collision_pairs(
                tm, parts, q0, within_limbs=within_limbs, samples=samples, seed=seed, margin=margin
            )
        elif selection.num_points != len(tm.control_points):
            raise ValueError(
                f"add_self_collision: the selection is for {selection.num_points} control "
                f"points; {len(tm.control_points)} are registered"
            )
        parts = selection.parts
        first = len(tm.obstacles)
        for part in parts:
            tm.add_obstacle(part.obstacle)
        watched = set(selection.point_parts)
        self._excluded_distances |= {
            (c, first + p)
            for c in range(len(tm.control_points))
            for p in range(len(parts))
            if (c, p) not in watched
        }
        self._self_collision = selection
        if selection.pairs:
            start = tm.add_point_pairs(selection.pairs)
            if leaf is None:
                radii = np.array([p.radius for p in tm.control_points])
                a, b = np.array(selection.pairs).T
                leaf = default_collision(np.maximum(radii[a], radii[b]), 1)
            indices = np.arange(start, start + len(selection.pairs))
            self._add_group(
                "self_collision", LeafGroup("self_collision", "pair_distance", indices, leaf), {}
            )
        return selection

    def add_perceived_obstacles(self) -> None:
        """Adds collision avoidance against a world seen by cameras.

        Every control point (that the root moves) gets one distance ``s = φ(p_WC) − r_C`` to
        the perceived world (the ``"perceived_distance"`` space), with the same collision
        RMP as the known obstacles (:meth:`add_control_points`' ``leaf``, or
        :func:`~rmp_drake.builder.defaults.default_collision`). The controller gets the input
        ``perceived_obstacles``: connect it to a
        :class:`~rmp_drake.perception.voxel_mapper.VoxelMapper`'s output of that name.

        Raises:
            RuntimeError: after :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.build`.
            ValueError: at :meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.build`
                when there are no control points, or when the collision leaf has per-instance
                parameters for another number of instances.
        """
        self._check_open("add_perceived_obstacles")
        self.task_maps.add_perceived_obstacles()
