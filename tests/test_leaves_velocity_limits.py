"""Tests of the joint-velocity-limit GDS (docs/math.md §5.7)."""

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

from rmp_drake.core.leaves.velocity_limits import VelocityLimitRmp

SETTINGS = settings(max_examples=60, deadline=None)
V_MAX = 3.0

LEAVES = {
    "default": lambda: VelocityLimitRmp(V_MAX),
    "tuned": lambda: VelocityLimitRmp(V_MAX, onset=0.5, weight=2.0, damping=7.0),
}

#: Speeds anywhere, around the onset and the limit, both signs.
speeds = st.one_of(
    st.floats(-2.0 * V_MAX, 2.0 * V_MAX),
    st.sampled_from([0.0, 2.4, -2.4, 2.4 + 1e-9, 1.5 + 1e-9, V_MAX, -V_MAX, 10.0, -10.0]),
)
states = st.lists(st.tuples(st.floats(-3.0, 3.0), speeds), min_size=1, max_size=6).map(
    lambda p: (np.array(p)[:, :1], np.array(p)[:, 1:])
)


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
def test_theorem2_condition(name, state):
    # G = d(q̇) with q̇ ∂d/∂q̇ ≥ 0 (difference quotients of the GDS metric), so Ξ ≥ 0.
    leaf = LEAVES[name]()
    x, xd = state
    rmp = leaf(x, xd)
    for k in range(x.shape[0]):
        g, rate, error = metric_and_rate(leaf, x, xd, k)
        assert rate >= -error
        assert rmp.M[k, 0, 0] >= g >= 0.0


@pytest.mark.parametrize("name", LEAVES)
def test_exactly_zero_below_onset_and_braking_above(name):
    leaf = LEAVES[name]()
    p = {n: float(v) for n, v in leaf._params.items()}
    slow = np.linspace(-p["onset"] * V_MAX, p["onset"] * V_MAX, 101)[:, None]
    rmp = leaf(np.zeros_like(slow), slow)
    assert np.all(rmp.f == 0.0) and np.all(rmp.M == 0.0)
    # Above the onset the leaf alone brakes the excess speed at the rate k_v exactly.
    fast = np.array([[2.9], [-3.5], [8.0]])
    rmp = leaf(np.zeros_like(fast), fast)
    excess = np.abs(fast[:, 0]) - p["onset"] * V_MAX
    np.testing.assert_allclose(
        rmp.f[:, 0] / rmp.M[:, 0, 0], -p["damping"] * excess * np.sign(fast[:, 0]), rtol=1e-12
    )


@pytest.mark.parametrize("name", LEAVES)
def test_energy_never_increases(name):
    leaf = LEAVES[name]()
    rng = np.random.default_rng(6)
    x, xd = rng.uniform(-1, 1, (60, 1)), rng.uniform(-3 * V_MAX, 3 * V_MAX, (60, 1))
    run = integrate_alone(leaf, x, xd, T=1.0)
    assert run.unfinished == 0
    assert run.excess <= 0.0, run.excess


@pytest.mark.parametrize("force", [1.0, 10.0, 100.0])
def test_holds_the_limit_against_a_constant_pull(force):
    # One joint with a unit metric pulled by a constant force (another leaf in a tree):
    # [force, 1] + the leaf, resolved and integrated exactly at a 4 ms control period.
    # Without the leaf the speed grows without bound; with it the speed settles below v_max.
    leaf = VelocityLimitRmp(V_MAX)
    h, q, v, peak = 0.004, np.zeros((1, 1)), np.zeros((1, 1)), 0.0
    for _ in range(2000):
        rmp = leaf(q, v)
        a = (force + rmp.f) / (1.0 + rmp.M[:, :, 0])
        q, v = q + h * v + 0.5 * h * h * a, v + h * a
        peak = max(peak, float(abs(v[0, 0])))
    assert peak < V_MAX
    assert abs(float(a[0, 0])) < 1e-6  # settled


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(1, 8))
def test_vectorized_equals_single(seed, K):
    rng = np.random.default_rng(seed)
    params = dict(
        v_max=rng.uniform(0.5, 7.0, K),
        onset=rng.uniform(0.0, 0.95, K),
        weight=rng.uniform(0.1, 50.0, K),
        damping=rng.uniform(0.0, 100.0, K),
    )
    x, xd = rng.uniform(-1, 1, (K, 1)), rng.uniform(-10, 10, (K, 1))
    assert_batch_equals_single(VelocityLimitRmp, params, x, xd)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(v_max=0.0), "v_max"),
        (dict(v_max=np.inf), "v_max"),
        (dict(v_max=1.0, onset=1.0), "onset"),
        (dict(v_max=1.0, onset=-0.1), "onset"),
        (dict(v_max=1.0, weight=0.0), "weight"),
        (dict(v_max=1.0, damping=-1.0), "damping"),
        (dict(v_max=np.ones(2), weight=np.ones(3)), "K"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        VelocityLimitRmp(**kwargs)
