"""Collision measurement of the benchmark, over the states of a trial.

The benchmark (:mod:`rmp_drake.benchmark.run`) asks two questions of every control step of
a trial: the smallest signed distance between any robot collision geometry and any
obstacle (table and cylinders), the benchmark's collision measure; and the smallest
distance between two robot geometries (arm against arm, arms against the torso: the
self-collision the YuMi controller avoids by default), reported beside it.

:class:`ExactCollisionChecker` answers both with the exact clearance checker of
:mod:`rmp_drake.evaluation.clearance` (closed forms, certified GJK and exact separating axes
on the shapes, poses and collision filters SceneGraph declares; docs/clearance.md):
*every* state's smallest distance is exact (to the certified tolerance,
``rmp_drake.geometry.shape_distance.DEFAULT_TOLERANCE``), not only those near contact,
at about 0.1 ms per state. SceneGraph's own FCL queries are not used: they misread
some capsule–cylinder distances by centimetres and occasionally throw (issue 16).

:func:`sphere_scene_distances` (the control-point spheres against the scene's primitive
obstacles) is kept for the diagnostics of ``sims/bench_failures.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmp_drake.scenario.model import Scenario
from rmp_drake.simulation.clearance_report import yumi_clearance_checker
from rmp_drake.yumi.model import (
    YumiScene,
    build_yumi_scene,
)


@dataclass(frozen=True)
class StateClearances:
    """The exact clearances of a trial's states.

    Attributes:
        obstacle: Smallest robot–obstacle signed distance per state ``(N,)`` (m; < 0: in
            collision).
        robot: Smallest robot–robot signed distance per state ``(N,)`` (m; the unfiltered
            pairs between the arms and between each arm and the torso).
        uncertified: Exact evaluations whose positive value could not be certified to the
            tolerance (each still a lower bound); 0 in every benchmark run so far.
    """

    obstacle: np.ndarray
    robot: np.ndarray
    uncertified: int


def _cylinders_and_boxes(scenario: Scenario):
    """The scene's cylinders ``(c (K,3), radius (K,), half length (K,))`` and table box."""
    cyl = scenario.obstacles
    c = np.array([o.p_WC for o in cyl], dtype=float).reshape(-1, 3)
    r = np.array([o.radius for o in cyl], dtype=float)
    h = np.array([o.length / 2 for o in cyl], dtype=float)
    box_c = np.asarray(scenario.table.p_WB, dtype=float)
    box_h = np.asarray(scenario.table.size, dtype=float) / 2
    return (c, r, h), (box_c, box_h)


def sphere_scene_distances(scenario: Scenario, p_WC: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Signed distances of spheres to the scene's vertical cylinders and axis-aligned table.

    Args:
        scenario: The scene (its ``obstacles`` are vertical cylinders, its ``table`` an
            axis-aligned box, as :func:`rmp_drake.yumi.model.add_scene` registers them).
        p_WC: Sphere centres, shape ``(..., 3)``.
        radii: Sphere radii, broadcastable to ``p_WC.shape[:-1]``.

    Returns:
        The smallest signed distance of each sphere to any obstacle, shape
        ``p_WC.shape[:-1]`` (negative: the sphere overlaps an obstacle).
    """
    (c, r, h), (box_c, box_h) = _cylinders_and_boxes(scenario)
    p = np.asarray(p_WC, dtype=float)[..., None, :]  # (..., 1, 3)
    best = np.full(p.shape[:-2], np.inf)
    if len(r):
        d = p - c  # (..., K, 3)
        dr = np.hypot(d[..., 0], d[..., 1]) - r
        dz = np.abs(d[..., 2]) - h
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        inside = np.minimum(np.maximum(dr, dz), 0.0)
        best = np.min(outside + inside, axis=-1)
    qb = np.abs(p[..., 0, :] - box_c) - box_h
    box = np.linalg.norm(np.maximum(qb, 0.0), axis=-1) + np.minimum(qb.max(axis=-1), 0.0)
    return np.minimum(best, box) - np.asarray(radii, dtype=float)


class ExactCollisionChecker:
    """Exact robot–obstacle and robot–robot clearances of many states of one scene.

    Args:
        scenario: The scene.
        scene: Its built scene (built here when omitted).
    """

    def __init__(self, scenario: Scenario, scene: YumiScene | None = None) -> None:
        self.scenario = scenario
        self.scene = scene or build_yumi_scene(scenario)
        self.clearance = yumi_clearance_checker(
            self.scene.plant, self.scene.scene_graph, self.scene.diagram
        )

    def clearances(self, q: np.ndarray) -> StateClearances:
        """The exact clearances of the states ``q`` ``(N, nq)``."""
        result = self.clearance.check(np.atleast_2d(np.asarray(q, dtype=float)))
        return StateClearances(result.robot_obstacle(), result.robot_robot(), result.uncertified)

    def min_signed_distance(self, q: np.ndarray) -> np.ndarray:
        """The smallest robot–obstacle signed distance per state ``(N,)`` (m), exact."""
        return self.clearances(q).obstacle


def make_collision_checker(
    scenario: Scenario, scene: YumiScene | None = None
) -> ExactCollisionChecker:
    """The benchmark's checker for a scene."""
    return ExactCollisionChecker(scenario, scene)
