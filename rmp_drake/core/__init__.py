"""The pure-numpy core of rmp_drake: RMP algebra, task maps, the RMP-tree, GDS helpers.

Nothing here imports Drake (a test checks it); the formulas are docs/math.md §1–§3.
The leaf policies are :mod:`rmp_drake.core.leaves`.

Example::

    import numpy as np
    from rmp_drake.core import RmpRoot, SphereDistanceMap, TargetOffsetMap
    from rmp_drake.core.leaves import AttractorRmp, CollisionRmp

    root = RmpRoot(dim=2)
    root.add_child("obstacle", SphereDistanceMap([[0.0, 0.0]], [0.3]), CollisionRmp())
    root.add_child("goal", TargetOffsetMap([1.0, 0.0]), AttractorRmp(2))
    qdd = root.solve(np.array([-1.0, 0.1]), np.zeros(2)).qdd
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
from rmp_drake.core.rmp import (
    RESOLVE_RCOND,
    Rmp,
    check_finite,
    resolve,
)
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
