"""Tests of the posture, damping and generic GDS leaves (shared checks: ``leaf_checks.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from leaf_checks import (
    assert_natural_form_is_gds,
    assert_rel_close,
    batched_resolve,
    integrate_alone,
)
from numerics import assert_equal_to_rounding

from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.leaves.generic import GdsLeafRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import (
    DampingRmp,
    PostureRmp,
)
from rmp_drake.core.rmp import (
    Rmp,
    resolve,
)

SETTINGS = settings(max_examples=50, deadline=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


# ---------------------------------------------------------------------------------------
# Posture and damping
# ---------------------------------------------------------------------------------------


def _posture(rng, n, K=None):
    shape = (n,) if K is None else (K, n)
    gains = () if K is None else (K,)
    return PostureRmp(
        q0=rng.normal(size=shape),
        gain=rng.uniform(0.0, 3.0, gains),
        damping=rng.uniform(0.0, 3.0, gains),
        weight=rng.uniform(0.05, 2.0, gains),
    )


def _damping(rng, n, K=None):
    L = rng.normal(size=(n, n))
    L[:, 0] = 0.0  # a singular B ⪰ 0
    return DampingRmp(L @ L.T, damping=rng.uniform(0.0, 3.0, () if K is None else (K,)))


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4), K=st.integers(1, 5), batched=st.booleans())
def test_posture_and_damping_match_their_gds(seed, n, K, batched):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(K, n)), rng.normal(size=(K, n)) * 3
    for leaf in (
        _posture(rng, n, K if batched else None),
        _damping(rng, n, K if batched else None),
    ):
        assert_natural_form_is_gds(leaf, x, xd)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4))
def test_posture_is_the_papers_policy_and_damping_is_minus_gamma_b_xdot(seed, n):
    rng = np.random.default_rng(seed)
    q0, x, xd = rng.normal(size=(3, 1, n))
    leaf = PostureRmp(q0[0], gain=2.0, damping=0.5, weight=0.1)
    rmp = leaf(x, xd)
    # Canonical form (f_C, λ_C I): the natural form is [λ_C f_C, λ_C I] ...
    f_C = 2.0 * (q0 - x) - 0.5 * xd
    # The leaf may group the terms otherwise, and they may cancel: a few ulps of the
    # largest term, not of each entry.
    terms = 0.1 * np.maximum(np.abs(2.0 * (q0 - x)), np.abs(0.5 * xd))
    assert_equal_to_rounding(rmp.f, 0.1 * f_C, scale=max(1.0, float(terms.max())))
    np.testing.assert_array_equal(rmp.M[0], 0.1 * np.eye(n))
    # ... so alone the posture leaf resolves to f_C whatever its priority λ_C.
    np.testing.assert_allclose(resolve(rmp.f[0], rmp.M[0]), f_C[0], rtol=1e-12)
    B = np.diag(rng.uniform(0.1, 2.0, n))
    damping = DampingRmp(np.diag(B), damping=1.5)(x, xd)
    np.testing.assert_allclose(damping.f, -1.5 * xd @ B, rtol=1e-14)
    np.testing.assert_array_equal(damping.M[0], B)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4))
def test_posture_and_damping_theorem2(seed, n):
    # Constant metrics: Ξ = 0, so M = G ⪰ 0 (Theorem 2 with D = 0).
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(6, n)), rng.normal(size=(6, n))
    for leaf in (_posture(rng, n), _damping(rng, n)):
        rmp = leaf(x, xd)
        for k in range(6):
            np.testing.assert_array_equal(rmp.M[k], leaf.gds(k).G(x[k], xd[k]))
            assert np.min(np.linalg.eigvalsh(rmp.M[k])) >= -1e-12 * np.max(np.abs(rmp.M[k]))


def test_posture_and_damping_energy_never_increases():
    rng = np.random.default_rng(7)
    x, xd = rng.uniform(-2, 2, (100, 3)), rng.uniform(-2, 2, (100, 3))
    for leaf in (
        PostureRmp(np.array([0.3, -0.2, 1.0]), gain=1.0, damping=0.3, weight=0.5),
        _damping(rng, 3),
    ):
        run = integrate_alone(leaf, x, xd, T=3.0)
        assert run.unfinished == 0
        assert run.excess <= 0.0, run.excess
    # The posture converges to q₀ (Corollary 2: G, B ≻ 0).
    run = integrate_alone(PostureRmp(np.zeros(3), gain=4.0, damping=4.0, weight=1.0), x, xd, T=8.0)
    assert np.max(np.abs(run.x)) < 1e-2


def test_batched_resolve_matches_core_resolve():
    rng = np.random.default_rng(3)
    L = rng.normal(size=(20, 3, 3))
    L[:10, :, 0] = 0.0
    rmp = Rmp(rng.normal(size=(20, 3)), L @ L.transpose(0, 2, 1))
    expected = np.stack([resolve(f, M) for f, M in zip(rmp.f, rmp.M, strict=True)])
    # Two eigen-decompositions of the same matrices: rounding times their condition
    # number (random 3×3 Gram matrices; both cut the zero eigenvalue of the rank-2 ones).
    np.testing.assert_allclose(batched_resolve(rmp), expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(batched_resolve(Rmp(np.ones((1, 2)), np.zeros((1, 2, 2)))), 0)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4), K=st.integers(1, 6))
def test_posture_and_damping_vectorized_equals_single(seed, n, K):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(K, n)), rng.normal(size=(K, n))
    q0 = rng.normal(size=(K, n))
    gains = rng.uniform(0.0, 2.0, (3, K))
    batch = PostureRmp(q0, gain=gains[0], damping=gains[1], weight=gains[2] + 0.1)(x, xd)
    B = np.diag(rng.uniform(0.0, 2.0, n))
    damping = DampingRmp(B, damping=gains[0])(x, xd)
    for k in range(K):
        one = PostureRmp(q0[k], gain=gains[0, k], damping=gains[1, k], weight=gains[2, k] + 0.1)(
            x[k], xd[k]
        )
        # One instance and K: numpy's loops may round differently, by a few ulps.
        assert_equal_to_rounding(one.f[0], batch.f[k])
        assert_equal_to_rounding(one.M[0], batch.M[k])
        one = DampingRmp(B, damping=gains[0, k])(x[k : k + 1], xd[k : k + 1])
        assert_equal_to_rounding(one.f[0], damping.f[k])
        assert_equal_to_rounding(one.M[0], damping.M[k])


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: PostureRmp(np.zeros(2), gain=-1.0), "gain"),
        (lambda: PostureRmp(np.zeros(2), damping=-0.1), "damping"),
        (lambda: PostureRmp(np.zeros(2), weight=0.0), "weight"),
        (lambda: PostureRmp(np.zeros((2, 2, 2))), "q0"),
        (lambda: PostureRmp(np.array([0.0, np.nan])), "q0"),
        (lambda: PostureRmp(np.zeros((3, 2)), gain=np.ones(2)), "K"),
        (lambda: DampingRmp(np.array([1.0, -1.0])), "weight"),
        (lambda: DampingRmp(np.array([[1.0, 2.0], [2.0, 1.0]])), "weight"),
        (lambda: DampingRmp(np.array([[1.0, 0.5], [0.0, 1.0]])), "weight"),
        (lambda: DampingRmp(np.ones((2, 3))), "weight"),
        (lambda: DampingRmp(np.eye(2), damping=-1.0), "damping"),
        (lambda: GdsLeafRmp(0, G=lambda x, xd: np.eye(1)), "dim"),
        (lambda: GdsLeafRmp(1, G="not a function"), "G"),
        (lambda: GdsLeafRmp(1, G=lambda x, xd: np.eye(1), B=3.0), "B"),
        (lambda: GdsLeafRmp(1, G=lambda x, xd: np.eye(1), method="forward"), "method"),
    ],
)
def test_bad_parameters_raise(make, name):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize(
    "leaf",
    [
        PostureRmp(np.zeros(2)),
        DampingRmp(np.ones(2)),
        GdsLeafRmp(2, G=lambda x, xd: np.eye(2)),
    ],
)
def test_bad_input_raises(leaf):
    good = np.zeros((3, 2))
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[0.0, np.inf]] * 3), good)
    with pytest.raises(ValueError, match="non-finite"):
        leaf(good, np.array([[np.nan, 0.0]] * 3))
    with pytest.raises(ValueError, match="shape"):
        leaf(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="K"):
        PostureRmp(np.zeros((2, 2)))(good, good)  # K = 2 instances, 3 given


# ---------------------------------------------------------------------------------------
# Generic GDS leaf
# ---------------------------------------------------------------------------------------


def _theorem2_metric(x, xd):
    """A 2-D metric ``R(x) + Lᵀ D(x, ẏ) L`` of Theorem 2's form (complex-safe)."""
    R = np.diag([1.0 + x[0] ** 2, 1.0 + np.exp(-(x[1] ** 2))])
    L = np.array([[1.0, 0.5], [0.0, 1.0]])
    y_dot = L @ xd
    d = (1.0 + x[0] ** 2) * (1.0 - np.exp(-(y_dot**2)))  # ẏ_i ∂d_i/∂ẏ_i ≥ 0
    return R + L.T @ (d[:, None] * L)


def _theorem2_potential(x):
    return 0.5 * (x[0] ** 2 + 2.0 * x[1] ** 2) + 0.1 * x[0] * x[1] ** 2


class _UserLeaf(GdsLeafRmp):
    """The generic leaf plus the energy method the integrator needs."""

    def energy(self, x, xd):
        spec = self.gds()
        return np.array(
            [0.5 * v @ spec.G(p, v) @ v + spec.Phi(p) for p, v in zip(x, xd, strict=True)]
        )


def test_generic_leaf_reproduces_closed_form_leaves():
    # A leaf written only as a GDS gives the closed-form leaf's RMP: the path users take.
    # The leaves' GDS functions are real-valued, so the generic leaf differentiates them
    # by central differences (step h = ε^{1/3} ≈ 6e-6): on these states, away from the
    # kinks (r_w, the joint limits, ṡ = 0), the functions are smooth at scales L ≥ 0.05
    # (s, q) and ≥ 0.1 (σ), so the truncation error is ~(h/L)² ≤ 1.5e-8 relative and the
    # rounding ~ε L/h ≤ 4e-12; 1e-6 leaves a wide margin and still catches any wrong term.
    rng = np.random.default_rng(11)
    for leaf, lo, hi in (
        (D3CollisionRmp(damping=0.5), 0.05, 0.45),
        (JointLimitRmp(-1.0, 1.0, q0=0.3, damping=0.5), -0.95, 0.95),
    ):
        spec = leaf.gds()
        user = GdsLeafRmp(1, G=spec.G, Phi=spec.Phi, B=spec.B, method="central")
        x = rng.uniform(lo, hi, (20, 1))
        xd = rng.choice([-1.0, 1.0], (20, 1)) * rng.uniform(0.2, 2.0, (20, 1))
        rmp, expected = user(x, xd), leaf(x, xd)
        assert_rel_close(rmp.f, expected.f)
        assert_rel_close(rmp.M, expected.M)
        assert user.gds(5).G is spec.G


@SETTINGS
@given(seed=seeds)
def test_generic_leaf_theorem2_and_gradient_path(seed):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(4, 2)), rng.normal(size=(4, 2)) * 2
    leaf = GdsLeafRmp(2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: np.eye(2))
    rmp = leaf(x, xd)
    for k in range(4):
        Xi = rmp.M[k] - np.real(_theorem2_metric(x[k], xd[k]))
        assert np.min(np.linalg.eigvalsh(0.5 * (Xi + Xi.T))) >= -1e-12  # Ξ ⪰ 0 (Theorem 2)
        assert np.min(np.linalg.eigvalsh(rmp.M[k])) > 0.0
    # grad_Phi instead of Phi, and central differences, give the same RMP.
    grad = lambda x: np.array([x[0] + 0.1 * x[1] ** 2, 2.0 * x[1] + 0.2 * x[0] * x[1]])  # noqa: E731
    by_grad = GdsLeafRmp(2, G=_theorem2_metric, grad_Phi=grad, B=lambda x, xd: np.eye(2))(x, xd)
    assert_rel_close(by_grad.f, rmp.f, rtol=1e-12)
    central = GdsLeafRmp(
        2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: np.eye(2), method="central"
    )(x, xd)
    np.testing.assert_allclose(central.f, rmp.f, rtol=1e-6, atol=1e-7)


def test_generic_leaf_energy_never_increases():
    rng = np.random.default_rng(5)
    leaf = _UserLeaf(
        2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: 0.2 * np.eye(2)
    )
    x, xd = rng.uniform(-1, 1, (100, 2)), rng.uniform(-1, 1, (100, 2))
    # The generic leaf is the slow path (a Python loop per instance): looser tolerances,
    # larger steps (the energy bound follows the step-doubling estimate either way).
    run = integrate_alone(leaf, x, xd, T=1.0, tol=1e-6, vtol=1e-4, h0=0.05, h_max=0.25)
    assert run.unfinished == 0
    assert run.excess <= 0.0, run.excess


def test_generic_leaf_defaults_and_bad_user_functions():
    leaf = GdsLeafRmp(1, G=lambda x, xd: np.eye(1))  # Φ = 0, B = 0: a free particle
    rmp = leaf(np.array([[0.5]]), np.array([[2.0]]))
    np.testing.assert_array_equal(rmp.f, 0.0)
    np.testing.assert_array_equal(rmp.M, np.eye(1)[None])
    empty = leaf(np.zeros((0, 1)), np.zeros((0, 1)))
    assert empty.f.shape == (0, 1) and empty.M.shape == (0, 1, 1)
    singular = GdsLeafRmp(1, G=lambda x, xd: np.reshape(1.0 / x[0], (1, 1)))
    with np.errstate(divide="ignore", invalid="ignore"), pytest.raises(ValueError, match="non-f"):
        singular(np.array([[0.0]]), np.array([[1.0]]))
