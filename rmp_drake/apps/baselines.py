"""The operational-space baselines of Appendix E (docs/math.md §6) as RMP trees with other leaves.

- **PF-basic**: the same control points and TCP attractor as RMPflow, but a collision
  controller on each control point's own 3-D position space with a constant isotropic
  metric ``G_o = w_o^max I``, and the attractor ``G_a = w_a^max I`` (eq. 23 attractor,
  :class:`OriginalAttractorRmp` with ``metric="constant"``). No curvature terms exist.
- **PF-nonlinear**: as PF-basic with ``G_o = w_o(s) I`` and ``G_a = w_a(x) I`` from
  RMPflow's weight functions (D.3 ``w(s)`` and D.4 ``w(x)``); curvature terms ignored.
- **Scalings** multiply (obstacle metric, C-space posture metric): ``low`` (3, 10),
  ``med`` (5, 50), ``high`` (10, 100); ``none`` keeps RMPflow's weights.

The collision controller of control point ``C`` against obstacle ``O`` is
``a = α (1 − s/r_w)₊ n̂ − η min(0, ṡ) n̂`` — the same repulsive profile as RMPflow's
D.3 leaf, plus damping of the approach speed — applied along the obstacle normal
``n̂ = ∇φ_O(p_WC)``, with its metric on all three directions of the point.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import GeometrySet, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.apps.yumi_rmpflow import (
    YumiRmpParams,
    add_joint_space_leaves,
    add_tcp_targets,
    check_one_target_per_arm,
    yumi_control_points,
)
from rmp_drake.core.leaves.attractor import OriginalAttractorRmp
from rmp_drake.core.leaves.base import GdsSpec, LeafRmp
from rmp_drake.core.renames import renamed_parameters
from rmp_drake.core.rmp import Rmp
from rmp_drake.drake.builder import RmpFlowBuilder
from rmp_drake.drake.obstacle_distance import from_drake_shape
from rmp_drake.scenario import Target
from rmp_drake.yumi import OBSTACLE_PREFIX

#: (obstacle metric scale, C-space posture metric scale) per scaling name (docs/math.md §6).
SCALINGS: dict[str, tuple[float, float]] = {
    "none": (1.0, 1.0),
    "low": (3.0, 10.0),
    "med": (5.0, 50.0),
    "high": (10.0, 100.0),
}
#: Unscaled obstacle metric weight ``w_o^max`` of the baselines (the attractor's far
#: weight ``w_l``; scalings multiply it).
PF_OBSTACLE_WEIGHT = 1.0
#: The baseline kinds.
KINDS = ("pf_basic", "pf_nonlinear")


class PotentialFieldObstacleRmp(LeafRmp):
    """Collision controllers on control-point positions (3-D), against static obstacles.

    Instance ``k`` is control point ``k`` (``x = p_WC``); for each obstacle ``O`` it adds
    ``[G_o a, G_o]`` with ``a`` the repulsion along the normal (module docstring) and
    ``G_o = w_max I`` (``nonlinear=False``) or ``w(s) I`` with ``w(s) = w_max·(r_w − s)₊²/s``
    clipped to ``w_max·r_w`` as ``s → 0`` (``nonlinear=True``; the D.3 weight, bounded so
    the metric stays finite in contact).

    Args (symbols of the module docstring and docs/math.md §6, unit):
        obstacles: ``(shape, X_WO)`` pairs (``pydrake.geometry`` shapes).
        radii: Control-point radii, shape ``(K,)`` (m).
        influence_radius: ``r_w > 0``, the activation distance (m).
        repulsion: ``α ≥ 0``, the repulsive acceleration at contact (m/s²).
        damping: ``η ≥ 0``, the approach damping rate (1/s).
        weight: ``w_max > 0``, the metric weight (see above); dimensionless.
        nonlinear: Distance-dependent weight (PF-nonlinear) instead of constant.
    """

    dim = 3

    @renamed_parameters(r_w="influence_radius", alpha="repulsion", eta="damping", w_max="weight")
    def __init__(
        self,
        obstacles: list[tuple[object, RigidTransform]],
        radii: np.ndarray,
        *,
        influence_radius: float = 0.12,
        repulsion: float = 10.0,
        damping: float = 2.0,
        weight: float = 1.0,
        nonlinear: bool = False,
    ) -> None:
        r_w, alpha, eta, w_max = influence_radius, repulsion, damping, weight
        for name, value, low in (("influence_radius", r_w, 0.0), ("weight", w_max, 0.0)):
            if not (np.isfinite(value) and value > low):
                raise ValueError(f"PotentialFieldObstacleRmp: {name} must be > 0, got {value}")
        for name, value in (("repulsion", alpha), ("damping", eta)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"PotentialFieldObstacleRmp: {name} must be ≥ 0, got {value}")
        self.radii = np.asarray(radii, dtype=float).reshape(-1)
        self.batch_size = self.radii.size
        self.shapes = [
            (from_drake_shape(s), X.rotation().matrix(), X.translation()) for s, X in obstacles
        ]
        self.r_w, self.alpha, self.eta, self.w_max = r_w, alpha, eta, w_max
        self.nonlinear = nonlinear

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs of the ``K`` control points at ``(x, ẋ)`` (``(K, 3)``)."""
        K = x.shape[0]
        f = np.zeros((K, 3))
        w_total = np.zeros(K)
        for shape, R, p in self.shapes:
            phi, n, _ = shape.distance(x, R, p)
            s = phi - self.radii
            sd = np.sum(n * xd, axis=1)
            a = self.alpha * np.clip(1.0 - s / self.r_w, 0.0, None) - self.eta * np.minimum(sd, 0)
            a = np.where(s < self.r_w, a, 0.0)
            if self.nonlinear:
                s_pos = np.maximum(s, self.r_w * 1e-3)
                w = np.minimum(np.clip(self.r_w - s_pos, 0, None) ** 2 / s_pos, self.r_w)
                w = self.w_max * w
            else:
                w = np.where(s < self.r_w, self.w_max, 0.0)
            f += (w * a)[:, None] * n
            w_total += w
        return Rmp(f, w_total[:, None, None] * np.eye(3))

    def gds(self, k: int = 0) -> GdsSpec:
        """Not a GDS (curvature ignored, velocity-gated damping): raises."""
        raise NotImplementedError(
            "PotentialFieldObstacleRmp is an operational-space baseline, not a GDS"
        )


def _scene_obstacles(plant: MultibodyPlant, scene_graph: SceneGraph):
    inspector = scene_graph.model_inspector()
    out = []
    ids = inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity)
    for gid in sorted(ids, key=inspector.GetName):  # a stable order (the set has none)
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
    points = yumi_control_points()
    rmp.add_control_points(points)
    obstacle_leaf = PotentialFieldObstacleRmp(
        _scene_obstacles(plant, scene_graph),
        np.array([c.radius for c in points]),
        influence_radius=p.pf_r_w,
        repulsion=p.pf_alpha,
        damping=p.pf_approach_damping,
        weight=obstacle_scale * PF_OBSTACLE_WEIGHT,
        nonlinear=kind == "pf_nonlinear",
    )
    rmp.add_leaf("pf_obstacles", "point", np.arange(len(points)), obstacle_leaf)
    add_joint_space_leaves(rmp, p, q0, posture_scale)
    return rmp, rmp.build(builder)
