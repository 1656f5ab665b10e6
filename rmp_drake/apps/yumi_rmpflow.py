"""The dual-arm YuMi RMPflow controller: the leaves of Fig. 6 with parameters tuned for it.

:func:`build_yumi_rmpflow` declares, through :class:`~rmp_drake.drake.builder.RmpFlowBuilder`,
one target per arm that has one (a pose target when the scenario gives ``rpy_WT``,
else a position target on the TCP), collision avoidance between every control point
and every scene obstacle (table and cylinders), joint and velocity limits, posture and
damping.
Its parameters are :class:`YumiRmpParams`' fields, in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.axis import AxisTargetRmp
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.leaves.collision_bounded import BoundedCollisionRmp
from rmp_drake.drake.builder import RmpFlowBuilder
from rmp_drake.drake.kinematics import ControlPoint
from rmp_drake.scenario import Target
from rmp_drake.yumi import OBSTACLE_PREFIX, load_control_points, tcp_frame_name


@dataclass(frozen=True)
class YumiRmpParams:
    """Leaf parameters of the YuMi tree, SI units (tuned on the six benchmark scenes at
    fixed control periods of 4 and 10 ms, then frozen; docs/policies.md has the evidence).

    Attributes:
        attractor_gain: γ_p of the TCP attractors (m/s²).
        attractor_damping: γ_d of the TCP attractors (1/s).
        attractor_eta: softmax sharpness η (1/m): the pull saturates beyond ~2/η.
        attractor_w_u: metric weight near the target.
        attractor_w_l: metric weight far from the target.
        attractor_sigma: length scale of the weight blend (m).
        axis_gain: γ_p of the axis attractors.
        axis_damping: γ_d of the axis attractors.
        collision_r_w: radius of influence of the collision RMPs (m), about one
            control-point radius.
        collision_ell: contact length ℓ of the collision weight (m).
        collision_kappa: collision metric at contact κ.
        collision_epsilon: rest fraction ε of the collision metric.
        collision_sigma: approach-speed scale of the collision metric gate (m/s).
        collision_alpha: rest repulsion at contact (m/s²).
        collision_damping: approach braking rate (1/s).
        joint_limit_sigma: velocity scale of the joint-limit gates (rad/s).
        joint_limit_lam: joint-limit metric scale.
        joint_limit_barrier_length: width of the position barrier next to each limit (rad).
        joint_limit_barrier_force: largest generalized force the barrier resists at a limit.
        joint_limit_barrier_metric: barrier metric at a limit.
        joint_limit_barrier_damping: barrier damping at a limit.
        velocity_limit_onset: fraction of a joint's speed limit where braking starts.
        velocity_limit_lam: velocity-limit metric scale.
        velocity_limit_damping: braking rate of the excess speed (1/s).
        posture_gain: γ_p of the C-space posture (1/s², an acceleration policy).
        posture_damping: γ_d of the C-space posture (1/s).
        posture_lam: C-space posture metric λ_C.
        damping_gamma: C-space damping rate (1/s).
        damping_weight: C-space damping metric weight.
        pf_alpha: repulsion gain of the potential-field baselines' obstacle controllers.
        pf_approach_damping: approach damping gain of the baselines' obstacle controllers.
        pf_r_w: activation distance of the baselines' obstacle controllers (m).
    """

    attractor_gain: float = 15.0
    attractor_damping: float = 6.0
    attractor_eta: float = 30.0
    attractor_w_u: float = 10.0
    attractor_w_l: float = 1.0
    attractor_sigma: float = 0.2
    axis_gain: float = 20.0
    axis_damping: float = 8.0
    collision_r_w: float = 0.05
    collision_ell: float = 0.005
    collision_kappa: float = 100.0
    collision_epsilon: float = 0.1
    collision_sigma: float = 0.1
    collision_alpha: float = 30.0
    collision_damping: float = 50.0
    joint_limit_sigma: float = 0.3
    joint_limit_lam: float = 0.1
    joint_limit_barrier_length: float = 0.2
    joint_limit_barrier_force: float = 100.0
    joint_limit_barrier_metric: float = 10.0
    joint_limit_barrier_damping: float = 0.0
    velocity_limit_onset: float = 0.8
    velocity_limit_lam: float = 10.0
    velocity_limit_damping: float = 50.0
    posture_gain: float = 5.0
    posture_damping: float = 15.0
    posture_lam: float = 0.1
    damping_gamma: float = 1.0
    damping_weight: float = 0.01
    pf_alpha: float = 10.0
    pf_approach_damping: float = 2.0
    pf_r_w: float = 0.12

    def collision_leaf(self) -> BoundedCollisionRmp:
        """The collision RMP these parameters describe (every control point, obstacle)."""
        return BoundedCollisionRmp(
            r_w=self.collision_r_w,
            ell=self.collision_ell,
            kappa=self.collision_kappa,
            epsilon=self.collision_epsilon,
            sigma=self.collision_sigma,
            alpha=self.collision_alpha,
            damping=self.collision_damping,
        )


def yumi_control_points() -> list[ControlPoint]:
    """The YuMi's collision control points (``models/yumi/control_points.yaml``)."""
    return [
        ControlPoint(p.body, tuple(float(c) for c in p.p_BC), float(p.radius))
        for p in load_control_points()
    ]


def check_one_target_per_arm(targets: list[Target]) -> None:
    """Raises ``ValueError`` if an arm has two targets (one per arm at a time)."""
    arms = [t.arm for t in targets]
    if len(set(arms)) != len(arms):
        raise ValueError(f"at most one target per arm at a time; got arms {arms}")


def add_tcp_targets(
    rmp: RmpFlowBuilder, targets: list[Target], attractor: LeafRmp, axis: LeafRmp
) -> None:
    """Adds each target on its arm's TCP: a pose target (origin + x, z axes) when it has
    ``rpy_WT``, else a position target; goal inputs ``X_WT_<arm>`` / ``p_WT_<arm>``."""
    for target in targets:
        frame = tcp_frame_name(target.arm)
        if target.rpy_WT:
            rmp.add_pose_target(target.arm, frame, ("x", "z"), leaf=attractor, axis_leaf=axis)
        else:
            rmp.add_position_target(target.arm, frame, leaf=attractor)


def add_joint_space_leaves(
    rmp: RmpFlowBuilder, p: YumiRmpParams, q0: np.ndarray, posture_scale: float = 1.0
) -> None:
    """Adds joint limits, velocity limits, the C-space posture (metric
    ``posture_scale · λ_C``) and damping."""
    rmp.add_joint_limits(
        sigma=p.joint_limit_sigma,
        lam=p.joint_limit_lam,
        barrier_length=p.joint_limit_barrier_length,
        barrier_force=p.joint_limit_barrier_force,
        barrier_metric=p.joint_limit_barrier_metric,
        barrier_damping=p.joint_limit_barrier_damping,
    )
    rmp.add_velocity_limits(
        onset=p.velocity_limit_onset, lam=p.velocity_limit_lam, damping=p.velocity_limit_damping
    )
    rmp.add_posture(
        np.asarray(q0, dtype=float),
        gamma_p=p.posture_gain,
        gamma_d=p.posture_damping,
        lam=posture_scale * p.posture_lam,
    )
    rmp.add_damping(p.damping_gamma, p.damping_weight)


def build_yumi_rmpflow(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    targets: list[Target],
    q0: np.ndarray,
    params: YumiRmpParams | None = None,
    builder: DiagramBuilder | None = None,
    *,
    perceived: bool = False,
    known_prefix: str | None = OBSTACLE_PREFIX,
) -> tuple[RmpFlowBuilder, Diagram]:
    """Builds the RMPflow controller for the YuMi in its scene.

    Args:
        plant: The finalized plant with the YuMi and the scene (``add_yumi``, ``add_scene``).
        scene_graph: Its SceneGraph; every geometry named ``obstacle::*`` is an obstacle.
        targets: At most one target per arm (the arms pursued now).
        q0: The posture (14 values).
        params: Leaf parameters (default :class:`YumiRmpParams`).
        builder: Add the controller to this builder when given.
        perceived: Also avoid a perceived world (input ``perceived_obstacles``, with the
            same collision leaf; :meth:`RmpFlowBuilder.add_perceived_obstacles`).
        known_prefix: The obstacles the controller is given: the geometries whose names
            start with it (``None``: none, e.g. every obstacle is perceived).

    Returns:
        The RMP builder (for its task maps) and the controller Diagram, whose goal
        inputs are ``X_WT_<arm>`` (pose targets) or ``p_WT_<arm>`` (position targets).

    Raises:
        ValueError: if an arm has two targets.
    """
    p = params or YumiRmpParams()
    check_one_target_per_arm(targets)
    rmp = RmpFlowBuilder(plant)
    attractor = AttractorRmp(
        3,
        gain=p.attractor_gain,
        damping=p.attractor_damping,
        eta=p.attractor_eta,
        w_u=p.attractor_w_u,
        w_l=p.attractor_w_l,
        sigma=p.attractor_sigma,
        sigma_alpha=p.attractor_sigma,
    )
    axis = AxisTargetRmp(gain=p.axis_gain, damping=p.axis_damping)
    add_tcp_targets(rmp, targets, attractor, axis)
    rmp.add_control_points(yumi_control_points(), leaf=p.collision_leaf())
    if known_prefix is not None:
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix=known_prefix)
    if perceived:
        rmp.add_perceived_obstacles()
    add_joint_space_leaves(rmp, p, q0)
    return rmp, rmp.build(builder)
