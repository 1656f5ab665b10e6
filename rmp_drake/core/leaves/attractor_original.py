"""The original RMP attractor (eq. 23) on target spaces, for the baselines (docs/math.md §5.3, §6).

``ẍ_d = −γ_p θ_η(x) − γ_d ẋ`` with the soft normalization θ of eq. (22) and *no*
curvature term, with the operational-space baselines' metrics: constant ``w_u I``
(PF-basic, then it *is* a GDS) or ``w(x) I`` (PF-nonlinear, curvature ignored: not a
GDS). The GDS attractor of Appendix D.4 is :mod:`rmp_drake.core.leaves.attractor`.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import GdsSpec
from rmp_drake.core.leaves.radial import (
    _EXP_CUT,
    _GAUSS_CUT,
    _BatchedParameters,
    _radial_quadrature,
    _RadialLeaf,
    _single_instance,
    _weight,
)
from rmp_drake.core.rmp import Rmp

#: Metric names of :class:`OriginalAttractorRmp`: PF-basic ``w_u I`` and PF-nonlinear ``w(x) I``.
ORIGINAL_METRICS = ("constant", "uniform")
#: The keyword of each parameter whose internal key (the paper's symbol, as the formulas
#: use it) differs, for the messages of the parameter checks.
PARAMETER_NAMES = dict(eta="sharpness", w_u="weight_goal", w_l="weight_far", sigma="blend_length")


def attractor_parameters(
    owner: str, names: dict[str, str], values: dict[str, float | np.ndarray]
) -> _BatchedParameters:
    """Validates the parameters both attractors share (this one and the GDS attractor).

    Checks ``gain ≥ 0``, ``damping ≥ 0``, ``eta > 0``, ``w_u > 0``, ``0 ≤ w_l ≤ w_u`` and
    ``sigma > 0``; any further symbols in ``values`` are broadcast and checked finite
    only (the caller adds their own conditions).

    Args:
        owner: The leaf's class name, for the messages.
        names: The public (keyword) name of each internal symbol that has another one.
        values: The parameters by internal symbol.
    """
    params = _BatchedParameters(owner, values, names)
    v = params.values
    params.require("gain", v["gain"] >= 0, "≥ 0")
    params.require("damping", v["damping"] >= 0, "≥ 0")
    params.require("eta", v["eta"] > 0, "> 0")
    params.require("w_u", v["w_u"] > 0, "> 0")
    params.require("w_l", v["w_l"] >= 0, "≥ 0")
    params.require("w_l", v["w_l"] <= v["w_u"], "≤ weight_goal")
    params.require("sigma", v["sigma"] > 0, "> 0")
    return params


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

    Args (paper symbol, equation, unit; the authors' reference name in brackets):
        dim: Task-space dimension ``m`` (required).
        gain: ``γ_p ≥ 0``, eq. (23) [``gain``]; acceleration units.
        damping: ``γ_d ≥ 0``, eq. (23) [``eta``]; 1/s. Linearization at the goal:
            ``ẍ = −(γ_p η/log 2) x − γ_d ẋ``.
        sharpness: ``η > 0`` of the soft normalization, eq. (22) (written α there)
            [``alpha``]; 1/length.
        metric: ``"constant"`` (PF-basic, docs/math.md §6) or ``"uniform"`` (PF-nonlinear).
        weight_goal: ``w_u > 0``, the weight at the goal and the constant metric's
            weight [``w_u``]; dimensionless.
        weight_far: ``w_l``, the weight far from the goal (uniform metric),
            ``0 ≤ w_l ≤ w_u`` [``w_l``]; dimensionless.
        blend_length: ``σ > 0`` of ``β`` (uniform metric) [``sigma``]; length.
    """

    def __init__(
        self,
        dim: int,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        sharpness: float | np.ndarray = 1.0,
        metric: str = "constant",
        weight_goal: float | np.ndarray = 10.0,
        weight_far: float | np.ndarray = 1.0,
        blend_length: float | np.ndarray = 1.0,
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
            ),
        )
        self._init_common(dim, metric, ORIGINAL_METRICS)

    def _weight(self, rho: np.ndarray, p: dict[str, np.ndarray]) -> np.ndarray:
        """The metric's weight: ``w_u`` (constant) or ``w(ρ)`` (uniform), ``ρ = ‖x‖²``."""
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
        """Instance ``k``'s ``G = w I``, ``B = γ_d G``, ``∇Φ = γ_p w θ_η`` and ``Φ``, from
        :meth:`_weight` and :meth:`_soft_normalizer` (real-valued)."""
        p = self._params.instance(k)
        eye = np.eye(self.dim)

        def G(x, xd):
            return self._weight(np.sum(x * x), p) * eye

        def B(x, xd):
            return p["damping"] * G(x, xd)

        def grad_Phi(x):
            rho = np.sum(x * x)
            theta = self._soft_normalizer(np.sqrt(rho), p["eta"]) * x  # eq. (22)
            return p["gain"] * self._weight(rho, p) * theta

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
