"""RMPflow with link-inertia leaves is rigid-body dynamics (docs/math.md §4, Appendix C).

Give every body ``B`` of a plant a leaf on its body twist ``V_B = (ω, v_Bo)`` (both
expressed in ``B``) whose metric is the body's constant spatial inertia ``M_B`` about
``Bo`` and whose force is minus the Newton–Euler bias, ``[−V_B ×* (M_B V_B), M_B]``.
Pulled back through the body Jacobians ``J_B`` (with their ``J̇v``) to the generalized
velocities, the root's RMP is ``[−C(q, v) v, H(q)]``: the mass matrix and the Coriolis
and centrifugal forces. A leaf per body on its centre-of-mass position with the
potential ``Φ = −m g·p_cm`` (force ``m g``, metric 0) adds the generalized gravity forces
``τ_g``, and resolving the sum gives the free motion ``v̇ = H⁻¹(τ_g − C v)``.

:func:`check_rigid_body_dynamics` builds both trees at a plant context and compares them
with Drake's ``CalcMassMatrix``, ``CalcBiasTerm`` and ``CalcGravityGeneralizedForces``:
a strong check of a tree's Jacobians and of the pullback's ``J̇ẋ`` term.

Example::

    check = check_rigid_body_dynamics(plant, context)
    assert check.max_error < 1e-10, check

The trees' root coordinate is the plant's generalized velocity ``v`` (their maps hold
the kinematics of the given context), so any plant works, floating bases included.
Drake's mass matrix includes joint actuators' reflected (rotor) inertia, which no link
leaf models: compare plants without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

from rmp_drake.core.rmp import Rmp
from rmp_drake.core.task_map import (
    PrecomputedMap,
    TaskMapValue,
)
from rmp_drake.core.tree import RmpRoot


def newton_euler_bias(M_B: np.ndarray, V_B: np.ndarray) -> np.ndarray:
    """The body-frame Newton–Euler bias force ``V ×* (M V)`` for ``V = (ω, v)``, ``M`` about Bo.

    Args:
        M_B: Spatial inertia about ``Bo`` in ``B``, ``(6, 6)`` (rotational block first).
        V_B: Spatial velocity ``(ω, v_Bo)`` in ``B``, ``(6,)``.
    """
    w, v = V_B[:3], V_B[3:]
    h = M_B @ V_B  # (angular, linear) momentum
    return np.concatenate([np.cross(w, h[:3]) + np.cross(v, h[3:]), np.cross(w, h[3:])])


def _bodies(plant: MultibodyPlant) -> list:
    """Every body of the plant but the world."""
    world = int(plant.world_body().index())
    return [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies()) if i != world]


def link_inertia_tree(plant: MultibodyPlant, context) -> RmpRoot:
    """The tree of link-inertia leaves at ``context``: its root RMP is ``[−C v, H]``.

    One child per body (every body but the world), reached through the body's spatial
    Jacobian in body coordinates ``J_B = diag(R_BW, R_BW) J_W`` with
    ``J̇_B v = diag(R_BW, R_BW) J̇_W v − (0, ω_B × v_B)``
    (``d/dt (R_BW V_W) = R_BW A_W − ω_B × (R_BW V_W)``), carrying the leaf
    ``[−V_B ×* (M_B V_B), M_B]``.

    Args:
        plant: A finalized MultibodyPlant.
        context: Its context (positions and velocities are read).

    Returns:
        An :class:`~rmp_drake.core.tree.RmpRoot` on ``v`` whose maps hold this state's
        kinematics: ``solve(np.zeros(nv), v)`` pulls back and resolves.
    """
    world = plant.world_frame()
    kV = JacobianWrtVariable.kV
    v = plant.GetVelocities(context)
    root = RmpRoot(plant.num_velocities(), name="link_inertia")
    for body in _bodies(plant):
        frame = body.body_frame()
        R_BW = body.EvalPoseInWorld(context).rotation().inverse().matrix()
        J_W = plant.CalcJacobianSpatialVelocity(context, kV, frame, np.zeros(3), world, world)
        A_W = plant.CalcBiasSpatialAcceleration(context, kV, frame, np.zeros(3), world, world)
        blocks = np.kron(np.eye(2), R_BW)
        J_B = blocks @ J_W
        V_B = J_B @ v
        bias_B = blocks @ np.concatenate([A_W.rotational(), A_W.translational()])
        bias_B[3:] -= np.cross(V_B[:3], V_B[3:])  # (the rotational part: ω × ω = 0)
        M_B = body.CalcSpatialInertiaInBodyFrame(context).CopyToFullMatrix6()
        force = -newton_euler_bias(M_B, V_B)

        def inertia_leaf(x, xd, force=force, M_B=M_B):
            return Rmp(force[None], M_B[None])

        value = TaskMapValue(V_B[None], J_B[None], bias_B[None])
        root.add_child(body.name(), PrecomputedMap(value), inertia_leaf)
    return root


def gravity_tree(plant: MultibodyPlant, context) -> RmpRoot:
    """The tree of gravity leaves at ``context``: its root force is ``τ_g``, its metric 0.

    One child per body on its centre-of-mass position ``p_WBcm`` (Jacobian and bias from
    Drake), carrying ``[m g, 0]``: the GDS with ``Φ = −m g·p_cm`` and no metric.

    Args:
        plant: A finalized MultibodyPlant.
        context: Its context.

    Returns:
        An :class:`~rmp_drake.core.tree.RmpRoot` on ``v`` (as :func:`link_inertia_tree`).
    """
    world = plant.world_frame()
    kV = JacobianWrtVariable.kV
    g_W = plant.gravity_field().gravity_vector()
    root = RmpRoot(plant.num_velocities(), name="gravity")
    for body in _bodies(plant):
        frame = body.body_frame()
        p_BcmB = body.CalcCenterOfMassInBodyFrame(context)
        p_WBcm = body.EvalPoseInWorld(context) @ p_BcmB
        J = plant.CalcJacobianTranslationalVelocity(context, kV, frame, p_BcmB, world, world)
        bias = plant.CalcBiasTranslationalAcceleration(context, kV, frame, p_BcmB, world, world)
        force = body.get_mass(context) * g_W

        def gravity_leaf(x, xd, force=force):
            return Rmp(force[None], np.zeros((1, 3, 3)))

        value = TaskMapValue(p_WBcm[None], J[None], np.reshape(bias, (1, 3)))
        root.add_child(body.name(), PrecomputedMap(value), gravity_leaf)
    return root


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """``max|a − b| / max|b|`` (the absolute error when ``b = 0``)."""
    scale = float(np.max(np.abs(b))) if b.size else 0.0
    error = float(np.max(np.abs(a - b))) if b.size else 0.0
    return error / scale if scale > 0 else error


@dataclass(frozen=True)
class RigidBodyDynamicsCheck:
    """The Appendix C trees' root quantities next to Drake's, at one state.

    Attributes:
        mass_matrix: ``(H from the tree, CalcMassMatrix)``, each ``(nv, nv)``.
        bias: ``(−f of the inertia tree, CalcBiasTerm)``: ``C(q, v) v``, each ``(nv,)``.
        gravity: ``(f of the gravity tree, CalcGravityGeneralizedForces)``, each ``(nv,)``.
        acceleration: ``(q̈ resolved from both trees, H⁻¹(τ_g − C v) from Drake's
            quantities)``, each ``(nv,)``.
    """

    mass_matrix: tuple[np.ndarray, np.ndarray]
    bias: tuple[np.ndarray, np.ndarray]
    gravity: tuple[np.ndarray, np.ndarray]
    acceleration: tuple[np.ndarray, np.ndarray]

    @property
    def errors(self) -> dict[str, float]:
        """Relative error of each quantity: ``max|tree − Drake| / max|Drake|``."""
        return {
            name: _relative_error(*getattr(self, name))
            for name in ("mass_matrix", "bias", "gravity", "acceleration")
        }

    @property
    def max_error(self) -> float:
        """The largest of :attr:`errors`."""
        return max(self.errors.values())


def check_rigid_body_dynamics(plant: MultibodyPlant, context) -> RigidBodyDynamicsCheck:
    """Builds the Appendix C trees at ``context`` and compares them with Drake.

    Args:
        plant: A finalized MultibodyPlant (without reflected rotor inertia, see the module
            docstring).
        context: Its context; its positions and velocities are the state compared.

    Returns:
        The tree's and Drake's mass matrix, bias term, gravity forces and free
        acceleration; :attr:`RigidBodyDynamicsCheck.max_error` summarizes them.
    """
    nv = plant.num_velocities()
    v = plant.GetVelocities(context)
    inertia = link_inertia_tree(plant, context)
    gravity = gravity_tree(plant, context)
    # Both trees under one root: their pullbacks add (the sum's q̈ is the free motion).
    combined = RmpRoot(nv, name="rigid_body_dynamics")
    for tree in (inertia, gravity):
        for child in tree.children:
            combined.add_child(f"{tree.name}/{child.name}", child.task_map, child.policy)
    zeros = np.zeros(nv)
    inertia_root = inertia.solve(zeros, v)
    H_tree, f_inertia = inertia_root.M, inertia_root.f
    tau_g_tree = gravity.solve(zeros, v).f
    qdd_tree = combined.solve(zeros, v).qdd
    H = plant.CalcMassMatrix(context)
    Cv = plant.CalcBiasTerm(context)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    return RigidBodyDynamicsCheck(
        mass_matrix=(H_tree, H),
        bias=(-f_inertia, Cv),
        gravity=(tau_g_tree, tau_g),
        acceleration=(qdd_tree, np.linalg.solve(H, tau_g - Cv)),
    )
