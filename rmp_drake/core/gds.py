"""Geometric dynamical systems: curvature terms, structured curvature, Lyapunov function.

Spec §2–3. A GDS ``(M, G, B, Φ)`` on ``x ∈ Rᵐ`` has the dynamics

    (G + Ξ_G) ẍ + ξ_G = −∇Φ − B ẋ                                          (5)

and, as a leaf, the natural-form RMP ``[−∇Φ − Bẋ − ξ_G, G + Ξ_G]``.

These helpers take ``G(x, ẋ)`` (and ``Φ``, ``B``) as plain functions and differentiate
them numerically, so that a user can write a new leaf without deriving its curvature
by hand. The default is complex-step differentiation (see
:mod:`rmp_drake.core.derivatives`), exact to rounding for functions written with
operations that extend to complex numbers; ``method="central"`` serves functions that
are not complex-safe. Each call costs ``2m + 1`` evaluations of ``G``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rmp_drake.core.derivatives import (
    directional_derivative,
    gradient,
)
from rmp_drake.core.rmp import Rmp

#: A metric (or damping) function ``(x, ẋ) -> (m, m)``.
MatrixFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: A potential ``Φ(x) -> float``.
ScalarFn = Callable[[np.ndarray], float]


def _columns_along(fn: Callable, x: np.ndarray, method: str) -> np.ndarray:
    """Stacks ``∂fn/∂x_j`` as columns: ``(fn-out, m)`` for vector-valued ``fn``."""
    cols = [directional_derivative(fn, x, e, method) for e in np.eye(x.size)]
    return np.stack(cols, axis=-1)


def curvature_Xi(G: MatrixFn, x: np.ndarray, xd: np.ndarray, method: str = "complex_step"):
    """``Ξ_G = ½ Σ_i ẋ_i ∂_ẋ g_i(x, ẋ)`` (docs/math.md §2), shape ``(m, m)``.

    Column ``j`` is ``½ ∂/∂ẋ_j (G(x, v) ẋ)`` with ``ẋ`` held fixed, so ``Ξ_G`` is half
    the Jacobian of ``v ↦ G(x, v) ẋ`` at ``v = ẋ``. Zero for a velocity-free ``G``.

    Args:
        G: The metric function.
        x: Position, shape ``(m,)``.
        xd: Velocity, shape ``(m,)``.
        method: ``"complex_step"`` or ``"central"``.
    """
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    return 0.5 * _columns_along(lambda v: G(x, v) @ xd, xd, method)


def curvature_G_ring(G: MatrixFn, x: np.ndarray, xd: np.ndarray, method: str = "complex_step"):
    """``G̊ₓ = [∂ₓ g_i(x, ẋ) ẋ]_i`` (docs/math.md §2): the derivative of ``G(·, ẋ)`` along ``ẋ``."""
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    return directional_derivative(lambda p: G(p, xd), x, xd, method)


def curvature_xi(G: MatrixFn, x: np.ndarray, xd: np.ndarray, method: str = "complex_step"):
    """``ξ_G = G̊ₓ ẋ − ½ ∇ₓ(ẋᵀ G(x, ẋ) ẋ)`` (docs/math.md §2), shape ``(m,)``; ``ẋ`` held fixed."""
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    ring = curvature_G_ring(G, x, xd, method)
    grad_energy = gradient(lambda p: xd @ G(p, xd) @ xd, x, method)
    return ring @ xd - 0.5 * grad_energy


def curvature_terms(
    G: MatrixFn, x: np.ndarray, xd: np.ndarray, method: str = "complex_step"
) -> tuple[np.ndarray, np.ndarray]:
    """Returns ``(Ξ_G, ξ_G)`` (docs/math.md §2) at ``(x, ẋ)``."""
    return curvature_Xi(G, x, xd, method), curvature_xi(G, x, xd, method)


def structured_curvature(
    H: MatrixFn,
    z_map: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    x: np.ndarray,
    xd: np.ndarray,
    method: str = "complex_step",
) -> np.ndarray:
    """``η_{G;S} = Lᵀ(ξ_H + (H + Ξ_H) L̇ẋ)`` for the structure ``G = Lᵀ H L`` (docs/math.md §3).

    Args:
        H: The metric on ``z``, ``(z, ż) -> (k, k)``.
        z_map: ``(x, ẋ) -> (z, L, L̇ẋ)`` with ``L = ∂z/∂x`` of shape ``(k, m)``.
        x: Position, shape ``(m,)``.
        xd: Velocity, shape ``(m,)``.
        method: Differentiation method for ``ξ_H`` and ``Ξ_H``.
    """
    z, L, Ldot_xdot = z_map(np.asarray(x, float), np.asarray(xd, float))
    zd = L @ xd
    Xi_H, xi_H = curvature_terms(H, z, zd, method)
    return L.T @ (xi_H + (H(z, zd) + Xi_H) @ Ldot_xdot)


def potential_gradient(
    x: np.ndarray,
    Phi: ScalarFn | None = None,
    grad_Phi: Callable[[np.ndarray], np.ndarray] | None = None,
    method: str = "complex_step",
) -> np.ndarray:
    """``∇Φ(x)``: ``grad_Phi(x)`` when given, else the numerical gradient of ``Phi``.

    Raises:
        ValueError: when neither ``Phi`` nor ``grad_Phi`` is given.
    """
    if grad_Phi is not None:
        return np.asarray(grad_Phi(x), dtype=float).reshape(np.size(x))
    if Phi is None:
        raise ValueError("a GDS needs Phi or grad_Phi")
    return gradient(Phi, x, method)


def gds_rmp(
    G: MatrixFn,
    B: MatrixFn,
    x: np.ndarray,
    xd: np.ndarray,
    Phi: ScalarFn | None = None,
    grad_Phi: Callable[[np.ndarray], np.ndarray] | None = None,
    method: str = "complex_step",
) -> Rmp:
    """The natural-form RMP of a leaf GDS: ``[−∇Φ − Bẋ − ξ_G, G + Ξ_G]`` (docs/math.md §2).

    Args:
        G: Metric ``(x, ẋ) -> (m, m)``.
        B: Damping ``(x, ẋ) -> (m, m)``.
        x: Position, shape ``(m,)``.
        xd: Velocity, shape ``(m,)``.
        Phi: Potential (used when ``grad_Phi`` is not given).
        grad_Phi: Potential gradient.
        method: Differentiation method.

    Returns:
        One RMP (``K = 1``).
    """
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    Xi, xi = curvature_terms(G, x, xd, method)
    f = -potential_gradient(x, Phi, grad_Phi, method) - np.asarray(B(x, xd)) @ xd - xi
    return Rmp(f, np.real(np.asarray(G(x, xd))) + Xi)


def lyapunov(G: MatrixFn, Phi: ScalarFn, x: np.ndarray, xd: np.ndarray) -> float:
    """``V = ½ ẋᵀ G(x, ẋ) ẋ + Φ(x)`` (Proposition 1)."""
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    return float(0.5 * xd @ np.asarray(G(x, xd)) @ xd + Phi(x))


def gds_acceleration(
    G: MatrixFn,
    B: MatrixFn,
    x: np.ndarray,
    xd: np.ndarray,
    Phi: ScalarFn | None = None,
    grad_Phi: Callable[[np.ndarray], np.ndarray] | None = None,
    method: str = "complex_step",
) -> np.ndarray:
    """Solves eq. (5) for ``ẍ`` (``G + Ξ_G`` must be non-singular)."""
    rmp = gds_rmp(G, B, x, xd, Phi, grad_Phi, method)
    return np.linalg.solve(rmp.M[0], rmp.f[0])
