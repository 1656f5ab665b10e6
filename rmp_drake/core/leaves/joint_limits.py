"""Joint-limit RMPs: a velocity-dependent metric per joint (docs/math.md §5.4; eqs. 33, 39).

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

from itertools import repeat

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

#: :class:`JointLimitRmp` evaluates up to this many joints one at a time in float arithmetic,
#: more in numpy: numpy's per-call cost dominates for a few joints (sims/bench_leaves.py).
SCALAR_MAX_INSTANCES = 20
#: A float (one joint) or an array (every joint), for the formula's arguments.
_Scalars = float | np.ndarray
#: The per-joint parameters and constants :func:`_joint_limit_formula` reads, in the order
#: it unpacks them.
_FORMULA_KEYS = (
    "lower",
    "span",
    "inv_span",
    "upper",
    "eps",
    "one_eps",
    "sigma2",
    "half_lam",
    "lam",
    "eta_p",
    "q0",
    "eta_d",
    "lam_eta_p",
    "barrier_length",
    "barrier_force",
    "barrier_damping",
    "two_mu_over_ell",
    "barrier_metric",
)


def _barrier_ramps(q: _Scalars, lower: _Scalars, upper: _Scalars, ell: _Scalars) -> tuple:
    """The barrier ramps ``c_l = (1 − (q − l_l)/ℓ_b)₊``, ``c_u = (1 − (l_u − q)/ℓ_b)₊``.

    Floats or arrays: the positive part is a product with the comparison (0 or 1).
    """
    c_l = 1.0 - (q - lower) / ell
    c_u = 1.0 - (upper - q) / ell
    return (c_l > 0.0) * c_l, (c_u > 0.0) * c_u


def _joint_limit_formula(
    q: _Scalars,
    qd: _Scalars,
    e: _Scalars,
    k: tuple,
    literal: bool,
    barrier: bool,
    barrier_damping: bool,
) -> tuple:
    """The joint-limit leaf (module docstring) at joint positions ``q`` and velocities ``q̇``.

    The same expressions evaluate one joint on floats or all joints on numpy arrays (the
    branches are products with comparisons, 0 or 1), so both give the same bits.

    Args:
        q: Joint position(s).
        qd: Joint velocity(ies).
        e: ``exp(−q̇²/2σ²)``, the gates' exponential (numpy's, for every joint at once).
        k: The parameters and constants in :data:`_FORMULA_KEYS` order (floats of one joint,
            or arrays broadcasting with ``q``).
        literal: Eq. 39's force instead of the GDS force.
        barrier: Whether the position barrier is on (any of its parameters ``> 0``).
        barrier_damping: Whether the barrier damping is on.

    Returns:
        ``(f, m, G, B)``: the natural form ``f``, ``m = A + Ξ_A`` and the GDS's metric
        ``G = λa + G_b`` and damping ``B = η_d λa + B_b`` (with ``literal``, ``B`` is the
        GDS form's: eq. 39's force is not a GDS).
    """
    (
        lower,
        span,
        inv_span,
        upper,
        eps,
        one_eps,
        sigma2,
        half_lam,
        lam,
        eta_p,
        q0,
        eta_d,
        lam_eta_p,
        ell,
        barrier_force,
        barrier_damping_d,
        two_mu_over_ell,
        barrier_metric,
    ) = k
    v = (q - lower) / span
    s = ((v >= 0.0) & (v <= 1.0)) * v + (v > 1.0)  # clamped to [0, 1]
    ds_dq = inv_span * ((q >= lower) & (q <= upper))  # 0 past the limits (s clamped)
    # The gates of eq. 33: e_u = exp(−q̇₊²/2σ²), e_l = exp(−min(q̇, 0)²/2σ²); only the
    # side q̇ moves toward differs from 1, and there both are e.
    up, down = qd > 0.0, qd < 0.0
    e_u = up * e + (qd <= 0.0)
    e_l = down * e + (qd >= 0.0)
    one_s = 1.0 - s
    c = 1.0 - 2.0 * s
    c2 = c * c
    s_eu, s_el = s * e_u, one_s * e_l
    b = 4.0 * s * one_s + c2 * (s_eu + s_el)  # eq. 33
    b_eps = b + eps
    ratio = one_eps / b_eps
    a = ratio * ratio  # the softened b⁻²
    da_db = -2.0 * a / b_eps
    # ∂b/∂q̇ = (1 − 2s)² (s ∂e_u/∂q̇ + (1 − s) ∂e_l/∂q̇), ∂e/∂q̇ = −(q̇/σ²) e on its side.
    de = -qd / sigma2 * e
    db_dqd = c2 * (s * (up * de) + one_s * (down * de))  # q̇ ∂b/∂q̇ ≤ 0
    db_ds = 4.0 * c * (1.0 - s_eu - s_el) + c2 * (e_u - e_l)
    qd2 = qd * qd
    Xi = half_lam * qd * da_db * db_dqd  # Ξ_A = ½ λ q̇ ∂a/∂q̇ ≥ 0 (Lemma 8)
    xi = half_lam * qd2 * da_db * db_ds * ds_dq  # ξ_A = ½ λ ∂a/∂q q̇² (eq. 39)
    A = lam * a
    B = eta_d * A
    if literal:
        f = A * (eta_p * (q0 - q) - eta_d * qd) - xi  # eq. 39 · A
    else:
        f = lam_eta_p * (q0 - q) - B * qd - xi
    if barrier:
        c_l, c_u = _barrier_ramps(q, lower, upper, ell)
        c_l2, c_u2 = c_l * c_l, c_u * c_u
        # Force toward the inside, damping and curvature ξ_b = ½ G_b′ q̇² (velocity-free).
        f = f + barrier_force * (c_l2 - c_u2)
        if barrier_damping:
            B_b = barrier_damping_d * (c_l + c_u)
            f = f - B_b * qd
            B = B + B_b
        f = f - 0.5 * (two_mu_over_ell * (c_u - c_l)) * qd2
        A = A + barrier_metric * (c_l2 + c_u2)
    return f, A + Xi, A, B


class JointLimitRmp(LeafRmp):
    """Joint-limit avoidance, one instance per joint (eqs. 33, 39; Lemma 8).

    Metric ``A = λ a(q, q̇)`` with ``a`` from eq. 33 (softened, see the module
    docstring): 1 at rest or mid-range, growing when the joint nears a limit **and**
    moves toward it. The policy pulls toward ``q₀`` and damps, as the GDS
    ``(A, Φ = ½ λ η_p (q − q₀)², B = η_d A)``:

        f = λ η_p (q₀ − q) − λ η_d a q̇ − ξ_A,     M = A + Ξ_A

    whose resolved acceleration is ``(η_p(q₀ − q) − η_d a q̇ − ξ_A/λ)/(a + Ξ_A/λ)``:
    eq. 39 with the potential gain taken at rest (module docstring).

    Args (paper symbol, equation as docs/math.md §5.4 numbers it, unit):
        lower: ``l_l``, eq. (33); rad (or m).
        upper: ``l_u > l_l``, eq. (33); rad (or m).
        q0: ``q₀`` in ``[l_l, l_u]``, the rest/centre position, eq. (39); default the
            mid-range.
        speed_scale: ``σ > 0`` of the velocity gates ``α_u``, ``α_l``, eq. (33); rad/s:
            the metric reacts to approach speeds of a few ``σ`` (``a = exp(q̇²/σ²)`` at a
            limit before softening).
        gain: ``η_p ≥ 0``, the centring gain, eq. (39); 1/s².
        damping: ``η_d ≥ 0``, eq. (39); 1/s.
        weight: ``λ > 0``, the metric scale ``A = λ a``, eq. (39); dimensionless
            (priority relative to other leaves; the metric at rest is ``λ``).
        metric_cap: ``a_max > 1``, the cap of ``a`` (its value at ``b = 0``);
            dimensionless.
        literal_eq39: Use eq. 39's force ``A(η_p(q₀ − q) − η_d q̇) − ξ_A`` instead of the
            GDS force (not a GDS: no :meth:`gds`, no Proposition 1).
        barrier_length: ``ℓ_b > 0``, the barrier width next to each limit (module
            docstring); rad (or m); default ``min(0.2, range/4)``.
        barrier_force: ``F_b ≥ 0``, the barrier force at a limit; generalized-force
            units of the tree (metric × acceleration); 0 disables the barrier.
        barrier_weight: ``μ_b ≥ 0``, the barrier metric at a limit (makes the joint
            heavy there); dimensionless.
        barrier_damping: ``d_b ≥ 0``, the barrier damping coefficient at a limit;
            force·s/rad (not a rate): the barrier is a spring of stiffness
            ``2F_b c/ℓ_b``, and ``d_b ≈ 2√(2F_b m/ℓ_b)`` damps it critically near the
            limit for a joint of metric ``m``.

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
        *,
        speed_scale: float | np.ndarray = 0.1,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 2.0,
        weight: float | np.ndarray = 1.0,
        metric_cap: float | np.ndarray = 1e6,
        literal_eq39: bool = False,
        barrier_length: float | np.ndarray | None = None,
        barrier_force: float | np.ndarray = 0.0,
        barrier_weight: float | np.ndarray = 0.0,
        barrier_damping: float | np.ndarray = 0.0,
    ) -> None:
        name = type(self).__name__
        lower = leaf_parameter(name, "lower", lower)
        upper = leaf_parameter(name, "upper", upper)
        common_batch_size(name, {}, lower=lower, upper=upper)
        q0 = 0.5 * (lower + upper) if q0 is None else leaf_parameter(name, "q0", q0)
        a_max = leaf_parameter(name, "metric_cap", metric_cap, minimum=1.0, strict=True)
        self._params = dict(
            lower=lower,
            upper=upper,
            q0=q0,
            sigma=leaf_parameter(name, "speed_scale", speed_scale, minimum=0.0, strict=True),
            eta_p=leaf_parameter(name, "gain", gain, minimum=0.0),
            eta_d=leaf_parameter(name, "damping", damping, minimum=0.0),
            lam=leaf_parameter(name, "weight", weight, minimum=0.0, strict=True),
            eps=1.0 / (np.sqrt(a_max) - 1.0),
            barrier_length=(
                np.minimum(0.2, 0.25 * (upper - lower))
                if barrier_length is None
                else leaf_parameter(
                    name, "barrier_length", barrier_length, minimum=0.0, strict=True
                )
            ),
            barrier_force=leaf_parameter(name, "barrier_force", barrier_force, minimum=0.0),
            barrier_metric=leaf_parameter(name, "barrier_weight", barrier_weight, minimum=0.0),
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
        self._has_barrier_damping = bool(np.any(self._params["barrier_damping"] > 0))
        #: _joint_limit_formula's (literal, barrier, barrier_damping).
        self._flags = (self.literal_eq39, self._has_barrier, self._has_barrier_damping)

    @checks_then_evaluates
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
        return self._evaluate(x, xd)

    def _evaluate(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """:meth:`__call__` for valid ``(K, 1)`` float inputs (no checks).

        :func:`_joint_limit_formula` on all joints at once (numpy), or, up to
        :data:`SCALAR_MAX_INSTANCES` joints, one joint at a time on floats (numpy's
        per-call cost dominates for a few joints): the same bits.
        """
        q, qd = x[:, 0], xd[:, 0]
        e = np.exp(-(qd * qd) / self._constants()["two_sigma2"])
        literal, barrier, damping = self._flags
        if q.shape[0] > SCALAR_MAX_INSTANCES:
            k = self._formula_arrays()
            f, m, _, _ = _joint_limit_formula(q, qd, e, k, literal, barrier, damping)
            return Rmp._trusted(f[:, None], m[:, None, None])  # float (K, 1), (K, 1, 1)
        rows = self._formula_rows()
        rows = repeat(rows[0]) if len(rows) == 1 else rows  # shared: one row for every joint
        fs, ms = [], []
        # (strict=False: a shared row repeats without end; per-joint rows are the K joints.)
        for qj, qdj, ej, k in zip(q.tolist(), qd.tolist(), e.tolist(), rows, strict=False):
            f, m, _, _ = _joint_limit_formula(qj, qdj, ej, k, literal, barrier, damping)
            fs.append(f)
            ms.append(m)
        return Rmp._trusted(np.array(fs)[:, None], np.array(ms)[:, None, None])

    def _formula_arrays(self) -> tuple[np.ndarray, ...]:
        """The parameters and constants in :data:`_FORMULA_KEYS` order, as arrays (cached)."""
        cached = self.__dict__.get("_arrays_cache")
        if cached is None:
            values = {**self._params, **self._constants()}
            cached = self._arrays_cache = tuple(values[n] for n in _FORMULA_KEYS)
        return cached

    def _formula_rows(self) -> list[tuple[float, ...]]:
        """Per joint, :meth:`_formula_arrays` as floats (one row when shared; cached)."""
        cached = self.__dict__.get("_rows_cache")
        if cached is None:
            K = self.batch_size or 1
            cached = self._rows_cache = [
                tuple(float(v if np.ndim(v) == 0 else v[j]) for v in self._formula_arrays())
                for j in range(K)
            ]
        return cached

    def _formula(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`_joint_limit_formula` on real ``(K,)`` arrays: ``(f, m, G, B)``."""
        e = np.exp(-(qd * qd) / self._constants()["two_sigma2"])
        return _joint_limit_formula(q, qd, e, self._formula_arrays(), *self._flags)

    def _constants(self) -> dict[str, np.ndarray]:
        """Parameter expressions of the formula, computed once (parameters are fixed)."""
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

    def _potential(self, q: np.ndarray) -> np.ndarray:
        """The GDS potential ``½ λ η_p (q − q₀)² + Φ_b(q)`` at real ``q``."""
        p = self._params
        c_l, c_u = _barrier_ramps(q, p["lower"], p["upper"], p["barrier_length"])
        barrier = p["barrier_force"] * p["barrier_length"] * (c_l**3 + c_u**3) / 3.0
        return 0.5 * p["lam"] * p["eta_p"] * (q - p["q0"]) ** 2 + barrier

    def take(self, indices: np.ndarray) -> JointLimitRmp:
        """The leaf on joints ``indices`` (:meth:`LeafRmp.take`); parameters unchecked
        (they were checked here)."""
        if self.batch_size is None:
            return self
        leaf = object.__new__(type(self))
        leaf.__dict__.update(self.__dict__)
        for cache in ("_constants_cache", "_arrays_cache", "_rows_cache"):
            leaf.__dict__.pop(cache, None)
        leaf._params = take_parameters(self._params, indices)
        leaf.batch_size = len(indices)
        return leaf

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``V = ½ G(q, q̇) q̇² + Φ(q)`` (Proposition 1), shape ``(K,)``.

        Args:
            x: Joint positions, shape ``(K, 1)``.
            xd: Joint velocities, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        q, qd = x[:, 0], xd[:, 0]
        return 0.5 * self._formula(q, qd)[2] * qd**2 + self._potential(q)

    def gds(self, k: int = 0) -> GdsSpec:
        """Joint ``k`` as the GDS ``(λa + G_b, η_d λa + B_b, ½λη_p(q − q₀)² + Φ_b)``.

        The functions evaluate :func:`_joint_limit_formula` (real-valued) on one joint.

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
        leaf = self.take(np.array([k]))

        def G(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[2], (1, 1))

        def B(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return np.reshape(leaf._formula(x[:1], xd[:1])[3], (1, 1))

        def Phi(x: np.ndarray) -> float:
            return float(leaf._potential(x[:1])[0])

        return GdsSpec(G=G, B=B, Phi=Phi)
