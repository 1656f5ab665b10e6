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
    instance_value,
    leaf_parameter,
)
from rmp_drake.core.rmp import Rmp

# Complex-safe elementwise helpers (the GDS functions are differentiated by complex step,
# so branches test the real part and keep the complex value where it is not clamped).


def _positive_part(v: np.ndarray) -> np.ndarray:
    """``(v)₊ = max(v, 0)``, complex-safe."""
    return np.where(np.real(v) > 0, v, 0.0)


def _negative_part(v: np.ndarray) -> np.ndarray:
    """``min(v, 0)``, complex-safe."""
    return np.where(np.real(v) < 0, v, 0.0)


def _clamp_below(s: np.ndarray, s_min: np.ndarray) -> np.ndarray:
    """``max(s, s_min)``, complex-safe (the derivative is 0 where clamped)."""
    return np.where(np.real(s) < s_min, s_min, s)


def log_series_tail(y: np.ndarray, neg_log_1my: np.ndarray | None = None) -> np.ndarray:
    """``T(y) = −ln(1 − y) − y − y²/2 − y³/3 = Σ_{n≥4} yⁿ/n`` for ``0 ≤ y < 1``, complex-safe.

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
        neg_log_1my = -np.log(1.0 - y) if np.iscomplexobj(y) else -np.log1p(-y)
    closed = neg_log_1my - y - y**2 / 2.0 - y**3 / 3.0
    return np.where(np.real(y) < 0.25, y**4 * series, closed)


class _SeparableDistanceRmp(LeafRmp):
    """Shared evaluation of a 1-D GDS ``g = w(s) u(ṡ)``, ``B = η g``, ``Φ(s)``.

    Subclasses provide, for parameters ``p`` (a dict of arrays broadcastable with
    ``s``), the weight ``w`` and slope ``w′`` on ``s ≥ s_min``, the gate ``u`` and slope
    ``u′``, and the potential ``Φ`` and slope ``∂ₛΦ`` on ``s ≥ s_min``. ``w``, ``u`` and
    ``Φ`` must be complex-safe (they define :meth:`gds`).
    """

    dim = 1
    _params: dict[str, np.ndarray]

    def _weight(self, s, p):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def _weight_slope(self, s, p):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def _gate(self, sd, p):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def _gate_slope(self, sd, p):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def _potential(self, s, p):  # pragma: no cover - abstract hook
        raise NotImplementedError

    def _potential_slope(self, s, p):  # pragma: no cover - abstract hook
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

    def _instance_params(self, k: int) -> dict[str, np.ndarray]:
        check_instance(type(self).__name__, k, self.batch_size)
        return {name: instance_value(value, k) for name, value in self._params.items()}

    def _continued_potential(self, s, p):
        """``Φ`` continued linearly below ``s_min`` (module docstring), complex-safe."""
        s_c = _clamp_below(s, p["s_min"])
        return self._potential(s_c, p) + self._potential_slope(p["s_min"], p) * (s - s_c)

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
        p = self._params
        s, sd = x[:, 0], xd[:, 0]
        inside = s < p["s_min"]
        s_c = np.where(inside, p["s_min"], s)
        w, dw, u, du, dPhi = self._terms(s_c, sd, p)
        dw = np.where(inside, 0.0, dw)  # frozen metric below s_min
        g = w * u
        Xi = 0.5 * w * sd * du  # eq. 12: Ξ = ½ w ṡ u′ ≥ 0
        xi = 0.5 * u * dw * sd**2  # eq. 16: ξ = ½ u w′ ṡ²
        f = -dPhi - p["eta"] * g * sd - xi
        return Rmp._trusted(f[:, None], (g + Xi)[:, None, None])  # float (K, 1), (K, 1, 1)

    def _terms(self, s, sd, p):
        """``(w, w′, u, u′, ∂ₛΦ)`` at real ``s ≥ s_min`` and ``ṡ`` (a subclass may fuse them)."""
        return (
            self._weight(s, p),
            self._weight_slope(s, p),
            self._gate(sd, p),
            self._gate_slope(sd, p),
            self._potential_slope(s, p),
        )

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The Lyapunov function ``V = ½ g(s, ṡ) ṡ² + Φ(s)`` (Proposition 1), shape ``(K,)``.

        Args:
            x: Distances, shape ``(K, 1)``.
            xd: Distance rates, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        p = self._params
        s, sd = x[:, 0], xd[:, 0]
        g = self._weight(_clamp_below(s, p["s_min"]), p) * self._gate(sd, p)
        return 0.5 * g * sd**2 + self._continued_potential(s, p)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``G = w(max(s, s_min)) u(ṡ)``, ``B = η G``, ``Φ``.

        ``Φ`` is the continued potential of the module docstring; all functions are
        complex-safe.
        """
        p = self._instance_params(k)

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            w = self._weight(_clamp_below(x[0], p["s_min"]), p)
            return np.reshape(w * self._gate(xd[0], p), (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return p["eta"] * G(x, xd)

        def Phi(x: np.ndarray) -> np.ndarray:
            return self._continued_potential(x[0], p)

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

    def _weight(self, s, p):
        return _positive_part(p["r_w"] - s) ** 2 / s  # eq. 17

    def _terms(self, s, sd, p):
        # The hooks' expressions below for real inputs, with their shared terms formed
        # once (r_w − s and its positive part, ṡ², ṡ²/(2σ²)): the same operations.
        r_w = p["r_w"]
        k = self._constants(p)
        d = r_w - s
        d_pos = np.where(d > 0, d, 0.0)
        w = d_pos**2 / s
        dw = np.where(s < r_w, -d * (r_w + s) / s**2, 0.0)
        arg = -(sd**2) / k["two_sigma2"]
        u = np.where(sd < 0, -np.expm1(arg), 0.0)
        du = np.where(sd < 0, sd / k["sigma2"] * np.exp(arg), 0.0)
        dPhi = k["neg_alpha"] * d_pos**3 / (r_w * s)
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

    def _weight_slope(self, s, p):
        # w′ = 1 − r_w²/s² (eq. 17), factored so that it keeps its digits near r_w.
        r_w = p["r_w"]
        return np.where(s < r_w, -(r_w - s) * (r_w + s) / s**2, 0.0)

    def _gate(self, sd, p):
        return np.where(np.real(sd) < 0, -np.expm1(-(sd**2) / (2.0 * p["sigma"] ** 2)), 0.0)

    def _gate_slope(self, sd, p):
        sigma2 = p["sigma"] ** 2
        return np.where(sd < 0, sd / sigma2 * np.exp(-(sd**2) / (2.0 * sigma2)), 0.0)

    def _potential_slope(self, s, p):
        # ∂ₛΦ = w ∂ₛΦ̃ with ∂ₛΦ̃ = −α (1 − s/r_w)₊.
        return -p["alpha"] * _positive_part(p["r_w"] - s) ** 3 / (p["r_w"] * s)

    def _potential(self, s, p):
        r_w = p["r_w"]
        s_r = np.where(np.real(s) < r_w, s, r_w)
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

    def _cutoff(self, s, p):
        """``c(s) = (1 − s/r_w)₊`` and ``c′(s)`` (``1, 0`` without a cut-off)."""
        if not self.has_cutoff:
            return 1.0, 0.0
        c = _positive_part(1.0 - s / p["r_w"])
        return c, np.where(np.real(c) > 0, -1.0 / p["r_w"], 0.0)

    def _weight(self, s, p):
        c, _ = self._cutoff(s, p)
        return c**2 / s**4

    def _weight_slope(self, s, p):
        c, dc = self._cutoff(s, p)
        return -4.0 * c**2 / s**5 + 2.0 * c * dc / s**4

    def _gate(self, sd, p):
        return p["epsilon"] + _negative_part(sd) * sd

    def _gate_slope(self, sd, p):
        return 2.0 * _negative_part(sd)

    def _potential(self, s, p):
        return 0.5 * p["alpha"] * self._weight(s, p) ** 2

    def _potential_slope(self, s, p):
        return p["alpha"] * self._weight(s, p) * self._weight_slope(s, p)
