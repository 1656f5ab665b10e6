"""The contract every leaf RMP kind follows.

A leaf kind is one object evaluating ``K`` instances of one task space at once
(``__call__``: ``(K, m)`` states to an :class:`~rmp_drake.core.rmp.Rmp` with ``K``
instances), with closed-form curvature terms. For verification and for users who
want the underlying system, :meth:`LeafRmp.gds` describes instance ``k`` as a GDS
``(G, B, Φ)`` whose functions are complex-safe, so the generic helpers of
:mod:`rmp_drake.core.gds` reproduce the closed form (docs/math.md §2:
``f = −∇Φ − Bẋ − ξ_G``, ``M = G + Ξ_G``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmp_drake.core.rmp import Rmp


@dataclass(frozen=True)
class GdsSpec:
    """One leaf instance as a GDS (docs/math.md §2).

    Attributes:
        G: Metric ``(x, ẋ) -> (m, m)``, complex-safe.
        B: Damping ``(x, ẋ) -> (m, m)``.
        Phi: Potential ``x -> float`` (``None`` if only the gradient is known).
        grad_Phi: Potential gradient ``x -> (m,)`` (``None`` to differentiate ``Phi``).
    """

    G: Callable[[np.ndarray, np.ndarray], np.ndarray]
    B: Callable[[np.ndarray, np.ndarray], np.ndarray]
    Phi: Callable[[np.ndarray], float] | None = None
    grad_Phi: Callable[[np.ndarray], np.ndarray] | None = None


class LeafRmp(ABC):
    """A leaf RMP kind, vectorized over ``batch_size`` instances of a ``dim``-D space."""

    #: Task-space dimension ``m`` of one instance.
    dim: int
    #: Number of instances ``K`` the parameters describe (``None``: any, parameters broadcast).
    batch_size: int | None = None

    @abstractmethod
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs of the instances at ``(x, ẋ)``, both of shape ``(K, m)``."""

    @abstractmethod
    def gds(self, k: int = 0) -> GdsSpec:
        """Instance ``k`` as a GDS, for the generic curvature helpers."""
