"""Default leaves of :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`: a working
controller on a robot it has never seen (docs/policies.md, "Defaults").

The defaults are the YuMi's tuned parameters written in terms a new robot supplies:
every length of the collision RMP is tied to the control point's radius (a robot drawn
with 5 cm spheres gets the YuMi's 5 cm radius of influence, one with 2 cm spheres a
2 cm one), the posture is an acceleration policy on a small metric (it fills only the
directions the tasks leave free), and the joint barrier resists a generalized force
about seven times the attractor's largest pull (``w_u γ_p``).

Units: SI (m, rad, s); forces are in the tree's units (metric × acceleration).
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.axis import AxisTargetRmp
from rmp_drake.core.leaves.collision_bounded import CollisionRmp

#: The origin attractor (docs/math.md §5.3): 15 m/s² saturated pull beyond ~2/η = 7 cm,
#: weight rising from 1 to 10 within σ = 0.2 m of the goal.
ATTRACTOR = dict(
    gain=15.0,
    damping=6.0,
    sharpness=30.0,
    weight_goal=10.0,
    weight_far=1.0,
    blend_length=0.2,
    isotropy_length=0.2,
)
#: The axis attractors of a pose target (in unit-axis units, ≈ rad/s²).
AXIS_ATTRACTOR = dict(gain=20.0, damping=8.0)
#: The collision RMP (docs/math.md §5.6) apart from its lengths; ``r_w`` is the control
#: point's radius (at least :data:`MIN_RADIUS_OF_INFLUENCE`) and ``ℓ = r_w / 10``.
COLLISION = dict(weight=100.0, rest_fraction=0.1, speed_scale=0.1, repulsion=30.0, damping=50.0)
#: Smallest radius of influence of a control point (m), for points of radius ~0.
MIN_RADIUS_OF_INFLUENCE = 0.02
#: Contact length as a fraction of the radius of influence.
CONTACT_LENGTH_FRACTION = 0.1
#: The joint-limit RMP with its position barrier (docs/math.md §5.4).
JOINT_LIMITS = dict(
    speed_scale=0.3, weight=0.1, barrier_length=0.2, barrier_force=100.0, barrier_weight=10.0
)
#: The joint-velocity-limit RMP (docs/math.md §5.7).
VELOCITY_LIMITS = dict(onset=0.8, weight=10.0, damping=50.0)
#: The C-space posture (docs/math.md §5.5): an acceleration policy on the metric 0.1 I.
POSTURE = dict(gain=1.0, damping=15.0, weight=0.1)
#: The C-space damping ``[−γBq̇, B]`` with ``γ = damping`` and ``B = weight · I``.
DAMPING = dict(damping=1.0, weight=0.01)


def default_attractor() -> AttractorRmp:
    """The default 3-D origin attractor (:data:`ATTRACTOR`)."""
    return AttractorRmp(3, **ATTRACTOR)


def default_axis_attractor() -> AxisTargetRmp:
    """The default axis attractor of a pose target (:data:`AXIS_ATTRACTOR`)."""
    return AxisTargetRmp(**AXIS_ATTRACTOR)


def default_collision(radii: np.ndarray, num_obstacles: int) -> CollisionRmp:
    """The default collision RMP on every (control point, obstacle) distance.

    Args:
        radii: The control points' radii, shape ``(C,)`` (m).
        num_obstacles: ``O``; the distances are ordered point-major (``c·O + o``).

    Returns:
        A :class:`CollisionRmp` with ``C·O`` instances, ``r_w`` the point's radius
        (at least :data:`MIN_RADIUS_OF_INFLUENCE`) and ``ℓ = r_w/10``.
    """
    r_w = np.repeat(
        np.maximum(np.asarray(radii, dtype=float), MIN_RADIUS_OF_INFLUENCE), num_obstacles
    )
    return CollisionRmp(
        influence_radius=r_w, contact_length=CONTACT_LENGTH_FRACTION * r_w, **COLLISION
    )
