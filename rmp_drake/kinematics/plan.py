"""The precomputed evaluation plan of :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps`
and the batched forward kinematics of its points and directions.

:func:`make_plan` turns the registrations
(:class:`~rmp_drake.kinematics.registrations.Registrations`: control points, frame origins
and axes, obstacles, pairs, joints, the root) into an :class:`EvaluationPlan`: the bodies to pose,
their velocity masks, every item's offset and the constant outputs. The plan then
evaluates every point and direction as a 3-D space (:meth:`EvaluationPlan.vector_spaces`)
from the bodies' poses.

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
(tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.kinematics.registrations import Registrations

#: The evaluated points and directions of one call: ``(y, ẏ, J, J̇v)``, ``N`` rows.
Vectors = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: ``_LEVI[3i + j, k] = ε_ijk``: ``(a × b)_k = Σ_ij a_i b_j ε_ijk`` as one matrix product
#: of the outer products (see :func:`_cross`).
_LEVI = np.zeros((9, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI[3 * _i + _j, _k], _LEVI[3 * _j + _i, _k] = 1.0, -1.0
#: ``(12, 6)``: maps a twist ``(ω, v0)`` to the rows ``T`` of :meth:`EvaluationPlan.vector_spaces`:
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
#: Joint types of the analytic path (module docstring).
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


#: Most entries of the products of every posed body's pose with every item that
#: :meth:`EvaluationPlan.world_items` forms in one 2-D product (beyond: one small product per item).
#: One 2-D product and a gather cost ~2 µs against ~10 µs for the YuMi's 78 stacked 3×4
#: by 4×1 products (measured); the all-pairs product grows as bodies × items.
ITEM_PRODUCT_MAX_ENTRIES = 1 << 16


def _item_products(item_body: np.ndarray, offsets: np.ndarray, num_bodies: int) -> dict:
    """``item_columns`` and ``item_entries`` of :class:`EvaluationPlan` (both ``None`` beyond
    :data:`ITEM_PRODUCT_MAX_ENTRIES`).

    Item ``k`` in world is rows ``3b..3b+2`` of column ``k`` of ``X (3U, 4) @ offsets.T``
    with ``b`` its body's slot: the flat indices ``(3b + c)·Nt + k`` for ``c = 0, 1, 2``.
    """
    Nt = item_body.size
    if 3 * num_bodies * Nt > ITEM_PRODUCT_MAX_ENTRIES:
        return dict(item_columns=None, item_entries=None)
    rows = 3 * item_body[:, None] + np.arange(3)[None, :]  # (Nt, 3)
    entries = rows * Nt + np.arange(Nt)[:, None]
    return dict(item_columns=np.ascontiguousarray(offsets.T), item_entries=entries)


@dataclass
class EvaluationPlan:
    """What :meth:`~rmp_drake.kinematics.task_maps.PlantTaskMaps.compute` evaluates,
    precomputed from the registrations (:func:`make_plan`).

    *Vectors* are, in this order, the control points, the origin frames' origins (both
    *points*, ``P`` of them) and the registered frame axes (*directions*), ``N`` in all,
    each fixed in one of the posed bodies. *Items* are the vectors followed, on the
    analytic path, by the joints' origins and axes (one of each per velocity).
    """

    key: tuple
    analytic: bool  # revolute/prismatic joints: S from the joint axes (module docstring)
    nv: int  # the plant's velocities
    bodies: list  # the bodies whose poses are evaluated (U)
    num_points: int  # P
    num_vectors: int  # N
    item_body: np.ndarray  # (Nt,): body slot of each item
    item_offsets: np.ndarray  # (Nt, 4, 1): [offset in the body frame; 1 point / 0 direction]
    # (4, Nt) offsets and, per item coordinate, its entry in the (3U, Nt) products of
    # every body's [R_WB | p_WB] with every item (None: the items one by one, see world_items).
    item_columns: np.ndarray | None
    item_entries: np.ndarray | None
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
    # Control-point pairs (the "pair_distance" kind):
    pair_a: np.ndarray  # (Kp,): the first control point of each pair
    pair_b: np.ndarray  # (Kp,): the second
    pair_radii: np.ndarray  # (Kp, 1): r_a + r_b
    # Root (None: every velocity):
    root: np.ndarray | None  # (nr,) root velocity indices
    joint_index: np.ndarray  # (Kj,): velocity index of each joint space
    joint_J: np.ndarray  # (Kj, 1, nv), read-only
    joint_bias: np.ndarray  # (Kj, 1), read-only
    eye: np.ndarray  # (1, nv, nv), read-only
    configuration_bias: np.ndarray  # (1, nv), read-only
    zero_vdot: np.ndarray  # (nv,)

    def world_items(self, plant: MultibodyPlant, context) -> tuple[np.ndarray, np.ndarray]:
        """The posed bodies' poses ``X_WB`` ``(U, 3, 4)`` and every item in world ``(Nt, 3)``.

        Points map to ``p_WB + R_WB p_B``, directions to ``R_WB u_B``: one product of the
        gathered ``[R_WB | p_WB]`` with the items' ``[offset; 1 or 0]``.
        """
        X = np.array([plant.EvalBodyPoseInWorld(context, b).GetAsMatrix34() for b in self.bodies])
        if self.item_entries is not None:  # one 2-D product, then each item's own entries
            products = X.reshape(-1, 4) @ self.item_columns
            return X, products.ravel()[self.item_entries]
        return X, np.matmul(X[self.item_body], self.item_offsets)[:, :, 0]

    def _analytic_twists(self, items: np.ndarray, v: np.ndarray):
        """``S`` and the vectors' body quantities from the joint axes (module docstring).

        Returns:
            ``(S (nv, 6), B (N, 12))``: the columns ``(ω_i, v0_i)``, and per vector its
            body's ``(α_B, ω_B, A0_B, V0_B)`` (bias acceleration and twist interleaved so
            that ``(α_B, ω_B)`` are adjacent).
        """
        N, nv = self.num_vectors, self.nv
        origin, axis = items[N : N + nv], items[N + nv :]
        if self.revolute is None:  # all revolute: S_i = (â_i, o_i × â_i)
            S = np.concatenate([axis, _cross(origin, axis)], axis=1)
        else:  # revolute (â_i, o_i × â_i), prismatic (0, â_i), others 0
            rev = self.revolute
            S = np.concatenate(
                [rev * axis, rev * _cross(origin, axis) + self.prismatic * axis], axis=1
            )
        Sv = S * v[:, None]
        V_child = self.child_masks @ Sv  # each joint's child body twist V_C
        # Ṡ_i = V_C ×̂ S_i, from the outer products in one product.
        Sdot = (V_child[:, :, None] * S[:, None, :]).reshape(nv, 36) @ _SPATIAL_CROSS
        Sdot_v = Sdot * v[:, None]
        columns = [Sdot_v[:, :3], Sv[:, :3], Sdot_v[:, 3:], Sv[:, 3:]]
        return S, self.vector_masks @ np.concatenate(columns, axis=1)

    def _general_twists(self, plant: MultibodyPlant, context, X: np.ndarray, v: np.ndarray):
        """:meth:`_analytic_twists` from Drake's spatial Jacobians and accelerations."""
        world, nv = plant.world_frame(), self.nv
        R_WB, p_WB = X[:, :, :3], X[:, :, 3]
        # One spatial Jacobian per representative, at the point of the body that is at the
        # world origin now (p_BP = −R_WBᵀ p_WB): its columns are (ω_i; v0_i).
        columns = np.zeros((6, nv))
        for k, (u, frame) in enumerate(self.representatives):
            p_BP = -(p_WB[u] @ R_WB[u])
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, frame, p_BP, world, world
            )
            if k == 0:
                columns = J
            else:  # only the columns no earlier representative gave
                np.copyto(columns, J, where=self.column_owner[k - 1])
        S = columns.T.copy()
        V_B = self.body_masks @ (S * v[:, None])  # (U, 6): (ω_B, V0_B)
        # Drake's bias accelerations (α_B, a_Bo) of the body origins; at the world origin
        # A0_B = a_Bo − α_B × p_WBo − ω_B × v_Bo with v_Bo = V0_B + ω_B × p_WBo.
        accelerations = plant.CalcSpatialAccelerationsFromVdot(context, self.zero_vdot)
        A_B = np.array([accelerations[i].get_coeffs() for i in self.body_indices])
        w_B = V_B[:, :3]
        v_Bo = V_B[:, 3:] + _cross(w_B, p_WB)
        A0_B = A_B[:, 3:] - _cross(A_B[:, :3], p_WB) - _cross(w_B, v_Bo)
        bodies = np.concatenate([A_B[:, :3], w_B, A0_B, V_B[:, 3:]], axis=1)
        return S, bodies[self.vector_body]

    def vector_spaces(self, plant: MultibodyPlant, context, v: np.ndarray) -> Vectors:
        """Every point (``y = p_WC``) and direction (``y = u``) as a 3-D space.

        With the body quantities of the module docstring and ``π = 1`` for points, ``0``
        for directions: ``J[:, i] = m_Bi (π v0_i + ω_i × y)``, ``ẏ = J v`` and
        ``J̇v = π A0_B + α_B × y + ω_B × ẏ``. ``J`` is one product: ``[y, π]`` times the
        rows ``T[c] = ω × e_c`` (``c = x, y, z``) and ``T[3] = v0`` of every column.

        Args:
            plant: The plan's plant.
            context: Its context (the bodies' poses are read from it).
            v: The plant's velocities.

        Returns:
            ``(y (N, 3), ẏ (N, 3), J (N, 3, nr), J̇v (N, 3))``, the rows in the order of
            the vectors (control points, frame origins, frame axes).
        """
        X, items = self.world_items(plant, context)
        if self.analytic:
            S, B = self._analytic_twists(items, v)
        else:
            S, B = self._general_twists(plant, context, X, v)
        N, nv, pi = self.num_vectors, self.nv, self.is_point
        y = items[:N]
        T = (_TWIST_ROWS @ S.T).reshape(4, 3 * nv)
        J = (np.concatenate([y, pi], axis=1) @ T).reshape(N, 3, nv)
        J *= self.vector_masks3
        yd = (J.reshape(3 * N, nv) @ v).reshape(N, 3)
        # α × y + ω × ẏ from the outer products of (α, ω) and (y, ẏ), in one product.
        outer = B[:, :6, None] * np.concatenate([y, yd], axis=1)[:, None, :]
        bias = outer.reshape(N, 36) @ _BIAS_CROSS
        bias += pi * B[:, 6:9]
        if self.root is not None:  # ẏ and J̇v include the external motion; J the root's columns
            J = J[:, :, self.root]
        return y, yd, J, bias


class _PosedBodies:
    """The bodies a plan poses, each with its slot (its row in the plan's arrays).

    Bodies welded together move as one: a point or frame on a welded body is evaluated
    on its *carrier* (the body reached through weld joints toward the root), with its
    offset mapped by the constant pose ``X_CB``. Fewer bodies, fewer Drake calls.
    """

    def __init__(self, plant: MultibodyPlant, joints: list) -> None:
        self._welded_to = {
            int(joint.child_body().index()): joint.parent_body()
            for joint in joints
            if joint.num_velocities() == 0
        }
        self._context = plant.CreateDefaultContext()
        #: The posed bodies in slot order.
        self.bodies: list = []
        self._slot_of: dict[int, int] = {}

    def slot(self, body) -> int:
        """``body``'s slot (a new one the first time)."""
        index = int(body.index())
        if index not in self._slot_of:
            self._slot_of[index] = len(self.bodies)
            self.bodies.append(body)
        return self._slot_of[index]

    def carrier(self, body) -> tuple[int, RigidTransform]:
        """The slot of ``body``'s carrier C and ``X_CB``."""
        C = body
        while int(C.index()) in self._welded_to:
            C = self._welded_to[int(C.index())]
        X_WC = C.EvalPoseInWorld(self._context)
        return self.slot(C), X_WC.InvertAndCompose(body.EvalPoseInWorld(self._context))


def _vector_offsets(
    registrations: Registrations, posed: _PosedBodies
) -> tuple[list[int], list[list[float]], int]:
    """Each vector's carrier slot and its offset ``[p; 1]`` (a point) or ``[u; 0]`` (a
    direction) in the carrier's frame, in vector order, and the number of points ``P``."""
    reg = registrations
    vector_body, offsets = [], []
    for point in reg.control_points:
        u, X_CB = posed.carrier(reg.control_point_body(point))
        vector_body.append(u)
        offsets.append([*(X_CB @ np.asarray(point.p_BC, dtype=float)), 1.0])
    for frame in reg.origin_frames:
        u, X_CB = posed.carrier(frame.body())
        vector_body.append(u)
        offsets.append([*(X_CB @ frame.GetFixedPoseInBodyFrame()).translation(), 1.0])
    P = len(vector_body)
    for frame, i in reg.axis_frames:
        u, X_CB = posed.carrier(frame.body())
        vector_body.append(u)
        offsets.append([*(X_CB @ frame.GetFixedPoseInBodyFrame()).rotation().matrix()[:, i], 0.0])
    return vector_body, offsets, P


def _affected_bodies(plant: MultibodyPlant, joints: list) -> dict[int, set[int]]:
    """Per joint with velocities, the indices of the bodies it moves (from the topology,
    not a numerical test)."""
    return {
        int(j.index()): {int(b) for b in plant.GetBodiesKinematicallyAffectedBy([j.index()])}
        for j in joints
        if j.num_velocities() > 0
    }


def _is_analytic(moving: list, affected: dict[int, set[int]]) -> bool:
    """Whether the analytic path applies (module docstring): every moving joint is
    revolute or prismatic and moves its child body but not its parent body."""
    return all(
        j.type_name() in _ANALYTIC_JOINTS
        and int(j.child_body().index()) in affected[int(j.index())]
        and int(j.parent_body().index()) not in affected[int(j.index())]
        for j in moving
    )


def _joint_items(moving: list, nv: int, posed: _PosedBodies):
    """The analytic path's joint items: each moving joint's origin (a point) and axis (a
    direction), fixed in its child body (a moving body, so its own carrier).

    Returns:
        ``(revolute (nv, 1), prismatic (nv, 1), joint_child (nv,), items)``: the
        velocity-type indicators, the child body's slot per velocity (−1: none), and the
        ``nv`` origins then the ``nv`` axes as ``(slot, offset)``.
    """
    revolute, prismatic = np.zeros((nv, 1)), np.zeros((nv, 1))
    joint_child = np.full(nv, -1)
    origins, axes = [(0, [0.0, 0.0, 0.0, 1.0])] * nv, [(0, [0.0, 0.0, 0.0, 0.0])] * nv
    for joint in moving:
        i = joint.velocity_start()
        X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        if joint.type_name() == "revolute":
            axis, revolute[i] = joint.revolute_axis(), 1.0
        else:
            axis, prismatic[i] = joint.translation_axis(), 1.0
        joint_child[i] = posed.slot(joint.child_body())
        origins[i] = (joint_child[i], [*X_BM.translation(), 1.0])
        axes[i] = (joint_child[i], [*(X_BM.rotation().matrix() @ axis), 0.0])
    return revolute, prismatic, joint_child, origins + axes


def _body_masks(joints: list, bodies: list, affected: dict[int, set[int]], nv: int) -> np.ndarray:
    """``(U, nv)``: ``[u, i] = 1`` iff velocity ``i`` moves posed body ``u``."""
    body_masks = np.zeros((len(bodies), nv))
    for joint in joints:
        if joint.num_velocities() == 0:
            continue
        columns = slice(joint.velocity_start(), joint.velocity_start() + joint.num_velocities())
        for u, body in enumerate(bodies):
            if int(body.index()) in affected[int(joint.index())]:
                body_masks[u, columns] = 1.0
    return body_masks


def _child_masks(body_masks: np.ndarray, joint_child: np.ndarray) -> np.ndarray:
    """``(nv, nv)``: each velocity's joint child body's row of ``body_masks`` (zeros for a
    velocity without one, ``joint_child < 0``; all zeros when no body is posed)."""
    child_masks = np.zeros((joint_child.size, body_masks.shape[1]))
    has_child = joint_child >= 0
    child_masks[has_child] = body_masks[joint_child[has_child]]
    return child_masks


def _representatives(body_masks: np.ndarray, bodies: list) -> tuple[list, list[np.ndarray]]:
    """The general path's representatives: greedily the bodies moved by the most
    velocities, until every velocity that moves some posed body is covered; each gives
    its new columns of ``S``.

    Returns:
        ``(representatives, column_owner)``: ``(slot, body frame)`` of each, and its new
        columns as a ``(1, nv)`` mask.
    """
    representatives, column_owner = [], []
    covered = np.zeros(body_masks.shape[1], dtype=bool)
    for u in np.argsort(-body_masks.sum(axis=1), kind="stable"):
        new = (body_masks[u] > 0) & ~covered
        if np.any(new):
            representatives.append((int(u), bodies[int(u)].body_frame()))
            column_owner.append(new[None, :])
            covered |= new
    return representatives, column_owner


def _obstacle_set(registrations: Registrations) -> ObstacleSet | None:
    """The obstacles' distances at their default poses (validated once, here), or
    ``None`` without obstacles."""
    reg = registrations
    if not reg.obstacles:
        return None
    poses = [o.X_WO for o in reg.obstacles]
    return ObstacleSet(
        reg.distance_functions,
        np.array([X.rotation().matrix() for X in poses]),
        np.array([X.translation() for X in poses]),
    )


def _joint_jacobians(registrations: Registrations) -> tuple[np.ndarray, np.ndarray]:
    """The joint spaces' velocity indices ``(Kj,)`` and Jacobians ``(Kj, 1, nr)``: each a
    root joint (``add_joints`` checks), its column in the root."""
    reg = registrations
    joint_index = np.array([i for _, i in reg.joints], dtype=int)
    Kj = joint_index.size
    column = joint_index if reg.root is None else np.searchsorted(reg.root, joint_index)
    joint_J = np.zeros((Kj, 1, reg.nr))
    joint_J[np.arange(Kj), 0, column] = 1.0
    return joint_index, joint_J


def make_plan(registrations: Registrations) -> EvaluationPlan:
    """Precomputes the bodies, masks, item offsets and constant outputs of the
    registrations (their order: the vectors' carriers, then the joints' child bodies)."""
    reg = registrations
    plant, nv, nr = reg.plant, reg.nv, reg.nr
    joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
    posed = _PosedBodies(plant, joints)
    vector_body, offsets, P = _vector_offsets(reg, posed)
    N = len(vector_body)
    affected = _affected_bodies(plant, joints)
    used = {int(b.index()) for b in posed.bodies}  # the vectors' carriers
    moving = [j for j in joints if j.num_velocities() > 0 and affected[int(j.index())] & used]
    analytic = _is_analytic(moving, affected)
    revolute, prismatic, joint_child, joint_items = _joint_items(
        moving if analytic else [], nv, posed
    )
    bodies = posed.bodies
    body_masks = _body_masks(joints, bodies, affected, nv)
    vector_body = np.array(vector_body, dtype=int)
    vector_masks = body_masks[vector_body]
    representatives, column_owner = ([], []) if analytic else _representatives(body_masks, bodies)
    item_body = np.array(
        list(vector_body) + ([b for b, _ in joint_items] if analytic else []), dtype=int
    )
    item_offsets = np.array(
        offsets + ([o for _, o in joint_items] if analytic else []), dtype=float
    ).reshape(-1, 4)
    joint_index, joint_J = _joint_jacobians(reg)
    radii = np.array([p.radius for p in reg.control_points], dtype=float)
    a, b = np.array(reg.point_pairs, dtype=int).reshape(-1, 2).T
    all_revolute = bool(np.all(revolute == 1.0))
    return EvaluationPlan(
        key=reg.key(),
        analytic=analytic,
        nv=nv,
        bodies=bodies,
        num_points=P,
        num_vectors=N,
        item_body=item_body,
        item_offsets=item_offsets.reshape(-1, 4, 1),
        **_item_products(item_body, item_offsets, len(bodies)),
        is_point=np.array([[1.0]] * P + [[0.0]] * (N - P)).reshape(N, 1),
        vector_masks=vector_masks,
        vector_masks3=vector_masks[:, None, :].copy(),
        child_masks=_child_masks(body_masks, joint_child),
        revolute=None if all_revolute else revolute,
        prismatic=None if all_revolute else prismatic,
        body_masks=body_masks,
        vector_body=vector_body,
        body_indices=[int(b.index()) for b in bodies],
        representatives=representatives,
        column_owner=column_owner[1:],
        obstacle_set=_obstacle_set(reg),
        radii=radii,
        pair_a=a,
        pair_b=b,
        pair_radii=(radii[a] + radii[b])[:, None],
        root=reg.root,
        joint_index=joint_index,
        joint_J=_read_only(joint_J),
        joint_bias=_read_only(np.zeros((joint_index.size, 1))),
        eye=_read_only(np.eye(nr)[None]),
        configuration_bias=_read_only(np.zeros((1, nr))),
        zero_vdot=np.zeros(nv),
    )
