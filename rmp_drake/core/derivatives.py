"""Numerical directional derivatives used by the GDS helpers and callable task maps.

Two methods:

- ``"complex_step"`` (default): ``D f(x)[v] = Im f(x + i h v) / h`` with ``h = 1e-30``.
  It has no subtractive cancellation, so it is exact to rounding for any step, which
  matters near singular boundaries (a metric ``∝ 1/s`` as ``s → 0``) where central
  differences lose most of their digits. It needs ``f`` written with operations that
  extend analytically to complex numbers (``np.exp``, ``np.log``, products, powers;
  comparisons on ``np.real(x)``).
- ``"central"``: ``(f(x + h v) − f(x − h v)) / 2h`` with ``h = ε^{1/3}·max(1, ‖x‖)/‖v‖``,
  for code that is not complex-safe (``abs``, ``np.maximum`` on data, ...).
  Accuracy is about ``ε^{2/3}`` relative where the function is smooth at scale ``‖x‖``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

METHODS = ("complex_step", "central")
_COMPLEX_STEP = 1e-30
_CENTRAL_STEP = np.finfo(float).eps ** (1.0 / 3.0)


def check_method(method: str) -> None:
    """Raises ``ValueError`` if ``method`` is not one of :data:`METHODS`."""
    if method not in METHODS:
        raise ValueError(f"unknown derivative method {method!r}; valid: {', '.join(METHODS)}")


def directional_derivative(
    fn: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    v: np.ndarray,
    method: str = "complex_step",
) -> np.ndarray:
    """Returns the derivative of ``fn`` at ``x`` in the direction ``v``.

    Args:
        fn: A function of one array argument returning an array (any shape).
        x: The point.
        v: The direction, same shape as ``x``.
        method: ``"complex_step"`` or ``"central"`` (see the module docstring).
    """
    check_method(method)
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    if method == "complex_step":
        return np.imag(fn(x + 1j * _COMPLEX_STEP * v)) / _COMPLEX_STEP
    norm_v = float(np.linalg.norm(v))
    if norm_v == 0.0:
        return np.zeros_like(np.real(np.asarray(fn(x), dtype=float)))
    h = _CENTRAL_STEP * max(1.0, float(np.linalg.norm(x))) / norm_v
    return (np.asarray(fn(x + h * v)) - np.asarray(fn(x - h * v))) / (2.0 * h)


def jacobian(
    fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray, method: str = "complex_step"
) -> np.ndarray:
    """Returns ``∂fn/∂x`` with the derivative axis last: shape ``fn(x).shape + x.shape``.

    Args:
        fn: A function of a 1-D array.
        x: The point, shape ``(n,)``.
        method: ``"complex_step"`` or ``"central"``.
    """
    x = np.asarray(x, dtype=float)
    columns = [directional_derivative(fn, x, e, method) for e in np.eye(x.size)]
    return np.stack(columns, axis=-1)


def gradient(
    fn: Callable[[np.ndarray], float], x: np.ndarray, method: str = "complex_step"
) -> np.ndarray:
    """Returns the gradient of a scalar function, shape ``(n,)``."""
    return np.asarray(jacobian(fn, x, method)).reshape(np.size(x))
