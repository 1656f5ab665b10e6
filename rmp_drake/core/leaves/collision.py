"""Collision avoidance RMPs on 1-D distance spaces ``s = d(x)`` (docs/math.md §5.1–5.2).

Both leaves are GDSs with a separable velocity-dependent metric ``g(s, ṡ) = w(s) u(ṡ)``
(Appendix D.2), for which the curvature terms have the closed forms (eqs. 12–16)

    Ξ = ½ w(s) ṡ u′(ṡ),      ξ = ½ u(ṡ) w′(s) ṡ²,      m = g + Ξ,

a position-only potential ``Φ(s)`` and the damping ``B = η g ⪰ 0``. The natural form is
``[−∂ₛΦ − η g ṡ − ξ, g + Ξ]``. Stability (Theorem 2, eq. 12) needs ``ṡ u′(ṡ) ≥ 0``,
which both gates ``u`` satisfy, so ``Ξ ≥ 0`` and ``m ≥ 0``.

- :class:`D3CollisionRmp`: Appendix D.3, eqs. 17–19 (``w = (r_w − s)₊²/s``).
- :class:`BarrierCollisionRmp`: the Section 3.6 barrier of the authors' code
  (``w = s⁻⁴``, ``u = ε + min(0, ṡ) ṡ``, ``Φ = ½ α w²``, ``B = η g``).

Contact (``s ≤ 0``) and ``s → 0``: the weight is singular at ``s = 0``, so both leaves
evaluate at ``max(s, s_min)`` for a documented ``s_min > 0``. Below ``s_min`` the GDS is
continued as: metric frozen at ``w(s_min)`` (so ``w′ = 0`` and ``ξ = 0`` there), and the
potential continued linearly, ``Φ(s) = Φ(s_min) + ∂ₛΦ(s_min)(s − s_min)``, i.e. the
repulsive force stays at its largest value ``−∂ₛΦ(s_min)``. Every output is finite for
every finite input; :meth:`gds` describes the same continued GDS, so Proposition 1 still
holds. The consequence: ``Φ(0)`` is finite, so the barrier keeps ``s > 0`` only for
motions with energy ``V = ½ g ṡ² + Φ`` below ``Φ(0)`` (see :meth:`energy`).
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
    checks_then_evaluates,
    take_parameters,
)
from rmp_drake.core.leaves.generic import (
    check_instance,
    check_state,
    common_batch_size,
    leaf_parameter,
)
from rmp_drake.core.rmp import Rmp


def log_series_tail(y: np.ndarray, neg_log_1my: np.ndarray | None = None) -> np.ndarray:
    """``T(y) = −ln(1 − y) − y − y²/2 − y³/3 = Σ_{n≥4} yⁿ/n`` for ``0 ≤ y < 1``.

    The closed form loses digits to cancellation for small ``y``; the series (Horner,
    26 terms, truncation < 1e-16 relative for ``y < ¼``) does not.

    Args:
        y: The argument.
        neg_log_1my: ``−ln(1 − y)`` when the caller has it more accurately than
            ``−log1p(−y)`` (e.g. ``ln(r_w/s)`` as ``s → 0``).
    """
    series = 1.0 / 29.0
    for n in range(28, 3, -1):
        series = series * y + 1.0 / n
    if neg_log_1my is None:
        neg_log_1my = -np.log1p(-y)
    closed = neg_log_1my - y - y**2 / 2.0 - y**3 / 3.0
    return np.where(y < 0.25, y**4 * series, closed)


class _SeparableDistanceRmp(LeafRmp):
    """Shared evaluation of a 1-D GDS ``g = w(s) u(ṡ)``, ``B = η g``, ``Φ(s)``.

    A subclass provides the formula of its policy in two methods, for real arrays ``s``,
    ``ṡ`` and parameters ``p`` (a dict of arrays broadcastable with ``s``):
    :meth:`_terms`, the weight ``w`` and its slope ``w′`` on ``s ≥ s_min``, the gate ``u``
    and its slope ``u′``, and the potential's slope ``∂ₛΦ``; and :meth:`_potential`,
    ``Φ`` on ``s ≥ s_min``. :meth:`_formula` continues them below ``s_min`` (module
    docstring) and forms the natural form and the GDS from them: the RMPs, the energy
    and :meth:`gds` all evaluate it.
    """

    dim = 1
    _params: dict[str, np.ndarray]

    def _terms(self, s, sd, p):  # pragma: no cover - abstract hook
        """``(w, w′, u, u′, ∂ₛΦ)`` at real ``s ≥ s_min`` and ``ṡ``."""
        raise NotImplementedError

    def _potential(self, s, p):  # pragma: no cover - abstract hook
        """``Φ(s)`` at real ``s ≥ s_min``."""
        raise NotImplementedError

    def _set_params(self, **params: np.ndarray) -> None:
        """Stores the validated parameters; checks their batch sizes and ``s_min < r_w``."""
        name = type(self).__name__
        self.batch_size = common_batch_size(name, {}, **params)
        if "r_w" in params and np.any(params["s_min"] >= params["r_w"]):
            raise ValueError(
                f"{name}: distance_floor must be < influence_radius; got distance_floor="
                f"{params['s_min']}, influence_radius={params['r_w']}"
            )
        self._params = params

    def take(self, indices: np.ndarray) -> _SeparableDistanceRmp:
        """The leaf on instances ``indices`` (:meth:`LeafRmp.take`); parameters unchecked
        (they were checked here)."""
        if self.batch_size is None:
            return self
        leaf = object.__new__(type(self))
        leaf.__dict__.update(self.__dict__)
        leaf.__dict__.pop("_constants_cache", None)  # per-instance constants: recomputed
        leaf._params = take_parameters(self._params, indices)
        leaf.batch_size = len(indices)
        return leaf

    def _formula(
        self, s: np.ndarray, sd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The leaf at real distances ``s`` and rates ``ṡ`` (shape ``(K,)``, or any shape
        the parameters broadcast with), the GDS continued below ``s_min``.

        Returns:
            ``(f, m, g, B)``: the natural form ``f = −∂ₛΦ − B ṡ − ξ``, ``m = g + Ξ``, and
            the GDS's metric ``g = w u`` and damping ``B = η g``.
        """
        p = self._params
        inside = s < p["s_min"]
        s_c = np.where(inside, p["s_min"], s)
        w, dw, u, du, dPhi = self._terms(s_c, sd, p)
        dw = np.where(inside, 0.0, dw)  # frozen metric below s_min
        g = w * u
        Xi = 0.5 * w * sd * du  # eq. 12: Ξ = ½ w ṡ u′ ≥ 0
        xi = 0.5 * u * dw * sd**2  # eq. 16: ξ = ½ u w′ ṡ²
        B = p["eta"] * g
        f = -dPhi - B * sd - xi
        return f, g + Xi, g, B

    def _continued_potential(self, s: np.ndarray) -> np.ndarray:
        """``Φ`` continued linearly below ``s_min`` (module docstring)."""
        p = self._params
        s_min = p["s_min"]
        s_c = np.maximum(s, s_min)
        slope_at_floor = self._terms(s_min, np.zeros_like(s_min), p)[4]
        return self._potential(s_c, p) + slope_at_floor * (s - s_c)

    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−∂ₛΦ − η g ṡ − ξ, g + Ξ]`` of the instances.

        Args:
            x: Distances ``s``, shape ``(K, 1)``.
            xd: Distance rates ``ṡ``, shape ``(K, 1)``.

        Returns:
            ``K`` RMPs: ``f`` of shape ``(K, 1)``, ``M`` of shape ``(K, 1, 1)``, finite.

        Raises:
            ValueError: on non-finite or mis-shaped input.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, 1)`` float inputs (no checks)."""
        f, m, _, _ = self._formula(x[:, 0], xd[:, 0])
        return Rmp._trusted(f[:, None], m[:, None, None])  # float (K, 1), (K, 1, 1)

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The Lyapunov function ``V = ½ g(s, ṡ) ṡ² + Φ(s)`` (Proposition 1), shape ``(K,)``.

        Args:
            x: Distances, shape ``(K, 1)``.
            xd: Distance rates, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        s, sd = x[:, 0], xd[:, 0]
        g = self._formula(s, sd)[2]
        return 0.5 * g * sd**2 + self._continued_potential(s)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``G = w(max(s, s_min)) u(ṡ)``, ``B = η G``, ``Φ``.

        ``Φ`` is the continued potential of the module docstring. The functions evaluate
        :meth:`_formula` (real-valued) on one instance.
        """
        check_instance(type(self).__name__, k, self.batch_size)
        leaf = self.take(np.array([k]))

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[2], (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[3], (1, 1))

        def Phi(x: np.ndarray) -> float:
            return float(leaf._continued_potential(x[:1])[0])

        return GdsSpec(G=G, B=B, Phi=Phi)


class D3CollisionRmp(_SeparableDistanceRmp):
    """Collision avoidance on a distance space, Appendix D.3 (eqs. 17–19).

    Metric ``g = w(s) u(ṡ)`` with

        w(s) = (r_w − s)₊² / s                                           (17)
        u(ṡ) = 1 − exp(−ṡ²/(2σ²)) for ṡ < 0, else 0                      (18)

    so ``g = 0`` when moving away (``ṡ ≥ 0``) or beyond ``r_w``. The designed repulsive
    field is the bounded, continuous ramp ``∂ₛΦ̃(s) = −α (1 − s/r_w)₊``
    (``−α`` at contact, 0 beyond ``r_w``), and the natural form is eq. 19 plus the
    optional damping ``B = η g``:

        [ −w ∂ₛΦ̃ − η g ṡ − ξ,  w (u + ½ ṡ u′) ]                          (19)

    As a GDS (``gds``): ``G = g``, ``B = η g ⪰ 0`` (it vanishes with the metric, so it
    only brakes approaching motion; the resolved damping is ``−η (u/δ) ṡ`` with
    ``δ = u + ½ ṡ u′ ≥ u``, bounded by ``η |ṡ|``), and the potential with
    ``∂ₛΦ = w ∂ₛΦ̃ = −α (r_w − s)₊³ / (r_w s)``, i.e.

        Φ(s) = α r_w² T(1 − s/r_w),   T(y) = −ln(1 − y) − y − y²/2 − y³/3 = Σ_{n≥4} yⁿ/n

    for ``s < r_w`` (0 beyond): a logarithmic barrier, ``Φ ≈ α r_w² ln(r_w/s)`` as
    ``s → 0``. Below ``s_min`` see the module docstring; the barrier height at contact
    is ``Φ(0) ≈ α r_w² (ln(r_w/s_min) − 5/6)``.

    Behaviour: while approaching, the leaf alone decelerates by at least
    ``α (1 − s/r_w)/1.14`` (``δ ≤ 1 + e⁻²``) plus the curvature braking
    ``½ (u/δ) |w′/w| ṡ² ≈ ṡ²/(2s)`` near contact; moving away (``ṡ ≥ 0``) its metric is
    0 but its force ``−w ∂ₛΦ̃ > 0`` still pushes in a tree.

    Args (paper symbol, equation as docs/math.md §5.2 numbers it, unit):
        influence_radius: ``r_w > 0``, eq. (17); length (e.g. m): nothing happens at
            ``s ≥ r_w``.
        speed_scale: ``σ > 0`` of the velocity gate ``u``, eq. (18); length/s: full
            weight for approach speeds ≳ 2σ.
        repulsion: ``α ≥ 0`` of the designed field ``∂ₛΦ̃ = −α (1 − s/r_w)₊``, eq. (19);
            length/s²: the repulsive acceleration at contact.
        damping: ``η ≥ 0`` of the damping ``B = η g``; 1/s (0 is eq. 19 exactly).
        distance_floor: ``s_min``, ``0 < s_min < r_w``; length: the leaf evaluates at
            ``max(s, s_min)`` (module docstring), so ``w ≤ r_w²/s_min``.

    Every parameter is a scalar (shared) or an array of shape ``(K,)`` (per instance).

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or out of range.
    """

    def __init__(
        self,
        *,
        influence_radius: float | np.ndarray = 0.5,
        speed_scale: float | np.ndarray = 0.5,
        repulsion: float | np.ndarray = 10.0,
        damping: float | np.ndarray = 0.0,
        distance_floor: float | np.ndarray = 1e-6,
    ) -> None:
        name = type(self).__name__
        self._set_params(
            r_w=leaf_parameter(
                name, "influence_radius", influence_radius, minimum=0.0, strict=True
            ),
            sigma=leaf_parameter(name, "speed_scale", speed_scale, minimum=0.0, strict=True),
            alpha=leaf_parameter(name, "repulsion", repulsion, minimum=0.0),
            eta=leaf_parameter(name, "damping", damping, minimum=0.0),
            s_min=leaf_parameter(name, "distance_floor", distance_floor, minimum=0.0, strict=True),
        )

    def vanishes_beyond(self) -> float | np.ndarray:
        """``r_w``: at ``s ≥ r_w`` the weight (17), its slope and the ramp ``∂ₛΦ̃`` are 0,
        so ``f = 0`` and ``M = 0`` exactly (:meth:`LeafRmp.vanishes_beyond`)."""
        r_w = self._params["r_w"]
        return float(r_w) if r_w.ndim == 0 else r_w

    def _terms(self, s, sd, p):
        """``(w, w′, u, u′, ∂ₛΦ)`` of eqs. 17–19 (class docstring) at real ``s ≥ s_min``."""
        r_w = p["r_w"]
        k = self._constants(p)
        d = r_w - s
        d_pos = np.where(d > 0, d, 0.0)
        w = d_pos**2 / s  # eq. 17
        # w′ = 1 − r_w²/s², factored so that it keeps its digits near r_w.
        dw = np.where(s < r_w, -d * (r_w + s) / s**2, 0.0)
        arg = -(sd**2) / k["two_sigma2"]
        u = np.where(sd < 0, -np.expm1(arg), 0.0)  # eq. 18
        du = np.where(sd < 0, sd / k["sigma2"] * np.exp(arg), 0.0)
        dPhi = k["neg_alpha"] * d_pos**3 / (r_w * s)  # ∂ₛΦ = w ∂ₛΦ̃, ∂ₛΦ̃ = −α (1 − s/r_w)₊
        return w, dw, u, du, dPhi

    def _constants(self, p) -> dict[str, np.ndarray]:
        """Parameter expressions of :meth:`_terms`, computed once (parameters are fixed)."""
        cached = self.__dict__.get("_constants_cache")
        if cached is None:
            cached = self._constants_cache = {
                "sigma2": p["sigma"] ** 2,
                "two_sigma2": 2.0 * p["sigma"] ** 2,
                "neg_alpha": -p["alpha"],
            }
        return cached

    def _potential(self, s, p):
        """``Φ(s) = α r_w² T(1 − s/r_w)`` (class docstring) at real ``s ≥ s_min``."""
        r_w = p["r_w"]
        s_r = np.minimum(s, r_w)
        y = 1.0 - s_r / r_w  # y ∈ [0, 1): 0 at and beyond r_w
        # −ln(1 − y) = ln(r_w/s): taken from s itself, which keeps its digits as s → 0.
        return p["alpha"] * r_w**2 * log_series_tail(y, np.log(r_w / s_r))


class BarrierCollisionRmp(_SeparableDistanceRmp):
    """The Section 3.6 barrier collision RMP (as in the authors' public code).

        w(s) = s⁻⁴,   u(ṡ) = ε + min(0, ṡ) ṡ,   g = w u,   Φ = ½ α w²,   B = η g

    so ``Ξ = ½ w ṡ u′ = w min(0, ṡ) ṡ ≥ 0`` and ``ξ = ½ u w′ ṡ²``; the natural form is
    ``[−α w w′ − η g ṡ − ξ, g + Ξ]``. The metric never vanishes (``ε w`` at rest), and
    ``Φ ∝ s⁻⁸`` is a very stiff barrier. Optionally ``r_w`` cuts the weight off smoothly,
    ``w(s) = s⁻⁴ (1 − s/r_w)₊²`` (C¹, non-increasing), so the leaf is exactly zero
    beyond ``r_w``. Below ``s_min`` see the module docstring.

    Args (paper symbol, unit; the authors' reference ``CollisionAvoidance`` name in
    brackets):
        rest_fraction: ``ε > 0``, the gate's value at rest, ``u(ṡ) = ε + min(0, ṡ) ṡ``
            [``epsilon``]; dimensionless: the metric at rest is ``ε w(s)``.
        gain: ``α ≥ 0`` of the potential ``Φ = ½ α w²`` [``alpha``]; in the units of
            ``V`` times length⁸ (``w = s⁻⁴``).
        damping: ``η ≥ 0`` of the damping ``B = η g`` [``eta``]; 1/s.
        influence_radius: optional cut-off ``r_w > s_min``; length; ``None``: no cut-off.
        distance_floor: ``s_min > 0``; length: ``w ≤ s_min⁻⁴`` (1e12 by default).

    Defaults ``ε = 0.2, α = 1e-5, η = 0`` are the authors' code's, whose distance is
    normalized, ``s = ‖x − c‖/R − 1``: use ``SphereDistanceMap(..., normalized=True)``
    for that, or, on the metric distance ``s_m = R s``, the converted parameters
    ``rest_fraction = ε R²``, ``gain = α R⁸``, ``distance_floor = s_min R`` (and ``R r_w``
    for a cut-off) with the same damping: the same leaf, in metres (docs/policies.md).
    Every parameter is a scalar (shared) or an array of shape ``(K,)`` (per instance).

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or out of range.
    """

    def __init__(
        self,
        *,
        rest_fraction: float | np.ndarray = 0.2,
        gain: float | np.ndarray = 1e-5,
        damping: float | np.ndarray = 0.0,
        influence_radius: float | np.ndarray | None = None,
        distance_floor: float | np.ndarray = 1e-3,
    ) -> None:
        name = type(self).__name__
        params = dict(
            epsilon=leaf_parameter(name, "rest_fraction", rest_fraction, minimum=0.0, strict=True),
            alpha=leaf_parameter(name, "gain", gain, minimum=0.0),
            eta=leaf_parameter(name, "damping", damping, minimum=0.0),
            s_min=leaf_parameter(name, "distance_floor", distance_floor, minimum=0.0, strict=True),
        )
        self.has_cutoff = influence_radius is not None
        if self.has_cutoff:
            params["r_w"] = leaf_parameter(
                name, "influence_radius", influence_radius, minimum=0.0, strict=True
            )
        self._set_params(**params)

    def vanishes_beyond(self) -> float | np.ndarray | None:
        """``r_w`` with a cut-off (``w = 0`` and ``w′ = 0`` beyond it, so ``f = 0``,
        ``M = 0`` exactly), else ``None`` (:meth:`LeafRmp.vanishes_beyond`)."""
        if not self.has_cutoff:
            return None
        r_w = self._params["r_w"]
        return float(r_w) if r_w.ndim == 0 else r_w

    def _terms(self, s, sd, p):
        """``(w, w′, u, u′, ∂ₛΦ)`` of the class docstring at real ``s ≥ s_min``."""
        if self.has_cutoff:  # c(s) = (1 − s/r_w)₊ and c′(s)
            c = np.maximum(1.0 - s / p["r_w"], 0.0)
            dc = np.where(c > 0, -1.0 / p["r_w"], 0.0)
        else:
            c, dc = 1.0, 0.0
        w = c**2 / s**4
        dw = -4.0 * c**2 / s**5 + 2.0 * c * dc / s**4
        approach = np.minimum(sd, 0.0)
        u = p["epsilon"] + approach * sd
        du = 2.0 * approach
        return w, dw, u, du, p["alpha"] * w * dw  # ∂ₛΦ of Φ = ½ α w²

    def _potential(self, s, p):
        """``Φ = ½ α w²`` at real ``s ≥ s_min``."""
        return 0.5 * p["alpha"] * self._terms(s, np.zeros_like(s), p)[0] ** 2
