"""Tests of the joint-limit leaf (docs/math.md §5.4: eqs. 33, 39, Lemma 8)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from leaf_checks import (
    RTOL,
    assert_batch_equals_single,
    assert_natural_form_is_gds,
    difference_quotients,
    integrate_alone,
    metric_and_rate,
)
from numerics import assert_equal_to_rounding

from rmp_drake.core.leaves.joint_limits import JointLimitRmp

SETTINGS = settings(max_examples=60, deadline=None)
LOWER, UPPER = -1.2, 0.8


def positions():
    """Joint positions: anywhere, at and just inside/outside each limit, far outside."""
    edges = [LOWER, UPPER, LOWER + 1e-9, UPPER - 1e-9, LOWER + 1e-4, UPPER - 1e-4]
    edges += [LOWER - 1e-9, UPPER + 1e-9, LOWER - 1.0, UPPER + 5.0, -0.2]
    return st.one_of(st.floats(LOWER - 0.3, UPPER + 0.3), st.sampled_from(edges))


#: Rates: anywhere, and 0, tiny, small and large ones on both sides.
rates = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, 1e-9, -1e-9, 0.05, -0.05, 40.0, -40.0]),
)
states = st.lists(st.tuples(positions(), rates), min_size=1, max_size=6).map(
    lambda p: (np.array(p)[:, :1], np.array(p)[:, 1:])
)
LEAVES = {
    "default": lambda: JointLimitRmp(LOWER, UPPER),
    "tuned": lambda: JointLimitRmp(
        LOWER, UPPER, q0=0.5, speed_scale=0.5, gain=3.0, damping=0.7, weight=2.5, metric_cap=1e4
    ),
    "barrier": lambda: JointLimitRmp(
        LOWER,
        UPPER,
        speed_scale=0.3,
        weight=0.1,
        barrier_length=0.2,
        barrier_force=80.0,
        barrier_weight=5.0,
        barrier_damping=40.0,
    ),
}


def _eq33(q, qd, lower, upper, sigma):
    """``b`` of eq. 33 exactly as the paper writes it (with s clamped to [0, 1])."""
    s = np.clip((q - lower) / (upper - lower), 0.0, 1.0)
    d = 4 * s * (1 - s)
    alpha_u = 1 - np.exp(-(np.maximum(qd, 0) ** 2) / (2 * sigma**2))
    alpha_l = 1 - np.exp(-(np.minimum(qd, 0) ** 2) / (2 * sigma**2))
    return s * (alpha_u * d + (1 - alpha_u)) + (1 - s) * (alpha_l * d + (1 - alpha_l))


@pytest.mark.parametrize("name", LEAVES)
@SETTINGS
@given(state=states)
def test_natural_form_matches_generic_gds(name, state):
    leaf = LEAVES[name]()
    x, xd = state
    assert_natural_form_is_gds(leaf, x, xd)


@pytest.mark.parametrize("name", LEAVES)
@SETTINGS
@given(state=states)
def test_lemma8_and_theorem2(name, state):
    # Lemma 8: q̇ ∂a/∂q̇ ≥ 0 (difference quotients of the GDS metric), so Ξ_A ≥ 0 and M > 0.
    leaf = LEAVES[name]()
    x, xd = state
    rmp = leaf(x, xd)
    for k in range(x.shape[0]):
        A, rate, error = metric_and_rate(leaf, x, xd, k)
        assert rate >= -error
        assert rmp.M[k, 0, 0] - A >= -1e-12 * rmp.M[k, 0, 0]  # Ξ_A ≥ 0
        assert rmp.M[k, 0, 0] >= A > 0.0


@SETTINGS
@given(state=states, sigma=st.floats(0.05, 2.0), a_max=st.floats(10.0, 1e8))
def test_metric_is_eq33_softened(state, sigma, a_max):
    x, xd = state
    leaf = JointLimitRmp(
        LOWER, UPPER, speed_scale=sigma, gain=0.0, damping=0.0, weight=1.0, metric_cap=a_max
    )
    A = np.array([leaf.gds(k).G(x[k], xd[k])[0, 0] for k in range(x.shape[0])])
    b = _eq33(x[:, 0], xd[:, 0], LOWER, UPPER, sigma)
    eps = 1 / (np.sqrt(a_max) - 1)
    np.testing.assert_allclose(A, ((1 + eps) / (b + eps)) ** 2, rtol=1e-8)
    assert np.all(A <= a_max * (1 + 1e-12)) and np.all(A >= 1 - 1e-12)
    # Where b is not tiny the softening is O(ε): a = b⁻² up to 3ε/b relative.
    big = b > 0.1
    np.testing.assert_allclose(A[big], b[big] ** -2.0, rtol=30 * eps + 1e-12)


def test_metric_grows_only_near_a_limit_and_moving_toward_it():
    leaf = JointLimitRmp(-1.0, 1.0, speed_scale=0.1, gain=0.0, damping=0.0)

    def A(q, qd):
        return leaf(np.array([[q]]), np.array([[qd]])).M[0, 0, 0]

    assert A(0.99, 0.0) == 1.0 and A(0.0, 5.0) == 1.0  # at rest; mid-range (s = ½)
    assert A(0.99, 0.5) > 1e3  # near the upper limit, toward it
    assert A(0.99, -0.5) < 1.01  # near the upper limit, away from it
    assert A(-0.99, -0.5) > 1e3 and A(-0.99, 0.5) < 1.01


def test_energy_never_increases():
    def limits(x):
        return np.concatenate([x - LOWER, x - UPPER], axis=1)

    rng = np.random.default_rng(4)
    x = rng.uniform(LOWER + 0.05, UPPER - 0.05, (100, 1))
    xd = rng.uniform(-1.5, 1.5, (100, 1))
    for leaf in (JointLimitRmp(LOWER, UPPER, damping=0.5), LEAVES["tuned"](), LEAVES["barrier"]()):
        # Alone, the leaf slows a joint but does not stop it at a limit (its metric is
        # finite for finite speed); past a limit ξ_A is 0 (s is clamped), so the force
        # jumps there: the integrator locates those crossings.
        run = integrate_alone(leaf, x, xd, T=3.0, events=limits)
        assert run.unfinished == 0
        assert run.excess <= 0.0, run.excess


def _power(leaf, k, x, xd, f):
    """``V̇ = q̇ (f + ξ_A + ∂Φ)`` of the GDS energy along ``M q̈ = f`` (1-D), with
    ``ξ_A = ½ q̇² ∂G/∂q`` and ``∂Φ`` by difference quotients: ``{stencil: (V̇, error bound)}``
    (one stencil for both derivatives, so one side of a kink at a limit)."""
    spec = leaf.gds(k)
    dG = difference_quotients(lambda q: spec.G(q, xd)[0, 0], x, np.ones(1))
    dPhi = difference_quotients(spec.Phi, x, np.ones(1))
    speed = abs(float(xd[0]))
    return {
        name: (
            xd[0] * (f + 0.5 * xd[0] ** 2 * dG[name][0] + dPhi[name][0]),
            speed * (0.5 * speed**2 * dG[name][1] + dPhi[name][1]),
        )
        for name in dG
    }


@SETTINGS
@given(state=states)
def test_power_balance_and_literal_eq39(state):
    # GDS form: V̇ = −B q̇² = −η_d A q̇² ≤ 0. Eq. 39 adds λ η_p (q₀ − q)(a − 1) to f.
    x, xd = state
    params = dict(
        lower=LOWER, upper=UPPER, q0=0.1, speed_scale=0.2, gain=2.0, damping=0.3, weight=1.5
    )
    gds_form, literal = JointLimitRmp(**params), JointLimitRmp(**params, literal_eq39=True)
    rmp, rmp39 = gds_form(x, xd), literal(x, xd)
    np.testing.assert_array_equal(rmp.M, rmp39.M)  # the same metric code on the same inputs
    for k in range(x.shape[0]):
        A = gds_form.gds(k).G(x[k], xd[k])[0, 0]
        power = _power(gds_form, k, x[k], xd[k], rmp.f[k, 0])
        # Within the quotients' error bound, plus RTOL of the power's largest term.
        scale = abs(xd[k, 0]) * (abs(rmp.f[k, 0]) + abs(rmp.M[k, 0, 0] * xd[k, 0] ** 2))
        expected = -0.3 * A * xd[k, 0] ** 2
        assert any(abs(v - expected) <= e + RTOL * scale for v, e in power.values()), power
        extra = 1.5 * 2.0 * (0.1 - x[k, 0]) * (A / 1.5 - 1.0)
        np.testing.assert_allclose(rmp39.f[k, 0] - rmp.f[k, 0], extra, rtol=1e-9, atol=1e-12)
    with pytest.raises(NotImplementedError):
        literal.gds(0)


def test_literal_eq39_can_inject_energy_while_the_gds_form_cannot():
    # From the centre side toward the upper limit, eq. 39's extra force does positive work.
    kw = dict(lower=-1.0, upper=1.0, q0=0.0, speed_scale=0.2, gain=1.0, damping=0.05)
    gds_form, literal = JointLimitRmp(**kw), JointLimitRmp(**kw, literal_eq39=True)
    x, xd = np.array([[-0.5]]), np.array([[0.3]])
    power_gds, error_gds = _power(gds_form, 0, x[0], xd[0], gds_form(x, xd).f[0, 0])["central"]
    power_39, error_39 = _power(gds_form, 0, x[0], xd[0], literal(x, xd).f[0, 0])["central"]
    assert power_gds + error_gds < 0.0 < power_39 - error_39


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(1, 8))
def test_vectorized_equals_single(seed, K):
    rng = np.random.default_rng(seed)
    lower = rng.uniform(-2.0, -0.5, K)
    upper = rng.uniform(0.5, 2.0, K)
    params = dict(
        lower=lower,
        upper=upper,
        q0=rng.uniform(lower, upper),
        speed_scale=rng.uniform(0.05, 1.0, K),
        gain=rng.uniform(0.0, 3.0, K),
        damping=rng.uniform(0.0, 3.0, K),
        weight=rng.uniform(0.1, 3.0, K),
        metric_cap=rng.uniform(2.0, 1e8, K),
    )
    x, xd = rng.uniform(-2.5, 2.5, (K, 1)), rng.uniform(-3.0, 3.0, (K, 1))
    for literal in (False, True):
        make = functools.partial(JointLimitRmp, literal_eq39=literal)
        assert_batch_equals_single(make, params, x, xd)


def test_finite_at_and_beyond_limits_and_at_extreme_speeds():
    leaf = JointLimitRmp(-1.0, 1.0, speed_scale=0.01)
    q = np.array([[-5.0], [-1.0], [-1.0 + 1e-12], [0.0], [1.0 - 1e-12], [1.0], [7.0]])
    for v in (-1e8, -1.0, 0.0, 1.0, 1e8):
        rmp = leaf(q, np.full_like(q, v))
        assert np.all(np.isfinite(rmp.f)) and np.all(np.isfinite(rmp.M))
        assert np.all(rmp.M[:, 0, 0] >= 1.0)
    # Beyond a limit the metric is the limit's (s clamped) and ξ_A = 0 there.
    out = leaf(np.array([[1.0], [3.0]]), np.array([[0.02], [0.02]]))
    assert_equal_to_rounding(out.M[0], out.M[1])  # the same formulas on the clamped s


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(lower=1.0, upper=1.0), "upper"),
        (dict(lower=1.0, upper=0.0), "upper"),
        (dict(lower=np.nan, upper=1.0), "lower"),
        (dict(lower=0.0, upper=np.inf), "upper"),
        (dict(lower=0.0, upper=1.0, q0=2.0), "q0"),
        (dict(lower=0.0, upper=1.0, speed_scale=0.0), "speed_scale"),
        (dict(lower=0.0, upper=1.0, gain=-1.0), "gain"),
        (dict(lower=0.0, upper=1.0, damping=-1.0), "damping"),
        (dict(lower=0.0, upper=1.0, weight=0.0), "weight"),
        (dict(lower=0.0, upper=1.0, metric_cap=1.0), "metric_cap"),
        (dict(lower=np.zeros((2, 2)), upper=1.0), "lower"),
        (dict(lower=np.zeros(2), upper=np.ones(3)), "K"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        JointLimitRmp(**kwargs)


def test_bad_input_raises():
    leaf = JointLimitRmp(np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[0.1], [np.nan]]), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.zeros((2, 1)), np.array([[np.inf], [0.0]]))
    with pytest.raises(ValueError, match="shape"):
        leaf(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="K"):
        leaf(np.zeros((3, 1)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="out of range"):
        leaf.gds(2)


@pytest.mark.parametrize("force", [5.0, 20.0])
@pytest.mark.parametrize("v0", [0.0, 1.0])
def test_barrier_holds_the_limit_against_a_constant_pull(force, v0):
    # A joint pulled toward its upper limit by a constant generalized force F (another
    # leaf of the tree, with a unit metric), entering the barrier (d_u = ℓ_b) at rest or
    # at 1 rad/s, integrated exactly at a 4 ms control period: it never leaves its range
    # and settles where the barrier balances the pull. (The barrier's potential height is
    # F_b ℓ_b/3, so pulls up to F_b/4 entering at these speeds are held before the limit.)
    leaf = LEAVES["barrier"]()
    h, F_b, ell = 0.004, 80.0, 0.2
    q, v, peak = np.array([[UPPER - ell]]), np.array([[v0]]), -np.inf
    for _ in range(3000):
        rmp = leaf(q, v)
        a = (force + rmp.f) / (1.0 + rmp.M[:, :, 0])
        q, v = q + h * v + 0.5 * h * h * a, v + h * a
        peak = max(peak, float(q[0, 0]))
    assert peak < UPPER
    assert abs(float(v[0, 0])) < 1e-6  # settled
    # At rest: F + F_b (c_l² − c_u²) + λ η_p (q₀ − q) = 0 (the leaf's own force, exactly).
    rest = leaf(q, np.zeros_like(q)).f[0, 0]
    np.testing.assert_allclose(rest, -force, rtol=1e-6)
    c_u = 1.0 - (UPPER - float(q[0, 0])) / ell
    centring = 0.1 * 1.0 * (0.5 * (LOWER + UPPER) - float(q[0, 0]))
    np.testing.assert_allclose(F_b * c_u**2, force + centring, rtol=1e-9)
