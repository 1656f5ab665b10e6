"""The RMPflow LeafSystems: shared kinematics, one system per leaf kind, the combiner.

Data flow inside an RMPflow controller (see :mod:`rmp_drake.drake.builder`)::

    state ──► RmpKinematics ──task_spaces──► RmpLeafSystem (one per kind) ──rmp──┐
      │                                                                          ▼
      └───────────────────────────────────────────────────────────► PullbackCombiner
                                                          ├─► desired_acceleration
                                                          └─► root_rmp

Kinematics are computed once per state by :class:`RmpKinematics`'s cached output and
read by every leaf system; the combiner pulls back every leaf kind's RMPs (spec §1) in
one cache entry that both of its outputs read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.core.rmp import RESOLVE_RCOND, Rmp, resolve
from rmp_drake.drake.kinematics import PlantTaskMaps, TaskSpaceBatch


@dataclass
class TaskSpaceRmp:
    """RMPs of one leaf kind with the Jacobians of their task maps (root = ``v``).

    Attributes:
        f: Forces, ``(K, m)``.
        M: Metrics, ``(K, m, m)``.
        J: Task-map Jacobians, ``(K, m, nv)``.
        Jdot_v: Task-map bias accelerations ``J̇v``, ``(K, m)``.
    """

    f: np.ndarray
    M: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray


@dataclass
class RootRmp:
    """The root's natural-form RMP ``[f, M]`` and its resolved ``q̈ = M⁺f``."""

    f: np.ndarray
    M: np.ndarray
    qdd: np.ndarray


def _raise_if_non_finite(system: str, port: str, **arrays: np.ndarray) -> None:
    for name, array in arrays.items():
        if not np.all(np.isfinite(array)):
            index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
            raise RuntimeError(
                f"{system}: input port '{port}' gave a non-finite {name} at index {index}"
            )


class RmpKinematics(LeafSystem):
    """Computes every task space of an RMP-tree from the plant state, once per step.

    .. pydrake_system::

        name: RmpKinematics
        input_ports:
        - state
        - obstacle_poses (when the tree has obstacles)
        output_ports:
        - task_spaces

    ``state`` is the plant state ``[q; v]``. ``obstacle_poses`` is an abstract
    ``list[RigidTransform]`` in the obstacles' registration order; left unconnected,
    the obstacles stay at their registered poses. ``task_spaces`` is a
    ``dict[str, TaskSpaceBatch]`` (see :meth:`PlantTaskMaps.compute`).

    Args:
        task_maps: The registered task maps.
    """

    def __init__(self, task_maps: PlantTaskMaps) -> None:
        super().__init__()
        self.task_maps = task_maps
        plant = task_maps.plant
        self._plant_context = plant.CreateDefaultContext()
        n = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("state", n)
        prerequisites = {self.input_port_ticket(self._state.get_index())}
        self._obstacles = None
        if task_maps.obstacles:
            default = [o.X_WO for o in task_maps.obstacles]
            self._obstacles = self.DeclareAbstractInputPort(
                "obstacle_poses", AbstractValue.Make(default)
            )
            prerequisites.add(self.input_port_ticket(self._obstacles.get_index()))
        self.DeclareAbstractOutputPort(
            "task_spaces",
            lambda: AbstractValue.Make({}),
            self._calc_task_spaces,
            prerequisites_of_calc=prerequisites,
        )

    def _calc_task_spaces(self, context, output) -> None:
        x = self._state.Eval(context)
        _raise_if_non_finite("RmpKinematics", "state", state=x)
        plant = self.task_maps.plant
        plant.SetPositionsAndVelocities(self._plant_context, x)
        poses = None
        if self._obstacles is not None and self._obstacles.HasValue(context):
            poses = self._obstacles.Eval(context)
            if len(poses) != len(self.task_maps.obstacles):
                raise RuntimeError(
                    f"RmpKinematics: input port 'obstacle_poses' has {len(poses)} poses; "
                    f"expected {len(self.task_maps.obstacles)} "
                    f"({[o.name for o in self.task_maps.obstacles]})"
                )
        output.set_value(self.task_maps.compute(self._plant_context, poses))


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


class RmpLeafSystem(LeafSystem):
    """One kind of leaf RMP, vectorized over its instances: outputs their RMPs.

    .. pydrake_system::

        name: RmpLeafSystem
        input_ports:
        - task_spaces
        - <goal ports of the groups, e.g. p_WT_tcp (3) or X_WT_tcp (RigidTransform)>
        output_ports:
        - rmp

    The output is a :class:`TaskSpaceRmp` with every group's instances stacked. A
    group's coordinate is ``y − goal``: position goals are 3-vector inputs ``p_WT_*``,
    pose goals abstract ``RigidTransform`` inputs ``X_WT_*`` (origin ``p_WT``, axis
    ``R_WT e_i``).

    Args:
        kind: The kind's name (used in errors and the system name).
        groups: The groups of instances.
        goal_ports: ``{port name: "position" | "pose"}`` for the goal inputs to declare.
    """

    def __init__(
        self, kind: str, groups: list[LeafGroup], goal_ports: dict[str, str] | None = None
    ) -> None:
        super().__init__()
        self.set_name(kind)
        self.kind = kind
        self.groups = groups
        self._spaces = self.DeclareAbstractInputPort("task_spaces", AbstractValue.Make({}))
        self._goals = {}
        for name, goal_kind in (goal_ports or {}).items():
            if goal_kind == "position":
                self._goals[name] = self.DeclareVectorInputPort(name, 3)
            elif goal_kind == "pose":
                self._goals[name] = self.DeclareAbstractInputPort(
                    name, AbstractValue.Make(RigidTransform())
                )
            else:
                raise ValueError(f"goal port {name!r}: kind must be 'position' or 'pose'")
        self.DeclareAbstractOutputPort("rmp", lambda: AbstractValue.Make(None), self._calc_rmp)

    def _goal(self, context, group: LeafGroup, m: int) -> np.ndarray:
        port = self._goals[group.goal_port]
        value = port.Eval(context)
        if isinstance(value, RigidTransform):
            R, p = value.rotation().matrix(), value.translation()
            goal = np.stack([p if axis < 0 else R[:, axis] for axis in group.goal_axes])
        else:
            goal = np.broadcast_to(np.asarray(value, dtype=float), (len(group.indices), m))
        _raise_if_non_finite(self.kind, group.goal_port, goal=goal)
        return goal

    def _calc_rmp(self, context, output) -> None:
        spaces: dict[str, TaskSpaceBatch] = self._spaces.Eval(context)
        parts = []
        for group in self.groups:
            space = spaces[group.space]
            idx = group.indices
            y, yd = space.y[idx], space.yd[idx]
            if group.goal_port is not None:
                y = y - self._goal(context, group, y.shape[1])
            rmp: Rmp = group.leaf(y, yd)
            _raise_if_non_finite(self.kind, "task_spaces", f=rmp.f, M=rmp.M)
            parts.append((rmp, space.J[idx], space.Jdot_v[idx]))
        output.set_value(self._stack(parts))

    @staticmethod
    def _stack(parts) -> TaskSpaceRmp:
        if len(parts) == 1:
            rmp, J, b = parts[0]
            return TaskSpaceRmp(rmp.f, rmp.M, J, b)
        dims = {p[0].dim for p in parts}
        if len(dims) != 1:  # groups of different dimensions: keep them apart
            return [TaskSpaceRmp(r.f, r.M, J, b) for r, J, b in parts]
        return TaskSpaceRmp(
            np.concatenate([p[0].f for p in parts]),
            np.concatenate([p[0].M for p in parts]),
            np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]),
        )


def pullback_to_root(rmp: TaskSpaceRmp, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """``Σ Jᵀ(f − M J̇v)`` and ``Σ JᵀMJ`` of one leaf kind's stacked RMPs (spec §1)."""
    K, m, _ = rmp.J.shape
    g = rmp.f - np.matmul(rmp.M, rmp.Jdot_v[:, :, None])[:, :, 0]
    J_flat = rmp.J.reshape(K * m, nv)
    return J_flat.T @ g.reshape(K * m), J_flat.T @ np.matmul(rmp.M, rmp.J).reshape(K * m, nv)


class PullbackCombiner(LeafSystem):
    """Pulls every leaf kind's RMPs back to the root and resolves ``q̈ = M⁺f``.

    .. pydrake_system::

        name: PullbackCombiner
        input_ports:
        - state
        - rmp_<kind> (one per leaf kind)
        output_ports:
        - desired_acceleration
        - root_rmp

    ``desired_acceleration`` is ``q̈`` (``nv``); ``root_rmp`` a :class:`RootRmp`. Both
    read one cache entry, so the pullback runs once per step. A non-finite ``state``
    raises ``RuntimeError`` naming the port before anything is computed.

    Args:
        nq: Number of positions.
        nv: Number of velocities (the root dimension).
        kinds: Names of the leaf kinds; input ``rmp_<kind>`` is declared for each.
        rcond: Resolve's pseudo-inverse cut-off.
    """

    def __init__(self, nq: int, nv: int, kinds: list[str], rcond: float = RESOLVE_RCOND) -> None:
        super().__init__()
        self.nv, self.rcond = nv, rcond
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self._rmps = {
            k: self.DeclareAbstractInputPort(f"rmp_{k}", AbstractValue.Make(None)) for k in kinds
        }
        tickets = {
            self.input_port_ticket(p.get_index()) for p in [self._state, *self._rmps.values()]
        }
        self._root = self.DeclareCacheEntry(
            "root_rmp",
            ValueProducer(allocate=self._allocate_root, calc=self._calc_root),
            prerequisites_of_calc=tickets,
        )
        root_ticket = {self._root.ticket()}
        self.DeclareVectorOutputPort(
            "desired_acceleration",
            BasicVector(nv),
            lambda c, out: out.SetFromVector(self._root.Eval(c).qdd),
            prerequisites_of_calc=root_ticket,
        )
        self.DeclareAbstractOutputPort(
            "root_rmp",
            self._allocate_root,
            lambda c, out: out.set_value(self._root.Eval(c)),
            prerequisites_of_calc=root_ticket,
        )

    def _allocate_root(self) -> AbstractValue:
        nv = self.nv
        return AbstractValue.Make(RootRmp(np.zeros(nv), np.zeros((nv, nv)), np.zeros(nv)))

    def _calc_root(self, context, cache_value) -> None:
        _raise_if_non_finite("PullbackCombiner", "state", state=self._state.Eval(context))
        f, M = np.zeros(self.nv), np.zeros((self.nv, self.nv))
        for kind, port in self._rmps.items():
            value = port.Eval(context)
            for rmp in value if isinstance(value, list) else [value]:
                _raise_if_non_finite("PullbackCombiner", f"rmp_{kind}", f=rmp.f, M=rmp.M)
                df, dM = pullback_to_root(rmp, self.nv)
                f += df
                M += dM
        qdd = resolve(f, M, self.rcond)
        cache_value.set_value(RootRmp(f, M, qdd))
