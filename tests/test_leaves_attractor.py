"""Tests of the attractor leaves (docs/math.md §5.3, eqs. 21–27; the original attractor, eq. 23).

The closed forms are checked against difference quotients of each leaf's own ``gds(k)``
(:func:`leaf_checks.numeric_gds`), over random parameters and states including ``x = 0``
and ``‖x‖ ~ 1e-4``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from leaf_checks import RTOL as QUOTIENT_RTOL
from leaf_checks import difference_quotients, matches, numeric_gds
from numerics import EPS, assert_equal_to_rounding

from rmp_drake.core import RmpRoot, TargetOffsetMap
from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.attractor_original import OriginalAttractorRmp
from rmp_drake.core.leaves.radial import _tanh_ratio

SETTINGS = settings(max_examples=60, deadline=None)
# The closed forms and the formulas they are compared with (written out in the tests)
# agree to rounding (~1e-15 relative); 1e-6 is the acceptance bound of ``within`` and
# still catches any wrong term (O(1)). Against difference quotients the tolerance is the
# quotients' own error bound (leaf_checks).
RTOL = 1e-6
X_SCALES = [0.0, 1e-8, 1e-4, 1e-2, 0.3, 1.0, 3.0, 10.0]
XD_SCALES = [0.0, 1e-4, 0.3, 1.0, 5.0]

seeds = st.integers(0, 2**32 - 1)


@st.composite
def attractor_params(draw):
    """Random valid AttractorRmp parameters (w_l > 0 so that M ≻ 0 numerically)."""
    w_u = draw(st.floats(0.1, 100.0))
    return dict(
        gain=draw(st.floats(0.0, 5.0)),
        damping=draw(st.floats(0.0, 5.0)),
        sharpness=draw(st.floats(0.1, 20.0)),
        weight_goal=w_u,
        weight_far=w_u * draw(st.floats(0.01, 1.0)),
        blend_length=draw(st.floats(0.05, 5.0)),
        isotropy_length=draw(st.floats(0.05, 5.0)),
        isotropic_floor=draw(st.floats(1e-3, 1.0)),
    )


def random_state(seed, m, x_scale, xd_scale):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=m), rng.normal(size=m)
    x *= x_scale * rng.uniform(0.5, 2.0) / np.linalg.norm(x)
    xd *= xd_scale * rng.uniform(0.5, 2.0) / np.linalg.norm(xd)
    return x, xd


def within(a, b, atol=0.0, rtol=RTOL):
    """``‖a − b‖∞ ≤ rtol ‖b‖∞ + atol``."""
    return float(np.max(np.abs(a - b))) <= rtol * float(np.max(np.abs(b))) + atol


def check_against_helper(leaf, x, xd):
    """The leaf's natural form equals that of its own gds(0) by difference quotients
    (within their error bounds); Ξ = 0 and M ≻ 0."""
    spec = leaf.gds(0)
    rmp = leaf(x[None], xd[None])
    numeric = numeric_gds(spec, x, xd)
    assert matches(leaf.curvature_force(x[None], xd[None])[0], numeric.xi, numeric.f_scale)
    assert matches(rmp.f[0], numeric.f, numeric.f_scale)
    assert matches(rmp.M[0], numeric.M, numeric.M_scale)
    Xi = numeric.Xi["central"][0]
    assert np.array_equal(Xi, np.zeros_like(Xi))  # velocity-free metric: Ξ = 0 exactly
    assert np.min(np.linalg.eigvalsh(rmp.M[0])) > 0.0
    assert np.allclose(rmp.M[0], rmp.M[0].T, rtol=0, atol=0)
    return rmp


# -- natural form vs the GDS's derivatives ------------------------------------------------------


@SETTINGS
@given(
    attractor_params(),
    st.sampled_from(["stretch", "uniform"]),
    st.sampled_from([1, 2, 3, 6]),
    seeds,
    st.sampled_from(X_SCALES),
    st.sampled_from(XD_SCALES),
)
def test_natural_form_matches_gds_helper(params, metric, m, seed, x_scale, xd_scale):
    """f = −∇Φ − Bẋ − ξ_G, M = G + Ξ_G from the leaf's own gds(k) (docs/math.md §2)."""
    leaf = AttractorRmp(m, metric=metric, **params)
    x, xd = random_state(seed, m, x_scale, xd_scale)
    check_against_helper(leaf, x, xd)


@pytest.mark.parametrize("metric", ["stretch", "uniform"])
def test_natural_form_matches_helper_at_the_goal(metric):
    """x = 0 exactly: finite, and f = −γ_d M(0) ẋ with M(0) = w_u(1 + ε)I or w_u I."""
    leaf = AttractorRmp(
        3, metric=metric, gain=1.5, damping=2.5, weight_goal=7.0, isotropic_floor=0.2
    )
    for xd in (np.zeros(3), np.array([0.3, -1.0, 2.0])):
        rmp = check_against_helper(leaf, np.zeros(3), xd)
        w0 = 7.0 * (1.2 if metric == "stretch" else 1.0)
        assert_equal_to_rounding(rmp.M[0], w0 * np.eye(3))  # the leaf's w_u(1 + ε), rounded
        assert np.allclose(rmp.f[0], -2.5 * w0 * xd, rtol=1e-15, atol=0)


@SETTINGS
@given(attractor_params(), st.sampled_from([2, 3]), seeds, st.sampled_from(X_SCALES[2:]))
def test_uniform_curvature_is_householder_form(params, m, seed, x_scale):
    """Spec §5.3: −M_uni⁻¹ξ = ½‖ẋ‖²(I − 2ẋ̂ẋ̂ᵀ)∇log w, ∇log w = −((w_u − w_l)β/(σ²w))x."""
    leaf = AttractorRmp(m, metric="uniform", **params)
    x, xd = random_state(seed, m, x_scale, 1.0)
    beta = np.exp(-(x @ x) / (2 * params["blend_length"] ** 2))
    w = beta * params["weight_goal"] + (1 - beta) * params["weight_far"]
    grad_log_w = (
        -((params["weight_goal"] - params["weight_far"]) * beta / (params["blend_length"] ** 2 * w))
        * x
    )
    u = xd / np.linalg.norm(xd)
    householder = 0.5 * (xd @ xd) * (np.eye(m) - 2 * np.outer(u, u)) @ grad_log_w
    numeric = numeric_gds(leaf.gds(0), x, xd)
    xi, error = numeric.xi["central"]
    M = leaf.metric(x[None])[0]
    # ξ = −M·(Householder form), within the quotients' error bound.
    assert np.all(np.abs(xi + M @ householder) <= error + QUOTIENT_RTOL * numeric.f_scale)
    assert within(-np.linalg.solve(M, leaf.curvature_force(x[None], xd[None])[0]), householder)


@SETTINGS
@given(attractor_params(), st.sampled_from([1, 3]), seeds, st.sampled_from([1e-3, 0.1, 1, 5]))
def test_metric_is_eq26_literally(params, m, seed, x_scale):
    """M_stretch = w((1 − α)∇Φ̃∇Φ̃ᵀ + (α + ε)I) with ∇Φ̃ = tanh(η‖x‖)x̂ (eqs. 25–26)."""
    x, _ = random_state(seed, m, x_scale, 0.0)
    r = np.linalg.norm(x)
    g = np.tanh(params["sharpness"] * r) * x / r
    beta = np.exp(-(r**2) / (2 * params["blend_length"] ** 2))
    alpha = np.exp(-(r**2) / (2 * params["isotropy_length"] ** 2))
    w = beta * params["weight_goal"] + (1 - beta) * params["weight_far"]
    M = w * ((1 - alpha) * np.outer(g, g) + (alpha + params["isotropic_floor"]) * np.eye(m))
    leaf = AttractorRmp(m, **params)
    assert np.allclose(leaf.metric(x[None])[0], M, rtol=1e-13, atol=1e-13 * w)
    uniform = AttractorRmp(m, metric="uniform", **params)
    assert np.allclose(uniform.metric(x[None])[0], w * np.eye(m), rtol=1e-14, atol=0)


def test_tanh_ratio_series():
    """T(u) = tanh(√u)/√u on both sides of the series switch (u = 0.01)."""
    u = np.concatenate([np.geomspace(1e-12, 1e2, 400), [0.0, 1e-2, 1e-2 * (1 - 1e-12)]])
    z = np.sqrt(np.maximum(u, 1e-300))
    # The series against tanh(z)/z (tanh's own rounding and a division): a few ulps.
    reference = np.where(u > 0, np.tanh(z) / z, 1.0)
    assert np.allclose(_tanh_ratio(u), reference, rtol=4 * EPS, atol=0)


# -- Proposition 1 pointwise, potential -----------------------------------------------------


def vdot(spec, rmp, x, xd):
    """dV/dt of V = ½ẋᵀGẋ + Φ along ẍ = M⁻¹f: ẋᵀGẍ + ½ẋᵀĠẋ + ∇Φ·ẋ, and its error bound
    (Ġ = D_ẋG by the central difference quotient, :func:`leaf_checks.difference_quotients`)."""
    xdd = np.linalg.solve(rmp.M[0], rmp.f[0])
    G_dot, G_dot_error = difference_quotients(lambda p: spec.G(p, xd), x, xd)["central"]
    value = xd @ spec.G(x, xd) @ xdd + 0.5 * xd @ G_dot @ xd + spec.grad_Phi(x) @ xd
    return value, 0.5 * np.abs(xd) @ G_dot_error @ np.abs(xd)


@SETTINGS
@given(attractor_params(), st.sampled_from(["stretch", "uniform"]), seeds)
def test_proposition1_vdot_is_minus_damping(params, metric, seed):
    """V̇ = −ẋᵀBẋ (Proposition 1) at random states."""
    leaf = AttractorRmp(3, metric=metric, **params)
    x, xd = random_state(seed, 3, 1.0, 2.0)
    spec = leaf.gds(0)
    damping = xd @ spec.B(x, xd) @ xd
    scale = damping + abs(spec.grad_Phi(x) @ xd) + np.abs(spec.G(x, xd)).max() * (xd @ xd)
    value, error = vdot(spec, leaf(x[None], xd[None]), x, xd)
    # The quotient's error bound, plus 1e-10 of the terms for the rounding of the sum.
    assert abs(value + damping) <= error + 1e-10 * scale


@pytest.mark.parametrize(
    "leaf",
    [
        AttractorRmp(3),
        AttractorRmp(3, metric="uniform", sharpness=3.0, blend_length=0.5),
        AttractorRmp(
            2,
            sharpness=10.0,
            blend_length=0.2,
            isotropy_length=3.0,
            weight_far=0.0,
            isotropic_floor=0.5,
        ),
        OriginalAttractorRmp(3),
        OriginalAttractorRmp(3, metric="uniform", sharpness=3.0, blend_length=0.5),
    ],
    ids=["stretch", "uniform", "stretch-wl0", "original-constant", "original-uniform"],
)
def test_potential_gradient_and_zero(leaf):
    """Φ(0) = 0, Φ ≥ 0 and the quadrature Φ's derivative matches grad_Phi (central diff)."""
    rng = np.random.default_rng(3)
    spec = leaf.corrected_gds(0) if isinstance(leaf, OriginalAttractorRmp) else leaf.gds(0)
    assert spec.Phi(np.zeros(leaf.dim)) == 0.0
    for scale in [1e-3, 0.05, 0.3, 1.0, 2.0, 5.0, 40.0]:
        x = rng.normal(size=leaf.dim)
        x *= scale / np.linalg.norm(x)
        v = rng.normal(size=leaf.dim)
        h = 1e-5 * scale
        numeric = (spec.Phi(x + h * v) - spec.Phi(x - h * v)) / (2 * h)
        # Central difference: truncation ~h² (1e-10 relative), rounding ~ε|Φ|/h.
        tol = 1e-6 * np.linalg.norm(spec.grad_Phi(x)) + 1e-14 * abs(spec.Phi(x)) / h
        assert abs(numeric - spec.grad_Phi(x) @ v) <= tol
        assert spec.Phi(x) > 0


@pytest.mark.parametrize(
    "leaf",
    [
        AttractorRmp(3, sharpness=3.0, blend_length=0.4, isotropy_length=0.7),
        AttractorRmp(3, metric="uniform", sharpness=0.5, blend_length=2.0),
        OriginalAttractorRmp(3, sharpness=2.0),
        OriginalAttractorRmp(3, metric="uniform", sharpness=5.0, blend_length=0.3),
    ],
    ids=["stretch", "uniform", "original-constant", "original-uniform"],
)
def test_potential_matches_independent_line_integral(leaf):
    """Φ(r u) = ∫₀^r −f(s u, 0)·u ds (f at rest is −∇Φ), by a fine independent rule.

    The reference integrates the leaf's own force along a ray with 30-node
    Gauss–Legendre panels of width ≤ 0.02 (no closed-form parts, no tail cut-offs):
    this checks the closed-form terms, the cut-offs and the quadrature of ``potential``.
    """
    u = np.array([0.6, -0.8, 0.0])
    nodes, weights = np.polynomial.legendre.leggauss(30)
    for r in [1e-3, 0.1, 0.5, 1.0, 3.0, 8.0, 40.0]:
        P = int(np.ceil(r / 0.02))
        width = r / P
        s = (np.arange(P)[:, None] * width + 0.5 * width * (1 + nodes)).ravel()
        force = leaf(s[:, None] * u, np.zeros((s.size, 3))).f
        reference = 0.5 * width * np.sum(np.tile(weights, P) * -(force @ u))
        assert np.isclose(leaf.potential((r * u)[None])[0], reference, rtol=1e-12, atol=0)


def test_potential_closed_form_for_constant_weight():
    """w_u = w_l: Φ = γ_p w (Φ̃ − log 2/η) with Φ̃ of eq. (24), to rounding."""
    leaf = AttractorRmp(
        3, metric="uniform", gain=1.5, sharpness=3.0, weight_goal=2.0, weight_far=2.0
    )
    x = np.random.default_rng(0).normal(size=(50, 3)) * np.geomspace(1e-3, 30, 50)[:, None]
    r = np.linalg.norm(x, axis=1)
    phi_tilde = r + np.log1p(np.exp(-2 * 3.0 * r)) / 3.0
    assert np.allclose(leaf.potential(x), 3.0 * (phi_tilde - np.log(2) / 3.0), rtol=1e-12)


# -- Lyapunov along trajectories -------------------------------------------------------------


def rk4_step(accel, x, xd, dt):
    def deriv(s):
        return s[1], accel(*s)

    k1 = deriv((x, xd))
    k2 = deriv((x + 0.5 * dt * k1[0], xd + 0.5 * dt * k1[1]))
    k3 = deriv((x + 0.5 * dt * k2[0], xd + 0.5 * dt * k2[1]))
    k4 = deriv((x + dt * k3[0], xd + dt * k3[1]))
    return (
        x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        xd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
    )


def lyapunov_run(leaf, x0, xd0, dt, steps):
    """Integrates ẍ = M⁻¹f for all K starts at once; asserts V never increases beyond
    the step's error estimate; returns the final state and the V history (steps+1, K).

    V = ½ẋᵀMẋ + Φ is non-increasing along exact trajectories (Proposition 1), so a
    discrete increase can only be integration or rounding error. Step doubling bounds
    the former: the two half steps we keep are ~16× more accurate than one full step,
    whose V differs from theirs by ``err``; an increase above ``err`` (≥ 15× the kept
    step's error) plus a rounding floor of 1e-12·(1 + |V|) is a real violation.
    """

    def accel(x, xd):
        rmp = leaf(x, xd)
        return np.linalg.solve(rmp.M, rmp.f[..., None])[..., 0]

    def V(x, xd):
        M = leaf.metric(x)
        return 0.5 * np.einsum("ki,kij,kj->k", xd, M, xd) + leaf.potential(x)

    x, xd = x0, xd0
    history = [V(x, xd)]
    for _ in range(steps):
        full = rk4_step(accel, x, xd, dt)
        x, xd = rk4_step(accel, *rk4_step(accel, x, xd, dt / 2), dt / 2)
        v_full, v_new = V(*full), V(x, xd)
        err = np.abs(v_new - v_full)
        increase = v_new - history[-1]
        bound = err + 1e-12 * (1 + np.abs(v_new))
        assert np.all(increase <= bound), f"V increased by {np.max(increase - bound):.3e}"
        history.append(v_new)
    return x, xd, np.array(history)


def random_starts(seed, K, m, x_max, xd_max):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(K, m))
    x *= (rng.uniform(0, x_max, K) / np.linalg.norm(x, axis=1))[:, None]
    xd = rng.normal(size=(K, m))
    xd *= (rng.uniform(0, xd_max, K) / np.linalg.norm(xd, axis=1))[:, None]
    x[0], xd[0] = 0.0, 0.0  # at rest at the goal: stays there
    x[1] = 0.0  # passes through x = 0 with velocity
    return x, xd


# Steep weights, under-damped (critical would be 2√(γ_p η) ≈ 5.7): fast inward motion
# through the steep part of w is where a wrong curvature term would inject energy.
SHARP = dict(
    gain=2.0,
    damping=3.0,
    sharpness=4.0,
    weight_goal=50.0,
    weight_far=0.5,
    blend_length=0.5,
    isotropy_length=0.3,
)


@pytest.mark.parametrize("metric", ["stretch", "uniform"])
@pytest.mark.parametrize("params", [{}, SHARP], ids=["defaults", "sharp"])
def test_lyapunov_decreases_and_converges(metric, params):
    """100 random starts: V never increases (beyond integration error) and x → 0."""
    leaf = AttractorRmp(3, metric=metric, **params)
    x0, xd0 = random_starts(7, 100, 3, 3.0, 6.0)
    x, xd, V = lyapunov_run(leaf, x0, xd0, dt=0.05, steps=480)
    assert np.all(np.linalg.norm(x, axis=1) < 1e-2)
    assert np.all(np.linalg.norm(xd, axis=1) < 1e-2)
    assert np.all(V[-1] <= 1e-3 * V[0] + 1e-12)


def test_original_attractor_constant_metric_lyapunov():
    """With M = w_u I the original attractor is a GDS: V decreases there too."""
    leaf = OriginalAttractorRmp(3, sharpness=2.0, damping=3.0)
    x0, xd0 = random_starts(8, 100, 3, 3.0, 3.0)
    x, _, _ = lyapunov_run(leaf, x0, xd0, dt=0.04, steps=400)
    assert np.all(np.linalg.norm(x, axis=1) < 1e-2)


# -- the original RMP attractor (eq. 23) ------------------------------------------------------


@SETTINGS
@given(
    st.floats(0.0, 5.0),
    st.floats(0.0, 5.0),
    st.floats(0.1, 20.0),
    st.sampled_from(["constant", "uniform"]),
    seeds,
    st.sampled_from(X_SCALES),
    st.sampled_from(XD_SCALES),
)
def test_original_attractor_is_eq23(gain, damping, eta, metric, seed, x_scale, xd_scale):
    """a = M⁻¹f = −γ_p θ_η(x) − γ_d ẋ with θ_η(v) = v/h_η(‖v‖) (eqs. 22–23); f = M a."""
    leaf = OriginalAttractorRmp(3, gain=gain, damping=damping, sharpness=eta, metric=metric)
    x, xd = random_state(seed, 3, x_scale, xd_scale)
    r = np.linalg.norm(x)
    h = np.logaddexp(eta * r, -eta * r) / eta  # h_η(ζ) = (1/η) log(e^{ηζ} + e^{−ηζ})
    a_ref = -gain * x / h - damping * xd
    rmp = leaf(x[None], xd[None])
    M = rmp.M[0]
    w = 10.0 if metric == "constant" else 9.0 * np.exp(-(r**2) / 2) + 1.0
    assert np.allclose(M, w * np.eye(3), rtol=1e-15, atol=0)
    assert within(rmp.f[0], w * a_ref, 1e-300, 1e-13)
    assert within(leaf.soft_normalization(x[None])[0], x / h, 1e-300, 1e-13)


@SETTINGS
@given(
    st.floats(0.0, 5.0),
    st.floats(0.0, 5.0),
    st.floats(0.1, 20.0),
    st.sampled_from(["constant", "uniform"]),
    seeds,
    st.sampled_from(X_SCALES),
    st.sampled_from(XD_SCALES),
)
def test_original_attractor_gds_and_missing_curvature(
    gain, damping, eta, metric, seed, x_scale, xd_scale
):
    """Constant metric: f is its gds's f. Uniform: f − ξ_M is the corrected GDS's f."""
    leaf = OriginalAttractorRmp(3, gain=gain, damping=damping, sharpness=eta, metric=metric)
    x, xd = random_state(seed, 3, x_scale, xd_scale)
    spec = leaf.corrected_gds(0)
    numeric = numeric_gds(spec, x, xd)
    Xi, xi = numeric.Xi["central"][0], numeric.xi["central"][0]
    rmp = leaf(x[None], xd[None])
    assert np.array_equal(Xi, np.zeros((3, 3)))
    assert np.allclose(rmp.M[0], numeric.M["central"][0], rtol=1e-15, atol=0)
    if metric == "constant":
        assert np.array_equal(xi, np.zeros(3))
        assert within(rmp.f[0], numeric.f["central"][0], 1e-300)
        gds = leaf.gds(0)
        assert within(numeric_gds(gds, x, xd).f["central"][0], rmp.f[0], 1e-300)
    else:  # the leaf drops ξ: its force is the corrected GDS's plus ξ
        assert matches(rmp.f[0] - xi, numeric.f, numeric.f_scale)


def test_original_uniform_attractor_is_not_a_gds():
    """gds() refuses; and V can increase (V̇ = −γ_d w‖ẋ‖² + ½ẇ‖ẋ‖² > 0 at speed)."""
    leaf = OriginalAttractorRmp(
        3, metric="uniform", weight_goal=50.0, weight_far=1.0, blend_length=0.5, damping=1.0
    )
    with pytest.raises(NotImplementedError, match="corrected_gds"):
        leaf.gds(0)
    x, xd = np.array([0.5, 0.0, 0.0]), np.array([-5.0, 0.0, 0.0])  # fast, toward the goal
    spec = leaf.corrected_gds(0)
    value, error = vdot(spec, leaf(x[None], xd[None]), x, xd)
    assert value - error > 0
    fixed = AttractorRmp(
        3, metric="uniform", weight_goal=50.0, weight_far=1.0, blend_length=0.5, damping=1.0
    )
    fixed_spec = fixed.gds(0)
    value, error = vdot(fixed_spec, fixed(x[None], xd[None]), x, xd)
    assert value + error < 0


# -- vectorization, the tree, validation ------------------------------------------------------


@SETTINGS
@given(
    st.lists(attractor_params(), min_size=1, max_size=5),
    st.sampled_from(["stretch", "uniform"]),
    seeds,
)
def test_vectorized_equals_single(param_list, metric, seed):
    """K instances with per-instance parameters equal K single evaluations, to rounding
    (numpy's loops over K instances and over one may round differently)."""
    K = len(param_list)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(K, 3)) * rng.choice([0.0, 1e-4, 1.0, 5.0], size=(K, 1))
    xd = rng.normal(size=(K, 3)) * rng.choice([0.0, 1.0], size=(K, 1))
    batched = AttractorRmp(
        3, metric=metric, **{n: np.array([p[n] for p in param_list]) for n in param_list[0]}
    )
    assert batched.batch_size == K
    rmp = batched(x, xd)
    phi = batched.potential(x)
    for k, p in enumerate(param_list):
        single = AttractorRmp(3, metric=metric, **p)
        one = single(x[k : k + 1], xd[k : k + 1])
        assert_equal_to_rounding(rmp.f[k], one.f[0])
        assert_equal_to_rounding(rmp.M[k], one.M[0])
        assert_equal_to_rounding(phi[k], single.potential(x[k : k + 1])[0])
        assert_equal_to_rounding(batched.gds(k).grad_Phi(x[k]), single.gds().grad_Phi(x[k]))
    # Scalar parameters broadcast to any K, row by row the same to rounding.
    scalar = AttractorRmp(3, metric=metric, **param_list[0])
    all_rows = scalar(x, xd)
    for k in range(K):
        assert_equal_to_rounding(all_rows.f[k], scalar(x[k : k + 1], xd[k : k + 1]).f[0])


def test_original_vectorized_equals_single():
    rng = np.random.default_rng(5)
    x, xd = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    gains, etas = np.array([0.5, 1.0, 2.0, 3.0]), np.array([0.3, 1.0, 4.0, 9.0])
    for metric in ("constant", "uniform"):
        batched = OriginalAttractorRmp(2, gain=gains, sharpness=etas, metric=metric)
        rmp = batched(x, xd)
        for k in range(4):
            one = OriginalAttractorRmp(2, gain=gains[k], sharpness=etas[k], metric=metric)
            # One instance and four: to rounding.
            assert_equal_to_rounding(rmp.f[k], one(x[k : k + 1], xd[k : k + 1]).f[0])
            assert_equal_to_rounding(rmp.M[k], one(x[k : k + 1], xd[k : k + 1]).M[0])


def test_leaf_in_tree_reproduces_target_form():
    """Root q with a TargetOffsetMap child: q̈ = eq. (21)'s ẍ_d at x = q − goal."""
    goal = np.array([0.3, -0.2, 0.5])
    leaf = AttractorRmp(3)
    root = RmpRoot(dim=3)
    root.add_child("goal", TargetOffsetMap(goal), leaf)
    q, qd = np.array([1.0, 0.4, -0.3]), np.array([0.2, -0.5, 0.1])
    rmp = leaf((q - goal)[None], qd[None])
    assert np.allclose(root.solve(q, qd).qdd, np.linalg.solve(rmp.M[0], rmp.f[0]), rtol=1e-12)


BAD_PARAMETERS = [
    (dict(blend_length=0.0), "blend_length"),
    (dict(blend_length=-1.0), "blend_length"),
    (dict(isotropy_length=0.0), "isotropy_length"),
    (dict(weight_goal=1.0, weight_far=2.0), "weight_far"),
    (dict(weight_far=-0.1), "weight_far"),
    (dict(weight_goal=0.0, weight_far=0.0), "weight_goal"),
    (dict(gain=-1.0), "gain"),
    (dict(damping=-0.5), "damping"),
    (dict(sharpness=0.0), "sharpness"),
    (dict(isotropic_floor=0.0), "isotropic_floor"),
    (dict(isotropic_floor=-1.0, metric="uniform"), "isotropic_floor"),
    (dict(blend_length=np.nan), "blend_length"),
    (dict(gain=np.inf), "gain"),
    (dict(blend_length=np.ones((2, 2))), "blend_length"),
    (dict(blend_length=[1.0, 2.0], gain=[1.0, 2.0, 3.0]), "gain"),
    (dict(blend_length=[1.0, -2.0]), "blend_length"),
    (dict(metric="spherical"), "stretch, uniform"),
    (dict(dim=0), "dim"),
    (dict(dim=2.5), "dim"),
]


@pytest.mark.parametrize(("kwargs", "name"), BAD_PARAMETERS)
def test_bad_parameters_raise(kwargs, name):
    kwargs = dict(kwargs)
    dim = kwargs.pop("dim", 3)
    with pytest.raises(ValueError, match=name):
        AttractorRmp(dim, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(blend_length=0.0), "blend_length"),
        (dict(weight_goal=1.0, weight_far=2.0), "weight_far"),
        (dict(gain=-1.0), "gain"),
        (dict(damping=-1.0), "damping"),
        (dict(sharpness=-1.0), "sharpness"),
        (dict(metric="stretch"), "constant, uniform"),
        (dict(weight_goal=[1.0, 2.0], sharpness=[1.0, 2.0, 3.0]), "sharpness"),
    ],
)
def test_original_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        OriginalAttractorRmp(3, **kwargs)


@pytest.mark.parametrize("cls", [AttractorRmp, OriginalAttractorRmp])
def test_bad_states_raise(cls):
    leaf = cls(3)
    good = np.zeros((2, 3))
    for x, xd, name in [
        (np.array([[np.nan, 0.0, 0.0]] * 2), good, "x"),
        (good, np.array([[0.0, np.inf, 0.0]] * 2), "xd"),
        (np.zeros((2, 4)), np.zeros((2, 4)), "x"),
        (np.zeros(3), np.zeros(3), "x"),
        (good, np.zeros((3, 3)), "xd"),
    ]:
        with pytest.raises(ValueError, match=name):
            leaf(x, xd)
    batched = cls(3, gain=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="instances"):
        batched(good, good)
    with pytest.raises(ValueError, match="instance"):
        batched.gds(3)


# -- the two evaluation paths of AttractorRmp.__call__ ----------------------------------------


def _hard_states(rng, K, m=3):
    """States covering every branch: x = 0, the tanh series (η‖x‖ ≲ 0.1), radial and zero ẋ."""
    x = rng.normal(size=(K, m)) * rng.choice([0.0, 1e-9, 1e-3, 0.05, 1.0, 8.0], size=(K, 1))
    xd = rng.normal(size=(K, m)) * rng.choice([0.0, 0.3, 3.0], size=(K, 1))
    xd[1::4] = 2.0 * x[1::4]  # radial velocities
    return x, xd


@pytest.mark.parametrize("metric", ["stretch", "uniform"])
@pytest.mark.parametrize("m", [1, 3])
def test_per_instance_and_vectorized_paths_agree(metric, m, monkeypatch):
    """Above SCALAR_MAX_INSTANCES numpy evaluates all instances at once; below, float
    arithmetic per instance. Same expressions, numpy's exp/tanh in both, on arrays and on
    scalars (whose loops may round differently on another CPU or numpy build): the same
    values to a few ulps of each instance's largest entry."""
    import rmp_drake.core.leaves.attractor as attractor

    rng = np.random.default_rng(3)
    K = attractor.SCALAR_MAX_INSTANCES + 9
    params = dict(
        gain=rng.uniform(0, 5, K),
        sharpness=rng.uniform(0.1, 20, K),
        weight_goal=rng.uniform(1, 50, K),
    )
    leaf = AttractorRmp(m, metric=metric, blend_length=0.3, isotropy_length=0.7, **params)
    x, xd = _hard_states(rng, K, m)
    vectorized = leaf(x, xd)
    for k in range(K):  # one instance at a time: the per-instance path
        single = AttractorRmp(
            m,
            metric=metric,
            blend_length=0.3,
            isotropy_length=0.7,
            **{n: v[k] for n, v in params.items()},
        )
        one = single(x[k : k + 1], xd[k : k + 1])
        assert_equal_to_rounding(vectorized.f[k], one.f[0])
        assert_equal_to_rounding(vectorized.M[k], one.M[0])
    # And a small batch forced through the vectorized path.
    monkeypatch.setattr(attractor, "SCALAR_MAX_INSTANCES", 0)
    forced = leaf(x, xd)
    for k in range(K):
        assert_equal_to_rounding(forced.f[k], vectorized.f[k])
        assert_equal_to_rounding(forced.M[k], vectorized.M[k])


@pytest.mark.parametrize("metric", ["stretch", "uniform"])
@pytest.mark.parametrize("K", [1, 4, 40])
def test_call_is_the_natural_form_of_its_parts(metric, K):
    """__call__ equals −∇Φ − γ_d Mẋ − ξ_M and M from metric(), potential_gradient() and
    curvature_force() (which keep the term-by-term evaluation) to rounding: the fused
    evaluation regroups sums, 1e-13 relative to the largest term bounds that."""
    rng = np.random.default_rng(K)
    leaf = AttractorRmp(3, metric=metric, gain=2.0, damping=3.0, sharpness=5.0, blend_length=0.4)
    x, xd = _hard_states(rng, K)
    rmp = leaf(x, xd)
    M = leaf.metric(x)
    terms = [
        leaf.potential_gradient(x),
        3.0 * np.einsum("kij,kj->ki", M, xd),
        leaf.curvature_force(x, xd),
    ]
    scale = max(np.abs(t).max() for t in terms) + 1e-300
    np.testing.assert_allclose(rmp.f, -terms[0] - terms[1] - terms[2], rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(rmp.M, M, rtol=1e-14, atol=0)
