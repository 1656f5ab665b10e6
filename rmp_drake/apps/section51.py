"""Section 5.1 demonstrations: why the ``J̇ẋ`` term and the curvature terms matter.

Two numerical experiments on the pure-numpy core (docs/math.md §1, §2, §5.1–5.3; the
paper's Section 5.1), each a library function returning numbers,
a plotting function writing a PNG, and :func:`run_section51` running both at figure
settings (the ``rmp-drake demo2d`` subcommand and ``python sims/section51.py``).

**1-D barrier (Fig. 2).** Root ``q > −1``, task ``z = ψ(q) = ln(1 + q)`` (monotone,
concave; ``ψ″/ψ′² = −1``, so ``J̇q̇ = ψ″q̇² = −ż²`` exactly). The designed leaf on ``z``
is the Section 3.6 barrier :class:`~rmp_drake.core.leaves.collision.BarrierCollisionRmp`
(barrier at ``z = 0``, ``η = 0``) plus a constant pull toward it
(:class:`ConstantPullRmp`, a GDS with ``G = m_p``, ``Φ = m_p c z``): an undamped
"bouncing ball" whose energy ``V = ½ g ż² + Φ_b + ½ m_p ż² + m_p c z`` is conserved.
It is resolved in the root three ways:

- ``with_jdot``: the core tree as is. ``z̈ = J q̈ + J̇q̇ = f/M`` — the leaf exactly.
- ``without_jdot``: the same tree with every map wrapped in :class:`DroppedJdotMap`, so
  the pullback drops ``−M J̇ẋ``. Then ``z̈ = f/M − ż²``, and ``V̇ = −M ż³``: energy enters
  on every approach (``ż < 0``), where the barrier's metric ``M = w(ε + 2ż²) + m_p`` is
  large, and leaves on the recession, where ``M = wε + m_p`` is small — the bounces grow.
- ``without_jdot_damped``: as ``without_jdot`` plus :class:`NonlinearDampingRmp`, the
  force ``−c_d M ż|ż|`` (a damping *acceleration* ``−c_d ż|ż|``). Then
  ``V̇ = −M ż²|ż| (sign ż + c_d) ≤ 0`` for ``c_d ≥ 1``: stable, but not the leaf.

The "designed leaf behaviour" is the leaf's own ODE ``z̈ = f(z, ż)/M(z, ż)`` integrated
in ``z``.

**2-D particle (Fig. 3).** A point ``x ∈ R²`` (the root), one circular obstacle seen
through :class:`~rmp_drake.core.task_map.SphereDistanceMap` with the Appendix D.3
velocity-dependent collision RMP
(:class:`~rmp_drake.core.leaves.collision.D3CollisionRmp`, ``g = w(s)u(ṡ)``),
optionally an :class:`~rmp_drake.core.leaves.attractor.AttractorRmp`, and always a
constant isotropic metric leaf ``[0, εI]`` (:class:`ConstantMetricRmp`): with only the
1-D obstacle leaf the root metric ``g nnᵀ`` is rank-1 (and zero when moving away), so
the regularizer makes the root non-singular. It is a GDS ``(εI, εI, 0, 0)``, so the
Theorem 1 conclusions still hold. The variants are the :data:`FAN_VARIANTS`.

"Curvature ignored" means what it means at the root (Theorem 1): the root of the full
tree is the structured GDS ``(G + Ξ_G) ẍ + η_{G;S} = −∇Φ − Bẋ`` with
``η_{G;S} = Jᵀ(ξ_g + (g + Ξ_g) J̇ẋ)``. Ignoring curvature drops every curvature term,
``Ξ``, ``ξ`` *and* the map's ``J̇ẋ``, leaving ``G ẍ = −∇Φ − Bẋ`` (operational-space
practice, docs/math.md §6 PF-nonlinear): the obstacle leaf becomes
:class:`CurvatureFreeCollisionRmp` behind a :class:`DroppedJdotMap`, the attractor drops ``ξ_M``
(:class:`CurvatureFreeAttractorRmp`; its map ``x − x_goal`` is affine, ``J̇ẋ = 0``). With
neither curvature nor barrier the root force is 0, so the particle moves in straight lines.

**Batching.** The ``N`` particles of a fan are simulated as *one* tree on
``q ∈ R^{2N}``: an :class:`~rmp_drake.core.task_map.AffineMap` node selects the ``N``
points (``N`` instances of ``R²``), the obstacle and goal nodes hold ``N`` instances
each. The root metric is block-diagonal, so the resolve decouples exactly (its
pseudo-inverse cut-off is relative to the largest eigenvalue over all blocks, ~1e-12,
never reached here); a test checks the batched fan against one tree per particle.

**Integration.** :func:`integrate` is an adaptive Dormand–Prince 5(4) integrator
(local error per step ``≤ atol + rtol·|y|`` in RMS norm) that lands exactly on the
output times and can freeze state components (a particle that touches the obstacle,
``s ≤ s_min`` of the leaf, where the leaf's metric is frozen and the model ends).
Tolerances of each experiment are fields of its config (figure settings: ``rtol = 1e-10``
in 1-D, ``1e-9`` in 2-D).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.base import GdsSpec, LeafRmp
from rmp_drake.core.leaves.collision import (
    BarrierCollisionRmp,
    D3CollisionRmp,
    _SeparableDistanceRmp,
)
from rmp_drake.core.leaves.generic import check_state
from rmp_drake.core.rmp import Rmp
from rmp_drake.core.task_map import (
    AffineMap,
    CallableMap,
    SphereDistanceMap,
    TargetOffsetMap,
    TaskMap,
    TaskMapValue,
)
from rmp_drake.core.tree import RmpRoot

# ----------------------------------------------------------------------------------------
# Integrator
# ----------------------------------------------------------------------------------------

# Dormand–Prince 5(4) tableau (FSAL: the 7th stage is the next step's first).
_DP_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_DP_B5 = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_DP_B4 = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
_DP_E = _DP_B5 - _DP_B4


@dataclass(frozen=True)
class Trajectory:
    """An integrated trajectory sampled at the requested output times.

    Attributes:
        t: Output times, shape ``(T,)``.
        y: States at ``t``, shape ``(T, n)``.
        steps: Accepted steps.
        rejected: Rejected step attempts.
        frozen_at: Per state component, the time it was frozen (``inf`` if never).
    """

    t: np.ndarray
    y: np.ndarray
    steps: int
    rejected: int
    frozen_at: np.ndarray


def integrate(
    rhs: Callable[[np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_out: np.ndarray,
    *,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    h_max: float = np.inf,
    h0: float = 1e-4,
    freeze: Callable[[np.ndarray], np.ndarray] | None = None,
    progress: str | None = None,
) -> Trajectory:
    """Integrates the autonomous ODE ``ẏ = rhs(y)`` by adaptive Dormand–Prince 5(4).

    A step is accepted when the RMS of ``err / (atol + rtol·max(|y|, |y_new|))`` over
    the non-frozen components is ≤ 1 (``err``: the embedded 4th-order estimate); the
    next step is ``h · clip(0.9·err^{-1/5}, 0.2, 5)``. Steps are shortened to land on
    every output time exactly (no interpolation). After each accepted step,
    ``freeze(y)`` may mark components to freeze: their derivative is 0 from then on.

    Args:
        rhs: The vector field, ``(n,) -> (n,)``.
        y0: Initial state, shape ``(n,)``.
        t_out: Increasing output times, ``t_out[0]`` the initial time.
        rtol: Relative local error tolerance.
        atol: Absolute local error tolerance.
        h_max: Largest step.
        h0: First trial step.
        freeze: Optional ``y -> bool mask (n,)`` of components to freeze from now on.
        progress: A tqdm description to show a progress bar; ``None`` for none.

    Returns:
        The :class:`Trajectory`.

    Raises:
        RuntimeError: if the step size falls below ``1e-14`` (a singularity).
    """
    t_out = np.asarray(t_out, dtype=float)
    y = np.array(y0, dtype=float)
    frozen = np.zeros(y.size, bool) if freeze is None else np.asarray(freeze(y), bool).copy()
    frozen_at = np.where(frozen, t_out[0], np.inf)
    out = np.empty((t_out.size, y.size))
    out[0] = y
    t, h, j = float(t_out[0]), float(h0), 1
    steps = rejected = 0
    bar = None
    if progress is not None:
        from tqdm import tqdm

        bar = tqdm(total=float(t_out[-1] - t_out[0]), desc=progress, unit="s", leave=False)
    k1 = np.where(frozen, 0.0, rhs(y))
    while j < t_out.size:
        limit = t_out[j] - t
        h_try = min(h, h_max, limit)
        ks = [k1]
        for a_row in _DP_A[1:]:
            stage = y + h_try * sum(a * k for a, k in zip(a_row, ks, strict=False) if a)
            ks.append(np.where(frozen, 0.0, rhs(stage)))
        y_new = y + h_try * sum(b * k for b, k in zip(_DP_B5, ks, strict=True) if b)
        err = h_try * sum(e * k for e, k in zip(_DP_E, ks, strict=True) if e)
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        live = ~frozen
        norm = float(np.sqrt(np.mean((err[live] / scale[live]) ** 2))) if live.any() else 0.0
        factor = 5.0 if norm == 0.0 else min(5.0, max(0.2, 0.9 * norm**-0.2))
        if norm > 1.0:
            rejected += 1
            h = h_try * factor
            if h < 1e-14:
                raise RuntimeError(f"integrate: step size underflow at t={t}")
            continue
        landed = h_try == limit
        t = float(t_out[j]) if landed else t + h_try
        y = y_new
        k1 = ks[6]
        steps += 1
        if bar is not None:
            bar.update(h_try)
        if freeze is not None:
            new = np.asarray(freeze(y), bool) & ~frozen
            if new.any():
                frozen |= new
                frozen_at[new] = t
                k1 = np.where(frozen, 0.0, k1)
        if landed:
            out[j] = y
            j += 1
        # A step shortened to land on an output time says little about the next one.
        h = max(h, h_try * factor) if h_try < h else h_try * factor
    if bar is not None:
        bar.close()
    return Trajectory(t_out, out, steps, rejected, frozen_at)


# ----------------------------------------------------------------------------------------
# Shared pieces
# ----------------------------------------------------------------------------------------


class DroppedJdotMap(TaskMap):
    """Wraps a task map and reports ``J̇ẋ = 0``: the pullback then drops ``−M J̇ẋ``.

    This is the "inconsistent" pullback ``f = Jᵀf_c``, ``M = JᵀM_cJ`` of docs/math.md §1 built
    from the core's own :func:`~rmp_drake.core.tree.pullback`.

    Args:
        inner: The map whose value (``y``, ``J``) is kept.
    """

    def __init__(self, inner: TaskMap) -> None:
        self.inner = inner
        self.output_dim = inner.output_dim
        self.batch_size = inner.batch_size

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """The inner map's value with ``J̇ẋ`` replaced by zeros.

        Args:
            x: Parent coordinates, shape ``(K_p, n)``.
            xd: Parent velocities, shape ``(K_p, n)``.
        """
        value = self.inner(x, xd)
        return TaskMapValue(value.y, value.J, np.zeros_like(value.Jdot_xdot))


class ConstantMetricRmp(LeafRmp):
    """The leaf ``[0, εI]``: the GDS ``(εI, εI, 0, 0)`` (no force, constant metric).

    Added at the particle so the root metric is non-singular (the 1-D obstacle leaf
    alone gives a rank-1 root metric that vanishes when moving away).

    Args:
        dim: Task-space dimension.
        epsilon: The metric scale ``ε > 0``.
    """

    def __init__(self, dim: int, epsilon: float) -> None:
        if epsilon <= 0:
            raise ValueError(f"ConstantMetricRmp: epsilon must be > 0; got {epsilon}")
        self.dim, self.epsilon = int(dim), float(epsilon)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """``K`` copies of ``[0, εI]``.

        Args:
            x: Positions, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.
        """
        x, xd = check_state("ConstantMetricRmp", x, xd, self.dim, None)
        M = np.broadcast_to(self.epsilon * np.eye(self.dim), (x.shape[0], self.dim, self.dim))
        return Rmp(np.zeros_like(x), M.copy())

    def gds(self, k: int = 0) -> GdsSpec:
        """The GDS ``G = εI``, ``B = 0``, ``Φ = 0`` (the same for every instance).

        Args:
            k: Instance index (unused).
        """
        eye = np.eye(self.dim)
        return GdsSpec(
            G=lambda x, xd: self.epsilon * eye + 0.0 * x[0],
            B=lambda x, xd: 0.0 * eye,
            Phi=lambda x: 0.0 * x[0],
        )

    def energy(self, xd: np.ndarray) -> np.ndarray:
        """``½ ε ‖ẋ‖²`` per instance, shape ``(K,)``.

        Args:
            xd: Velocities, shape ``(K, dim)``.
        """
        return 0.5 * self.epsilon * np.sum(np.asarray(xd) ** 2, axis=-1)


# ----------------------------------------------------------------------------------------
# 1-D barrier (Fig. 2)
# ----------------------------------------------------------------------------------------


def log_task_map() -> CallableMap:
    """The 1-D task map ``z = ψ(q) = ln(1 + q)``, ``J = 1/(1 + q)``, ``J̇q̇ = −q̇²/(1 + q)²``.

    Defined for ``q > −1``; the barrier at ``z = 0`` is ``q = 0``. ``J̇q̇ = −ż²``.
    """
    return CallableMap(
        lambda q: np.log1p(q),
        1,
        jacobian=lambda q: np.reshape(1.0 / (1.0 + q[0]), (1, 1)),
        jdot_xdot=lambda q, qd: np.reshape(-((qd[0] / (1.0 + q[0])) ** 2), (1,)),
    )


class ConstantPullRmp(LeafRmp):
    """A constant pull toward smaller ``z``: the GDS ``G = m``, ``B = 0``, ``Φ = m c z``.

    Natural form ``[−m c, m]`` (acceleration ``−c`` when alone).

    Args:
        pull: The acceleration ``c ≥ 0`` toward smaller ``z``.
        metric: The constant metric ``m > 0``.
    """

    dim = 1

    def __init__(self, pull: float = 1.0, metric: float = 1.0) -> None:
        self.pull, self.metric = float(pull), float(metric)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """``K`` copies of ``[−m c, m]``.

        Args:
            x: Positions, shape ``(K, 1)``.
            xd: Velocities, shape ``(K, 1)``.
        """
        x, xd = check_state("ConstantPullRmp", x, xd, 1, None)
        K = x.shape[0]
        return Rmp(np.full((K, 1), -self.metric * self.pull), np.full((K, 1, 1), self.metric))

    def gds(self, k: int = 0) -> GdsSpec:
        """The GDS ``G = m``, ``B = 0``, ``Φ = m c z`` (the same for every instance).

        Args:
            k: Instance index (unused).
        """
        return GdsSpec(
            G=lambda x, xd: np.reshape(self.metric + 0.0 * x[0], (1, 1)),
            B=lambda x, xd: np.zeros((1, 1)),
            Phi=lambda x: self.metric * self.pull * x[0],
        )

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``½ m ż² + m c z`` per instance, shape ``(K,)``.

        Args:
            x: Positions, shape ``(K, 1)``.
            xd: Velocities, shape ``(K, 1)``.
        """
        return 0.5 * self.metric * xd[:, 0] ** 2 + self.metric * self.pull * x[:, 0]


class NonlinearDampingRmp:
    """A force-only RMP ``[−c_d M(z, ż) ż|ż|, 0]``: damping quadratic in velocity.

    ``M`` is the summed metric of ``leaves`` at the same state, so the added resolved
    acceleration is ``−c_d ż|ż|`` whatever the metric. It is not a GDS (its metric is 0).

    Args:
        leaves: The leaves whose metric scales the force.
        gain: ``c_d ≥ 0``.
    """

    def __init__(self, leaves: list[Callable[[np.ndarray, np.ndarray], Rmp]], gain: float) -> None:
        self.leaves, self.gain = list(leaves), float(gain)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """The damping force; metric 0.

        Args:
            x: Positions, shape ``(K, 1)``.
            xd: Velocities, shape ``(K, 1)``.
        """
        M = sum(leaf(x, xd).M for leaf in self.leaves)
        f = -self.gain * M[:, :, 0] * xd * np.abs(xd)
        return Rmp(f, np.zeros_like(M))


@dataclass(frozen=True)
class Barrier1DConfig:
    """Parameters of the 1-D barrier demonstration (Fig. 2).

    Attributes:
        epsilon: Barrier metric at rest ``ε`` (:class:`BarrierCollisionRmp`).
        alpha: Barrier potential gain ``α`` (``Φ_b = ½ α z⁻⁸``).
        s_min: Barrier evaluation floor.
        pull: Constant pull ``c`` [1/s²] toward the barrier.
        pull_metric: Metric ``m_p`` of the pull leaf.
        damping: Nonlinear damping gain ``c_d`` of the damped variant (``≥ 1`` is stable).
        z0: Initial task coordinate.
        zd0: Initial task velocity.
        t_end: Duration [s].
        dt_out: Output sampling interval [s].
        rtol: Integrator relative tolerance.
        atol: Integrator absolute tolerance.
    """

    epsilon: float = 0.2
    alpha: float = 1e-4
    s_min: float = 1e-3
    pull: float = 1.0
    pull_metric: float = 1.0
    damping: float = 2.0
    z0: float = 1.5
    zd0: float = 0.0
    t_end: float = 15.0
    dt_out: float = 0.005
    rtol: float = 1e-10
    atol: float = 1e-12


#: The three root-space resolutions of the 1-D experiment.
BARRIER_VARIANTS = ("with_jdot", "without_jdot", "without_jdot_damped")


@dataclass(frozen=True)
class Barrier1DRun:
    """One 1-D trajectory in task coordinates.

    Attributes:
        name: ``"leaf"`` or one of :data:`BARRIER_VARIANTS`.
        t: Times, shape ``(T,)``.
        z: Task coordinate, shape ``(T,)``.
        zd: Task velocity, shape ``(T,)``.
        V: The designed leaf's energy ``V(z, ż)`` along the trajectory, shape ``(T,)``.
        steps: Accepted integrator steps.
    """

    name: str
    t: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    V: np.ndarray
    steps: int


@dataclass(frozen=True)
class Barrier1DResult:
    """The 1-D experiment: the designed leaf trajectory and the three resolutions.

    Attributes:
        config: The parameters.
        leaf: The leaf integrated in ``z`` directly.
        runs: The root-space runs by variant name.
    """

    config: Barrier1DConfig
    leaf: Barrier1DRun
    runs: dict[str, Barrier1DRun]

    def deviation(self, name: str) -> float:
        """``max_t |z_name(t) − z_leaf(t)|``.

        Args:
            name: A variant of :data:`BARRIER_VARIANTS`.
        """
        return float(np.max(np.abs(self.runs[name].z - self.leaf.z)))

    def apex_energies(self, name: str) -> np.ndarray:
        """``V`` at the apexes (``ż`` crossing from + to −) of a run, initial ``V`` first.

        Args:
            name: ``"leaf"`` or a variant name.
        """
        run = self.leaf if name == "leaf" else self.runs[name]
        idx = np.nonzero((run.zd[:-1] > 0) & (run.zd[1:] <= 0))[0]
        return np.concatenate([run.V[:1], run.V[idx]])

    def energy_drift(self, name: str) -> float:
        """``max_t |V(t) − V(0)| / V(0)`` along a run (0 for an exact GDS).

        Args:
            name: ``"leaf"`` or a variant name.
        """
        run = self.leaf if name == "leaf" else self.runs[name]
        return float(np.max(np.abs(run.V - run.V[0])) / abs(run.V[0]))

    def max_energy_increase(self, name: str) -> float:
        """``max_{t' > t} V(t') − V(t)``: the largest energy gain along a run (≤ 0 if monotone).

        Args:
            name: ``"leaf"`` or a variant name.
        """
        run = self.leaf if name == "leaf" else self.runs[name]
        return float(np.max(run.V - np.minimum.accumulate(run.V)))


class Barrier1D:
    """The 1-D barrier system: leaves, trees and energy (see the module docstring).

    Args:
        config: The parameters.
    """

    def __init__(self, config: Barrier1DConfig) -> None:
        self.config = config
        self.barrier = BarrierCollisionRmp(
            rest_fraction=config.epsilon,
            gain=config.alpha,
            damping=0.0,
            distance_floor=config.s_min,
        )
        self.pull = ConstantPullRmp(config.pull, config.pull_metric)
        self.task_map = log_task_map()

    def designed(self, z: np.ndarray, zd: np.ndarray) -> Rmp:
        """The designed leaf RMP on ``z`` (barrier + pull).

        Args:
            z: Positions, shape ``(K, 1)``.
            zd: Velocities, shape ``(K, 1)``.
        """
        return self.barrier(z, zd) + self.pull(z, zd)

    def energy(self, z: np.ndarray, zd: np.ndarray) -> np.ndarray:
        """The designed leaf's ``V = ½(g + m_p) ż² + Φ_b + m_p c z``, shape ``(K,)``.

        Args:
            z: Positions, shape ``(K, 1)``.
            zd: Velocities, shape ``(K, 1)``.
        """
        return self.barrier.energy(z, zd) + self.pull.energy(z, zd)

    def leaf_rhs(self, y: np.ndarray) -> np.ndarray:
        """The leaf ODE in ``z``: ``(z, ż) -> (ż, f/M)``.

        Args:
            y: The state ``(z, ż)``, shape ``(2,)``.
        """
        rmp = self.designed(y[:1, None], y[1:, None])
        return np.array([y[1], rmp.f[0, 0] / rmp.M[0, 0, 0]])

    def tree(self, variant: str) -> RmpRoot:
        """The root-space tree of a variant.

        Args:
            variant: One of :data:`BARRIER_VARIANTS`.

        Raises:
            ValueError: for an unknown variant.
        """
        if variant not in BARRIER_VARIANTS:
            raise ValueError(f"unknown variant {variant!r}; valid: {BARRIER_VARIANTS}")
        task_map = self.task_map if variant == "with_jdot" else DroppedJdotMap(self.task_map)
        root = RmpRoot(1)
        root.add_child("barrier", task_map, self.barrier)
        root.add_child("pull", task_map, self.pull)
        if variant == "without_jdot_damped":
            damping = NonlinearDampingRmp([self.barrier, self.pull], self.config.damping)
            root.add_child("damping", task_map, damping)
        return root

    def initial_root_state(self) -> np.ndarray:
        """``(q₀, q̇₀)`` with ``ψ(q₀) = z₀`` and ``J q̇₀ = ż₀``."""
        q0 = float(np.expm1(self.config.z0))
        return np.array([q0, self.config.zd0 * (1.0 + q0)])

    def to_task(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Root states to task ``(z, ż)``, each of shape ``(T,)``.

        Args:
            y: Root states ``(q, q̇)``, shape ``(T, 2)``.
        """
        return np.log1p(y[:, 0]), y[:, 1] / (1.0 + y[:, 0])


def simulate_barrier_1d(
    config: Barrier1DConfig | None = None, quiet: bool = True
) -> Barrier1DResult:
    """Runs the 1-D experiment: the leaf in ``z`` and the three root resolutions.

    Args:
        config: The parameters (defaults: figure settings).
        quiet: No progress bars.

    Returns:
        The :class:`Barrier1DResult`.
    """
    config = config or Barrier1DConfig()
    system = Barrier1D(config)
    t_out = np.linspace(0.0, config.t_end, int(round(config.t_end / config.dt_out)) + 1)
    tol = dict(rtol=config.rtol, atol=config.atol)

    def run(name: str, z: np.ndarray, zd: np.ndarray, steps: int) -> Barrier1DRun:
        V = system.energy(z[:, None], zd[:, None])
        return Barrier1DRun(name, t_out, z, zd, V, steps)

    leaf_traj = integrate(
        system.leaf_rhs,
        np.array([config.z0, config.zd0]),
        t_out,
        progress=None if quiet else "1-D leaf",
        **tol,
    )
    leaf = run("leaf", leaf_traj.y[:, 0], leaf_traj.y[:, 1], leaf_traj.steps)
    runs = {}
    for variant in BARRIER_VARIANTS:
        root = system.tree(variant)

        def rhs(y: np.ndarray, root: RmpRoot = root) -> np.ndarray:
            return np.array([y[1], root.solve(y[:1], y[1:]).qdd[0]])

        traj = integrate(
            rhs, system.initial_root_state(), t_out, progress=None if quiet else variant, **tol
        )
        z, zd = system.to_task(traj.y)
        runs[variant] = run(variant, z, zd, traj.steps)
    return Barrier1DResult(config, leaf, runs)


# ----------------------------------------------------------------------------------------
# 2-D particle (Fig. 3)
# ----------------------------------------------------------------------------------------


class CurvatureFreeCollisionRmp(D3CollisionRmp):
    """:class:`D3CollisionRmp` with its curvature terms ignored: ``[−∂ₛΦ − ηgṡ, g]``.

    ``ξ`` and ``Ξ`` are dropped (metric ``g = w u`` instead of ``g + Ξ``). Use it behind
    a :class:`DroppedJdotMap` to drop the root curvature ``η_{G;S}`` entirely (module
    docstring). Not a GDS. Same arguments as :class:`D3CollisionRmp`.
    """

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−∂ₛΦ − η g ṡ, g]``.

        Args:
            x: Distances ``s``, shape ``(K, 1)``.
            xd: Distance rates ``ṡ``, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        p = self._params
        s, sd = x[:, 0], xd[:, 0]
        s_c = np.where(s < p["s_min"], p["s_min"], s)
        g = self._weight(s_c, p) * self._gate(sd, p)
        f = -self._potential_slope(s_c, p) - p["eta"] * g * sd
        return Rmp(f[:, None], g[:, None, None])


class VelocityFreeCollisionRmp(D3CollisionRmp):
    """:class:`D3CollisionRmp` with the velocity gate removed: ``g = w(s)``.

    A GDS with a velocity-free metric (``u ≡ 1``, so ``Ξ = 0`` and ``ξ = ½ w′ ṡ²``); the
    metric no longer vanishes when moving away from the obstacle. Same arguments as
    :class:`D3CollisionRmp`.
    """

    def _gate(self, sd, p):
        return 1.0 + 0.0 * sd

    def _gate_slope(self, sd, p):
        return 0.0 * np.real(sd)

    def _terms(self, s, sd, p):
        # The parent's fused fast path inlines its own gate; go through the hooks so
        # the gate above is the one used.
        return _SeparableDistanceRmp._terms(self, s, sd, p)


class CurvatureFreeAttractorRmp(AttractorRmp):
    """:class:`AttractorRmp` without its curvature term: ``[−γ_p M∇Φ̃ − γ_d Mẋ, M]``.

    Eq. (21) without ``−M⁻¹ξ_M``; not a GDS. Same arguments as :class:`AttractorRmp`.
    """

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """The attractor's RMP with ``ξ_M`` added to its force (so cancelled).

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.
        """
        rmp = super().__call__(x, xd)
        return Rmp(rmp.f + self.curvature_force(x, xd), rmp.M)


@dataclass(frozen=True)
class Particle2DConfig:
    """Parameters of the 2-D particle demonstration (Fig. 3). Lengths in m, times in s.

    Attributes:
        center: Obstacle centre.
        radius: Obstacle radius.
        r_w: Collision leaf radius of action.
        sigma: Collision leaf velocity-gate width [m/s].
        alpha: Collision leaf repulsive gain (variants with a barrier) [m/s²].
        eta: Collision leaf damping gain ``B = ηg`` [1/s].
        s_min: Collision leaf evaluation floor; a particle with ``s ≤ s_min`` is in
            contact and is frozen.
        epsilon: The regularizing metric ``[0, εI]`` at the particle.
        start: Start position of every particle of the fan.
        speed: Initial speed.
        fan_half_angle: Half-angle of the fan of initial velocity directions [rad].
        fan_center_angle: Direction of the fan's centre [rad] (0: toward +x).
        n_rays: Number of particles in the fan.
        goal: Attractor goal.
        gain: Attractor ``γ_p``.
        damping: Attractor ``γ_d``.
        attractor_eta: Attractor softmax sharpness ``η``.
        w_u: Attractor weight at the goal.
        w_l: Attractor weight far away.
        attractor_sigma: Attractor weight length scale.
        metric: Attractor metric, ``"uniform"`` or ``"stretch"``.
        t_end: Duration.
        dt_out: Output sampling interval.
        rtol: Integrator relative tolerance.
        atol: Integrator absolute tolerance.
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    r_w: float = 0.5
    sigma: float = 0.5
    alpha: float = 10.0
    eta: float = 0.0
    s_min: float = 1e-6
    epsilon: float = 0.02
    start: tuple[float, float] = (-3.0, 0.0)
    speed: float = 2.0
    fan_half_angle: float = float(np.pi / 6)
    fan_center_angle: float = 0.0
    n_rays: int = 15
    goal: tuple[float, float] = (2.5, 1.0)
    gain: float = 4.0
    damping: float = 2.0
    attractor_eta: float = 2.0
    w_u: float = 2.0
    w_l: float = 0.2
    attractor_sigma: float = 1.0
    metric: str = "uniform"
    t_end: float = 12.0
    dt_out: float = 0.005
    rtol: float = 1e-9
    atol: float = 1e-11


@dataclass(frozen=True)
class FanVariant:
    """One panel of Fig. 3.

    Attributes:
        title: Plot title.
        obstacle: ``"velocity"`` (D.3 metric), ``"velocity_free"`` (``u ≡ 1``) or ``None``.
        curvature: Keep the leaves' curvature terms (``False``: ``Ξ``, ``ξ``, ``ξ_M`` dropped).
        barrier: Keep the repulsive potential (``False``: ``α = 0``).
        attractor: Add the attractor.
        jdot: Keep the obstacle map's ``J̇ẋ`` in the pullback; ``None``: as ``curvature``
            (ignoring curvature at the root drops it too, module docstring).
    """

    title: str
    obstacle: str = "velocity"
    curvature: bool = True
    barrier: bool = True
    attractor: bool = False
    jdot: bool | None = None

    @property
    def keeps_jdot(self) -> bool:
        """Whether the obstacle's pullback keeps ``−M J̇ẋ``."""
        return self.curvature if self.jdot is None else self.jdot


#: The panels of Fig. 3 by name.
FAN_VARIANTS: dict[str, FanVariant] = {
    "curvature_only": FanVariant("(i) curvature terms only", barrier=False),
    "neither": FanVariant("(ii) neither curvature nor barrier", curvature=False, barrier=False),
    "curvature_barrier": FanVariant("(i') curvature + barrier"),
    "barrier_no_curvature": FanVariant("(ii') barrier, curvature ignored", curvature=False),
    "attractor": FanVariant("(iii) with attractor", attractor=True),
    "attractor_no_curvature": FanVariant(
        "(iv) curvature ignored (obstacle and attractor)", curvature=False, attractor=True
    ),
    "attractor_velocity_free": FanVariant(
        "(v) velocity-free obstacle metric", obstacle="velocity_free", attractor=True
    ),
    "attractor_leaf_curvature_ignored": FanVariant(
        "(iv') leaf curvature ignored, J̇ẋ kept", curvature=False, attractor=True, jdot=True
    ),
}


@dataclass(frozen=True)
class FanRun:
    """A fan of ``N`` particles integrated together.

    Attributes:
        name: The variant name (a key of :data:`FAN_VARIANTS`).
        t: Times, shape ``(T,)``.
        x: Positions, shape ``(T, N, 2)``.
        xd: Velocities, shape ``(T, N, 2)``; 0 after a particle's contact (it is frozen).
        s: Obstacle distance ``s = ‖x − c‖ − R``, shape ``(T, N)``.
        sd: Its rate ``ṡ``, shape ``(T, N)``.
        energy: ``V = ½ε‖ẋ‖² + ½gṡ² + Φ_o`` (+ the attractor's ``½ẋᵀMẋ + Φ``), ``(T, N)``.
        contact_time: Time each particle reached ``s ≤ s_min`` (``inf``: never), ``(N,)``.
        steps: Accepted integrator steps.
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    energy: np.ndarray
    contact_time: np.ndarray
    steps: int


def fan_initial_state(config: Particle2DConfig) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of the fan, each of shape ``(N, 2)``.

    Args:
        config: The parameters.
    """
    n = config.n_rays
    angles = config.fan_center_angle + np.linspace(-config.fan_half_angle, config.fan_half_angle, n)
    x0 = np.tile(np.asarray(config.start, float), (n, 1))
    v0 = config.speed * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return x0, v0


class ParticleFan:
    """The batched 2-D tree of one variant: ``N`` particles on a root ``q ∈ R^{2N}``.

    Tree: root → ``points`` (``AffineMap`` selecting the ``N`` points; leaf ``[0, εI]``)
    → ``obstacle`` (``SphereDistanceMap``, ``N`` distances) and optionally ``goal``
    (``TargetOffsetMap``, ``N`` offsets).

    Args:
        config: The parameters.
        variant: The panel.
        n: Number of particles.
    """

    def __init__(self, config: Particle2DConfig, variant: FanVariant, n: int) -> None:
        self.config, self.variant, self.n = config, variant, n
        alpha = config.alpha if variant.barrier else 0.0
        kwargs = dict(
            influence_radius=config.r_w,
            speed_scale=config.sigma,
            repulsion=alpha,
            damping=config.eta,
            distance_floor=config.s_min,
        )
        if variant.obstacle == "velocity_free":
            self.obstacle = VelocityFreeCollisionRmp(**kwargs)
        elif variant.curvature:
            self.obstacle = D3CollisionRmp(**kwargs)
        else:
            self.obstacle = CurvatureFreeCollisionRmp(**kwargs)
        self.regularizer = ConstantMetricRmp(2, config.epsilon)
        self.attractor = None
        if variant.attractor:
            attractor_cls = AttractorRmp if variant.curvature else CurvatureFreeAttractorRmp
            self.attractor = attractor_cls(
                2,
                gain=config.gain,
                damping=config.damping,
                sharpness=config.attractor_eta,
                weight_goal=config.w_u,
                weight_far=config.w_l,
                blend_length=config.attractor_sigma,
                metric=config.metric,
            )
        select = np.zeros((n, 2, 2 * n))
        for i in range(n):
            select[i, :, 2 * i : 2 * i + 2] = np.eye(2)
        self.root = RmpRoot(2 * n)
        points = self.root.add_child("points", AffineMap(select), self.regularizer)
        distance = SphereDistanceMap(np.atleast_2d(config.center), np.array([config.radius]))
        points.add_child(
            "obstacle", distance if variant.keeps_jdot else DroppedJdotMap(distance), self.obstacle
        )
        if self.attractor is not None:
            goals = np.tile(np.asarray(config.goal, float), (n, 1))
            points.add_child("goal", TargetOffsetMap(goals), self.attractor)

    def rhs(self, y: np.ndarray) -> np.ndarray:
        """``(q, q̇) -> (q̇, q̈)`` with ``q̈`` the root's resolved acceleration.

        Args:
            y: The stacked state ``(q, q̇)``, shape ``(4N,)``.
        """
        n2 = 2 * self.n
        return np.concatenate([y[n2:], self.root.solve(y[:n2], y[n2:]).qdd])

    def distance(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The obstacle distance ``s`` and its rate ``ṡ``.

        Args:
            x: Positions, shape ``(..., 2)``.
            xd: Velocities, shape ``(..., 2)``.
        """
        delta = x - np.asarray(self.config.center, float)
        r = np.linalg.norm(delta, axis=-1)
        return r - self.config.radius, np.sum(delta * xd, axis=-1) / r

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The GDS energy ``V`` of every particle (see :class:`FanRun`), shape ``(N,)``.

        Args:
            x: Positions, shape ``(N, 2)``.
            xd: Velocities, shape ``(N, 2)``.
        """
        s, sd = self.distance(x, xd)
        V = self.regularizer.energy(xd) + self.obstacle.energy(s[:, None], sd[:, None])
        if self.attractor is not None:
            offset = x - np.asarray(self.config.goal, float)
            M = self.attractor.metric(offset)
            V = V + 0.5 * np.einsum("ki,kij,kj->k", xd, M, xd) + self.attractor.potential(offset)
        return V


def simulate_fan(
    config: Particle2DConfig,
    name: str,
    quiet: bool = True,
    n: int | None = None,
    progress: str | None = None,
) -> FanRun:
    """Integrates the fan of one variant; particles in contact are frozen.

    Args:
        config: The parameters.
        name: A key of :data:`FAN_VARIANTS`.
        quiet: No progress bar.
        n: Only the first ``n`` rays of the fan (default: all).
        progress: The progress bar's label (default: ``name``).

    Returns:
        The :class:`FanRun`.
    """
    x0, v0 = fan_initial_state(config)
    if n is not None:
        x0, v0 = x0[:n], v0[:n]
    n = x0.shape[0]
    fan = ParticleFan(config, FAN_VARIANTS[name], n)

    def freeze(y: np.ndarray) -> np.ndarray:
        s, _ = fan.distance(y[: 2 * n].reshape(n, 2), y[2 * n :].reshape(n, 2))
        mask = np.repeat(s <= config.s_min, 2)
        return np.concatenate([mask, mask])

    t_out = np.linspace(0.0, config.t_end, int(round(config.t_end / config.dt_out)) + 1)
    traj = integrate(
        fan.rhs,
        np.concatenate([x0.reshape(-1), v0.reshape(-1)]),
        t_out,
        rtol=config.rtol,
        atol=config.atol,
        freeze=freeze,
        progress=None if quiet else (progress or name),
    )
    x = traj.y[:, : 2 * n].reshape(-1, n, 2)
    xd = traj.y[:, 2 * n :].reshape(-1, n, 2).copy()
    contact = traj.frozen_at[: 2 * n : 2]
    energy = np.stack([fan.energy(xi, vi) for xi, vi in zip(x, xd, strict=True)])
    xd[t_out[:, None] > contact[None, :]] = 0.0  # a particle in contact has stopped
    s, sd = fan.distance(x, xd)
    return FanRun(name, t_out, x, xd, s, sd, energy, contact, traj.steps)


def break_free_config(config: Particle2DConfig) -> Particle2DConfig:
    """The "breaking free" scene: ``config`` with the fan started next to the obstacle.

    The particles start at ``s = 0.1`` on the obstacle's goal-far side with a fan of
    velocity directions spanning from "into the obstacle" to "away from it" (speed 1),
    and the goal lies away from the obstacle; everything else is ``config``'s.

    Args:
        config: The base parameters.
    """
    return replace(
        config,
        start=(config.center[0] - config.radius - 0.1, config.center[1]),
        goal=(config.center[0] - 3.0, config.center[1] + 1.0),
        speed=1.0,
        fan_center_angle=float(np.pi / 2),
        fan_half_angle=float(np.pi / 2),
        t_end=8.0,
    )


#: The variants run in the :func:`break_free_config` scene.
BREAK_FREE_VARIANTS = ("attractor", "attractor_velocity_free")


def _before_contact(run: FanRun) -> np.ndarray:
    """``(T, N)`` mask of the samples before each particle's contact."""
    return run.t[:, None] < run.contact_time[None, :]


def min_distance(run: FanRun) -> np.ndarray:
    """Per particle, the smallest obstacle distance reached, shape ``(N,)``.

    Args:
        run: The fan.
    """
    return np.min(run.s, axis=0)


def energy_drift(run: FanRun) -> np.ndarray:
    """Per particle, ``max |V(t) − V(0)| / V(0)`` over the times before contact, ``(N,)``.

    Args:
        run: The fan.
    """
    dev = np.where(_before_contact(run), np.abs(run.energy - run.energy[:1]), 0.0)
    return np.max(dev, axis=0) / np.abs(run.energy[0])


def energy_ratio(run: FanRun) -> np.ndarray:
    """Per particle, ``max_t V(t) / V(0)`` over the times before contact, ``(N,)``.

    Args:
        run: The fan.
    """
    ratio = np.where(_before_contact(run), run.energy / run.energy[:1], 0.0)
    return np.max(ratio, axis=0)


def contact_incidence(run: FanRun) -> np.ndarray:
    """Per particle, ``|ṡ|/‖ẋ‖`` at the last sample before contact (``nan``: no contact).

    1 is a head-on impact, 0 an impact tangent to the obstacle's isocontours.

    Args:
        run: The fan.
    """
    out = np.full(run.contact_time.shape, np.nan)
    for k in np.nonzero(np.isfinite(run.contact_time))[0]:
        i = max(int(np.searchsorted(run.t, run.contact_time[k])) - 1, 0)
        out[k] = abs(run.sd[i, k]) / max(float(np.linalg.norm(run.xd[i, k])), 1e-300)
    return out


def oscillation(run: FanRun, r_w: float) -> tuple[np.ndarray, np.ndarray]:
    """Per particle, sign changes and total variation of ``ṡ`` while ``s < r_w``.

    Counted on the output samples; a sample pair counts when both samples are inside
    the obstacle's radius of action (and before contact).

    Args:
        run: The fan.
        r_w: The radius of action.

    Returns:
        ``(sign_changes, total_variation)``, each of shape ``(N,)``.
    """
    free = _before_contact(run)
    near = (run.s[:-1] < r_w) & (run.s[1:] < r_w) & free[1:]
    flips = near & (np.sign(run.sd[:-1]) * np.sign(run.sd[1:]) < 0)
    tv = np.where(near, np.abs(np.diff(run.sd, axis=0)), 0.0)
    return np.sum(flips, axis=0), np.sum(tv, axis=0)


def time_near_obstacle(run: FanRun, r_w: float) -> np.ndarray:
    """Per particle, the time spent with ``s < r_w`` before contact, shape ``(N,)``.

    Args:
        run: The fan.
        r_w: The radius of action.
    """
    near = (run.s < r_w) & _before_contact(run)
    return np.sum(near[1:] & near[:-1], axis=0) * np.diff(run.t[:2])[0]


def goal_distance(run: FanRun, goal: tuple[float, float]) -> np.ndarray:
    """Per particle, the distance to the goal at the final time, shape ``(N,)``.

    Args:
        run: The fan.
        goal: The goal.
    """
    return np.linalg.norm(run.x[-1] - np.asarray(goal, float), axis=-1)


def time_to_goal(run: FanRun, goal: tuple[float, float], tolerance: float = 0.01) -> np.ndarray:
    """Per particle, the first time within ``tolerance`` of the goal (``inf``: never).

    Args:
        run: The fan.
        goal: The goal.
        tolerance: The distance [m].
    """
    d = np.linalg.norm(run.x - np.asarray(goal, float), axis=-1)  # (T, N)
    inside = d < tolerance
    first = np.argmax(inside, axis=0)
    return np.where(inside.any(axis=0), run.t[first], np.inf)


def path_length(run: FanRun) -> np.ndarray:
    """Per particle, ``∫‖ẋ‖dt`` (trapezoid on the samples), shape ``(N,)``.

    Args:
        run: The fan.
    """
    speed = np.linalg.norm(run.xd, axis=-1)
    return np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(run.t)[:, None], axis=0)


# ----------------------------------------------------------------------------------------
# Summaries and plots
# ----------------------------------------------------------------------------------------


def summarize_barrier_1d(result: Barrier1DResult) -> dict[str, object]:
    """The measured numbers of the 1-D experiment as a JSON-ready dict.

    Args:
        result: The 1-D experiment.
    """
    out: dict[str, object] = {
        "leaf_energy_drift": result.energy_drift("leaf"),
        "leaf_min_z": float(np.min(result.leaf.z)),
        "leaf_steps": result.leaf.steps,
    }
    for name in BARRIER_VARIANTS:
        out[name] = {
            "max_deviation_from_leaf": result.deviation(name),
            "apex_energies": result.apex_energies(name).tolist(),
            "max_energy": float(np.max(result.runs[name].V)),
            "final_energy": float(result.runs[name].V[-1]),
            "max_energy_increase": result.max_energy_increase(name),
            "min_z": float(np.min(result.runs[name].z)),
            "steps": result.runs[name].steps,
        }
    return out


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def summarize_fan(run: FanRun, config: Particle2DConfig) -> dict[str, object]:
    """The measured numbers of one Fig. 3 panel as a JSON-ready dict (per-particle lists).

    Args:
        run: The fan.
        config: The parameters it was run with.
    """
    flips, tv = oscillation(run, config.r_w)
    out: dict[str, object] = {
        "min_distance": min_distance(run).tolist(),
        "contacts": int(np.sum(np.isfinite(run.contact_time))),
        "contact_incidence": _finite_or_none(contact_incidence(run)),
        "energy_drift": energy_drift(run).tolist(),
        "energy_ratio_max": energy_ratio(run).tolist(),
        "sign_changes_near_obstacle": flips.tolist(),
        "total_variation_sd_near_obstacle": tv.tolist(),
        "time_near_obstacle": time_near_obstacle(run, config.r_w).tolist(),
        "path_length": path_length(run).tolist(),
        "steps": run.steps,
    }
    if FAN_VARIANTS[run.name].attractor:
        out["final_goal_distance"] = goal_distance(run, config.goal).tolist()
        out["time_to_goal_1cm"] = _finite_or_none(time_to_goal(run, config.goal))
    return out


def plot_barrier_1d(result: Barrier1DResult, path: str) -> None:
    """Writes Fig. 2: ``z(t)`` and ``V(t)`` of the three resolutions against the leaf.

    Args:
        result: The 1-D experiment.
        path: The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = {
        "with_jdot": "(a) pullback with $\\dot J\\dot q$",
        "without_jdot": "(b) without $\\dot J\\dot q$",
        "without_jdot_damped": "(c) without $\\dot J\\dot q$, damping $-c_d\\dot z|\\dot z|$",
    }
    fig, axes = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    leaf = result.leaf
    v_all = np.concatenate([leaf.V] + [run.V for run in result.runs.values()])
    v_lim = (0.5 * float(np.min(v_all)), 2.0 * float(np.max(v_all)))
    for col, name in enumerate(BARRIER_VARIANTS):
        run = result.runs[name]
        ax = axes[0, col]
        ax.plot(leaf.t, leaf.z, "k--", lw=2.5, label="designed leaf (integrated in z)")
        ax.plot(run.t, run.z, "C0", lw=1.2, label="root resolution, z = ψ(q)")
        ax.axhline(0.0, color="C3", lw=1, label="barrier z = 0")
        ax.set_title(f"{titles[name]}\nmax|z − z_leaf| = {result.deviation(name):.2g}")
        ax.set_ylabel("z")
        ax.set_ylim(-0.05, max(2.5, 1.05 * float(np.max(run.z))))
        if col == 0:
            ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, col]
        ax.semilogy(leaf.t, leaf.V, "k--", lw=2.5, label="leaf")
        ax.semilogy(run.t, run.V, "C0", lw=1.2, label="root resolution")
        ax.set_ylim(*v_lim)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("leaf energy V(z, ż)")
        apex = result.apex_energies(name)
        ax.set_title("V at start and apexes: " + ", ".join(f"{v:.2f}" for v in apex), fontsize=9)
        if col == 0:
            ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        "Fig. 2 — 1-D barrier on z = ln(1+q): barrier RMP (w = z⁻⁴, Φ = ½αw²) + constant "
        "pull, resolved at the root q"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_obstacle(ax, config: Particle2DConfig) -> None:
    theta = np.linspace(0, 2 * np.pi, 200)
    c = np.asarray(config.center, float)
    ax.fill(c[0] + config.radius * np.cos(theta), c[1] + config.radius * np.sin(theta), "0.8")
    r = config.radius + config.r_w
    ax.plot(c[0] + r * np.cos(theta), c[1] + r * np.sin(theta), ":", color="0.5", lw=1)


def _draw_fan(ax, run: FanRun, style: dict | None = None) -> None:
    for i in range(run.x.shape[1]):
        live = run.t <= run.contact_time[i]
        ax.plot(run.x[live, i, 0], run.x[live, i, 1], lw=1, **(style or {}))
        if np.isfinite(run.contact_time[i]):
            xc = run.x[live, i][-1]
            ax.plot(xc[0], xc[1], "rx", ms=6)


def plot_particle_2d(
    runs: dict[str, FanRun],
    config: Particle2DConfig,
    path: str,
    break_free: dict[str, FanRun] | None = None,
) -> None:
    """Writes Fig. 3: a panel per variant, the break-free scene and two time series.

    Args:
        runs: Fan runs by variant name (keys of :data:`FAN_VARIANTS`).
        config: The parameters.
        path: The PNG to write.
        break_free: Optional runs of :data:`BREAK_FREE_VARIANTS` in the
            :func:`break_free_config` scene.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in FAN_VARIANTS if n in runs]
    cols = 4
    rows = int(np.ceil(len(names) / cols)) + 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        run = runs[name]
        variant = FAN_VARIANTS[name]
        _draw_obstacle(ax, config)
        _draw_fan(ax, run)
        ax.plot(*config.start, "ko", ms=5)
        summary = summarize_fan(run, config)
        n = run.x.shape[1]
        text = f"contacts {summary['contacts']}/{n}, min s {min(summary['min_distance']):.2g}"
        if variant.attractor:
            ax.plot(*config.goal, "k*", ms=12)
            text += f"\nmax final goal dist {max(summary['final_goal_distance']):.1e}"
            ttg = np.asarray(time_to_goal(run, config.goal))
            text += f", mean t(1 cm) {np.mean(ttg):.2f} s"
        else:
            text += f"\nmax V/V(0) {max(summary['energy_ratio_max']):.3g}"
        flips, tv = oscillation(run, config.r_w)
        text += f"\nnear obstacle: ṡ sign changes {int(np.sum(flips))}, TV(ṡ) {np.sum(tv):.0f}"
        ax.set_title(variant.title, fontsize=10)
        ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=7.5, va="bottom")
        ax.set_aspect("equal")
        ax.set_xlim(-3.5, 3.5)
        ax.set_ylim(-3.0, 3.0)
    extra = list(axes.flat)[len(names) :]
    for ax in extra:
        ax.axis("off")
    if break_free is not None and extra:
        ax = extra[0]
        ax.axis("on")
        scene = break_free_config(config)
        _draw_obstacle(ax, scene)
        labels = []
        for name, color in zip(BREAK_FREE_VARIANTS, ("C0", "C3"), strict=True):
            run = break_free[name]
            _draw_fan(ax, run, dict(color=color))
            ttg = time_to_goal(run, scene.goal)
            near = time_near_obstacle(run, scene.r_w)
            labels.append(
                f"{'D.3 g=w u(ṡ)' if name == 'attractor' else 'velocity-free g=w'}: "
                f"t(1 cm) {np.mean(ttg):.2f} s, t(s<r_w) {np.mean(near):.2f} s"
            )
        ax.plot(*scene.start, "ko", ms=5)
        ax.plot(*scene.goal, "k*", ms=12)
        ax.set_title("(v') breaking free: blue D.3, red velocity-free", fontsize=10)
        ax.text(0.02, 0.02, "\n".join(labels), transform=ax.transAxes, fontsize=7.5)
        ax.set_aspect("equal")
        ax.set_xlim(-4.0, 1.5)
        ax.set_ylim(-2.0, 2.5)
    if len(extra) > 1 and "attractor" in runs and "attractor_no_curvature" in runs:
        ax = extra[1]
        ax.axis("on")
        k = runs["attractor"].x.shape[1] // 2
        for name, color in (("attractor", "C0"), ("attractor_no_curvature", "C3")):
            run = runs[name]
            near = run.s[:, k] < config.r_w
            ax.plot(run.t, np.where(near, run.sd[:, k], np.nan), color=color, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"ṡ while s < r_w (ray {k})")
        ax.set_title("(iii) vs (iv): obstacle distance rate", fontsize=10)
        ax.legend(fontsize=8)
    if len(extra) > 2:
        ax = extra[2]
        ax.axis("on")
        for name, color in (
            ("curvature_only", "C2"),
            ("curvature_barrier", "C0"),
            ("barrier_no_curvature", "C3"),
        ):
            if name not in runs:
                continue
            run = runs[name]
            ratio = np.where(_before_contact(run), run.energy / run.energy[:1], np.nan)
            ax.semilogy(run.t, ratio, color=color, lw=0.8)
            ax.plot([], [], color=color, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("V(t) / V(0), every ray")
        ax.set_title("GDS energy: conserved with curvature, not without", fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle(
        "Fig. 3 — 2-D particle, one obstacle, D.3 collision RMP g = w(s)u(ṡ) "
        f"(+ regularizer [0, {config.epsilon:g} I]); x: contact (s ≤ s_min)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ----------------------------------------------------------------------------------------
# Entry point
# ----------------------------------------------------------------------------------------


@dataclass
class Section51Results:
    """Everything :func:`run_section51` computes.

    Attributes:
        barrier: The 1-D experiment.
        fan_config: The 2-D parameters.
        fans: The 2-D panels by variant name.
        break_free: The :data:`BREAK_FREE_VARIANTS` in the :func:`break_free_config` scene.
        summary: The measured numbers (as written to ``section51_numbers.json``).
    """

    barrier: Barrier1DResult
    fan_config: Particle2DConfig
    fans: dict[str, FanRun]
    break_free: dict[str, FanRun]
    summary: dict[str, object] = field(default_factory=dict)


def compute_section51(
    barrier_config: Barrier1DConfig | None = None,
    fan_config: Particle2DConfig | None = None,
    quiet: bool = True,
) -> Section51Results:
    """Runs both experiments and summarizes them.

    Args:
        barrier_config: 1-D parameters (default: figure settings).
        fan_config: 2-D parameters (default: figure settings).
        quiet: No progress bars.
    """
    barrier_config = barrier_config or Barrier1DConfig()
    fan_config = fan_config or Particle2DConfig()
    barrier = simulate_barrier_1d(barrier_config, quiet=quiet)
    fans = {name: simulate_fan(fan_config, name, quiet=quiet) for name in FAN_VARIANTS}
    scene = break_free_config(fan_config)
    free = {
        name: simulate_fan(scene, name, quiet=quiet, progress=f"break free: {name}")
        for name in BREAK_FREE_VARIANTS
    }
    summary = {
        "barrier_1d": {"config": asdict(barrier_config), **summarize_barrier_1d(barrier)},
        "particle_2d": {
            "config": asdict(fan_config),
            **{name: summarize_fan(run, fan_config) for name, run in fans.items()},
        },
        "break_free": {
            "config": asdict(scene),
            **{name: summarize_fan(run, scene) for name, run in free.items()},
        },
    }
    return Section51Results(barrier, fan_config, fans, free, summary)


def _print_summary(summary: dict) -> None:
    b = summary["barrier_1d"]
    print("1-D barrier (max |z − z_leaf|; leaf energy V at start and apexes):")
    for name in BARRIER_VARIANTS:
        row = b[name]
        print(
            f"  {name:22s} {row['max_deviation_from_leaf']:.3e}   V "
            + ", ".join(f"{v:.3f}" for v in row["apex_energies"])
        )
    for scene in ("particle_2d", "break_free"):
        print(f"2-D {scene}:")
        for name, row in summary[scene].items():
            if name == "config":
                continue
            flips = sum(row["sign_changes_near_obstacle"])
            tv = sum(row["total_variation_sd_near_obstacle"])
            line = (
                f"  {name:34s} contacts {row['contacts']:2d}  min s "
                f"{min(row['min_distance']):+.3e}  ṡ flips {flips:3d}  TV {tv:6.1f}  "
                f"V/V0 {max(row['energy_ratio_max']):.3g}"
            )
            if "final_goal_distance" in row:
                ttg = [np.inf if v is None else v for v in row["time_to_goal_1cm"]]
                line += f"  goal {max(row['final_goal_distance']):.1e}  t(1 cm) {np.mean(ttg):.2f}"
            print(line)


def run_section51(out_dir: str = "docs/figures", quiet: bool = False) -> int:
    """Runs the Section 5.1 demonstrations at figure settings and writes their outputs.

    Writes ``fig2_barrier_1d.png``, ``fig3_particle_2d.png`` and
    ``section51_numbers.json`` (every measured number) to ``out_dir`` and prints a
    short summary. Takes a few minutes on one core.

    Args:
        out_dir: Output folder (created if missing).
        quiet: No progress bars and no summary printout.

    Returns:
        The exit code, 0.
    """
    os.makedirs(out_dir, exist_ok=True)
    results = compute_section51(quiet=quiet)
    plot_barrier_1d(results.barrier, os.path.join(out_dir, "fig2_barrier_1d.png"))
    plot_particle_2d(
        results.fans,
        results.fan_config,
        os.path.join(out_dir, "fig3_particle_2d.png"),
        break_free=results.break_free,
    )
    with open(os.path.join(out_dir, "section51_numbers.json"), "w", encoding="utf-8") as handle:
        json.dump(results.summary, handle, indent=1)
    if not quiet:
        _print_summary(results.summary)
        print(f"wrote {out_dir}/fig2_barrier_1d.png, fig3_particle_2d.png, section51_numbers.json")
    return 0
