"""Shared helpers of the radial attractor leaves (docs/math.md §5.3).

Both attractor kinds (:mod:`rmp_drake.core.leaves.attractor`, the GDS attractor of
eqs. 21, 24–27, and :mod:`rmp_drake.core.leaves.attractor_original`, the eq. 23
attractor of the baselines) work on target spaces ``x = y − y_goal`` with radial
metrics, so they share: the analytic ``tanh(√u)/√u`` and ``log cosh`` evaluations,
the composite Gauss–Legendre rule for their radial potentials, the parameter handling
(a scalar or a ``(K,)`` array per parameter) and the state checks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.rmp import check_finite

# Taylor coefficients of tanh(z)/z = Σ_n c_n z^{2n} (from the Bernoulli numbers,
# c_n = 2^{2n+2}(2^{2n+2} − 1) B_{2n+2} / (2n+2)!), used for u = z² below _SERIES_BELOW.
_TANH_RATIO_SERIES = (
    1.0,
    -1.0 / 3.0,
    2.0 / 15.0,
    -17.0 / 315.0,
    62.0 / 2835.0,
    -1382.0 / 155925.0,
    21844.0 / 6081075.0,
)
# Below u = 0.01 the 7-term series is exact to ~1e-17 (next term ≤ 1.5e-3·u⁷); above it
# tanh(z)/z has no cancellation.
_SERIES_BELOW = 1e-2

# Gauss–Legendre rule for the radial potentials: 20 nodes per panel, panels no wider
# than the smallest length scale (σ, σ_α, 2/η) of the integrand. The integrands are
# analytic with singularities ≥ π/(2η) off the real axis, so each panel's error is far
# below double precision; the total is accurate to rounding (~1e-15 · Φ, tested).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(20)
# Gaussian factors exp(−r²/2σ²) are below e^{-45} ≈ 3e-20 beyond r = √90 σ, and
# e^{-2ηr} terms below e^{-50} beyond r = 25/η: the integrals' tails are cut there.
_GAUSS_CUT = np.sqrt(90.0)
_EXP_CUT = 25.0


def _tanh_ratio(u: np.ndarray) -> np.ndarray:
    """``T(u) = tanh(√u)/√u`` for real ``u ≥ 0``, analytic in ``u`` (even in ``√u``), ``T(0) = 1``.

    ``tanh(η‖x‖)/‖x‖ = η T(η²‖x‖²)``.
    """
    u = np.asarray(u)
    small = u < _SERIES_BELOW
    # Each branch is evaluated only if some entry takes it (the result is the same).
    any_small = bool(small.any())
    if any_small and bool(small.all()):
        return _tanh_ratio_series(u)
    z = np.sqrt(np.where(small, 1.0, u) if any_small else u)
    ratio = np.tanh(z) / z
    return np.where(small, _tanh_ratio_series(u), ratio) if any_small else ratio


def _tanh_ratio_series(u: np.ndarray) -> np.ndarray:
    """The Taylor series of :func:`_tanh_ratio` by Horner's rule (for ``u < 0.01``)."""
    # Starting from the leading coefficient is the same arithmetic as starting from
    # 0·u + c (a zero array), without allocating it.
    coefficients = _TANH_RATIO_SERIES[::-1]
    series = coefficients[0]
    for c in coefficients[1:]:
        series = series * u + c
    return series


_EYES: dict[int, np.ndarray] = {}


def _eye(m: int) -> np.ndarray:
    """``I_m`` as a read-only ``(1, m, m)`` array, cached per ``m``."""
    eye = _EYES.get(m)
    if eye is None:
        eye = _EYES[m] = np.eye(m)[None, :, :]
        eye.flags.writeable = False
    return eye


def _log_cosh(z: np.ndarray) -> np.ndarray:
    """``log cosh z`` for real ``z ≥ 0``, accurate to rounding relative for all ``z``."""
    z = np.asarray(z, dtype=float)
    small = z < 1.0
    t = np.tanh(np.where(small, z, 0.0))
    large = np.where(small, 1.0, z)
    return np.where(
        small, -0.5 * np.log1p(-t * t), large + np.log1p(np.exp(-2.0 * large)) - np.log(2.0)
    )


def _radial_quadrature(
    integrand: Callable[[np.ndarray], np.ndarray], upper: np.ndarray, panels: np.ndarray
) -> np.ndarray:
    """``∫₀^upper integrand(r) dr`` per instance by composite Gauss–Legendre.

    Instance ``k`` uses ``panels[k]`` equal panels on ``[0, upper[k]]`` and the panel
    sums are accumulated in a fixed order, so an instance's result does not depend on
    the other instances (vectorized evaluation equals single evaluation bit for bit).

    Args:
        integrand: Maps radii of shape ``(K, N)`` to values of shape ``(K, N)``.
        upper: Upper limits, shape ``(K,)``, ``≥ 0``.
        panels: Number of panels per instance, shape ``(K,)``, ``≥ 1``.

    Returns:
        The integrals, shape ``(K,)``.
    """
    K = upper.shape[0]
    panels = np.broadcast_to(np.asarray(panels, dtype=int), (K,))
    width = upper / panels  # (K,)
    P = int(np.max(panels))
    left = width[:, None] * np.arange(P)[None, :]  # (K, P)
    nodes = left[:, :, None] + 0.5 * width[:, None, None] * (1.0 + _GL_NODES)  # (K, P, n)
    values = integrand(nodes.reshape(K, -1)).reshape(nodes.shape)
    panel_sums = np.sum(values * _GL_WEIGHTS, axis=2)  # (K, P)
    total = np.zeros(K)
    for j in range(P):  # over panels (not instances): a fixed summation order
        total = total + np.where(j < panels, panel_sums[:, j], 0.0)
    return 0.5 * width * total


class _BatchedParameters:
    """Validates leaf parameters (scalars or ``(K,)`` arrays) and broadcasts them.

    Args:
        owner: The leaf's class name, for the messages.
        values: The parameters by internal symbol (``eta``, ``w_u``, ...).
        names: The public (keyword) name of each symbol that has another one; messages
            use it.
    """

    def __init__(
        self,
        owner: str,
        values: dict[str, float | np.ndarray],
        names: dict[str, str] | None = None,
    ) -> None:
        self.owner = owner
        self.names = dict(names or {})
        self.values: dict[str, np.ndarray] = {}
        batch: int | None = None
        batch_name = ""
        for symbol, value in values.items():
            name = self.names.get(symbol, symbol)
            array = np.asarray(value, dtype=float)
            if array.ndim > 1:
                raise ValueError(
                    f"{owner}: {name} must be a scalar or a (K,) array; got shape {array.shape}"
                )
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{owner}: {name} must be finite; got {array}")
            if array.ndim == 1:
                if batch is not None and array.shape[0] != batch:
                    raise ValueError(
                        f"{owner}: {name} has {array.shape[0]} instances but {batch_name} "
                        f"has {batch}"
                    )
                if array.shape[0] == 0:
                    raise ValueError(f"{owner}: {name} must not be empty")
                batch, batch_name = array.shape[0], name
            self.values[symbol] = array
        self.batch_size = batch

    def require(self, symbol: str, ok: np.ndarray, condition: str) -> None:
        """Raises ``ValueError`` naming the parameter unless ``ok`` holds for every instance."""
        if not np.all(ok):
            name = self.names.get(symbol, symbol)
            raise ValueError(f"{self.owner}: {name} must be {condition}; got {self.values[symbol]}")

    def broadcast(self) -> dict[str, np.ndarray]:
        """The parameters shaped to broadcast against ``(K, m)`` states: ``(K, 1)`` or ``()``.

        Built once and cached (the parameters do not change after construction).
        """
        cached = self.__dict__.get("_broadcast")
        if cached is None:
            cached = {n: v[:, None] if v.ndim else v for n, v in self.values.items()}
            self._broadcast = cached
        return cached

    def instance(self, k: int) -> dict[str, float]:
        """The parameters of instance ``k`` as floats."""
        if self.batch_size is not None and not 0 <= k < self.batch_size:
            raise ValueError(f"{self.owner}: instance {k} out of range [0, {self.batch_size})")
        return {n: float(v if v.ndim == 0 else v[k]) for n, v in self.values.items()}


def _weight(rho: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """``w = (w_u − w_l)β + w_l`` with ``β = exp(−ρ/2σ²)`` (eq. 26's weight)."""
    return (p["w_u"] - p["w_l"]) * np.exp(-rho / (2.0 * p["sigma"] ** 2)) + p["w_l"]


class _RadialLeaf(LeafRmp):
    """Shared state handling of the attractor leaves: ``(K, dim)`` states, parameters."""

    _params: _BatchedParameters

    def _init_common(self, dim: int, metric: str, valid_metrics: tuple[str, ...]) -> None:
        name = type(self).__name__
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ValueError(f"{name}: dim must be a positive integer; got {dim!r}")
        if metric not in valid_metrics:
            raise ValueError(
                f"{name}: unknown metric {metric!r}; valid: {', '.join(valid_metrics)}"
            )
        self.dim = int(dim)
        self.metric_name = metric
        self.batch_size = self._params.batch_size

    def _check_state(
        self, x: np.ndarray, xd: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray]]:
        """Validates ``(K, dim)`` finite states; returns ``(x, xd, parameters)``.

        The parameters are shaped ``(K, 1)`` (per-instance) or ``()`` (shared).
        """
        name = type(self).__name__
        x = check_finite(f"{name}: x", x)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"{name}: x must have shape (K, {self.dim}); got {x.shape}")
        K = x.shape[0]
        if self.batch_size is not None and K != self.batch_size:
            raise ValueError(f"{name}: x has {K} instances, the parameters {self.batch_size}")
        if xd is not None:
            xd = check_finite(f"{name}: xd", xd)
            if xd.shape != x.shape:
                raise ValueError(f"{name}: xd must have shape {x.shape}; got {xd.shape}")
        return x, xd, self._params.broadcast()


def _single_instance(leaf: _RadialLeaf, params: dict[str, np.ndarray]) -> _RadialLeaf:
    """A copy of ``leaf`` restricted to one instance's (scalar) parameters."""
    clone = object.__new__(type(leaf))
    clone.__dict__.update(leaf.__dict__)
    clone._params = _BatchedParameters(leaf._params.owner, params, leaf._params.names)
    clone.batch_size = None
    return clone
