"""Tests of the collision-avoidance leaves on distance spaces (docs/math.md §5.1–5.2)."""

from __future__ import annotations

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
from numerics import assert_equal_to_rounding

from rmp_drake.core.leaves.collision import (
    BarrierCollisionRmp,
    D3CollisionRmp,
)

SETTINGS = settings(max_examples=60, deadline=None)

#: name -> (factory, radius scale for sampling, s_min)
CONFIGS = {
    "d3_default": (lambda: D3CollisionRmp(), 0.5, 1e-6),
    "d3_tuned": (
        lambda: D3CollisionRmp(
            influence_radius=0.3, speed_scale=0.2, repulsion=3.0, damping=1.5, distance_floor=1e-4
        ),
        0.3,
        1e-4,
    ),
    "barrier_default": (lambda: BarrierCollisionRmp(), 1.0, 1e-3),
    "barrier_cutoff": (
        lambda: BarrierCollisionRmp(
            rest_fraction=0.5, gain=1.0, damping=0.7, influence_radius=0.8, distance_floor=1e-4
        ),
        0.8,
        1e-4,
    ),
}


def distances(r: float, s_min: float):
    """Distances: anywhere, near contact, near ``r_w``, inside contact, far away."""
    edges = [s_min, 0.5 * s_min, 0.0, -0.2, 1e-3, 2e-3, r, r * (1 - 1e-9), r * (1 - 1e-4)]
    edges += [r * (1 + 1e-9), 100.0 * r]
    return st.one_of(st.floats(-0.1, 3.0 * r), st.floats(1e-4, 1e-2), st.sampled_from(edges))


#: Rates: anywhere, and 0, tiny, small and large ones on both sides.
rates = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, -1e-8, 1e-8, -1e-3, 1e-3, -5.0, 5.0]),
)


def states(r: float, s_min: float):
    """``(x, ẋ)`` batches of 1–6 distance states."""
    pairs = st.lists(st.tuples(distances(r, s_min), rates), min_size=1, max_size=6)
    return pairs.map(lambda p: (np.array(p)[:, :1], np.array(p)[:, 1:]))


def _d3_spec(s, sd, r_w, sigma, alpha):
    """Eqs. 17–19 written out from the spec: ``w, w′, u, u′, ∂Φ̃``."""
    w = np.maximum(r_w - s, 0.0) ** 2 / s
    dw = np.where(s < r_w, 1.0 - r_w**2 / s**2, 0.0)
    u = np.where(sd < 0, -np.expm1(-(sd**2) / (2 * sigma**2)), 0.0)  # 1 − exp(·), exactly
    du = np.where(sd < 0, sd / sigma**2 * np.exp(-(sd**2) / (2 * sigma**2)), 0.0)
    return w, dw, u, du, -alpha * np.maximum(1.0 - s / r_w, 0.0)


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_natural_form_matches_generic_gds(config, data):
    # f = −∇Φ − Bṡ − ξ_G, M = G + Ξ_G from the helper on the leaf's own gds(k).
    make, r, s_min = CONFIGS[config]
    leaf = make()
    x, xd = data.draw(states(r, s_min))
    assert_natural_form_is_gds(leaf, x, xd)


@SETTINGS
@given(
    s=st.floats(1e-3, 0.99 * 0.4),
    sd=rates,
    sigma=st.floats(0.1, 2.0),
    alpha=st.floats(0.0, 20.0, allow_subnormal=False),
)
def test_d3_is_eq19(s, sd, sigma, alpha):
    # Eq. 19 with η = 0: [−w ∂Φ̃ − ξ, w (u + ½ ṡ u′)], ξ = ½ u w′ ṡ².
    leaf = D3CollisionRmp(influence_radius=0.4, speed_scale=sigma, repulsion=alpha)
    rmp = leaf(np.array([[s]]), np.array([[sd]]))
    w, dw, u, du, field = _d3_spec(s, sd, 0.4, sigma, alpha)
    np.testing.assert_allclose(rmp.f[0, 0], -w * field - 0.5 * u * dw * sd**2, rtol=1e-9)
    np.testing.assert_allclose(rmp.M[0, 0, 0], w * (u + 0.5 * sd * du), rtol=1e-9, atol=0)


@SETTINGS
@given(
    s=st.floats(1e-3, 3.0),
    sd=rates,
    eps=st.floats(0.01, 1.0),
    alpha=st.floats(0, 1, allow_subnormal=False),
)
def test_barrier_is_section_3_6(s, sd, eps, alpha):
    # w = s⁻⁴, u = ε + min(0, ṡ)ṡ, Φ = ½αw², B = ηg.
    leaf = BarrierCollisionRmp(rest_fraction=eps, gain=alpha, damping=0.3)
    rmp = leaf(np.array([[s]]), np.array([[sd]]))
    w, dw, u, du = s**-4.0, -4.0 * s**-5.0, eps + min(0.0, sd) * sd, 2 * min(0.0, sd)
    f = -alpha * w * dw - 0.3 * w * u * sd - 0.5 * u * dw * sd**2
    np.testing.assert_allclose(rmp.f[0, 0], f, rtol=1e-9)
    np.testing.assert_allclose(rmp.M[0, 0, 0], w * u + 0.5 * w * sd * du, rtol=1e-12)
    V = leaf.energy(np.array([[s]]), np.array([[sd]]))[0]
    np.testing.assert_allclose(V, 0.5 * w * u * sd**2 + 0.5 * alpha * w**2, rtol=1e-12)


@pytest.mark.parametrize("config", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_theorem2_conditions(config, data):
    # Ξ = ½ w ṡ u′ ≥ 0 (eq. 12, ṡ u′ ≥ 0) and M = g + Ξ ≥ 0.
    make, r, s_min = CONFIGS[config]
    leaf = make()
    x, xd = data.draw(states(r, s_min))
    rmp = leaf(x, xd)
    assert np.all(np.isfinite(rmp.f)) and np.all(rmp.M >= 0.0)
    for k in range(x.shape[0]):
        # ṡ ∂g/∂ṡ = w ṡ u′(ṡ) ≥ 0 by difference quotients, independently of the closed form.
        g, rate, error = metric_and_rate(leaf, x, xd, k)
        assert g >= 0.0 and rate >= -error
        assert rmp.M[k, 0, 0] - g >= -1e-12 * rmp.M[k, 0, 0]  # Ξ ≥ 0


def _assert_energy_descends(leaf, x, xd, **kwargs):
    run = integrate_alone(leaf, x, xd, T=2.0, **kwargs)
    assert run.unfinished == 0
    assert run.excess <= 0.0, run.excess
    return run


def test_d3_energy_never_increases_and_contact_is_avoided():
    # Starts inside r_w: the leaf's metric vanishes at r_w, so alone (a root with this
    # leaf only) a trajectory entering from outside meets an infinite curvature
    # deceleration there; in a tree the root metric is non-singular and this is harmless.
    rng = np.random.default_rng(2)
    for leaf in (D3CollisionRmp(), D3CollisionRmp(speed_scale=0.3, damping=1.0)):
        x, xd = rng.uniform(0.02, 0.5, (100, 1)), rng.uniform(-2.0, 2.0, (100, 1))
        # V non-increasing and Φ(s) ≤ V keep s > 0 when V₀ < Φ(0) (the clamped barrier).
        assert np.all(leaf.energy(x, xd) < leaf.energy(np.zeros((1, 1)), np.zeros((1, 1))))
        run = _assert_energy_descends(leaf, x, xd)
        assert np.all(run.x_min > 1e-6)  # s stayed > 0 (and above s_min)


def test_barrier_energy_never_increases_and_contact_is_avoided():
    rng = np.random.default_rng(3)
    x, xd = rng.uniform(0.1, 1.0, (100, 1)), rng.uniform(-2.0, 2.0, (100, 1))
    # Alone, the metric s⁻⁴ has finite geodesic length to s = ∞: receding trajectories
    # escape in finite time, so they are stopped at s > 5.
    run = _assert_energy_descends(
        BarrierCollisionRmp(damping=0.2), x, xd, done=lambda x, xd: x[:, 0] > 5.0
    )
    assert np.all(run.x_min > 1e-3)
    # With the cut-off the metric vanishes at r_w; receding trajectories are stopped there.
    x = rng.uniform(0.1, 0.75, (100, 1))
    leaf = BarrierCollisionRmp(gain=1e-4, influence_radius=0.8)
    run = _assert_energy_descends(leaf, x, xd, done=lambda x, xd: x[:, 0] > 0.76)
    assert np.all(run.x_min > 1e-3)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(1, 8))
def test_vectorized_equals_single(seed, K):
    rng = np.random.default_rng(seed)
    x, xd = rng.uniform(-0.1, 1.5, (K, 1)), rng.uniform(-3, 3, (K, 1))
    x[0] = 1e-7  # below s_min
    d3 = dict(
        influence_radius=rng.uniform(0.3, 1.0, K),
        speed_scale=rng.uniform(0.1, 1.0, K),
        repulsion=rng.uniform(0.0, 10.0, K),
        damping=rng.uniform(0.0, 2.0, K),
    )
    barrier = dict(
        rest_fraction=rng.uniform(0.1, 1.0, K),
        gain=rng.uniform(0.0, 1.0, K),
        damping=rng.uniform(0.0, 2.0, K),
        influence_radius=rng.uniform(1.0, 2.0, K),
    )
    for cls, params in ((D3CollisionRmp, d3), (BarrierCollisionRmp, barrier)):
        assert_batch_equals_single(cls, params, x, xd)


@pytest.mark.parametrize("config", CONFIGS)
def test_contact_inside_contact_and_far_away(config):
    make, r, s_min = CONFIGS[config]
    leaf = make()
    s = np.array([[-1.0], [-1e-9], [0.0], [0.5 * s_min], [s_min]])
    for v in (-1e6, -1.0, 0.0, 1.0, 1e6):
        rmp = leaf(s, np.full_like(s, v))
        assert np.all(np.isfinite(rmp.f)) and np.all(np.isfinite(rmp.M))
        # Below s_min the metric is frozen at its s_min value (the same formulas on the
        # clamped s, to rounding: numpy's loops may round the array's tail differently) ...
        assert_equal_to_rounding(rmp.M, np.broadcast_to(rmp.M[-1], rmp.M.shape))
    # ... and at rest so is the (largest) repulsive force.
    rest = leaf(s, np.zeros_like(s))
    assert_equal_to_rounding(rest.f, np.broadcast_to(rest.f[-1], rest.f.shape))
    assert rest.f[-1, 0] > 0.0
    V = leaf.energy(s, np.zeros_like(s))
    assert np.all(np.isfinite(V)) and np.all(np.diff(V[:, None], axis=0) < 0)
    if config == "barrier_default":
        return  # no cut-off radius: the metric decays like s⁻⁴ but never vanishes
    far = np.array([[r], [r * (1 + 1e-12)], [10 * r], [1e6]])
    for v in (-5.0, 0.0, 5.0):
        rmp = leaf(far, np.full_like(far, v))
        assert np.all(rmp.f == 0.0) and np.all(rmp.M == 0.0)


def test_d3_moving_away_has_zero_metric_and_known_barrier_height():
    leaf = D3CollisionRmp(influence_radius=0.5, repulsion=2.0, distance_floor=1e-6)
    s = np.array([[1e-3], [0.1], [0.4]])
    rmp = leaf(s, np.array([[0.0], [1e-9], [2.0]]))
    np.testing.assert_array_equal(rmp.M, 0.0)
    w, _, _, _, field = _d3_spec(s[:, 0], 0.0, 0.5, 0.5, 2.0)
    np.testing.assert_allclose(rmp.f[:, 0], -w * field, rtol=1e-12)
    # Φ(0) = α r_w² (ln(r_w/s_min) − 5/6) up to O(s_min/r_w): the barrier at contact.
    phi0 = leaf.energy(np.zeros((1, 1)), np.zeros((1, 1)))[0]
    np.testing.assert_allclose(phi0, 2.0 * 0.25 * (np.log(0.5 / 1e-6) - 5 / 6), rtol=1e-5)


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: D3CollisionRmp(influence_radius=0.0), "influence_radius"),
        (lambda: D3CollisionRmp(influence_radius=-1.0), "influence_radius"),
        (lambda: D3CollisionRmp(speed_scale=0.0), "speed_scale"),
        (lambda: D3CollisionRmp(repulsion=-1.0), "repulsion"),
        (lambda: D3CollisionRmp(damping=-0.1), "damping"),
        (lambda: D3CollisionRmp(distance_floor=0.0), "distance_floor"),
        (lambda: D3CollisionRmp(influence_radius=0.1, distance_floor=0.2), "distance_floor"),
        (lambda: D3CollisionRmp(influence_radius=np.ones((2, 2))), "influence_radius"),
        (lambda: D3CollisionRmp(influence_radius=np.nan), "influence_radius"),
        (lambda: D3CollisionRmp(influence_radius="far"), "influence_radius"),
        (lambda: D3CollisionRmp(influence_radius=np.ones(2), speed_scale=np.ones(3)), "K"),
        (lambda: BarrierCollisionRmp(rest_fraction=0.0), "rest_fraction"),
        (lambda: BarrierCollisionRmp(gain=-1e-5), "gain"),
        (lambda: BarrierCollisionRmp(damping=-1.0), "damping"),
        (lambda: BarrierCollisionRmp(distance_floor=-1.0), "distance_floor"),
        (lambda: BarrierCollisionRmp(influence_radius=0.0), "influence_radius"),
        (lambda: BarrierCollisionRmp(influence_radius=1e-4), "distance_floor"),
        (lambda: BarrierCollisionRmp(rest_fraction=np.inf), "rest_fraction"),
    ],
)
def test_bad_parameters_raise(make, name):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize("config", CONFIGS)
def test_bad_input_raises(config):
    leaf = CONFIGS[config][0]()
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[np.nan]]), np.array([[0.0]]))
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[0.1]]), np.array([[-np.inf]]))
    with pytest.raises(ValueError, match="shape"):
        leaf(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="K"):
        D3CollisionRmp(influence_radius=np.ones(2))(np.ones((3, 1)), np.ones((3, 1)))
    with pytest.raises(ValueError, match="out of range"):
        D3CollisionRmp(influence_radius=np.ones(2)).gds(2)
