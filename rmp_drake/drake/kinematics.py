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
- joint coordinate ``q_i`` (m = 1): ``J = e_iᵀ``, ``J̇v = 0``;
- configuration ``q`` itself (m = nv, one instance): ``J = I``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, FrameIndex, JacobianWrtVariable

from rmp_drake.drake.obstacle_distance import from_drake_shape

_AXES = {"x": 0, "y": 1, "z": 2}


def _skew(a: np.ndarray) -> np.ndarray:
    """``[a]×`` for a batch ``a`` of shape ``(K, 3)``: ``(K, 3, 3)``."""
    S = np.zeros(a.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -a[..., 2], a[..., 1]
    S[..., 1, 0], S[..., 1, 2] = a[..., 2], -a[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -a[..., 1], a[..., 0]
    return S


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
        self._body_groups: list[tuple[Frame, np.ndarray, np.ndarray]] = []
        self._radii = np.zeros(0)
        self._distance_fns: list = []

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
        """Adds control points (grouped per body internally for one Jacobian call per body).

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
        groups: dict[int, list[int]] = {}
        for i, point in enumerate(self.control_points):
            groups.setdefault(int(self._body(point).index()), []).append(i)
        self._body_groups = []
        for body_index, members in groups.items():
            frame = plant.get_body(BodyIndex(body_index)).body_frame()
            p_BC = np.array([self.control_points[i].p_BC for i in members], dtype=float).T
            self._body_groups.append((frame, np.array(members), p_BC))
        self._radii = np.array([p.radius for p in self.control_points], dtype=float)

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
    def compute(
        self, context, X_WO: list[RigidTransform] | None = None
    ) -> dict[str, TaskSpaceBatch]:
        """Evaluates every registered space at the plant context's state.

        Args:
            context: The plant's context (its positions and velocities are used).
            X_WO: Obstacle poses in registration order (default: their default poses).

        Returns:
            A dict with keys ``"origin"``, ``"axis"``, ``"distance"``, ``"joint"``,
            ``"configuration"`` (only the kinds that have instances, plus configuration).
        """
        plant, nv = self.plant, self.nv
        world = plant.world_frame()
        v = plant.GetVelocities(context)
        kV = JacobianWrtVariable.kV
        out: dict[str, TaskSpaceBatch] = {}
        if self.origin_frames:
            ys, Js, bs = [], [], []
            for frame in self.origin_frames:
                ys.append(frame.CalcPoseInWorld(context).translation())
                Js.append(
                    plant.CalcJacobianTranslationalVelocity(
                        context, kV, frame, np.zeros(3), world, world
                    )
                )
                bs.append(
                    plant.CalcBiasTranslationalAcceleration(
                        context, kV, frame, np.zeros(3), world, world
                    )[:, 0]
                )
            J = np.stack(Js)
            out["origin"] = TaskSpaceBatch(np.stack(ys), J @ v, J, np.stack(bs))
        if self.axis_frames:
            ys, Js, bs = [], [], []
            for frame, i in self.axis_frames:
                a = frame.CalcPoseInWorld(context).rotation().matrix()[:, i]
                Jw = plant.CalcJacobianAngularVelocity(context, kV, frame, world, world)
                alpha = plant.CalcBiasSpatialAcceleration(
                    context, kV, frame, np.zeros(3), world, world
                ).rotational()
                w = Jw @ v
                ys.append(a)
                Js.append(-_skew(a) @ Jw)
                bs.append(np.cross(alpha, a) + np.cross(w, np.cross(w, a)))
            J = np.stack(Js)
            out["axis"] = TaskSpaceBatch(np.stack(ys), J @ v, J, np.stack(bs))
        if self.control_points and self.obstacles:
            out["distance"] = self._distances(context, v, X_WO)
        if self.joints:
            idx = np.array([i for _, i in self.joints])
            K = idx.size
            J = np.zeros((K, 1, nv))
            J[np.arange(K), 0, idx] = 1.0
            q = plant.GetPositions(context)
            out["joint"] = TaskSpaceBatch(q[idx][:, None], v[idx][:, None], J, np.zeros((K, 1)))
        q = plant.GetPositions(context)
        out["configuration"] = TaskSpaceBatch(q[None], v[None], np.eye(nv)[None], np.zeros((1, nv)))
        return out

    def control_point_kinematics(self, context) -> TaskSpaceBatch:
        """Positions, velocities, Jacobians and bias accelerations of every control point."""
        plant, nv = self.plant, self.nv
        world = plant.world_frame()
        kV = JacobianWrtVariable.kV
        C = len(self.control_points)
        p = np.zeros((C, 3))
        J = np.zeros((C, 3, nv))
        b = np.zeros((C, 3))
        for frame, members, p_BC in self._body_groups:
            X_WB = frame.CalcPoseInWorld(context)
            p[members] = (X_WB.rotation().matrix() @ p_BC).T + X_WB.translation()
            Jg = plant.CalcJacobianTranslationalVelocity(context, kV, frame, p_BC, world, world)
            J[members] = Jg.reshape(len(members), 3, nv)
            b[members] = plant.CalcBiasTranslationalAcceleration(
                context, kV, frame, p_BC, world, world
            ).T
        v = plant.GetVelocities(context)
        return TaskSpaceBatch(p, J @ v, J, b)

    def _distances(self, context, v, X_WO) -> TaskSpaceBatch:
        points = self.control_point_kinematics(context)
        poses = [o.X_WO for o in self.obstacles] if X_WO is None else X_WO
        if len(poses) != len(self.obstacles):
            raise ValueError(f"expected {len(self.obstacles)} obstacle poses, got {len(poses)}")
        C, O = len(self.control_points), len(self.obstacles)
        y = np.zeros((C, O))
        J = np.zeros((C, O, self.nv))
        b = np.zeros((C, O))
        for o, (fn, X) in enumerate(zip(self._distance_fns, poses, strict=True)):
            phi, grad, hess = fn.distance(points.y, X.rotation().matrix(), X.translation())
            y[:, o] = phi - self._radii
            J[:, o] = np.einsum("ki,kin->kn", grad, points.J)
            b[:, o] = np.einsum("ki,ki->k", grad, points.Jdot_v) + np.einsum(
                "ki,kij,kj->k", points.yd, hess, points.yd
            )
        # Instance order: control point major, obstacle minor (k = c·O + o).
        J = J.reshape(C * O, 1, self.nv)
        return TaskSpaceBatch(y.reshape(C * O, 1), J @ v, J, b.reshape(C * O, 1))
