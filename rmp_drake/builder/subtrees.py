"""One controller from several subtree controllers (seed Appendix F: one RMP-tree per arm).

Each subtree controller is built by :class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder` with
``root_joints`` (its own root, e.g. one arm's joints): it reads its own ``state`` and the
rest of the plant as ``other_state``, so the other arm's motion is external to it (its
control points are moving obstacles to the self-collision RMPs, docs/math.md §1.8).
:func:`combine_subtree_controllers` wires such controllers into one Diagram with the
plant-wide ports of a single controller, so the drives and simulations take it as they
are::

    state ──► Selector: each subtree's (state, other_state) ──► subtree controllers
              desired_acceleration_i ──► Selector ──► q̈ (each velocity from its subtree)
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Selector, SelectorParams

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder


def _check_partition(subtrees: dict[str, tuple[RmpFlowBuilder, Diagram]]):
    """The subtrees' plant, once their roots are checked to partition its velocities.

    Raises:
        ValueError: see :func:`combine_subtree_controllers`.
    """
    if not subtrees:
        raise ValueError("combine_subtree_controllers: no subtrees")
    plants = {id(rmp.plant) for rmp, _ in subtrees.values()}
    if len(plants) != 1:
        raise ValueError("combine_subtree_controllers: the subtrees are on different plants")
    plant = next(iter(subtrees.values()))[0].plant
    owner = np.full(plant.num_velocities(), -1)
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
    return plant


def _picks(port: int, offsets: np.ndarray) -> list[SelectorParams.OutputSelection]:
    """The entries ``offsets`` of the selector input ``port``, in order."""
    return [
        SelectorParams.OutputSelection(input_port_index=port, input_offset=int(i)) for i in offsets
    ]


def _state_selector(subtrees: dict[str, tuple[RmpFlowBuilder, Diagram]], nv: int) -> Selector:
    """From the plant state ``[q; v]``, each subtree's ``state`` (its root's ``[q; v]``) and
    ``other_state`` (the other velocities' ``[q; v]``): outputs ``2k`` and ``2k + 1``."""
    outputs = []
    for label, (rmp, _) in subtrees.items():
        root, external = rmp.task_maps.root, rmp.task_maps.external_velocities()
        for port, rows in (("state", root), ("other_state", external)):
            outputs.append(
                SelectorParams.OutputPortParams(
                    name=f"{label}_{port}", selections=_picks(0, np.concatenate([rows, nv + rows]))
                )
            )
    inputs = [SelectorParams.InputPortParams(name="state", size=2 * nv)]
    return Selector(SelectorParams(inputs=inputs, outputs=outputs))


def _acceleration_selector(
    subtrees: dict[str, tuple[RmpFlowBuilder, Diagram]], nv: int
) -> Selector:
    """The plant's ``q̈`` from each subtree's (input ``k``: its root's coordinates)."""
    owner, offset = np.zeros(nv, dtype=int), np.zeros(nv, dtype=int)
    inputs = []
    for k, (label, (rmp, _)) in enumerate(subtrees.items()):
        root = rmp.task_maps.root
        owner[root], offset[root] = k, np.arange(root.size)
        inputs.append(SelectorParams.InputPortParams(name=label, size=int(root.size)))
    selections = [
        SelectorParams.OutputSelection(input_port_index=int(k), input_offset=int(i))
        for k, i in zip(owner, offset, strict=True)
    ]
    output = SelectorParams.OutputPortParams(name="desired_acceleration", selections=selections)
    return Selector(SelectorParams(inputs=inputs, outputs=[output]))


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
    subtrees (``obstacle_poses``, ``obstacle_velocities``) are one input. Drake
    ``Selector`` systems split the state and gather the accelerations.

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
    nv = _check_partition(subtrees).num_velocities()
    inner = DiagramBuilder()
    states = inner.AddNamedSystem("subtree_states", _state_selector(subtrees, nv))
    accelerations = inner.AddNamedSystem(
        "desired_acceleration", _acceleration_selector(subtrees, nv)
    )
    exported: set[str] = set()
    for k, (label, (_, controller)) in enumerate(subtrees.items()):
        inner.AddNamedSystem(label, controller)
        inner.Connect(states.get_output_port(2 * k), controller.GetInputPort("state"))
        inner.Connect(states.get_output_port(2 * k + 1), controller.GetInputPort("other_state"))
        inner.Connect(
            controller.GetOutputPort("desired_acceleration"), accelerations.get_input_port(k)
        )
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
    inner.ExportInput(states.get_input_port(0), "state")
    inner.ExportOutput(accelerations.get_output_port(0), "desired_acceleration")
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
