"""Drake's own reactive controller for the YuMi: ``DifferentialInverseKinematicsSystem``.

:func:`build_yumi_diffik` builds, for one scene and the targets of one phase, the
controller a Drake user would try first: a QP per control step (solved by Drake's OSQP in
C++) over both arms' 14 joint velocities ``v_next``, from a ``Recipe`` of Drake's
ingredients (``pydrake.multibody.inverse_kinematics.DifferentialInverseKinematicsSystem``):

- ``LeastSquaresCost``: ``G ‖S (V_d − J v_next)‖²`` on each target's TCP frame
  (``gripper_<s>_tcp``), ``S`` the axis mask: translation only for a position target, all
  six axes for a pose target. ``V_d = K_VX (X_goal ⊖ X_TCP) / Δt``, each component
  clamped to the TCP speed limits.
- ``JointCenteringCost``: ``‖P (v_next − K (q0 − q))‖²`` in the null space ``P`` of the
  masked Jacobian: the scenario's ``q0`` as the nominal posture.
- ``CollisionConstraint``: ``φ_j + ∂φ_j/∂q v_next Δt ≥ φ_s`` for every robot–obstacle
  and robot–robot pair of the link collision geometry within the influence distance
  (distances from a ``SceneGraphCollisionChecker`` on the YuMi and the scene).
- ``JointVelocityLimitConstraint``: the URDF's joint speed limits, scaled to zero as a
  joint comes within a margin of a position limit.

One QP for both arms (``active_dof`` = all 14 joints), not one per arm: the arm–arm
constraints then see both arms' velocities, the arm without a target is held by the
centering cost at ``q0`` and free to yield, and two targets (the demo's phases) are
tracked together; this is also the structure of the RMPflow tree (one 14-D root).

The output is a velocity. The system assumes ``q⁺ = q + Δt v_next``, so it is driven by
holding the commanded velocity for the control period (``Δt`` = the scenario's
``controller.control_period``): the benchmark's drive does so for a controller whose
Diagram has a ``commanded_velocity`` output (:mod:`rmp_drake.benchmark.trial`).

Drake's OSQP prints ``Polishing not needed - no active set detected at optimal point`` on
the process's standard output at every solve without an active constraint, and a failed
QP gives zero velocity (logged as a warning, once per control step): run it inside
:func:`solver_output_silenced`, which silences the one and counts the other.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, fields

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsSystem
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.planning import (
    DofMask,
    JointLimits,
    RobotDiagramBuilder,
    SceneGraphCollisionChecker,
)
from pydrake.systems.framework import BusValue, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer

from rmp_drake.scenario.model import Scenario, Target
from rmp_drake.yumi.controller import check_one_target_per_arm
from rmp_drake.yumi.model import (
    ARMS,
    YUMI_MODEL_NAME,
    add_scene,
    add_yumi,
    tcp_frame_name,
)

_DIK = DifferentialInverseKinematicsSystem
#: Axis masks ``[ωx, ωy, ωz, vx, vy, vz]`` of the tracking and centering costs.
POSITION_MASK = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
POSE_MASK = np.ones(6)
#: The task frame the goals are expressed in (fully scoped, as Drake names it).
TASK_FRAME = "WorldModelInstance::world"


@dataclass(frozen=True)
class DiffIkParams:
    """The parameters of the ``drake_diffik`` controller, SI units.

    How they were chosen (once, on the six benchmark scenes, then frozen;
    ``sims/tune_diffik.py``, the grid in docs/reports/2026-12-drake-diffik.md): ``G = 100``
    as Drake advises ("a factor of 100X or so" over the centering cost). On targets 0-4
    of every scene, ``k_vx`` 1 (Drake's "typical value") reached 12 of 30 against 6-9 for
    0.008-0.05, and ``safety_distance`` 2, 5 or 10 mm changed reached by at most one, none
    colliding: 5 mm is kept. On targets 0-9 (60 trials) the TCP speed limits 0.25, 0.5
    and 1 m/s with centering gains 0 and 1 /s all reached 24-25, none colliding; 0.5 m/s
    reaches the goal in 1.5 s (2.2 s at 0.25) and the centering gain 1 /s shortens the
    C-space path by a quarter (2.9 against 3.8 rad), so both were kept; the joint
    influence margin 0.05 or 0.2 rad made no difference. ``max_tcp_angular_speed``
    (pose targets only: the benchmark has none) and ``influence_distance`` (which pairs
    enter the QP; 5 cm is 12 control periods at 1 m/s) were not tuned.

    Attributes:
        cartesian_qp_weight: ``G`` of the least-squares cost (dimensionless, ≥ 0).
        posture_gain: ``K`` of the joint-centering cost (1/s, ≥ 0).
        k_vx: ``K_VX``: the fraction of the TCP error asked for in one period (> 0; with
            1 the desired velocity is the speed limit until the last period).
        max_tcp_speed: Clamp of each translational component of ``V_d`` (m/s, > 0).
        max_tcp_angular_speed: Clamp of each angular component of ``V_d`` (rad/s, > 0).
        safety_distance: ``φ_s``, the clearance the collision constraint keeps (m).
        influence_distance: Pairs farther apart than this are not constrained (m, >
            ``safety_distance``).
        joint_min_margin: Distance to a position limit where a joint's speed toward it
            is scaled to zero (rad, ≥ 0).
        joint_influence_margin: Distance where that scaling starts (rad, >
            ``joint_min_margin``).
    """

    cartesian_qp_weight: float = 100.0
    posture_gain: float = 1.0
    k_vx: float = 1.0
    max_tcp_speed: float = 0.5
    max_tcp_angular_speed: float = 1.0
    safety_distance: float = 0.005
    influence_distance: float = 0.05
    joint_min_margin: float = 0.01
    joint_influence_margin: float = 0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"DiffIkParams.{f.name} = {value!r}: expected a finite number")
        positive = ("k_vx", "max_tcp_speed", "max_tcp_angular_speed")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"DiffIkParams.{name} = {getattr(self, name)}: must be > 0")
        for name in ("cartesian_qp_weight", "posture_gain", "joint_min_margin"):
            if getattr(self, name) < 0:
                raise ValueError(f"DiffIkParams.{name} = {getattr(self, name)}: must be ≥ 0")
        if not self.influence_distance > self.safety_distance:
            raise ValueError(
                f"DiffIkParams.influence_distance = {self.influence_distance} must exceed"
                f" safety_distance = {self.safety_distance}"
            )
        if not self.joint_influence_margin > self.joint_min_margin:
            raise ValueError(
                f"DiffIkParams.joint_influence_margin = {self.joint_influence_margin} must"
                f" exceed joint_min_margin = {self.joint_min_margin}"
            )


class TcpGoalBus(LeafSystem):
    """Gathers the goal inputs into the ``BusValue`` of poses DiffIK tracks.

    .. pydrake_system::

        name: TcpGoalBus
        input_ports:
        - <p_WT_<arm> (3-vector) or X_WT_<arm> (RigidTransform), one per goal>
        output_ports:
        - desired_cartesian_poses

    A position goal becomes a pose with the identity rotation (its rotation is masked
    out of the costs); a pose goal is passed on. The output depends on the goal inputs
    only, so it is computed once per goal, not per control step.

    Args:
        goals: ``(port name, fully scoped frame name, is_pose)`` per goal.
    """

    def __init__(self, goals: list[tuple[str, str, bool]]) -> None:
        super().__init__()
        self._goals = []
        for port, frame, is_pose in goals:
            if is_pose:
                index = self.DeclareAbstractInputPort(
                    port, AbstractValue.Make(RigidTransform())
                ).get_index()
            else:
                index = self.DeclareVectorInputPort(port, 3).get_index()
            self._goals.append((index, frame, is_pose))
        self.DeclareAbstractOutputPort(
            "desired_cartesian_poses",
            lambda: AbstractValue.Make(BusValue()),
            self._calc,
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )

    def _calc(self, context, output) -> None:
        bus = output.get_mutable_value()
        bus.Clear()
        for index, frame, is_pose in self._goals:
            port = self.get_input_port(index)
            if is_pose:
                X = port.Eval(context)
                finite = np.all(np.isfinite(X.GetAsMatrix34()))
            else:
                p = np.asarray(port.Eval(context), dtype=float)
                finite = np.all(np.isfinite(p))
                X = RigidTransform(p)
            if not finite:
                raise RuntimeError(f"TcpGoalBus: goal input {port.get_name()} is not finite")
            bus.Set(frame, Value(X))


def _scoped(frame: str) -> str:
    return f"{YUMI_MODEL_NAME}::{frame}"


def _goal_port(target: Target) -> str:
    return f"X_WT_{target.arm}" if target.rpy_WT else f"p_WT_{target.arm}"


def check_goal_frames(plant: MultibodyPlant, frames: list[str]) -> None:
    """Raises ``ValueError`` naming a frame the YuMi model does not have (listing its
    frames), before Drake would fail on it at the first control step."""
    model = plant.GetModelInstanceByName(YUMI_MODEL_NAME)
    known = sorted(
        plant.get_frame(i).name() for i in plant.GetFrameIndices(model) if plant.get_frame(i).name()
    )
    for frame in frames:
        if frame not in known:
            raise ValueError(f"unknown frame {frame!r} of the YuMi; valid: {', '.join(known)}")


def build_yumi_diffik(
    scenario: Scenario,
    targets: list[Target],
    params: DiffIkParams | None = None,
    *,
    frames: dict[str, str] | None = None,
) -> tuple[MultibodyPlant, Diagram]:
    """Builds the DiffIK controller for the targets of one phase in a scenario's scene.

    Args:
        scenario: The scene (table, cylinders), ``q0`` (the nominal posture) and
            ``controller.control_period`` (``Δt``, > 0).
        targets: At most one target per arm: a pose target when it has ``rpy_WT``, else
            a position target.
        params: The parameters (default :class:`DiffIkParams`, the frozen tuning).
        frames: The frame each arm's target is tracked on, by arm (default its TCP,
            :func:`~rmp_drake.yumi.model.tcp_frame_name`).

    Returns:
        The controller's plant (its collision checker's: the YuMi and the scene) and the
        controller Diagram: inputs ``state`` (``[q; v]``, 28; only ``q`` is read) and
        ``p_WT_<arm>`` (3-vector) or ``X_WT_<arm>`` (RigidTransform) per target, output
        ``commanded_velocity`` (14).

    Raises:
        ValueError: for an arm with two targets, an unknown frame (or a frame for an arm
            without a target), a control period that is not positive, or no target.
        TypeError: if ``params`` is not a :class:`DiffIkParams`.
    """
    p = DiffIkParams() if params is None else params
    if not isinstance(p, DiffIkParams):
        raise TypeError(f"drake_diffik takes DiffIkParams, got {type(p).__name__}")
    check_one_target_per_arm(targets)
    if not targets:
        raise ValueError("drake_diffik: no target (DiffIK needs at least one goal frame)")
    h = float(scenario.controller.control_period)
    if not h > 0:
        raise ValueError(
            f"{scenario.name}: controller.control_period = {h}: DiffIK needs its fixed period (> 0)"
        )
    frames = dict(frames or {})
    extra = sorted(set(frames) - {t.arm for t in targets})
    if extra:
        raise ValueError(f"frames given for arms without a target: {extra}")
    for t in targets:
        if t.arm not in ARMS:
            raise ValueError(f"target {t.name!r}: unknown arm {t.arm!r}; valid: {list(ARMS)}")
        frames.setdefault(t.arm, tcp_frame_name(t.arm))

    robot_builder = RobotDiagramBuilder(0.0)
    plant = robot_builder.plant()
    model = add_yumi(plant)
    add_scene(plant, scenario)
    plant.Finalize()
    check_goal_frames(plant, [frames[t.arm] for t in targets])
    q0 = np.asarray(scenario.q0, dtype=float)
    plant.SetDefaultPositions(model, q0)
    with _drake_info_dropped():  # "Allocating contexts ...": once per controller built
        checker = SceneGraphCollisionChecker(
            model=robot_builder.Build(),
            robot_model_instances=[model],
            edge_step_size=0.05,  # unused by DiffIK (edge checks only)
            env_collision_padding=0.0,
            self_collision_padding=0.0,
        )
    plant = checker.plant()

    masks = {_scoped(frames[t.arm]): POSE_MASK if t.rpy_WT else POSITION_MASK for t in targets}
    recipe = _DIK.Recipe()
    recipe.AddIngredient(
        _DIK.LeastSquaresCost(
            _DIK.LeastSquaresCost.Config(
                cartesian_qp_weight=p.cartesian_qp_weight, cartesian_axis_masks=masks
            )
        )
    )
    recipe.AddIngredient(
        _DIK.JointCenteringCost(
            _DIK.JointCenteringCost.Config(posture_gain=p.posture_gain, cartesian_axis_masks=masks)
        )
    )
    recipe.AddIngredient(
        _DIK.CollisionConstraint(
            _DIK.CollisionConstraint.Config(
                safety_distance=p.safety_distance, influence_distance=p.influence_distance
            )
        )
    )
    recipe.AddIngredient(
        _DIK.JointVelocityLimitConstraint(
            _DIK.JointVelocityLimitConstraint.Config(
                min_margin=p.joint_min_margin, influence_margin=p.joint_influence_margin
            ),
            JointLimits(plant),
        )
    )
    n = plant.num_positions()
    limit = SpatialVelocity(np.full(3, p.max_tcp_angular_speed), np.full(3, p.max_tcp_speed))
    builder = DiagramBuilder()
    diffik = builder.AddSystem(
        _DIK(recipe, TASK_FRAME, checker, DofMask(n, True), h, p.k_vx, limit)
    )
    diffik.set_name("drake_diffik")
    state = builder.AddSystem(Demultiplexer([n, n]))
    state.set_name("state")
    builder.ExportInput(state.get_input_port(0), "state")
    builder.Connect(state.get_output_port(0), diffik.get_input_port_position())
    posture = builder.AddSystem(ConstantVectorSource(q0))
    posture.set_name("nominal_posture")
    builder.Connect(posture.get_output_port(), diffik.get_input_port_nominal_posture())
    goals = builder.AddSystem(
        TcpGoalBus([(_goal_port(t), _scoped(frames[t.arm]), bool(t.rpy_WT)) for t in targets])
    )
    goals.set_name("goals")
    for t in targets:
        builder.ExportInput(goals.GetInputPort(_goal_port(t)), _goal_port(t))
    builder.Connect(goals.get_output_port(), diffik.get_input_port_desired_cartesian_poses())
    builder.ExportOutput(diffik.get_output_port_commanded_velocity(), "commanded_velocity")
    diagram = builder.Build()
    diagram.set_name("drake_diffik")
    return plant, diagram


@contextlib.contextmanager
def _drake_info_dropped() -> Iterator[None]:
    """Drops Drake's INFO messages (not its warnings) inside the block."""

    def warning_or_above(record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING

    logger = logging.getLogger("drake")
    logger.addFilter(warning_or_above)
    try:
        yield
    finally:
        logger.removeFilter(warning_or_above)


_LIBC = ctypes.CDLL(None)
#: The start of Drake's warning when the QP fails (the system then outputs zero velocity).
QP_FAILURE_MESSAGE = "QP failed to solve"


@dataclass
class SolverLog:
    """What :func:`solver_output_silenced` caught of the QP failures inside its block.

    Attributes:
        failures: Control steps whose QP failed (Drake then commands zero velocity).
        first: Drake's message of the first one (which constraints were violated).
    """

    failures: int = 0
    first: str = ""

    def filter(self, record: logging.LogRecord) -> bool:
        """Counts and drops Drake's QP-failure warnings; passes every other record."""
        message = record.getMessage()
        if not message.startswith(QP_FAILURE_MESSAGE):
            return True
        self.failures += 1
        self.first = self.first or message
        return False

    def note(self) -> str:
        """One line for a trial's notes (empty without failures)."""
        if not self.failures:
            return ""
        return f"{self.failures} QP failures (zero velocity commanded); first: {self.first}"


@contextlib.contextmanager
def solver_output_silenced() -> Iterator[SolverLog]:
    """Silences the QP solver inside the block and counts its failures.

    The process's standard output (file descriptor 1) goes to ``/dev/null``: what OSQP
    prints at each solve (C ``printf``), which Python cannot intercept. Python's and C's
    buffers are flushed at both ends, so what was printed before the block still appears
    and nothing printed inside it leaks out afterwards. Drake's QP-failure warnings (one
    per failed control step) are counted in the yielded :class:`SolverLog` instead of
    logged; its other messages and standard error are untouched.
    """
    log = SolverLog()
    logger = logging.getLogger("drake")
    sys.stdout.flush()
    _LIBC.fflush(None)
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    logger.addFilter(log)
    try:
        os.dup2(devnull, 1)
        yield log
    finally:
        _LIBC.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
        logger.removeFilter(log)
