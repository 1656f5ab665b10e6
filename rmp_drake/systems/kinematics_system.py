"""``RmpKinematics``: the LeafSystem that computes every task space of an RMP-tree from the
plant state, once per step, for every leaf system to read (:mod:`rmp_drake.systems` shows the
data flow)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem

from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.finite_checks import (
    raise_if_out_of_range,
    state_in_range,
)


class RmpKinematics(LeafSystem):
    """Computes every task space of an RMP-tree from the plant state, once per step.

    .. pydrake_system::

        name: RmpKinematics
        input_ports:
        - state
        - other_state (when the root is a subset of the plant's velocities)
        - obstacle_poses (when the tree has obstacles)
        - obstacle_velocities (when the tree has obstacles)
        - perceived_obstacles (when the tree has perceived obstacles)
        output_ports:
        - task_spaces

    ``state`` is the root's state ``[q; v]`` (the plant state for a full root). For a
    subtree root (:class:`PlantTaskMaps` ``root_joints``), ``other_state`` is
    ``[q; v]`` of the plant's other coordinates (increasing index order): their motion
    enters every ``ẏ`` and ``J̇v``, not the Jacobians. ``obstacle_poses`` is an abstract
    ``list[RigidTransform]`` in the obstacles' registration order; left unconnected, the
    obstacles stay at their registered poses. ``obstacle_velocities`` is an abstract
    ``list[SpatialVelocity]`` (each obstacle frame's angular velocity and origin velocity,
    in world) in the same order; left unconnected, the obstacles are static.
    ``perceived_obstacles`` is a distance representation of the world seen by cameras
    (e.g. a :class:`~rmp_drake.perception.voxel_mapper.VoxelMapper`'s output); it must be
    connected or fixed. ``task_spaces`` is a ``dict[str, TaskSpaceBatch]`` (see
    :meth:`PlantTaskMaps.compute`), with ``"perceived_distance"`` added
    (:meth:`PlantTaskMaps.perceived_distances`).

    Args:
        task_maps: The registered task maps.
        active_sets: Give the distance kinds as active sets (``compute(active_only=True)``:
            only the instances within their leaves' cut-offs, with their ``instances``;
            :mod:`rmp_drake.kinematics.active_sets`). The leaf systems and the combiner then
            evaluate and pull back only those rows; the others would add exact zeros.
    """

    def __init__(self, task_maps: PlantTaskMaps, active_sets: bool = False) -> None:
        super().__init__()
        self.task_maps = task_maps
        self.active_sets = bool(active_sets)
        plant = task_maps.plant
        self._plant_context = plant.CreateDefaultContext()
        nv = task_maps.nv
        self._state = self.DeclareVectorInputPort("state", 2 * task_maps.nr)
        prerequisites = {self.input_port_ticket(self._state.get_index())}
        self._other = None
        self._root, self._external = task_maps.root, task_maps.external_velocities()
        self._x = np.zeros(2 * nv)  # the assembled plant state of a subtree root
        if task_maps.root is not None:
            self._other = self.DeclareVectorInputPort("other_state", 2 * self._external.size)
            prerequisites.add(self.input_port_ticket(self._other.get_index()))
        self._obstacles = self._velocities = None
        if task_maps.obstacles:
            default = [o.X_WO for o in task_maps.obstacles]
            self._obstacles = self.DeclareAbstractInputPort(
                "obstacle_poses", AbstractValue.Make(default)
            )
            self._velocities = self.DeclareAbstractInputPort(
                "obstacle_velocities",
                AbstractValue.Make([SpatialVelocity.Zero() for _ in task_maps.obstacles]),
            )
            prerequisites.add(self.input_port_ticket(self._obstacles.get_index()))
            prerequisites.add(self.input_port_ticket(self._velocities.get_index()))
        self._perceived = None
        if task_maps.perceived_obstacles:
            self._perceived = self.DeclareAbstractInputPort(
                "perceived_obstacles", AbstractValue.Make(None)
            )
            prerequisites.add(self.input_port_ticket(self._perceived.get_index()))
        self.DeclareAbstractOutputPort(
            "task_spaces",
            lambda: AbstractValue.Make({}),
            self._calc_task_spaces,
            prerequisites_of_calc=prerequisites,
        )

    def _plant_state(self, context) -> np.ndarray:
        """The full plant state ``[q; v]`` (the root's and, for a subtree, the others')."""
        x = self._state.Eval(context)
        if not state_in_range(x):
            raise_if_out_of_range("RmpKinematics", "state", "state", x)
        if self._other is None:
            return x
        other = self._other.Eval(context)
        if not state_in_range(other):
            raise_if_out_of_range("RmpKinematics", "other_state", "other_state", other)
        full, nv, nr = self._x, self.task_maps.nv, self.task_maps.nr
        full[self._root], full[nv + self._root] = x[:nr], x[nr:]
        ne = self._external.size
        full[self._external], full[nv + self._external] = other[:ne], other[ne:]
        return full

    def _obstacle_input(self, port, name: str, context):
        if not port.HasValue(context):
            return None
        values = port.Eval(context)
        expected = self.task_maps.obstacles
        if len(values) != len(expected):
            raise RuntimeError(
                f"RmpKinematics: input port {name!r} has {len(values)} entries; "
                f"expected {len(expected)} ({[o.name for o in expected]})"
            )
        return values

    def _calc_task_spaces(self, context, output) -> None:
        x = self._plant_state(context)
        task_maps = self.task_maps
        task_maps.plant.SetPositionsAndVelocities(self._plant_context, x)
        poses = velocities = None
        if self._obstacles is not None:
            poses = self._obstacle_input(self._obstacles, "obstacle_poses", context)
            velocities = self._obstacle_input(self._velocities, "obstacle_velocities", context)
        # compute() with q and v taken from the state (q̇ = v: nq = nv), not re-read.
        nq = task_maps.nv
        spaces = task_maps._compute(
            self._plant_context, x[:nq], x[nq:], poses, velocities, active_only=self.active_sets
        )
        if self._perceived is not None:
            spaces["perceived_distance"] = task_maps.perceived_distances(
                spaces["point"], self._perceived_field(context)
            )
        output.set_value(spaces)

    def _perceived_field(self, context):
        field = self._perceived.Eval(context) if self._perceived.HasValue(context) else None
        if field is None:
            raise RuntimeError(
                "RmpKinematics: input port 'perceived_obstacles' has no value; connect a "
                "VoxelMapper's 'perceived_obstacles' output (or fix a distance "
                "representation, e.g. an empty PointSetDistance for no obstacles)"
            )
        return field
