"""The 1-D barrier demonstration (Fig. 2).

The core tree resolved with, without, and without-but-damped ``J̇ẋ`` against the leaf.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
)
from rmp_drake.core.leaves.collision import BarrierCollisionRmp
from rmp_drake.core.leaves.generic import check_state
from rmp_drake.core.rmp import Rmp
from rmp_drake.core.task_map import CallableMap
from rmp_drake.core.tree import RmpRoot
from rmp_drake.section51.integrator import integrate
from rmp_drake.section51.pieces import DroppedJdotMap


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
