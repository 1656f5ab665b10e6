"""Attractor RMPs on target spaces ``x = y − y_goal`` (goal at the origin), docs/math.md §5.3.

:class:`AttractorRmp`, vectorized over ``K`` instances of an ``m``-dimensional space, is
the GDS attractor of Appendix D.4. Target form (eq. 21)

      ẍ_d = −γ_p ∇Φ̃(x) − γ_d ẋ − M(x)⁻¹ ξ_M(x, ẋ),

  with the softmax potential Φ̃ of eq. (24), ``∇Φ̃ = tanh(η‖x‖) x̂`` (eq. 25), and the
  metric ``M_stretch`` (eq. 26) or ``M_uni`` (eq. 27). It is the GDS ``(M, M, B, Φ)``
  with ``B = γ_d M`` and ``∇Φ = γ_p M ∇Φ̃`` (Lemma 6), so its natural form is

      f = −γ_p M ∇Φ̃ − γ_d M ẋ − ξ_M,      metric M      (velocity-free: Ξ = 0).

The original RMP attractor of eq. (23), without curvature term, for the baselines, is
:class:`~rmp_drake.core.leaves.attractor_original.OriginalAttractorRmp` (importable from
here too); the helpers both share are in :mod:`rmp_drake.core.leaves.radial`.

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

import numpy as np

from rmp_drake.core.leaves.attractor_original import (
    ORIGINAL_METRICS,
    OriginalAttractorRmp,
    attractor_parameters,
)
from rmp_drake.core.leaves.base import (
    GdsSpec,
    checks_then_evaluates,
)
from rmp_drake.core.leaves.radial import (
    _GAUSS_CUT,
    _SERIES_BELOW,
    _eye,
    _log_cosh,
    _radial_quadrature,
    _RadialLeaf,
    _single_instance,
    _tanh_ratio,
    _tanh_ratio_series,
)
from rmp_drake.core.rmp import Rmp

#: Metric names of :class:`AttractorRmp`: eq. (26) and eq. (27).
METRICS = ("stretch", "uniform")
#: The keyword of each parameter whose internal key (the paper's symbol, as the formulas
#: use it) differs, for the messages of the parameter checks.
PARAMETER_NAMES = dict(
    eta="sharpness",
    w_u="weight_goal",
    w_l="weight_far",
    sigma="blend_length",
    sigma_alpha="isotropy_length",
    epsilon="isotropic_floor",
)

__all__ = [
    "METRICS",
    "ORIGINAL_METRICS",
    "PARAMETER_NAMES",
    "SCALAR_MAX_INSTANCES",
    "AttractorRmp",
    "OriginalAttractorRmp",
]


#: :class:`AttractorRmp` evaluates up to this many instances per instance in float
#: arithmetic (faster than numpy's per-call cost below 10–14 instances, measured), more in numpy.
SCALAR_MAX_INSTANCES = 12


def _dots(x, xd):
    """``(‖x‖², xᵀẋ, ‖ẋ‖²)`` summed in index order.

    ``x`` and ``ẋ`` are sequences of coordinates: one instance's (floats) or every
    instance's (``(K, 1)`` columns), so both evaluation paths sum in the same order.
    """
    rho, pv, v2 = x[0] * x[0], x[0] * xd[0], xd[0] * xd[0]
    for xi, xdi in zip(x[1:], xd[1:], strict=True):
        rho, pv, v2 = rho + xi * xi, pv + xi * xdi, v2 + xdi * xdi
    return rho, pv, v2


def _split_velocity(x, xd, rho, pv):
    """``((x̂ᵀẋ)², ‖ẋ_⊥‖²)`` with ``ẋ_⊥ = ẋ − (p/ρ)x`` formed explicitly (0 and ``‖ẋ‖²`` at 0).

    Coordinates as in :func:`_dots`; the branch at ``x = 0`` is a product with the
    comparison (0 or 1), the same expression on floats and arrays.
    """
    safe_rho = rho + (rho <= 0.0)  # 1 at x = 0, where p = 0
    radial2 = (rho > 0.0) * (pv * pv / safe_rho)
    s = pv / safe_rho
    d = xd[0] - s * x[0]
    perp2 = d * d
    for xi, xdi in zip(x[1:], xd[1:], strict=True):
        d = xdi - s * xi
        perp2 = perp2 + d * d
    return radial2, perp2


def _exp_arguments(c, stretch, rho, sqrt):
    """The arguments of the exponentials of eqs. 25–27 at ``ρ = ‖x‖²``: of ``β``, and for
    the stretch metric of ``α`` and ``e = exp(−2η‖x‖)``; floats (``sqrt = math.sqrt``) or
    arrays (``np.sqrt``)."""
    beta = -rho / c["two_sigma2"]
    if not stretch:
        return (beta,)
    return beta, -rho / c["two_sigma_alpha2"], c["neg_two_eta"] * sqrt(rho)


def _radial_formula(c, stretch, pv, v2, radial2, perp2, T, beta, alpha, e):
    """The attractor (eqs. 21, 24–27) in radial coefficients, on floats (one instance) or
    ``(K, 1)`` arrays: the same arithmetic.

    The metric is ``M = aI + b xxᵀ`` with ``c = bρ``, ``∇Φ̃ = S x`` and ``′ = d/dρ``: with
    ``S = ηT``, ``w = (w_u − w_l)β + w_l``, eq. (27) is ``a = w``, ``b = c = 0``; eq. (26) is
    ``a = w(α + ε)``, ``b = w(1 − α)S²``, ``c = w(1 − α)t²`` with ``t = tanh(η‖x‖)``; ``c′``
    is formed directly (not as ``b + b′ρ``, which cancels once ``tanh`` saturates). The
    natural form is ``f = −γ_p(a + c)Sx − γ_d(aẋ + bpx) − ξ_M`` with
    ``ξ_M = 2a′pẋ + (c′(x̂ᵀẋ)² + b‖ẋ_⊥‖² − a′‖ẋ‖²)x`` (module docstring).

    Args:
        c: Parameters and constants (floats or arrays), see ``AttractorRmp._constants``.
        stretch: Eq. (26) (else eq. (27)).
        pv, v2: ``p = xᵀẋ``, ``‖ẋ‖²``.
        radial2, perp2: ``(x̂ᵀẋ)²`` and ``‖ẋ_⊥‖²`` (stretch only; 0 for eq. 27).
        T: ``tanh(η‖x‖)/(η‖x‖)``.
        beta, alpha, e: ``exp(−ρ/2σ²)``, ``exp(−ρ/2σ_α²)``, ``exp(−2η‖x‖)`` (the last two
            for eq. 26 only).

    Returns:
        ``(a, b, c_x, c_v, g, ξ_x, ξ_v)``: ``M = aI + b xxᵀ``, ``f = c_x x + c_v ẋ``,
        ``g = (a + c)S`` (``∇Φ = γ_p M∇Φ̃ = γ_p g x``) and ``ξ_M = ξ_x x + ξ_v ẋ``.
    """
    S = c["eta"] * T  # ∇Φ̃ = S x (eq. 25)
    w = c["w_diff"] * beta + c["w_l"]
    dw = c["neg_w_diff"] * beta / c["two_sigma2"]
    if stretch:  # eq. (26)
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
    else:  # eq. (27): a = w, a′ = w′, b = c = c′ = 0
        a, da, b, c_, dc = w, dw, 0.0, 0.0, 0.0
    g = (a + c_) * S
    xi_x = dc * radial2 + b * perp2 - da * v2
    xi_v = (2.0 * da) * pv
    cx = -c["gain"] * g - c["damping"] * (b * pv) - xi_x
    cv = -(c["damping"] * a) - xi_v
    return a, b, cx, cv, g, xi_x, xi_v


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

    Args (paper symbol, equation as docs/math.md §5.3 numbers it, unit; the authors'
    public reference code's name in brackets where it has one):
        dim: Task-space dimension ``m`` (required).
        gain: ``γ_p ≥ 0``, eq. (21) [``gain``]; acceleration units (m/s² for a
            position, 1/s² of the axis tip for an axis): the far-field pull.
        damping: ``γ_d ≥ 0``, eq. (21), ``B̃ = γ_d I`` [``eta``]; 1/s. The linearization
            at the goal is ``ẍ = −γ_p η x − γ_d ẋ``: ``γ_d = 2√(γ_p η)`` is critical.
        sharpness: ``η > 0`` of the softmax potential, eqs. (24–25) [``alpha``];
            1/length: ``‖∇Φ̃‖ = tanh(η‖x‖)`` saturates beyond ``‖x‖ ≈ 2/η``.
        weight_goal: ``w_u > 0``, the metric weight at the goal, eqs. (26–27)
            [``w_u``]; dimensionless.
        weight_far: ``w_l``, the weight far from the goal, ``0 ≤ w_l ≤ w_u`` [``w_l``];
            dimensionless.
        blend_length: ``σ > 0`` of ``β`` (where ``w`` rises from ``w_l`` to ``w_u``),
            eqs. (26–27) [``sigma``]; length.
        isotropy_length: ``σ_α > 0`` of ``α`` (where ``M_stretch`` becomes isotropic),
            eq. (26); length; unused by ``metric="uniform"``.
        isotropic_floor: ``ε > 0`` of ``M_stretch`` (its eigenvalue ratio far away is
            ``(1 + ε)/ε``), eq. (26); dimensionless; unused by ``metric="uniform"``
            (must be ``≥ 0``).
        metric: ``"stretch"`` (eq. 26) or ``"uniform"`` (eq. 27, the authors'
            ``GoalAttractorUni``).

    Example::

        leaf = AttractorRmp(3, gain=2.0, damping=3.0, metric="uniform")
        rmp = leaf(x, xd)                 # x, xd: (K, 3) offsets y − y_goal
        root.add_child("goal", TargetOffsetMap(y_goal), leaf)
    """

    def __init__(
        self,
        dim: int,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        sharpness: float | np.ndarray = 1.0,
        weight_goal: float | np.ndarray = 10.0,
        weight_far: float | np.ndarray = 1.0,
        blend_length: float | np.ndarray = 1.0,
        isotropy_length: float | np.ndarray = 1.0,
        isotropic_floor: float | np.ndarray = 0.1,
        metric: str = "stretch",
    ) -> None:
        self._params = attractor_parameters(
            type(self).__name__,
            PARAMETER_NAMES,
            dict(
                gain=gain,
                damping=damping,
                eta=sharpness,
                w_u=weight_goal,
                w_l=weight_far,
                sigma=blend_length,
                sigma_alpha=isotropy_length,
                epsilon=isotropic_floor,
            ),
        )
        v = self._params.values
        self._params.require("sigma_alpha", v["sigma_alpha"] > 0, "> 0")
        self._params.require("epsilon", v["epsilon"] >= 0, "≥ 0")
        self._init_common(dim, metric, METRICS)
        if metric == "stretch":
            self._params.require("epsilon", v["epsilon"] > 0, "> 0 for metric='stretch'")

    def _constants(self, p: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Parameter expressions of the formula, cached for the cached ``p``."""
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

    # -- public evaluation ---------------------------------------------------------------

    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−γ_p M∇Φ̃ − γ_d Mẋ − ξ_M, M]`` (eq. 21 times M).

        Evaluated as ``M = aI + b xxᵀ`` and ``f = c_x x + c_v ẋ`` with per-instance
        scalars from :func:`_radial_formula`. Up to :data:`SCALAR_MAX_INSTANCES` instances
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
        x, xd, _ = self._check_state(x, xd)
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, dim)`` float inputs (no checks)."""
        if x.shape[0] <= SCALAR_MAX_INSTANCES:
            return self._evaluate_per_instance(x, xd)
        a, b, cx, cv = self._terms_vectorized(x, xd)[:4]
        # (K, dim) and (K, dim, dim) float arrays
        return Rmp._trusted(cx * x + cv * xd, self._assemble(x, a, b))

    def _terms_vectorized(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`_radial_formula` in numpy over all instances, ``(K, 1)`` arrays."""
        p = self._params.broadcast()
        c = {**p, **self._constants(p)}
        stretch = self.metric_name == "stretch"
        columns, velocity_columns = list(x.T[:, :, None]), list(xd.T[:, :, None])
        rho, pv, v2 = _dots(columns, velocity_columns)
        T = _tanh_ratio(c["eta2"] * rho)
        exps = [np.exp(arg) for arg in _exp_arguments(c, stretch, rho, np.sqrt)]
        if stretch:
            beta, alpha, e = exps
            radial2, perp2 = _split_velocity(columns, velocity_columns, rho, pv)
        else:
            beta = exps[0]
            alpha = e = radial2 = perp2 = 0.0
        return _radial_formula(c, stretch, pv, v2, radial2, perp2, T, beta, alpha, e)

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

    def _evaluate_per_instance(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`_evaluate` in float arithmetic per instance, ``M`` and ``f`` included.

        Entry by entry :meth:`_assemble`'s operations in its order,
        ``M_ij = a·I_ij + b·(x_i x_j)`` (``a·I_ij`` alone for eq. 27) and
        ``f_i = c_x x_i + c_v ẋ_i``: the same bits, without its ~10 numpy calls on
        ``(K, m, m)`` arrays of a few entries.
        """
        rows, xs, xds = self._scalar_rows_per_instance(x, xd)
        K, m = x.shape
        stretch = self.metric_name == "stretch"
        fs, Ms = [], []  # flat, row-major: one array each at the end
        for (a, b, cx, cv, _, _, _), xk, xdk in zip(rows, xs, xds, strict=True):
            fs += [cx * xi + cv * xdi for xi, xdi in zip(xk, xdk, strict=True)]
            off = a * 0.0  # a·I_ij off the diagonal, as numpy's a * eye gives it
            if stretch:
                for i, xi in enumerate(xk):
                    Ms += [(a if i == j else off) + b * (xi * xj) for j, xj in enumerate(xk)]
            else:
                block = [off] * (m * m)
                block[:: m + 1] = [a] * m
                Ms += block
        f = np.fromiter(fs, float, K * m).reshape(K, m)
        return Rmp._trusted(f, np.fromiter(Ms, float, K * m * m).reshape(K, m, m))

    def _scalar_rows_per_instance(
        self, x: np.ndarray, xd: np.ndarray
    ) -> tuple[list[tuple[float, ...]], list[list[float]], list[list[float]]]:
        """Per instance :func:`_radial_formula` on floats, with ``x`` and ``ẋ`` as lists.

        The exponentials and ``tanh`` are numpy's (the vectorized path's), one call each
        for all instances.
        """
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
            exp_args += _exp_arguments(c, stretch, rho, math.sqrt)
            states.append((c, rho, pv, v2, u))
        exps = iter(np.exp(np.array(exp_args)).tolist())
        tanhs = iter(np.tanh(np.array(tanh_args)).tolist()) if tanh_args else iter(())
        rows = []
        for (c, rho, pv, v2, u), xk, xdk in zip(states, xs, xds, strict=True):
            # T = tanh(√u)/√u, as _tanh_ratio evaluates it.
            T = _tanh_ratio_series(u) if u < _SERIES_BELOW else next(tanhs) / math.sqrt(u)
            beta = next(exps)
            if stretch:
                alpha, e = next(exps), next(exps)
                radial2, perp2 = _split_velocity(xk, xdk, rho, pv)
            else:
                alpha = e = radial2 = perp2 = 0.0
            rows.append(_radial_formula(c, stretch, pv, v2, radial2, perp2, T, beta, alpha, e))
        return rows, xs, xds

    def _assemble(self, x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a I + b x xᵀ`` of shape ``(K, m, m)`` (``a I`` for eq. 27, where ``b = 0``)."""
        M = a[:, :, None] * _eye(x.shape[1])
        if self.metric_name == "uniform":
            return M
        return M + b[:, :, None] * (x[:, :, None] * x[:, None, :])

    def metric(self, x: np.ndarray) -> np.ndarray:
        """The metrics ``M(x)`` (eq. 26 or 27), shape ``(K, dim, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, _ = self._check_state(x)
        a, b = self._terms_vectorized(x, np.zeros_like(x))[:2]
        return self._assemble(x, a, b)

    def curvature_force(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The curvature terms ``ξ_M(x, ẋ)`` (docs/math.md §2), shape ``(K, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.
        """
        x, xd, _ = self._check_state(x, xd)
        xi_x, xi_v = self._terms_vectorized(x, xd)[5:]
        return xi_x * x + xi_v * xd

    def potential_gradient(self, x: np.ndarray) -> np.ndarray:
        """``∇Φ = γ_p M∇Φ̃`` (the GDS potential's gradient), shape ``(K, dim)``.

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
        """
        x, _, p = self._check_state(x)
        g = self._terms_vectorized(x, np.zeros_like(x))[4]
        return p["gain"] * g * x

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

        ``G`` is :meth:`metric` (the formula, real-valued) on one instance; ``B = γ_d G``;
        ``grad_Phi = γ_p G ∇Φ̃`` with ``∇Φ̃ = η T(η²‖x‖²) x`` (eq. 25); ``Phi`` is
        :meth:`potential`.

        Args:
            k: Instance index (any ``k`` when the parameters are scalars).
        """
        p = self._params.instance(k)
        single = _single_instance(self, {n: np.asarray(v) for n, v in p.items()})

        def G(x, xd):
            return single.metric(np.asarray(x, dtype=float)[None, :])[0]

        def B(x, xd):
            return p["damping"] * G(x, xd)

        def grad_Phi(x):
            grad_tilde = p["eta"] * _tanh_ratio(p["eta"] ** 2 * np.sum(x * x)) * x  # eq. (25)
            return p["gain"] * G(x, None) @ grad_tilde

        def Phi(x):
            return float(single.potential(np.asarray(x, dtype=float)[None, :])[0])

        return GdsSpec(G=G, B=B, Phi=Phi, grad_Phi=grad_Phi)
