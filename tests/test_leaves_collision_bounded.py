"""Tests of the non-degenerate collision GDS (docs/math.md §5.6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from leaf_checks import (
    assert_batch_equals_single,
    assert_natural_form_is_gds,
    integrate_alone,
    metric_and_rate,
)

from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.leaves.collision_bounded import CollisionRmp

SETTINGS = settings(max_examples=60, deadline=None)

CONFIGS = {
    "default": lambda: CollisionRmp(),
    "tuned": lambda: CollisionRmp(
        influence_radius=0.12,
        contact_length=0.03,
        weight=7.0,
        rest_fraction=0.5,
        speed_scale=0.4,
        repulsion=3.0,
        damping=5.0,
    ),
}


def distances(r_w: float):
    """Distances: anywhere, near and inside contact, near and beyond ``r_w``."""
    edges = [0.0, 1e-12, -1e-12, 1e-4, -1e-3, -0.02, r_w, r_w * (1 - 1e-9), r_w * (1 + 1e-9)]
    edges += [0.5 * r_w, 10.0 * r_w]
    return st.one_of(st.floats(-0.05, 2.0 * r_w), st.sampled_from(edges))


#: Rates: anywhere, and 0, tiny, small and large ones on both sides.
rates = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, -1e-8, 1e-8, -1e-3, 1e-3, -5.0, 5.0]),
)


def states(r_w: float):
    """``(x, ẋ)`` batches of 1–6 distance states."""
    pairs = st.lists(st.tuples(distances(r_w), rates), min_size=1, max_size=6)
    return pairs.map(lambda p: (np.array(p)[:, :1], np.array(p)[:, 1:]))


def _r_w(leaf: CollisionRmp) -> float:
    return float(leaf.vanishes_beyond())  # the influence radius: zero beyond it


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_natural_form_matches_generic_gds(config, data):
    # f = −∇Φ − Bṡ − ξ_G, M = G + Ξ_G from the generic helper on the leaf's own gds(k):
    # checks the closed-form curvature terms and the closed-form potential's gradient.
    leaf = CONFIGS[config]()
    x, xd = data.draw(states(_r_w(leaf)))
    assert_natural_form_is_gds(leaf, x, xd)


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_theorem2_conditions_and_metric_floor(config, data):
    # Theorem 2: ṡ ∂g/∂ṡ ≥ 0 (difference quotients, independent of the closed form), so Ξ ≥ 0;
    # and the floor g ≥ ε w(s) > 0 inside r_w: the metric never vanishes before the force.
    leaf = CONFIGS[config]()
    eps = float(leaf._params["epsilon"])
    x, xd = data.draw(states(_r_w(leaf)))
    rmp = leaf(x, xd)
    for k in range(x.shape[0]):
        g, rate, error = metric_and_rate(leaf, x, xd, k)
        assert rate >= -error
        assert rmp.M[k, 0, 0] - g >= -1e-12 * rmp.M[k, 0, 0]  # Ξ ≥ 0
        w_rest = leaf.gds(k).G(x[k], np.zeros(1))[0, 0] / eps  # w(s)
        assert g >= eps * w_rest * (1 - 1e-12)
        if x[k, 0] < _r_w(leaf):
            assert g > 0.0


def _module_docstring_rmp(p: dict[str, float], s: float, sd: float) -> tuple[float, ...]:
    """``[−∂ₛΦ − Bṡ − ξ, g + Ξ]`` of one state, written out from the module docstring, and
    the largest of the force's terms."""
    r_w, ell, kappa, eps = p["r_w"], p["ell"], p["kappa"], p["epsilon"]
    w1 = -(2.0 / r_w + 1.0 / ell)
    if s < 0.0:
        w, dw = kappa * (1.0 + w1 * s), kappa * w1
    elif s < r_w:
        c, den = 1.0 - s / r_w, 1.0 + s / ell
        w = kappa * c**2 / den
        dw = -2.0 * kappa * c / (r_w * den) - kappa * c**2 / (ell * den**2)  # d/ds of w
    else:
        w = dw = 0.0
    gamma = -math.expm1(-(sd**2) / (2 * p["sigma"] ** 2)) if sd < 0 else 0.0
    dgamma = sd / p["sigma"] ** 2 * math.exp(-(sd**2) / (2 * p["sigma"] ** 2)) if sd < 0 else 0.0
    u, du = eps + (1 - eps) * gamma, (1 - eps) * dgamma
    g, Xi, xi = w * u, 0.5 * w * sd * du, 0.5 * u * dw * sd**2
    dPhi = -eps * p["alpha"] * w * max(1.0 - s / r_w, 0.0)
    B_sd = p["damping"] * gamma * (g + Xi) * sd
    return -dPhi - B_sd - xi, g + Xi, max(abs(dPhi), abs(B_sd), abs(xi))


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_rmp_is_the_module_docstrings_formula(config, data):
    # The module docstring's w, u, Φ and B, written out with branches, against the leaf's
    # clamped form: both are a few operations on the same numbers, so 1e-12 of the
    # largest term bounds their rounding difference (a wrong term is O(1) of it).
    leaf = CONFIGS[config]()
    p = {n: float(v) for n, v in leaf._params.items()}
    x, xd = data.draw(states(_r_w(leaf)))
    rmp = leaf(x, xd)
    for k in range(x.shape[0]):
        f, m, f_scale = _module_docstring_rmp(p, float(x[k, 0]), float(xd[k, 0]))
        assert abs(rmp.f[k, 0] - f) <= 1e-12 * f_scale
        assert abs(rmp.M[k, 0, 0] - m) <= 1e-12 * abs(m)


@pytest.mark.parametrize("config", CONFIGS)
def test_force_and_metric_vanish_together_beyond_r_w(config):
    leaf = CONFIGS[config]()
    r_w = _r_w(leaf)
    s = np.array([[r_w], [r_w * (1 + 1e-12)], [3 * r_w], [1e6]])
    for v in (-5.0, -1e-3, 0.0, 2.0):
        rmp = leaf(s, np.full_like(s, v))
        assert np.all(rmp.f == 0.0) and np.all(rmp.M == 0.0)
    # ... and both are non-zero just inside.
    rmp = leaf(np.array([[0.9 * r_w]]), np.zeros((1, 1)))
    assert rmp.f[0, 0] > 0.0 and rmp.M[0, 0, 0] > 0.0


@pytest.mark.parametrize("config", CONFIGS)
def test_continuous_at_contact_and_at_r_w(config):
    # Force and metric are continuous through s = 0 (the weight continues along its
    # tangent) and at s = r_w: the gap |y(s₀ − δ) − y(s₀ + δ)| shrinks with δ (≥ 1e-4 ×
    # from δ = 1e-6 to 1e-10, as for a Lipschitz function) instead of staying at a jump.
    leaf = CONFIGS[config]()

    def gap(s0, v, delta):
        a = leaf(np.array([[s0 - delta]]), np.array([[v]]))
        b = leaf(np.array([[s0 + delta]]), np.array([[v]]))
        return abs(a.f[0, 0] - b.f[0, 0]), abs(a.M[0, 0, 0] - b.M[0, 0, 0])

    for s0 in (0.0, _r_w(leaf)):
        for v in (-2.0, -0.1, 0.0, 0.3):
            wide, narrow = gap(s0, v, 1e-6), gap(s0, v, 1e-10)
            for w, n in zip(wide, narrow, strict=True):
                assert n <= 1e-3 * w + 1e-12


@pytest.mark.parametrize("config", CONFIGS)
def test_force_and_metric_bounded_near_and_inside_contact(config):
    # The D.3 leaf's force grows like 1/s (the degeneracy); this one's is bounded by the
    # closed-form bound below for |ṡ| ≤ 5 and s ≥ −ℓ, with w ≤ κ(1 + |w₁|ℓ),
    # |w′| ≤ κ|w₁|, m ≤ w(1 + 1/e) (ṡγ′ ≤ 2/e), u ≤ 1.
    leaf = CONFIGS[config]()
    p = {n: float(v) for n, v in leaf._params.items()}
    w1 = 2 / p["r_w"] + 1 / p["ell"]
    w_max = p["kappa"] * (1 + w1 * p["ell"])
    m_max = w_max * (1 + 1 / math.e)
    v_max = 5.0
    reach_max = 1 + p["ell"] / p["r_w"]
    f_max = (
        p["epsilon"] * p["alpha"] * w_max * reach_max
        + p["damping"] * m_max * v_max
        + 0.5 * p["kappa"] * w1 * v_max**2
    )
    s = np.linspace(-p["ell"], 1.5 * p["r_w"], 2001)[:, None]
    for v in np.linspace(-v_max, v_max, 41):
        rmp = leaf(s, np.full_like(s, v))
        assert np.all(np.abs(rmp.f) <= f_max) and np.all(rmp.M <= m_max)
    # The literal D.3 leaf on the same distances is not: its rest force grows like 1/s.
    d3 = D3CollisionRmp(influence_radius=p["r_w"], repulsion=p["alpha"], distance_floor=1e-12)
    rest = d3(np.array([[1e-8], [1e-10]]), np.zeros((2, 1))).f[:, 0]
    assert rest[1] > 99.0 * rest[0] > 0.0


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(s=st.floats(-0.01, 0.2), speed=st.floats(0.05, 3.0))
def test_rest_repulsion_and_approach_braking(config, s, speed):
    # At rest the leaf alone accelerates away with α(1 − s/r_w)₊ exactly; approaching it
    # brakes at least at k_d γ(ṡ)|ṡ| (the curvature term only adds braking: −ξ ≥ 0 there
    # as w′ ≤ 0).
    leaf = CONFIGS[config]()
    p = {n: float(v) for n, v in leaf._params.items()}
    rest = leaf(np.array([[s]]), np.zeros((1, 1)))
    expected = p["alpha"] * max(1 - s / p["r_w"], 0.0)
    if s < p["r_w"]:
        np.testing.assert_allclose(rest.f[0, 0] / rest.M[0, 0, 0], expected, rtol=1e-12)
        moving = leaf(np.array([[s]]), np.array([[-speed]]))
        a = moving.f[0, 0] / moving.M[0, 0, 0]
        gamma = -math.expm1(-(speed**2) / (2 * p["sigma"] ** 2))
        assert a >= p["damping"] * gamma * speed * (1 - 1e-12)
    else:
        assert rest.f[0, 0] == 0.0


@pytest.mark.parametrize("config", CONFIGS)
def test_energy_never_increases_and_contact_is_avoided(config):
    # Proposition 1 along trajectories of the leaf alone (adaptive RK4 with a certified
    # error allowance, see integrate_alone). Alone its metric vanishes at r_w, so the
    # receding trajectories are stopped before.
    leaf = CONFIGS[config]()
    r_w = _r_w(leaf)
    rng = np.random.default_rng(5)
    x = rng.uniform(0.2 * r_w, 0.9 * r_w, (80, 1))
    xd = rng.uniform(-1.0, 0.5, (80, 1))
    run = integrate_alone(leaf, x, xd, T=2.0, done=lambda x, xd: x[:, 0] > 0.95 * r_w)
    assert run.unfinished == 0
    assert run.excess <= 0.0, run.excess
    # Contact is avoided when the energy is below the barrier height Φ(0).
    below = leaf.energy(x, xd) < leaf.energy(np.zeros((1, 1)), np.zeros((1, 1)))
    assert below.sum() > 10 and np.all(run.x_min[below] > 0.0)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(1, 8))
def test_vectorized_equals_single(seed, K):
    rng = np.random.default_rng(seed)
    params = dict(
        influence_radius=rng.uniform(0.03, 0.3, K),
        contact_length=rng.uniform(0.005, 0.05, K),
        weight=rng.uniform(1.0, 300.0, K),
        rest_fraction=rng.uniform(0.01, 1.0, K),
        speed_scale=rng.uniform(0.05, 1.0, K),
        repulsion=rng.uniform(0.0, 30.0, K),
        damping=rng.uniform(0.0, 100.0, K),
    )
    x, xd = rng.uniform(-0.05, 0.4, (K, 1)), rng.uniform(-3, 3, (K, 1))
    assert_batch_equals_single(CollisionRmp, params, x, xd)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(influence_radius=0.0), "influence_radius"),
        (dict(contact_length=-1.0), "contact_length"),
        (dict(weight=0.0), "weight"),
        (dict(rest_fraction=0.0), "rest_fraction"),
        (dict(rest_fraction=1.5), "rest_fraction"),
        (dict(speed_scale=0.0), "speed_scale"),
        (dict(repulsion=-1.0), "repulsion"),
        (dict(damping=-1.0), "damping"),
        (dict(influence_radius=np.nan), "influence_radius"),
        (dict(influence_radius=np.ones(2), contact_length=np.ones(3) * 0.01), "K"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CollisionRmp(**kwargs)


def test_bad_input_raises():
    leaf = CollisionRmp()
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[np.nan]]), np.array([[0.0]]))
    with pytest.raises(ValueError, match="shape"):
        leaf(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="out of range"):
        CollisionRmp(influence_radius=np.ones(2) * 0.1).gds(2)
