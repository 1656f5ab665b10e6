"""C-space posture and damping RMPs (docs/math.md §5.5).

Both are GDSs with constant metrics, so their curvature terms vanish (``ξ = 0``,
``Ξ = 0``) and the natural form is ``[−∇Φ − Bẋ, G]``.

- :class:`PostureRmp`: ``f_C = γ_p (q₀ − q) − γ_d q̇`` is the **acceleration** policy
  (canonical form ``(f_C, λ_C I)``), natural form ``[λ_C f_C, λ_C I]``; the GDS is
  ``G = λ_C I``, ``Φ = ½ λ_C γ_p ‖q − q₀‖²``, ``B = λ_C γ_d I``. The metric ``λ_C`` is
  the posture's priority: in a tree it adds the force ``λ_C f_C``, so a small ``λ_C``
  keeps the posture in the directions the other leaves leave free and a large one
  (the baselines' C-space scalings ×10, ×100) makes it dominate.
- :class:`DampingRmp`: ``[−γ B ẋ, B]``, the GDS ``G = B``, damping ``γ B``, ``Φ = 0``.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
    checks_then_evaluates,
)
from rmp_drake.core.leaves.generic import (
    check_instance,
    check_state,
    common_batch_size,
    instance_value,
    leaf_parameter,
)
from rmp_drake.core.rmp import Rmp


def _per_row(p: np.ndarray) -> np.ndarray:
    """A per-instance scalar parameter shaped to broadcast against ``(K, n)``."""
    return p[:, None] if p.ndim == 1 else p


class PostureRmp(LeafRmp):
    """C-space posture: ``[λ_C (γ_p (q₀ − q) − γ_d q̇), λ_C I]`` on an ``n``-D space.

    Args (symbols of docs/math.md §5.5, unit):
        q0: ``q₀``, the posture, shape ``(n,)`` (shared) or ``(K, n)`` (per instance);
            rad (or m).
        gain: ``γ_p ≥ 0``, the stiffness of the acceleration policy; 1/s², scalar or
            ``(K,)``.
        damping: ``γ_d ≥ 0``; 1/s, scalar or ``(K,)``; critically damped alone for
            ``γ_d = 2√γ_p``.
        weight: ``λ_C > 0``, the metric ``λ_C I`` (the posture's priority);
            dimensionless, scalar or ``(K,)``. Small values (0.01–0.1) let the posture
            fill only the directions other leaves leave free: its force ``λ_C f_C``
            biases a task of stiffness ``k`` by about ``λ_C γ_p ‖q − q₀‖ / k``.

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or negative.
    """

    def __init__(
        self,
        q0: np.ndarray,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        weight: float | np.ndarray = 1.0,
    ) -> None:
        name = type(self).__name__
        q0 = leaf_parameter(name, "q0", q0, item_ndim=1)
        self._params = dict(
            q0=q0,
            gamma_p=leaf_parameter(name, "gain", gain, minimum=0.0),
            gamma_d=leaf_parameter(name, "damping", damping, minimum=0.0),
            lam=leaf_parameter(name, "weight", weight, minimum=0.0, strict=True),
        )
        self.dim = q0.shape[-1]
        if self.dim < 1:
            raise ValueError(f"{name}: q0 must have at least one coordinate")
        self.batch_size = common_batch_size(name, {"q0": 1}, **self._params)

    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[λ_C (γ_p (q₀ − q) − γ_d q̇), λ_C I]``.

        Args:
            x: Positions ``q``, shape ``(K, n)``.
            xd: Velocities ``q̇``, shape ``(K, n)``.

        Raises:
            ValueError: on non-finite or mis-shaped input.
        """
        x, xd = check_state(type(self).__name__, x, xd, self.dim, self.batch_size)
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, n)`` float inputs (no checks)."""
        lam, gamma_p, gamma_d, M = self._per_batch(x.shape[0])
        f = lam * (gamma_p * (self._params["q0"] - x) - gamma_d * xd)
        return Rmp._trusted(f, M)

    def _per_batch(self, K: int) -> tuple[np.ndarray, ...]:
        """``λ_C``, ``γ_p``, ``γ_d`` shaped against ``(K, n)`` and the metrics ``λ_C I``
        ``(K, n, n)`` (read-only): constant, so formed once per ``K``."""
        cached = self.__dict__.get("_batch_cache")
        if cached is None or cached[0] != K:
            p = self._params
            lam = np.broadcast_to(p["lam"], (K,))
            M = lam[:, None, None] * np.eye(self.dim)
            M.flags.writeable = False
            cached = self._batch_cache = (
                K,
                (lam[:, None], _per_row(p["gamma_p"]), _per_row(p["gamma_d"]), M),
            )
        return cached[1]

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``V = ½ λ_C ‖q̇‖² + ½ λ_C γ_p ‖q − q₀‖²`` (Proposition 1), shape ``(K,)``."""
        x, xd = check_state(type(self).__name__, x, xd, self.dim, self.batch_size)
        p = self._params
        return (
            0.5
            * p["lam"]
            * (np.sum(xd**2, axis=1) + p["gamma_p"] * np.sum((x - p["q0"]) ** 2, axis=1))
        )

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``(λ_C I, λ_C γ_d I, ½ λ_C γ_p ‖q − q₀‖²)``."""
        check_instance(type(self).__name__, k, self.batch_size)
        p = self._params
        q0 = instance_value(p["q0"], k, item_ndim=1)
        gamma_p, gamma_d, lam = (instance_value(p[n], k) for n in ("gamma_p", "gamma_d", "lam"))
        eye = np.eye(self.dim)
        return GdsSpec(
            G=lambda x, xd: lam * eye,
            B=lambda x, xd: lam * gamma_d * eye,
            Phi=lambda x: 0.5 * lam * gamma_p * np.sum((x - q0) ** 2),
        )


class DampingRmp(LeafRmp):
    """Damping: ``[−γ B ẋ, B]`` with a constant metric ``B ⪰ 0`` on an ``n``-D space.

    Resolves alone to ``ẍ = −γ ẋ`` on the range of ``B`` (the authors' ``Damper``).

    Args (symbols of docs/math.md §5.5, unit; the authors' reference name in brackets):
        weight: ``B``, the metric: shape ``(n,)`` (a diagonal, entries ``≥ 0``) or
            ``(n, n)`` (symmetric positive semi-definite), shared by all instances
            [``w``, there ``B = w I``]; dimensionless.
        damping: ``γ ≥ 0``, the damping rate [``eta``]; 1/s, scalar or ``(K,)``.

    Attributes:
        B: The (symmetrized) metric, ``(n, n)``.
        gamma: The damping rate(s), as validated.

    Raises:
        ValueError: naming the parameter if ``weight`` is not symmetric ``⪰ 0`` or
            mis-shaped, or ``damping`` is negative or non-finite.
    """

    def __init__(self, weight: np.ndarray, *, damping: float | np.ndarray = 1.0) -> None:
        name = type(self).__name__
        if np.ndim(weight) not in (1, 2):
            raise ValueError(f"{name}: weight must be (n,) or (n, n); got shape {np.shape(weight)}")
        B = leaf_parameter(name, "weight", weight, item_ndim=1)
        if B.ndim == 1:
            if np.any(B < 0):
                raise ValueError(f"{name}: weight's diagonal must be ≥ 0; got {B}")
            B = np.diag(B)
        if B.shape[0] != B.shape[1] or B.shape[0] < 1:
            raise ValueError(f"{name}: weight must be (n,) or (n, n); got shape {B.shape}")
        scale = max(float(np.max(np.abs(B))), np.finfo(float).tiny)
        if not np.allclose(B, B.T, rtol=0.0, atol=1e-12 * scale):
            raise ValueError(f"{name}: weight must be symmetric")
        if np.min(np.linalg.eigvalsh(B)) < -1e-12 * scale:
            raise ValueError(f"{name}: weight must be positive semi-definite")
        self.B = 0.5 * (B + B.T)
        self.dim = self.B.shape[0]
        self.gamma = leaf_parameter(name, "damping", damping, minimum=0.0)
        self.batch_size = common_batch_size(name, {}, damping=self.gamma)

    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−γ B ẋ, B]``.

        Args:
            x: Positions, shape ``(K, n)`` (unused but checked).
            xd: Velocities, shape ``(K, n)``.

        Raises:
            ValueError: on non-finite or mis-shaped input.
        """
        x, xd = check_state(type(self).__name__, x, xd, self.dim, self.batch_size)
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, n)`` float inputs (no checks)."""
        neg_gamma, M = self._per_batch(x.shape[0])
        # Row-wise B ẋ by an elementwise product and sum: no shape-dependent BLAS kernels.
        return Rmp._trusted(neg_gamma * np.sum(self.B[None] * xd[:, None, :], axis=2), M)

    def _per_batch(self, K: int) -> tuple[np.ndarray, np.ndarray]:
        """``−γ`` shaped against ``(K, n)`` and the metrics ``B`` repeated ``(K, n, n)``
        (read-only): constant, so formed once per ``K``."""
        cached = self.__dict__.get("_batch_cache")
        if cached is None or cached[0] != K:
            M = np.repeat(self.B[None], K, axis=0)
            M.flags.writeable = False
            cached = self._batch_cache = (K, (-_per_row(self.gamma), M))
        return cached[1]

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``V = ½ ẋᵀ B ẋ`` (Proposition 1 with ``Φ = 0``), shape ``(K,)``."""
        x, xd = check_state(type(self).__name__, x, xd, self.dim, self.batch_size)
        return 0.5 * np.einsum("ki,ij,kj->k", xd, self.B, xd)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``G = B``, damping ``γ B``, ``Φ = 0``."""
        check_instance(type(self).__name__, k, self.batch_size)
        gamma, B = instance_value(self.gamma, k), self.B
        return GdsSpec(G=lambda x, xd: B, B=lambda x, xd: gamma * B, Phi=lambda x: 0.0 * x[0])
