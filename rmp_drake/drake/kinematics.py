"""Task maps from a MultibodyPlant: frame origins and axes, control points, their signed
distances to obstacles and to each other, and joint coordinates — each kind vectorized.

Everything is computed from one plant context in one pass (:meth:`PlantTaskMaps.compute`),
so every leaf of a kind shares the same kinematics. Conventions: the root space is the
plant's generalized velocity ``v`` (``JacobianWrtVariable.kV``), and ``q̇ = v`` is required
(no quaternion floating joints), so ``q̈ = v̇``. Names follow Drake's monogram notation:
``p_WC`` is the position of control point C in world W, ``J_WC`` its translational
Jacobian, ``Jdot_v_WC`` its bias acceleration ``J̇v``. The formulas are those of
docs/math.md §1 (task maps) written out for rigid bodies.

Spaces (each a :class:`TaskSpaceBatch` of ``K`` instances, ``J`` of shape ``(K, m, nr)``,
``nr`` the root dimension, ``nv`` by default):

- frame origin ``p_WF`` (m = 3): ``J = J_v_WF``, ``J̇v = a_bias_WF``;
- frame axis ``a = R_WF e_i`` (m = 3): ``ȧ = ω × a`` so ``J = −[a]× J_ω_WF`` and
  ``J̇v = α_bias × a + ω × (ω × a)``;
- control-point distance ``s = φ_O(p_WC) − r_C`` (m = 1) to an obstacle O posed at
  ``X_WO`` and moving with the spatial velocity ``V_WO = (ω_O, v_O)`` (zero for a static
  one): with ``u = ṗ_WC − v_O − ω_O × (p_WC − p_WO)`` the point's velocity relative to
  the obstacle-fixed point at C, ``ṡ = ∇φ·u``, ``J = ∇φᵀ J_WC`` and
  ``J̇v = ∇φ·(J̇v_WC − ω_O × (ṗ_WC − v_O) − ω_O × u) + uᵀ ∇²φ u`` (docs/math.md §1.6; the
  obstacle's spatial acceleration is taken as zero: it is not an input);
- control-point pair distance ``s = ‖d‖ − r_a − r_b``, ``d = p_WA − p_WB``, between two
  control points (robot against robot, m = 1): with ``n̂ = d/‖d‖``, ``J = n̂ᵀ(J_WA − J_WB)``,
  ``ṡ = n̂·ḋ`` and ``J̇v = n̂·(J̇v_WA − J̇v_WB) + (‖ḋ‖² − (n̂·ḋ)²)/‖d‖`` (the last term is
  ``ḋᵀ (dn̂/dd) ḋ``, the rate of ``n̂``; docs/math.md §1.7);
- control-point position ``p_WC`` (m = 3): ``J = J_WC``, ``J̇v`` its bias acceleration
  (the spaces of the operational-space baselines' obstacle controllers);
- perceived distance ``s = φ(p_WC) − r_C`` (m = 1, one per control point) to a world seen
  by cameras, ``φ`` from a distance representation given at evaluation
  (:mod:`rmp_drake.drake.distance_field`; :meth:`PlantTaskMaps.perceived_distances`), static
  between camera frames: the same ``J`` and ``J̇v`` as an obstacle distance;
- joint coordinate ``q_i`` (m = 1): ``J = e_iᵀ``, ``J̇v = 0``;
- configuration ``q`` itself (m = nv, one instance): ``J = I``.

**Root.** By default the root is every velocity of the plant. With ``root_joints`` it is
the velocities of those joints only (a subtree controller, e.g. one arm of a dual-arm
robot): the other velocities are *external* — their motion still enters every ``ẏ`` and
``J̇v`` (the other arm's control points move like obstacles), but the Jacobians keep
only the root's columns, the joint spaces must be root joints and the configuration
space is the root's coordinates (docs/math.md §1.8).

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
pairs (:class:`~rmp_drake.drake.obstacle_set.ObstacleSet`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, FrameIndex, JacobianWrtVariable

from rmp_drake.drake.active_sets import ActiveDistances
from rmp_drake.drake.distance_field import perceived_distance_space
from rmp_drake.drake.distance_spaces import obstacle_distance_space, pair_distance_space
from rmp_drake.drake.obstacle_distance import from_drake_shape
from rmp_drake.drake.obstacle_set import ObstacleSet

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


#: Most entries of the products of every posed body's pose with every item that
#: :meth:`PlantTaskMaps._items` forms in one 2-D product (beyond: one small product per item).
#: One 2-D product and a gather cost ~2 µs against ~10 µs for the YuMi's 78 stacked 3×4
#: by 4×1 products (measured); the all-pairs product grows as bodies × items.
ITEM_PRODUCT_MAX_ENTRIES = 1 << 16


def _item_products(item_body: np.ndarray, offsets: np.ndarray, num_bodies: int) -> dict:
    """``item_columns`` and ``item_entries`` of :class:`_Plan` (both ``None`` beyond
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
    # (4, Nt) offsets and, per item coordinate, its entry in the (3U, Nt) products of
    # every body's [R_WB | p_WB] with every item (None: the items one by one, see _items).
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


@dataclass
class TaskSpaceBatch:
    """``K`` instances of one kind of task space at the current state.

    Attributes:
        y: Coordinates, ``(K, m)``.
        yd: Velocities ``J v``, ``(K, m)``.
        J: Jacobians with respect to ``v``, ``(K, m, nv)``.
        Jdot_v: Bias accelerations ``J̇v``, ``(K, m)``.
        instances: ``None`` when the rows are every instance of the kind, in order; else
            which instances the rows are, ``(K,)`` increasing (an active set:
            :meth:`PlantTaskMaps.compute` with ``active_only``).
    """

    y: np.ndarray
    yd: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    instances: np.ndarray | None = None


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
        root_joints: Names of the joints whose velocities form the root (default: every
            velocity; see the module docstring, "Root").

    Raises:
        ValueError: if the plant is not finalized, has joints with ``nq ≠ nv``, or a root
            joint is unknown (listing the valid ones), repeated, or has no velocity.
    """

    def __init__(self, plant: MultibodyPlant, root_joints: list[str] | None = None) -> None:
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
        self.point_pairs: list[tuple[int, int]] = []  # (a, b) control-point indices
        self._distance_fns: list = []
        self._plan: _Plan | None = None
        #: Per distance kind, the cut-off of each instance (set_active_cutoffs), and the
        #: ActiveDistances built from them for the current plan.
        self._cutoffs: dict[str, np.ndarray] = {}
        self._active: tuple[tuple, ActiveDistances] | None = None
        #: Whether the control points have perceived-distance spaces
        #: (:meth:`add_perceived_obstacles`).
        self.perceived_obstacles = False
        #: Root velocity indices (increasing), or ``None``: every velocity.
        self.root: np.ndarray | None = None
        if root_joints is not None:
            self.root = self._root_velocities(list(root_joints))
        #: Root dimension.
        self.nr = self.nv if self.root is None else int(self.root.size)

    def _root_velocities(self, names: list[str]) -> np.ndarray:
        plant = self.plant
        joints = {plant.get_joint(j).name(): plant.get_joint(j) for j in plant.GetJointIndices()}
        moving = sorted(n for n, j in joints.items() if j.num_velocities() > 0)
        if not names:
            raise ValueError("PlantTaskMaps: root_joints is empty")
        if len(set(names)) != len(names):
            raise ValueError(f"PlantTaskMaps: root_joints has repeated names: {names}")
        indices = []
        for name in names:
            joint = joints.get(name)
            if joint is None or joint.num_velocities() == 0:
                raise ValueError(
                    f"root joint {name!r} is not a joint with velocities of the plant; "
                    f"valid joints: {moving}"
                )
            if joint.position_start() != joint.velocity_start():
                raise ValueError(f"root joint {name!r}: its positions and velocities differ")
            start = joint.velocity_start()
            indices += range(start, start + joint.num_velocities())
        return np.array(sorted(indices), dtype=int)

    def external_velocities(self) -> np.ndarray:
        """The velocity indices outside the root, increasing (empty for a full root)."""
        if self.root is None:
            return np.zeros(0, dtype=int)
        return np.setdiff1d(np.arange(self.nv), self.root)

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

    def add_point_pairs(self, pairs: list[tuple[int, int]]) -> int:
        """Adds distance spaces between pairs of registered control points.

        Each pair ``(a, b)`` gives ``s = ‖p_WA − p_WB‖ − r_a − r_b`` (the
        ``"pair_distance"`` kind, module docstring), in registration order.

        Returns:
            The index of the first pair added.

        Raises:
            ValueError: naming a pair whose indices are not registered control points or
                are equal.
        """
        C = len(self.control_points)
        start = len(self.point_pairs)
        checked = []
        for pair in pairs:
            a, b = (int(i) for i in pair)
            if not (0 <= a < C and 0 <= b < C) or a == b:
                raise ValueError(
                    f"control-point pair {tuple(pair)}: needs two different indices in "
                    f"[0, {C}) (the registered control points)"
                )
            checked.append((a, b))
        self.point_pairs.extend(checked)
        return start

    def add_joints(self, joint_names: list[str] | None = None) -> list[str]:
        """Adds joint-coordinate spaces (all 1-DOF root joints when ``joint_names`` is None).

        Returns:
            The names of the joints added.

        Raises:
            ValueError: naming an unknown joint (listing valid ones), a multi-DOF joint or
                a joint outside the root; nothing is added then.
        """
        plant = self.plant
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        in_root = (
            (lambda j: True) if self.root is None else (lambda j: j.velocity_start() in self.root)
        )
        one_dof = {j.name(): j for j in joints if j.num_velocities() == 1 and in_root(j)}
        names = list(one_dof) if joint_names is None else list(joint_names)
        for name in names:
            if name not in one_dof:
                where = "in the plant" if self.root is None else "in the root"
                raise ValueError(
                    f"no 1-DOF joint named {name!r} {where}; valid joints: {sorted(one_dof)}"
                )
        self.joints.extend((name, one_dof[name].velocity_start()) for name in names)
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

    def points_moved_by_root(self) -> np.ndarray:
        """Per control point, whether some root velocity moves it (from the topology)."""
        C = len(self.control_points)
        masks = self._current_plan().vector_masks[:C]
        if self.root is not None:
            masks = masks[:, self.root]
        return np.any(masks > 0, axis=1)

    def set_active_cutoffs(self, kind: str, cutoffs: np.ndarray) -> None:
        """Declares where the instances of a distance kind stop mattering, for active sets.

        :meth:`compute` with ``active_only=True`` then evaluates instance ``i`` of ``kind``
        only when a lower bound cannot place its distance at or beyond ``cutoffs[i]``
        (:mod:`rmp_drake.drake.active_sets`): ``+inf`` keeps it always, ``−inf`` never
        (no leaf reads it). :class:`~rmp_drake.drake.builder.RmpFlowBuilder` sets them from
        its leaves' :meth:`~rmp_drake.core.leaves.base.LeafRmp.vanishes_beyond`.

        Args:
            kind: ``"distance"`` or ``"pair_distance"``.
            cutoffs: One value per instance of the kind (m), no NaN.

        Raises:
            ValueError: for another kind, a wrong number of values, or a NaN.
        """
        sizes = {
            "distance": len(self.control_points) * len(self.obstacles),
            "pair_distance": len(self.point_pairs),
        }
        if kind not in sizes:
            raise ValueError(f"active sets are for the kinds {list(sizes)}; got {kind!r}")
        cutoffs = np.array(cutoffs, dtype=float)
        if cutoffs.shape != (sizes[kind],) or np.isnan(cutoffs).any():
            raise ValueError(
                f"{kind}: cutoffs must be {sizes[kind]} values (one per instance), no NaN; "
                f"got shape {cutoffs.shape}"
            )
        self._cutoffs[kind] = cutoffs
        self._active = None

    def active_cutoffs(self, kind: str) -> np.ndarray | None:
        """The cut-offs :meth:`set_active_cutoffs` gave ``kind`` (read-only), or ``None``."""
        cutoffs = self._cutoffs.get(kind)
        return None if cutoffs is None else _read_only(cutoffs.copy())

    def _active_distances(self, plan: _Plan) -> ActiveDistances:
        """The :class:`ActiveDistances` of the current registrations and cut-offs
        (instances without a declared cut-off are always active)."""
        cached = self._active
        if cached is not None and cached[0] == plan.key:
            return cached[1]
        sizes = (plan.radii.size * len(self.obstacles), plan.pair_a.size)
        cutoffs = [
            self._cutoffs.get(kind, np.full(size, np.inf))
            for kind, size in zip(("distance", "pair_distance"), sizes, strict=True)
        ]
        if any(c.size != size for c, size in zip(cutoffs, sizes, strict=True)):
            raise RuntimeError(
                "PlantTaskMaps: instances were registered after set_active_cutoffs; set the "
                "cut-offs again"
            )
        active = ActiveDistances(
            plan.radii,
            len(self.obstacles),
            cutoffs[0],
            plan.pair_a,
            plan.pair_b,
            plan.pair_radii,
            cutoffs[1],
        )
        self._active = (plan.key, active)
        return active

    # ---- evaluation ---------------------------------------------------------------------
    def _plan_key(self) -> tuple:
        # The registration lists only grow, so their lengths identify the registrations.
        return (
            len(self.origin_frames),
            len(self.axis_frames),
            len(self.control_points),
            len(self.obstacles),
            len(self.joints),
            len(self.point_pairs),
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
        nr, root = self.nr, self.root
        # Joint spaces are root joints (add_joints checks): their column in the root.
        column = joint_index if root is None else np.searchsorted(root, joint_index)
        joint_J = np.zeros((Kj, 1, nr))
        joint_J[np.arange(Kj), 0, column] = 1.0
        radii = np.array([p.radius for p in self.control_points], dtype=float)
        a, b = np.array(self.point_pairs, dtype=int).reshape(-1, 2).T
        pair_radii = (radii[a] + radii[b])[:, None]
        all_revolute = bool(np.all(revolute == 1.0))
        return _Plan(
            key=self._plan_key(),
            analytic=analytic,
            bodies=bodies,
            num_points=P,
            num_vectors=N,
            item_body=item_body,
            item_offsets=np.array(item_offsets, dtype=float).reshape(-1, 4, 1),
            **_item_products(
                item_body, np.array(item_offsets, dtype=float).reshape(-1, 4), len(bodies)
            ),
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
            radii=radii,
            pair_a=a,
            pair_b=b,
            pair_radii=pair_radii,
            root=root,
            joint_index=joint_index,
            joint_J=_read_only(joint_J),
            joint_bias=_read_only(np.zeros((Kj, 1))),
            eye=_read_only(np.eye(nr)[None]),
            configuration_bias=_read_only(np.zeros((1, nr))),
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
        if plan.item_entries is not None:  # one 2-D product, then each item's own entries
            products = X.reshape(-1, 4) @ plan.item_columns
            return X, products.ravel()[plan.item_entries]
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
        if plan.root is not None:  # ẏ and J̇v include the external motion; J the root's columns
            J = J[:, :, plan.root]
        return TaskSpaceBatch(y, yd, J, bias)

    def compute(
        self,
        context,
        X_WO: list[RigidTransform] | None = None,
        V_WO: list[SpatialVelocity] | None = None,
        *,
        active_only: bool = False,
    ) -> dict[str, TaskSpaceBatch]:
        """Evaluates every registered space at the plant context's state.

        Args:
            context: The plant's context (its positions and velocities are used).
            X_WO: Obstacle poses in registration order (default: their default poses).
            V_WO: Obstacle spatial velocities in world (angular velocity and the velocity
                of the obstacle frame's origin), in registration order (default: static).
            active_only: Give the distance kinds (``"distance"``, ``"pair_distance"``) as
                active sets: only the instances a lower bound cannot place beyond their
                cut-offs (:meth:`set_active_cutoffs`), with their ``instances``.

        Returns:
            A dict with keys ``"origin"``, ``"axis"``, ``"point"`` (control-point
            positions ``p_WC``), ``"distance"``, ``"pair_distance"``, ``"joint"``,
            ``"configuration"`` (only the kinds that have instances, plus configuration).
            Jacobians have the root's ``nr`` columns. The constant arrays (the joint and
            configuration Jacobians and their zero biases) are shared between calls and
            read-only.

        Raises:
            ValueError: if ``X_WO`` or ``V_WO`` does not have one entry per obstacle.
        """
        plant = self.plant
        return self._compute(
            context,
            plant.GetPositions(context),
            plant.GetVelocities(context),
            X_WO,
            V_WO,
            active_only=active_only,
        )

    def _compute(
        self, context, q: np.ndarray, v: np.ndarray, X_WO, V_WO=None, active_only: bool = False
    ) -> dict[str, TaskSpaceBatch]:
        """:meth:`compute` with the context's (full) ``q`` and ``v`` given."""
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
            active = self._active_distances(plan) if active_only else None
            if C and self.obstacles:
                out["distance"] = self._distances(plan, out["point"], X_WO, V_WO, active)
            if self.point_pairs:
                out["pair_distance"] = self._pair_distances(plan, out["point"], active)
        if self.joints:
            idx = plan.joint_index
            out["joint"] = TaskSpaceBatch(
                q[idx][:, None], v[idx][:, None], plan.joint_J, plan.joint_bias
            )
        if plan.root is not None:
            q, v = q[plan.root], v[plan.root]
        out["configuration"] = TaskSpaceBatch(q[None], v[None], plan.eye, plan.configuration_bias)
        return out

    def point_positions_and_distances(self, context) -> tuple[np.ndarray, np.ndarray]:
        """The control points' positions and obstacle distances only, at the registered
        obstacle poses: :meth:`compute`'s ``"point"`` ``y`` ``(C, 3)`` and ``"distance"``
        ``y`` as ``(C, O)``, the same values, without Jacobians, velocities or biases (a
        configuration sampler's query: a fraction of :meth:`compute`'s cost)."""
        plan = self._current_plan()
        C, O = len(self.control_points), len(self.obstacles)
        if C == 0:
            return np.zeros((0, 3)), np.zeros((0, O))
        y = self._items(context, plan)[1][:C]
        if O == 0:
            return y, np.zeros((C, 0))
        # The distance values do not depend on the velocity (zero here).
        phi, _, _ = plan.obstacle_set.distance_and_curvature(y, np.zeros_like(y))
        return y, phi - plan.radii[:, None]

    def control_point_kinematics(self, context) -> TaskSpaceBatch:
        """Positions, velocities, Jacobians (root columns) and bias accelerations of every
        control point."""
        plan = self._current_plan()
        C = len(self.control_points)
        if C == 0:
            return TaskSpaceBatch(
                np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, self.nr)), np.zeros((0, 3))
            )
        vectors = self._vector_spaces(context, plan, self.plant.GetVelocities(context))
        return TaskSpaceBatch(vectors.y[:C], vectors.yd[:C], vectors.J[:C], vectors.Jdot_v[:C])

    def _obstacle_arrays(self, X_WO, V_WO):
        """``(R_WO, p_WO, w_WO, v_WO)`` from the pose and velocity lists (``None``: default
        poses / static)."""
        O = len(self.obstacles)
        R_WO = p_WO = w_WO = v_WO = None  # the registered poses; static
        if X_WO is not None:
            if len(X_WO) != O:
                raise ValueError(f"expected {O} obstacle poses, got {len(X_WO)}")
            R_WO = np.array([X.rotation().matrix() for X in X_WO])
            p_WO = np.array([X.translation() for X in X_WO])
        if V_WO is not None:
            if len(V_WO) != O:
                raise ValueError(f"expected {O} obstacle velocities, got {len(V_WO)}")
            V = np.array([V.get_coeffs() for V in V_WO], dtype=float).reshape(O, 6)
            if not np.all(np.isfinite(V)):
                o = int(np.argwhere(~np.isfinite(V))[0, 0])
                raise ValueError(
                    f"obstacle {self.obstacles[o].name!r}: non-finite spatial velocity {V[o]}"
                )
            if np.any(V):
                w_WO, v_WO = V[:, :3], V[:, 3:]
                if p_WO is None:
                    R_WO, p_WO = self._current_plan().obstacle_set.default_poses
        return R_WO, p_WO, w_WO, v_WO

    def _distances(
        self, plan: _Plan, points: TaskSpaceBatch, X_WO, V_WO=None, active=None
    ) -> TaskSpaceBatch:
        """``s = φ_O(p_WC) − r_C`` for every (control point, obstacle) pair
        (:func:`~rmp_drake.drake.distance_spaces.obstacle_distance_space`), or the active
        ones (``active``: :class:`~rmp_drake.drake.active_sets.ActiveDistances`)."""
        poses_and_velocities = self._obstacle_arrays(X_WO, V_WO)
        if active is not None:
            space, instances = active.obstacle_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.obstacle_set,
                *poses_and_velocities,
            )
            return TaskSpaceBatch(*space, instances)
        return TaskSpaceBatch(
            *obstacle_distance_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.radii,
                plan.obstacle_set,
                *poses_and_velocities,
            )
        )

    def _pair_distances(self, plan: _Plan, points: TaskSpaceBatch, active=None) -> TaskSpaceBatch:
        """``s = ‖p_WA − p_WB‖ − r_a − r_b`` for every registered control-point pair
        (:func:`~rmp_drake.drake.distance_spaces.pair_distance_space`), or the active ones."""
        if active is not None:
            space, instances = active.pair_space(points.y, points.yd, points.J, points.Jdot_v)
            return TaskSpaceBatch(*space, instances)
        return TaskSpaceBatch(
            *pair_distance_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.pair_a,
                plan.pair_b,
                plan.pair_radii,
            )
        )
