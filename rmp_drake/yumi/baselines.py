"""The operational-space baselines of Appendix E (docs/math.md §6) as RMP trees.

- **PF-basic**: the same control points and TCP attractor as RMPflow, but a collision
  controller on each control point's own 3-D position space with a constant isotropic
  metric ``G_o = w_o^max I``, and the attractor ``G_a = w_a^max I`` (eq. 23 attractor,
  :class:`OriginalAttractorRmp` with ``metric="constant"``). No curvature terms exist.
- **PF-nonlinear**: as PF-basic with ``G_o = w_o(s) I`` and ``G_a = w_a(x) I`` from
  RMPflow's weight functions; curvature terms ignored (common OSC practice).
- **Scalings** multiply (obstacle metric, C-space posture metric): ``low`` (3, 10),
  ``med`` (5, 50), ``high`` (10, 100); ``none`` keeps the weights matching RMPflow.

What "matching RMPflow" means here (Appendix E.1: "w_o^max matching the value RMPflow
uses", "weight functions matching RMPflow"), all read from :class:`YumiRmpParams`:

- ``w_o^max`` is RMPflow's collision weight at contact, ``κ`` (``collision_kappa``);
  ``w_o(s) = κ (1 − s/r_w)₊² / (1 + s/ℓ)`` is RMPflow's collision weight (the bounded
  D.3 weight of :class:`~rmp_drake.core.leaves.collision_bounded.CollisionRmp`,
  continued along its tangent below contact), with RMPflow's ``r_w`` and ``ℓ``.
- ``w_a^max`` is the attractor's weight at the target ``w_u``; ``w_a(x)`` its blend
  from ``w_l`` far away to ``w_u`` at the target.
- The collision controller is RMPflow's collision acceleration along the obstacle
  normal ``n̂ = ∇φ_O(p_WC)``: ``a = α (1 − s/r_w)₊ − k_d γ(ṡ) ṡ`` (RMPflow's rest
  repulsion ``α`` and velocity-gated approach braking ``k_d γ(ṡ)``,
  ``γ = 1 − exp(−ṡ²/2σ²)`` for ``ṡ < 0``); its metric acts on all three directions of
  the point and is zero beyond ``r_w`` (where the controller is zero).

So only the metrics differ from RMPflow: isotropic instead of stretched along the
obstacle normal and gated by the approach speed.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.core.leaves.attractor_original import OriginalAttractorRmp
from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
)
from rmp_drake.core.rmp import Rmp
from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids
from rmp_drake.scenario.model import Target
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    add_joint_space_leaves,
    add_tcp_targets,
    check_one_target_per_arm,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    load_control_points,
)

#: (obstacle metric scale, C-space posture metric scale) per scaling name (docs/math.md §6).
SCALINGS: dict[str, tuple[float, float]] = {
    "none": (1.0, 1.0),
    "low": (3.0, 10.0),
    "med": (5.0, 50.0),
    "high": (10.0, 100.0),
}
#: The baseline kinds.
KINDS = ("pf_basic", "pf_nonlinear")


class PotentialFieldObstacleRmp(LeafRmp):
    """Collision controllers on control-point positions (3-D), against static obstacles.

    Instance ``k`` is control point ``k`` (``x = p_WC``); for each obstacle ``O`` within
    ``r_w`` it adds ``[G_o a n̂, G_o]`` with ``a`` the acceleration along the normal (module
    docstring) and ``G_o = w_max I`` (``nonlinear=False``) or ``w(s) I`` with
    ``w(s) = w_max (1 − s/r_w)₊²/(1 + s/ℓ)`` (``nonlinear=True``; below contact its
    tangent ``w_max (1 − (2/r_w + 1/ℓ) s)``, so it stays finite).

    Args (symbols of the module docstring and docs/math.md §6, unit):
        obstacles: ``(shape, X_WO)`` pairs (``pydrake.geometry`` shapes).
        radii: Control-point radii, shape ``(K,)`` (m).
        influence_radius: ``r_w > 0``, the activation distance (m).
        repulsion: ``α ≥ 0``, the rest repulsion at contact (m/s²).
        damping: ``k_d ≥ 0``, the approach braking rate (1/s).
        speed_scale: ``σ > 0``, the approach-speed scale of the braking gate (m/s).
        contact_length: ``ℓ > 0``, the contact length of the nonlinear weight (m).
        weight: ``w_max > 0``, the metric weight at contact (see above); dimensionless.
        nonlinear: Distance-dependent weight (PF-nonlinear) instead of constant.
    """

    dim = 3

    def __init__(
        self,
        obstacles: list[tuple[object, RigidTransform]],
        radii: np.ndarray,
        *,
        influence_radius: float = 0.05,
        repulsion: float = 30.0,
        damping: float = 50.0,
        speed_scale: float = 0.1,
        contact_length: float = 0.005,
        weight: float = 100.0,
        nonlinear: bool = False,
    ) -> None:
        r_w, alpha, sigma, ell, w_max = (
            influence_radius,
            repulsion,
            speed_scale,
            contact_length,
            weight,
        )
        positive = (
            ("influence_radius", r_w),
            ("speed_scale", sigma),
            ("contact_length", ell),
            ("weight", w_max),
        )
        for name, value in positive:
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"PotentialFieldObstacleRmp: {name} must be > 0, got {value}")
        for name, value in (("repulsion", alpha), ("damping", damping)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"PotentialFieldObstacleRmp: {name} must be ≥ 0, got {value}")
        self.radii = np.asarray(radii, dtype=float).reshape(-1)
        self.batch_size = self.radii.size
        # All (point, obstacle) pairs in one vectorized call per shape type.
        self.obstacle_set = ObstacleSet(
            [from_drake_shape(s) for s, _ in obstacles],
            np.array([X.rotation().matrix() for _, X in obstacles]).reshape(-1, 3, 3),
            np.array([X.translation() for _, X in obstacles]).reshape(-1, 3),
        )
        self.r_w, self.alpha, self.damping, self.w_max = r_w, alpha, damping, w_max
        self.sigma, self.ell = sigma, ell
        self.nonlinear = nonlinear

    def weight(self, s: np.ndarray) -> np.ndarray:
        """The metric weight at distances ``s`` (0 beyond ``r_w``), shape of ``s``."""
        s = np.asarray(s, dtype=float)
        inside = s < self.r_w
        if not self.nonlinear:
            return np.where(inside, self.w_max, 0.0)
        s_pos = np.clip(s, 0.0, self.r_w)
        w = self.w_max * (1.0 - s_pos / self.r_w) ** 2 / (1.0 + s_pos / self.ell)
        below = self.w_max * (1.0 - (2.0 / self.r_w + 1.0 / self.ell) * s)
        return np.where(s < 0, below, np.where(inside, w, 0.0))

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs of the ``K`` control points at ``(x, ẋ)`` (``(K, 3)``)."""
        phi, n, _ = self.obstacle_set.distance(x)  # (K, O), (K, O, 3)
        s = phi - self.radii[:, None]
        sd = np.einsum("koi,ki->ko", n, xd)
        gate = np.where(sd < 0, -np.expm1(-(sd**2) / (2.0 * self.sigma**2)), 0.0)
        a = self.alpha * np.clip(1.0 - s / self.r_w, 0.0, None) - self.damping * gate * sd
        w = self.weight(s)
        f = np.einsum("ko,koi->ki", w * a, n)
        return Rmp(f, w.sum(axis=1)[:, None, None] * np.eye(3))

    def gds(self, k: int = 0) -> GdsSpec:
        """Not a GDS (isotropic metric, curvature ignored): raises."""
        raise NotImplementedError(
            "PotentialFieldObstacleRmp is an operational-space baseline, not a GDS"
        )


def _scene_obstacles(plant: MultibodyPlant, scene_graph: SceneGraph):
    inspector = scene_graph.model_inspector()
    out = []
    for gid in proximity_geometry_ids(inspector):
        if inspector.GetName(gid).startswith(OBSTACLE_PREFIX):
            if inspector.GetFrameId(gid) != inspector.world_frame_id():
                raise ValueError(f"obstacle {inspector.GetName(gid)!r} is not anchored")
            out.append((inspector.GetShape(gid), inspector.GetPoseInFrame(gid)))
    return out


def build_baseline(
    kind: str,
    scaling: str,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    targets: list[Target],
    q0: np.ndarray,
    params: YumiRmpParams | None = None,
    builder: DiagramBuilder | None = None,
) -> tuple[RmpFlowBuilder, Diagram]:
    """Builds PF-basic or PF-nonlinear for the YuMi (same inputs as the RMPflow build).

    Args:
        kind: ``"pf_basic"`` or ``"pf_nonlinear"``.
        scaling: One of :data:`SCALINGS`.
        plant: The finalized plant (YuMi + scene).
        scene_graph: Its SceneGraph (obstacles are the ``obstacle::*`` geometries).
        targets: At most one per arm; pose targets get axis attractors of the same
            original (eq. 23) form.
        q0: The posture.
        params: Shared gains (default :class:`YumiRmpParams`).
        builder: Add the controller here when given.

    Raises:
        ValueError: for an unknown kind or scaling (listing the valid ones).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown baseline kind {kind!r}; valid: {list(KINDS)}")
    if scaling not in SCALINGS:
        raise ValueError(f"unknown scaling {scaling!r}; valid: {list(SCALINGS)}")
    check_one_target_per_arm(targets)
    p = params or YumiRmpParams()
    obstacle_scale, posture_scale = SCALINGS[scaling]
    metric = "constant" if kind == "pf_basic" else "uniform"
    rmp = RmpFlowBuilder(plant)
    attractor = OriginalAttractorRmp(
        3,
        gain=p.attractor_gain,
        damping=p.attractor_damping,
        sharpness=p.attractor_eta,
        metric=metric,
        weight_goal=p.attractor_w_u,
        weight_far=p.attractor_w_l,
        blend_length=p.attractor_sigma,
    )
    axis = OriginalAttractorRmp(
        3,
        gain=p.axis_gain,
        damping=p.axis_damping,
        sharpness=2.0,
        metric=metric,
        weight_goal=10.0,
        weight_far=1.0,
        blend_length=0.5,
    )
    add_tcp_targets(rmp, targets, attractor, axis)
    points = load_control_points()
    rmp.add_control_points(points)
    obstacle_leaf = PotentialFieldObstacleRmp(
        _scene_obstacles(plant, scene_graph),
        np.array([c.radius for c in points]),
        influence_radius=p.collision_r_w,
        repulsion=p.collision_alpha,
        damping=p.collision_damping,
        speed_scale=p.collision_sigma,
        contact_length=p.collision_ell,
        weight=obstacle_scale * p.collision_kappa,
        nonlinear=kind == "pf_nonlinear",
    )
    rmp.add_leaf("pf_obstacles", "point", np.arange(len(points)), obstacle_leaf)
    add_joint_space_leaves(rmp, p, q0, posture_scale)
    return rmp, rmp.build(builder)
