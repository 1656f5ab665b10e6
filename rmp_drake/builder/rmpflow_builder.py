"""``RmpFlowBuilder``: declare an RMP-tree over any MultibodyPlant and add it to a diagram.

Example::

    rmp = RmpFlowBuilder(plant)
    rmp.add_pose_target("right", frame="gripper_r_tcp")           # input X_WT_right
    rmp.add_control_points(points)
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_self_collision(scene_graph)                            # arm against arm and torso
    rmp.add_joint_limits()
    rmp.add_posture(q0)
    rmp.add_damping()
    controller = rmp.build(builder)     # a Diagram: state in, desired_acceleration out

The controller's ports: inputs ``state`` (the root's ``[q; v]``: the plant state by
default), ``other_state`` (the plant's other ``[q; v]``, for a subtree root given by
``root_joints``), ``p_WT_<name>`` (3-vector) or ``X_WT_<name>`` (RigidTransform) per
target, ``obstacle_poses`` (list of RigidTransform) and ``obstacle_velocities`` (list of
SpatialVelocity) when there are obstacles (unconnected: at their registered poses,
static), ``perceived_obstacles`` (a distance representation, e.g. a
:class:`~rmp_drake.perception.voxel_mapper.VoxelMapper`'s output) with
:meth:`RmpFlowBuilder.add_perceived_obstacles`; outputs ``desired_acceleration`` (``q̈``
of the root) and ``root_rmp`` (:class:`~rmp_drake.core.tree.RootSolution`).

A subtree root (``RmpFlowBuilder(plant, root_joints=[...])``) is one controller of a
partitioned robot (seed Appendix F: one tree per arm): the other joints' motion enters its
task spaces as external motion — the other arm's control points are moving obstacles to
its self-collision RMPs — and :func:`~rmp_drake.builder.subtrees.combine_subtree_controllers`
assembles several such controllers into one with the plant-wide ports.

Layout: this module declares the tree (targets, collision avoidance, joint-space
leaves, custom leaves); the builder holds a
:class:`~rmp_drake.builder.collision.CollisionDeclarations` that registers the obstacles
and self-collision pairs; :mod:`~rmp_drake.builder.assembly` completes the declared
groups and wires the controller Diagram.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.builder.assembly import (
    SPACES,
    assemble_controller,
    resolve_groups,
)
from rmp_drake.builder.collision import CollisionDeclarations
from rmp_drake.builder.defaults import (
    DAMPING,
    JOINT_LIMITS,
    POSTURE,
    VELOCITY_LIMITS,
    default_attractor,
    default_axis_attractor,
)
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import (
    DampingRmp,
    PostureRmp,
)
from rmp_drake.core.leaves.velocity_limits import VelocityLimitRmp
from rmp_drake.core.rmp import RESOLVE_RCOND
from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.kinematics.self_collision import (
    DEFAULT_SAMPLES,
    SelfCollisionPairs,
)
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.leaf_system import LeafGroup

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def _leaf_name(leaf: object) -> str:
    return type(leaf).__name__


class RmpFlowBuilder:
    """Declares an RMP-tree over a MultibodyPlant and builds it as a Drake Diagram.

    Leaves of one kind become one :class:`~rmp_drake.systems.leaf_system.RmpLeafSystem`
    (kinds: ``attractors``, ``collision``, ``self_collision``, ``custom_<name>``), except
    the joint-space kinds (``joint_limits``, ``velocity_limits``, ``posture``,
    ``damping``), which share the system ``joint_space``: their maps are rows of the
    identity, so it pulls them back itself and outputs one configuration-space RMP (one
    system evaluation instead of four).

    The collision declarations (:meth:`add_obstacle`, :meth:`add_obstacles_from_scene_graph`,
    :meth:`add_self_collision`) are registered by the part it holds, a
    :class:`~rmp_drake.builder.collision.CollisionDeclarations`.

    Every ``add_*`` method validates everything it is given before it registers
    anything: a call that raises leaves the builder as it was (the target name stays
    free, no frame, joint or obstacle is registered), so the corrected call can follow.
    :meth:`build` may be called once.

    Args:
        plant: A finalized MultibodyPlant with ``q̇ = v``.
        rcond: Resolve's pseudo-inverse cut-off, a finite number in ``[0, 1)``.
        root_joints: The joints whose velocities form the root (default: all; see the
            module docstring on subtree roots).

    Raises:
        TypeError: when ``plant`` is not a MultibodyPlant or ``rcond`` not a number.
        ValueError: for an ``rcond`` outside ``[0, 1)``, an unfinalized plant, or
            unknown root joints.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        rcond: float = RESOLVE_RCOND,
        root_joints: list[str] | None = None,
    ) -> None:
        if not isinstance(plant, MultibodyPlant):
            raise TypeError(
                f"RmpFlowBuilder: plant must be a pydrake MultibodyPlant (finalized); got"
                f" {type(plant).__name__} {plant!r:.80}"
            )
        if isinstance(rcond, bool) or not isinstance(rcond, int | float | np.floating):
            raise TypeError(f"RmpFlowBuilder: rcond must be a number; got {rcond!r:.80}")
        if not (math.isfinite(rcond) and 0.0 <= rcond < 1.0):
            raise ValueError(
                f"RmpFlowBuilder: rcond must be a finite number in [0, 1) (the relative"
                f" eigenvalue cut-off of resolve); got {rcond}"
            )
        self.plant = plant
        self.task_maps = PlantTaskMaps(plant, root_joints)
        self.rcond = rcond
        self._groups: dict[str, list[LeafGroup]] = {}
        self._goal_ports: dict[str, dict[str, str]] = {}
        self._collision = CollisionDeclarations(self.task_maps)
        self._target_names: set[str] = set()
        self._built = False

    # ---- checks (before anything is registered) -----------------------------------------
    def _check_open(self, method: str) -> None:
        if self._built:
            raise RuntimeError(
                f"RmpFlowBuilder.{method}: build() was called already; the tree is in a "
                f"diagram now (make a new RmpFlowBuilder for another controller)"
            )

    def _check_target_name(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"a target name must be a non-empty str; got {name!r}")
        if name in self._target_names:
            raise ValueError(
                f"a target named {name!r} exists already; targets: {sorted(self._target_names)}"
            )

    def _space_dim(self, space: str) -> int:
        dim = SPACES[space]
        return self.task_maps.nr if dim is None else dim

    def _check_leaf(
        self, what: str, leaf: object, space: str, instances: int | None = None
    ) -> None:
        """``leaf`` must be a callable leaf on ``space`` (its ``dim``) for ``instances``."""
        if not callable(leaf):
            raise ValueError(f"{what}: the leaf must be a LeafRmp (callable); got {leaf!r}")
        dim = getattr(leaf, "dim", None)
        need = self._space_dim(space)
        if dim is not None and dim != need:
            raise ValueError(
                f"{what}: the leaf {_leaf_name(leaf)} is {dim}-D but the {space!r} space is "
                f"{need}-D"
            )
        K = getattr(leaf, "batch_size", None)
        if K is not None and instances is not None and K != instances:
            raise ValueError(
                f"{what}: the leaf {_leaf_name(leaf)} has parameters for {K} instances but "
                f"there are {instances} (give scalar parameters to share them)"
            )

    def _check_frame(self, what: str, frame: str) -> None:
        """``frame`` names one plant frame, on a body some joint moves (a target for a
        frame fixed to the world could never be reached)."""
        if not isinstance(frame, str):
            raise TypeError(f"{what}: frame must be a frame name (str); got {frame!r:.80}")
        try:
            found = self.task_maps.frame(frame)
        except ValueError as error:
            raise ValueError(f"{what}: {error}") from None
        plant = self.plant
        fixed = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
        if found.body().index() in fixed:
            raise ValueError(
                f"{what}: frame {frame!r} is fixed to the world (on body"
                f" {found.body().name()!r}); no joint moves it, so it cannot be driven to a"
                " target (give a frame on a link the joints move)"
            )

    # ---- targets ------------------------------------------------------------------------
    def add_position_target(self, name: str, frame: str, leaf: LeafRmp | None = None) -> str:
        """Adds an attractor of ``frame``'s origin to a goal position.

        Args:
            name: Target name; the goal input is ``p_WT_<name>`` (3-vector, world).
            frame: The plant frame whose origin is driven to the goal.
            leaf: The 3-D attractor (default
                :func:`~rmp_drake.builder.defaults.default_attractor`).

        Returns:
            The goal input port's name. The port must be fixed or connected before the
            controller is evaluated.

        Raises:
            ValueError: naming the bad argument (a taken name, an unknown frame listing
                the plant's frames, a leaf of the wrong dimension); nothing is registered.
        """
        self._check_open("add_position_target")
        self._check_target_name(name)
        what = f"target {name!r}"
        self._check_frame(what, frame)
        leaf = leaf or default_attractor()
        self._check_leaf(what, leaf, "origin", 1)
        index = self.task_maps.add_frame_origin(frame)
        port = f"p_WT_{name}"
        self._add_group(
            "attractors",
            LeafGroup(name, "origin", np.array([index]), leaf, port),
            {port: "position"},
        )
        self._target_names.add(name)
        return port

    def add_pose_target(
        self,
        name: str,
        frame: str,
        axes: tuple[str, ...] | str = ("x", "z"),
        leaf: LeafRmp | None = None,
        axis_leaf: LeafRmp | None = None,
    ) -> str:
        """Adds a full pose target: an origin attractor plus axis attractors (Fig. 6).

        Args:
            name: Target name; the goal input is ``X_WT_<name>`` (RigidTransform).
            frame: The plant frame driven to the goal pose.
            axes: Which of the frame's axes to align: distinct names from ``x``, ``y``,
                ``z`` (two fix the orientation), e.g. ``("x", "z")`` or ``"xz"``.
            leaf: The origin attractor (default
                :func:`~rmp_drake.builder.defaults.default_attractor`).
            axis_leaf: The attractor on each axis space (default
                :func:`~rmp_drake.builder.defaults.default_axis_attractor`).

        Returns:
            The goal input port's name. The port must be fixed or connected before the
            controller is evaluated.

        Raises:
            ValueError: naming the bad argument (a taken name, an unknown frame listing
                the plant's frames, unknown or repeated axes, a leaf of the wrong
                dimension); nothing is registered.
        """
        self._check_open("add_pose_target")
        self._check_target_name(name)
        what = f"target {name!r}"
        names = tuple(axes) if isinstance(axes, str | tuple | list) else None
        if not names or any(a not in _AXIS_INDEX for a in names) or len(set(names)) != len(names):
            raise ValueError(
                f"{what}: axes must be distinct names from x, y, z (e.g. ('x', 'z')); got {axes!r}"
            )
        self._check_frame(what, frame)
        leaf = leaf or default_attractor()
        axis_leaf = axis_leaf or default_axis_attractor()
        self._check_leaf(what, leaf, "origin", 1)
        self._check_leaf(f"{what} (axis_leaf)", axis_leaf, "axis", len(names))
        port = f"X_WT_{name}"
        origin = self.task_maps.add_frame_origin(frame)
        axis_indices = [self.task_maps.add_frame_axis(frame, a) for a in names]
        self._add_group(
            "attractors",
            LeafGroup(name, "origin", np.array([origin]), leaf, port, (-1,)),
            {port: "pose"},
        )
        self._add_group(
            "attractors",
            LeafGroup(
                f"{name}_axes",
                "axis",
                np.array(axis_indices),
                axis_leaf,
                port,
                tuple(_AXIS_INDEX[a] for a in names),
            ),
            {},
        )
        self._target_names.add(name)
        return port

    # ---- collision avoidance ------------------------------------------------------------
    def add_control_points(self, points: list[ControlPoint], leaf: LeafRmp | None = None) -> None:
        """Adds collision control points; ``leaf`` sets the collision RMP for all pairs.

        Args:
            points: Spheres fixed on bodies
                (:class:`~rmp_drake.kinematics.control_point.ControlPoint`, checked at
                construction).
            leaf: 1-D collision RMP on every (control point, obstacle) distance (default
                :func:`~rmp_drake.builder.defaults.default_collision`: a
                :class:`CollisionRmp` whose radius of influence is each point's radius).
                With per-instance parameters it needs one per pair, point-major
                (checked by :meth:`build`).

        Raises:
            ValueError: naming a leaf that is not 1-D or the point (its index, when it is
                not a ``ControlPoint``, or its unknown body, listing the plant's bodies);
                nothing is added.
        """
        self._check_open("add_control_points")
        if leaf is not None:
            self._check_leaf("add_control_points", leaf, "distance")
        self.task_maps.add_control_points(points)
        if leaf is not None:
            self._collision.leaf = leaf

    def add_obstacle(self, name: str, shape: object, X_WO: RigidTransform | None = None) -> int:
        """Adds an obstacle shape (its pose may be changed through ``obstacle_poses``).

        Args:
            name: A name unique among the obstacles.
            shape: A ``pydrake.geometry`` Sphere, Capsule, Cylinder, Box or HalfSpace.
            X_WO: Its default pose in world (identity when omitted).

        Returns:
            Its index in the ``obstacle_poses`` input.

        Raises:
            TypeError: for a name that is not a non-empty str.
            ValueError: naming the obstacle: a taken name, an unsupported shape, a size
                or a pose that is not finite or beyond
                :data:`~rmp_drake.geometry.limits.MAX_LENGTH`; nothing is added.
        """
        self._check_open("add_obstacle")
        return self._collision.add_obstacle(name, shape, X_WO)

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
        found = self._collision.scene_graph_obstacles(scene_graph, prefix, anchored_only)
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
            RuntimeError: after :meth:`build`.
            TypeError: when ``scene_graph`` is neither a SceneGraph nor None.
            ValueError: without control points, when called twice, for a mis-shaped or
                non-finite ``q0``, a negative ``samples`` or ``margin``, or a
                ``selection`` made for another number of control points.
        """
        self._check_open("add_self_collision")
        if scene_graph is not None and not isinstance(scene_graph, SceneGraph):
            raise TypeError(
                f"add_self_collision: scene_graph must be the plant's pydrake SceneGraph or"
                f" None; got {type(scene_graph).__name__} {scene_graph!r:.80}"
            )
        if q0 is not None:
            q = np.asarray(q0, dtype=float)
            if q.shape != (self.plant.num_positions(),) or not np.all(np.isfinite(q)):
                raise ValueError(
                    f"add_self_collision: q0 must be {self.plant.num_positions()} finite"
                    f" values (the plant's positions); got shape {q.shape}"
                )
        if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 0:
            raise ValueError(
                f"add_self_collision: samples must be an integer >= 0; got {samples!r}"
            )
        if not (isinstance(margin, int | float) and math.isfinite(margin) and margin >= 0):
            raise ValueError(
                f"add_self_collision: margin must be a finite number >= 0 (m); got {margin!r}"
            )
        selection, group = self._collision.add_self_collision(
            scene_graph,
            q0,
            selection,
            leaf,
            within_limbs=within_limbs,
            samples=samples,
            seed=seed,
            margin=margin,
        )
        if group is not None:
            self._add_group("self_collision", group, {})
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
            RuntimeError: after :meth:`build`.
            ValueError: at :meth:`build` when there are no control points, or when the
                collision leaf has per-instance parameters for another number of instances.
        """
        self._check_open("add_perceived_obstacles")
        self.task_maps.add_perceived_obstacles()

    # ---- joint space --------------------------------------------------------------------
    def _add_joint_group(self, method: str, kind: str, joints, make_leaf) -> None:
        """Registers joints and a joint-space group; on any error nothing stays registered."""
        self._check_open(method)
        start = len(self.task_maps.joints)
        try:
            names = self.task_maps.add_joints(joints)
            leaf = make_leaf(names, start)
            indices = np.arange(start, start + len(names))
            self._check_leaf(method, leaf, "joint", len(names))
            self._add_group(kind, LeafGroup(kind, "joint", indices, leaf), {})
        except BaseException:
            del self.task_maps.joints[start:]
            raise

    def add_joint_limits(self, joints: list[str] | None = None, **params) -> None:
        """Adds the joint-limit RMP (eqs. 33, 39) on joints, limits read from the plant.

        Args:
            joints: 1-DOF joint names (default: all the root's).
            **params: Passed to :class:`JointLimitRmp` (``speed_scale``, ``gain``, ...), over
                :data:`~rmp_drake.builder.defaults.JOINT_LIMITS` (a position barrier that
                holds each joint inside its limits).

        Raises:
            ValueError: for unknown joints (listing the valid ones), joints without
                finite limits, or bad parameters; nothing is registered.
        """

        def make_leaf(names, start):
            lower, upper = self.task_maps.joint_limits()
            lower, upper = lower[start:], upper[start:]
            bad = [
                n
                for n, lo, up in zip(names, lower, upper, strict=True)
                if not (np.isfinite(lo) and np.isfinite(up))
            ]
            if bad:
                raise ValueError(f"joints without finite position limits: {bad}")
            return JointLimitRmp(lower, upper, **{**JOINT_LIMITS, **params})

        self._add_joint_group("add_joint_limits", "joint_limits", joints, make_leaf)

    def add_velocity_limits(self, joints: list[str] | None = None, **params) -> None:
        """Adds the joint-velocity-limit RMP (docs/math.md §5.7), limits read from the plant.

        Args:
            joints: 1-DOF joint names (default: all the root's).
            **params: Passed to :class:`VelocityLimitRmp` (``onset``, ``weight``, ``damping``),
                over :data:`~rmp_drake.builder.defaults.VELOCITY_LIMITS`.

        Raises:
            ValueError: for unknown joints (listing the valid ones), joints without a
                finite, positive speed limit, or bad parameters; nothing is registered.
        """

        def make_leaf(names, start):
            velocity_indices = [i for _, i in self.task_maps.joints[start:]]
            limits = np.minimum(
                self.plant.GetVelocityUpperLimits()[velocity_indices],
                -self.plant.GetVelocityLowerLimits()[velocity_indices],
            )
            bad = [n for n, v in zip(names, limits, strict=True) if not (np.isfinite(v) and v > 0)]
            if bad:
                raise ValueError(f"joints without a finite, positive velocity limit: {bad}")
            return VelocityLimitRmp(limits, **{**VELOCITY_LIMITS, **params})

        self._add_joint_group("add_velocity_limits", "velocity_limits", joints, make_leaf)

    def add_posture(self, q0: np.ndarray, leaf: LeafRmp | None = None, **params) -> None:
        """Adds the C-space posture RMP pulling toward ``q0`` (docs/math.md §5.5).

        Args:
            q0: Posture of the root's coordinates, shape ``(nr,)`` (``(nq,)`` for the
                default root), finite.
            leaf: A configuration-space leaf (default ``PostureRmp(q0, **params)``).
            **params: Passed to :class:`PostureRmp`, over
                :data:`~rmp_drake.builder.defaults.POSTURE` (an acceleration policy on the
                small metric 0.1 I: the posture fills the directions the tasks leave free).

        Raises:
            ValueError: for a mis-shaped or non-finite ``q0``, ``params`` given with a
                ``leaf``, or a leaf of the wrong dimension.
        """
        self._check_open("add_posture")
        q0 = np.asarray(q0, dtype=float)
        nr = self.task_maps.nr
        if q0.shape != (nr,):
            raise ValueError(f"add_posture: q0 must have shape ({nr},); got {q0.shape}")
        if leaf is not None and params:
            raise ValueError(
                f"add_posture: give a leaf or PostureRmp parameters, not both; got {sorted(params)}"
            )
        leaf = leaf or PostureRmp(q0, **{**POSTURE, **params})
        self._check_leaf("add_posture", leaf, "configuration", 1)
        self._add_group("posture", LeafGroup("posture", "configuration", np.array([0]), leaf), {})

    def add_damping(
        self,
        damping: float = DAMPING["damping"],
        weight: float | np.ndarray = DAMPING["weight"],
    ) -> None:
        """Adds the C-space damping RMP ``[−γBq̇, B]`` (docs/math.md §5.5).

        Args:
            damping: The damping rate ``γ`` (1/s).
            weight: The metric ``B``: a scalar (``B = weight · I``), a diagonal ``(nv,)``
                or a matrix ``(nv, nv)``. Keep it small: the damping leaf's metric competes
                with every task's, and a large one slows them all.
        """
        self._check_open("add_damping")
        B = weight * np.ones(self.task_maps.nr) if np.ndim(weight) == 0 else weight
        leaf = DampingRmp(B, damping=damping)
        self._check_leaf("add_damping", leaf, "configuration", 1)
        self._add_group("damping", LeafGroup("damping", "configuration", np.array([0]), leaf), {})

    def add_leaf(self, kind: str, space: str, indices: np.ndarray, leaf: LeafRmp) -> None:
        """Adds a user leaf on registered spaces as kind ``custom_<kind>``.

        Args:
            kind: Name of the new kind (a non-empty str).
            space: ``"origin"``, ``"axis"``, ``"point"``, ``"distance"``,
                ``"pair_distance"``, ``"joint"`` or ``"configuration"`` (see
                :meth:`PlantTaskMaps.compute`).
            indices: Instances of that space, a 1-D array of indices ``≥ 0`` (checked
                against the registered instances by :meth:`build`).
            leaf: The leaf, vectorized over ``len(indices)`` instances, of the space's
                dimension.

        Raises:
            ValueError: naming the bad argument and the valid choices.
        """
        self._check_open("add_leaf")
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"add_leaf: kind must be a non-empty str; got {kind!r}")
        if space not in SPACES:
            raise ValueError(f"add_leaf({kind!r}): unknown space {space!r}; valid: {list(SPACES)}")
        indices = np.asarray(indices)
        if (
            indices.ndim != 1
            or indices.size == 0
            or not np.issubdtype(indices.dtype, np.integer)
            or np.any(indices < 0)
        ):
            raise ValueError(
                f"add_leaf({kind!r}): indices must be a non-empty 1-D array of integers ≥ 0; "
                f"got {indices!r}"
            )
        self._check_leaf(f"add_leaf({kind!r})", leaf, space, indices.size)
        self._add_group(f"custom_{kind}", LeafGroup(kind, space, indices.astype(int), leaf), {})

    def _add_group(self, kind: str, group: LeafGroup, goal_ports: dict[str, str]) -> None:
        self._check_open("_add_group")
        self._groups.setdefault(kind, []).append(group)
        self._goal_ports.setdefault(kind, {}).update(goal_ports)

    # ---- build --------------------------------------------------------------------------
    def build(
        self,
        builder: DiagramBuilder | None = None,
        name: str = "rmpflow",
        active_sets: bool = True,
    ) -> Diagram:
        """Builds the controller Diagram, adding it to ``builder`` when given. Once only.

        Every goal input (``p_WT_<name>``, ``X_WT_<name>``) must be fixed or connected
        before the controller is evaluated; ``obstacle_poses`` may stay unconnected (the
        obstacles then stay at their registered poses).

        Args:
            builder: The diagram builder to add the controller to (optional).
            name: The controller Diagram's name.
            active_sets: Evaluate only the distances some leaf can be nonzero at
                (:mod:`rmp_drake.kinematics.active_sets`): the leaves that vanish beyond a
                distance (``vanishes_beyond``, e.g. the collision RMPs beyond their radius
                of influence) are not evaluated there. The same ``q̈`` to rounding;
                ``False`` evaluates every distance (a reference).

        Raises:
            RuntimeError: if called a second time.
            ValueError: if the tree has no leaves, a collision leaf's per-instance
                parameters do not match the (control point, obstacle) pairs, or a custom
                leaf's indices exceed its space's instances.
        """
        self._check_open("build")
        groups, goal_ports = resolve_groups(
            self.task_maps,
            self._groups,
            self._goal_ports,
            self._collision.leaf,
            self._collision.excluded_distances,
        )
        self._built = True
        diagram = assemble_controller(
            self.task_maps, groups, goal_ports, self.rcond, active_sets, name
        )
        if builder is not None:
            builder.AddSystem(diagram)
        return diagram
