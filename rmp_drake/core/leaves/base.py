"""The contract every leaf RMP kind follows.

A leaf kind is one object evaluating ``K`` instances of one task space at once
(``__call__``: ``(K, m)`` states to an :class:`~rmp_drake.core.rmp.Rmp` with ``K``
instances), with closed-form curvature terms. For verification and for users who
want the underlying system, :meth:`LeafRmp.gds` describes instance ``k`` as a GDS
``(G, B, Φ)``: real-valued functions that evaluate the leaf's own formula, so the
derivatives of ``G`` and ``Φ`` reproduce the closed form (docs/math.md §2:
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
        G: Metric ``(x, ẋ) -> (m, m)``.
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
    leaf's ``K``, e.g. :class:`~rmp_drake.systems.leaf_system.RmpLeafSystem`, which also checks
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

    def vanishes_beyond(self) -> float | np.ndarray | None:
        """Where the leaf is exactly zero: a 1-D leaf (a distance ``s``) whose RMP is
        ``f = 0``, ``M = 0`` exactly, for every velocity, wherever ``s ≥`` this value.

        Returns:
            ``None`` (the default: no such value), a float (every instance) or a ``(K,)``
            array (per instance). The Drake layer does not evaluate instances known to be
            beyond it (active sets, docs/architecture.md): they would add exact zeros.
        """
        return None

    def take(self, indices: np.ndarray) -> LeafRmp:
        """The leaf restricted to some of its instances: instance ``i`` of the result is
        instance ``indices[i]`` of this leaf (same outputs, row for row).

        A leaf with shared parameters (``batch_size is None``) is itself. A leaf with
        per-instance parameters must implement this to be evaluated on active sets.

        Args:
            indices: Instance indices, a 1-D integer array.

        Raises:
            NotImplementedError: for per-instance parameters without an implementation.
        """
        if self.batch_size is None:
            return self
        raise NotImplementedError(
            f"{type(self).__name__} has per-instance parameters and no take(indices)"
        )


def take_parameters(params: dict[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
    """Per-instance parameters (arrays with a leading ``K`` axis, item ``ndim`` 0) indexed by
    ``indices``; shared ones (0-d) as they are. For :meth:`LeafRmp.take`."""
    return {name: value[indices] if value.ndim else value for name, value in params.items()}
