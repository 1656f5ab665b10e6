"""The NaN guard of the RMPflow systems: finite-value checks that name the offending port.

Every system checks its inputs and outputs with one cheap sum per array
(:func:`all_finite`); only after one fails is the exact location searched, to raise a
``RuntimeError`` naming the system, the port and the entry (:func:`raise_if_non_finite`,
:func:`raise_if_non_finite_goal`). So no system outputs NaN.

A state input is also bounded (:data:`MAX_STATE_MAGNITUDE`, :func:`state_in_range`,
:func:`raise_if_out_of_range`): a finite but huge velocity (1e308) would overflow the
first product of the kinematics, and the NaN would be found only downstream, on a port
the user never connected.
"""

from __future__ import annotations

import math

import numpy as np


def all_finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of the arrays is finite, by one sum per array.

    A NaN or ±inf entry makes the sum NaN or ±inf, so a finite total proves every entry
    finite; a non-finite total (which a sum of huge finite entries may also give) falls
    back to the exact test.
    """
    total = 0.0
    for array in arrays:
        total += float(array.sum())
    return math.isfinite(total) or all(bool(np.isfinite(a).all()) for a in arrays)


def raise_if_non_finite(system: str, port: str, **arrays: np.ndarray) -> None:
    """Raises ``RuntimeError`` naming ``system``, ``port``, the array and the index of its
    first non-finite entry; returns if every array is finite."""
    if all_finite(*arrays.values()):
        return
    for name, array in arrays.items():
        if not np.all(np.isfinite(array)):
            index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
            raise RuntimeError(
                f"{system}: input port '{port}' gave a non-finite {name} at index {index}"
            )


#: Largest magnitude of a state entry (rad, m, rad/s or m/s): no robot joint turns or
#: moves a million units (per second); beyond it the kinematics' products overflow.
MAX_STATE_MAGNITUDE = 1e6


def state_in_range(x: np.ndarray) -> bool:
    """Whether every entry of ``x`` is finite and at most :data:`MAX_STATE_MAGNITUDE` in
    magnitude, by one dot product: ``x·x <= MAX²`` proves it (a non-finite or huge entry
    makes the product large or non-finite); a larger product falls back to the exact
    test."""
    total = float(x @ x)
    if total <= MAX_STATE_MAGNITUDE * MAX_STATE_MAGNITUDE:
        return True
    return bool(np.all(np.abs(x) <= MAX_STATE_MAGNITUDE))  # False for NaN too


def raise_if_out_of_range(system: str, port: str, name: str, x: np.ndarray) -> None:
    """Raises ``RuntimeError`` naming ``system``, ``port`` and the first entry of ``x``
    that is not finite or beyond :data:`MAX_STATE_MAGNITUDE`; returns if there is none."""
    raise_if_non_finite(system, port, **{name: x})
    bad = np.flatnonzero(np.abs(x) > MAX_STATE_MAGNITUDE)
    if bad.size:
        i = int(bad[0])
        raise RuntimeError(
            f"{system}: input port '{port}' gave {name}[{i}] = {float(x[i]):g}, beyond"
            f" ±{MAX_STATE_MAGNITUDE:g} (rad, m, rad/s or m/s): not the state of a robot"
        )


def _describe(value: float) -> str:
    return "NaN" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def raise_if_non_finite_goal(kind: str, port: str, is_pose: bool, rows: np.ndarray) -> None:
    """Raises naming the first non-finite goal entry in the port's terms.

    ``rows`` is the port's block of the goal matrix: for a pose ``[R_WT | p_WT]ᵀ`` (row
    ``r < 3`` is column ``r`` of ``R_WT``, row 3 is ``p_WT``), for a position ``p_WTᵀ``.
    """
    bad = np.argwhere(~np.isfinite(rows))
    if bad.size == 0:
        return
    r, c = (int(i) for i in bad[0])
    value = _describe(float(rows[r, c]))
    if not is_pose:
        entry = f"{port}[{c}] is {value}"
    elif r < 3:
        entry = f"{port}: rotation entry ({c}, {r}) is {value}"
    else:
        entry = f"{port}: translation entry [{c}] is {value}"
    raise RuntimeError(f"{entry} (goal input port '{port}' of {kind})")
