"""Tree pieces shared by both Section 5.1 experiments.

A task map reporting ``J̇ẋ = 0`` and a constant-metric regularizer leaf.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
)
from rmp_drake.core.leaves.generic import check_state
from rmp_drake.core.rmp import Rmp
from rmp_drake.core.task_map import (
    TaskMap,
    TaskMapValue,
)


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
