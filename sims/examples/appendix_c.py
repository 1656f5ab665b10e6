"""Appendix C on an arm built in this script: RMPflow with link-inertia leaves is
rigid-body dynamics.

Builds a 7-DOF arm from primitives (cylinder links with offset centres of mass) and, at
random states, compares the RMP-tree of link-inertia and gravity leaves
(:func:`rmp_drake.evaluation.dynamics.check_rigid_body_dynamics`) with Drake's
``CalcMassMatrix``, ``CalcBiasTerm`` and ``CalcGravityGeneralizedForces``; prints the
largest relative error of each.

    PYTHONPATH=. python sims/examples/appendix_c.py [--states 10] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.all import (
    FixedOffsetFrame,
    MultibodyPlant,
    RevoluteJoint,
    RigidTransform,
    SpatialInertia,
    UnitInertia,
)

from rmp_drake.evaluation.dynamics import check_rigid_body_dynamics

DOF = 7
LINK_LENGTH = 0.15


def make_arm() -> MultibodyPlant:
    """A finalized 7-DOF arm (joint axes z, y, x, ...) whose links' centres of mass are
    off their axes, so every term of the dynamics is exercised."""
    plant = MultibodyPlant(0.0)
    rng = np.random.default_rng(11)
    axes = ([0, 0, 1], [0, 1, 0], [1, 0, 0])
    parent, X_PJ = plant.world_body(), RigidTransform([0.0, 0.0, 0.1])
    for i in range(DOF):
        mass = 1.0 + 0.25 * i
        com = [0.02 * rng.normal(), 0.02 * rng.normal(), LINK_LENGTH / 2]
        inertia = UnitInertia.SolidCylinder(0.03, LINK_LENGTH, [0, 0, 1]) * mass
        link = plant.AddRigidBody(
            f"link{i}", SpatialInertia.MakeFromCentralInertia(mass, com, inertia)
        )
        frame = plant.AddFrame(FixedOffsetFrame(f"joint{i}_on_parent", parent.body_frame(), X_PJ))
        plant.AddJoint(RevoluteJoint(f"joint{i}", frame, link.body_frame(), axes[i % 3]))
        parent, X_PJ = link, RigidTransform([0.0, 0.0, LINK_LENGTH])
    plant.Finalize()
    return plant


def run(states: int = 10, seed: int = 0) -> dict[str, float]:
    """The largest relative error of each quantity over ``states`` random states."""
    plant = make_arm()
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    worst: dict[str, float] = {}
    for _ in range(states):
        plant.SetPositions(context, rng.uniform(-np.pi, np.pi, DOF))
        plant.SetVelocities(context, rng.normal(scale=2.0, size=DOF))
        for name, error in check_rigid_body_dynamics(plant, context).errors.items():
            worst[name] = max(worst.get(name, 0.0), error)
    return worst


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Runs the check and prints the largest relative errors."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    worst = run(args.states, args.seed)
    print(f"largest relative error over {args.states} random states (tree vs Drake):")
    for name, error in worst.items():
        print(f"  {name:<13} {error:.1e}")
    return worst


if __name__ == "__main__":
    main()
