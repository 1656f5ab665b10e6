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
  (:mod:`rmp_drake.geometry.point_set_distance`; :meth:`PlantTaskMaps.perceived_distances`), static
  between camera frames: the same ``J`` and ``J̇v`` as an obstacle distance;
- joint coordinate ``q_i`` (m = 1): ``J = e_iᵀ``, ``J̇v = 0``;
- configuration ``q`` itself (m = nv, one instance): ``J = I``.

**Root.** By default the root is every velocity of the plant. With ``root_joints`` it is
the velocities of those joints only (a subtree controller, e.g. one arm of a dual-arm
robot): the other velocities are *external* — their motion still enters every ``ẏ`` and
``J̇v`` (the other arm's control points move like obstacles), but the Jacobians keep
only the root's columns, the joint spaces must be root joints and the configuration
space is the root's coordinates (docs/math.md §1.8).

Evaluation (:mod:`rmp_drake.kinematics.plan`): the registrations
(:class:`~rmp_drake.kinematics.registrations.Registrations`) are precomputed once into an
evaluation plan; each step is one Drake call per body (its cached pose
``X_WB``) and one vectorized numpy pass for every point and direction. The distance kinds
are assembled from the control points' space by :mod:`rmp_drake.kinematics.distance_kinds`
(obstacle distances: one call per shape type for all (point, obstacle) pairs).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, FrameIndex, RigidBody

from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.kinematics.distance_kinds import DistanceKinds
from rmp_drake.kinematics.plan import (
    EvaluationPlan,
    make_plan,
)
from rmp_drake.kinematics.registrations import (
    Obstacle,
    Registrations,
)
from rmp_drake.kinematics.task_space import TaskSpaceBatch

__all__ = ["PlantTaskMaps"]

_AXES = {"x": 0, "y": 1, "z": 2}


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
        #: The plant's velocities.
        self.nv = plant.num_velocities()
        #: Root velocity indices (increasing), or ``None``: every velocity.
        self.root: np.ndarray | None = None
        if root_joints is not None:
            self.root = self._root_velocities(list(root_joints))
        #: Root dimension.
        self.nr = self.nv if self.root is None else int(self.root.size)
        #: The registered spaces (what the evaluation plan is made from).
        self.registrations = Registrations(plant, self.root)
        self._plan: EvaluationPlan | None = None
        #: The distance kinds' evaluation and their active-set cut-offs.
        self.distance_kinds = DistanceKinds(self.registrations.obstacles)
        #: Whether the control points have perceived-distance spaces
        #: (:meth:`add_perceived_obstacles`).
        self.perceived_obstacles = False

    # ---- the registrations (lists in registration order) --------------------------------
    @property
    def origin_frames(self) -> list[Frame]:
        """The frames whose origin is a space."""
        return self.registrations.origin_frames

    @property
    def axis_frames(self) -> list[tuple[Frame, int]]:
        """``(frame, axis index)`` of each frame-axis space."""
        return self.registrations.axis_frames

    @property
    def control_points(self) -> list[ControlPoint]:
        """The control points."""
        return self.registrations.control_points

    @property
    def obstacles(self) -> list[Obstacle]:
        """The obstacles, in the order of the obstacle-pose input."""
        return self.registrations.obstacles

    @property
    def distance_functions(self) -> list:
        """The obstacles' analytic distances (:mod:`rmp_drake.geometry.shapes`)."""
        return self.registrations.distance_functions

    @property
    def joints(self) -> list[tuple[str, int]]:
        """``(name, velocity index)`` of each joint-coordinate space."""
        return self.registrations.joints

    @property
    def point_pairs(self) -> list[tuple[int, int]]:
        """``(a, b)`` control-point indices of each pair-distance space."""
        return self.registrations.point_pairs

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
            ValueError: naming an entry that is not a
                :class:`~rmp_drake.kinematics.control_point.ControlPoint` (its index) or
                an unknown body (listing valid ones); nothing is added then.
        """
        plant = self.plant
        body_names = sorted(
            {plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())}
        )
        points = list(points)
        for i, point in enumerate(points):
            if not isinstance(point, ControlPoint):
                raise ValueError(
                    f"add_control_points: points[{i}] is a {type(point).__name__}, not a "
                    f"ControlPoint (rmp_drake.ControlPoint): {point!r}"
                )
            try:
                self.control_point_body(point)
            except RuntimeError as error:
                raise ValueError(
                    f"control point body {point.body!r} is not in the plant ({error}); "
                    f"valid bodies: {body_names}"
                ) from None
        self.control_points.extend(points)

    def control_point_body(self, point: ControlPoint) -> RigidBody:
        """The plant body a registered control point is fixed to."""
        return self.registrations.control_point_body(point)

    def add_obstacle(self, obstacle: Obstacle) -> int:
        """Adds an obstacle; returns its index (the order of the obstacle-pose input)."""
        if any(o.name == obstacle.name for o in self.obstacles):
            raise ValueError(f"an obstacle named {obstacle.name!r} exists already")
        self.distance_functions.append(from_drake_shape(obstacle.shape))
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
        of the current camera frame
        (:class:`~rmp_drake.systems.kinematics_system.RmpKinematics` reads it from its
        ``perceived_obstacles`` input, as ``"perceived_distance"``).
        """
        self.perceived_obstacles = True

    def perceived_distances(self, points: TaskSpaceBatch, field) -> TaskSpaceBatch:
        """``s = φ(p_WC) − r_C`` of every control point to a perceived world.

        Args:
            points: The control points' space (``compute(...)["point"]``).
            field: A distance representation
                (:class:`~rmp_drake.geometry.point_set_distance.PointSetDistance` or
                :class:`~rmp_drake.geometry.point_set_distance.GridDistance`).
        """
        return self.distance_kinds.perceived_distances(self._current_plan(), points, field)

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
        (:mod:`rmp_drake.kinematics.active_sets`): ``+inf`` keeps it always, ``−inf`` never
        (no leaf reads it). :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder` sets
        them from its leaves' :meth:`~rmp_drake.core.leaves.base.LeafRmp.vanishes_beyond`.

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
        self.distance_kinds.set_cutoffs(kind, cutoffs, sizes)

    def active_cutoffs(self, kind: str) -> np.ndarray | None:
        """The cut-offs :meth:`set_active_cutoffs` gave ``kind`` (read-only), or ``None``."""
        return self.distance_kinds.cutoffs(kind)

    # ---- evaluation ---------------------------------------------------------------------
    def _current_plan(self) -> EvaluationPlan:
        plan = self._plan
        if plan is None or plan.key != self.registrations.key():
            plan = self._plan = make_plan(self.registrations)
        return plan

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
        plan, reg = self._current_plan(), self.registrations
        out: dict[str, TaskSpaceBatch] = {}
        C, P = len(reg.control_points), plan.num_points
        if plan.num_vectors:
            y, yd, J, Jdot_v = plan.vector_spaces(self.plant, context, v)

            def rows(k: slice) -> TaskSpaceBatch:
                return TaskSpaceBatch(y[k], yd[k], J[k], Jdot_v[k])

            if reg.origin_frames:
                out["origin"] = rows(slice(C, P))
            if reg.axis_frames:
                out["axis"] = rows(slice(P, None))
            if C:
                out["point"] = rows(slice(0, C))
            distances = self.distance_kinds
            active = distances.active(plan) if active_only else None
            if C and reg.obstacles:
                out["distance"] = distances.obstacle_distances(
                    plan, out["point"], X_WO, V_WO, active
                )
            if reg.point_pairs:
                out["pair_distance"] = distances.pair_distances(plan, out["point"], active)
        if reg.joints:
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
        y = plan.world_items(self.plant, context)[1][:C]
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
        y, yd, J, Jdot_v = plan.vector_spaces(
            self.plant, context, self.plant.GetVelocities(context)
        )
        return TaskSpaceBatch(y[:C], yd[:C], J[:C], Jdot_v[:C])
