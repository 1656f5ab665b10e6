"""``RmpLeafSystem``: one kind of leaf RMP as a LeafSystem, vectorized over its instances,
reading the shared ``task_spaces`` and its goal inputs and outputting the kind's RMPs
with their task maps' Jacobians (:class:`TaskSpaceRmp`) for the combiner."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from rmp_drake.core.leaves.base import (
    LeafRmp,
    evaluator,
)
from rmp_drake.core.rmp import Rmp
from rmp_drake.kinematics.task_space import TaskSpaceBatch
from rmp_drake.systems.finite_checks import (
    all_finite,
    raise_if_non_finite,
    raise_if_non_finite_goal,
)


@dataclass
class TaskSpaceRmp:
    """RMPs of one leaf kind with the Jacobians of their task maps (root = ``v``).

    Attributes:
        f: Forces, ``(K, m)``.
        M: Metrics, ``(K, m, m)``.
        J: Task-map Jacobians, ``(K, m, nv)``.
        Jdot_v: Task-map bias accelerations ``J̇v``, ``(K, m)``.
        identity: Whether every map is the identity (``J = I``, ``J̇v = 0``: the
            ``"configuration"`` space), so that the pullback adds ``f`` and ``M`` as they
            are (no ``M J`` or ``M J̇v`` products).
    """

    f: np.ndarray
    M: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    identity: bool = False


@dataclass
class LeafGroup:
    """Instances of one leaf RMP on a slice of one kind of task space.

    Attributes:
        name: Group name (a target name, ``"collision"``, ...).
        space: Task-space key (``"origin"``, ``"axis"``, ``"distance"``, ``"joint"``,
            ``"configuration"``).
        indices: Which instances of that space, shape ``(K,)``.
        leaf: The leaf RMP, vectorized over the ``K`` instances.
        goal_port: Name of the input port giving the goal (``None``: the goal is 0).
        goal_axes: For a pose goal: which axis each instance targets (``-1`` = origin).
    """

    name: str
    space: str
    indices: np.ndarray
    leaf: LeafRmp
    goal_port: str | None = None
    goal_axes: tuple[int, ...] = ()


def _as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """A contiguous increasing range as a slice (a view, no copy); else the indices."""
    indices = np.asarray(indices, dtype=int)
    if indices.size and np.array_equal(indices, np.arange(indices[0], indices[0] + indices.size)):
        return slice(int(indices[0]), int(indices[0]) + indices.size)
    return indices


@dataclass
class _Batch:
    """Groups evaluated by one leaf call: same space and same (shared-parameter) leaf.

    Attributes:
        space: Task-space key.
        leaf: The leaf RMP.
        groups: The groups, in their order.
        rows: The instances of ``space`` of all the groups (a slice when contiguous).
        goal_rows: Per instance, its goal's row in the goal matrix (``None``: no goals).
        evaluate: ``leaf._evaluate`` when ``leaf`` only validates before it (the inputs here
            are valid by construction and every output is checked), else ``leaf``.
    """

    space: str
    leaf: LeafRmp
    groups: list[LeafGroup]
    rows: slice | np.ndarray
    goal_rows: np.ndarray | None = None
    evaluate: object = None  # the leaf's unchecked evaluation (rmp_drake.core.leaves.base)
    # Active sets (a space with `instances`): the batch's instances sorted, and where each
    # sorted one is among the batch's (None: already sorted).
    sorted_rows: np.ndarray | None = None
    sort_order: np.ndarray | None = None

    def positions(self, instances: np.ndarray) -> tuple[slice | np.ndarray, np.ndarray]:
        """Which of a space's active ``instances`` (increasing) this batch reads, and where.

        Returns:
            ``(selected, positions)``: the rows of the active set that are the batch's
            instances (a slice when all of them are), and their positions among the
            batch's instances (the leaf's instances, its goal rows).
        """
        sorted_rows = self.sorted_rows
        if sorted_rows is None:
            rows = (
                np.arange(self.rows.start, self.rows.stop)
                if type(self.rows) is slice
                else self.rows
            )
            order = np.argsort(rows, kind="stable")
            self.sorted_rows = sorted_rows = rows[order]
            self.sort_order = None if np.array_equal(order, np.arange(order.size)) else order
        at = np.searchsorted(sorted_rows, instances)
        np.minimum(at, sorted_rows.size - 1, out=at)
        hit = sorted_rows[at] == instances
        selected: slice | np.ndarray = slice(None)
        if not hit.all():
            selected = np.flatnonzero(hit)
            at = at[selected]
        return selected, at if self.sort_order is None else self.sort_order[at]


class RmpLeafSystem(LeafSystem):
    """One kind of leaf RMP, vectorized over its instances: outputs their RMPs.

    .. pydrake_system::

        name: RmpLeafSystem
        input_ports:
        - task_spaces
        - <goal ports of the groups, e.g. p_WT_tcp (3) or X_WT_tcp (RigidTransform)>
        output_ports:
        - rmp

    The output is one :class:`TaskSpaceRmp` per leaf call (a list when there are several:
    the combiner stacks them with the other kinds' rows, so nothing is copied twice). A
    group's coordinate is ``y − goal``: position goals are 3-vector inputs ``p_WT_*``,
    pose goals abstract ``RigidTransform`` inputs ``X_WT_*`` (origin ``p_WT``, axis
    ``R_WT e_i``).

    Groups on the same space whose leaf is the same object with shared parameters
    (``batch_size is None``, e.g. one attractor for both arms' targets) are evaluated
    in one call of the leaf on their stacked instances; a leaf evaluates each instance
    independently, so this gives the same RMPs with fewer calls.

    ``sum_to_configuration=True`` (the joint-space kinds: joint limits, velocity limits,
    posture, damping, whose maps are rows of the identity, ``J̇v = 0``) pulls the groups
    back here, where it is an addition (docs/math.md §1.3: ``f[i] += f_k``,
    ``M[i, i] += M_k`` for the joint coordinate ``q_i``; ``f += f_k``, ``M += M_k`` on the
    configuration), and outputs one configuration-space RMP: one system and one
    combiner input for all of them.

    Args:
        kind: The kind's name (used in errors and the system name).
        groups: The groups of instances.
        goal_ports: ``{port name: "position" | "pose"}`` for the goal inputs to declare.
        sum_to_configuration: Sum joint and configuration groups into one RMP (above).
    """

    def __init__(
        self,
        kind: str,
        groups: list[LeafGroup],
        goal_ports: dict[str, str] | None = None,
        sum_to_configuration: bool = False,
    ) -> None:
        super().__init__()
        self.set_name(kind)
        self.kind = kind
        self.groups = groups
        self._sum = bool(sum_to_configuration)
        if self._sum and any(g.space not in ("joint", "configuration") for g in groups):
            spaces = sorted({g.space for g in groups})
            raise ValueError(
                f"{kind}: sum_to_configuration needs joint or configuration groups; got {spaces}"
            )
        self._spaces = self.DeclareAbstractInputPort("task_spaces", AbstractValue.Make({}))
        self._goals = {}
        self._goal_is_pose = {}
        for name, goal_kind in (goal_ports or {}).items():
            self._goal_is_pose[name] = goal_kind == "pose"
            if goal_kind == "position":
                self._goals[name] = self.DeclareVectorInputPort(name, 3)
            elif goal_kind == "pose":
                self._goals[name] = self.DeclareAbstractInputPort(
                    name, AbstractValue.Make(RigidTransform())
                )
            else:
                raise ValueError(f"goal port {name!r}: kind must be 'position' or 'pose'")
        self._batches = self._make_batches(groups)
        # The configuration space's map is the identity: the combiner adds f and M as they are.
        self._identity = bool(groups) and all(g.space == "configuration" for g in groups)
        self._joint_columns: tuple | None = None  # (the joint Jacobians, summation plan)
        self._goal_ports, self._zero_goal = self._plan_goals(), np.zeros((1, 3))
        # The goals of every batch's instances, recomputed only when a goal input changes.
        self._batch_goals = None
        if self._goal_ports:
            self._batch_goals = self.DeclareCacheEntry(
                "batch_goals",
                ValueProducer(allocate=lambda: AbstractValue.Make([]), calc=self._calc_batch_goals),
                prerequisites_of_calc={
                    self.input_port_ticket(self._goals[name].get_index())
                    for name, _ in self._goal_ports
                },
            )
        self.DeclareAbstractOutputPort("rmp", lambda: AbstractValue.Make(None), self._calc_rmp)

    def _plan_goals(self) -> list[tuple[str, bool]]:
        """Maps every goal to a row of the goal matrix, evaluated once per step.

        The matrix stacks a zero row (for instances without a goal), then per goal port
        in use its rows: ``[R_WT | p_WT]ᵀ`` for a pose (rows ``R_WT e_x, e_y, e_z, p_WT``)
        or ``p_WTᵀ`` for a position. Returns the ports in use, ``(name, is_pose)``.
        """
        ports, offsets, next_row = [], {}, 1
        for group in self.groups:
            name = group.goal_port
            if name is not None and name not in offsets:
                is_pose = self._goal_is_pose[name]
                ports.append((name, is_pose))
                offsets[name] = next_row
                next_row += 4 if is_pose else 1
        for batch in self._batches:
            if all(g.goal_port is None for g in batch.groups):
                continue
            rows = []
            for group in batch.groups:
                n = len(group.indices)
                if group.goal_port is None:
                    rows += [0] * n
                elif self._goal_is_pose[group.goal_port]:  # the origin (-1) or an axis
                    if len(group.goal_axes) != n:
                        raise ValueError(
                            f"group {group.name!r}: a pose goal needs one goal axis per instance"
                        )
                    start = offsets[group.goal_port]
                    rows += [start + (3 if axis < 0 else axis) for axis in group.goal_axes]
                else:
                    rows += [offsets[group.goal_port]] * n
            batch.goal_rows = np.array(rows, dtype=int)
        return ports

    def _goal_matrix(self, context) -> np.ndarray:
        """The goal matrix (see :meth:`_plan_goals`).

        Raises:
            RuntimeError: naming the goal port when it is neither connected nor fixed, or
                when an entry is non-finite (which entry, in the port's own terms:
                ``X_WT_right: rotation entry (1, 0) is NaN``, ``p_WT_left[2] is inf``).
        """
        values = []
        for name, is_pose in self._goal_ports:
            port = self._goals[name]
            if not port.HasValue(context):
                what = "a RigidTransform X_WT" if is_pose else "a 3-vector p_WT, world frame"
                raise RuntimeError(
                    f"{self.kind}: goal input port '{name}' is neither connected nor fixed: "
                    f"connect it or FixValue it ({what})"
                )
            raw = port.Eval(context)
            if is_pose:
                values.append(raw.GetAsMatrix34().T)
            else:
                values.append(np.asarray(raw, dtype=float).reshape(1, 3))
        if not all_finite(*values):
            for (name, is_pose), value in zip(self._goal_ports, values, strict=True):
                raise_if_non_finite_goal(self.kind, name, is_pose, value)
        return np.concatenate([self._zero_goal, *values])

    def _calc_batch_goals(self, context, cache_value) -> None:
        goals = self._goal_matrix(context)
        cache_value.set_value(
            [None if b.goal_rows is None else goals[b.goal_rows] for b in self._batches]
        )

    @staticmethod
    def _make_batches(groups: list[LeafGroup]) -> list[_Batch]:
        batches: list[_Batch] = []
        by_key: dict[tuple, _Batch] = {}
        for group in groups:
            shared = getattr(group.leaf, "batch_size", None) is None
            key = (group.space, id(group.leaf)) if shared else (id(group),)
            batch = by_key.get(key)
            if batch is None:
                batch = by_key[key] = _Batch(group.space, group.leaf, [], slice(0, 0))
                batches.append(batch)
            batch.groups.append(group)
        for batch in batches:
            batch.rows = _as_slice(np.concatenate([g.indices for g in batch.groups]))
            batch.evaluate = evaluator(batch.leaf)
        return batches

    def _calc_rmp(self, context, output) -> None:
        spaces: dict[str, TaskSpaceBatch] = self._spaces.Eval(context)
        goals = self._batch_goals.Eval(context) if self._batch_goals is not None else None
        if self._sum:
            output.set_value(self._summed(spaces))
            return
        parts = []
        for b, batch in enumerate(self._batches):
            space = spaces[batch.space]
            if space.instances is not None:  # an active set
                part = self._active_part(batch, space, None if goals is None else goals[b])
                if part is not None:
                    parts.append(part)
                continue
            rows = batch.rows
            if type(rows) is slice and rows.start == 0 and rows.stop == space.y.shape[0]:
                y, yd, J, Jdot_v = space.y, space.yd, space.J, space.Jdot_v  # all of them
            else:
                y, yd, J, Jdot_v = space.y[rows], space.yd[rows], space.J[rows], space.Jdot_v[rows]
            if goals is not None and goals[b] is not None:
                y = y - goals[b]
            rmp: Rmp = batch.evaluate(y, yd)
            if not all_finite(rmp.f, rmp.M):
                raise_if_non_finite(self.kind, "task_spaces", f=rmp.f, M=rmp.M)
            parts.append(TaskSpaceRmp(rmp.f, rmp.M, J, Jdot_v, self._identity))
        output.set_value(parts[0] if len(parts) == 1 else parts)

    def _active_part(
        self, batch: _Batch, space: TaskSpaceBatch, goals: np.ndarray | None
    ) -> TaskSpaceRmp | None:
        """The batch's RMPs on the active rows of ``space`` (``None``: it has none).

        The other instances are beyond their leaves' cut-offs, where the leaves are exactly
        zero (:mod:`rmp_drake.kinematics.active_sets`); a leaf with per-instance parameters is
        restricted to the active ones (:meth:`~rmp_drake.core.leaves.base.LeafRmp.take`).
        """
        if space.instances.size == 0:
            return None
        selected, positions = batch.positions(space.instances)
        if type(selected) is slice:
            y, yd, J, Jdot_v = space.y, space.yd, space.J, space.Jdot_v
        else:
            if selected.size == 0:
                return None
            y, yd = space.y[selected], space.yd[selected]
            J, Jdot_v = space.J[selected], space.Jdot_v[selected]
        if goals is not None:
            y = y - goals[positions]
        evaluate = batch.evaluate
        if getattr(batch.leaf, "batch_size", None) is not None:
            evaluate = evaluator(batch.leaf.take(positions))
        rmp: Rmp = evaluate(y, yd)
        if not all_finite(rmp.f, rmp.M):
            raise_if_non_finite(self.kind, "task_spaces", f=rmp.f, M=rmp.M)
        return TaskSpaceRmp(rmp.f, rmp.M, J, Jdot_v, self._identity)

    def _summed(self, spaces: dict[str, TaskSpaceBatch]) -> TaskSpaceRmp:
        """Every group pulled back to the configuration space (``sum_to_configuration``)."""
        configuration = spaces["configuration"]
        nv = configuration.J.shape[2]
        f, M = np.zeros(nv), np.zeros((nv, nv))
        diagonal = M.reshape(-1)[:: nv + 1]  # a view: M[i, i]
        rmps = []
        for batch, how in zip(self._batches, self._summation_plan(spaces), strict=True):
            space = spaces[batch.space]
            rows = batch.rows
            rmp: Rmp = batch.evaluate(space.y[rows], space.yd[rows])
            rmps.append(rmp)
            if how is None:  # the configuration space, J = I: the RMPs as they are
                f += rmp.f[0] if rmp.f.shape[0] == 1 else rmp.f.sum(axis=0)
                M += rmp.M[0] if rmp.M.shape[0] == 1 else rmp.M.sum(axis=0)
            elif how is Ellipsis:  # joint coordinate k is q_k, for every k
                f += rmp.f[:, 0]
                diagonal += rmp.M[:, 0, 0]
            else:  # joint coordinate k is q_how[k] (np.add.at: a joint may repeat)
                np.add.at(f, how, rmp.f[:, 0])
                np.add.at(diagonal, how, rmp.M[:, 0, 0])
        # One check of the sums: a non-finite entry of any RMP makes them non-finite.
        if not all_finite(f, M):
            for rmp in rmps:
                raise_if_non_finite(self.kind, "task_spaces", f=rmp.f, M=rmp.M)
            raise RuntimeError(f"{self.kind}: the summed RMP overflowed (its leaves' are finite)")
        return TaskSpaceRmp(f[None], M[None], configuration.J, configuration.Jdot_v, True)

    def _summation_plan(self, spaces: dict[str, TaskSpaceBatch]) -> list:
        """Per batch, where its RMPs add: ``None`` (configuration), ``...`` (joint ``k`` is
        velocity ``k``) or the velocity index of each joint instance.

        Found from the joint Jacobians (each row's 1), a constant array shared between
        steps (:meth:`~rmp_drake.kinematics.task_maps.PlantTaskMaps.compute`), so once.
        """
        joint = spaces.get("joint")
        key = None if joint is None else joint.J
        cached = self._joint_columns
        if cached is None or cached[0] is not key:
            plan = []
            for batch in self._batches:
                if batch.space == "configuration":
                    plan.append(None)
                    continue
                columns = np.argmax(joint.J[batch.rows, 0, :], axis=1)
                full = np.array_equal(columns, np.arange(joint.J.shape[2]))
                plan.append(Ellipsis if full else columns)
            cached = self._joint_columns = (key, plan)
        return cached[1]
