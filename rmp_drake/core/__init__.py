"""The pure-numpy core of rmp_drake: RMP algebra, GDS curvature terms, leaf policies.

Nothing here imports Drake (a test checks it). Spec: ``rmpflow-math.md``.
"""

from rmp_drake.core.gds import (
    curvature_G_ring,
    curvature_terms,
    curvature_Xi,
    curvature_xi,
    gds_acceleration,
    gds_rmp,
    lyapunov,
    potential_gradient,
    structured_curvature,
)
from rmp_drake.core.rmp import RESOLVE_RCOND, Rmp, check_finite, resolve
from rmp_drake.core.task_map import (
    AffineMap,
    CallableMap,
    PrecomputedMap,
    SphereDistanceMap,
    TargetOffsetMap,
    TaskMap,
    TaskMapValue,
)
from rmp_drake.core.tree import (
    LeafPolicy,
    RmpNode,
    RmpRoot,
    RootSolution,
    pullback,
    pullback_terms,
)

__all__ = [
    "RESOLVE_RCOND",
    "AffineMap",
    "CallableMap",
    "LeafPolicy",
    "PrecomputedMap",
    "Rmp",
    "RmpNode",
    "RmpRoot",
    "RootSolution",
    "SphereDistanceMap",
    "TargetOffsetMap",
    "TaskMap",
    "TaskMapValue",
    "check_finite",
    "curvature_G_ring",
    "curvature_Xi",
    "curvature_terms",
    "curvature_xi",
    "gds_acceleration",
    "gds_rmp",
    "lyapunov",
    "potential_gradient",
    "pullback",
    "pullback_terms",
    "resolve",
    "structured_curvature",
]
