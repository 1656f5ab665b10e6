"""The leaf RMPs (Appendix D policies), pure numpy: every leaf kind of rmp_drake.

Each kind is one class evaluating ``K`` instances of its task space at once, with
closed-form curvature terms and :meth:`~rmp_drake.core.leaves.base.LeafRmp.gds`
describing instance ``k`` as a GDS. Parameters, their paper symbols, equations, units
and defaults: docs/policies.md; the formulas: docs/math.md §5.

==========================  =================================================================
class                       policy
==========================  =================================================================
:class:`AttractorRmp`       GDS attractor on ``x = y − y_goal`` (eqs. 21, 24–27)
:class:`AxisTargetRmp`      the attractor on a frame-axis space (Fig. 6)
:class:`OriginalAttractorRmp`  eq. 23 attractor of the operational-space baselines
:class:`CollisionRmp`       the default collision GDS: bounded force and metric (§5.6)
:class:`D3CollisionRmp`     the literal Appendix D.3 collision leaf (eqs. 17–19)
:class:`BarrierCollisionRmp`  the Section 3.6 barrier (the authors' ``CollisionAvoidance``)
:class:`JointLimitRmp`      joint limits (eqs. 33, 39) with an optional position barrier
:class:`VelocityLimitRmp`   joint speed limits (§5.7)
:class:`PostureRmp`         C-space posture (§5.5)
:class:`DampingRmp`         C-space damping (§5.5; the authors' ``Damper``)
:class:`GdsLeafRmp`         any user GDS, curvature terms found numerically
==========================  =================================================================

Example::

    from rmp_drake.core import RmpRoot, TargetOffsetMap
    from rmp_drake.core.leaves import AttractorRmp

    root = RmpRoot(dim=2)
    root.add_child("goal", TargetOffsetMap([1.0, 0.0]), AttractorRmp(2))
"""

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.attractor_original import OriginalAttractorRmp
from rmp_drake.core.leaves.axis import (
    AxisTargetRmp,
    AxisTargets,
    axis_targets,
)
from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
)
from rmp_drake.core.leaves.collision import (
    BarrierCollisionRmp,
    D3CollisionRmp,
)
from rmp_drake.core.leaves.collision_bounded import CollisionRmp
from rmp_drake.core.leaves.generic import GdsLeafRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import (
    DampingRmp,
    PostureRmp,
)
from rmp_drake.core.leaves.velocity_limits import VelocityLimitRmp

__all__ = [
    "AttractorRmp",
    "AxisTargetRmp",
    "AxisTargets",
    "BarrierCollisionRmp",
    "CollisionRmp",
    "D3CollisionRmp",
    "DampingRmp",
    "GdsLeafRmp",
    "GdsSpec",
    "JointLimitRmp",
    "LeafRmp",
    "OriginalAttractorRmp",
    "PostureRmp",
    "VelocityLimitRmp",
    "axis_targets",
]
