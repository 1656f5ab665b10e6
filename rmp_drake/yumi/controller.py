"""The dual-arm YuMi RMPflow controller: the leaves of Fig. 6 with parameters tuned for it.

:func:`build_yumi_rmpflow` declares, through
:class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`, one target per arm that has one (a pose
target when the scenario gives ``rpy_WT``,
else a position target on the TCP), collision avoidance between every control point
and every scene obstacle (table, cylinders and moving spheres), self-collision
avoidance (left arm against right arm and either arm against the torso, the pairs
chosen from the model by :mod:`rmp_drake.kinematics.self_collision`), joint and velocity
limits, posture and damping — as one 14-D tree, or (``per_arm_trees``) as one 7-D tree
per arm, each receiving the other arm's state and treating its control points as
moving obstacles (seed Appendix F).
Its parameters are :class:`YumiRmpParams`' fields, in SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.builder.subtrees import combine_subtree_controllers
from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.axis import AxisTargetRmp
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.leaves.collision_bounded import CollisionRmp
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.kinematics.self_collision import SelfCollisionPairs
from rmp_drake.scenario.model import Target
from rmp_drake.yumi.model import (
    ARMS,
    OBSTACLE_PREFIX,
    add_yumi,
    arm_body_names,
    arm_joint_names,
    arm_position_indices,
    load_control_points,
    tcp_frame_name,
)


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
        self_collision: collision RMPs between the arms and between each arm and the
            torso (the obstacles' collision leaf, on the pairs the model gives).
        per_arm_trees: one tree per arm (7-D roots) instead of one 14-D tree.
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
    posture_gain: float = 1.0
    posture_damping: float = 15.0
    posture_lam: float = 0.1
    damping_gamma: float = 1.0
    damping_weight: float = 0.01
    self_collision: bool = True
    per_arm_trees: bool = False

    def attractor_leaf(self) -> AttractorRmp:
        """The TCP position attractor these parameters describe (3-D, the stretch metric)."""
        return AttractorRmp(
            3,
            gain=self.attractor_gain,
            damping=self.attractor_damping,
            sharpness=self.attractor_eta,
            weight_goal=self.attractor_w_u,
            weight_far=self.attractor_w_l,
            blend_length=self.attractor_sigma,
            isotropy_length=self.attractor_sigma,
        )

    def axis_leaf(self) -> AxisTargetRmp:
        """The gripper-axis RMP these parameters describe (full-pose targets)."""
        return AxisTargetRmp(gain=self.axis_gain, damping=self.axis_damping)

    def collision_leaf(self) -> CollisionRmp:
        """The collision RMP these parameters describe (every control point, obstacle)."""
        return CollisionRmp(
            influence_radius=self.collision_r_w,
            contact_length=self.collision_ell,
            weight=self.collision_kappa,
            rest_fraction=self.collision_epsilon,
            speed_scale=self.collision_sigma,
            repulsion=self.collision_alpha,
            damping=self.collision_damping,
        )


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
        speed_scale=p.joint_limit_sigma,
        weight=p.joint_limit_lam,
        barrier_length=p.joint_limit_barrier_length,
        barrier_force=p.joint_limit_barrier_force,
        barrier_weight=p.joint_limit_barrier_metric,
        barrier_damping=p.joint_limit_barrier_damping,
    )
    rmp.add_velocity_limits(
        onset=p.velocity_limit_onset,
        weight=p.velocity_limit_lam,
        damping=p.velocity_limit_damping,
    )
    rmp.add_posture(
        np.asarray(q0, dtype=float),
        gain=p.posture_gain,
        damping=p.posture_damping,
        weight=posture_scale * p.posture_lam,
    )
    rmp.add_damping(damping=p.damping_gamma, weight=p.damping_weight)


def build_yumi_rmpflow(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    targets: list[Target],
    q0: np.ndarray,
    params: YumiRmpParams | None = None,
    builder: DiagramBuilder | None = None,
    moving_obstacles: Sequence[Obstacle] = (),
    *,
    perceived: bool = False,
    known_prefix: str | None = OBSTACLE_PREFIX,
    active_sets: bool = True,
) -> tuple[RmpFlowBuilder, Diagram]:
    """Builds the RMPflow controller for the YuMi in its scene.

    Args:
        plant: The finalized plant with the YuMi and the scene (``add_yumi``, ``add_scene``).
        scene_graph: Its SceneGraph; every anchored geometry named ``obstacle::*`` is an
            obstacle, and the torso's geometry is watched by the self-collision RMPs.
        targets: At most one target per arm (the arms pursued now).
        q0: The posture (14 values); also the reference of the self-collision pair rule.
        params: Leaf parameters (default :class:`YumiRmpParams`).
        builder: Add the controller to this builder when given.
        moving_obstacles: Obstacles whose poses and velocities come from the controller's
            ``obstacle_poses``/``obstacle_velocities`` inputs (e.g. the scenario's moving
            spheres), registered after the scene's.
        perceived: Also avoid a perceived world (input ``perceived_obstacles``, with the
            same collision leaf; :meth:`RmpFlowBuilder.add_perceived_obstacles`).
        known_prefix: The scene obstacles the controller is given: the anchored
            geometries whose names start with it (``None``: none, e.g. every obstacle is
            perceived).
        active_sets: Evaluate only the distances within the collision RMPs' radius of
            influence (:meth:`RmpFlowBuilder.build`; ``False``: all of them, the same
            ``q̈`` to rounding).

    Returns:
        The RMP builder (for its task maps; with ``per_arm_trees`` the right arm's — both
        register the same obstacles in the same order) and the controller Diagram, whose
        inputs are ``state``, ``X_WT_<arm>`` (pose targets) or ``p_WT_<arm>`` (position
        targets), ``obstacle_poses`` and ``obstacle_velocities`` (obstacles in
        ``task_maps.obstacles`` order).

    Raises:
        ValueError: if an arm has two targets.
    """
    p = params or YumiRmpParams()
    check_one_target_per_arm(targets)
    q0 = np.asarray(q0, dtype=float)
    if not p.per_arm_trees:
        rmp = _yumi_tree(
            plant, scene_graph, targets, q0, p, moving_obstacles, None, perceived, known_prefix
        )
        return rmp, rmp.build(builder, active_sets=active_sets)
    subtrees = {}
    for arm in ARMS:
        mine = [t for t in targets if t.arm == arm]
        rmp = _yumi_tree(
            plant, scene_graph, mine, q0, p, moving_obstacles, arm, perceived, known_prefix
        )
        subtrees[arm] = (rmp, rmp.build(name=f"rmpflow_{arm}", active_sets=active_sets))
    controller = combine_subtree_controllers(subtrees, builder, name="rmpflow_per_arm")
    return subtrees[ARMS[0]][0], controller


def _yumi_tree(
    plant,
    scene_graph,
    targets,
    q0,
    p: YumiRmpParams,
    moving_obstacles,
    arm: str | None,
    perceived: bool = False,
    known_prefix: str | None = OBSTACLE_PREFIX,
) -> RmpFlowBuilder:
    """The YuMi tree's declarations, on both arms (``arm`` None) or one arm's root."""
    rmp = RmpFlowBuilder(plant, root_joints=None if arm is None else arm_joint_names(arm))
    add_tcp_targets(rmp, targets, p.attractor_leaf(), p.axis_leaf())
    collision = p.collision_leaf()
    rmp.add_control_points(load_control_points(), leaf=collision)
    if known_prefix is not None:
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix=known_prefix)
    if perceived:
        rmp.add_perceived_obstacles()
    for obstacle in moving_obstacles:
        rmp.add_obstacle(obstacle.name, obstacle.shape, obstacle.X_WO)
    if p.self_collision:
        rmp.add_self_collision(
            scene_graph, q0, leaf=collision, selection=yumi_self_collision_pairs(q0, arm)
        )
    root = rmp.task_maps.root
    add_joint_space_leaves(rmp, p, q0 if root is None else q0[root])
    return rmp


@lru_cache(maxsize=8)
def _cached_pairs(q0: tuple[float, ...], arm: str | None) -> SelfCollisionPairs:
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_yumi(plant)
    plant.Finalize()
    rmp = RmpFlowBuilder(plant, root_joints=None if arm is None else arm_joint_names(arm))
    rmp.add_control_points(load_control_points())
    return rmp.add_self_collision(scene_graph, np.asarray(q0))


def yumi_self_collision_pairs(q0: np.ndarray, arm: str | None = None) -> SelfCollisionPairs:
    """The YuMi's self-collision pairs for posture ``q0`` (both arms, or ``arm``'s root).

    The rule of :mod:`rmp_drake.kinematics.self_collision` on the robot alone (its control
    points and torso), computed once per ``(q0, arm)`` and reused by every controller
    built for the same posture (the scene does not enter it).
    """
    return _cached_pairs(tuple(float(v) for v in q0), arm)


def arm_obstructions(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    q: np.ndarray,
    params: YumiRmpParams | None = None,
) -> dict[str, list[str]]:
    """What holds each arm's TCP away from an exact convergence at ``q``.

    An arm is *obstructed* when a leaf other than its attractors exerts a force on it at
    rest: a control point of the arm within the collision radius of influence ``r_w`` of
    an obstacle, or a joint of the arm within the joint-limit barrier (``ℓ_b`` of a
    limit). An unobstructed target converges exactly (up to the posture's small pull in
    the null space); an obstructed one settles where the forces balance.

    Args:
        plant: The finalized plant with the YuMi and the scene.
        scene_graph: Its SceneGraph (obstacles are the ``obstacle::*`` geometries).
        q: Positions (14).
        params: The controller's parameters (default :class:`YumiRmpParams`).

    Returns:
        ``{"right": [...], "left": [...]}``: one short reason per obstruction (empty
        when unobstructed), e.g. ``"gripper_r_base 12.3 mm from cylinder_1"``.
    """
    p = params or YumiRmpParams()
    points = load_control_points()
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(points)
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix=OBSTACLE_PREFIX)
    maps = rmp.task_maps
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(q, dtype=float))
    C, O = len(maps.control_points), len(maps.obstacles)
    s = maps.compute(context)["distance"].y.reshape(C, O)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    out: dict[str, list[str]] = {"right": [], "left": []}
    for arm in out:
        bodies = set(arm_body_names(arm))
        rows = [c for c, point in enumerate(points) if point.body in bodies]
        c, o = np.unravel_index(np.argmin(s[rows]), (len(rows), O))
        if s[rows][c, o] < p.collision_r_w:
            obstacle = maps.obstacles[o].name.removeprefix(OBSTACLE_PREFIX)
            out[arm].append(f"{points[rows[c]].body} {1000 * s[rows][c, o]:.1f} mm from {obstacle}")
        for name, i in zip(arm_joint_names(arm), arm_position_indices(plant, arm), strict=True):
            margin = min(q[i] - lower[i], upper[i] - q[i])
            if margin < p.joint_limit_barrier_length:
                out[arm].append(f"{name} {margin:.3f} rad from its limit")
    return out
