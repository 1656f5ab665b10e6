"""Robot–obstacle collision measurement of the benchmark, over the states of a trial.

The benchmark (:mod:`rmp_drake.apps.bench`) asks one question of every control step of
a trial: the smallest signed distance between any robot collision geometry and any
obstacle (table and cylinders). :class:`CollisionChecker` is that interface, batched
over states; :func:`make_collision_checker` picks the implementation the benchmark uses
through :data:`CHECKER`, **the one line to change** to switch to another checker
(e.g. an exact one).

:class:`SceneGraphCollisionChecker` answers with SceneGraph's
``ComputeSignedDistancePairwiseClosestPoints``, made cheap by a sphere prefilter: the
control-point spheres (``models/yumi/control_points.yaml``) contain every moving robot
collision geometry (the model's containment criterion), so a sphere's signed distance
to an obstacle is a lower bound of the distance of the geometry it covers. Only states
whose smallest sphere distance is below :data:`PREFILTER_MARGIN` are queried; the others
are collision-free with at least that margin. Robot geometry on bodies welded to the
world (the torso) does not move; its distance is measured once.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from pydrake.geometry import GeometrySet, Role

from rmp_drake.scenario import Scenario
from rmp_drake.yumi import OBSTACLE_PREFIX, YumiScene, build_yumi_scene, load_control_points

#: States whose control-point spheres are all at least this far (m) from every obstacle
#: are not queried (their geometry is at least as far, by containment).
PREFILTER_MARGIN = 0.03


class CollisionChecker(Protocol):
    """Smallest robot–obstacle signed distance of many states of one scene."""

    def min_signed_distance(self, q: np.ndarray) -> np.ndarray:
        """Per state, the smallest signed distance between a robot collision geometry
        and an obstacle (m; < 0: in collision).

        Args:
            q: Positions, shape ``(N, nq)``.

        Returns:
            Shape ``(N,)``. Exact (to the implementation's accuracy) where below the
            implementation's :attr:`exact_below`; elsewhere a lower bound that is at
            least ``exact_below``.
        """
        ...

    @property
    def exact_below(self) -> float:
        """Distances below this (m) are exact; above it, lower bounds."""
        ...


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
            axis-aligned box, as :func:`rmp_drake.yumi.add_scene` registers them).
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


class SceneGraphCollisionChecker:
    """SceneGraph signed distances, queried only where the sphere prefilter says so.

    Args:
        scenario: The scene.
        scene: Its built scene (built here when omitted).
        margin: :data:`PREFILTER_MARGIN`: states whose spheres are all farther than this
            are not queried.

    Raises:
        ValueError: if a moving body with robot collision geometry carries no control
            point (the prefilter would not cover it).
    """

    #: ``exact_below`` of the default construction (what the benchmark builds); a checker
    #: class without this attribute is taken as exact everywhere.
    EXACT_BELOW = PREFILTER_MARGIN

    def __init__(
        self, scenario: Scenario, scene: YumiScene | None = None, margin: float = PREFILTER_MARGIN
    ) -> None:
        self.scenario = scenario
        self.scene = scene or build_yumi_scene(scenario)
        self.margin = float(margin)
        #: States whose SceneGraph query raised (their sphere lower bound was kept).
        self.query_failures = 0
        plant = self.scene.plant
        self._context = self.scene.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = self.scene.scene_graph.GetMyContextFromRoot(self._context)
        points = load_control_points()
        names = sorted({p.body for p in points})
        self._bodies = [plant.GetBodyByName(n) for n in names]
        slot = {n: k for k, n in enumerate(names)}
        self._slot = np.array([slot[p.body] for p in points])
        self._p_BC = np.array([p.p_BC for p in points])
        self._radii = np.array([p.radius for p in points])
        inspector = self.scene.scene_graph.model_inspector()
        self._is_obstacle = {}
        welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
        fixed_robot = []
        ids = inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity)
        for gid in ids:
            name = inspector.GetName(gid)
            self._is_obstacle[gid] = name.startswith(OBSTACLE_PREFIX)
            if self._is_obstacle[gid]:
                continue
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if int(body.index()) in welded:
                fixed_robot.append(gid)
            elif body.name() not in slot:
                raise ValueError(
                    f"robot geometry {name!r} on body {body.name()!r} has no control point;"
                    f" bodies with control points: {names}"
                )
        # The geometry welded to the world keeps one distance to the (fixed) obstacles.
        self._fixed = set(fixed_robot)
        self._fixed_distance = self._query(plant.GetPositions(self._plant_context), math.inf, True)

    @property
    def exact_below(self) -> float:
        """Distances below :attr:`margin` are SceneGraph's; above, sphere lower bounds."""
        return self.margin

    def _query(self, q: np.ndarray, max_distance: float, fixed_only: bool = False) -> float:
        """SceneGraph's smallest robot–obstacle distance at ``q`` (``max_distance`` if none).

        Raises:
            RuntimeError: if SceneGraph's query fails (FCL's GJK/EPA can throw on some
                penetrating pairs); :meth:`min_signed_distance` handles it.
        """
        self.scene.plant.SetPositions(self._plant_context, q)
        query = self.scene.scene_graph.get_query_output_port().Eval(self._sg_context)
        best = max_distance
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            a, b = self._is_obstacle[pair.id_A], self._is_obstacle[pair.id_B]
            if a == b:
                continue
            robot = pair.id_B if a else pair.id_A
            if fixed_only == (robot in self._fixed):
                best = min(best, pair.distance)
        return best

    def sphere_distances(self, q: np.ndarray) -> np.ndarray:
        """Smallest control-point sphere distance to the scene per state, shape ``(N,)``."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        plant, ctx = self.scene.plant, self._plant_context
        p_WC = np.empty((q.shape[0], len(self._radii), 3))
        for i, qi in enumerate(q):
            plant.SetPositions(ctx, qi)
            poses = [b.EvalPoseInWorld(ctx) for b in self._bodies]
            R = np.array([X.rotation().matrix() for X in poses])[self._slot]
            p = np.array([X.translation() for X in poses])[self._slot]
            p_WC[i] = p + np.einsum("kij,kj->ki", R, self._p_BC)
        return sphere_scene_distances(self.scenario, p_WC, self._radii).min(axis=1)

    def min_signed_distance(self, q: np.ndarray) -> np.ndarray:
        """See :meth:`CollisionChecker.min_signed_distance` (exact below :attr:`margin`)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.minimum(self.sphere_distances(q), self._fixed_distance)
        for i in np.flatnonzero(out < self.margin):
            try:
                out[i] = min(self._query(q[i], self.margin), self._fixed_distance)
            except RuntimeError:
                # Keep the sphere lower bound (conservative: it may report a collision
                # the geometry does not have, never hide one) and count the state.
                self.query_failures += 1
        return out


#: The checker class the benchmark uses: constructed as ``CHECKER(scenario, scene)``.
#: Switching the benchmark to another checker (e.g. the exact one) is this one line.
CHECKER = SceneGraphCollisionChecker


def make_collision_checker(scenario: Scenario, scene: YumiScene | None = None) -> CollisionChecker:
    """The benchmark's checker (:data:`CHECKER`) for a scene."""
    return CHECKER(scenario, scene)
