"""Attractor RMPs on target spaces ``x = y − y_goal`` (goal at the origin), docs/math.md §5.3.

Two leaf kinds, both vectorized over ``K`` instances of an ``m``-dimensional space:

- :class:`AttractorRmp`: the GDS attractor of Appendix D.4. Target form (eq. 21)

      ẍ_d = −γ_p ∇Φ̃(x) − γ_d ẋ − M(x)⁻¹ ξ_M(x, ẋ),

  with the softmax potential Φ̃ of eq. (24), ``∇Φ̃ = tanh(η‖x‖) x̂`` (eq. 25), and the
  metric ``M_stretch`` (eq. 26) or ``M_uni`` (eq. 27). It is the GDS ``(M, M, B, Φ)``
  with ``B = γ_d M`` and ``∇Φ = γ_p M ∇Φ̃`` (Lemma 6), so its natural form is

      f = −γ_p M ∇Φ̃ − γ_d M ẋ − ξ_M,      metric M      (velocity-free: Ξ = 0).

- :class:`OriginalAttractorRmp`: the original RMP attractor (eq. 23),
  ``ẍ_d = −γ_p θ_η(x) − γ_d ẋ`` with the soft normalization θ of eq. (22) and *no*
  curvature term, with the operational-space baselines' metrics (docs/math.md §6): constant
  ``w_u I`` (PF-basic, then it *is* a GDS) or ``w(x) I`` (PF-nonlinear, curvature
  ignored: not a GDS).

Both metrics are radial, written as ``M = a(ρ) I + b(ρ) x xᵀ`` with ``ρ = ‖x‖²``; every
coefficient is an analytic function of ρ, so nothing divides by ``‖x‖`` and the leaves
are finite (and smooth) at ``x = 0``. The curvature force of such a metric is, with
``p = xᵀẋ`` and ``′ = d/dρ`` (derived from the definition in docs/math.md §2),

    ξ_M = G̊ₓẋ − ½∇ₓ(ẋᵀMẋ) = 2a′ p ẋ + (b′ p² + (b − a′)‖ẋ‖²) x
        = 2a′ p ẋ + (c′ (x̂ᵀẋ)² + b ‖ẋ_⊥‖² − a′‖ẋ‖²) x,      c := bρ,

the second form being the one evaluated (``b + b′ρ = c′`` would cancel where tanh
saturates; ``ẋ_⊥ = ẋ − (x̂ᵀẋ)x̂``).

For ``M_uni`` (``a = w``, ``b = 0``) this is ``(ẋẋᵀ − ½‖ẋ‖²I)∇w`` and
``−M⁻¹ξ_M = ½‖ẋ‖²(I − 2ẋ̂ẋ̂ᵀ)∇log w`` with ``∇log w = −((w_u − w_l)β/(σ²w)) x``: the
Householder form of docs/math.md §5.3 is right (tests check it against the generic helper).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rmp_drake.core.leaves.base import GdsSpec, LeafRmp
from rmp_drake.core.rmp import Rmp, check_finite

#: Metric names of :class:`AttractorRmp`: eq. (26) and eq. (27).
METRICS = ("stretch", "uniform")
#: Metric names of :class:`OriginalAttractorRmp`: PF-basic ``w_u I`` and PF-nonlinear ``w(x) I``.
ORIGINAL_METRICS = ("constant", "uniform")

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
    """``T(u) = tanh(√u)/√u``, analytic in ``u`` (even in ``√u``), ``T(0) = 1``.

    Complex-safe (branches on ``Re u``), so it serves the complex-step metric functions
    of :meth:`AttractorRmp.gds`. ``tanh(η‖x‖)/‖x‖ = η T(η²‖x‖²)``.
    """
    u = np.asarray(u)
    small = np.real(u) < _SERIES_BELOW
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


#: :class:`AttractorRmp` evaluates up to this many instances per instance in float
#: arithmetic (faster than numpy's per-call cost below 10–14 instances, measured), more in numpy.
SCALAR_MAX_INSTANCES = 12


def _dots(x: list[float], xd: list[float]) -> tuple[float, float, float]:
    """``(‖x‖², xᵀẋ, ‖ẋ‖²)`` summed in index order (as the vectorized path sums columns)."""
    rho, pv, v2 = x[0] * x[0], x[0] * xd[0], xd[0] * xd[0]
    for xi, xdi in zip(x[1:], xd[1:], strict=True):
        rho, pv, v2 = rho + xi * xi, pv + xi * xdi, v2 + xdi * xdi
    return rho, pv, v2


def _split_velocity(x: list[float], xd: list[float], rho: float, pv: float) -> tuple[float, float]:
    """``((x̂ᵀẋ)², ‖ẋ_⊥‖²)`` with ``ẋ_⊥ = ẋ − (p/ρ)x`` formed explicitly (0 and ``‖ẋ‖²`` at 0)."""
    safe_rho = rho if rho > 0.0 else 1.0
    radial2 = pv * pv / safe_rho if rho > 0.0 else 0.0
    s = pv / safe_rho
    d = xd[0] - s * x[0]
    perp2 = d * d
    for xi, xdi in zip(x[1:], xd[1:], strict=True):
        d = xdi - s * xi
        perp2 = perp2 + d * d
    return radial2, perp2


def _radial_forces(c, stretch, rho, pv, v2, radial2, perp2, T, beta, alpha, e):
    """``(a, b, c_x, c_v)``: ``M = aI + b xxᵀ`` and ``f = c_x x + c_v ẋ`` (AttractorRmp).

    The same arithmetic on floats (one instance) or ``(K, 1)`` arrays. From the radial
    coefficients of :meth:`AttractorRmp._coefficients` (``S = ηT``, ``w``, ``w′``, and for
    the stretch metric ``a = w(α + ε)``, ``b = w(1 − α)S²``, ``c = w(1 − α)t²``, ``a′``,
    ``c′``) and ``f = −γ_p(a + c)Sx − γ_d(aẋ + bpx) − ξ_M`` with
    ``ξ_M = 2a′pẋ + (c′(x̂ᵀẋ)² + b‖ẋ_⊥‖² − a′‖ẋ‖²)x`` (module docstring):
    ``c_x = −γ_p(a + c)S − γ_d bp − (c′(x̂ᵀẋ)² + b‖ẋ_⊥‖² − a′‖ẋ‖²)`` and
    ``c_v = −γ_d a − 2a′p``.

    Args:
        c: Parameters and constants (floats or arrays), see ``AttractorRmp._constants``.
        stretch: Eq. (26) (else eq. (27), ``b = c = 0``).
        rho, pv, v2: ``‖x‖²``, ``p = xᵀẋ``, ``‖ẋ‖²``.
        radial2, perp2: ``(x̂ᵀẋ)²`` and ``‖ẋ_⊥‖²`` (stretch only).
        T: ``tanh(η‖x‖)/(η‖x‖)``.
        beta, alpha, e: ``exp(−ρ/2σ²)``, ``exp(−ρ/2σ_α²)``, ``exp(−2η‖x‖)``.
    """
    S = c["eta"] * T  # ∇Φ̃ = S x (eq. 25)
    w = c["w_diff"] * beta + c["w_l"]
    dw = c["neg_w_diff"] * beta / c["two_sigma2"]
    if not stretch:  # eq. (27): a = w, a′ = w′, b = c = c′ = 0
        cx = dw * v2 - c["gain"] * (w * S)
        cv = -(c["damping"] * w) - (2.0 * dw) * pv
        return w, 0.0, cx, cv
    dalpha = -alpha / c["two_sigma_alpha2"]
    t = (1.0 - e) / (1.0 + e)  # tanh(η‖x‖), eq. (25)'s robust form
    sech2 = 4.0 * e / ((1.0 + e) * (1.0 + e))
    alpha_eps = alpha + c["epsilon"]
    one_alpha = 1.0 - alpha
    a = w * alpha_eps
    da = dw * alpha_eps + w * dalpha
    w_one_alpha = w * one_alpha
    b = w_one_alpha * S * S
    c_ = w_one_alpha * t * t
    # d(t²)/dρ = 2 t sech² · dz/dρ with z = η√ρ, dz/dρ = η²/(2z): = η² T sech².
    dc = (dw * one_alpha - w * dalpha) * t * t + w_one_alpha * c["eta2"] * T * sech2
    cx = (
        -c["gain"] * ((a + c_) * S) - c["damping"] * (b * pv) - (dc * radial2 + b * perp2 - da * v2)
    )
    cv = -(c["damping"] * a) - (2.0 * da) * pv
    return a, b, cx, cv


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
    """Validates leaf parameters (scalars or ``(K,)`` arrays) and broadcasts them."""

    def __init__(self, owner: str, values: dict[str, float | np.ndarray]) -> None:
        self.owner = owner
        self.values: dict[str, np.ndarray] = {}
        batch: int | None = None
        batch_name = ""
        for name, value in values.items():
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
            self.values[name] = array
        self.batch_size = batch

    def require(self, name: str, ok: np.ndarray, condition: str) -> None:
        """Raises ``ValueError`` naming ``name`` unless ``ok`` holds for every instance."""
        if not np.all(ok):
            raise ValueError(f"{self.owner}: {name} must be {condition}; got {self.values[name]}")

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
    """``w = (w_u − w_l)β + w_l`` with ``β = exp(−ρ/2σ²)`` (eq. 26's weight); complex-safe."""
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


class AttractorRmp(_RadialLeaf):
    """The GDS attractor of docs/math.md §5.3 (eqs. 21, 24–27) on ``K`` spaces ``x = y − y_goal``.

    Natural form ``f = −γ_p M∇Φ̃ − γ_d Mẋ − ξ_M``, metric ``M`` (eq. 21 times ``M``),
    with ``∇Φ̃ = tanh(η‖x‖) x̂`` (eq. 25), ``w = βw_u + (1 − β)w_l``,
    ``β = exp(−‖x‖²/2σ²)``, ``α = exp(−‖x‖²/2σ_α²)`` and

        M_stretch = w((1 − α)∇Φ̃∇Φ̃ᵀ + (α + ε)I)       (26)
        M_uni     = w I                              (27)

    The metric uses the unscaled ``∇Φ̃`` (``‖∇Φ̃‖ < 1``), so its shape does not depend
    on the gain. Every parameter is a scalar or a ``(K,)`` array (one value per
    instance); with arrays, calls need exactly ``K`` instances.

    Args:
        dim: Task-space dimension ``m``.
        gain: Potential gain ``γ_p ≥ 0`` (acceleration units, m/s² for positions).
        damping: Damping gain ``γ_d ≥ 0`` (1/s); ``B̃ = γ_d I``. The linearization at
            the goal is ``ẍ = −γ_p η x − γ_d ẋ``: ``γ_d = 2√(γ_p η)`` is critical.
        eta: Softmax sharpness ``η > 0`` (1/length): ``‖∇Φ̃‖ = tanh(η‖x‖)`` saturates
            beyond ``‖x‖ ≈ 2/η``.
        w_u: Weight at the goal, ``w_u > 0``.
        w_l: Weight far from the goal, ``0 ≤ w_l ≤ w_u``.
        sigma: Length scale ``σ > 0`` of β (where ``w`` rises from ``w_l`` to ``w_u``).
        sigma_alpha: Length scale ``σ_α > 0`` of α (where ``M_stretch`` becomes
            isotropic); unused by ``metric="uniform"``.
        epsilon: Isotropic floor ``ε > 0`` of ``M_stretch`` (its eigenvalue ratio far
            away is ``(1 + ε)/ε``); unused by ``metric="uniform"`` (must be ``≥ 0``).
        metric: ``"stretch"`` (eq. 26) or ``"uniform"`` (eq. 27).

    Example::

        leaf = AttractorRmp(3, gain=2.0, damping=3.0, metric="uniform")
        rmp = leaf(x, xd)                 # x, xd: (K, 3) offsets y − y_goal
        root.add_child("goal", TargetOffsetMap(y_goal), leaf)
    """

    def __init__(
        self,
        dim: int = 3,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        eta: float | np.ndarray = 1.0,
        w_u: float | np.ndarray = 10.0,
        w_l: float | np.ndarray = 1.0,
        sigma: float | np.ndarray = 1.0,
        sigma_alpha: float | np.ndarray = 1.0,
        epsilon: float | np.ndarray = 0.1,
        metric: str = "stretch",
    ) -> None:
        name = type(self).__name__
        self._params = _BatchedParameters(
            name,
            dict(
                gain=gain,
                damping=damping,
                eta=eta,
                w_u=w_u,
                w_l=w_l,
                sigma=sigma,
                sigma_alpha=sigma_alpha,
                epsilon=epsilon,
            ),
        )
        v = self._params.values
        self._params.require("gain", v["gain"] >= 0, "≥ 0")
        self._params.require("damping", v["damping"] >= 0, "≥ 0")
        self._params.require("eta", v["eta"] > 0, "> 0")
        self._params.require("w_u", v["w_u"] > 0, "> 0")
        self._params.require("w_l", v["w_l"] >= 0, "≥ 0")
        self._params.require("w_l", v["w_l"] <= v["w_u"], "≤ w_u")
        self._params.require("sigma", v["sigma"] > 0, "> 0")
        self._params.require("sigma_alpha", v["sigma_alpha"] > 0, "> 0")
        self._params.require("epsilon", v["epsilon"] >= 0, "≥ 0")
        self._init_common(dim, metric, METRICS)
        if metric == "stretch":
            self._params.require("epsilon", v["epsilon"] > 0, "> 0 for metric='stretch'")

    # -- radial coefficients -------------------------------------------------------------

    def _coefficients(self, rho: np.ndarray, p: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        """Radial coefficients of ``M = aI + b xxᵀ``, with ``c = bρ``, ``∇Φ̃ = S x``.

        Returns ``(a, b, c, a′, c′, S)`` (``′ = d/dρ``, ``ρ = ‖x‖²``), real arrays of the
        shape of ``rho``. ``c = w(1 − α) tanh²(η‖x‖)`` is the stretch part of the radial
        eigenvalue ``a + c``; its derivative is formed directly (not as ``b + b′ρ``, which
        cancels catastrophically once ``tanh`` saturates).
        """
        eta = p["eta"]
        k = self._constants(p)  # parameter expressions, computed once (same values)
        T = _tanh_ratio(k["eta2"] * rho)
        S = eta * T  # tanh(η‖x‖)/‖x‖: ∇Φ̃ = S x (eq. 25)
        beta = np.exp(-rho / k["two_sigma2"])
        w = k["w_diff"] * beta + p["w_l"]
        dw = k["neg_w_diff"] * beta / k["two_sigma2"]
        if self.metric_name == "uniform":  # eq. (27)
            zero = np.zeros_like(rho)
            return w, zero, zero, dw, zero, S
        # eq. (26): a = w(α + ε), b = w(1 − α) S² (∇Φ̃∇Φ̃ᵀ = S² xxᵀ), c = bρ = w(1 − α) t².
        alpha = np.exp(-rho / k["two_sigma_alpha2"])
        dalpha = -alpha / k["two_sigma_alpha2"]
        e = np.exp(k["neg_two_eta"] * np.sqrt(rho))
        t = (1.0 - e) / (1.0 + e)  # tanh(η‖x‖), eq. (25)'s robust form
        sech2 = 4.0 * e / (1.0 + e) ** 2
        alpha_eps = alpha + p["epsilon"]
        one_alpha = 1.0 - alpha
        a = w * alpha_eps
        da = dw * alpha_eps + w * dalpha
        w_one_alpha = w * one_alpha
        b = w_one_alpha * S * S
        c = w_one_alpha * t * t
        # d(t²)/dρ = 2 t sech² · dz/dρ with z = η√ρ, dz/dρ = η²/(2z): = η² T sech².
        dc = (dw * one_alpha - w * dalpha) * t * t + w_one_alpha * k["eta2"] * T * sech2
        return a, b, c, da, dc, S

    def _constants(self, p: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Parameter expressions of :meth:`_coefficients`, cached for the cached ``p``."""
        cached = self.__dict__.get("_constants_cache")
        if cached is None or cached[0] is not p:
            constants = {
                "eta2": p["eta"] ** 2,
                "two_sigma2": 2.0 * p["sigma"] ** 2,
                "two_sigma_alpha2": 2.0 * p["sigma_alpha"] ** 2,
                "w_diff": p["w_u"] - p["w_l"],
                "neg_w_diff": -(p["w_u"] - p["w_l"]),
                "neg_two_eta": -2.0 * p["eta"],
            }
            cached = self._constants_cache = (p, constants)
        return cached[1]

    @staticmethod
    def _xi(
        x: np.ndarray,
        xd: np.ndarray,
        rho: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        da: np.ndarray,
        dc: np.ndarray,
        pv: np.ndarray | None = None,
    ) -> np.ndarray:
        """``ξ_M = 2a′pẋ + (c′p²/ρ + b‖ẋ_⊥‖² − a′‖ẋ‖²) x`` (module doc, with ``c = bρ``).

        Equal to ``2a′pẋ + (b′p² + (b − a′)‖ẋ‖²)x``; ``ẋ_⊥ = ẋ − (p/ρ)x`` is formed
        explicitly so nothing cancels when ``ẋ`` is radial. Zero at ``x = 0``.
        """
        if pv is None:
            pv = (x * xd).sum(axis=1, keepdims=True)  # p = xᵀẋ
        v2 = (xd * xd).sum(axis=1, keepdims=True)  # ‖ẋ‖²
        nonzero = rho > 0.0
        safe_rho = np.where(nonzero, rho, 1.0)
        xd_perp = xd - (pv / safe_rho) * x
        perp2 = (xd_perp * xd_perp).sum(axis=1, keepdims=True)
        radial2 = np.where(nonzero, pv * pv / safe_rho, 0.0)  # (x̂ᵀẋ)²
        return 2.0 * da * pv * xd + (dc * radial2 + b * perp2 - da * v2) * x

    # -- public evaluation ---------------------------------------------------------------

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−γ_p M∇Φ̃ − γ_d Mẋ − ξ_M, M]`` (eq. 21 times M).

        Evaluated as ``M = aI + b xxᵀ`` and ``f = c_x x + c_v ẋ`` with per-instance
        scalars from :func:`_radial_forces`. Up to :data:`SCALAR_MAX_INSTANCES` instances
        the scalars are computed in float arithmetic per instance (numpy's per-call cost
        dominates for a few instances), beyond in numpy over all instances; the
        arithmetic is the same expression on floats or arrays, and the transcendental
        functions are numpy's in both, so the two give the same bits.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.

        Raises:
            ValueError: on non-finite input or wrong shapes.
        """
        x, xd, p = self._check_state(x, xd)
        if x.shape[0] <= SCALAR_MAX_INSTANCES:
            a, b, cx, cv = self._scalars_per_instance(x, xd)
        else:
            a, b, cx, cv = self._scalars_vectorized(x, xd, p)
        eye = _eye(x.shape[1])
        if self.metric_name == "uniform":  # eq. (27): b = 0
            M = a[:, :, None] * eye
        else:  # eq. (26)
            M = a[:, :, None] * eye + b[:, :, None] * (x[:, :, None] * x[:, None, :])
        return Rmp._trusted(cx * x + cv * xd, M)  # (K, dim) and (K, dim, dim) float arrays

    def _scalar_constants(self) -> list[dict[str, float]]:
        """Per instance, the parameters and :meth:`_constants` as floats (cached).

        One entry when the parameters are shared. Taken from the arrays themselves, so
        both evaluation paths use the same values.
        """
        p = self._params.broadcast()
        cached = self.__dict__.get("_scalar_cache")
        if cached is None or cached[0] is not p:
            values = {**p, **self._constants(p)}
            K = self.batch_size or 1
            rows = [
                {n: float(v if v.ndim == 0 else v[k, 0]) for n, v in values.items()}
                for k in range(K)
            ]
            cached = self._scalar_cache = (p, rows)
        return cached[1]

    def _scalars_per_instance(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(a, b, c_x, c_v)`` of shape ``(K, 1)`` (see :meth:`__call__`), per instance."""
        constants = self._scalar_constants()
        shared = self.batch_size is None
        stretch = self.metric_name == "stretch"
        xs, xds = x.tolist(), xd.tolist()
        states, exp_args, tanh_args = [], [], []
        for k, (xk, xdk) in enumerate(zip(xs, xds, strict=True)):
            c = constants[0] if shared else constants[k]
            rho, pv, v2 = _dots(xk, xdk)
            u = c["eta2"] * rho
            if not u < _SERIES_BELOW:
                tanh_args.append(math.sqrt(u))
            exp_args.append(-rho / c["two_sigma2"])  # β
            if stretch:
                exp_args.append(-rho / c["two_sigma_alpha2"])  # α
                exp_args.append(c["neg_two_eta"] * math.sqrt(rho))  # e = exp(−2η‖x‖)
            states.append((c, rho, pv, v2, u))
        # numpy's exp and tanh (the same as the vectorized path's), once for all instances.
        exps = iter(np.exp(np.array(exp_args)).tolist())
        tanhs = iter(np.tanh(np.array(tanh_args)).tolist()) if tanh_args else iter(())
        rows = []
        for (c, rho, pv, v2, u), xk, xdk in zip(states, xs, xds, strict=True):
            if u < _SERIES_BELOW:
                T = _tanh_ratio_series(u)
            else:
                z = math.sqrt(u)
                T = next(tanhs) / z
            beta = next(exps)
            if stretch:
                alpha, e = next(exps), next(exps)
                radial2, perp2 = _split_velocity(xk, xdk, rho, pv)
            else:
                alpha = e = radial2 = perp2 = 0.0
            rows.append(_radial_forces(c, stretch, rho, pv, v2, radial2, perp2, T, beta, alpha, e))
        coefficients = np.array(rows)
        return tuple(coefficients[:, i : i + 1] for i in range(4))

    def _scalars_vectorized(self, x, xd, p) -> tuple[np.ndarray, ...]:
        """:meth:`_scalars_per_instance` in numpy over all instances (the same bits)."""
        c = {**p, **self._constants(p)}
        stretch = self.metric_name == "stretch"
        m = x.shape[1]
        rho, pv, v2 = x[:, 0:1] * x[:, 0:1], x[:, 0:1] * xd[:, 0:1], xd[:, 0:1] * xd[:, 0:1]
        for i in range(1, m):  # the sums in the per-instance order
            xi, xdi = x[:, i : i + 1], xd[:, i : i + 1]
            rho, pv, v2 = rho + xi * xi, pv + xi * xdi, v2 + xdi * xdi
        T = _tanh_ratio(c["eta2"] * rho)
        beta = np.exp(-rho / c["two_sigma2"])
        if stretch:
            alpha = np.exp(-rho / c["two_sigma_alpha2"])
            e = np.exp(c["neg_two_eta"] * np.sqrt(rho))
            nonzero = rho > 0.0
            safe_rho = np.where(nonzero, rho, 1.0)
            radial2 = np.where(nonzero, pv * pv / safe_rho, 0.0)  # (x̂ᵀẋ)²
            d = xd - (pv / safe_rho) * x  # ẋ_⊥
            perp2 = d[:, 0:1] * d[:, 0:1]
            for i in range(1, m):
                perp2 = perp2 + d[:, i : i + 1] * d[:, i : i + 1]
        else:
            alpha = e = radial2 = perp2 = 0.0
        a, b, cx, cv = _radial_forces(c, stretch, rho, pv, v2, radial2, perp2, T, beta, alpha, e)
        return a, np.broadcast_to(b, a.shape), cx, cv

    @staticmethod
    def _assemble(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a I + b x xᵀ`` of shape ``(K, m, m)``."""
        return a[:, :, None] * _eye(x.shape[1]) + b[:, :, None] * (x[:, :, None] * x[:, None, :])

    def metric(self, x: np.ndarray) -> np.ndarray:
        """The metrics ``M(x)`` (eq. 26 or 27), shape ``(K, dim, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        a, b, *_ = self._coefficients(np.sum(x * x, axis=1, keepdims=True), p)
        return self._assemble(x, a, b)

    def curvature_force(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The curvature terms ``ξ_M(x, ẋ)`` (docs/math.md §2), shape ``(K, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.
        """
        x, xd, p = self._check_state(x, xd)
        rho = np.sum(x * x, axis=1, keepdims=True)
        return self._xi(x, xd, rho, *self._coefficients(rho, p)[:5])

    def potential_gradient(self, x: np.ndarray) -> np.ndarray:
        """``∇Φ = γ_p M∇Φ̃`` (the GDS potential's gradient), shape ``(K, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        rho = np.sum(x * x, axis=1, keepdims=True)
        a, _, c, _, _, S = self._coefficients(rho, p)
        return p["gain"] * (a + c) * S * x

    def potential(self, x: np.ndarray) -> np.ndarray:
        """The GDS potential ``Φ(x)`` with ``Φ(0) = 0``, shape ``(K,)``.

        ``Φ`` is radial with ``dΦ/dr = γ_p w c s``, ``s = tanh(ηr)``, ``r = ‖x‖``,
        ``c = 1`` (uniform) or ``c = (1 − α)s² + α + ε`` (stretch): ``∇Φ = γ_p M∇Φ̃``. The parts
        ``w_l ∫ s`` and ``w_l ∫ (s³ + εs)`` are closed-form (``∫ s = log cosh(ηr)/η``,
        ``∫ s³ = ∫ s − tanh²(ηr)/2η``); the Gaussian-weighted rest is integrated by
        composite Gauss–Legendre to rounding accuracy. Real-valued only.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        r = np.sqrt(np.sum(x * x, axis=1))  # (K,)
        p1 = {n: np.broadcast_to(v, r.shape + (1,))[:, 0] for n, v in p.items()}  # (K,)
        eta, w_l = p1["eta"], p1["w_l"]
        stretch = self.metric_name == "stretch"
        log_cosh = _log_cosh(eta * r) / eta
        if stretch:
            t = np.tanh(eta * r)
            closed = w_l * ((1.0 + p1["epsilon"]) * log_cosh - t * t / (2.0 * eta))
            scale = np.maximum(p1["sigma"], p1["sigma_alpha"])
            panel = np.minimum(np.minimum(p1["sigma"], p1["sigma_alpha"]), 2.0 / eta)
        else:
            closed = w_l * log_cosh
            scale, panel = p1["sigma"], np.minimum(p1["sigma"], 2.0 / eta)
        cut = _GAUSS_CUT * scale
        panels = np.ceil(cut / panel).astype(int)

        def rest(rr: np.ndarray) -> np.ndarray:
            s = np.tanh(p["eta"] * rr)
            beta = np.exp(-(rr**2) / (2.0 * p["sigma"] ** 2))
            d = p["w_u"] - p["w_l"]
            if not stretch:
                return d * beta * s
            alpha = np.exp(-(rr**2) / (2.0 * p["sigma_alpha"] ** 2))
            sech2 = 1.0 - s * s
            return d * beta * s * (s * s + p["epsilon"] + alpha * sech2) + (
                p["w_l"] * alpha * sech2 * s
            )

        quad = _radial_quadrature(rest, np.minimum(r, cut), panels)
        return p1["gain"] * (closed + quad)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``(M, M, γ_d M, Φ)`` (docs/math.md §5.3, Lemma 6).

        ``G`` is eq. (26)/(27) written literally with ``∇Φ̃ = tanh(η‖x‖) x̂`` (computed
        as ``η T(η²‖x‖²) x``, complex-safe and finite at 0); ``B = γ_d G``;
        ``grad_Phi = γ_p G ∇Φ̃``; ``Phi`` is :meth:`potential` (real-only).

        Args:
            k: Instance index (any ``k`` when the parameters are scalars).
        """
        p = self._params.instance(k)
        m, stretch = self.dim, self.metric_name == "stretch"

        def grad_tilde(x):
            return p["eta"] * _tanh_ratio(p["eta"] ** 2 * np.sum(x * x)) * x  # eq. (25)

        def G(x, xd):
            rho = np.sum(x * x)
            w = _weight(rho, p)
            if not stretch:
                return w * np.eye(m)  # eq. (27)
            alpha = np.exp(-rho / (2.0 * p["sigma_alpha"] ** 2))
            g = grad_tilde(x)
            return w * ((1.0 - alpha) * np.outer(g, g) + (alpha + p["epsilon"]) * np.eye(m))

        def B(x, xd):
            return p["damping"] * G(x, xd)

        def grad_Phi(x):
            return p["gain"] * G(x, None) @ grad_tilde(x)

        params = {n: np.asarray(v) for n, v in p.items()}
        single = _single_instance(self, params)

        def Phi(x):
            return float(single.potential(np.asarray(x, dtype=float)[None, :])[0])

        return GdsSpec(G=G, B=B, Phi=Phi, grad_Phi=grad_Phi)


def _single_instance(leaf: _RadialLeaf, params: dict[str, np.ndarray]) -> _RadialLeaf:
    """A copy of ``leaf`` restricted to one instance's (scalar) parameters."""
    clone = object.__new__(type(leaf))
    clone.__dict__.update(leaf.__dict__)
    clone._params = _BatchedParameters(leaf._params.owner, params)
    clone.batch_size = None
    return clone


class OriginalAttractorRmp(_RadialLeaf):
    """The original RMP attractor (eq. 23), without curvature term, for the baselines.

    Target form ``ẍ_d = −γ_p θ_η(x) − γ_d ẋ`` with the soft normalization (eq. 22)
    ``θ_η(v) = v/h_η(‖v‖)``, ``h_η(ζ) = ζ + (1/η) log(1 + e^{−2ηζ})`` (called α in
    the paper); natural form ``[M ẍ_d, M]`` with

    - ``metric="constant"``: ``M = w_u I`` (PF-basic, docs/math.md §6). Constant, so no
      curvature exists: this *is* the GDS ``(M, M, γ_d M, Φ)``, ``∇Φ = γ_p w_u θ_η``.
    - ``metric="uniform"``: ``M = w(x) I`` (PF-nonlinear), curvature ignored. This is
      *not* a GDS (stability is not guaranteed; Appendix D.4 "Revisiting the
      attractor"): :meth:`gds` raises, :meth:`corrected_gds` gives the GDS it would be
      with the curvature term ``−M⁻¹ξ_M`` added back.

    Args:
        dim: Task-space dimension ``m``.
        gain: ``γ_p ≥ 0`` (acceleration units).
        damping: ``γ_d ≥ 0`` (1/s). Linearization at the goal:
            ``ẍ = −(γ_p η/log 2) x − γ_d ẋ``.
        eta: Soft-normalization sharpness ``η > 0`` (α of eq. 22), 1/length.
        metric: ``"constant"`` or ``"uniform"``.
        w_u: Weight at the goal (and the constant metric's weight), ``> 0``.
        w_l: Weight far from the goal (uniform metric), ``0 ≤ w_l ≤ w_u``.
        sigma: Length scale ``σ > 0`` of ``β`` (uniform metric).
    """

    def __init__(
        self,
        dim: int = 3,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        eta: float | np.ndarray = 1.0,
        metric: str = "constant",
        w_u: float | np.ndarray = 10.0,
        w_l: float | np.ndarray = 1.0,
        sigma: float | np.ndarray = 1.0,
    ) -> None:
        name = type(self).__name__
        self._params = _BatchedParameters(
            name, dict(gain=gain, damping=damping, eta=eta, w_u=w_u, w_l=w_l, sigma=sigma)
        )
        v = self._params.values
        self._params.require("gain", v["gain"] >= 0, "≥ 0")
        self._params.require("damping", v["damping"] >= 0, "≥ 0")
        self._params.require("eta", v["eta"] > 0, "> 0")
        self._params.require("w_u", v["w_u"] > 0, "> 0")
        self._params.require("w_l", v["w_l"] >= 0, "≥ 0")
        self._params.require("w_l", v["w_l"] <= v["w_u"], "≤ w_u")
        self._params.require("sigma", v["sigma"] > 0, "> 0")
        self._init_common(dim, metric, ORIGINAL_METRICS)

    def _weight(self, rho: np.ndarray, p: dict[str, np.ndarray]) -> np.ndarray:
        if self.metric_name == "constant":
            return p["w_u"] + 0.0 * rho
        return _weight(rho, p)

    @staticmethod
    def _soft_normalizer(r: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``1/h_η(r)`` (eq. 22), finite at ``r = 0`` (``h_η(0) = log 2/η``)."""
        return 1.0 / (r + np.log1p(np.exp(-2.0 * eta * r)) / eta)

    def soft_normalization(self, x: np.ndarray) -> np.ndarray:
        """``θ_η(x) = x/h_η(‖x‖)`` (eq. 22), shape ``(K, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        r = np.sqrt(np.sum(x * x, axis=1, keepdims=True))
        return self._soft_normalizer(r, p["eta"]) * x

    def metric(self, x: np.ndarray) -> np.ndarray:
        """The metrics ``w_u I`` or ``w(x) I``, shape ``(K, dim, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        w = self._weight(np.sum(x * x, axis=1, keepdims=True), p)
        return w[:, :, None] * np.eye(self.dim)[None, :, :]

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[M(−γ_p θ_η(x) − γ_d ẋ), M]`` (eq. 23, no curvature).

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.

        Raises:
            ValueError: on non-finite input or wrong shapes.
        """
        x, xd, p = self._check_state(x, xd)
        rho = np.sum(x * x, axis=1, keepdims=True)
        w = self._weight(rho, p)
        theta = self._soft_normalizer(np.sqrt(rho), p["eta"]) * x  # eq. (22)
        f = w * (-p["gain"] * theta - p["damping"] * xd)  # eq. (23) times M = wI
        return Rmp(f, w[:, :, None] * np.eye(self.dim)[None, :, :])

    def potential(self, x: np.ndarray) -> np.ndarray:
        """``Φ`` with ``∇Φ = γ_p w θ_η`` and ``Φ(0) = 0`` (radial), shape ``(K,)``.

        For the uniform metric this is the potential of :meth:`corrected_gds`.
        ``ζ/h_η(ζ) = 1 − O(e^{−2ηζ}/ηζ)``: it is integrated by composite Gauss–Legendre
        up to ``ζ = 25/η`` and as exactly 1 beyond; the Gaussian part (decaying like
        ``β``) by Gauss–Legendre up to ``√90 σ``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        r = np.sqrt(np.sum(x * x, axis=1))
        p1 = {n: np.broadcast_to(v, r.shape + (1,))[:, 0] for n, v in p.items()}
        eta = p1["eta"]
        cut_e = _EXP_CUT / eta
        panels_e = np.full(r.shape, int(np.ceil(_EXP_CUT / 2.0)))  # panels of width ≤ 2/η

        def ratio(rr: np.ndarray) -> np.ndarray:  # ζ/h_η(ζ)
            return rr * self._soft_normalizer(rr, p["eta"])

        # Beyond cut_e, ζ/h_η(ζ) = 1 to rounding: integrate up to it, add the linear rest.
        tail = _radial_quadrature(ratio, np.minimum(r, cut_e), panels_e) + np.maximum(
            r - cut_e, 0.0
        )
        if self.metric_name == "constant":
            return p1["gain"] * p1["w_u"] * tail
        cut_g = _GAUSS_CUT * p1["sigma"]
        panels_g = np.ceil(cut_g / np.minimum(p1["sigma"], 2.0 / eta)).astype(int)

        def gaussian_part(rr: np.ndarray) -> np.ndarray:
            beta = np.exp(-(rr**2) / (2.0 * p["sigma"] ** 2))
            return (p["w_u"] - p["w_l"]) * beta * ratio(rr)

        quad = _radial_quadrature(gaussian_part, np.minimum(r, cut_g), panels_g)
        return p1["gain"] * (p1["w_l"] * tail + quad)

    def _gds_functions(self, k: int) -> GdsSpec:
        p = self._params.instance(k)
        m, constant = self.dim, self.metric_name == "constant"

        def G(x, xd):
            if constant:
                return p["w_u"] * np.eye(m)
            return _weight(np.sum(x * x), p) * np.eye(m)

        def B(x, xd):
            return p["damping"] * G(x, xd)

        def grad_Phi(x):
            x = np.asarray(x, dtype=float)
            r = np.sqrt(np.sum(x * x))
            return p["gain"] * np.real(G(x, None)) @ (self._soft_normalizer(r, p["eta"]) * x)

        single = _single_instance(self, {n: np.asarray(v) for n, v in p.items()})

        def Phi(x):
            return float(single.potential(np.asarray(x, dtype=float)[None, :])[0])

        return GdsSpec(G=G, B=B, Phi=Phi, grad_Phi=grad_Phi)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as a GDS; only ``metric="constant"`` is one.

        Args:
            k: Instance index.

        Raises:
            NotImplementedError: for ``metric="uniform"``, which drops ``ξ_M``.
        """
        if self.metric_name != "constant":
            raise NotImplementedError(
                "OriginalAttractorRmp(metric='uniform') ignores the curvature term ξ_M of "
                "its metric w(x)I (eq. 23, PF-nonlinear), so it is not a GDS; "
                "corrected_gds(k) gives the GDS with the curvature kept (= AttractorRmp-like)."
            )
        return self._gds_functions(k)

    def corrected_gds(self, k: int = 0) -> GdsSpec:
        """The GDS ``(M, M, γ_d M, Φ)`` this leaf would be with ``−M⁻¹ξ_M`` kept.

        Its natural form is this leaf's minus ``ξ_M`` (docs/math.md §5.3: adding the curvature
        term makes eq. 23 provably stable). Equals :meth:`gds` for the constant metric.

        Args:
            k: Instance index.
        """
        return self._gds_functions(k)
