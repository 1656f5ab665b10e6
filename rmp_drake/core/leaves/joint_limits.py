"""Joint-limit RMPs: a velocity-dependent metric per joint (spec §5.4, eqs. 33, 39, Lemma 8).

Each instance is one joint; its task space is the joint coordinate ``q ∈ [l_l, l_u]``
itself (task map: the joint's row of the identity). With ``s = (q − l_l)/(l_u − l_l)``,
``d = 4 s (1 − s)`` and the velocity gates ``α_u = 1 − e_u``, ``α_l = 1 − e_l``,
``e_u = exp(−(q̇)₊²/(2σ²))``, ``e_l = exp(−min(q̇, 0)²/(2σ²))``, eq. 33 reads

    b = s (α_u d + 1 − α_u) + (1 − s)(α_l d + 1 − α_l)
      = d + (1 − 2s)² (s e_u + (1 − s) e_l)              (using 1 − d = (1 − 2s)²)

and ``a = b⁻²``. The second form has no cancellation and shows ``0 ≤ b ≤ 1``, ``b = 1``
at rest (``q̇ = 0``) and ``b → 0`` only at a limit while moving fast toward it
(``b = e_u`` at ``s = 1``). Two documented modifications keep everything finite:

- ``a = ((1 + ε)/(b + ε))²`` with ``ε = 1/(√a_max − 1)``: equal to ``b⁻²`` up to
  ``O(ε)`` relative, ``a = 1`` at rest, ``a ≤ a_max``; still ``∂a/∂b < 0``, so Lemma 8
  (``q̇ ∂a/∂q̇ ≥ 0``) is unchanged.
- ``s`` is clamped to ``[0, 1]``: beyond a limit the metric is that at the limit and
  ``∂a/∂q = 0`` (so ``ξ_A = 0``, a jump of the force at the limit); the potential keeps
  pulling toward ``q₀``. No smoother continuation exists: at ``s = 1`` moving back
  (``q̇ < 0``) ``∂b/∂s = 1 − e_l > 0``, so any C¹ continuation has
  ``∂b/∂q̇ ≈ −(s − 1) ∂e_l/∂q̇ < 0`` just past the limit, violating Lemma 8 there.

The metric is finite for finite speed (``a ≤ exp(q̇²/σ²)`` at a limit), so the leaf
alone slows a joint approaching a limit (to a few ``σ``) but does not stop it; its job
is to make the joint heavy in the tree (Lemma 7: it scales the columns of every task
Jacobian), the centring and damping terms do the rest.

GDS formulation (default). Eq. 39's force ``A(η_p(q₀ − q) − η_d q̇) − ξ_A`` is not a GDS:
the potential term is multiplied by the velocity-dependent ``A``. This leaf uses the GDS

    G = A = λ a(q, q̇),   Φ = ½ λ η_p (q − q₀)²,   B = λ η_d a(q, q̇) ⪰ 0

with natural form ``[λ η_p (q₀ − q) − λ η_d a q̇ − ξ_A, A + Ξ_A]``,
``ξ_A = ½ λ ∂a/∂q q̇²``, ``Ξ_A = ½ λ q̇ ∂a/∂q̇ ≥ 0``. It differs from eq. 39 only in the
potential gain, ``λ η_p = A(q, 0) η_p`` (the metric at rest) instead of ``A(q, q̇) η_p``:
the damping and curvature terms are eq. 39's. Eq. 39 adds the force
``λ η_p (q₀ − q)(a − 1)``, whose power ``q̇ λ η_p (q₀ − q)(a − 1)`` is positive when the
joint moves from the centre side toward a limit, so eq. 39 can raise
``V = ½ A q̇² + Φ``; the GDS form has ``V̇ = −B q̇² ≤ 0`` (Proposition 1).
``literal_eq39=True`` gives eq. 39's force (then :meth:`JointLimitRmp.gds` raises).

Position barrier (docs/math.md §5.4). Eq. 33's metric is 1 at rest wherever the joint
is, so the leaf above resists only *motion* toward a limit: a static pull (an attractor
whose target needs the joint past its limit) creeps through it. The default leaf adds a
velocity-free barrier on the distances ``d_l = q − l_l``, ``d_u = l_u − q`` with the
ramps ``c_l = (1 − d_l/ℓ_b)₊``, ``c_u = (1 − d_u/ℓ_b)₊`` (non-zero only within ``ℓ_b`` of
a limit, growing past it):

    Φ_b = F_b ℓ_b (c_l³ + c_u³)/3       (force  F_b (c_l² − c_u²), toward the inside)
    G_b = μ_b (c_l² + c_u²)             (ξ_b = ½ G_b′ q̇²,  Ξ_b = 0)
    B_b = d_b (c_l + c_u)               (damps the barrier's spring; any B ⪰ 0 is a GDS)

so the GDS is ``(λa + G_b, Φ + Φ_b, η_d λ a + B_b)``: still velocity-dependent only
through eq. 33 (Lemma 8 and Theorem 2 unchanged; ``G_b`` is Theorem 2's ``R(x)``).
``F_b`` is the largest generalized force the joint resists at its limit; the barrier
holds the joint inside while the other leaves' pull on it is below ``F_b``.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import GdsSpec, LeafRmp
from rmp_drake.core.leaves.generic import (
    check_instance,
    check_state,
    common_batch_size,
    instance_value,
    leaf_parameter,
)
from rmp_drake.core.rmp import Rmp


def _unit_interval(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``s = (q − l_l)/(l_u − l_l)`` clamped to ``[0, 1]``, complex-safe."""
    s = (q - lower) / (upper - lower)
    return np.where(np.real(s) < 0, 0.0, np.where(np.real(s) > 1, 1.0, s))


def _gates(qd: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``e_u = 1 − α_u`` and ``e_l = 1 − α_l`` of eq. 33, complex-safe."""
    up = np.where(np.real(qd) > 0, qd, 0.0)
    down = np.where(np.real(qd) < 0, qd, 0.0)
    return np.exp(-(up**2) / (2.0 * sigma**2)), np.exp(-(down**2) / (2.0 * sigma**2))


def _b(s: np.ndarray, e_u: np.ndarray, e_l: np.ndarray) -> np.ndarray:
    """Eq. 33 as ``b = d + (1 − 2s)² (s e_u + (1 − s) e_l)``."""
    return 4.0 * s * (1.0 - s) + (1.0 - 2.0 * s) ** 2 * (s * e_u + (1.0 - s) * e_l)


class JointLimitRmp(LeafRmp):
    """Joint-limit avoidance, one instance per joint (eqs. 33, 39; Lemma 8).

    Metric ``A = λ a(q, q̇)`` with ``a`` from eq. 33 (softened, see the module
    docstring): 1 at rest or mid-range, growing when the joint nears a limit **and**
    moves toward it. The policy pulls toward ``q₀`` and damps, as the GDS
    ``(A, Φ = ½ λ η_p (q − q₀)², B = η_d A)``:

        f = λ η_p (q₀ − q) − λ η_d a q̇ − ξ_A,     M = A + Ξ_A

    whose resolved acceleration is ``(η_p(q₀ − q) − η_d a q̇ − ξ_A/λ)/(a + Ξ_A/λ)``:
    eq. 39 with the potential gain taken at rest (module docstring).

    Args:
        lower: Lower limit ``l_l`` [rad or m].
        upper: Upper limit ``l_u > l_l`` [rad or m].
        q0: Rest/centre position in ``[l_l, l_u]``; default the mid-range.
        sigma: Velocity-gate width ``σ > 0`` [rad/s]: the metric reacts to approach
            speeds of a few ``σ`` (``a = exp(q̇²/σ²)`` at a limit before softening).
        eta_p: Centring gain ``η_p ≥ 0`` [1/s²].
        eta_d: Damping gain ``η_d ≥ 0`` [1/s].
        lam: Metric scale ``λ > 0`` (priority relative to other leaves).
        a_max: Cap of ``a`` (``> 1``), the metric's value at ``b = 0``.
        literal_eq39: Use eq. 39's force ``A(η_p(q₀ − q) − η_d q̇) − ξ_A`` instead of the
            GDS force (not a GDS: no :meth:`gds`, no Proposition 1).
        barrier_length: Barrier width ``ℓ_b > 0`` [rad or m] next to each limit (module
            docstring); default ``min(0.2, range/4)``.
        barrier_force: Barrier force ``F_b ≥ 0`` at a limit (generalized-force units of
            the tree: metric × acceleration); 0 disables the barrier.
        barrier_metric: Barrier metric ``μ_b ≥ 0`` at a limit (makes the joint heavy there).
        barrier_damping: Barrier damping ``d_b ≥ 0`` at a limit [force·s/rad]: the barrier
            is a spring of stiffness ``2F_b c/ℓ_b``; ``d_b ≈ 2√(2F_b m/ℓ_b)`` damps it
            critically near the limit for a joint of metric ``m``.

    Every numeric parameter is a scalar (shared) or an array of shape ``(K,)`` (per joint).

    Raises:
        ValueError: naming the parameter if it is non-finite, mis-shaped or out of range
            (``upper ≤ lower``, ``q0`` outside the limits, negative gains, ...).
    """

    dim = 1

    def __init__(
        self,
        lower: float | np.ndarray,
        upper: float | np.ndarray,
        q0: float | np.ndarray | None = None,
        sigma: float | np.ndarray = 0.1,
        eta_p: float | np.ndarray = 1.0,
        eta_d: float | np.ndarray = 2.0,
        lam: float | np.ndarray = 1.0,
        a_max: float | np.ndarray = 1e6,
        literal_eq39: bool = False,
        barrier_length: float | np.ndarray | None = None,
        barrier_force: float | np.ndarray = 0.0,
        barrier_metric: float | np.ndarray = 0.0,
        barrier_damping: float | np.ndarray = 0.0,
    ) -> None:
        name = type(self).__name__
        lower = leaf_parameter(name, "lower", lower)
        upper = leaf_parameter(name, "upper", upper)
        common_batch_size(name, {}, lower=lower, upper=upper)
        q0 = 0.5 * (lower + upper) if q0 is None else leaf_parameter(name, "q0", q0)
        a_max = leaf_parameter(name, "a_max", a_max, minimum=1.0, strict=True)
        self._params = dict(
            lower=lower,
            upper=upper,
            q0=q0,
            sigma=leaf_parameter(name, "sigma", sigma, minimum=0.0, strict=True),
            eta_p=leaf_parameter(name, "eta_p", eta_p, minimum=0.0),
            eta_d=leaf_parameter(name, "eta_d", eta_d, minimum=0.0),
            lam=leaf_parameter(name, "lam", lam, minimum=0.0, strict=True),
            eps=1.0 / (np.sqrt(a_max) - 1.0),
            barrier_length=(
                np.minimum(0.2, 0.25 * (upper - lower))
                if barrier_length is None
                else leaf_parameter(
                    name, "barrier_length", barrier_length, minimum=0.0, strict=True
                )
            ),
            barrier_force=leaf_parameter(name, "barrier_force", barrier_force, minimum=0.0),
            barrier_metric=leaf_parameter(name, "barrier_metric", barrier_metric, minimum=0.0),
            barrier_damping=leaf_parameter(name, "barrier_damping", barrier_damping, minimum=0.0),
        )
        self.batch_size = common_batch_size(name, {}, **self._params)
        if np.any(upper <= lower):
            raise ValueError(f"{name}: upper must be > lower; got lower={lower}, upper={upper}")
        if np.any(q0 < lower) or np.any(q0 > upper):
            raise ValueError(f"{name}: q0 must lie within [lower, upper]; got q0={q0}")
        self.literal_eq39 = bool(literal_eq39)
        self._has_barrier = any(
            bool(np.any(self._params[n] > 0))
            for n in ("barrier_force", "barrier_metric", "barrier_damping")
        )

    @staticmethod
    def _metric(q, qd, p):
        """``a(q, q̇) = ((1 + ε)/(b + ε))²``, complex-safe."""
        b = _b(_unit_interval(q, p["lower"], p["upper"]), *_gates(qd, p["sigma"]))
        return ((1.0 + p["eps"]) / (b + p["eps"])) ** 2

    @staticmethod
    def _ramps(q, p):
        """The barrier ramps ``(c_l, c_u)`` (module docstring), complex-safe."""
        ell = p["barrier_length"]
        c_l = 1.0 - (q - p["lower"]) / ell
        c_u = 1.0 - (p["upper"] - q) / ell
        return np.where(np.real(c_l) > 0, c_l, 0.0), np.where(np.real(c_u) > 0, c_u, 0.0)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs of the joints.

        Args:
            x: Joint positions ``q``, shape ``(K, 1)``.
            xd: Joint velocities ``q̇``, shape ``(K, 1)``.

        Returns:
            ``K`` RMPs ``[f, A + Ξ_A]`` with ``f`` per the class docstring.

        Raises:
            ValueError: on non-finite or mis-shaped input.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        p = self._params
        k = self._constants()  # parameter expressions, computed once (same values)
        q, qd = x[:, 0], xd[:, 0]
        lam, eps = p["lam"], p["eps"]
        # _unit_interval, _gates and _b inlined (the same operations, shared terms once).
        s = (q - p["lower"]) / k["span"]
        s = np.where(s < 0, 0.0, np.where(s > 1, 1.0, s))
        ds_dq = np.where((q < p["lower"]) | (q > p["upper"]), 0.0, k["inv_span"])
        up, down = np.where(qd > 0, qd, 0.0), np.where(qd < 0, qd, 0.0)
        e_u = np.exp(-(up**2) / k["two_sigma2"])
        e_l = np.exp(-(down**2) / k["two_sigma2"])
        one_s = 1.0 - s
        c = 1.0 - 2.0 * s
        c2 = c**2
        b = 4.0 * s * one_s + c2 * (s * e_u + one_s * e_l)  # eq. 33
        b_eps = b + eps
        a = (k["one_eps"] / b_eps) ** 2
        da_db = -2.0 * a / b_eps
        # ∂b/∂q̇ = (1 − 2s)² (s ∂e_u/∂q̇ + (1 − s) ∂e_l/∂q̇), ∂e/∂q̇ = −(q̇/σ²) e on its side.
        neg_qd_s2 = -qd / k["sigma2"]
        de_u = np.where(qd > 0, neg_qd_s2 * e_u, 0.0)
        de_l = np.where(qd < 0, neg_qd_s2 * e_l, 0.0)
        db_dqd = c2 * (s * de_u + one_s * de_l)  # q̇ ∂b/∂q̇ ≤ 0
        db_ds = 4.0 * c * (1.0 - s * e_u - one_s * e_l) + c2 * (e_u - e_l)
        Xi = k["half_lam"] * qd * da_db * db_dqd  # Ξ_A = ½ λ q̇ ∂a/∂q̇ ≥ 0 (Lemma 8)
        xi = k["half_lam"] * qd**2 * da_db * db_ds * ds_dq  # ξ_A = ½ λ ∂a/∂q q̇² (eq. 39)
        A = lam * a
        if self.literal_eq39:
            f = A * (p["eta_p"] * (p["q0"] - q) - p["eta_d"] * qd) - xi  # eq. 39 · A
        else:
            f = k["lam_eta_p"] * (p["q0"] - q) - p["eta_d"] * A * qd - xi
        if self._has_barrier:
            c_l, c_u = self._ramps(q, p)
            G_b = p["barrier_metric"] * (c_l**2 + c_u**2)
            dG_b = k["two_mu_over_ell"] * (c_u - c_l)
            # Force toward the inside, damping and curvature ξ_b = ½ G_b′ q̇² (velocity-free).
            B_b = p["barrier_damping"] * (c_l + c_u)
            f = f + p["barrier_force"] * (c_l**2 - c_u**2) - B_b * qd
            f = f - 0.5 * dG_b * qd**2
            A = A + G_b
        return Rmp._trusted(f[:, None], (A + Xi)[:, None, None])  # float (K, 1), (K, 1, 1)

    def _constants(self) -> dict[str, np.ndarray]:
        """Parameter expressions of :meth:`__call__`, computed once (parameters are fixed)."""
        cached = self.__dict__.get("_constants_cache")
        if cached is None:
            p = self._params
            span = p["upper"] - p["lower"]
            cached = self._constants_cache = {
                "span": span,
                "inv_span": 1.0 / span,
                "sigma2": p["sigma"] ** 2,
                "two_sigma2": 2.0 * p["sigma"] ** 2,
                "one_eps": 1.0 + p["eps"],
                "half_lam": 0.5 * p["lam"],
                "lam_eta_p": p["lam"] * p["eta_p"],
                "two_mu_over_ell": 2.0 * p["barrier_metric"] / p["barrier_length"],
            }
        return cached

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``V = ½ A(q, q̇) q̇² + ½ λ η_p (q − q₀)²`` (Proposition 1), shape ``(K,)``.

        Args:
            x: Joint positions, shape ``(K, 1)``.
            xd: Joint velocities, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        p = self._params
        q, qd = x[:, 0], xd[:, 0]
        return 0.5 * self._G(q, qd, p) * qd**2 + self._Phi(q, p)

    def _G(self, q, qd, p):
        """The GDS metric ``λ a(q, q̇) + G_b(q)``, complex-safe."""
        c_l, c_u = self._ramps(q, p)
        return p["lam"] * self._metric(q, qd, p) + p["barrier_metric"] * (c_l**2 + c_u**2)

    def _Phi(self, q, p):
        """The GDS potential ``½ λ η_p (q − q₀)² + Φ_b(q)``, complex-safe."""
        c_l, c_u = self._ramps(q, p)
        barrier = p["barrier_force"] * p["barrier_length"] * (c_l**3 + c_u**3) / 3.0
        return 0.5 * p["lam"] * p["eta_p"] * (q - p["q0"]) ** 2 + barrier

    def gds(self, k: int = 0) -> GdsSpec:
        """Joint ``k`` as the GDS ``(λa + G_b, η_d λa + B_b, ½λη_p(q − q₀)² + Φ_b)``.

        Raises:
            NotImplementedError: with ``literal_eq39=True`` (eq. 39 is not a GDS).
            ValueError: if ``k`` is out of range.
        """
        if self.literal_eq39:
            raise NotImplementedError(
                "JointLimitRmp(literal_eq39=True) is not a GDS: its potential force is "
                "scaled by the velocity-dependent metric (see the module docstring)"
            )
        check_instance(type(self).__name__, k, self.batch_size)
        p = {name: instance_value(value, k) for name, value in self._params.items()}

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(self._G(x[0], xd[0], p), (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            q, qd = np.real(x[0]), np.real(xd[0])
            c_l, c_u = self._ramps(q, p)
            B_A = p["eta_d"] * p["lam"] * self._metric(q, qd, p)
            return np.reshape(B_A + p["barrier_damping"] * (c_l + c_u), (1, 1))

        def Phi(x: np.ndarray) -> np.ndarray:
            return self._Phi(x[0], p)

        return GdsSpec(G=G, B=B, Phi=Phi)
