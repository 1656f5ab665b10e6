"""Tolerances for comparing two computations of the same quantity.

Two code paths that evaluate the same formulas (vectorized and scalar, batched and one at
a time, a fast path and its reference) agree only to rounding: numpy's vectorized loops,
BLAS kernels and libm round differently by an ulp or two, and which one runs depends on
the numpy build, the array's length and layout, and the CPU. The difference is then a
few units in the last place of the largest term that was summed, not of each result
(an entry that cancels to ~0 carries the rounding of its terms). Comparisons of the same
code run twice on the same inputs (determinism) stay exact.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)
#: Units in the last place allowed by :func:`assert_equal_to_rounding`: the few roundings
#: (each at most half an ulp) of a short sum or product, with a margin.
ULPS = 8


def rounding_atol(*references, ulps: float = ULPS, scale: float | None = None) -> float:
    """``ulps`` units in the last place of the largest magnitude in ``references``.

    The magnitude is at least 1 (metres, radians and unit vectors of O(1) are the
    inputs), or ``scale`` when given (the largest term of a sum, when known).
    """
    if scale is None:
        scale = max([1.0] + [float(np.max(np.abs(r), initial=0.0)) for r in references])
    return ulps * EPS * scale


def assert_equal_to_rounding(
    actual, expected, *, ulps: float = ULPS, scale: float | None = None, err_msg: str = ""
) -> None:
    """``actual`` equals ``expected`` up to :func:`rounding_atol` of both."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    atol = rounding_atol(actual, expected, ulps=ulps, scale=scale)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=atol, err_msg=err_msg)
