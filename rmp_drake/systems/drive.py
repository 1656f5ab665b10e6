"""Two ways to drive a plant with an RMPflow controller's ``desired_acceleration``.

- Kinematic (:func:`add_kinematic_drive`): ``q̈`` is integrated exactly, as in the paper's
  experiments; the plant supplies only kinematics and geometry (its SceneGraph poses
  come from the integrated ``q``).
- Dynamic (:func:`add_computed_torque_drive`): MultibodyPlant physics with gravity, the
  torque from Drake's ``InverseDynamics`` (``τ = M(q)q̈ + C(q, v)v − τ_g(q)``) applied as
  generalized force.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.rendering import MultibodyPositionToGeometryPose


class KinematicIntegrator(LeafSystem):
    """Integrates ``q̈`` exactly: the plant is a double integrator ``(q, v)' = (v, q̈)``.

    .. pydrake_system::

        name: KinematicIntegrator
        input_ports:
        - desired_acceleration
        output_ports:
        - state

    With ``time_step > 0`` the state ``[q; v]`` is discrete: ``q̈`` is sampled at the start
    of each step and held, and ``q⁺ = q + h v + ½h²q̈``, ``v⁺ = v + h q̈`` is the exact
    solution for the held acceleration (a controller running at ``1/h`` Hz). With
    ``time_step = 0`` the state is continuous and the simulator's (error-controlled)
    integrator solves the closed loop ``q̈ = RMPflow(q, q̇)`` itself, so the result
    approaches the continuous-time system the stability theory is about; stiff leaves
    (barrier metrics near contact) then get small steps only where they need them.

    Args:
        nq: Number of positions (``= nv``).
        time_step: Update period (s), ``≥ 0`` (0: continuous).
        q0: Initial positions (default zeros).
    """

    def __init__(self, nq: int, time_step: float, q0: np.ndarray | None = None) -> None:
        super().__init__()
        if not time_step >= 0:
            raise ValueError(f"KinematicIntegrator: time_step must be ≥ 0, got {time_step}")
        self.nq, self.time_step = nq, time_step
        x0 = np.zeros(2 * nq)
        if q0 is not None:
            x0[:nq] = np.asarray(q0, dtype=float).reshape(nq)
        self._qdd = self.DeclareVectorInputPort("desired_acceleration", nq)
        if time_step > 0:
            self._state = self.DeclareDiscreteState(BasicVector(x0))
            self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
            self.DeclareStateOutputPort("state", self._state)
        else:
            self._state = self.DeclareContinuousState(BasicVector(x0), nq, nq, 0)
            self.DeclareStateOutputPort("state", self._state)

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:
        """``(q, v)' = (v, q̈)`` (continuous mode; nothing in discrete mode)."""
        if self.time_step > 0:
            return
        x = context.get_continuous_state_vector().CopyToVector()
        a = self._qdd.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([x[self.nq :], a]))

    def _update(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._state).get_value()
        a = self._qdd.Eval(context)
        h, n = self.time_step, self.nq
        q, v = x[:n], x[n:]
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([q + h * v + 0.5 * h * h * a, v + h * a])
        )

    def set_state(self, context, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Sets ``[q; v]`` in this system's context (``v`` defaults to zeros)."""
        v = np.zeros(self.nq) if v is None else v
        x = np.concatenate([q, v])
        if self.time_step > 0:
            context.get_mutable_discrete_state(self._state).SetFromVector(x)
        else:
            context.get_mutable_continuous_state_vector().SetFromVector(x)


def add_kinematic_drive(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph | None,
    controller: Diagram,
    time_step: float,
    q0: np.ndarray | None = None,
) -> KinematicIntegrator:
    """Closes the loop kinematically: controller → integrator → controller (and SceneGraph).

    The plant supplies kinematics and geometry only. Keep it *out* of ``builder``
    (``plant = MultibodyPlant(0.0)``; ``plant.RegisterAsSourceForSceneGraph(scene_graph)``
    with ``scene_graph = builder.AddSystem(SceneGraph())``): a plant inside the diagram
    would have its own (unused) dynamics simulated. When ``scene_graph`` is given, the plant's
    geometry poses are driven from the integrated ``q`` (so visualizers and SceneGraph
    queries see the integrated motion); the plant's own ``geometry_pose`` connection is
    replaced.

    Returns:
        The integrator; its output ``state`` is the robot state.
    """
    nq = plant.num_positions()
    integrator = builder.AddNamedSystem(
        "kinematic_integrator", KinematicIntegrator(nq, time_step, q0)
    )
    builder.Connect(integrator.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(
        controller.GetOutputPort("desired_acceleration"),
        integrator.GetInputPort("desired_acceleration"),
    )
    if scene_graph is not None:
        to_pose = builder.AddNamedSystem(
            "positions_to_poses", MultibodyPositionToGeometryPose(plant, input_multibody_state=True)
        )
        builder.Connect(integrator.GetOutputPort("state"), to_pose.get_input_port())
        pose_port = scene_graph.get_source_pose_port(plant.get_source_id())
        if builder.IsConnectedOrExported(pose_port):
            # AddMultibodyPlantSceneGraph wired the plant's own (unsimulated) poses.
            builder.Disconnect(plant.get_geometry_pose_output_port(), pose_port)
        builder.Connect(
            to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id())
        )
    return integrator


def add_computed_torque_drive(
    builder: DiagramBuilder, plant: MultibodyPlant, controller: Diagram
) -> InverseDynamics:
    """Closes the loop dynamically through Drake's ``InverseDynamics`` (computed torque).

    The plant (in ``builder``, with gravity as configured) integrates its own dynamics;
    ``InverseDynamics`` turns ``desired_acceleration`` into generalized forces, applied at
    the plant's ``applied_generalized_force`` input.

    Returns:
        The inverse-dynamics system.
    """
    inverse_dynamics = builder.AddNamedSystem(
        "inverse_dynamics",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
    )
    builder.Connect(plant.get_state_output_port(), controller.GetInputPort("state"))
    builder.Connect(
        plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
    )
    builder.Connect(
        controller.GetOutputPort("desired_acceleration"),
        inverse_dynamics.get_input_port_desired_acceleration(),
    )
    builder.Connect(
        inverse_dynamics.get_output_port_generalized_force(),
        plant.get_applied_generalized_force_input_port(),
    )
    return inverse_dynamics
