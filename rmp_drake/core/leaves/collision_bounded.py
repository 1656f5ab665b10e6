"""A non-degenerate collision GDS on a distance space ``s`` (docs/math.md §5.6).

Appendix D.3's collision RMP (:class:`~rmp_drake.core.leaves.collision.D3CollisionRmp`)
is degenerate as a controller: its weight ``w = (r_w − s)²/s`` and force grow like
``1/s``, while its metric ``w (u + ½ṡu′)`` is zero whenever ``ṡ ≥ 0``. A control point
that dips close and turns away leaves a huge force on a zero metric in the root, and
the closed loop's spectral radius near contact is far beyond what a fixed control
period can integrate.

:class:`CollisionRmp` keeps D.3's structure (a separable velocity-gated metric
``g = w(s) u(ṡ)`` with exact curvature terms, eqs. 12–16) and removes the degeneracy:

    w(s) = κ (1 − s/r_w)₊² / (1 + s/ℓ)              s ≥ 0  (D.3's weight, regularized)
    w(s) = κ (1 + w₁ s),  w₁ = −(2/r_w + 1/ℓ)       s < 0  (its tangent: C¹ at contact)
    u(ṡ) = ε + (1 − ε) γ(ṡ),   γ(ṡ) = 1 − exp(−ṡ²/(2σ²)) for ṡ < 0, else 0
    ∂ₛΦ(s) = −ε α w(s) (1 − s/r_w)₊                (a bounded repulsion)
    B(s, ṡ) = k_d γ(ṡ) (g + Ξ)                      (approach braking)

- The metric has the floor ``ε w(s)`` (``u ≥ ε``), so force and metric vanish together,
  at ``s = r_w``; at rest the leaf alone accelerates away with ``α (1 − s/r_w)``.
- Everything is bounded near contact: ``w(0) = κ`` instead of ``∞``; the curvature
  braking ``−ξ/m ≈ ½ (|w′|/w) ṡ²`` is ``½ṡ²/ℓ`` at contact instead of D.3's ``ṡ²/(2s)``.
  Below contact the weight continues along its tangent, so ``w``, ``w′``, the force and
  the metric are continuous at ``s = 0`` and finite for every finite input.
- The damping is part of the GDS (Proposition 1 takes any ``B ⪰ 0``): approaching at
  speed, the leaf brakes at ``≈ k_d |ṡ|``; moving away, ``γ = 0`` and it does not brake.
- Theorem 2 holds: ``g`` is ``d(s, ṡ) ≥ 0`` with ``ṡ ∂_ṡ d = κ w ṡ (1 − ε) γ′ ≥ 0``.

Curvature terms (eqs. 12–16): ``Ξ = ½ w ṡ u′``, ``ξ = ½ u w′ ṡ²``; natural form

    [ −∂ₛΦ − B ṡ − ξ,  g + Ξ ].

The potential has a closed form: with ``T(y) = −ln(1 − y) − y − y²/2 − y³/3``,

    Φ(s) = ε α κ ℓ (1 + ℓ/r_w)³ T((r_w − s)/(r_w + ℓ))                 0 ≤ s < r_w,

0 beyond ``r_w``, and below contact ``Φ(0) − εακ (s + (w₁ − 1/r_w) s²/2 − (w₁/r_w) s³/3)``.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
    checks_then_evaluates,
    take_parameters,
)
from rmp_drake.core.leaves.collision import log_series_tail
from rmp_drake.core.leaves.generic import (
    check_instance,
    check_state,
    common_batch_size,
    leaf_parameter,
)
from rmp_drake.core.rmp import Rmp


class CollisionRmp(LeafRmp):
    """Collision avoidance on a distance space with bounded force and metric (module doc).

    The default collision RMP of :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`: a GDS
    whose force and metric vanish together at ``r_w``, bounded and continuous through
    contact, with velocity-gated approach braking, so a fixed control period can
    integrate it (see docs/policies.md for the evidence).

    Args (paper symbol as the module docstring and docs/math.md §5.6 write them, unit):
        influence_radius: ``r_w > 0``; m: beyond it the leaf is exactly zero.
        contact_length: ``ℓ > 0``; m: regularizes D.3's ``1/s`` (eq. 17); the weight
            halves (times ``(1 − s/r_w)²``) at ``s = ℓ``.
        weight: ``κ = w(0) > 0``, the metric at contact; dimensionless (priority against
            the other leaves).
        rest_fraction: ``ε ∈ (0, 1]``, the gate's value at rest (``u = ε`` for ``ṡ ≥ 0``);
            dimensionless: the metric at rest is ``ε w(s)``.
        speed_scale: ``σ > 0`` of the velocity gate ``γ`` (eq. 18's gate); m/s.
        repulsion: ``α ≥ 0``; m/s²: the leaf alone accelerates away with
            ``α (1 − s/r_w)`` at rest.
        damping: ``k_d ≥ 0``, the approach braking rate (``B = k_d γ (g + Ξ)``); 1/s.

    Every parameter is a scalar (shared) or an array of shape ``(K,)`` (per instance).

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or out of range.
    """

    dim = 1

    def __init__(
        self,
        *,
        influence_radius: float | np.ndarray = 0.05,
        contact_length: float | np.ndarray = 0.01,
        weight: float | np.ndarray = 100.0,
        rest_fraction: float | np.ndarray = 0.1,
        speed_scale: float | np.ndarray = 0.1,
        repulsion: float | np.ndarray = 10.0,
        damping: float | np.ndarray = 50.0,
    ) -> None:
        name = type(self).__name__
        p = dict(
            r_w=leaf_parameter(
                name, "influence_radius", influence_radius, minimum=0.0, strict=True
            ),
            ell=leaf_parameter(name, "contact_length", contact_length, minimum=0.0, strict=True),
            kappa=leaf_parameter(name, "weight", weight, minimum=0.0, strict=True),
            epsilon=leaf_parameter(name, "rest_fraction", rest_fraction, minimum=0.0, strict=True),
            sigma=leaf_parameter(name, "speed_scale", speed_scale, minimum=0.0, strict=True),
            alpha=leaf_parameter(name, "repulsion", repulsion, minimum=0.0),
            damping=leaf_parameter(name, "damping", damping, minimum=0.0),
        )
        if np.any(p["epsilon"] > 1.0):
            raise ValueError(f"{name}: rest_fraction must be in (0, 1]; got {p['epsilon']}")
        self.batch_size = common_batch_size(name, {}, **p)
        self._params = p
        r_w, ell = p["r_w"], p["ell"]
        # Parameter expressions, computed once (the parameters are fixed).
        self._k = dict(
            w1=-(2.0 / r_w + 1.0 / ell),
            two_over_r_w=2.0 / r_w,
            two_sigma2=2.0 * p["sigma"] ** 2,
            sigma2=p["sigma"] ** 2,
            one_eps=1.0 - p["epsilon"],
            ea=p["epsilon"] * p["alpha"],
            eak=p["epsilon"] * p["alpha"] * p["kappa"],
            phi_scale=p["epsilon"] * p["alpha"] * p["kappa"] * ell * (1.0 + ell / r_w) ** 3,
        )

    # ---- the formula ---------------------------------------------------------------------
    def _formula(
        self, s: np.ndarray, sd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The leaf at real distances ``s`` and rates ``ṡ`` of shape ``(K,)``.

        The module docstring's ``w``, ``w′``, ``γ``, ``γ′`` with their branches as clamps:
        ``s`` clamped to ``[0, r_w]`` gives the weight outside contact and ``1 − s/r_w``
        for the repulsion, ``min(ṡ, 0)`` the gate and its slope (both 0 when not
        approaching); contact (``s < 0``) is patched in only when some instance is in it.

        Returns:
            ``(f, m, g, B)``: the natural form ``f = −∂ₛΦ − B ṡ − ξ``, ``m = g + Ξ``, and
            the GDS's metric ``g = w u`` and damping ``B = k_d γ (g + Ξ)``.
        """
        p, k = self._params, self._k
        r_w, kappa = p["r_w"], p["kappa"]
        s_pos = np.minimum(np.maximum(s, 0.0), r_w)
        c = 1.0 - s_pos / r_w  # = (1 − s/r_w)₊ outside contact: the repulsion's ramp too
        den = 1.0 + s_pos / p["ell"]
        w = kappa * c**2 / den
        dw = -kappa * c * (k["two_over_r_w"] + c / (p["ell"] * den)) / den
        reach = c
        contact = s < 0.0
        if contact.any():  # the tangent continuation below contact (module docstring)
            w = np.where(contact, kappa * (1.0 + k["w1"] * s), w)
            dw = np.where(contact, kappa * k["w1"], dw)
            reach = np.where(contact, 1.0 - s / r_w, c)
        approach = np.minimum(sd, 0.0)  # the gate acts only while approaching (ṡ < 0)
        e = np.exp(-(approach**2) / k["two_sigma2"])
        gamma = 1.0 - e
        dgamma = approach / k["sigma2"] * e
        u = p["epsilon"] + k["one_eps"] * gamma
        g = w * u
        Xi = 0.5 * w * sd * k["one_eps"] * dgamma  # eq. 12: ½ w ṡ u′ ≥ 0
        xi = 0.5 * u * dw * sd**2  # eq. 16: ½ u w′ ṡ²
        m = g + Xi
        dPhi = -k["ea"] * w * reach
        B = p["damping"] * gamma * m
        f = -dPhi - B * sd - xi
        return f, m, g, B

    def _potential(self, s: np.ndarray) -> np.ndarray:
        """``Φ(s)`` (module docstring) at real ``s``."""
        p, k = self._params, self._k
        r_w, ell = p["r_w"], p["ell"]
        s_c = np.minimum(np.maximum(s, 0.0), r_w)
        outer = k["phi_scale"] * log_series_tail((r_w - s_c) / (r_w + ell))
        t = np.minimum(s, 0.0)  # the part below contact
        w1 = k["w1"]
        below = -k["eak"] * (t + (w1 - 1.0 / r_w) * t**2 / 2.0 - (w1 / r_w) * t**3 / 3.0)
        return outer + below

    # ---- evaluation --------------------------------------------------------------------
    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−∂ₛΦ − Bṡ − ξ, g + Ξ]`` of the instances.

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
        return Rmp._trusted(f[:, None], m[:, None, None])

    def vanishes_beyond(self) -> float | np.ndarray:
        """``r_w``: at ``s ≥ r_w`` the weight, its slope and the repulsion's ramp are 0, so
        ``f = 0`` and ``M = 0`` exactly (:meth:`LeafRmp.vanishes_beyond`)."""
        r_w = self._params["r_w"]
        return float(r_w) if r_w.ndim == 0 else r_w

    def take(self, indices: np.ndarray) -> CollisionRmp:
        """The leaf on instances ``indices`` (:meth:`LeafRmp.take`); parameters unchecked
        (they were checked here)."""
        if self.batch_size is None:
            return self
        leaf = object.__new__(type(self))
        leaf.__dict__.update(self.__dict__)
        leaf._params = take_parameters(self._params, indices)
        leaf._k = take_parameters(self._k, indices)
        leaf.batch_size = len(indices)
        return leaf

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The Lyapunov function ``V = ½ g(s, ṡ) ṡ² + Φ(s)`` (Proposition 1), shape ``(K,)``.

        Args:
            x: Distances, shape ``(K, 1)``.
            xd: Distance rates, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        s, sd = x[:, 0], xd[:, 0]
        return 0.5 * self._formula(s, sd)[2] * sd**2 + self._potential(s)

    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as the GDS ``(G = w u, B = k_d γ (G + Ξ), Φ)``.

        The functions evaluate :meth:`_formula` (real-valued) on one instance.
        """
        check_instance(type(self).__name__, k, self.batch_size)
        leaf = self.take(np.array([k]))

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[2], (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[3], (1, 1))

        def Phi(x: np.ndarray) -> float:
            return float(leaf._potential(x[:1])[0])

        return GdsSpec(G=G, B=B, Phi=Phi)
