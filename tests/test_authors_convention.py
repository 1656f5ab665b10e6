"""The authors' conventions: the normalized distance, the barrier's parameter
conversion to metric distances, and the 2-D example against the authors' formulas.

The reference below is this test's own transcription of the formulas of the authors'
public RMPflow code (the ``CollisionAvoidance`` and ``GoalAttractorUni`` leaves, their
distance ``‖x − c‖/R − 1``, and the root's pseudo-inverse resolve), without the code's
ad-hoc clipping of ``f`` and ``M`` (inactive away from contact).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding

from rmp_drake.core import RmpRoot, SphereDistanceMap, TargetOffsetMap
from rmp_drake.core.leaves import AttractorRmp, BarrierCollisionRmp


def authors_collision(s, sd, epsilon=0.2, alpha=1e-5, eta=0.0):
    """The barrier leaf on the normalized distance ``s``: ``(f, M)`` (scalars)."""
    w, dw = s**-4, -4.0 * s**-5
    u, du = epsilon + min(0.0, sd) * sd, 2.0 * min(0.0, sd)
    g = w * u
    xi = 0.5 * sd**2 * u * dw
    return -alpha * w * dw - xi - eta * g * sd, g + 0.5 * sd * w * du


def authors_attractor(x, xd, w_u=10.0, w_l=1.0, sigma=1.0, alpha=1.0, eta=2.0, gain=1.0):
    """The uniform goal attractor on ``x = q − q_goal``: ``(f, M)``."""
    r = np.linalg.norm(x)
    beta = np.exp(-(r**2) / (2 * sigma**2))
    w = (w_u - w_l) * beta + w_l
    s = (1 - np.exp(-2 * alpha * r)) / (1 + np.exp(-2 * alpha * r))
    grad_Phi = s / r * w * x * gain
    grad_w = -beta * (w_u - w_l) / sigma**2 * x
    xi = -0.5 * ((xd @ xd) * grad_w - 2 * np.outer(xd, xd) @ grad_w)
    return -grad_Phi - eta * w * xd - xi, w * np.eye(x.size)


def authors_qdd(q, qd, center, R, goal):
    """The authors' root: the pulled-back sum resolved by the pseudo-inverse; and ``M``."""
    delta = q - center
    d = np.linalg.norm(delta)
    s = d / R - 1.0
    J = delta / (d * R)  # row of the distance map
    Jdot_qd = (qd @ qd - (delta @ qd / d) ** 2) / (d * R)
    f_c, m_c = authors_collision(s, J @ qd)
    f_a, M_a = authors_attractor(q - goal, qd)
    f = J * (f_c - m_c * Jdot_qd) + f_a
    M = m_c * np.outer(J, J) + M_a
    return np.linalg.pinv(M) @ f, M


def our_tree(center, R, goal):
    root = RmpRoot(dim=2)
    root.add_child(
        "collision", SphereDistanceMap([center], [R], normalized=True), BarrierCollisionRmp()
    )
    root.add_child(
        "goal",
        TargetOffsetMap(goal),
        AttractorRmp(2, metric="uniform", gain=1.0, damping=2.0, sharpness=1.0),
    )
    return root


@settings(max_examples=80, deadline=None)
@given(
    st.floats(0.05, 4.0),  # distance from the surface, in radii
    st.floats(0.0, 2 * np.pi),
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(0.3, 3.0),  # R
)
def test_the_2d_example_is_the_authors_tree(gap, angle, vx, vy, R):
    """Our tree (normalized distance, BarrierCollisionRmp, AttractorRmp uniform with the
    authors' defaults) resolves to the authors' acceleration. The RMPs are the same closed
    forms summed in other orders (agreeing to ~1e-15 relative); resolving them amplifies
    that by up to the root metric's condition number (the barrier's w = gap⁻⁴ reaches
    1.6e5 here), so the tolerance is 1e-13 · cond(M) relative (1e-13 ≈ 500 ε)."""
    center, goal = np.array([0.0, 0.0]), np.array([-3.0, 3.0])
    q = center + R * (1.0 + gap) * np.array([np.cos(angle), np.sin(angle)])
    qd = np.array([vx, vy])
    ours = our_tree(center, R, goal).solve(q, qd).qdd
    theirs, M = authors_qdd(q, qd, center, R, goal)
    tol = 1e-13 * np.linalg.cond(M)
    assert np.allclose(ours, theirs, rtol=tol, atol=tol * np.abs(theirs).max())


def test_normalized_distance_is_the_metric_one_over_R():
    rng = np.random.default_rng(3)
    centers, radii = rng.normal(size=(4, 3)), rng.uniform(0.1, 2.0, 4)
    x, xd = rng.normal(size=(1, 3)) * 3, rng.normal(size=(1, 3))
    metric = SphereDistanceMap(centers, radii)(x, xd)
    normalized = SphereDistanceMap(centers, radii, normalized=True)(x, xd)
    np.testing.assert_allclose(normalized.y, (metric.y + radii[:, None]) / radii[:, None] - 1.0)
    # The same closed forms with the division by R in another place: they agree to a few
    # ulps of their largest terms, ‖x − c‖/R in y (which cancels to y) and
    # ‖ẋ‖²/(‖x − c‖ R) in J̇ẋ; J's entries are products (no cancellation).
    rho = np.linalg.norm(x - centers, axis=1)
    y_scale = float(np.max(rho / radii))
    jdot_scale = max(1.0, float(np.max(np.sum(xd**2) / (rho * radii))))
    assert_equal_to_rounding(normalized.y, metric.y / radii[:, None], scale=y_scale)
    assert_equal_to_rounding(normalized.J, metric.J / radii[:, None, None])
    assert_equal_to_rounding(
        normalized.Jdot_xdot, metric.Jdot_xdot / radii[:, None], scale=jdot_scale
    )


@pytest.mark.parametrize("R", [0.05, 0.4, 1.0, 3.0])
@pytest.mark.parametrize("cutoff", [None, 1.5])
def test_barrier_conversion_to_metric_distances(R, cutoff):
    """BarrierCollisionRmp tuned for ‖x − c‖/R − 1 (ε, α, η, s_min, r_w) is the same leaf on
    ‖x − c‖ − R with (ε R², α R⁸, η, s_min R, r_w R): the root RMPs agree to rounding,
    including below the floor and near the cut-off (docs/policies.md)."""
    eps, alpha, eta, s_min = 0.2, 1e-5, 0.7, 1e-3
    normalized = BarrierCollisionRmp(
        rest_fraction=eps,
        gain=alpha,
        damping=eta,
        distance_floor=s_min,
        influence_radius=cutoff,
    )
    metric = BarrierCollisionRmp(
        rest_fraction=eps * R**2,
        gain=alpha * R**8,
        damping=eta,
        distance_floor=s_min * R,
        influence_radius=None if cutoff is None else cutoff * R,
    )
    center = np.array([0.3, -0.2])
    trees = []
    for leaf, flag in ((normalized, True), (metric, False)):
        root = RmpRoot(dim=2)
        root.add_child("obstacle", SphereDistanceMap([center], [R], normalized=flag), leaf)
        trees.append(root)
    rng = np.random.default_rng(int(R * 100))
    # Distances in radii: below the floor, near contact, ordinary, near the cut-off.
    for gap in (5e-4, 2e-3, 0.05, 0.3, 1.0, 1.49, 2.5):
        for _ in range(5):
            direction = rng.normal(size=2)
            q = center + R * (1.0 + gap) * direction / np.linalg.norm(direction)
            qd = rng.normal(size=2) * R
            a, b = (tree.solve(q, qd) for tree in trees)
            # Parameters converted by powers of R (ε R², α R⁸) and closed forms evaluated
            # in other units: rounding of each, grown near the floor by the barrier's
            # s⁻⁴; 1e-12 of the largest entry (~4500 ulps) bounds it with margin.
            np.testing.assert_allclose(a.f, b.f, rtol=1e-12, atol=1e-12 * np.abs(a.f).max())
            np.testing.assert_allclose(a.M, b.M, rtol=1e-12, atol=1e-12 * np.abs(a.M).max())
