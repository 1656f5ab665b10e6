"""``RmpFlowBuilder``: declare an RMP-tree over any MultibodyPlant and add it to a diagram.

Example::

    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("right", frame="gripper_r_tcp")           # input X_WT_right
    rmp.add_control_points(points)
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_joint_limits()
    rmp.add_posture(q0)
    rmp.add_damping()
    controller = rmp.build(builder)     # a Diagram: state in, desired_acceleration out

The controller's ports: inputs ``state`` (plant ``[q; v]``), ``p_WT_<name>`` (3-vector)
or ``X_WT_<name>`` (RigidTransform) per target, ``obstacle_poses`` (list of
RigidTransform) when there are obstacles, ``perceived_obstacles`` (a distance
representation, e.g. a :class:`~rmp_drake.drake.perception.VoxelMapper`'s output) with
:meth:`RmpFlowBuilder.add_perceived_obstacles`; outputs ``desired_acceleration`` (``q̈``,
``nv``) and ``root_rmp`` (:class:`~rmp_drake.drake.systems.RootRmp`).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import GeometrySet, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import DampingRmp, PostureRmp
from rmp_drake.core.leaves.velocity_limits import VelocityLimitRmp
from rmp_drake.core.rmp import RESOLVE_RCOND
from rmp_drake.drake.defaults import (
    DAMPING,
    JOINT_LIMITS,
    POSTURE,
    VELOCITY_LIMITS,
    default_attractor,
    default_axis_attractor,
    default_collision,
)
from rmp_drake.drake.kinematics import ControlPoint, Obstacle, PlantTaskMaps
from rmp_drake.drake.systems import LeafGroup, PullbackCombiner, RmpKinematics, RmpLeafSystem

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


class RmpFlowBuilder:
    """Declares an RMP-tree over a MultibodyPlant and builds it as a Drake Diagram.

    Leaves of one kind become one :class:`RmpLeafSystem` (kinds: ``attractors``,
    ``collision``, ``joint_limits``, ``posture``, ``damping``, plus ``custom_<name>``).

    Args:
        plant: A finalized MultibodyPlant with ``q̇ = v``.
        rcond: Resolve's pseudo-inverse cut-off.
    """

    def __init__(self, plant: MultibodyPlant, rcond: float = RESOLVE_RCOND) -> None:
        self.plant = plant
        self.task_maps = PlantTaskMaps(plant)
        self.rcond = rcond
        self._groups: dict[str, list[LeafGroup]] = {}
        self._goal_ports: dict[str, dict[str, str]] = {}
        self._collision_leaf: LeafRmp | None = None
        self._target_names: set[str] = set()
        self._built = False

    # ---- targets ------------------------------------------------------------------------
    def _new_target(self, name: str) -> None:
        if name in self._target_names:
            raise ValueError(f"a target named {name!r} exists already")
        self._target_names.add(name)

    def add_position_target(self, name: str, frame: str, leaf: LeafRmp | None = None) -> str:
        """Adds an attractor of ``frame``'s origin to a goal position.

        Args:
            name: Target name; the goal input is ``p_WT_<name>`` (3-vector, world).
            frame: The plant frame whose origin is driven to the goal.
            leaf: The 3-D attractor (default
                :func:`~rmp_drake.drake.defaults.default_attractor`).

        Returns:
            The goal input port's name.
        """
        self._new_target(name)
        index = self.task_maps.add_frame_origin(frame)
        port = f"p_WT_{name}"
        self._add_group(
            "attractors",
            LeafGroup(name, "origin", np.array([index]), leaf or default_attractor(), port),
            {port: "position"},
        )
        return port

    def add_pose_target(
        self,
        name: str,
        frame: str,
        axes: tuple[str, ...] = ("x", "z"),
        leaf: LeafRmp | None = None,
        axis_leaf: LeafRmp | None = None,
    ) -> str:
        """Adds a full pose target: an origin attractor plus axis attractors (Fig. 6).

        Args:
            name: Target name; the goal input is ``X_WT_<name>`` (RigidTransform).
            frame: The plant frame driven to the goal pose.
            axes: Which of the frame's axes to align (two fix the orientation).
            leaf: The origin attractor (default
                :func:`~rmp_drake.drake.defaults.default_attractor`).
            axis_leaf: The attractor on each axis space (default
                :func:`~rmp_drake.drake.defaults.default_axis_attractor`).

        Returns:
            The goal input port's name.
        """
        self._new_target(name)
        for axis in axes:
            if axis not in _AXIS_INDEX:
                raise ValueError(f"target {name!r}: unknown axis {axis!r}; valid: x, y, z")
        port = f"X_WT_{name}"
        origin = self.task_maps.add_frame_origin(frame)
        axis_indices = [self.task_maps.add_frame_axis(frame, a) for a in axes]
        self._add_group(
            "attractors",
            LeafGroup(name, "origin", np.array([origin]), leaf or default_attractor(), port, (-1,)),
            {port: "pose"},
        )
        self._add_group(
            "attractors",
            LeafGroup(
                f"{name}_axes",
                "axis",
                np.array(axis_indices),
                axis_leaf or default_axis_attractor(),
                port,
                tuple(_AXIS_INDEX[a] for a in axes),
            ),
            {},
        )
        return port

    # ---- obstacles ----------------------------------------------------------------------
    def add_control_points(self, points: list[ControlPoint], leaf: LeafRmp | None = None) -> None:
        """Adds collision control points; ``leaf`` sets the collision RMP for all pairs.

        Args:
            points: Spheres fixed on bodies.
            leaf: 1-D collision RMP on every (control point, obstacle) distance (default
                :func:`~rmp_drake.drake.defaults.default_collision`: a
                :class:`BoundedCollisionRmp` whose radius of influence is each point's
                radius).
        """
        self.task_maps.add_control_points(list(points))
        if leaf is not None:
            self._collision_leaf = leaf

    def add_obstacle(self, name: str, shape: object, X_WO: RigidTransform | None = None) -> int:
        """Adds an obstacle shape (its pose may be changed through ``obstacle_poses``).

        Returns:
            Its index in the ``obstacle_poses`` input.
        """
        return self.task_maps.add_obstacle(Obstacle(name, shape, X_WO or RigidTransform()))

    def add_obstacles_from_scene_graph(
        self, scene_graph: SceneGraph, prefix: str = "", anchored_only: bool = True
    ) -> list[str]:
        """Adds SceneGraph proximity geometries as obstacles, at their current poses.

        Args:
            scene_graph: The plant's SceneGraph (geometry already registered).
            prefix: Only geometries whose name contains this string are added.
            anchored_only: Only geometries fixed to the world (welded to the world body
                or anchored).

        Returns:
            The names of the obstacles added.

        Raises:
            ValueError: when nothing matches, listing the proximity geometries' names.
        """
        inspector = scene_graph.model_inspector()
        plant = self.plant
        context = plant.CreateDefaultContext()
        welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
        added, seen = [], []
        all_ids = GeometrySet(inspector.GetAllGeometryIds())
        for gid in inspector.GetGeometryIds(all_ids, Role.kProximity):
            name = inspector.GetName(gid)
            seen.append(name)
            if prefix not in name:
                continue
            frame_id = inspector.GetFrameId(gid)
            if frame_id == inspector.world_frame_id():
                X_WF = RigidTransform()
            else:
                body = plant.GetBodyFromFrameId(frame_id)
                if body is None or (anchored_only and int(body.index()) not in welded):
                    continue
                X_WF = body.EvalPoseInWorld(context)
            self.add_obstacle(name, inspector.GetShape(gid), X_WF @ inspector.GetPoseInFrame(gid))
            added.append(name)
        if not added:
            raise ValueError(
                f"no {'anchored ' if anchored_only else ''}proximity geometry matches "
                f"{prefix!r}; proximity geometries: {sorted(seen)}"
            )
        return added

    def add_perceived_obstacles(self) -> None:
        """Adds collision avoidance against a world seen by cameras.

        Every control point gets one distance ``s = φ(p_WC) − r_C`` to the perceived world
        (the ``"perceived_distance"`` space), with the same collision RMP as the known
        obstacles (:meth:`add_control_points`' ``leaf``, or
        :func:`~rmp_drake.drake.defaults.default_collision`). The controller gets the input
        ``perceived_obstacles``: connect it to a
        :class:`~rmp_drake.drake.perception.VoxelMapper`'s output of that name.

        Raises:
            ValueError: at :meth:`build` when there are no control points, or when the
                collision leaf has per-instance parameters for another number of instances.
        """
        self.task_maps.add_perceived_obstacles()

    # ---- joint space --------------------------------------------------------------------
    def add_joint_limits(self, joints: list[str] | None = None, **params) -> None:
        """Adds the joint-limit RMP (eqs. 33, 39) on joints, limits read from the plant.

        Args:
            joints: 1-DOF joint names (default: all).
            **params: Passed to :class:`JointLimitRmp` (``sigma``, ``eta_p``, ...), over
                :data:`~rmp_drake.drake.defaults.JOINT_LIMITS` (a position barrier that
                holds each joint inside its limits).

        Raises:
            ValueError: for unknown joints or joints without finite limits.
        """
        start = len(self.task_maps.joints)
        names = self.task_maps.add_joints(joints)
        lower, upper = self.task_maps.joint_limits()
        lower, upper = lower[start:], upper[start:]
        bad = [
            n
            for n, lo, up in zip(names, lower, upper, strict=True)
            if not (np.isfinite(lo) and np.isfinite(up))
        ]
        if bad:
            raise ValueError(f"joints without finite position limits: {bad}")
        indices = np.arange(start, start + len(names))
        leaf = JointLimitRmp(lower, upper, **{**JOINT_LIMITS, **params})
        self._add_group("joint_limits", LeafGroup("joint_limits", "joint", indices, leaf), {})

    def add_velocity_limits(self, joints: list[str] | None = None, **params) -> None:
        """Adds the joint-velocity-limit RMP (docs/math.md §5.7), limits read from the plant.

        Args:
            joints: 1-DOF joint names (default: all).
            **params: Passed to :class:`VelocityLimitRmp` (``onset``, ``lam``, ``damping``),
                over :data:`~rmp_drake.drake.defaults.VELOCITY_LIMITS`.

        Raises:
            ValueError: for unknown joints or joints without a finite, positive speed limit.
        """
        start = len(self.task_maps.joints)
        names = self.task_maps.add_joints(joints)
        velocity_indices = [i for _, i in self.task_maps.joints[start:]]
        limits = np.minimum(
            self.plant.GetVelocityUpperLimits()[velocity_indices],
            -self.plant.GetVelocityLowerLimits()[velocity_indices],
        )
        bad = [n for n, v in zip(names, limits, strict=True) if not (np.isfinite(v) and v > 0)]
        if bad:
            del self.task_maps.joints[start:]
            raise ValueError(f"joints without a finite, positive velocity limit: {bad}")
        indices = np.arange(start, start + len(names))
        leaf = VelocityLimitRmp(limits, **{**VELOCITY_LIMITS, **params})
        self._add_group("velocity_limits", LeafGroup("velocity_limits", "joint", indices, leaf), {})

    def add_posture(self, q0: np.ndarray, leaf: LeafRmp | None = None, **params) -> None:
        """Adds the C-space posture RMP pulling toward ``q0`` (spec §5.5).

        Args:
            q0: Posture, shape ``(nq,)``.
            leaf: A configuration-space leaf (default ``PostureRmp(q0, **params)``).
            **params: Passed to :class:`PostureRmp`, over
                :data:`~rmp_drake.drake.defaults.POSTURE` (an acceleration policy on the
                small metric 0.1 I: the posture fills the directions the tasks leave free).
        """
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (self.plant.num_positions(),):
            raise ValueError(f"add_posture: q0 must have shape ({self.plant.num_positions()},)")
        leaf = leaf or PostureRmp(q0, **{**POSTURE, **params})
        self._add_group("posture", LeafGroup("posture", "configuration", np.array([0]), leaf), {})

    def add_damping(
        self,
        gamma: float = DAMPING["gamma"],
        weight: float = DAMPING["weight"],
        B: np.ndarray | None = None,
    ) -> None:
        """Adds the C-space damping RMP ``[−γBq̇, B]`` (spec §5.5).

        Args:
            gamma: Damping rate (1/s).
            weight: ``B = weight · I`` when ``B`` is not given. Keep it small: the damping
                leaf's metric competes with every task's, and a large one slows them all.
            B: An explicit metric (diagonal ``(nv,)`` or ``(nv, nv)``).
        """
        B = weight * np.ones(self.plant.num_velocities()) if B is None else B
        leaf = DampingRmp(B, gamma)
        self._add_group("damping", LeafGroup("damping", "configuration", np.array([0]), leaf), {})

    def add_leaf(self, kind: str, space: str, indices: np.ndarray, leaf: LeafRmp) -> None:
        """Adds a user leaf on registered spaces as kind ``custom_<kind>``.

        Args:
            kind: Name of the new kind.
            space: ``"origin"``, ``"axis"``, ``"point"``, ``"distance"``, ``"joint"`` or
                ``"configuration"`` (see :meth:`PlantTaskMaps.compute`).
            indices: Instances of that space.
            leaf: The leaf, vectorized over ``len(indices)`` instances.
        """
        self._add_group(f"custom_{kind}", LeafGroup(kind, space, np.asarray(indices), leaf), {})

    def _add_group(self, kind: str, group: LeafGroup, goal_ports: dict[str, str]) -> None:
        if self._built:
            raise RuntimeError("RmpFlowBuilder.build() was called already")
        self._groups.setdefault(kind, []).append(group)
        self._goal_ports.setdefault(kind, {}).update(goal_ports)

    # ---- build --------------------------------------------------------------------------
    def build(self, builder: DiagramBuilder | None = None, name: str = "rmpflow") -> Diagram:
        """Builds the controller Diagram, adding it to ``builder`` when given.

        Raises:
            ValueError: if the tree has no leaves.
        """
        tm = self.task_maps
        groups = dict(self._groups)
        goal_ports = dict(self._goal_ports)
        if tm.control_points and tm.obstacles:
            C, O = len(tm.control_points), len(tm.obstacles)
            radii = np.array([p.radius for p in tm.control_points])
            leaf = self._collision_leaf or default_collision(radii, O)
            groups["collision"] = [LeafGroup("collision", "distance", np.arange(C * O), leaf)]
            goal_ports["collision"] = {}
        if tm.perceived_obstacles:
            if not tm.control_points:
                raise ValueError("add_perceived_obstacles: the tree has no control points")
            C = len(tm.control_points)
            radii = np.array([p.radius for p in tm.control_points])
            leaf = self._collision_leaf or default_collision(radii, 1)
            size = getattr(leaf, "batch_size", None)
            if size is not None and size != C:
                raise ValueError(
                    f"add_perceived_obstacles: the collision leaf has per-instance parameters "
                    f"for {size} instances; the perceived distances need {C} (one per "
                    f"control point) or shared parameters"
                )
            group = LeafGroup("perceived", "perceived_distance", np.arange(C), leaf)
            groups.setdefault("collision", []).append(group)
            goal_ports["collision"] = {}
        if not groups:
            raise ValueError("the RMP-tree has no leaves: add targets, obstacles or joint RMPs")
        self._built = True
        inner = DiagramBuilder()
        kinematics = inner.AddNamedSystem("kinematics", RmpKinematics(tm))
        nq, nv = self.plant.num_positions(), self.plant.num_velocities()
        combiner = inner.AddNamedSystem(
            "combiner", PullbackCombiner(nq, nv, list(groups), self.rcond)
        )
        state_ports = [kinematics.GetInputPort("state"), combiner.GetInputPort("state")]
        inner.ExportInput(state_ports[0], "state")
        inner.ConnectInput("state", state_ports[1])
        if tm.obstacles:
            inner.ExportInput(kinematics.GetInputPort("obstacle_poses"), "obstacle_poses")
        if tm.perceived_obstacles:
            inner.ExportInput(kinematics.GetInputPort("perceived_obstacles"), "perceived_obstacles")
        for kind, kind_groups in groups.items():
            system = inner.AddNamedSystem(kind, RmpLeafSystem(kind, kind_groups, goal_ports[kind]))
            inner.Connect(
                kinematics.GetOutputPort("task_spaces"), system.GetInputPort("task_spaces")
            )
            inner.Connect(system.GetOutputPort("rmp"), combiner.GetInputPort(f"rmp_{kind}"))
            for port in goal_ports[kind]:
                inner.ExportInput(system.GetInputPort(port), port)
        inner.ExportOutput(combiner.GetOutputPort("desired_acceleration"), "desired_acceleration")
        inner.ExportOutput(combiner.GetOutputPort("root_rmp"), "root_rmp")
        diagram = inner.Build()
        diagram.set_name(name)
        if builder is not None:
            builder.AddSystem(diagram)
        return diagram
