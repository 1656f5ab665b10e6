"""Joint-velocity limits as a GDS on each joint coordinate (docs/math.md §5.7).

Each instance is one joint with speed limit ``v_max``; its task space is the joint
coordinate ``q`` (task map: the joint's row of the identity), and the leaf acts only
through ``q̇``. With the onset fraction ``r₀ ∈ [0, 1)`` and the normalized excess speed

    ρ(q̇) = (|q̇|/v_max − r₀)₊ / (1 − r₀)           (0 below r₀ v_max, 1 at v_max)

the GDS is

    G(q̇) = λ ρ²,    Φ = 0,    B(q̇) = k_v (G + Ξ) (|q̇| − r₀ v_max)₊ / |q̇|

so that, with ``Ξ = ½ q̇ ∂G/∂q̇ = λ ρ |q̇| / ((1 − r₀) v_max) ≥ 0`` and ``ξ = 0`` (``G``
does not depend on ``q``), the natural form is

    [ −k_v (G + Ξ) (|q̇| − r₀ v_max)₊ sign q̇,   G + Ξ ]

- Alone, the leaf brakes the excess speed at the rate ``k_v``: ``q̈ = −k_v (|q̇| − r₀
  v_max)₊ sign q̇``; below ``r₀ v_max`` it is exactly zero (force and metric).
- In a tree its metric makes a fast joint heavy (``G + Ξ = λ (ρ² + ρ|q̇|/((1−r₀)v_max))``,
  ``≈ λ (1 + 1/(1 − r₀))`` at the limit), so the other leaves cannot accelerate it further.
- Theorem 2: ``G = d(q̇)`` with ``q̇ ∂d/∂q̇ = 2Ξ ≥ 0``; Proposition 1: ``V = ½ G q̇²``,
  ``V̇ = −q̇ B q̇ ≤ 0``. Everything is C¹ in ``q̇`` and finite for finite input.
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


class VelocityLimitRmp(LeafRmp):
    """Keeps each joint's speed within ``v_max`` (module docstring), one instance per joint.

    Args (symbols of the module docstring and docs/math.md §5.7, unit):
        v_max: ``v_max > 0``, the speed limit; rad/s (or m/s).
        onset: ``r₀ ∈ [0, 1)``, the fraction of ``v_max`` where the leaf starts acting;
            dimensionless.
        weight: ``λ > 0``, the metric scale (the metric is ``λ ρ²``, ``ρ = 1`` at
            ``v_max``); dimensionless.
        damping: ``k_v ≥ 0``, the braking rate of the excess speed; 1/s.

    Every parameter is a scalar (shared) or an array of shape ``(K,)`` (per joint).

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or out of range.
    """

    dim = 1

    def __init__(
        self,
        v_max: float | np.ndarray,
        *,
        onset: float | np.ndarray = 0.8,
        weight: float | np.ndarray = 10.0,
        damping: float | np.ndarray = 50.0,
    ) -> None:
        name = type(self).__name__
        p = dict(
            v_max=leaf_parameter(name, "v_max", v_max, minimum=0.0, strict=True),
            onset=leaf_parameter(name, "onset", onset, minimum=0.0),
            lam=leaf_parameter(name, "weight", weight, minimum=0.0, strict=True),
            damping=leaf_parameter(name, "damping", damping, minimum=0.0),
        )
        if np.any(p["onset"] >= 1.0):
            raise ValueError(f"{name}: onset must be in [0, 1); got {p['onset']}")
        self.batch_size = common_batch_size(name, {}, **p)
        self._params = p
        # Parameter expressions, computed once (the parameters are fixed).
        self._k = dict(
            v_on=p["onset"] * p["v_max"],
            inv_span=1.0 / ((1.0 - p["onset"]) * p["v_max"]),
        )

    def take(self, indices: np.ndarray) -> VelocityLimitRmp:
        """The leaf on joints ``indices`` (:meth:`LeafRmp.take`); parameters unchecked
        (they were checked here)."""
        if self.batch_size is None:
            return self
        leaf = object.__new__(type(self))
        leaf.__dict__.update(self.__dict__)
        leaf.__dict__.pop("_zero_rmp", None)
        leaf._params = take_parameters(self._params, indices)
        leaf._k = take_parameters(self._k, indices)
        leaf.batch_size = len(indices)
        return leaf

    def _formula(self, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The leaf at real joint velocities ``q̇`` of shape ``(K,)`` (module docstring).

        Returns:
            ``(f, m, G, B)``: the natural form ``f = −B q̇``, ``m = G + Ξ``, and the GDS's
            metric ``G = λ ρ²`` and damping ``B = k_v (G + Ξ)(|q̇| − r₀ v_max)₊/|q̇|``
            (``0`` at ``q̇ = 0``, where ``ρ = 0``).
        """
        p, k = self._params, self._k
        speed = np.abs(qd)
        excess_pos = np.maximum(speed - k["v_on"], 0.0)
        rho = excess_pos * k["inv_span"]  # ρ(q̇) of the module docstring
        G = p["lam"] * rho**2
        Xi = p["lam"] * rho * speed * k["inv_span"]  # ½ q̇ ∂G/∂q̇ ≥ 0
        m = G + Xi
        braking = p["damping"] * m * excess_pos  # B |q̇|
        f = -braking * np.sign(qd)
        B = braking / np.where(speed > 0.0, speed, 1.0)
        return f, m, G, B

    @checks_then_evaluates
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs of the joints.

        Args:
            x: Joint positions, shape ``(K, 1)`` (unused but checked).
            xd: Joint velocities ``q̇``, shape ``(K, 1)``.

        Returns:
            ``K`` RMPs ``[−k_v (G + Ξ)(|q̇| − r₀ v_max)₊ sign q̇, G + Ξ]``.

        Raises:
            ValueError: on non-finite or mis-shaped input.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, 1)`` float inputs (no checks).

        Below the onset speed on every joint (the usual case) the RMPs are exactly zero
        and shared zero arrays are returned.
        """
        qd = xd[:, 0]
        if not (np.abs(qd) > self._k["v_on"]).any():
            return self._zeros(qd.shape[0])
        f, m, _, _ = self._formula(qd)
        return Rmp._trusted(f[:, None], m[:, None, None])

    def _zeros(self, K: int) -> Rmp:
        """The zero RMPs of ``K`` joints, read-only and shared between calls."""
        cached = self.__dict__.get("_zero_rmp")
        if cached is None or cached.f.shape[0] != K:
            f, M = np.zeros((K, 1)), np.zeros((K, 1, 1))
            f.flags.writeable = M.flags.writeable = False
            cached = self._zero_rmp = Rmp._trusted(f, M)
        return cached

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``V = ½ G(q̇) q̇²`` (Proposition 1 with ``Φ = 0``), shape ``(K,)``."""
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        return 0.5 * self._formula(xd[:, 0])[2] * xd[:, 0] ** 2

    def gds(self, k: int = 0) -> GdsSpec:
        """Joint ``k`` as the GDS ``(G = λρ², B, Φ = 0)``; the functions evaluate
        :meth:`_formula` (real-valued) on one joint."""
        check_instance(type(self).__name__, k, self.batch_size)
        leaf = self.take(np.array([k]))

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(xd[:1])[2], (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(xd[:1])[3], (1, 1))

        return GdsSpec(G=G, B=B, Phi=lambda x: 0.0 * x[0])
