"""Numerical tests of the GDS theory the core relies on (docs/math.md §2–3).

Lemma 1, Lemmas 2–5, Proposition 1, Corollary 3, Theorem 1 and Theorem 2, on random
smooth nonlinear maps, metrics and potentials (see ``random_systems.py``). Derivatives
are complex-step (exact to rounding), so agreement is asserted to ~1e-8 relative.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from random_systems import RandomMap, RandomMetric, RandomPotential, dims, random_state, rk4, seeds

from rmp_drake.core import (
    RmpRoot,
    curvature_G_ring,
    curvature_terms,
    curvature_Xi,
    curvature_xi,
    gds_acceleration,
    gds_rmp,
    lyapunov,
    structured_curvature,
)
from rmp_drake.core.derivatives import (
    directional_derivative,
    gradient,
    jacobian,
)

SETTINGS = settings(max_examples=40, deadline=None)
# Complex-step derivatives are exact to rounding; sums of O(10) products of O(1..100)
# terms keep ~1e-12 relative accuracy, so 1e-8 leaves a wide margin yet catches any
# wrong term (a missing term changes results at O(1)).
RTOL = 1e-8


def close(a, b, rtol=RTOL):
    scale = max(1.0, float(np.max(np.abs(a))), float(np.max(np.abs(b))))
    return np.allclose(a, b, rtol=0, atol=rtol * scale)


@SETTINGS
@given(seeds, dims, st.booleans())
def test_lemma1_curvature_force_is_christoffel_term(seed, m, velocity_dependent):
    """Lemma 1: ξ_G = C(x, ẋ) ẋ with Christoffel symbols of G (∂ₓ at fixed ẋ)."""
    rng = np.random.default_rng(seed)
    G = RandomMetric(rng, m, velocity_dependent)
    x, xd = random_state(rng, m)
    dG = jacobian(lambda p: G(p, xd), x)  # dG[i, j, k] = ∂G_ij/∂x_k
    # Γ_ijk = ½(∂_k G_ij + ∂_j G_ik − ∂_i G_jk): build the last term explicitly.
    Gamma = 0.5 * (dG + np.einsum("ikj->ijk", dG) - np.einsum("jki->ijk", dG))
    C = np.einsum("ijk,k->ij", Gamma, xd)
    assert close(curvature_xi(G, x, xd), C @ xd)


@SETTINGS
@given(seeds, dims, dims)
def test_lemma2_Xi_of_pulled_back_metric(seed, n, m):
    """Lemma 2: M = JᵀN(ψ(x), Jẋ)J ⇒ Ξ_M = Jᵀ Ξ_N J."""
    rng = np.random.default_rng(seed)
    psi, N = RandomMap(rng, n, m), RandomMetric(rng, m)
    x, xd = random_state(rng, n)

    def M(p, v):
        J = psi.jacobian(p)
        return J.T @ N(psi(p), J @ v) @ J

    J = psi.jacobian(x)
    assert close(curvature_Xi(M, x, xd), J.T @ curvature_Xi(N, psi(x), J @ xd) @ J)


@SETTINGS
@given(seeds, dims, dims)
def test_lemma3_xi_of_pulled_back_metric(seed, n, m):
    """Lemma 3: ξ_M = Jᵀ(ξ_N + (N + 2Ξ_N)J̇ẋ) − J̇ᵀΞ_NᵀJẋ, and = η_{M;S} if N is velocity-free."""
    rng = np.random.default_rng(seed)
    psi, N = RandomMap(rng, n, m), RandomMetric(rng, m)
    x, xd = random_state(rng, n)

    def M(p, v):
        J = psi.jacobian(p)
        return J.T @ N(psi(p), J @ v) @ J

    y, J, Jd = psi(x), psi.jacobian(x), psi.Jdot(x, xd)
    yd = J @ xd
    Xi_N, xi_N = curvature_terms(N, y, yd)
    expected = J.T @ (xi_N + (N(y, yd) + 2 * Xi_N) @ Jd @ xd) - Jd.T @ Xi_N.T @ J @ xd
    assert close(curvature_xi(M, x, xd), expected)

    # Velocity-free special case: ξ_M equals the structured curvature for S = (ψ, N).
    N0 = RandomMetric(rng, m, velocity_dependent=False)

    def M0(p, v):
        Jp = psi.jacobian(p)
        return Jp.T @ N0(psi(p), Jp @ v) @ Jp

    def z_map(p, v):
        return psi(p), psi.jacobian(p), psi.jdot_xdot(p, v)

    assert close(curvature_xi(M0, x, xd), structured_curvature(N0, z_map, x, xd))


@SETTINGS
@given(seeds, dims, dims)
def test_lemmas4_and_5_energy_identities(seed, n, m):
    """Lemma 4: ½ẋᵀG̊ₓẋ = ẋᵀξ_G. Lemma 5: ẋᵀ(−η_{G;S} + ½G̊ₓẋ) = 0 for G = LᵀHL."""
    rng = np.random.default_rng(seed)
    G = RandomMetric(rng, n)
    x, xd = random_state(rng, n)
    ring = curvature_G_ring(G, x, xd)
    assert close(0.5 * xd @ ring @ xd, xd @ curvature_xi(G, x, xd))

    psi, H = RandomMap(rng, n, m), RandomMetric(rng, m)

    def G_s(p, v):
        L = psi.jacobian(p)
        return L.T @ H(psi(p), L @ v) @ L

    def z_map(p, v):
        return psi(p), psi.jacobian(p), psi.jdot_xdot(p, v)

    eta = structured_curvature(H, z_map, x, xd)
    ring_s = curvature_G_ring(G_s, x, xd)
    scale = max(1.0, float(np.abs(xd @ eta)), float(np.abs(0.5 * xd @ ring_s @ xd)))
    assert abs(xd @ (-eta + 0.5 * ring_s @ xd)) <= RTOL * scale


def _vdot(G, Phi, x, xd, xdd):
    """d/dt V along (ẋ, ẍ), by complex step on t ↦ V(x + tẋ, ẋ + tẍ)."""
    return float(
        directional_derivative(
            lambda s: 0.5 * s[1] @ G(s[0], s[1]) @ s[1] + Phi(s[0]),
            np.stack([x, xd]),
            np.stack([xd, xdd]),
        )
    )


@SETTINGS
@given(seeds, dims)
def test_proposition1_Vdot_pointwise(seed, m):
    """Proposition 1: along the GDS, V̇ = −ẋᵀBẋ (velocity-dependent G)."""
    rng = np.random.default_rng(seed)
    G, P = RandomMetric(rng, m), RandomPotential(rng, m)
    x, xd = random_state(rng, m)
    xdd = gds_acceleration(G, P.damping, x, xd, Phi=P)
    vdot = _vdot(G, P, x, xd, xdd)
    expected = -xd @ P.B0 @ xd
    assert abs(vdot - expected) <= RTOL * max(1.0, abs(expected), float(np.abs(xdd).max()))


@SETTINGS
@given(seeds, dims, dims)
def test_proposition1_structured_Vdot_pointwise(seed, n, m):
    """Proposition 1 for a structured GDS: (G + Ξ_G)ẍ + η_{G;S} = −∇Φ − Bẋ ⇒ V̇ = −ẋᵀBẋ."""
    rng = np.random.default_rng(seed)
    psi, H, P = RandomMap(rng, n, m), RandomMetric(rng, m), RandomPotential(rng, n)
    R = RandomMetric(rng, n, velocity_dependent=False)  # keeps G ≻ 0 when m < n

    def G(p, v):
        L = psi.jacobian(p)
        return R(p, v) + L.T @ H(psi(p), L @ v) @ L

    def z_map(p, v):
        return psi(p), psi.jacobian(p), psi.jdot_xdot(p, v)

    x, xd = random_state(rng, n)
    # η for R + LᵀHL: R is velocity-free so its own ξ_R is its structured curvature.
    eta = curvature_xi(R, x, xd) + structured_curvature(H, z_map, x, xd)
    M = G(x, xd) + curvature_Xi(G, x, xd)
    xdd = np.linalg.solve(M, -gradient(P, x) - P.B0 @ xd - eta)
    vdot = _vdot(G, P, x, xd, xdd)
    expected = -xd @ P.B0 @ xd
    assert abs(vdot - expected) <= RTOL * max(1.0, abs(expected), float(np.abs(xdd).max()))


@settings(max_examples=10, deadline=None)
@given(seeds, dims)
def test_proposition1_V_along_trajectory(seed, m):
    """Proposition 1 integrated: V(T) − V(0) = −∫ẋᵀBẋ dt along an RK4 trajectory."""
    rng = np.random.default_rng(seed)
    G, P = RandomMetric(rng, m), RandomPotential(rng, m)
    x0, xd0 = random_state(rng, m, 0.5)

    def dynamics(s):
        x, xd = s[:m], s[m : 2 * m]
        xdd = gds_acceleration(G, P.damping, x, xd, Phi=P)
        return np.concatenate([xd, xdd, [xd @ P.B0 @ xd]])

    dt, steps = 2e-3, 250
    states = rk4(dynamics, np.concatenate([x0, xd0, [0.0]]), dt, steps)
    V = [lyapunov(G, P, s[:m], s[m : 2 * m]) for s in states]
    dissipated = states[-1][-1]
    # RK4 global error is O(dt⁴); with |ẍ| = O(10) over T = 0.5 s the energy balance
    # closes to ~1e-8 of V's scale. 1e-6 is a safe margin; a wrong curvature term
    # breaks the balance at O(1e-2) or more.
    assert abs(V[-1] - V[0] + dissipated) <= 1e-6 * max(1.0, abs(V[0]))
    assert all(b <= a + 1e-9 * max(1.0, abs(a)) for a, b in zip(V, V[1:], strict=False))


@settings(max_examples=10, deadline=None)
@given(seeds, dims)
def test_corollary3_geodesic_energy_conserved(seed, m):
    """Corollary 3: (M, G, 0, 0) keeps K = ½ẋᵀGẋ constant (velocity-dependent G)."""
    rng = np.random.default_rng(seed)
    G = RandomMetric(rng, m)
    x0, xd0 = random_state(rng, m, 0.5)

    def zero_damping(x, xd):
        return np.zeros((m, m))

    def dynamics(s):
        x, xd = s[:m], s[m:]
        return np.concatenate(
            [xd, gds_acceleration(G, zero_damping, x, xd, grad_Phi=lambda p: np.zeros(m))]
        )

    states = rk4(dynamics, np.concatenate([x0, xd0]), 2e-3, 250)
    K = [0.5 * s[m:] @ G(s[:m], s[m:]) @ s[m:] for s in states]
    # RK4 energy drift over 250 steps of O(1) dynamics is ~1e-10 relative.
    assert np.ptp(K) <= 1e-7 * max(K[0], 1e-3)


class _GdsLeaf:
    """A leaf policy from a GDS evaluated by the core's generic helpers (one instance)."""

    def __init__(self, G, B, Phi) -> None:
        self.G, self.B, self.Phi = G, B, Phi

    def __call__(self, y, yd):
        return gds_rmp(self.G, self.B, y[0], yd[0], Phi=self.Phi)


@SETTINGS
@given(seeds, dims, st.booleans())
def test_theorem1_pullback_of_gds_children_is_parent_gds(seed, n, velocity_dependent):
    """Theorem 1: the pullback of GDS children is the (structured) GDS with G = ΣJᵀG_iJ,
    B = ΣJᵀB_iJ, Φ = ΣΦ_i∘ψ_i; for velocity-free children a plain GDS."""
    rng = np.random.default_rng(seed)
    dims_children = [int(d) for d in rng.integers(1, 4, size=2)]
    maps = [RandomMap(rng, n, d) for d in dims_children]
    metrics = [RandomMetric(rng, d, velocity_dependent) for d in dims_children]
    potentials = [RandomPotential(rng, d) for d in dims_children]
    root = RmpRoot(n)
    for i, (psi, G_i, P_i) in enumerate(zip(maps, metrics, potentials, strict=True)):
        root.add_child(f"c{i}", psi.task_map(), _GdsLeaf(G_i, P_i.damping, P_i))
    x, xd = random_state(rng, n)
    solution = root.solve(x, xd)

    def G(p, v):
        return sum(
            m.jacobian(p).T @ Gi(m(p), m.jacobian(p) @ v) @ m.jacobian(p)
            for m, Gi in zip(maps, metrics, strict=True)
        )

    def Phi(p):
        return sum(Pi(m(p)) for m, Pi in zip(maps, potentials, strict=True))

    B = sum(m.jacobian(x).T @ Pi.B0 @ m.jacobian(x) for m, Pi in zip(maps, potentials, strict=True))

    assert close(solution.M, G(x, xd) + curvature_Xi(G, x, xd))
    eta = sum(
        structured_curvature(Gi, lambda p, v, m=m: (m(p), m.jacobian(p), m.jdot_xdot(p, v)), x, xd)
        for m, Gi in zip(maps, metrics, strict=True)
    )
    assert close(solution.f, -eta - gradient(Phi, x) - B @ xd)
    if not velocity_dependent:
        # Plain GDS: the parent's own ξ_G replaces the structured η.
        assert close(solution.f, -curvature_xi(G, x, xd) - gradient(Phi, x) - B @ xd)


@SETTINGS
@given(seeds, dims, dims)
def test_theorem2_Xi_psd_for_leaf_metrics_of_the_stated_form(seed, n, m):
    """Theorem 2: leaf metrics R + LᵀDL with ẏ_i ∂d_i ≥ 0 give Ξ_G ⪰ 0 at the root."""
    rng = np.random.default_rng(seed)
    psi, H = RandomMap(rng, n, m), RandomMetric(rng, m)

    def G(p, v):
        J = psi.jacobian(p)
        return J.T @ H(psi(p), J @ v) @ J

    x, xd = random_state(rng, n, 2.0)
    Xi = curvature_Xi(G, x, xd)
    assert np.allclose(Xi, Xi.T, atol=1e-10 * max(1.0, np.abs(Xi).max()))
    assert np.linalg.eigvalsh(0.5 * (Xi + Xi.T)).min() >= -1e-10 * max(1.0, np.abs(Xi).max())
