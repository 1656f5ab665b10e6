"""Task maps from a MultibodyPlant: frame origins and axes, control points, their signed
distances to obstacles, and joint coordinates — each kind vectorized.

Everything is computed from one plant context in one pass (:meth:`PlantTaskMaps.compute`),
so every leaf of a kind shares the same kinematics. Conventions: the root space is the
plant's generalized velocity ``v`` (``JacobianWrtVariable.kV``), and ``q̇ = v`` is required
(no quaternion floating joints), so ``q̈ = v̇``. Names follow Drake's monogram notation:
``p_WC`` is the position of control point C in world W, ``J_WC`` its translational
Jacobian, ``Jdot_v_WC`` its bias acceleration ``J̇v``.

Spaces (each a :class:`TaskSpaceBatch` of ``K`` instances, ``J`` of shape ``(K, m, nv)``):

- frame origin ``p_WF`` (m = 3): ``J = J_v_WF``, ``J̇v = a_bias_WF``;
- frame axis ``a = R_WF e_i`` (m = 3): ``ȧ = ω × a`` so ``J = −[a]× J_ω_WF`` and
  ``J̇v = α_bias × a + ω × (ω × a)``;
- control-point distance ``s = φ_O(p_WC) − r_C`` (m = 1): ``J = ∇φᵀ J_WC`` and
  ``J̇v = ∇φ·J̇v_WC + ṗ_WCᵀ ∇²φ ṗ_WC``. Obstacles are treated as static at their current
  pose (their velocity does not enter ṡ);
- control-point position ``p_WC`` (m = 3): ``J = J_WC``, ``J̇v`` its bias acceleration
  (the spaces of the operational-space baselines' obstacle controllers);
- joint coordinate ``q_i`` (m = 1): ``J = e_iᵀ``, ``J̇v = 0``;
- configuration ``q`` itself (m = nv, one instance): ``J = I``.

Evaluation (few Drake calls, the rest vectorized). Every frame and control point is a
point ``C`` or a direction fixed in some body ``B``, so everything derives from per-body
quantities:

- Jacobians: column ``i`` of a spatial Jacobian, taken at a point fixed at the world
  origin, is the twist ``(ω_i, v0_i)`` that ``v_i`` gives the whole subtree outboard of
  its mobilizer, the same for every body of that subtree. So one
  ``CalcJacobianSpatialVelocity`` per *representative* body (a set of bodies whose
  ancestors cover every used body's) gives all of them: for ``C`` on ``B``,
  ``J_v_WC[:, i] = m_Bi (v0_i + ω_i × p_WC)`` and ``J_ω_WB[:, i] = m_Bi ω_i``, with
  ``m_Bi = 1`` iff mobilizer ``i`` is inboard of ``B`` (from the plant's topology);
- bias accelerations: one ``CalcSpatialAccelerationsFromVdot(v̇ = 0)`` gives every
  body's ``(α_bias, a_bias_Bo)``; for ``r = p_WC − p_WBo`` (rigid-body kinematics)
  ``a_bias_WC = a_bias_Bo + α_bias × r + ω × (ω × r)``;
- obstacle distances: one call per shape type for all (point, obstacle) pairs
  (:class:`~rmp_drake.drake.obstacle_distance.ObstacleSet`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, FrameIndex, JacobianWrtVariable

from rmp_drake.drake.obstacle_distance import ObstacleSet, from_drake_shape

_AXES = {"x": 0, "y": 1, "z": 2}


def _cross_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise ``a × b`` of ``(3, N)`` arrays (component-major: contiguous rows).

    Without ``np.cross``'s axis handling, which dominates for a few dozen vectors.
    """
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _read_only(array: np.ndarray) -> np.ndarray:
    """``array`` marked read-only: constant outputs are shared between steps."""
    array.flags.writeable = False
    return array


@dataclass
class _Plan:
    """What :meth:`PlantTaskMaps.compute` evaluates, precomputed from the registrations.

    "Vectors" are, in this order, the control points, the origin frames' origins (both
    *points*, ``P`` of them) and the registered frame axes (*directions*): each fixed in
    one of the used bodies (carriers, see :meth:`PlantTaskMaps._make_plan`).
    """

    key: tuple
    bodies: list  # the used bodies
    body_indices: list[int]  # their BodyIndex, to read the per-body accelerations
    masks: np.ndarray  # (U, nv): 1 where the velocity moves the body (mobilizer inboard)
    representatives: list[int]  # bodies (slots) whose spatial Jacobians give every column
    representative_frames: list  # their body frames
    column_owner: list[np.ndarray]  # per representative after the first: (1, nv) its columns
    num_points: int  # P
    vector_body: np.ndarray  # (N,): body slot of each vector
    offsets_T: np.ndarray  # (1, 3, N): each point / direction in its body frame
    vector_masks: np.ndarray  # (N, 1, nv): masks[vector_body]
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
        """Precomputes the body masks, representatives and constant outputs."""
        plant, nv = self.plant, self.nv
        # Bodies welded together move as one: a point or frame on a welded body is
        # evaluated on its carrier (the body reached through weld joints toward the
        # root), with its offset mapped by the constant pose X_CB. Fewer bodies, fewer
        # Drake calls.
        welded_to = {
            int(joint.child_body().index()): joint.parent_body()
            for joint in (plant.get_joint(j) for j in plant.GetJointIndices())
            if joint.num_velocities() == 0
        }
        default_context = plant.CreateDefaultContext()
        bodies, body_of = [], {}

        def carrier(body) -> tuple[int, RigidTransform]:
            """The slot of ``body``'s carrier C and ``X_CB``."""
            C = body
            while int(C.index()) in welded_to:
                C = welded_to[int(C.index())]
            index = int(C.index())
            if index not in body_of:
                body_of[index] = len(bodies)
                bodies.append(C)
            X_WC = C.EvalPoseInWorld(default_context)
            return body_of[index], X_WC.InvertAndCompose(body.EvalPoseInWorld(default_context))

        point_body, p_BC = [], []  # offsets in the carrier's frame
        for point in self.control_points:
            slot, X_CB = carrier(self._body(point))
            point_body.append(slot)
            p_BC.append(X_CB @ np.asarray(point.p_BC, dtype=float))
        for frame in self.origin_frames:
            slot, X_CB = carrier(frame.body())
            point_body.append(slot)
            p_BC.append((X_CB @ frame.GetFixedPoseInBodyFrame()).translation())
        axis_body, u_B = [], []
        for frame, i in self.axis_frames:
            slot, X_CB = carrier(frame.body())
            axis_body.append(slot)
            u_B.append((X_CB @ frame.GetFixedPoseInBodyFrame()).rotation().matrix()[:, i])

        # masks[u, i] = 1 iff velocity i moves body u (topology, not a numerical test).
        masks = np.zeros((len(bodies), nv))
        for joint_index in plant.GetJointIndices():
            joint = plant.get_joint(joint_index)
            if joint.num_velocities() == 0:
                continue
            affected = {int(b) for b in plant.GetBodiesKinematicallyAffectedBy([joint_index])}
            columns = slice(joint.velocity_start(), joint.velocity_start() + joint.num_velocities())
            for u, body in enumerate(bodies):
                if int(body.index()) in affected:
                    masks[u, columns] = 1.0
        # Representatives: greedily, the bodies moved by the most velocities, until every
        # velocity that moves some used body is covered; each gives its new columns.
        representatives, column_owner = [], []
        covered = np.zeros(nv, dtype=bool)
        for u in np.argsort(-masks.sum(axis=1), kind="stable"):
            new = (masks[u] > 0) & ~covered
            if np.any(new):
                representatives.append(int(u))
                column_owner.append(new[None, :])
                covered |= new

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
        vector_body = np.array(point_body + axis_body, dtype=int)
        return _Plan(
            key=self._plan_key(),
            bodies=bodies,
            body_indices=[int(b.index()) for b in bodies],
            masks=masks,
            representatives=representatives,
            representative_frames=[bodies[u].body_frame() for u in representatives],
            column_owner=column_owner[1:],
            num_points=len(point_body),
            vector_body=vector_body,
            offsets_T=np.array(p_BC + u_B, dtype=float).reshape(-1, 3).T[None].copy(),
            vector_masks=masks[vector_body][:, None, :],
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

    def _body_kinematics(self, context, plan: _Plan, v: np.ndarray):
        """Per-body quantities of the used bodies, and the shared Jacobian columns.

        Returns:
            ``(R_WB (U, 3, 3), p_WB (U, 3), w (3, U), alpha (3, U), a_Bo (3, U), Jw (3, nv),
            Jv0 (3, nv))``: poses, angular velocities, bias accelerations (angular, and of
            the body origins; component-major), and the columns ``ω_i``, ``v0_i`` of the
            spatial Jacobian at the world origin (module docstring).
        """
        plant, world = self.plant, self.plant.world_frame()
        X = np.array([plant.EvalBodyPoseInWorld(context, b).GetAsMatrix34() for b in plan.bodies])
        R_WB, p_WB = X[:, :, :3], X[:, :, 3]
        # One spatial Jacobian per representative, at the point of the body that is at the
        # world origin now (p_BP = −R_WBᵀ p_WB): its columns are (ω_i; v0_i).
        columns = np.zeros((6, self.nv))
        reps = zip(plan.representatives, plan.representative_frames, strict=True)
        for k, (u, frame) in enumerate(reps):
            p_BP = -(p_WB[u] @ R_WB[u])
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, frame, p_BP, world, world
            )
            if k == 0:
                columns = J
            else:  # only the columns no earlier representative gave
                np.copyto(columns, J, where=plan.column_owner[k - 1])
        Jw, Jv0 = columns[:3], columns[3:]
        w = (Jw * v) @ plan.masks.T  # ω_B = Σ_i m_Bi ω_i v_i, (3, U)
        # Bias accelerations of every body (A_WB with v̇ = 0), for the used ones.
        A = plant.CalcSpatialAccelerationsFromVdot(context, plan.zero_vdot)
        A_used = np.array([A[i].get_coeffs() for i in plan.body_indices]).reshape(-1, 6).T
        return R_WB, p_WB, w, A_used[:3], A_used[3:], Jw, Jv0

    def _vectors(self, plan: _Plan, body, v: np.ndarray) -> TaskSpaceBatch:
        """Every point (``y = p_WC``) and direction (``y = a``) as a 3-D space.

        For a point C on B, with ``r = p_WC − p_WBo``: ``J[:, i] = m_Bi (v0_i + ω_i × p_WC)``
        and ``J̇v = a_bias_Bo + α × r + ω × (ω × r)``. For a direction ``a`` fixed in B
        (``ȧ = ω × a``): ``J[:, i] = m_Bi ω_i × a`` (i.e. ``−[a]× J_ω``) and
        ``J̇v = α × a + ω × (ω × a)``. ``ω × (ω × r) = ω (ω·r) − r ‖ω‖²``. Computed
        component-major (``(3, N)``), where the rows are contiguous.
        """
        R_WB, p_WB, w_WB, alpha_WB, a_Bo, Jw, Jv0 = body
        b, P = plan.vector_body, plan.num_points
        # r = R_WB × offset, (3, N): R_WB's entries gathered per vector, (3, 3, N).
        R_rows = R_WB.reshape(-1, 9).T[:, b].reshape(3, 3, -1)
        r = (R_rows * plan.offsets_T).sum(axis=1)
        y = r.copy()  # points: p_WC = p_WBo + r; directions: a = r
        y[:, :P] += p_WB[b[:P]].T
        # ω_i × y = −[y]× ω_i: all columns at once as [−y]× J_ω (one product).
        S = np.zeros((b.size, 3, 3))
        S[:, 0, 1], S[:, 0, 2] = y[2], -y[1]
        S[:, 1, 0], S[:, 1, 2] = -y[2], y[0]
        S[:, 2, 0], S[:, 2, 1] = y[1], -y[0]
        J = np.matmul(S, Jw)
        J[:P] += Jv0  # v0_i for points
        J *= plan.vector_masks
        w, alpha = w_WB[:, b], alpha_WB[:, b]
        bias = (
            _cross_columns(alpha, r)
            + w * np.einsum("in,in->n", w, r)
            - r * np.einsum("in,in->n", w, w)
        )
        bias[:, :P] += a_Bo[:, b[:P]]
        return TaskSpaceBatch(y.T, J @ v, J, bias.T)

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
        if plan.vector_body.size:
            vectors = self._vectors(plan, self._body_kinematics(context, plan, v), v)

            def rows(k: slice) -> TaskSpaceBatch:
                return TaskSpaceBatch(vectors.y[k], vectors.yd[k], vectors.J[k], vectors.Jdot_v[k])

            if self.origin_frames:
                out["origin"] = rows(slice(C, P))
            if self.axis_frames:
                out["axis"] = rows(slice(P, None))
            if C:
                out["point"] = rows(slice(0, C))
            if C and self.obstacles:
                out["distance"] = self._distances(plan, out["point"], v, X_WO)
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
        v = self.plant.GetVelocities(context)
        C = len(self.control_points)
        if C == 0:
            return TaskSpaceBatch(
                np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, self.nv)), np.zeros((0, 3))
            )
        vectors = self._vectors(plan, self._body_kinematics(context, plan, v), v)
        return TaskSpaceBatch(vectors.y[:C], vectors.yd[:C], vectors.J[:C], vectors.Jdot_v[:C])

    def _distances(self, plan: _Plan, points: TaskSpaceBatch, v, X_WO) -> TaskSpaceBatch:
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
        y = phi - plan.radii[:, None]
        J = np.matmul(grad, points.J)  # (C, O, nv): ∇φᵀ J_WC
        # J̇v = ∇φ·J̇v_WC + ṗ_WCᵀ ∇²φ ṗ_WC.
        b = np.matmul(grad, points.Jdot_v[:, :, None])[:, :, 0] + curvature
        # Instance order: control point major, obstacle minor (k = c·O + o).
        J = J.reshape(C * O, 1, self.nv)
        return TaskSpaceBatch(y.reshape(C * O, 1), J @ v, J, b.reshape(C * O, 1))
