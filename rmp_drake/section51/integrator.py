"""Adaptive Dormand–Prince 5(4) integration with exact output times and frozen components.

Used by both Section 5.1 demonstrations (:mod:`rmp_drake.section51`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Dormand–Prince 5(4) tableau (FSAL: the 7th stage is the next step's first).
_DP_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_DP_B5 = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_DP_B4 = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
_DP_E = _DP_B5 - _DP_B4


@dataclass(frozen=True)
class Trajectory:
    """An integrated trajectory sampled at the requested output times.

    Attributes:
        t: Output times, shape ``(T,)``.
        y: States at ``t``, shape ``(T, n)``.
        steps: Accepted steps.
        rejected: Rejected step attempts.
        frozen_at: Per state component, the time it was frozen (``inf`` if never).
    """

    t: np.ndarray
    y: np.ndarray
    steps: int
    rejected: int
    frozen_at: np.ndarray


def _dormand_prince_step(
    rhs: Callable[[np.ndarray], np.ndarray],
    y: np.ndarray,
    h: float,
    k1: np.ndarray,
    frozen: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """One Dormand–Prince 5(4) step of size ``h`` from ``y`` (first stage ``k1``), the
    frozen components' derivatives 0.

    Returns:
        ``(y_new, err, ks)``: the 5th-order state, the embedded error estimate and the
        seven stages (the last is the next step's first).
    """
    ks = [k1]
    for a_row in _DP_A[1:]:
        stage = y + h * sum(a * k for a, k in zip(a_row, ks, strict=False) if a)
        ks.append(np.where(frozen, 0.0, rhs(stage)))
    y_new = y + h * sum(b * k for b, k in zip(_DP_B5, ks, strict=True) if b)
    err = h * sum(e * k for e, k in zip(_DP_E, ks, strict=True) if e)
    return y_new, err, ks


def _error_norm(
    err: np.ndarray, y: np.ndarray, y_new: np.ndarray, frozen: np.ndarray, atol: float, rtol: float
) -> float:
    """The RMS of ``err / (atol + rtol·max(|y|, |y_new|))`` over the non-frozen components
    (0 when every component is frozen)."""
    scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
    live = ~frozen
    return float(np.sqrt(np.mean((err[live] / scale[live]) ** 2))) if live.any() else 0.0


def _progress_bar(description: str | None, total: float):
    """A tqdm bar over ``total`` seconds, or ``None`` without a description."""
    if description is None:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=description, unit="s", leave=False)


def integrate(
    rhs: Callable[[np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_out: np.ndarray,
    *,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    h_max: float = np.inf,
    h0: float = 1e-4,
    freeze: Callable[[np.ndarray], np.ndarray] | None = None,
    progress: str | None = None,
) -> Trajectory:
    """Integrates the autonomous ODE ``ẏ = rhs(y)`` by adaptive Dormand–Prince 5(4).

    A step is accepted when the RMS of ``err / (atol + rtol·max(|y|, |y_new|))`` over
    the non-frozen components is ≤ 1 (``err``: the embedded 4th-order estimate); the
    next step is ``h · clip(0.9·err^{-1/5}, 0.2, 5)``. Steps are shortened to land on
    every output time exactly (no interpolation). After each accepted step,
    ``freeze(y)`` may mark components to freeze: their derivative is 0 from then on.

    Args:
        rhs: The vector field, ``(n,) -> (n,)``.
        y0: Initial state, shape ``(n,)``.
        t_out: Increasing output times, ``t_out[0]`` the initial time.
        rtol: Relative local error tolerance.
        atol: Absolute local error tolerance.
        h_max: Largest step.
        h0: First trial step.
        freeze: Optional ``y -> bool mask (n,)`` of components to freeze from now on.
        progress: A tqdm description to show a progress bar; ``None`` for none.

    Returns:
        The :class:`Trajectory`.

    Raises:
        RuntimeError: if the step size falls below ``1e-14`` (a singularity).
    """
    t_out = np.asarray(t_out, dtype=float)
    y = np.array(y0, dtype=float)
    frozen = np.zeros(y.size, bool) if freeze is None else np.asarray(freeze(y), bool).copy()
    frozen_at = np.where(frozen, t_out[0], np.inf)
    out = np.empty((t_out.size, y.size))
    out[0] = y
    t, h, j = float(t_out[0]), float(h0), 1
    steps = rejected = 0
    bar = _progress_bar(progress, float(t_out[-1] - t_out[0]))
    k1 = np.where(frozen, 0.0, rhs(y))
    while j < t_out.size:
        limit = t_out[j] - t
        h_try = min(h, h_max, limit)
        y_new, err, ks = _dormand_prince_step(rhs, y, h_try, k1, frozen)
        norm = _error_norm(err, y, y_new, frozen, atol, rtol)
        factor = 5.0 if norm == 0.0 else min(5.0, max(0.2, 0.9 * norm**-0.2))
        if norm > 1.0:
            rejected += 1
            h = h_try * factor
            if h < 1e-14:
                raise RuntimeError(f"integrate: step size underflow at t={t}")
            continue
        landed = h_try == limit
        t = float(t_out[j]) if landed else t + h_try
        y = y_new
        k1 = ks[6]
        steps += 1
        if bar is not None:
            bar.update(h_try)
        if freeze is not None:
            new = np.asarray(freeze(y), bool) & ~frozen
            if new.any():
                frozen |= new
                frozen_at[new] = t
                k1 = np.where(frozen, 0.0, k1)
        if landed:
            out[j] = y
            j += 1
        # A step shortened to land on an output time says little about the next one.
        h = max(h, h_try * factor) if h_try < h else h_try * factor
    if bar is not None:
        bar.close()
    return Trajectory(t_out, out, steps, rejected, frozen_at)
