"""One controller from several subtree controllers (seed Appendix F: one RMP-tree per arm).

Each subtree controller is built by :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder` with
``root_joints`` (its own root, e.g. one arm's joints): it reads its own ``state`` and the
rest of the plant as ``other_state``, so the other arm's motion is external to it (its
control points are moving obstacles to the self-collision RMPs, docs/math.md §1.8).
:func:`combine_subtree_controllers` wires such controllers into one Diagram with the
plant-wide ports of a single controller, so the drives and simulations take it as they
are::

    state ──► Demux into each subtree's (state, other_state) ──► subtree controllers
                                                       desired_acceleration_i ──► q̈ (stacked)
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder


def _selection(rows: np.ndarray, n: int) -> np.ndarray:
    """The ``(len(rows), n)`` matrix picking ``rows`` of a vector of length ``n``."""
    S = np.zeros((rows.size, n))
    S[np.arange(rows.size), rows] = 1.0
    return S


def combine_subtree_controllers(
    subtrees: dict[str, tuple[RmpFlowBuilder, Diagram]],
    builder: DiagramBuilder | None = None,
    name: str = "rmpflow_subtrees",
) -> Diagram:
    """Assembles subtree controllers whose roots partition the plant's velocities.

    .. pydrake_system::

        name: rmpflow_subtrees
        input_ports:
        - state
        - <every other input of the subtrees, shared by name (goals, obstacle_poses, ...)>
        output_ports:
        - desired_acceleration
        - root_rmp_<subtree name> (one per subtree)

    ``state`` is the plant state ``[q; v]``; ``desired_acceleration`` the plant's ``q̈``,
    each subtree's ``q̈`` in its root's coordinates. Inputs of the same name in several
    subtrees (``obstacle_poses``, ``obstacle_velocities``) are one input.

    Args:
        subtrees: ``{name: (builder, controller)}``: each controller built by its builder
            with ``root_joints``.
        builder: Add the Diagram to this builder when given.
        name: The Diagram's name.

    Returns:
        The combined controller.

    Raises:
        ValueError: if the subtrees are on different plants, or their roots overlap or
            leave a velocity of the plant out (naming it).
    """
    if not subtrees:
        raise ValueError("combine_subtree_controllers: no subtrees")
    plants = {id(rmp.plant) for rmp, _ in subtrees.values()}
    if len(plants) != 1:
        raise ValueError("combine_subtree_controllers: the subtrees are on different plants")
    plant = next(iter(subtrees.values()))[0].plant
    nv = plant.num_velocities()
    owner = np.full(nv, -1)
    names = list(subtrees)
    for k, (rmp, _) in enumerate(subtrees.values()):
        root = rmp.task_maps.root
        if root is None:
            raise ValueError(f"subtree {names[k]!r} has the whole plant as its root")
        taken = root[owner[root] >= 0]
        if taken.size:
            raise ValueError(
                f"subtrees {names[owner[taken[0]]]!r} and {names[k]!r} share the velocity "
                f"{_velocity_name(plant, int(taken[0]))}"
            )
        owner[root] = k
    if np.any(owner < 0):
        missing = [_velocity_name(plant, int(i)) for i in np.flatnonzero(owner < 0)]
        raise ValueError(f"no subtree has the velocities {missing} in its root")

    inner = DiagramBuilder()
    n = 2 * nv
    state_inputs = []  # every port that reads the plant state
    accelerations = inner.AddNamedSystem("desired_acceleration", Adder(len(subtrees), nv))
    exported: set[str] = set()
    for k, (label, (rmp, controller)) in enumerate(subtrees.items()):
        tm = rmp.task_maps
        root, external = tm.root, tm.external_velocities()
        inner.AddNamedSystem(label, controller)
        own = inner.AddNamedSystem(
            f"{label}_state", MatrixGain(_selection(np.concatenate([root, nv + root]), n))
        )
        other = inner.AddNamedSystem(
            f"{label}_other_state",
            MatrixGain(_selection(np.concatenate([external, nv + external]), n)),
        )
        state_inputs += [own.get_input_port(), other.get_input_port()]
        inner.Connect(own.get_output_port(), controller.GetInputPort("state"))
        inner.Connect(other.get_output_port(), controller.GetInputPort("other_state"))
        scatter = inner.AddNamedSystem(f"{label}_qdd", MatrixGain(_selection(root, nv).T))
        inner.Connect(controller.GetOutputPort("desired_acceleration"), scatter.get_input_port())
        inner.Connect(scatter.get_output_port(), accelerations.get_input_port(k))
        inner.ExportOutput(controller.GetOutputPort("root_rmp"), f"root_rmp_{label}")
        for i in range(controller.num_input_ports()):
            port = controller.get_input_port(i)
            if port.get_name() in ("state", "other_state"):
                continue
            if port.get_name() in exported:
                inner.ConnectInput(port.get_name(), port)
            else:
                inner.ExportInput(port, port.get_name())
                exported.add(port.get_name())
    inner.ExportInput(state_inputs[0], "state")
    for port in state_inputs[1:]:
        inner.ConnectInput("state", port)
    inner.ExportOutput(accelerations.get_output_port(), "desired_acceleration")
    diagram = inner.Build()
    diagram.set_name(name)
    if builder is not None:
        builder.AddSystem(diagram)
    return diagram


def _velocity_name(plant, index: int) -> str:
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.velocity_start() <= index < joint.velocity_start() + joint.num_velocities():
            return f"{index} ({joint.name()})"
    return str(index)  # pragma: no cover - every velocity belongs to a joint


__all__ = ["combine_subtree_controllers"]
