"""Trustworthy clearance of a robot's collision geometry, for every logged state of a run.

SceneGraph is the source of truth for the *geometry*: :class:`ClearanceChecker` reads
every proximity geometry (shape, body, pose in the body) and every collision filter from
the model inspector once, and keeps the unfiltered pairs that involve the robot (a
geometry whose name starts with the obstacle prefix is scene, the rest robot). The
*numbers* come from :mod:`rmp_drake.geometry.shape_distance` (closed forms, certified GJK,
exact separating axes), not from SceneGraph's FCL queries, which misread some
capsule–cylinder distances by centimetres and occasionally throw (issue 16).

For ``N`` configurations at once (:meth:`ClearanceChecker.check`):

1. body poses by batched kinematics (:class:`~rmp_drake.kinematics.pose_batch.BodyPoseBatch`),
   geometry poses ``X_WG = X_WB X_BG``;
2. a lower bound per (state, pair): ``max(|p_A − p_B| − ρ_A − ρ_B, sd_B(p_A) − ρ_A)`` with
   ``ρ`` the bounding radii about the geometry origins and ``sd_B`` the closed-form point
   distance of the larger shape. Both bound ``φ`` from below when the pair is disjoint,
   and are ``<= 0`` when it overlaps;
3. per state and category (robot–obstacle, and each pair of robot groups, e.g.
   ``left–right``), the exact distance of the pair with the smallest bound; then the
   exact distance of every pair whose bound is below ``max(that distance, margin)``.
   Every pair closer than the margin, and the closest pair of each category, is thus
   computed exactly; the others provably cannot matter.

:meth:`ClearanceChecker.cross_check_scene_graph` compares SceneGraph's values with the
exact ones (counting disagreements and FCL exceptions), for the verbose report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram

from rmp_drake.geometry.shape_distance import (
    DEFAULT_TOLERANCE,
    KIND_NAMES,
    Primitive,
    PrimitiveSet,
    local_point_signed_distance,
    signed_distance,
)
from rmp_drake.kinematics.pose_batch import BodyPoseBatch
from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids

__all__ = [
    "CLEARANCE_MARGIN",
    "OBSTACLE_CATEGORY",
    "SCENE_GRAPH_TOLERANCE",
    "ClearanceChecker",
    "ClearanceResult",
    "CollisionPair",
    "CrossCheck",
    "Geometry",
]

#: Default clearance margin (m): approaches closer than this are reported.
CLEARANCE_MARGIN = 0.005
#: SceneGraph and the exact value disagree when they differ by more than this (m).
SCENE_GRAPH_TOLERANCE = 1e-4
#: Category of the robot–obstacle pairs.
OBSTACLE_CATEGORY = "robot–obstacle"
#: States per vectorized batch (bounds the memory of the (state, pair) arrays).
_CHUNK = 2000


@dataclass(frozen=True)
class Geometry:
    """One proximity geometry, as SceneGraph declares it.

    Attributes:
        name: SceneGraph name (e.g. ``yumi::yumi_link_5_r_collision_0``).
        body: Name of the plant body it is attached to (``WorldBody`` for the scene).
        group: ``"obstacle"`` for scene geometry, else the robot group of its body (see
            :class:`ClearanceChecker`'s ``groups``).
        primitive: Its shape.
    """

    name: str
    body: str
    group: str
    primitive: Primitive

    @property
    def shape(self) -> str:
        """Drake's shape class name."""
        return KIND_NAMES[self.primitive.kind]


@dataclass(frozen=True)
class CollisionPair:
    """An unfiltered pair of geometries the checker measures.

    Attributes:
        index: Its index in :attr:`ClearanceChecker.pairs`.
        a, b: Indices into :attr:`ClearanceChecker.geometries` (``a`` always robot).
        category: :data:`OBSTACLE_CATEGORY`, or ``"<group>–<group>"`` (sorted) for two
            robot geometries, e.g. ``"left–right"`` (arm against arm).
    """

    index: int
    a: int
    b: int
    category: str


@dataclass
class ClearanceResult:
    """Exact clearances of ``N`` states.

    Attributes:
        minimum: Per category, the smallest signed distance per state ``(N,)`` (m;
            negative = penetration), ``inf`` where the category has no pair.
        closest: Per category, the index of the closest pair per state ``(N,)`` (−1 if none).
        below_state, below_pair, below_distance: Every (state, pair) closer than
            ``margin`` (penetrations included), in state order: ``(K,)`` each.
        margin: The margin used (m).
        evaluated: Exact pair evaluations made.
        uncertified: Of those, how many positive clearances could not be certified to
            the tolerance (their value is still a lower bound). Penetration depths of
            cylinder pairs are certified lower bounds only and are not counted here: a
            penetration is a collision whatever its depth.
    """

    minimum: dict[str, np.ndarray]
    closest: dict[str, np.ndarray]
    below_state: np.ndarray
    below_pair: np.ndarray
    below_distance: np.ndarray
    margin: float
    evaluated: int = 0
    uncertified: int = 0

    def robot_obstacle(self) -> np.ndarray:
        """The smallest robot–obstacle signed distance per state ``(N,)``."""
        return self.minimum[OBSTACLE_CATEGORY]

    def robot_robot(self) -> np.ndarray:
        """The smallest robot–robot signed distance per state ``(N,)`` (all groups)."""
        rows = [v for k, v in self.minimum.items() if k != OBSTACLE_CATEGORY]
        n = next(iter(self.minimum.values())).shape
        return np.min(rows, axis=0) if rows else np.full(n, np.inf)


@dataclass
class CrossCheck:
    """SceneGraph's values against the exact ones.

    Attributes:
        states: States queried.
        compared: (state, pair) values compared.
        disagreements: ``(state, pair, scene_graph, exact)`` where they differ by more than
            the tolerance (or SceneGraph missed a pair within its query distance).
        exceptions: SceneGraph queries that threw (the pair was computed exactly).
        tolerance: The tolerance (m).
    """

    states: int = 0
    compared: int = 0
    disagreements: list[tuple[int, int, float, float]] = field(default_factory=list)
    exceptions: int = 0
    tolerance: float = SCENE_GRAPH_TOLERANCE


class ClearanceChecker:
    """Exact signed distances between a robot's collision geometry and its scene (and itself).

    Args:
        plant: The finalized plant (registered with ``scene_graph``).
        scene_graph: Its SceneGraph: shapes, poses in bodies and collision filters are
            read from its model inspector.
        obstacle_prefix: Geometries whose names start with this are scene obstacles.
        groups: Robot group per body name (e.g. ``{"yumi_link_1_r": "right", ...}``);
            bodies not listed are in group ``"body"``. Robot–robot pairs are categorized
            by their two groups.
        diagram: The diagram holding ``plant`` and ``scene_graph``, needed only by
            :meth:`cross_check_scene_graph`.
        tolerance: Certified accuracy of the iterative pairs (m).

    Raises:
        ValueError: naming a geometry whose shape is not a sphere, capsule, cylinder or box.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        scene_graph: SceneGraph,
        *,
        obstacle_prefix: str,
        groups: dict[str, str] | None = None,
        diagram: Diagram | None = None,
        tolerance: float = DEFAULT_TOLERANCE,
    ) -> None:
        self.plant, self.scene_graph, self.diagram = plant, scene_graph, diagram
        self.tolerance = tolerance
        groups = groups or {}
        inspector = scene_graph.model_inspector()
        ids = proximity_geometry_ids(inspector)
        geometries, poses, self._ids = [], [], []
        for gid in ids:
            name = inspector.GetName(gid)
            try:
                primitive = Primitive.from_drake_shape(inspector.GetShape(gid))
            except ValueError as error:
                raise ValueError(f"ClearanceChecker: geometry {name!r}: {error}") from None
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            obstacle = name.startswith(obstacle_prefix)
            group = "obstacle" if obstacle else groups.get(body.name(), "body")
            geometries.append(Geometry(name, body.name(), group, primitive))
            X_BG = inspector.GetPoseInFrame(gid)
            poses.append((X_BG.rotation().matrix(), X_BG.translation()))
            self._ids.append(gid)
        self.geometries: tuple[Geometry, ...] = tuple(geometries)
        self.primitives = PrimitiveSet([g.primitive for g in geometries])
        self._R_BG = np.array([R for R, _ in poses])
        self._p_BG = np.array([p for _, p in poses])
        bodies = sorted({g.body for g in geometries})
        self._kinematics = BodyPoseBatch(plant, bodies)
        slot = {name: i for i, name in enumerate(self._kinematics.body_names)}
        self._body_slot = np.array([slot[g.body] for g in geometries])
        pairs = []
        for i, gi in enumerate(geometries):
            for j in range(i + 1, len(geometries)):
                gj = geometries[j]
                if gi.group == "obstacle" and gj.group == "obstacle":
                    continue
                if inspector.CollisionFiltered(ids[i], ids[j]):
                    continue
                a, b = (j, i) if gi.group == "obstacle" else (i, j)
                if "obstacle" in (gi.group, gj.group):
                    category = OBSTACLE_CATEGORY
                else:
                    category = "–".join(sorted((gi.group, gj.group)))
                pairs.append(CollisionPair(len(pairs), a, b, category))
        self.pairs: tuple[CollisionPair, ...] = tuple(pairs)
        self.categories: tuple[str, ...] = tuple(sorted({p.category for p in pairs}))
        self._a = np.array([p.a for p in pairs], dtype=np.int64)
        self._b = np.array([p.b for p in pairs], dtype=np.int64)
        self._category = np.array([self.categories.index(p.category) for p in pairs])
        # The bound's point distance is taken to the larger shape of each pair, where that
        # one is static (scene, a robot base welded to the world): its pose is the same
        # for every state, so the points map into its frame with one rotation per pair.
        rho = self.primitives.bounding_radius
        static = self._kinematics.is_static[self._body_slot]
        swap = rho[self._b] < rho[self._a]
        small = np.where(swap, self._b, self._a)
        large = np.where(swap, self._a, self._b)
        use = static[large]
        self._bound_pairs = np.flatnonzero(use)
        self._small, self._large = small[use], large[use]
        self._pair_index = {frozenset((ids[p.a], ids[p.b])): p.index for p in pairs}

    # -----------------------------------------------------------------------------------

    def pose_in_body(self, geometry: int) -> tuple[np.ndarray, np.ndarray]:
        """``(R_BG (3, 3), p_BG (3,))``: geometry ``geometry``'s pose in its body (SceneGraph's)."""
        return self._R_BG[geometry].copy(), self._p_BG[geometry].copy()

    def pair_names(self, pair: int) -> tuple[str, str]:
        """The two geometry names of pair ``pair`` (robot geometry first)."""
        p = self.pairs[pair]
        return self.geometries[p.a].name, self.geometries[p.b].name

    def geometry_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of every geometry: ``(R_WG (N, G, 3, 3), p_WG (N, G, 3))``.

        Args:
            q: Configurations ``(N, nq)`` (or ``(nq,)``).
        """
        R_WB, p_WB = self._kinematics.poses(q)
        R_B, p_B = R_WB[:, self._body_slot], p_WB[:, self._body_slot]
        R_WG = R_B @ self._R_BG
        p_WG = p_B + np.einsum("ngij,gj->ngi", R_B, self._p_BG)
        return R_WG, p_WG

    def pair_distances(self, q: np.ndarray, pairs: np.ndarray | None = None) -> np.ndarray:
        """Exact signed distances of the given pairs (default: all) at every state, no pruning.

        Args:
            q: Configurations ``(N, nq)`` (or ``(nq,)``).
            pairs: Pair indices ``(P',)``.

        Returns:
            ``(N, P')`` signed distances (m).
        """
        pairs = np.arange(len(self.pairs)) if pairs is None else np.asarray(pairs, dtype=int)
        q = np.asarray(q, dtype=float)
        q = q[None, :] if q.ndim == 1 else q
        out = np.empty((q.shape[0], pairs.size))
        chunk = max(1, _CHUNK * 10 // max(1, pairs.size))  # ≈ _CHUNK·10 pairs per batch
        for start in range(0, q.shape[0], chunk):
            R, p = self.geometry_poses(q[start : start + chunk])
            N = R.shape[0]
            s = np.repeat(np.arange(N), pairs.size)
            k = np.tile(pairs, N)
            out[start : start + N] = self._exact(R, p, s, k).distance.reshape(N, pairs.size)
        return out

    def _exact(self, R, p, s, k):
        a, b = self._a[k], self._b[k]
        return signed_distance(
            self.primitives, a, R[s, a], p[s, a], b, R[s, b], p[s, b], tolerance=self.tolerance
        )

    def lower_bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The pruning bound of step 2 (module doc) for every (state, pair): ``(N, P)``.

        Args:
            R: ``R_WG (N, G, 3, 3)``; ``p``: ``p_WG (N, G, 3)`` (:meth:`geometry_poses`).
        """
        rho = self.primitives.bounding_radius
        gap = p[:, self._a] - p[:, self._b]
        bound = np.sqrt(np.einsum("npi,npi->np", gap, gap)) - rho[self._a] - rho[self._b]
        if self._bound_pairs.size:
            N, K = p.shape[0], self._bound_pairs.size
            large, small = self._large, self._small
            R_L, p_L = R[0, large], p[0, large]  # static: the same in every state
            # R_WLᵀ (p_S − p_L), component-major (3, K, N): contiguous per coordinate.
            local = np.einsum("kji,nkj->ikn", R_L, p[:, small] - p_L[None])
            point = (
                local_point_signed_distance(
                    self.primitives, np.repeat(large, N), local.reshape(3, K * N)
                )
                .reshape(K, N)
                .T
                - rho[small]
            )
            bound[:, self._bound_pairs] = np.maximum(bound[:, self._bound_pairs], point)
        return bound

    def check(self, q: np.ndarray, margin: float = CLEARANCE_MARGIN) -> ClearanceResult:
        """Exact clearances of every state: per-category minima and all approaches < ``margin``.

        Args:
            q: Configurations ``(N, nq)`` (or ``(nq,)``), finite.
            margin: Report every pair closer than this (m), > 0.

        Returns:
            The :class:`ClearanceResult`.

        Raises:
            ValueError: for a non-positive margin or a bad ``q`` (shape, non-finite).
        """
        if not (math.isfinite(margin) and margin > 0):
            raise ValueError(f"ClearanceChecker.check: margin must be finite and > 0; got {margin}")
        q = np.asarray(q, dtype=float)
        q = q[None, :] if q.ndim == 1 else q
        N, C = q.shape[0], len(self.categories)
        minimum = np.full((C, N), np.inf)
        closest = np.full((C, N), -1, dtype=np.int64)
        below, evaluated, uncertified = [], 0, 0
        for start in range(0, N, _CHUNK):
            stop = min(N, start + _CHUNK)
            R, p = self.geometry_poses(q[start:stop])
            lb = self.lower_bounds(R, p)
            n = stop - start
            rows = np.arange(n)
            # Pass 1: the pair of smallest bound per state and category.
            first_s, first_k = [], []
            for c in range(C):
                members = np.flatnonzero(self._category == c)
                j = members[lb[:, members].argmin(axis=1)]
                first_s.append(rows)
                first_k.append(j)
            s1, k1 = np.concatenate(first_s), np.concatenate(first_k)
            r1 = self._exact(R, p, s1, k1)
            threshold = np.full((C, n), margin)
            for c in range(C):
                d = r1.distance[c * n : (c + 1) * n]
                threshold[c] = np.maximum(d, margin)
            # Pass 2: every other pair whose bound is below its category's threshold.
            candidate = lb < threshold[self._category].T  # (n, P)
            candidate[s1, k1] = False
            s2, k2 = np.nonzero(candidate)
            r2 = self._exact(R, p, s2, k2)
            s_all = np.concatenate([s1, s2])
            k_all = np.concatenate([k1, k2])
            d_all = np.concatenate([r1.distance, r2.distance])
            evaluated += s_all.size
            uncertified += int(((~r1.certified) & (r1.distance > 0)).sum())
            uncertified += int(((~r2.certified) & (r2.distance > 0)).sum())
            cat = self._category[k_all]
            order = np.lexsort((d_all, cat, s_all))  # per (state, category), closest first
            first = np.ones(order.size, dtype=bool)
            key = s_all[order] * C + cat[order]
            first[1:] = key[1:] != key[:-1]
            win = order[first]
            minimum[cat[win], start + s_all[win]] = d_all[win]
            closest[cat[win], start + s_all[win]] = k_all[win]
            near = d_all < margin
            below.append((start + s_all[near], k_all[near], d_all[near]))
        if below:
            bs, bk, bd = (np.concatenate(x) for x in zip(*below, strict=True))
        else:
            bs = bk = np.zeros(0, dtype=np.int64)
            bd = np.zeros(0)
        order = np.lexsort((bk, bs))
        return ClearanceResult(
            {c: minimum[i] for i, c in enumerate(self.categories)},
            {c: closest[i] for i, c in enumerate(self.categories)},
            bs[order],
            bk[order],
            bd[order],
            margin,
            evaluated,
            uncertified,
        )

    def cross_check_scene_graph(
        self,
        q: np.ndarray,
        *,
        max_distance: float = 0.1,
        tolerance: float = SCENE_GRAPH_TOLERANCE,
        stride: int = 1,
    ) -> CrossCheck:
        """SceneGraph's signed distances against the exact ones, at every ``stride``-th state.

        Per state one ``ComputeSignedDistancePairwiseClosestPoints(max_distance)``; if it
        throws (FCL's GJK/EPA can), every pair is queried on its own and each throwing
        pair counted. A disagreement is a pair whose two values differ by more than
        ``tolerance``, or a pair the exact method finds within ``max_distance −
        tolerance`` that SceneGraph did not return.

        Raises:
            ValueError: if the checker was made without its ``diagram``.
        """
        if self.diagram is None:
            raise ValueError("cross_check_scene_graph: the checker needs its diagram")
        q = np.asarray(q, dtype=float)
        q = q[None, :] if q.ndim == 1 else q
        context = self.diagram.CreateDefaultContext()
        plant_context = self.plant.GetMyContextFromRoot(context)
        sg_context = self.scene_graph.GetMyContextFromRoot(context)
        port = self.scene_graph.get_query_output_port()
        result = CrossCheck(tolerance=tolerance)
        states, pairs, values = [], [], []
        for i in range(0, q.shape[0], max(1, int(stride))):
            self.plant.SetPositions(plant_context, q[i])
            query = port.Eval(sg_context)
            result.states += 1
            try:
                found = [
                    (r.id_A, r.id_B, r.distance)
                    for r in query.ComputeSignedDistancePairwiseClosestPoints(max_distance)
                ]
            except RuntimeError:
                found = []
                for pair in self.pairs:
                    ga, gb = self._ids[pair.a], self._ids[pair.b]
                    try:
                        r = query.ComputeSignedDistancePairClosestPoints(ga, gb)
                    except RuntimeError:
                        result.exceptions += 1
                        continue
                    if r.distance <= max_distance:
                        found.append((ga, gb, r.distance))
            for ga, gb, d in found:
                k = self._pair_index.get(frozenset((ga, gb)))
                if k is not None:
                    states.append(i)
                    pairs.append(k)
                    values.append(d)
        checked = np.arange(0, q.shape[0], max(1, int(stride)))
        reported = {(s, k): d for s, k, d in zip(states, pairs, values, strict=True)}
        # Exact values of the reported pairs and of every pair that could be within
        # max_distance (its bound says so), to catch the ones SceneGraph missed.
        for start in range(0, checked.size, _CHUNK):
            part = checked[start : start + _CHUNK]
            R, p = self.geometry_poses(q[part])
            near = self.lower_bounds(R, p) < max_distance - tolerance
            rows = {int(s): r for r, s in enumerate(part)}
            for s, k in reported:
                if s in rows:
                    near[rows[s], k] = True
            r_idx, k_idx = np.nonzero(near)
            exact = self._exact(R, p, r_idx, k_idx).distance
            for r, k, e in zip(r_idx, k_idx, exact, strict=True):
                key = (int(part[r]), int(k))
                if key in reported:
                    result.compared += 1
                    if abs(reported[key] - e) > tolerance:
                        result.disagreements.append((*key, float(reported[key]), float(e)))
                elif e < max_distance - tolerance:
                    result.disagreements.append((*key, math.inf, float(e)))
        return result
