"""Task maps from a MultibodyPlant: frame origins and axes, control points, their signed
distances to obstacles, and joint coordinates — each kind vectorized.

Everything is computed from one plant context in one pass (:meth:`PlantTaskMaps.compute`),
so every leaf of a kind shares the same kinematics. Conventions: the root space is the
plant's generalized velocity ``v`` (``JacobianWrtVariable.kV``), and ``q̇ = v`` is required
(no quaternion floating joints), so ``q̈ = v̇``. Names follow Drake's monogram notation:
``p_WC`` is the position of control point C in world W, ``J_WC`` its translational
Jacobian, ``Jdot_v_WC`` its bias acceleration ``J̇v``. The formulas are those of
docs/math.md §1 (task maps) written out for rigid bodies.

Spaces (each a :class:`TaskSpaceBatch` of ``K`` instances, ``J`` of shape ``(K, m, nv)``):

- frame origin ``p_WF`` (m = 3): ``J = J_v_WF``, ``J̇v = a_bias_WF``;
- frame axis ``a = R_WF e_i`` (m = 3): ``ȧ = ω × a`` so ``J = −[a]× J_ω_WF`` and
  ``J̇v = α_bias × a + ω × (ω × a)``;
- control-point distance ``s = φ_O(p_WC) − r_C`` (m = 1): ``J = ∇φᵀ J_WC`` and
  ``J̇v = ∇φ·J̇v_WC + ṗ_WCᵀ ∇²φ ṗ_WC``. Obstacles are treated as static at their current
  pose (their velocity does not enter ṡ);
- control-point position ``p_WC`` (m = 3): ``J = J_WC``, ``J̇v`` its bias acceleration
  (the spaces of the operational-space baselines' obstacle controllers);
- perceived distance ``s = φ(p_WC) − r_C`` (m = 1, one per control point) to a world seen
  by cameras, ``φ`` from a distance representation given at evaluation
  (:mod:`rmp_drake.drake.distance_field`; :meth:`PlantTaskMaps.perceived_distances`), static
  between camera frames: the same ``J`` and ``J̇v`` as an obstacle distance;
- joint coordinate ``q_i`` (m = 1): ``J = e_iᵀ``, ``J̇v = 0``;
- configuration ``q`` itself (m = nv, one instance): ``J = I``.

Evaluation: one Drake call per body (its cached pose ``X_WB``), the rest one vectorized
numpy pass. Every frame origin and control point is a point, every frame axis a
direction, fixed in some body ``B``. Write a velocity's Jacobian column as the twist
``S_i = (ω_i, v0_i)`` it gives the bodies outboard of its joint, taken at the world
origin, so that a point ``p`` of such a body moves with ``v0_i + ω_i × p``; and let
``m_Bi = 1`` iff joint ``i`` is inboard of ``B`` (from the plant's topology). Then

- body twist ``V_B = (ω_B, V0_B) = Σ_i m_Bi S_i v_i``;
- point ``p`` on B: ``J[:, i] = m_Bi (v0_i + ω_i × p)``, ``ṗ = V0_B + ω_B × p``;
  direction ``u`` on B: ``J[:, i] = m_Bi ω_i × u``, ``u̇ = ω_B × u``;
- bias accelerations (``v̇ = 0``): with ``(α_B, A0_B) = Σ_i m_Bi Ṡ_i v_i``,
  ``J̇v = A0_B + α_B × p + ω_B × ṗ`` for a point and ``α_B × u + ω_B × u̇`` for a
  direction (differentiate the columns: ``d/dt (v0_i + ω_i × p) = v̇0_i + ω̇_i × p +
  ω_i × ṗ``).

Revolute and prismatic joints (the *analytic* path): ``S_i`` comes from the joint's axis
``â_i`` and origin ``o_i`` in world, both fixed in the joint's child body C:
``S_i = (â_i, o_i × â_i)`` (revolute) or ``(0, â_i)`` (prismatic). A twist fixed in a body
moving with ``V_C`` changes as ``Ṡ_i = V_C ×̂ S_i = (ω_C × ω_i, V0_C × ω_i + ω_C × v0_i)``
(the spatial cross product; with ``C`` the child, ``V_C`` includes joint ``i`` itself, which
``S_i ×̂ S_i = 0`` makes harmless). So the body poses are the only Drake quantities
needed. Plants with other joints moving a used body (or a joint whose child is its
inboard body) take the *general* path: ``S`` from one ``CalcJacobianSpatialVelocity`` per
representative body (a set of bodies whose ancestors cover every used body's) and the
bodies' bias accelerations from one ``CalcSpatialAccelerationsFromVdot(v̇ = 0)``. Both
paths then share the vectorized evaluation above; both agree with Drake's
``CalcJacobianTranslationalVelocity`` / ``CalcBiasTranslationalAcceleration`` to ~1e-15
(tested). Obstacle distances are one call per shape type for all (point, obstacle)
pairs (:class:`~rmp_drake.drake.obstacle_distance.ObstacleSet`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, FrameIndex, JacobianWrtVariable

from rmp_drake.drake.distance_field import perceived_distance_space
from rmp_drake.drake.obstacle_distance import ObstacleSet, from_drake_shape

_AXES = {"x": 0, "y": 1, "z": 2}

#: ``_LEVI[3i + j, k] = ε_ijk``: ``(a × b)_k = Σ_ij a_i b_j ε_ijk`` as one matrix product
#: of the outer products (see :func:`_cross`).
_LEVI = np.zeros((9, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI[3 * _i + _j, _k], _LEVI[3 * _j + _i, _k] = 1.0, -1.0
#: ``(12, 6)``: maps a twist ``(ω, v0)`` to the rows ``T`` of :meth:`PlantTaskMaps._vector_spaces`:
#: ``T[3c + k] = (ω × e_c)_k = Σ_j ε_kjc ω_j`` (``c = 0, 1, 2``) and ``T[9 + k] = v0_k``.
_TWIST_ROWS = np.zeros((12, 6))
for _c in range(3):
    for _k in range(3):
        _TWIST_ROWS[3 * _c + _k, :3] = _LEVI[3 * _k : 3 * _k + 3, _c]
    _TWIST_ROWS[9 + _c, 3 + _c] = 1.0
#: ``(36, 6)``: the spatial cross product ``V ×̂ S = (ω_V × ω_S, v_V × ω_S + ω_V × v_S)`` of
#: twists ``V = (ω_V, v_V)``, ``S = (ω_S, v_S)`` from their outer product ``V Sᵀ`` (row
#: ``6a + b`` holds ``V_a S_b``).
_SPATIAL_CROSS = np.zeros((36, 6))
#: ``(36, 3)``: ``α × y + ω × ẏ`` from the outer product of ``(α, ω)`` and ``(y, ẏ)``.
_BIAS_CROSS = np.zeros((36, 3))
for _i in range(3):
    for _j in range(3):
        _e = _LEVI[3 * _i + _j]
        _SPATIAL_CROSS[6 * _i + _j, :3] = _e
        _SPATIAL_CROSS[6 * (3 + _i) + _j, 3:] = _e
        _SPATIAL_CROSS[6 * _i + 3 + _j, 3:] = _e
        _BIAS_CROSS[6 * _i + _j] = _e
        _BIAS_CROSS[6 * (3 + _i) + 3 + _j] = _e
for _table in (_LEVI, _TWIST_ROWS, _SPATIAL_CROSS, _BIAS_CROSS):
    _table.flags.writeable = False
#: Joint types of the analytic path (docstring).
_ANALYTIC_JOINTS = ("revolute", "prismatic")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` over the last axis (length 3), broadcasting the leading axes.

    One elementwise product and one matrix product, whatever the batch shape: for a few
    dozen vectors this is several times faster than ``np.cross``. Every output entry is
    ``a_i b_j − a_j b_i`` with the products rounded first, as the textbook formula.
    """
    outer = a[..., :, None] * b[..., None, :]
    # One 2-D product (a stacked matmul would loop over the batch in small products).
    return (outer.reshape(-1, 9) @ _LEVI).reshape(*outer.shape[:-2], 3)


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array`` marked read-only: constant outputs are shared between steps."""
    array.flags.writeable = False
    return array


@dataclass
class _Plan:
    """What :meth:`PlantTaskMaps.compute` evaluates, precomputed from the registrations.

    *Vectors* are, in this order, the control points, the origin frames' origins (both
    *points*, ``P`` of them) and the registered frame axes (*directions*), ``N`` in all,
    each fixed in one of the posed bodies. *Items* are the vectors followed, on the
    analytic path, by the joints' origins and axes (one of each per velocity).
    """

    key: tuple
    analytic: bool  # revolute/prismatic joints: S from the joint axes (module docstring)
    bodies: list  # the bodies whose poses are evaluated (U)
    num_points: int  # P
    num_vectors: int  # N
    item_body: np.ndarray  # (Nt,): body slot of each item
    item_offsets: np.ndarray  # (Nt, 4, 1): [offset in the body frame; 1 point / 0 direction]
    is_point: np.ndarray  # (N, 1): 1.0 for points, 0.0 for directions
    vector_masks: np.ndarray  # (N, nv): m_Bi of each vector's body
    vector_masks3: np.ndarray  # (N, 1, nv): the same, to scale J
    # Analytic path:
    child_masks: np.ndarray  # (nv, nv): m_Ci of each joint's child body C (0: no joint)
    revolute: np.ndarray | None  # (nv, 1): 1 for revolute velocities (None: all are)
    prismatic: np.ndarray | None  # (nv, 1): 1 for prismatic velocities
    # General path:
    body_masks: np.ndarray  # (U, nv): m_Bi per posed body
    vector_body: np.ndarray  # (N,): body slot of each vector
    body_indices: list[int]  # BodyIndex of each posed body (its bias acceleration)
    representatives: list  # (slot, body frame) of the bodies whose spatial Jacobians give S
    column_owner: list[np.ndarray]  # per representative after the first: (1, nv) its columns
    # Everything else:
    obstacle_set: ObstacleSet | None
    radii: np.ndarray  # (C,)
    joint_index: np.ndarray  # (Kj,): velocity index of each joint space
    joint_J: np.ndarray  # (Kj, 1, nv), read-only
    joint_bias: np.ndarray  # (Kj, 1), read-only
    eye: np.ndarray  # (1, nv, nv), read-only
    configuration_bias: np.ndarray  # (1, nv), read-only
    zero_vdot: np.ndarray  # (nv,)


@dataclass
class TaskSpaceBatch:
    """``K`` instances of one kind of task space at the current state.

    Attributes:
        y: Coordinates, ``(K, m)``.
        yd: Velocities ``J v``, ``(K, m)``.
        J: Jacobians with respect to ``v``, ``(K, m, nv)``.
        Jdot_v: Bias accelerations ``J̇v``, ``(K, m)``.
    """

    y: np.ndarray
    yd: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray


@dataclass(frozen=True)
class ControlPoint:
    """A sphere fixed on a body: a collision-avoidance control point.

    Attributes:
        body: Name of the body it is fixed to.
        p_BC: Centre in the body frame, 3 values (m).
        radius: Sphere radius (m), ≥ 0.
        model_instance: Optional model-instance name, when body names are ambiguous.
    """

    body: str
    p_BC: tuple[float, float, float]
    radius: float
    model_instance: str | None = None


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


class PlantTaskMaps:
    """The task maps of one RMP-tree over a MultibodyPlant, computed together.

    Register frames, control points, obstacles and joints, then call :meth:`compute`
    with a plant context (and obstacle poses) once per step.

    Args:
        plant: A finalized MultibodyPlant with ``q̇ = v``.

    Raises:
        ValueError: if the plant is not finalized or has joints with ``nq ≠ nv``.
    """

    def __init__(self, plant: MultibodyPlant) -> None:
        if not plant.is_finalized():
            raise ValueError("PlantTaskMaps: the plant must be finalized")
        if plant.num_positions() != plant.num_velocities():
            raise ValueError(
                "PlantTaskMaps: the plant has joints with nq ≠ nv (e.g. quaternion floating "
                "joints); RMPflow here needs q̇ = v"
            )
        self.plant = plant
        self.nv = plant.num_velocities()
        self.origin_frames: list[Frame] = []
        self.axis_frames: list[tuple[Frame, int]] = []
        self.control_points: list[ControlPoint] = []
        self.obstacles: list[Obstacle] = []
        self.joints: list[tuple[str, int]] = []  # (name, velocity index)
        self._distance_fns: list = []
        self._plan: _Plan | None = None
        #: Whether the control points have perceived-distance spaces
        #: (:meth:`add_perceived_obstacles`).
        self.perceived_obstacles = False

    # ---- registration -------------------------------------------------------------------
    def frame(self, name: str) -> Frame:
        """Returns the plant frame named ``name``.

        Raises:
            ValueError: listing the plant's frame names if there is none or several.
        """
        plant = self.plant
        frames = [plant.get_frame(FrameIndex(i)) for i in range(plant.num_frames())]
        matches = [f for f in frames if f.name() == name]
        if len(matches) == 1:
            return matches[0]
        names = sorted({f.name() for f in frames})
        if not matches:
            raise ValueError(f"no frame named {name!r} in the plant; valid frames: {names}")
        raise ValueError(f"frame name {name!r} is ambiguous ({len(matches)} frames)")

    def add_frame_origin(self, frame_name: str) -> int:
        """Adds the origin space of a frame; returns its index among origins."""
        self.origin_frames.append(self.frame(frame_name))
        return len(self.origin_frames) - 1

    def add_frame_axis(self, frame_name: str, axis: str) -> int:
        """Adds the space of one axis (``"x"``, ``"y"`` or ``"z"``) of a frame; returns its index.

        Raises:
            ValueError: for an unknown axis name.
        """
        if axis not in _AXES:
            raise ValueError(f"unknown axis {axis!r}; valid: {list(_AXES)}")
        self.axis_frames.append((self.frame(frame_name), _AXES[axis]))
        return len(self.axis_frames) - 1

    def add_control_points(self, points: list[ControlPoint]) -> None:
        """Adds control points (spheres fixed on bodies).

        Raises:
            ValueError: naming an unknown body (listing valid ones) or a negative radius.
        """
        plant = self.plant
        body_names = sorted(
            {plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())}
        )
        for point in points:
            if point.radius < 0 or not np.isfinite(point.radius):
                raise ValueError(f"control point on {point.body!r}: radius must be ≥ 0")
            try:
                self._body(point)
            except RuntimeError as error:
                raise ValueError(
                    f"control point body {point.body!r} is not in the plant ({error}); "
                    f"valid bodies: {body_names}"
                ) from None
        self.control_points.extend(points)

    def _body(self, point: ControlPoint):
        if point.model_instance is None:
            return self.plant.GetBodyByName(point.body)
        instance = self.plant.GetModelInstanceByName(point.model_instance)
        return self.plant.GetBodyByName(point.body, instance)

    def add_obstacle(self, obstacle: Obstacle) -> int:
        """Adds an obstacle; returns its index (the order of the obstacle-pose input)."""
        if any(o.name == obstacle.name for o in self.obstacles):
            raise ValueError(f"an obstacle named {obstacle.name!r} exists already")
        self._distance_fns.append(from_drake_shape(obstacle.shape))
        self.obstacles.append(obstacle)
        return len(self.obstacles) - 1

    def add_joints(self, joint_names: list[str] | None = None) -> list[str]:
        """Adds joint-coordinate spaces (all 1-DOF joints when ``joint_names`` is None).

        Returns:
            The names of the joints added.

        Raises:
            ValueError: naming an unknown joint (listing valid ones) or a multi-DOF joint.
        """
        plant = self.plant
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        one_dof = {j.name(): j for j in joints if j.num_velocities() == 1}
        names = list(one_dof) if joint_names is None else list(joint_names)
        for name in names:
            if name not in one_dof:
                raise ValueError(
                    f"no 1-DOF joint named {name!r} in the plant; valid joints: {sorted(one_dof)}"
                )
            self.joints.append((name, one_dof[name].velocity_start()))
        return names

    def add_perceived_obstacles(self) -> None:
        """Adds one perceived-distance space per control point (module docstring).

        The distances are evaluated by :meth:`perceived_distances` with the representation
        of the current camera frame (:class:`~rmp_drake.drake.systems.RmpKinematics` reads
        it from its ``perceived_obstacles`` input, as ``"perceived_distance"``).
        """
        self.perceived_obstacles = True

    def perceived_distances(self, points: TaskSpaceBatch, field) -> TaskSpaceBatch:
        """``s = φ(p_WC) − r_C`` of every control point to a perceived world.

        Args:
            points: The control points' space (``compute(...)["point"]``).
            field: A distance representation
                (:class:`~rmp_drake.drake.distance_field.PointSetDistance` or
                :class:`~rmp_drake.drake.distance_field.GridDistance`).
        """
        radii = self._current_plan().radii
        return TaskSpaceBatch(
            *perceived_distance_space(points.y, points.yd, points.J, points.Jdot_v, radii, field)
        )

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Position limits ``(lower, upper)`` of the registered joints, from the plant."""
        lower, upper = self.plant.GetPositionLowerLimits(), self.plant.GetPositionUpperLimits()
        idx = [i for _, i in self.joints]
        return lower[idx], upper[idx]

    # ---- evaluation ---------------------------------------------------------------------
    def _plan_key(self) -> tuple:
        # The registration lists only grow, so their lengths identify the registrations.
        return (
            len(self.origin_frames),
            len(self.axis_frames),
            len(self.control_points),
            len(self.obstacles),
            len(self.joints),
        )

    def _make_plan(self) -> _Plan:
        """Precomputes the bodies, masks, item offsets and constant outputs."""
        plant, nv = self.plant, self.nv
        # Bodies welded together move as one: a point or frame on a welded body is
        # evaluated on its carrier (the body reached through weld joints toward the
        # root), with its offset mapped by the constant pose X_CB. Fewer bodies, fewer
        # Drake calls.
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        welded_to = {
            int(joint.child_body().index()): joint.parent_body()
            for joint in joints
            if joint.num_velocities() == 0
        }
        default_context = plant.CreateDefaultContext()
        bodies, body_of = [], {}

        def slot(body) -> int:
            index = int(body.index())
            if index not in body_of:
                body_of[index] = len(bodies)
                bodies.append(body)
            return body_of[index]

        def carrier(body) -> tuple[int, RigidTransform]:
            """The slot of ``body``'s carrier C and ``X_CB``."""
            C = body
            while int(C.index()) in welded_to:
                C = welded_to[int(C.index())]
            X_WC = C.EvalPoseInWorld(default_context)
            return slot(C), X_WC.InvertAndCompose(body.EvalPoseInWorld(default_context))

        vector_body, offsets = [], []  # offsets [p; 1] or [u; 0] in the carrier's frame
        for point in self.control_points:
            u, X_CB = carrier(self._body(point))
            vector_body.append(u)
            offsets.append([*(X_CB @ np.asarray(point.p_BC, dtype=float)), 1.0])
        for frame in self.origin_frames:
            u, X_CB = carrier(frame.body())
            vector_body.append(u)
            offsets.append([*(X_CB @ frame.GetFixedPoseInBodyFrame()).translation(), 1.0])
        P = len(vector_body)
        for frame, i in self.axis_frames:
            u, X_CB = carrier(frame.body())
            vector_body.append(u)
            offsets.append(
                [*(X_CB @ frame.GetFixedPoseInBodyFrame()).rotation().matrix()[:, i], 0.0]
            )
        N = len(vector_body)
        carriers = list(bodies)

        # affected[j]: the bodies joint j moves (topology, not a numerical test).
        affected = {
            int(j.index()): {int(b) for b in plant.GetBodiesKinematicallyAffectedBy([j.index()])}
            for j in joints
            if j.num_velocities() > 0
        }
        used = {int(b.index()) for b in carriers}
        moving = [j for j in joints if j.num_velocities() > 0 and affected[int(j.index())] & used]
        analytic = all(
            j.type_name() in _ANALYTIC_JOINTS
            and int(j.child_body().index()) in affected[int(j.index())]
            and int(j.parent_body().index()) not in affected[int(j.index())]
            for j in moving
        )
        # Analytic path: each moving joint's origin (a point) and axis (a direction),
        # fixed in its child body (a moving body, so its own carrier).
        revolute, prismatic = np.zeros((nv, 1)), np.zeros((nv, 1))
        joint_child = np.full(nv, -1)
        joint_items = [(0, [0.0, 0.0, 0.0, 1.0])] * nv, [(0, [0.0, 0.0, 0.0, 0.0])] * nv
        if analytic:
            for joint in moving:
                i = joint.velocity_start()
                X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
                if joint.type_name() == "revolute":
                    axis, revolute[i] = joint.revolute_axis(), 1.0
                else:
                    axis, prismatic[i] = joint.translation_axis(), 1.0
                joint_child[i] = slot(joint.child_body())
                joint_items[0][i] = (joint_child[i], [*X_BM.translation(), 1.0])
                joint_items[1][i] = (joint_child[i], [*(X_BM.rotation().matrix() @ axis), 0.0])

        # body_masks[u, i] = 1 iff velocity i moves body u.
        body_masks = np.zeros((len(bodies), nv))
        for joint in joints:
            if joint.num_velocities() == 0:
                continue
            columns = slice(joint.velocity_start(), joint.velocity_start() + joint.num_velocities())
            for u, body in enumerate(bodies):
                if int(body.index()) in affected[int(joint.index())]:
                    body_masks[u, columns] = 1.0
        vector_body = np.array(vector_body, dtype=int)
        vector_masks = body_masks[vector_body]
        child_masks = np.where(joint_child[:, None] >= 0, body_masks[joint_child], 0.0)

        # General path: representatives, greedily the bodies moved by the most velocities,
        # until every velocity that moves some used body is covered; each gives its new
        # columns of S.
        representatives, column_owner = [], []
        if not analytic:
            covered = np.zeros(nv, dtype=bool)
            for u in np.argsort(-body_masks.sum(axis=1), kind="stable"):
                new = (body_masks[u] > 0) & ~covered
                if np.any(new):
                    representatives.append((int(u), bodies[int(u)].body_frame()))
                    column_owner.append(new[None, :])
                    covered |= new

        item_body = np.array(
            list(vector_body)
            + ([b for b, _ in joint_items[0] + joint_items[1]] if analytic else []),
            dtype=int,
        )
        item_offsets = offsets + (
            [o for _, o in joint_items[0] + joint_items[1]] if analytic else []
        )
        poses = [o.X_WO for o in self.obstacles]
        obstacle_set = None
        if self.obstacles:  # default poses validated once, here
            obstacle_set = ObstacleSet(
                self._distance_fns,
                np.array([X.rotation().matrix() for X in poses]),
                np.array([X.translation() for X in poses]),
            )
        joint_index = np.array([i for _, i in self.joints], dtype=int)
        Kj = joint_index.size
        joint_J = np.zeros((Kj, 1, nv))
        joint_J[np.arange(Kj), 0, joint_index] = 1.0
        all_revolute = bool(np.all(revolute == 1.0))
        return _Plan(
            key=self._plan_key(),
            analytic=analytic,
            bodies=bodies,
            num_points=P,
            num_vectors=N,
            item_body=item_body,
            item_offsets=np.array(item_offsets, dtype=float).reshape(-1, 4, 1),
            is_point=np.array([[1.0]] * P + [[0.0]] * (N - P)).reshape(N, 1),
            vector_masks=vector_masks,
            vector_masks3=vector_masks[:, None, :].copy(),
            child_masks=child_masks,
            revolute=None if all_revolute else revolute,
            prismatic=None if all_revolute else prismatic,
            body_masks=body_masks,
            vector_body=vector_body,
            body_indices=[int(b.index()) for b in bodies],
            representatives=representatives,
            column_owner=column_owner[1:],
            obstacle_set=obstacle_set,
            radii=np.array([p.radius for p in self.control_points], dtype=float),
            joint_index=joint_index,
            joint_J=_read_only(joint_J),
            joint_bias=_read_only(np.zeros((Kj, 1))),
            eye=_read_only(np.eye(nv)[None]),
            configuration_bias=_read_only(np.zeros((1, nv))),
            zero_vdot=np.zeros(nv),
        )

    def _current_plan(self) -> _Plan:
        plan = self._plan
        if plan is None or plan.key != self._plan_key():
            plan = self._plan = self._make_plan()
        return plan

    def _items(self, context, plan: _Plan) -> tuple[np.ndarray, np.ndarray]:
        """The posed bodies' poses ``X_WB`` ``(U, 3, 4)`` and every item in world ``(Nt, 3)``.

        Points map to ``p_WB + R_WB p_B``, directions to ``R_WB u_B``: one product of the
        gathered ``[R_WB | p_WB]`` with the items' ``[offset; 1 or 0]``.
        """
        plant = self.plant
        X = np.array([plant.EvalBodyPoseInWorld(context, b).GetAsMatrix34() for b in plan.bodies])
        return X, np.matmul(X[plan.item_body], plan.item_offsets)[:, :, 0]

    def _analytic_twists(self, items: np.ndarray, plan: _Plan, v: np.ndarray):
        """``S`` and the vectors' body quantities from the joint axes (module docstring).

        Returns:
            ``(S (nv, 6), B (N, 12))``: the columns ``(ω_i, v0_i)``, and per vector its
            body's ``(α_B, ω_B, A0_B, V0_B)`` (bias acceleration and twist interleaved so
            that ``(α_B, ω_B)`` are adjacent).
        """
        N, nv = plan.num_vectors, self.nv
        origin, axis = items[N : N + nv], items[N + nv :]
        if plan.revolute is None:  # all revolute: S_i = (â_i, o_i × â_i)
            S = np.concatenate([axis, _cross(origin, axis)], axis=1)
        else:  # revolute (â_i, o_i × â_i), prismatic (0, â_i), others 0
            rev = plan.revolute
            S = np.concatenate(
                [rev * axis, rev * _cross(origin, axis) + plan.prismatic * axis], axis=1
            )
        Sv = S * v[:, None]
        V_child = plan.child_masks @ Sv  # each joint's child body twist V_C
        # Ṡ_i = V_C ×̂ S_i, from the outer products in one product.
        Sdot = (V_child[:, :, None] * S[:, None, :]).reshape(nv, 36) @ _SPATIAL_CROSS
        Sdot_v = Sdot * v[:, None]
        columns = [Sdot_v[:, :3], Sv[:, :3], Sdot_v[:, 3:], Sv[:, 3:]]
        return S, plan.vector_masks @ np.concatenate(columns, axis=1)

    def _general_twists(self, context, X: np.ndarray, plan: _Plan, v: np.ndarray):
        """:meth:`_analytic_twists` from Drake's spatial Jacobians and accelerations."""
        plant, world, nv = self.plant, self.plant.world_frame(), self.nv
        R_WB, p_WB = X[:, :, :3], X[:, :, 3]
        # One spatial Jacobian per representative, at the point of the body that is at the
        # world origin now (p_BP = −R_WBᵀ p_WB): its columns are (ω_i; v0_i).
        columns = np.zeros((6, nv))
        for k, (u, frame) in enumerate(plan.representatives):
            p_BP = -(p_WB[u] @ R_WB[u])
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, frame, p_BP, world, world
            )
            if k == 0:
                columns = J
            else:  # only the columns no earlier representative gave
                np.copyto(columns, J, where=plan.column_owner[k - 1])
        S = columns.T.copy()
        V_B = plan.body_masks @ (S * v[:, None])  # (U, 6): (ω_B, V0_B)
        # Drake's bias accelerations (α_B, a_Bo) of the body origins; at the world origin
        # A0_B = a_Bo − α_B × p_WBo − ω_B × v_Bo with v_Bo = V0_B + ω_B × p_WBo.
        accelerations = plant.CalcSpatialAccelerationsFromVdot(context, plan.zero_vdot)
        A_B = np.array([accelerations[i].get_coeffs() for i in plan.body_indices])
        w_B = V_B[:, :3]
        v_Bo = V_B[:, 3:] + _cross(w_B, p_WB)
        A0_B = A_B[:, 3:] - _cross(A_B[:, :3], p_WB) - _cross(w_B, v_Bo)
        bodies = np.concatenate([A_B[:, :3], w_B, A0_B, V_B[:, 3:]], axis=1)
        return S, bodies[plan.vector_body]

    def _vector_spaces(self, context, plan: _Plan, v: np.ndarray) -> TaskSpaceBatch:
        """Every point (``y = p_WC``) and direction (``y = u``) as a 3-D space.

        With the body quantities of the module docstring and ``π = 1`` for points, ``0``
        for directions: ``J[:, i] = m_Bi (π v0_i + ω_i × y)``, ``ẏ = J v`` and
        ``J̇v = π A0_B + α_B × y + ω_B × ẏ``. ``J`` is one product: ``[y, π]`` times the
        rows ``T[c] = ω × e_c`` (``c = x, y, z``) and ``T[3] = v0`` of every column.
        """
        X, items = self._items(context, plan)
        if plan.analytic:
            S, B = self._analytic_twists(items, plan, v)
        else:
            S, B = self._general_twists(context, X, plan, v)
        N, nv, pi = plan.num_vectors, self.nv, plan.is_point
        y = items[:N]
        T = (_TWIST_ROWS @ S.T).reshape(4, 3 * nv)
        J = (np.concatenate([y, pi], axis=1) @ T).reshape(N, 3, nv)
        J *= plan.vector_masks3
        yd = (J.reshape(3 * N, nv) @ v).reshape(N, 3)
        # α × y + ω × ẏ from the outer products of (α, ω) and (y, ẏ), in one product.
        outer = B[:, :6, None] * np.concatenate([y, yd], axis=1)[:, None, :]
        bias = outer.reshape(N, 36) @ _BIAS_CROSS
        bias += pi * B[:, 6:9]
        return TaskSpaceBatch(y, yd, J, bias)

    def compute(
        self, context, X_WO: list[RigidTransform] | None = None
    ) -> dict[str, TaskSpaceBatch]:
        """Evaluates every registered space at the plant context's state.

        Args:
            context: The plant's context (its positions and velocities are used).
            X_WO: Obstacle poses in registration order (default: their default poses).

        Returns:
            A dict with keys ``"origin"``, ``"axis"``, ``"point"`` (control-point
            positions ``p_WC``), ``"distance"``, ``"joint"``, ``"configuration"`` (only
            the kinds that have instances, plus configuration).
            The constant arrays (the joint and configuration Jacobians and their zero
            biases) are shared between calls and read-only.

        Raises:
            ValueError: if ``X_WO`` does not have one pose per obstacle.
        """
        plant = self.plant
        return self._compute(
            context, plant.GetPositions(context), plant.GetVelocities(context), X_WO
        )

    def _compute(self, context, q: np.ndarray, v: np.ndarray, X_WO) -> dict[str, TaskSpaceBatch]:
        """:meth:`compute` with the context's ``q`` and ``v`` given."""
        plan = self._current_plan()
        out: dict[str, TaskSpaceBatch] = {}
        C, P = len(self.control_points), plan.num_points
        if plan.num_vectors:
            vectors = self._vector_spaces(context, plan, v)

            def rows(k: slice) -> TaskSpaceBatch:
                return TaskSpaceBatch(vectors.y[k], vectors.yd[k], vectors.J[k], vectors.Jdot_v[k])

            if self.origin_frames:
                out["origin"] = rows(slice(C, P))
            if self.axis_frames:
                out["axis"] = rows(slice(P, None))
            if C:
                out["point"] = rows(slice(0, C))
            if C and self.obstacles:
                out["distance"] = self._distances(plan, out["point"], X_WO)
        if self.joints:
            idx = plan.joint_index
            out["joint"] = TaskSpaceBatch(
                q[idx][:, None], v[idx][:, None], plan.joint_J, plan.joint_bias
            )
        out["configuration"] = TaskSpaceBatch(q[None], v[None], plan.eye, plan.configuration_bias)
        return out

    def control_point_kinematics(self, context) -> TaskSpaceBatch:
        """Positions, velocities, Jacobians and bias accelerations of every control point."""
        plan = self._current_plan()
        C = len(self.control_points)
        if C == 0:
            return TaskSpaceBatch(
                np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, self.nv)), np.zeros((0, 3))
            )
        vectors = self._vector_spaces(context, plan, self.plant.GetVelocities(context))
        return TaskSpaceBatch(vectors.y[:C], vectors.yd[:C], vectors.J[:C], vectors.Jdot_v[:C])

    def _distances(self, plan: _Plan, points: TaskSpaceBatch, X_WO) -> TaskSpaceBatch:
        """``s = φ_O(p_WC) − r_C`` for every (control point, obstacle) pair."""
        R_WO = p_WO = None  # the registered poses
        if X_WO is not None:
            if len(X_WO) != len(self.obstacles):
                raise ValueError(f"expected {len(self.obstacles)} obstacle poses, got {len(X_WO)}")
            R_WO = np.array([X.rotation().matrix() for X in X_WO])
            p_WO = np.array([X.translation() for X in X_WO])
        # (C, O) pairs; curvature = ṗ_WCᵀ ∇²φ ṗ_WC.
        phi, grad, curvature = plan.obstacle_set.distance_and_curvature(
            points.y, points.yd, R_WO, p_WO
        )
        C, O = phi.shape
        # Instance order: point major (k = c·O + o). J = ∇φᵀ J_WC, ṡ = ∇φ·ṗ_WC,
        # J̇v = ∇φ·J̇v_WC + ṗ_WCᵀ ∇²φ ṗ_WC.
        J = np.matmul(grad, points.J).reshape(C * O, 1, self.nv)
        yd = np.matmul(grad, points.yd[:, :, None]).reshape(C * O, 1)
        bias = np.matmul(grad, points.Jdot_v[:, :, None]).reshape(C * O, 1)
        bias += curvature.reshape(C * O, 1)
        y = (phi - plan.radii[:, None]).reshape(C * O, 1)
        return TaskSpaceBatch(y, yd, J, bias)
