"""The controller Diagram of :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder`: from the
declared leaf groups to the wired systems.

:func:`resolve_groups` completes and checks the declared groups (the collision kind's
(control point, obstacle) distances and perceived distances with their default leaves,
each group's instances against its space's, the joint-space kinds merged into one
system); :func:`assemble_controller` sets the active-set cut-offs and wires
:class:`~rmp_drake.systems.kinematics_system.RmpKinematics`, one
:class:`~rmp_drake.systems.leaf_system.RmpLeafSystem` per kind and the
:class:`~rmp_drake.systems.combiner.PullbackCombiner` into the controller Diagram.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from rmp_drake.builder.defaults import default_collision
from rmp_drake.core.leaves.base import LeafRmp
from rmp_drake.kinematics.active_sets import instance_cutoffs
from rmp_drake.kinematics.task_maps import PlantTaskMaps
from rmp_drake.systems.combiner import PullbackCombiner
from rmp_drake.systems.kinematics_system import RmpKinematics
from rmp_drake.systems.leaf_system import (
    LeafGroup,
    RmpLeafSystem,
)

#: The task spaces a leaf can be put on (:meth:`PlantTaskMaps.compute`) and their
#: dimension (``None``: the root's, the plant's ``nv`` unless ``root_joints`` is given).
SPACES = {
    "origin": 3,
    "axis": 3,
    "point": 3,
    "distance": 1,
    "pair_distance": 1,
    "perceived_distance": 1,
    "joint": 1,
    "configuration": None,
}


#: The kinds on joint coordinates and the configuration (maps: rows of the identity), and
#: the one system that evaluates and sums them (``RmpLeafSystem(sum_to_configuration=True)``).
JOINT_SPACE_KINDS = ("joint_limits", "velocity_limits", "posture", "damping")
JOINT_SPACE = "joint_space"


def space_sizes(task_maps: PlantTaskMaps) -> dict[str, int]:
    """The number of registered instances of each space of :data:`SPACES`."""
    tm = task_maps
    C, O = len(tm.control_points), len(tm.obstacles)
    return {
        "origin": len(tm.origin_frames),
        "axis": len(tm.axis_frames),
        "point": C,
        "distance": C * O,
        "pair_distance": len(tm.point_pairs),
        "perceived_distance": C if tm.perceived_obstacles else 0,
        "joint": len(tm.joints),
        "configuration": 1,
    }


def _collision_group(
    task_maps: PlantTaskMaps, leaf: LeafRmp | None, excluded: set[tuple[int, int]]
) -> LeafGroup:
    """Every (control point, obstacle) distance, except those the self-collision rule
    excluded and those of points the root does not move (their Jacobian is zero)."""
    tm = task_maps
    C, O = len(tm.control_points), len(tm.obstacles)
    radii = np.array([p.radius for p in tm.control_points])
    moved = tm.points_moved_by_root()
    keep = np.array(
        [moved[c] and (c, o) not in excluded for c in range(C) for o in range(O)],
        dtype=bool,
    )
    indices = np.flatnonzero(keep)
    if leaf is None:
        leaf = default_collision(radii[indices // O], 1)
    elif getattr(leaf, "batch_size", None) not in (None, indices.size):
        raise ValueError(
            f"the collision leaf {type(leaf).__name__} has parameters for {leaf.batch_size} "
            f"instances but the tree has {C} control points × {O} obstacles = {C * O} "
            f"distances (point-major), of which it watches {indices.size}; give scalar "
            f"parameters or one per watched pair"
        )
    return LeafGroup("collision", "distance", indices, leaf)


def _perceived_group(task_maps: PlantTaskMaps, leaf: LeafRmp | None) -> LeafGroup:
    """One perceived distance per control point the root moves, with the collision leaf."""
    tm = task_maps
    if not tm.control_points:
        raise ValueError("add_perceived_obstacles: the tree has no control points")
    radii = np.array([p.radius for p in tm.control_points])
    indices = np.flatnonzero(tm.points_moved_by_root())
    if leaf is None:
        leaf = default_collision(radii[indices], 1)
    elif getattr(leaf, "batch_size", None) not in (None, indices.size):
        raise ValueError(
            f"add_perceived_obstacles: the collision leaf {type(leaf).__name__} has "
            f"parameters for {leaf.batch_size} instances but the perceived distances are "
            f"{indices.size} (one per control point the root moves); give scalar "
            f"parameters to share them"
        )
    return LeafGroup("perceived", "perceived_distance", indices, leaf)


def resolve_groups(
    task_maps: PlantTaskMaps,
    groups: dict[str, list[LeafGroup]],
    goal_ports: dict[str, dict[str, str]],
    collision_leaf: LeafRmp | None,
    excluded_distances: set[tuple[int, int]],
) -> tuple[dict[str, list[LeafGroup]], dict[str, dict[str, str]]]:
    """The controller's leaf kinds from the declared groups, checked (the inputs are not
    changed).

    Args:
        task_maps: The registered task maps.
        groups: The declared groups per kind.
        goal_ports: The declared goal ports per kind (``{port: "position" | "pose"}``).
        collision_leaf: The collision RMP of the obstacle and perceived distances
            (``None``: :func:`~rmp_drake.builder.defaults.default_collision`).
        excluded_distances: ``(control point, obstacle)`` distances left out of the
            collision kind.

    Returns:
        ``(groups, goal_ports)`` with the collision kind added (when there are control
        points and obstacles, or perceived obstacles) and the joint-space kinds
        (:data:`JOINT_SPACE_KINDS`) merged into the one kind :data:`JOINT_SPACE`.

    Raises:
        ValueError: if the tree has no leaves, a collision leaf's per-instance parameters
            do not match the distances it watches, or a group's indices exceed its
            space's instances.
    """
    tm = task_maps
    groups = dict(groups)
    goal_ports = dict(goal_ports)
    sizes = space_sizes(tm)
    if tm.control_points and tm.obstacles:
        groups["collision"] = [_collision_group(tm, collision_leaf, excluded_distances)]
        goal_ports["collision"] = {}
    if tm.perceived_obstacles:
        groups.setdefault("collision", []).append(_perceived_group(tm, collision_leaf))
        goal_ports["collision"] = {}
    for kind, kind_groups in groups.items():
        for group in kind_groups:
            size = sizes[group.space]
            if group.indices.size and int(group.indices.max()) >= size:
                raise ValueError(
                    f"{kind}: group {group.name!r} uses {group.space!r} instance "
                    f"{int(group.indices.max())} but the tree has {size} "
                    f"(indices 0..{size - 1})"
                )
    if not groups:
        raise ValueError("the RMP-tree has no leaves: add targets, obstacles or joint RMPs")
    # The joint-space kinds share one system, which sums them on the configuration space.
    joint_space = [g for kind in JOINT_SPACE_KINDS for g in groups.pop(kind, [])]
    if joint_space:
        groups[JOINT_SPACE] = joint_space
        goal_ports[JOINT_SPACE] = {}
    return groups, goal_ports


def _set_active_cutoffs(task_maps: PlantTaskMaps, groups: dict[str, list[LeafGroup]]) -> None:
    """Each distance instance's cut-off for the active sets, from the leaves reading it."""
    sizes = space_sizes(task_maps)
    for space in ("distance", "pair_distance"):
        readers = [
            (group.indices, group.leaf)
            for kind_groups in groups.values()
            for group in kind_groups
            if group.space == space
        ]
        if sizes[space]:
            task_maps.set_active_cutoffs(space, instance_cutoffs(sizes[space], readers))


def assemble_controller(
    task_maps: PlantTaskMaps,
    groups: dict[str, list[LeafGroup]],
    goal_ports: dict[str, dict[str, str]],
    rcond: float,
    active_sets: bool,
    name: str,
) -> Diagram:
    """The controller Diagram of resolved groups (:func:`resolve_groups`).

    Args:
        task_maps: The registered task maps.
        groups: The leaf kinds' groups; one :class:`RmpLeafSystem` per kind, named after
            it (:data:`JOINT_SPACE` sums its groups on the configuration space).
        goal_ports: Per kind, its goal inputs, exported under their names.
        rcond: Resolve's pseudo-inverse cut-off.
        active_sets: Evaluate the distance kinds as active sets (their cut-offs are set
            on ``task_maps`` here, from the leaves reading each instance).
        name: The Diagram's name.

    Returns:
        The Diagram with the ports listed in :mod:`rmp_drake.builder.rmpflow_builder`.
    """
    tm = task_maps
    if active_sets:
        _set_active_cutoffs(tm, groups)
    inner = DiagramBuilder()
    kinematics = inner.AddNamedSystem("kinematics", RmpKinematics(tm, active_sets))
    nr = tm.nr
    combiner = inner.AddNamedSystem("combiner", PullbackCombiner(nr, nr, list(groups), rcond))
    state_ports = [kinematics.GetInputPort("state"), combiner.GetInputPort("state")]
    inner.ExportInput(state_ports[0], "state")
    inner.ConnectInput("state", state_ports[1])
    if tm.root is not None:
        inner.ExportInput(kinematics.GetInputPort("other_state"), "other_state")
    if tm.obstacles:
        inner.ExportInput(kinematics.GetInputPort("obstacle_poses"), "obstacle_poses")
        inner.ExportInput(kinematics.GetInputPort("obstacle_velocities"), "obstacle_velocities")
    if tm.perceived_obstacles:
        inner.ExportInput(kinematics.GetInputPort("perceived_obstacles"), "perceived_obstacles")
    for kind, kind_groups in groups.items():
        system = inner.AddNamedSystem(
            kind,
            RmpLeafSystem(
                kind, kind_groups, goal_ports[kind], sum_to_configuration=kind == JOINT_SPACE
            ),
        )
        inner.Connect(kinematics.GetOutputPort("task_spaces"), system.GetInputPort("task_spaces"))
        inner.Connect(system.GetOutputPort("rmp"), combiner.GetInputPort(f"rmp_{kind}"))
        for port in goal_ports[kind]:
            inner.ExportInput(system.GetInputPort(port), port)
    inner.ExportOutput(combiner.GetOutputPort("desired_acceleration"), "desired_acceleration")
    inner.ExportOutput(combiner.GetOutputPort("root_rmp"), "root_rmp")
    diagram = inner.Build()
    diagram.set_name(name)
    return diagram
