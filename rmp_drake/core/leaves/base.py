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


def checks_then_evaluates(call: Callable) -> Callable:
    """Marks a leaf's ``__call__`` as: validate ``(x, ẋ)``, then ``return self._evaluate(x, ẋ)``.

    A caller whose inputs are valid by construction (float ``(K, dim)`` arrays for the
    leaf's ``K``, e.g. :class:`~rmp_drake.drake.systems.RmpLeafSystem`, which also checks
    every output) may then call ``_evaluate`` directly: :func:`evaluator`. A subclass
    that overrides ``__call__`` without the mark is always called through it.
    """
    call.checks_then_evaluates = True  # type: ignore[attr-defined]
    return call


def evaluator(leaf: Callable) -> Callable:
    """``leaf._evaluate`` when ``leaf``'s ``__call__`` only validates before it, else ``leaf``.

    For validated inputs both give the same RMP; ``_evaluate`` skips the checks.
    """
    if getattr(type(leaf).__call__, "checks_then_evaluates", False):
        return leaf._evaluate  # type: ignore[attr-defined]
    return leaf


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
