"""Shared checks of the leaf tests: the GDS natural form, Theorem 2's metric condition,
batched against single instances, and integrating a leaf alone with an energy check.

Imported by the ``test_leaves_*.py`` modules (tests/conftest.py says how).

The GDS checks differentiate each instance's ``gds(k)``, the leaf's own real-valued
formula, by difference quotients (:func:`difference_quotients`), each with an error
estimate that sets the tolerance, and compare the closed-form curvature terms and
potential gradient with them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numerics import assert_equal_to_rounding

from rmp_drake.core.rmp import (
    RESOLVE_RCOND,
    Rmp,
)

#: Relative step of the difference quotients: ``ε^{1/3}`` balances a second-order
#: stencil's truncation error ``O(h²)`` against its rounding error ``O(ε/h)``.
STEP = np.finfo(float).eps ** (1.0 / 3.0)
#: The smallest scale of a step (leaf units: m, rad, m/s, rad/s): the quotients at ``p``
#: step by ``STEP · max(‖p‖, STEP_FLOOR)``, so near 0 by ≤ 6e-9, below the smallest
#: lengths and speeds the leaves resolve there (``distance_floor ≥ 1e-6`` in the tests).
STEP_FLOOR = 1e-3
#: Rounding error of one evaluation of a leaf function, relative to its largest value on
#: the stencil: the functions are chains of a few tens of float operations (``≤ 100 ε``
#: each even where terms cancel), so ``1000 ε`` bounds it; the quotient divides it by the
#: step.
ROUNDING = 1e3 * np.finfo(float).eps
#: Rounding of the closed forms themselves, relative to the largest term of the sum they
#: are compared in (``f = −∇Φ − Bẋ − ξ``, ``M = G + Ξ``). A wrong term changes the sum by
#: O(1) of that term, nine orders of magnitude above this.
RTOL = 1e-9

#: Second-order difference stencils: name -> (offsets in steps, weights). The one-sided
#: ones reproduce the derivative of one branch where a leaf's function has a kink (a
#: clamp, a gate switching at ṡ = 0): the closed forms take one branch there.
_STENCILS = {
    "central": ((-1.0, 1.0), (-0.5, 0.5)),
    "forward": ((0.0, 1.0, 2.0), (-1.5, 2.0, -0.5)),
    "backward": ((-2.0, -1.0, 0.0), (0.5, -2.0, 1.5)),
}


def difference_quotients(
    fn: Callable[[np.ndarray], np.ndarray], p: np.ndarray, v: np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The derivative of ``fn`` at ``p`` along ``v`` by each stencil, with an error bound.

    Each stencil is taken at steps ``h`` and ``h/2`` (``h = STEP · max(‖p‖∞, STEP_FLOOR)
    / ‖v‖∞``) and extrapolated, ``D = (4 D(h/2) − D(h))/3``. The error bound is
    ``|D(h) − D(h/2)|`` (three times the asymptotic truncation error of ``D(h/2)``, which
    bounds that of the extrapolation) plus the rounding of the function values,
    ``ROUNDING · max|fn| · Σ|weights| / h`` per quotient, times ``5/3`` for the
    extrapolation's weights. Where a stencil straddles a kink its bound grows with its
    error, so a straddling stencil is never trusted more than it deserves.

    Args:
        fn: A function of one array returning an array (any shape).
        p: The point.
        v: The direction, same shape as ``p``.

    Returns:
        ``{stencil name: (derivative, error bound)}``, arrays of ``fn``'s shape.
    """
    p, v = np.asarray(p, float), np.asarray(v, float)
    v_norm = float(np.max(np.abs(v)))
    if v_norm == 0.0:
        zero = np.zeros_like(np.asarray(fn(p), float))
        return {name: (zero, zero) for name in _STENCILS}
    h = STEP * max(float(np.max(np.abs(p))), STEP_FLOOR) / v_norm
    values: dict[float, np.ndarray] = {}

    def at(t: float) -> np.ndarray:  # fn(p + t v), each point once
        if t not in values:
            values[t] = np.asarray(fn(p + t * v), float)
        return values[t]

    out = {}
    for name, (offsets, weights) in _STENCILS.items():
        quotients, magnitude = [], 0.0
        for step in (h, 0.5 * h):
            terms = [w * at(o * step) for o, w in zip(offsets, weights, strict=True)]
            quotients.append(sum(terms) / step)
            magnitude = max(magnitude, max(float(np.max(np.abs(at(o * step)))) for o in offsets))
        coarse, fine = quotients
        rounding = ROUNDING * magnitude * sum(abs(w) for w in weights) / (0.5 * h) * 5.0 / 3.0
        out[name] = ((4.0 * fine - coarse) / 3.0, np.abs(coarse - fine) + rounding)
    return out


@dataclass
class NumericGds:
    """One instance's natural form from difference quotients of its GDS, per stencil.

    Attributes:
        f: ``{stencil: (f, error bound)}`` with ``f = −∇Φ − Bẋ − ξ_G`` (``x``-derivatives).
        M: ``{stencil: (M, error bound)}`` with ``M = G + Ξ_G`` (``ẋ``-derivatives).
        xi: ``{stencil: (ξ_G, error bound)}``.
        Xi: ``{stencil: (Ξ_G, error bound)}``.
        f_scale: The largest of ``|∇Φ|``, ``|Bẋ|``, ``|ξ_G|`` (for :data:`RTOL`).
        M_scale: The largest of ``|G|``, ``|Ξ_G|``.
    """

    f: dict[str, tuple[np.ndarray, np.ndarray]]
    M: dict[str, tuple[np.ndarray, np.ndarray]]
    xi: dict[str, tuple[np.ndarray, np.ndarray]]
    Xi: dict[str, tuple[np.ndarray, np.ndarray]]
    f_scale: float
    M_scale: float


def numeric_gds(spec, x: np.ndarray, xd: np.ndarray) -> NumericGds:
    """The natural form of the GDS ``spec`` at ``(x, ẋ)`` (docs/math.md §2) by
    :func:`difference_quotients` along the coordinate axes (so that one-sided stencils
    take one side of a kink for every term).

    With ``Q_j = ∂/∂x_j (G(x, ẋ) ẋ)`` (``ẋ`` held fixed): ``G̊ₓẋ = Σ_j ẋ_j Q_j`` and
    ``∂_i(ẋᵀGẋ) = ẋᵀ Q_i``, so ``ξ_G = Σ_j ẋ_j Q_j − ½ (ẋᵀ Q_i)_i``; ``Ξ_G`` has the columns
    ``½ ∂/∂v_j (G(x, v) ẋ)`` at ``v = ẋ``; ``∇Φ`` is ``spec.grad_Phi`` when given.
    """
    x, xd = np.asarray(x, float), np.asarray(xd, float)
    m = x.size
    eye = np.eye(m)

    def G(p, v):
        return np.asarray(spec.G(p, v), float)

    Q = [difference_quotients(lambda p: G(p, xd) @ xd, x, e) for e in eye]
    Xi_columns = [difference_quotients(lambda v: G(x, v) @ xd, xd, e) for e in eye]
    if spec.grad_Phi is not None:
        exact = np.asarray(spec.grad_Phi(x), float).reshape(m)
        grad = {name: (exact, np.zeros(m)) for name in _STENCILS}
    else:
        partials = [difference_quotients(spec.Phi, x, e) for e in eye]
        grad = {
            name: (
                np.array([float(d[name][0]) for d in partials]),
                np.array([float(d[name][1]) for d in partials]),
            )
            for name in _STENCILS
        }
    Bxd = np.asarray(spec.B(x, xd), float) @ xd
    G0 = G(x, xd)
    f, M, xis, Xis = {}, {}, {}, {}
    f_scale, M_scale = 0.0, float(np.max(np.abs(G0)))
    speed = np.abs(xd)
    for name in _STENCILS:
        Qs = np.stack([q[name][0] for q in Q], axis=-1)  # column j: Q_j
        Q_error = np.stack([q[name][1] for q in Q], axis=-1)
        xi = Qs @ xd - 0.5 * (xd @ Qs)
        xi_error = Q_error @ speed + 0.5 * (speed @ Q_error)
        f[name] = (-grad[name][0] - Bxd - xi, grad[name][1] + xi_error)
        xis[name] = (xi, xi_error)
        Xi = 0.5 * np.stack([d[name][0] for d in Xi_columns], axis=-1)
        Xi_error = 0.5 * np.stack([d[name][1] for d in Xi_columns], axis=-1)
        M[name] = (G0 + Xi, Xi_error)
        Xis[name] = (Xi, Xi_error)
        f_scale = max(f_scale, *(float(np.max(np.abs(t))) for t in (grad[name][0], Bxd, xi)))
        M_scale = max(M_scale, float(np.max(np.abs(Xi))))
    return NumericGds(f, M, xis, Xis, f_scale, M_scale)


def matches(actual: np.ndarray, numeric: dict, scale: float) -> bool:
    """Whether ``actual`` agrees with the quotients of some stencil within its error bound
    plus :data:`RTOL` of ``scale``."""
    actual = np.asarray(actual, float)
    return any(
        bool(np.all(np.abs(actual - value) <= error + RTOL * scale))
        for value, error in numeric.values()
    )


def assert_rel_close(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-6) -> None:
    """Elementwise ``|a − b| ≤ rtol · max(|a|, |b|)`` (exact zeros must match exactly)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape
    scale = np.maximum(np.abs(actual), np.abs(expected))
    bad = np.abs(actual - expected) > rtol * scale
    assert not np.any(bad), f"mismatch: {actual[bad]} vs {expected[bad]}"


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
    """``f = −∇Φ − Bẋ − ξ_G`` and ``M = G + Ξ_G`` of ``leaf`` equal those of each instance's
    own ``gds(k)`` by difference quotients (:func:`numeric_gds`), within their error.

    This checks the leaf's closed-form curvature terms and potential gradient against
    derivatives of its metric and potential, independently of how the leaf computes them.
    """
    rmp = leaf(x, xd)
    for k in range(x.shape[0]):
        numeric = numeric_gds(leaf.gds(k), x[k], xd[k])
        assert matches(rmp.f[k], numeric.f, numeric.f_scale), (k, x[k], xd[k], rmp.f[k], numeric.f)
        assert matches(rmp.M[k], numeric.M, numeric.M_scale), (k, x[k], xd[k], rmp.M[k], numeric.M)


def metric_and_rate(leaf, x: np.ndarray, xd: np.ndarray, k: int) -> tuple[float, float, float]:
    """For a 1-D leaf: ``g`` of instance ``k``, ``ẋ ∂g/∂ẋ`` and that rate's error bound.

    Theorem 2's condition on a velocity-dependent metric is ``ẋ ∂g/∂ẋ ≥ 0`` (then
    ``Ξ_G ≥ 0``); the derivative is the difference quotient of ``gds(k).G`` with the
    smallest error bound (:func:`difference_quotients`), not the leaf's closed form.
    """
    G = leaf.gds(k).G
    g = float(np.asarray(G(x[k], xd[k]))[0, 0])
    quotients = difference_quotients(lambda v: G(x[k], v)[0, 0], xd[k], np.ones(1))
    derivative, error = min(quotients.values(), key=lambda q: float(q[1]))
    speed = abs(float(xd[k, 0]))
    return g, float(xd[k, 0] * derivative), speed * float(error)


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
