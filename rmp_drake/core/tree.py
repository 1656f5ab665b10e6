"""The RMP-tree: pushforward, pullback and resolve (spec §1).

Each node holds ``K`` instances of an ``m``-dimensional space (``K = 1`` for an
ordinary node), so ``K`` task spaces of one kind are one node and one vectorized
computation. A node may carry a leaf policy, children, or both.

Example::

    root = RmpRoot(dim=2)
    obstacles = root.add_child("obstacles", SphereDistanceMap(centers, radii), barrier)
    goal = root.add_child("goal", TargetOffsetMap(x_goal), attractor)
    solution = root.solve(q, qd)        # solution.qdd, solution.f, solution.M
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmp_drake.core.rmp import RESOLVE_RCOND, Rmp, check_finite, resolve
from rmp_drake.core.task_map import TaskMap, TaskMapValue

#: A leaf policy: ``(x, ẋ)`` of shape ``(K, m)`` to the natural-form RMPs of the K instances.
LeafPolicy = Callable[[np.ndarray, np.ndarray], Rmp]


def pullback_terms(
    f: np.ndarray, M: np.ndarray, J: np.ndarray, Jdot_xdot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The per-instance pullback terms ``g = f − M J̇ẋ`` and ``M J`` (spec §1).

    Args:
        f: Child forces, ``(K, m)``.
        M: Child metrics, ``(K, m, m)``.
        J: Map Jacobians, ``(K, m, n)``.
        Jdot_xdot: Map velocity products ``J̇ẋ``, ``(K, m)``.

    Returns:
        ``g`` of shape ``(K, m)`` and ``M J`` of shape ``(K, m, n)``; the pullback is
        ``Σ Jᵀg`` and ``Σ JᵀMJ``.
    """
    if M.shape[1] == 1:  # 1-D spaces: the products with M are elementwise
        M1 = M[:, :, 0]
        return f - M1 * Jdot_xdot, M1[:, :, None] * J
    return f - np.matmul(M, Jdot_xdot[:, :, None])[:, :, 0], np.matmul(M, J)


def pullback(rmp: Rmp, value: TaskMapValue, parent_batch_size: int) -> Rmp:
    """Pulls child RMPs back through their task map (spec §1).

    ``f = Σ Jᵀ(f_c − M_c J̇ẋ)`` and ``M = Σ Jᵀ M_c J``. The ``− M_c J̇ẋ`` term is what
    makes the parent's resolved acceleration reproduce the child's policy; dropping
    it is the inconsistency of spec §1 and Section 5.1.

    Args:
        rmp: The child RMPs, ``K`` instances of dimension ``m``.
        value: The child map's value at the current state, ``J`` of shape ``(K, m, n)``.
        parent_batch_size: ``1`` (sum all instances into the one parent) or ``K``
            (instance ``k`` pulls back into parent instance ``k``).

    Returns:
        RMPs on the parent space, ``parent_batch_size`` instances of dimension ``n``.
    """
    J = value.J
    K, m, n = J.shape
    if rmp.f.shape != (K, m):
        raise ValueError(f"pullback: RMP shape {rmp.f.shape} does not match map {(K, m)}")
    g, MJ = pullback_terms(rmp.f, rmp.M, J, value.Jdot_xdot)
    if parent_batch_size == 1:
        J_flat = J.reshape(K * m, n)
        # One matmul does Σ_k J_kᵀ (M_k J_k): the batched node's whole pullback.
        return Rmp((J_flat.T @ g.reshape(K * m))[None], (J_flat.T @ MJ.reshape(K * m, n))[None])
    if parent_batch_size != K:
        raise ValueError(f"pullback: parent batch {parent_batch_size} is neither 1 nor {K}")
    Jt = J.transpose(0, 2, 1)
    return Rmp(np.matmul(Jt, g[:, :, None])[:, :, 0], np.matmul(Jt, MJ))


class RmpNode:
    """A node of an RMP-tree: ``K`` instances of one task space.

    Create nodes with :meth:`add_child` from an :class:`RmpRoot`.

    Args:
        name: A name unique among its siblings.
        dim: Dimension ``m`` of one instance.
        task_map: The edge from the parent (``None`` only for the root).
        policy: Optional leaf policy evaluated on this node's state.
    """

    def __init__(
        self,
        name: str,
        dim: int,
        task_map: TaskMap | None = None,
        policy: LeafPolicy | None = None,
    ) -> None:
        self.name = name
        self.dim = int(dim)
        self.task_map = task_map
        self.policy = policy
        self.children: list[RmpNode] = []
        self.x: np.ndarray | None = None
        self.xd: np.ndarray | None = None
        self.map_value: TaskMapValue | None = None

    def add_child(self, name: str, task_map: TaskMap, policy: LeafPolicy | None = None) -> RmpNode:
        """Adds and returns a child node reached through ``task_map``.

        Args:
            name: Child name, unique among this node's children.
            task_map: The map from this node's space to the child's.
            policy: Optional leaf policy on the child space.
        """
        if any(c.name == name for c in self.children):
            raise ValueError(f"node {self.name!r} already has a child named {name!r}")
        child = RmpNode(name, task_map.output_dim, task_map, policy)
        self.children.append(child)
        return child

    def _pushforward(self, x: np.ndarray, xd: np.ndarray) -> None:
        self.x, self.xd = x, xd
        for child in self.children:
            value = child.task_map(x, xd)
            child.map_value = value
            child._pushforward(value.y, value.velocity(xd))

    def _pullback(self) -> Rmp | None:
        """This node's RMP: its policy's plus every child's pulled back; ``None`` if none."""
        total = None
        if self.policy is not None:
            total = self.policy(self.x, self.xd)
        K = self.x.shape[0]
        for child in self.children:
            child_rmp = child._pullback()
            if child_rmp is None:
                continue
            pulled = pullback(child_rmp, child.map_value, K)
            total = pulled if total is None else total + pulled
        return total

    def find(self, path: str) -> RmpNode:
        """Returns the descendant at ``path`` (child names joined by ``/``)."""
        node = self
        for part in path.split("/"):
            names = [c.name for c in node.children]
            if part not in names:
                raise KeyError(f"{node.name!r} has no child {part!r}; children: {names}")
            node = node.children[names.index(part)]
        return node


@dataclass(frozen=True)
class RootSolution:
    """The root's resolved acceleration and its natural-form RMP.

    Attributes:
        qdd: ``q̈ = M⁺ f``, shape ``(n,)``.
        f: Root force, shape ``(n,)``.
        M: Root metric, shape ``(n, n)``.
    """

    qdd: np.ndarray
    f: np.ndarray
    M: np.ndarray


class RmpRoot(RmpNode):
    """The root of an RMP-tree: the configuration space ``q ∈ Rⁿ``.

    Args:
        dim: The configuration dimension ``n``.
        name: The root's name.
        rcond: Pseudo-inverse cut-off for resolve (see :func:`rmp_drake.core.rmp.resolve`).
    """

    def __init__(self, dim: int, name: str = "root", rcond: float = RESOLVE_RCOND) -> None:
        super().__init__(name, dim)
        self.rcond = rcond

    def pushforward(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Propagates ``(q, q̇)`` to every node: ``y_i = ψ_i(x)``, ``ẏ_i = J_i ẋ``.

        Raises:
            ValueError: if ``q`` or ``q̇`` has the wrong shape or a non-finite entry.
        """
        q = check_finite("q", q).reshape(-1)
        qd = check_finite("qd", qd).reshape(-1)
        if q.size != self.dim or qd.size != self.dim:
            raise ValueError(f"root of dim {self.dim} got q {q.shape} and qd {qd.shape}")
        self._pushforward(q[None], qd[None])

    def pullback(self) -> Rmp:
        """Pulls every leaf back to the root; returns the root's ``[f, M]`` (``K = 1``)."""
        rmp = self._pullback()
        if rmp is None:
            return Rmp(np.zeros((1, self.dim)), np.zeros((1, self.dim, self.dim)))
        return rmp

    def solve(self, q: np.ndarray, qd: np.ndarray) -> RootSolution:
        """Pushforward, pullback and resolve: returns ``q̈`` and the root ``[f, M]``."""
        self.pushforward(q, qd)
        rmp = self.pullback()
        f, M = rmp.f[0], rmp.M[0]
        return RootSolution(resolve(f, M, self.rcond), f, M)
