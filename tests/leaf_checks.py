"""Shared checks of the leaf tests: the GDS natural form, Theorem 2's metric condition,
batched against single instances, and integrating a leaf alone with an energy check.

Imported by the ``test_leaves_*.py`` modules (tests/conftest.py says how).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numerics import assert_equal_to_rounding

from rmp_drake.core.derivatives import directional_derivative
from rmp_drake.core.gds import gds_rmp
from rmp_drake.core.rmp import (
    RESOLVE_RCOND,
    Rmp,
)


def assert_rel_close(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-6) -> None:
    """Elementwise ``|a − b| ≤ rtol · max(|a|, |b|)`` (exact zeros must match exactly)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape
    scale = np.maximum(np.abs(actual), np.abs(expected))
    bad = np.abs(actual - expected) > rtol * scale
    assert not np.any(bad), f"mismatch: {actual[bad]} vs {expected[bad]}"


def gds_reference(leaf, x: np.ndarray, xd: np.ndarray) -> Rmp:
    """The natural form from the generic helper on each instance's own ``gds(k)``."""
    specs = [leaf.gds(k) for k in range(x.shape[0])]
    return Rmp.concatenate(
        [
            gds_rmp(s.G, s.B, xk, xdk, s.Phi, s.grad_Phi)
            for s, xk, xdk in zip(specs, x, xd, strict=True)
        ]
    )


def batched_resolve(rmp: Rmp) -> np.ndarray:
    """:func:`rmp_drake.core.rmp.resolve` for every instance at once (same cut-off rule)."""
    M = 0.5 * (rmp.M + rmp.M.transpose(0, 2, 1))
    lam, V = np.linalg.eigh(M)
    largest = np.max(np.abs(lam), axis=1, keepdims=True)
    keep = (np.abs(lam) > RESOLVE_RCOND * largest) & (largest > 0)
    coeff = np.where(keep, np.einsum("kji,kj->ki", V, rmp.f) / np.where(keep, lam, 1.0), 0.0)
    return np.einsum("kij,kj->ki", V, coeff)


def _rk4(leaf, x, v, h):
    """One classic RK4 step of ``ẍ = resolve(leaf(x, ẋ))`` with per-instance steps ``h``."""

    def acc(x, v):
        return batched_resolve(leaf(x, v))

    k1x, k1v = v, acc(x, v)
    k2x, k2v = v + h / 2 * k1v, acc(x + h / 2 * k1x, v + h / 2 * k1v)
    k3x, k3v = v + h / 2 * k2v, acc(x + h / 2 * k2x, v + h / 2 * k2v)
    k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
    return (
        x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x),
        v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v),
    )


@dataclass
class EnergyRun:
    """Result of :func:`integrate_alone`."""

    #: Largest ``ΔV − bound`` over all accepted steps (``≤ 0``: V never rose beyond it).
    excess: float
    #: Smallest value of each coordinate over each trajectory, shape ``(K, m)``.
    x_min: np.ndarray
    #: Number of instances that did not reach the horizon (should be 0).
    unfinished: int
    #: Final states.
    x: np.ndarray
    xd: np.ndarray


def integrate_alone(
    leaf,
    x,
    xd,
    T,
    done=None,
    events=None,
    tol=1e-8,
    vtol=1e-6,
    h0=1e-3,
    h_max=0.05,
    max_iter=5000,
) -> EnergyRun:
    """Integrates each instance of ``leaf`` alone, ``ẍ = resolve([f, M])``, and checks V.

    Adaptive RK4 with step doubling, every instance with its own step: ``y_f`` is one
    step ``h``, ``y_h`` two steps ``h/2``. A step is accepted when ``|x_h − x_f|``,
    ``|ẋ_h − ẋ_f|`` and ``|V(y_h) − V(y_f)|`` are within ``tol``, ``vtol`` and ``tol``
    (relative to ``1 + |·|``); then ``y_h`` is kept and the energy check is made.

    Tolerance of the energy check: the exact flow has ``V̇ = −ẋᵀBẋ ≤ 0``
    (Proposition 1), so any rise of ``V`` over a step is integration error. For RK4 in
    its asymptotic regime the error of ``y_h`` is ``≈ (y_h − y_f)/15`` (Richardson); the
    bound allows the whole ``|y_h − y_f|`` (i.e. only assumes the doubled step is
    first-order accurate, which also covers steps across the C¹ kinks of the leaves'
    gates and clamps), mapped to ``V`` without cancellation:
    ``bound = Σ_i |∂V/∂y_i| |y_h − y_f|_i + 1e-13 (1 + |V|)``, the last term for
    rounding in evaluating ``V``; ``∂V/∂y`` by central differences.

    Where the leaf's force jumps (``events``: the joint limits, where ``ξ_A`` drops to 0)
    RK4 is only first-order and step doubling estimates nothing. Crossings are located
    (a step that would cross is retried up to just before the surface, secant estimate,
    until the crossing step is ≤ 1e-12), and the crossing step gets the first-order
    allowance ``|∂V/∂ẋ| h |Δẍ| + |∂V/∂x| h² |Δẍ|``: every RK4 stage's acceleration is
    off by at most the jump ``|Δẍ|`` (estimated as the change of ``ẍ`` over the step)
    and the stage weights sum to 1.

    Args:
        leaf: A leaf with ``__call__`` and ``energy`` (vectorized over instances).
        x: Initial positions, ``(K, m)``.
        xd: Initial velocities, ``(K, m)``.
        T: Horizon.
        done: Optional ``(x, ẋ) -> (K,) bool``: instances to stop early.
        events: Optional ``x -> (K, E)``: surfaces (zeros) where the force is discontinuous.
        tol: Position/energy tolerance; ``vtol``: velocity tolerance.
        h0: Initial step; ``h_max``: largest step.
        max_iter: Iteration cap.
    """
    x, xd = np.array(x, float), np.array(xd, float)
    K, m = x.shape
    t, h = np.zeros(K), np.full(K, h0)
    V = leaf.energy(x, xd)
    excess, x_min = -np.inf, x.copy()
    active = np.ones(K, bool)
    for _ in range(max_iter):
        if not active.any():
            break
        step = np.where(active, np.minimum(h, T - t), 0.0)[:, None]
        xf, vf = _rk4(leaf, x, xd, step)
        xh, vh = _rk4(leaf, *_rk4(leaf, x, xd, step / 2), step / 2)
        Vf, Vh = leaf.energy(xf, vf), leaf.energy(xh, vh)
        err = np.max(np.abs(xh - xf) / (tol * (1 + np.abs(x) + np.abs(xd))), axis=1)
        err = np.maximum(err, np.max(np.abs(vh - vf) / (vtol * (1 + np.abs(xd))), axis=1))
        err = np.maximum(err, np.abs(Vh - Vf) / (tol * (1 + np.abs(V))))
        accept = active & (err <= 1.0)
        shorten = np.full(K, np.inf)  # the step a refused crossing is retried with
        crossing = np.zeros(K, bool)
        if events is not None:
            g0, g1 = events(x), events(xh)
            crosses = np.sign(g0) != np.sign(g1)
            crossing = crosses.any(axis=1)
            theta = np.min(np.where(crosses, g0 / np.where(crosses, g0 - g1, 1.0), 1.0), axis=1)
            refuse = accept & crossing & (step[:, 0] > 1e-12)
            accept &= ~refuse
            shorten = np.where(refuse, np.maximum(theta * (1 - 1e-3), 1e-3) * step[:, 0], shorten)
            # The jump of the acceleration across the surface, for the crossing allowance.
            jump = np.abs(batched_resolve(leaf(xh, vh)) - batched_resolve(leaf(x, xd)))
        bound = 1e-13 * (1 + np.abs(V))
        for i in range(m):  # |∂V/∂y_i| |Δy_i| for positions and velocities
            e = np.zeros_like(x)
            e[:, i] = 1e-6 * (1 + np.abs(xh[:, i]))
            gx = (leaf.energy(xh + e, vh) - leaf.energy(xh - e, vh)) / (2 * e[:, i])
            bound += np.abs(gx) * np.abs(xh - xf)[:, i]
            e[:, i] = 1e-6 * (1 + np.abs(vh[:, i]))
            gv = (leaf.energy(xh, vh + e) - leaf.energy(xh, vh - e)) / (2 * e[:, i])
            bound += np.abs(gv) * np.abs(vh - vf)[:, i]
            if events is not None:  # first-order error of a step across a force jump
                h_i = step[:, 0]
                allowance = (np.abs(gv) * h_i + np.abs(gx) * h_i**2) * jump[:, i]
                bound += np.where(crossing, allowance, 0.0)
        if accept.any():
            excess = max(excess, float(np.max((Vh - V - bound)[accept])))
        x, xd = np.where(accept[:, None], xh, x), np.where(accept[:, None], vh, xd)
        V, t = np.where(accept, Vh, V), np.where(accept, t + step[:, 0], t)
        x_min = np.minimum(x_min, x)
        grow = np.clip(0.9 * np.maximum(err, 1e-10) ** -0.2, 0.2, 4.0)
        h = np.where(active, np.minimum(np.minimum(h_max, step[:, 0] * grow), shorten), h)
        active = t < T * (1 - 1e-12)
        if done is not None:
            active &= ~done(x, xd)
    return EnergyRun(excess, x_min, int(active.sum()), x, xd)


def assert_natural_form_is_gds(leaf, x: np.ndarray, xd: np.ndarray) -> None:
    """``f = −∇Φ − Bẋ − ξ_G`` and ``M = G + Ξ_G`` of ``leaf`` equal the generic helper's.

    The generic helper (:func:`rmp_drake.core.gds.gds_rmp`) differentiates each instance's
    own ``gds(k)`` by complex step, so this checks the leaf's closed-form curvature terms
    and potential gradient independently of how the leaf computes them.
    """
    rmp, ref = leaf(x, xd), gds_reference(leaf, x, xd)
    assert_rel_close(rmp.f, ref.f)
    assert_rel_close(rmp.M, ref.M)


def metric_and_rate(leaf, x: np.ndarray, xd: np.ndarray, k: int) -> tuple[float, float]:
    """For a 1-D leaf: ``g`` of instance ``k`` and ``ẋ ∂g/∂ẋ`` (complex step on its GDS).

    Theorem 2's condition on a velocity-dependent metric is ``ẋ ∂g/∂ẋ ≥ 0`` (then
    ``Ξ_G ≥ 0``); the derivative is taken on ``gds(k).G``, not on the leaf's closed form.
    """
    G = leaf.gds(k).G
    g = float(np.real(G(x[k], xd[k]))[0, 0])
    dg = directional_derivative(lambda v: G(x[k], v), xd[k], np.ones(1))[0, 0]
    return g, float(xd[k, 0] * np.real(dg))


def assert_batch_equals_single(make, params: dict, x: np.ndarray, xd: np.ndarray) -> None:
    """``make(**params)`` on ``K`` instances equals ``K`` one-instance leaves, to rounding:
    the same formulas, but numpy's loops over ``K`` values and over one may round
    differently (by an ulp, on another CPU or numpy build), so each instance's ``f`` and
    ``M`` agree to a few ulps of their largest entry (:mod:`numerics`).

    Args:
        make: The leaf's constructor (per-instance parameters as arrays of length ``K``).
        params: The per-instance parameters.
        x: Positions, ``(K, 1)``.
        xd: Velocities, ``(K, 1)``.
    """
    batch = make(**params)(x, xd)
    for k in range(x.shape[0]):
        one = make(**{n: v[k] for n, v in params.items()})(x[k : k + 1], xd[k : k + 1])
        assert_equal_to_rounding(one.f[0], batch.f[k])
        assert_equal_to_rounding(one.M[0], batch.M[k])
