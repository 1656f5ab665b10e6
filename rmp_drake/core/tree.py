"""The RMP-tree: pushforward, pullback and resolve (docs/math.md §1).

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

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmp_drake.core.rmp import (
    RESOLVE_RCOND,
    Rmp,
    _resolve_valid,
    check_finite,
)
from rmp_drake.core.task_map import (
    AffineMap,
    TaskMap,
    TaskMapValue,
)

#: A leaf policy: ``(x, ẋ)`` of shape ``(K, m)`` to the natural-form RMPs of the K instances.
LeafPolicy = Callable[[np.ndarray, np.ndarray], Rmp]


def pullback_terms(
    f: np.ndarray, M: np.ndarray, J: np.ndarray, Jdot_xdot: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The per-instance pullback terms ``g = f − M J̇ẋ`` and ``M J`` (docs/math.md §1.3).

    Args:
        f: Child forces, ``(K, m)``.
        M: Child metrics, ``(K, m, m)``.
        J: Map Jacobians, ``(K, m, n)``.
        Jdot_xdot: Map velocity products ``J̇ẋ``, ``(K, m)``; ``None`` when the map is
            affine (``J̇ẋ = 0``: ``g = f``).

    Returns:
        ``g`` of shape ``(K, m)`` and ``M J`` of shape ``(K, m, n)``; the pullback is
        ``Σ Jᵀg`` and ``Σ JᵀMJ``.
    """
    if M.shape[1] == 1:  # 1-D spaces: the products with M are elementwise
        M1 = M[:, :, 0]
        g = f if Jdot_xdot is None else f - M1 * Jdot_xdot
        return g, M1[:, :, None] * J
    g = f if Jdot_xdot is None else f - np.matmul(M, Jdot_xdot[:, :, None])[:, :, 0]
    return g, np.matmul(M, J)


def pullback(rmp: Rmp, value: TaskMapValue, parent_batch_size: int) -> Rmp:
    """Pulls child RMPs back through their task map (docs/math.md §1.3).

    ``f = Σ Jᵀ(f_c − M_c J̇ẋ)`` and ``M = Σ Jᵀ M_c J``. The ``− M_c J̇ẋ`` term is what
    makes the parent's resolved acceleration reproduce the child's policy; dropping
    it is the inconsistency of docs/math.md §1.3 and Section 5.1.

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
    g, MJ = pullback_terms(rmp.f, rmp.M, J, None if value.affine else value.Jdot_xdot)
    if parent_batch_size == 1:
        J_flat = J.reshape(K * m, n)
        # One matmul does Σ_k J_kᵀ (M_k J_k): the batched node's whole pullback.
        return Rmp._trusted(
            (J_flat.T @ g.reshape(K * m))[None], (J_flat.T @ MJ.reshape(K * m, n))[None]
        )
    if parent_batch_size != K:
        raise ValueError(f"pullback: parent batch {parent_batch_size} is neither 1 nor {K}")
    Jt = J.transpose(0, 2, 1)
    return Rmp._trusted(np.matmul(Jt, g[:, :, None])[:, :, 0], np.matmul(Jt, MJ))


class _AffineGroup:
    """Sibling nodes with :class:`AffineMap` edges from one parent point, fused.

    Their maps are evaluated as one product of the stacked rows, and their RMPs pulled
    back as one (``J̇ẋ = 0``): ``f = A_allᵀ f_all``, ``M = A_allᵀ (M A)_all``. The
    children's values and pulled-back RMPs are those of the per-child path (to rounding).
    """

    def __init__(self, children: list[RmpNode]) -> None:
        self.children = children
        maps = [c.task_map for c in children]
        self.A_rows = np.concatenate([tm._A_rows for tm in maps])
        self.b = np.concatenate([tm._b_flat for tm in maps])
        bounds = np.cumsum([0] + [tm._A_rows.shape[0] for tm in maps])
        # Per child: (node, A, shared zero J̇ẋ, its rows, (K, m)).
        self.entries = [
            (c, c.task_map.A, c.task_map._zero_jdot, slice(int(a), int(b)), c.task_map.A.shape[:2])
            for c, a, b in zip(children, bounds[:-1], bounds[1:], strict=True)
        ]
        self.unit = all(tm.output_dim == 1 for tm in maps)

    def pushforward(self, x: np.ndarray, xd: np.ndarray) -> None:
        """``y = A x + b`` and ``ẏ = A ẋ`` of every child from the one parent point."""
        y_all = self.A_rows @ x[0] + self.b
        yd_all = self.A_rows @ xd[0]
        make = TaskMapValue._trusted
        for child, A, zero, rows, shape in self.entries:
            y, yd = y_all[rows].reshape(shape), yd_all[rows].reshape(shape)
            child.map_value = make(y, A, zero, True)
            if child.children:
                child._pushforward(y, yd)
            else:  # a leaf: its state is all there is to push
                child.x, child.xd = y, yd

    def pullback(self) -> tuple[np.ndarray, np.ndarray, int] | None:
        """``(f, M, rank bound)`` of the children pulled back into the parent, or ``None``."""
        fs, Ms, rank, any_rmp = [], [], 0, False
        for child, _, _, _, (K, m) in self.entries:
            if child.children:
                rmp, child_rank = child._pullback()
            elif child._policy is not None:  # a leaf: its policy's RMP
                rmp, child_rank = child._policy(child.x, child.xd), K * m
            else:
                rmp = None
            if rmp is None:  # no policy below: zero rows
                fs.append(np.zeros(K * m))
                Ms.append(np.zeros(K * m) if self.unit else np.zeros((K, m, m)))
                continue
            if rmp.f.shape != (K, m):
                raise ValueError(f"pullback: RMP shape {rmp.f.shape} does not match map {(K, m)}")
            any_rmp, rank = True, rank + child_rank
            fs.append(rmp.f.reshape(K * m))
            Ms.append(rmp.M.reshape(K * m) if self.unit else rmp.M)
        if not any_rmp:
            return None
        f_all = np.concatenate(fs)
        if self.unit:  # 1-D spaces: M A is a row scaling
            MA = np.concatenate(Ms)[:, None] * self.A_rows
        else:
            MA = np.concatenate(
                [
                    np.matmul(M, c.task_map.A).reshape(-1, self.A_rows.shape[1])
                    for M, c in zip(Ms, self.children, strict=True)
                ]
            )
        return self.A_rows.T @ f_all, self.A_rows.T @ MA, rank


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
        batch_size: int | None = 1,
    ) -> None:
        self.name = name
        self.dim = int(dim)
        self.batch_size = batch_size
        self.task_map = task_map
        self.children: list[RmpNode] = []
        self.x: np.ndarray | None = None
        self.xd: np.ndarray | None = None
        self.map_value: TaskMapValue | None = None
        self._plan: tuple | None = None  # (key, groups, other children)
        self._fused: tuple | None = None  # (groups, others) if the last pushforward fused
        self.policy = policy

    @property
    def policy(self) -> LeafPolicy | None:
        """The leaf policy evaluated on this node's state (``None``: none).

        Setting it checks a :class:`~rmp_drake.core.leaves.base.LeafRmp`'s ``dim`` and
        ``batch_size`` against the node's (``ValueError`` naming both).
        """
        return self._policy

    @policy.setter
    def policy(self, policy: LeafPolicy | None) -> None:
        if policy is not None:
            if not callable(policy):
                raise ValueError(
                    f"node {self.name!r}: the policy must be callable (x, ẋ) -> Rmp; got {policy!r}"
                )
            kind = type(policy).__name__
            dim = getattr(policy, "dim", None)
            if isinstance(dim, int | np.integer) and dim != self.dim:
                raise ValueError(
                    f"node {self.name!r}: the leaf {kind} is {dim}-D but the node's space is "
                    f"{self.dim}-D (its task map gives {self.dim} coordinates per instance)"
                )
            K = getattr(policy, "batch_size", None)
            if (
                isinstance(K, int | np.integer)
                and self.batch_size is not None
                and K != self.batch_size
            ):
                raise ValueError(
                    f"node {self.name!r}: the leaf {kind} has parameters for {K} instances but "
                    f"the node has {self.batch_size}"
                )
        self._policy = policy

    def add_child(self, name: str, task_map: TaskMap, policy: LeafPolicy | None = None) -> RmpNode:
        """Adds and returns a child node reached through ``task_map``.

        Args:
            name: Child name, unique among this node's children.
            task_map: The map from this node's space to the child's.
            policy: Optional leaf policy on the child space.

        Raises:
            ValueError: if the name is taken, or, before anything is added, if the map's
                input dimension is not this node's, its number of instances cannot pair
                with this node's (it must be 1, this node's, or the map's own with this
                node having 1), or the policy's ``dim`` or ``batch_size`` does not match
                the child's space.
        """
        if any(c.name == name for c in self.children):
            raise ValueError(f"node {self.name!r} already has a child named {name!r}")
        output_dim = getattr(task_map, "output_dim", None)
        if not callable(task_map) or not isinstance(output_dim, int | np.integer):
            raise ValueError(
                f"add_child({name!r}): task_map must be a TaskMap (e.g. AffineMap, "
                f"TargetOffsetMap, SphereDistanceMap, CallableMap); got {task_map!r}"
            )
        kind = type(task_map).__name__
        n = getattr(task_map, "input_dim", None)
        if n is not None and n != self.dim:
            raise ValueError(
                f"add_child({name!r}): the map {kind} takes {n}-D input but node "
                f"{self.name!r} is {self.dim}-D"
            )
        K_map, K_parent = getattr(task_map, "batch_size", None), self.batch_size
        # Instances pair up as numpy broadcasts them (module task_map): one parent instance
        # to K children, K to K, or a map of one instance applied to each of K parents.
        if K_map is None or K_map == 1:
            K = K_parent if K_parent is not None else K_map
        elif K_parent is None or K_parent in (1, K_map):
            K = K_map
        else:
            raise ValueError(
                f"add_child({name!r}): the map {kind} has {K_map} instances but node "
                f"{self.name!r} has {K_parent}; a map pairs one parent instance with its K "
                f"instances, or K with K"
            )
        child = RmpNode(name, int(output_dim), task_map, None, K)
        child.policy = policy  # (checked before the child is attached)
        self.children.append(child)
        return child

    def _children_plan(self) -> tuple[list[_AffineGroup], list[RmpNode]]:
        """The children whose affine maps are fused (two or more), and the others.

        Re-planned whenever the children or their maps change.
        """
        key = tuple(id(c.task_map) for c in self.children)
        if self._plan is None or self._plan[0] != key:
            affine = [c for c in self.children if type(c.task_map).__call__ is AffineMap.__call__]
            if len(affine) >= 2:
                others = [c for c in self.children if c not in affine]
                self._plan = (key, [_AffineGroup(affine)], others)
            else:
                self._plan = (key, [], list(self.children))
        return self._plan[1], self._plan[2]

    def _pushforward(self, x: np.ndarray, xd: np.ndarray) -> None:
        self.x, self.xd = x, xd
        if not self.children:
            return
        groups, others = self._children_plan()
        if groups and x.shape[0] == 1:
            self._fused = (groups, others)
            for group in groups:
                group.pushforward(x, xd)
        else:
            self._fused, others = None, self.children
        for child in others:
            value = child.task_map(x, xd)
            child.map_value = value
            child._pushforward(value.y, value.velocity(xd))

    def _pullback(self) -> tuple[Rmp | None, int]:
        """This node's RMP (its policy's plus every child's pulled back; ``None`` if none)
        and a bound on its metric's rank (the number of leaf coordinates below it)."""
        K = self.x.shape[0]
        children = self.children
        if not children:  # a leaf: its policy's RMP as it is
            policy = self._policy  # (the attribute: this runs per node per solve)
            if policy is None:
                return None, 0
            return policy(self.x, self.xd), K * self.dim
        f = M = None
        rank = 0
        if self._policy is not None:
            rmp = self._policy(self.x, self.xd)
            f, M, rank = rmp.f, rmp.M, K * self.dim
        if self._fused is not None:
            groups, children = self._fused
            for group in groups:
                pulled = group.pullback()
                if pulled is None:
                    continue
                f_g, M_g, rank_g = pulled
                f, M = (f_g[None], M_g[None]) if f is None else (f + f_g, M + M_g)
                rank += rank_g
        for child in children:
            child_rmp, child_rank = child._pullback()
            if child_rmp is None:
                continue
            pulled = pullback(child_rmp, child.map_value, K)
            f, M = (pulled.f, pulled.M) if f is None else (f + pulled.f, M + pulled.M)
            rank += child_rank
        if f is None:
            return None, 0
        return Rmp._trusted(f, M), rank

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
    """The root's natural-form RMP ``[f, M]`` and its resolved acceleration ``q̈ = M⁺f``.

    Returned by :meth:`RmpRoot.solve` and held by the Drake combiner's ``root_rmp`` output
    (:class:`~rmp_drake.systems.combiner.PullbackCombiner`).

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
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.asarray(qd, dtype=float).reshape(-1)
        if not math.isfinite(q.sum() + qd.sum()):  # (a NaN or inf makes the sum non-finite)
            check_finite("q", q)
            check_finite("qd", qd)
        if q.size != self.dim or qd.size != self.dim:
            raise ValueError(f"root of dim {self.dim} got q {q.shape} and qd {qd.shape}")
        self._pushforward(q[None], qd[None])

    def pullback(self) -> Rmp:
        """Pulls every leaf back to the root; returns the root's ``[f, M]`` (``K = 1``)."""
        return self._pullback_with_rank()[0]

    def _pullback_with_rank(self) -> tuple[Rmp, int]:
        rmp, rank = self._pullback()
        if rmp is None:
            return Rmp(np.zeros((1, self.dim)), np.zeros((1, self.dim, self.dim))), 0
        return rmp, rank

    def solve(self, q: np.ndarray, qd: np.ndarray) -> RootSolution:
        """Pushforward, pullback and resolve: returns ``q̈`` and the root ``[f, M]``.

        When fewer leaf coordinates than root dimensions sit below the root, its metric
        is singular by construction and resolve goes straight to the pseudo-inverse
        (its Cholesky fast path could only fail; the result is the same).
        """
        self.pushforward(q, qd)
        rmp, rank = self._pullback_with_rank()
        f, M = rmp.f[0], rmp.M[0]
        if not math.isfinite(f.sum() + M.sum()):  # (a NaN or inf makes the sum non-finite)
            check_finite("resolve: f", f)
            check_finite("resolve: M", M)
        return RootSolution(
            _resolve_valid(f, M, self.rcond, may_be_definite=rank >= self.dim), f, M
        )
