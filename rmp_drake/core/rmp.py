"""RMP values in natural form ``[f, M]`` and canonical form ``(a, M)``, and resolve.

docs/math.md §1. Every RMP value here is *batched*: ``K`` instances of
one ``m``-dimensional task space are stored together, ``f`` with shape ``(K, m)`` and
``M`` with shape ``(K, m, m)``. A single RMP is the case ``K = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Relative eigenvalue cut-off of :func:`resolve`'s pseudo-inverse: eigenvalues of the
#: (symmetrized) metric with ``|λ| <= RESOLVE_RCOND * max|λ|`` are treated as zero.
#: 1e-12 keeps every direction a float64 metric can still resolve to ~4 digits while
#: discarding round-off-sized eigenvalues of a rank-deficient metric.
RESOLVE_RCOND = 1e-12

_EPS = float(np.finfo(float).eps)
_FLOAT = np.dtype(float)


def check_finite(name: str, value: np.ndarray) -> np.ndarray:
    """Returns ``value`` as a float array, raising if any entry is NaN or infinite.

    Args:
        name: What the array is, used in the error message.
        value: The array to check.

    Raises:
        ValueError: naming ``name`` and the first non-finite index.
    """
    array = np.asarray(value, dtype=float)
    # Fast path: the sum of the entries is finite only if every entry is (a NaN or ±inf
    # makes it NaN or ±inf); a non-finite sum (or an overflowing one) is checked exactly.
    if not math.isfinite(array.sum()) and not np.all(np.isfinite(array)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise ValueError(f"{name} has a non-finite entry at index {bad}: {array[bad]}")
    return array


@dataclass(frozen=True)
class Rmp:
    """``K`` RMPs on one ``m``-dimensional task space, in natural form ``[f, M]``.

    Attributes:
        f: Desired forces, shape ``(K, m)``.
        M: Inertia matrices (metrics), shape ``(K, m, m)``, each symmetric ``⪰ 0``.
    """

    f: np.ndarray
    M: np.ndarray

    def __post_init__(self) -> None:
        f, M = self.f, self.M
        if type(f) is not np.ndarray or f.dtype != _FLOAT:  # (float arrays pass as they are)
            f = np.asarray(f, dtype=float)
            object.__setattr__(self, "f", f)
        if type(M) is not np.ndarray or M.dtype != _FLOAT:
            M = np.asarray(M, dtype=float)
            object.__setattr__(self, "M", M)
        if f.ndim == 1 and M.ndim == 2:  # one RMP given unbatched
            f, M = f[None, :], M[None, :, :]
            object.__setattr__(self, "f", f)
            object.__setattr__(self, "M", M)
        if f.ndim != 2 or M.shape != (f.shape[0], f.shape[1], f.shape[1]):
            raise ValueError(
                f"Rmp needs f of shape (K, m) and M of shape (K, m, m); got f {f.shape}, "
                f"M {M.shape}"
            )

    @property
    def batch_size(self) -> int:
        """The number ``K`` of RMP instances."""
        return self.f.shape[0]

    @property
    def dim(self) -> int:
        """The task-space dimension ``m``."""
        return self.f.shape[1]

    @classmethod
    def from_canonical(cls, a: np.ndarray, M: np.ndarray) -> Rmp:
        """Builds the natural form from the canonical form ``(a, M)``: ``f = M a``.

        Args:
            a: Desired accelerations, shape ``(K, m)`` (or ``(m,)`` for one RMP).
            M: Metrics, shape ``(K, m, m)`` (or ``(m, m)``).
        """
        a = np.asarray(a, dtype=float)
        M = np.asarray(M, dtype=float)
        if a.ndim == 1:
            a, M = a[None], M[None]
        return cls(np.einsum("kij,kj->ki", M, a), M)

    def to_canonical(self, rcond: float = RESOLVE_RCOND) -> tuple[np.ndarray, np.ndarray]:
        """Returns the canonical form ``(a, M)`` with ``a = M⁺ f`` per instance.

        Args:
            rcond: Relative eigenvalue cut-off of the pseudo-inverse (see :func:`resolve`).
        """
        a = np.stack([resolve(f, M, rcond) for f, M in zip(self.f, self.M, strict=True)])
        return a, self.M

    def __add__(self, other: Rmp) -> Rmp:
        """Sum of two RMPs on the same space: forces and metrics add (docs/math.md §1.1)."""
        if not isinstance(other, Rmp):
            return NotImplemented
        if self.f.shape != other.f.shape or self.M.shape != other.M.shape:
            raise ValueError(f"cannot add RMPs of shapes {self.f.shape} and {other.f.shape}")
        return Rmp._trusted(self.f + other.f, self.M + other.M)

    @classmethod
    def _trusted(cls, f: np.ndarray, M: np.ndarray) -> Rmp:
        """An Rmp from float arrays already shaped ``(K, m)`` and ``(K, m, m)``, unchecked.

        For the shipped leaves, whose outputs have these shapes by construction: skips
        the conversions and shape checks of the constructor (same object otherwise).
        """
        rmp = object.__new__(cls)
        rmp.__dict__.update(f=f, M=M)  # (what the frozen dataclass's __init__ stores)
        return rmp

    @classmethod
    def concatenate(cls, rmps: list[Rmp]) -> Rmp:
        """Stacks RMPs of one task-space dimension along the batch axis."""
        return cls(np.concatenate([r.f for r in rmps], axis=0), np.concatenate([r.M for r in rmps]))


def resolve(f: np.ndarray, M: np.ndarray, rcond: float = RESOLVE_RCOND) -> np.ndarray:
    """Resolves the natural form ``[f, M]`` to the acceleration ``a = M⁺ f`` (docs/math.md §1.4).

    ``M`` is symmetrized and inverted through its eigen-decomposition. Eigenvalues with
    ``|λ| <= rcond · max|λ|`` (and all of them when ``M = 0``) are treated as zero, so a
    singular or ill-conditioned metric gives the Moore–Penrose (minimum-norm)
    acceleration instead of NaN or inf: directions that no RMP weights get zero
    acceleration. The result is finite for every finite input.

    Fast path: when a Cholesky factorization *proves* that no eigenvalue would be cut
    (see :func:`_resolve_definite`), ``M⁺ = M⁻¹`` and ``a`` is found by a linear solve
    instead (the same acceleration, to rounding, at about half the cost).

    Args:
        f: Force, shape ``(n,)``.
        M: Metric, shape ``(n, n)``.
        rcond: Relative eigenvalue cut-off, default :data:`RESOLVE_RCOND`.

    Returns:
        The acceleration, shape ``(n,)``.

    Raises:
        ValueError: if ``f`` or ``M`` has a non-finite entry or the shapes disagree.
    """
    f = check_finite("resolve: f", f)
    M = check_finite("resolve: M", M)
    if f.ndim != 1 or M.shape != (f.size, f.size):
        raise ValueError(f"resolve needs f (n,) and M (n, n); got {f.shape} and {M.shape}")
    return _resolve_valid(f, M, rcond)


def _resolve_valid(
    f: np.ndarray, M: np.ndarray, rcond: float = RESOLVE_RCOND, may_be_definite: bool = True
) -> np.ndarray:
    """:func:`resolve` for inputs already known finite, float and of matching shapes.

    ``may_be_definite=False`` (the caller knows ``M`` singular, e.g. its rank is bounded
    below ``n``) skips the Cholesky attempt, which could only fail: the same result.
    """
    S = 0.5 * (M + M.T)
    if may_be_definite:
        a = _resolve_definite(f, S, rcond)
        if a is not None:
            return a
    if f.size == 0:
        return np.zeros_like(f)
    eigenvalues, eigenvectors = np.linalg.eigh(S)
    # Ascending eigenvalues: the largest magnitude is at one end.
    largest = max(-float(eigenvalues[0]), float(eigenvalues[-1]))
    if largest == 0.0:
        return np.zeros_like(f)
    keep = np.abs(eigenvalues) > rcond * largest
    # M⁺f = Σ_kept v_i (v_iᵀ f)/λ_i, the cut directions weighted 0.
    inverse = np.divide(1.0, eigenvalues, out=np.zeros_like(eigenvalues), where=keep)
    return eigenvectors @ (inverse * (eigenvectors.T @ f))


def _resolve_definite(f: np.ndarray, S: np.ndarray, rcond: float) -> np.ndarray | None:
    """``S⁻¹ f`` if a Cholesky factorization proves that :func:`resolve` cuts nothing.

    With ``N = ‖S‖_F ≥ ‖S‖₂ = max|λ|`` (one dot product), factor ``S − τI`` with
    ``τ = max(rcond, 0)·N + δ``. If that succeeds, ``S − τI + E ≻ 0`` for the
    factorization's backward error ``E``, ``‖E‖₂ ≤ γ_{n+1}/(1 − γ_{n+1})·tr S``
    (Higham, *Accuracy and Stability of Numerical Algorithms*, Thm. 10.5, with
    ``‖r_i‖² ≤ a_ii/(1 − γ)``), plus ``u(N + τ)`` for rounding ``S − τI``. ``δ`` covers
    both, ``(n + 1)·eps·√n·N + eps·N`` (``|tr S| ≤ √n‖S‖_F``), and twice an eigen-solver
    error bound ``10·n·eps·N``; so ``λ_min(S) > rcond·λ_max + 10·n·eps·N·(1 + rcond)``:
    every eigenvalue the eigen-decomposition of ``S`` would compute exceeds the cut-off,
    no direction is cut, ``S⁺ = S⁻¹``, and the solve gives the same acceleration as the
    eigen-decomposition (to rounding). Otherwise (singular, indefinite or
    ill-conditioned ``S``: ``λ_min ≲ rcond·‖S‖_F``, at most ``√n·rcond·λ_max``) returns
    ``None`` and the eigen-decomposition decides.

    Args:
        f: Force, ``(n,)``, finite.
        S: Symmetric metric, ``(n, n)``, finite.
        rcond: The cut-off of :func:`resolve`.
    """
    n = f.size
    if n == 0:
        return None
    entries = S.ravel()
    N = math.sqrt(float(entries @ entries))
    tau = N * (max(rcond, 0.0) + _EPS * (20.0 * n + (n + 1) * math.sqrt(n) + 1.0))
    if not (tau > 0.0 and math.isfinite(tau)):  # S = 0 (nothing to prove), or overflow
        return None
    shifted = S.copy()
    shifted.flat[:: n + 1] -= tau
    try:
        np.linalg.cholesky(shifted)
    except np.linalg.LinAlgError:
        return None
    return np.linalg.solve(S, f)
