"""The authors' 2-D example in pure core: a particle reaches a goal around a circle.

The RMP-tree of the RMPflow authors' public example (goal reaching while avoiding an
obstacle), built from :mod:`rmp_drake.core` alone (no Drake): the root is the particle's
position ``q ∈ R²``; a :class:`~rmp_drake.core.leaves.BarrierCollisionRmp` (the Section
3.6 barrier, their ``CollisionAvoidance``) sits on the normalized distance
``‖q − c‖/R − 1`` to the unit circle and a uniform-metric
:class:`~rmp_drake.core.leaves.AttractorRmp` (their ``GoalAttractorUni``) on
``q − q_goal``, both with the authors' parameters. The particle starts at (2.5, −3.2)
moving with (−1, 1) and the closed loop ``q̈ = RMPflow(q, q̇)`` is integrated with RK4 for
40 s. The script prints the final distance to the goal and the smallest distance to the
circle.

    PYTHONPATH=. python sims/examples/particle_2d.py [--duration 40] [--step 0.01]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from rmp_drake.core import RmpRoot, SphereDistanceMap, TargetOffsetMap
from rmp_drake.core.leaves import AttractorRmp, BarrierCollisionRmp

GOAL = np.array([-3.0, 3.0])
OBSTACLE_CENTER = np.array([0.0, 0.0])
OBSTACLE_RADIUS = 1.0
START, START_VELOCITY = np.array([2.5, -3.2]), np.array([-1.0, 1.0])


def build_tree() -> RmpRoot:
    """The tree: root ``q``; barrier on the normalized distance; attractor on ``q − goal``.

    The parameters are the authors' defaults, under this project's names (docs/policies.md):
    barrier ``rest_fraction`` ε = 0.2, ``gain`` α = 1e-5, ``damping`` η = 0; attractor
    ``weight_goal`` w_u = 10, ``weight_far`` w_l = 1, ``blend_length`` σ = 1,
    ``sharpness`` (their α) = 1, ``damping`` (their η) = 2, ``gain`` = 1.
    """
    root = RmpRoot(dim=2)
    distance = SphereDistanceMap([OBSTACLE_CENTER], [OBSTACLE_RADIUS], normalized=True)
    root.add_child("collision_avoidance", distance, BarrierCollisionRmp(rest_fraction=0.2))
    attractor = AttractorRmp(
        2,
        metric="uniform",
        gain=1.0,
        damping=2.0,
        sharpness=1.0,
        weight_goal=10.0,
        weight_far=1.0,
        blend_length=1.0,
    )
    root.add_child("goal_attractor", TargetOffsetMap(GOAL), attractor)
    return root


@dataclass(frozen=True)
class Result:
    """The integrated trajectory.

    Attributes:
        q: Positions, ``(N + 1, 2)``.
        qd: Velocities, ``(N + 1, 2)``.
        goal_distance: ``‖q − goal‖`` at the end.
        min_clearance: The smallest ``‖q − c‖ − R`` along the trajectory (> 0: no contact).
    """

    q: np.ndarray
    qd: np.ndarray
    goal_distance: float
    min_clearance: float


def simulate(duration: float = 40.0, step: float = 0.01) -> Result:
    """Integrates ``q̈ = RMPflow(q, q̇)`` from the authors' start with classical RK4."""
    root = build_tree()

    def rhs(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return qd, root.solve(q, qd).qdd

    q, qd = START.copy(), START_VELOCITY.copy()
    qs, qds = [q], [qd]
    for _ in range(int(round(duration / step))):
        k1 = rhs(q, qd)
        k2 = rhs(q + 0.5 * step * k1[0], qd + 0.5 * step * k1[1])
        k3 = rhs(q + 0.5 * step * k2[0], qd + 0.5 * step * k2[1])
        k4 = rhs(q + step * k3[0], qd + step * k3[1])
        q = q + step / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + step / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        qs.append(q)
        qds.append(qd)
    q_all, qd_all = np.array(qs), np.array(qds)
    clearance = np.linalg.norm(q_all - OBSTACLE_CENTER, axis=1) - OBSTACLE_RADIUS
    return Result(q_all, qd_all, float(np.linalg.norm(q - GOAL)), float(clearance.min()))


def main(argv: list[str] | None = None) -> Result:
    """Runs the example and prints what it reached."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated seconds")
    parser.add_argument("--step", type=float, default=0.01, help="RK4 step (s)")
    args = parser.parse_args(argv)
    result = simulate(args.duration, args.step)
    print(
        f"after {args.duration:g} s: distance to the goal {result.goal_distance:.2e}, "
        f"smallest distance to the circle {result.min_clearance:.3f} (R = {OBSTACLE_RADIUS:g})"
    )
    return result


if __name__ == "__main__":
    main()
