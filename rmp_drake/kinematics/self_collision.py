"""Which robot-against-robot distances a self-collision tree watches, from the model.

A robot's control points (spheres fixed on bodies, :class:`~rmp_drake.kinematics.control_point.
ControlPoint`) give the candidate pairs: every two points, and every point against every
*fixed part* — a proximity geometry of a body welded to the world other than the world
body itself (the YuMi's torso; scene geometry lives on the world body and is handled as
obstacles). The tree is read from the plant's topology: bodies welded together form one
rigid *group* (one link), each group has a parent group (across one joint), and a *limb*
is a chain of groups between branch points (a branch group has two or more child groups
whose subtrees carry control points; the world group and every branch group are limbs of
their own, the *trunk*). On a dual-arm robot each arm is a limb and the torso the trunk.

**Exclusion rule** (:func:`select_self_collision_pairs`). A candidate is excluded when

1. *same link*: both are on one rigid group (e.g. two spheres of one link, a finger and
   its gripper);
2. *adjacent links*: one group is the other's parent (joined by one joint: their spheres
   overlap at the joint by construction);
3. *not moved by the root*: neither side moves with the root's velocities (a subtree
   controller's other arm against itself: its distance has a zero Jacobian);
4. *same limb* (unless ``within_limbs``): both points are on one limb (non-adjacent
   links of one arm, which its joint limits mostly keep apart) — fixed parts are on the
   trunk, so every arm is watched against the torso;
5. *always close*: its distance is below ``margin`` at ``q₀`` and at every one of
   ``samples`` configurations drawn uniformly within the joint limits (seeded). Such a
   pair cannot be separated by any motion the samples show (e.g. spheres straddling a
   short link), so a collision RMP on it would only fight the other leaves.

Everything is computed from the model: no pair is listed by hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.kinematics.scene_geometry import proximity_geometry_ids
from rmp_drake.kinematics.task_maps import PlantTaskMaps

#: The exclusion reasons, in the order the rule tests them.
REASONS: tuple[str, ...] = (
    "same link",
    "adjacent links",
    "not moved by the root",
    "same limb",
    "always close",
)
#: Default number of random configurations of the always-close test.
DEFAULT_SAMPLES = 200
#: Joints without finite position limits are sampled in ``[−π, π]``.
_UNLIMITED = np.pi


@dataclass(frozen=True)
class FixedPart:
    """A proximity geometry of a body welded to the world (not the world body).

    Attributes:
        name: The geometry's name in the SceneGraph.
        body: The name of the body it is registered on.
        obstacle: The geometry as an obstacle (shape and pose in world).
    """

    name: str
    body: str
    obstacle: Obstacle


@dataclass
class SelfCollisionPairs:
    """The distances a self-collision tree watches, and what the rule left out.

    Attributes:
        pairs: Control-point index pairs ``(a, b)``, ``a < b``, watched.
        point_parts: ``(control point, fixed part)`` index pairs watched (fixed-part
            indices into ``parts``).
        parts: The fixed parts considered.
        excluded: Per reason (:data:`REASONS`), the excluded pairs: ``("points", a, b)``
            or ``("part", c, p)``.
        min_distance: Per watched point pair, the smallest distance over ``q₀`` and the
            samples (m); ``part_min_distance`` the same per watched point–part pair.
        num_points: The number of control points the selection was made for.
    """

    pairs: list[tuple[int, int]]
    point_parts: list[tuple[int, int]]
    parts: list[FixedPart]
    excluded: dict[str, list[tuple[str, int, int]]] = field(default_factory=dict)
    min_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    part_min_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    num_points: int = 0

    def summary(self) -> str:
        """One line: the counts watched and excluded per reason."""
        counts = ", ".join(f"{r}: {len(self.excluded.get(r, []))}" for r in REASONS)
        return (
            f"{len(self.pairs)} point pairs and {len(self.point_parts)} point–part pairs "
            f"watched; excluded: {counts}"
        )


class _Topology:
    """Rigid groups, parent groups and limbs of a plant's bodies."""

    def __init__(self, plant: MultibodyPlant, carrying: set[int]) -> None:
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        parent_body = {int(j.child_body().index()): j for j in joints}
        world = int(plant.world_body().index())

        def group(body: int) -> int:
            while body in parent_body and parent_body[body].num_velocities() == 0:
                body = int(parent_body[body].parent_body().index())
            return body

        self.group = {b: group(b) for b in range(plant.num_bodies())}
        self.world_group = self.group[world]
        # Parent group across one moving joint (None for the root group).
        self.parent: dict[int, int | None] = {}
        for g in set(self.group.values()):
            joint = parent_body.get(g)
            self.parent[g] = None if joint is None else self.group[int(joint.parent_body().index())]
        # Groups whose subtree carries something.
        carries = set()
        for g in {self.group[b] for b in carrying}:
            while g is not None and g not in carries:
                carries.add(g)
                g = self.parent[g]
        children: dict[int, int] = {}
        for g, p in self.parent.items():
            if p is not None and g in carries:
                children[p] = children.get(p, 0) + 1
        self.branch = {g for g, n in children.items() if n >= 2}

    def limb(self, g: int) -> int:
        """The top group of ``g``'s chain: below a branch group, or the root."""
        while g not in self.branch:
            p = self.parent[g]
            if p is None or p in self.branch:
                return g
            g = p
        return g

    def adjacent(self, a: int, b: int) -> bool:
        return self.parent[a] == b or self.parent[b] == a


def fixed_parts(plant: MultibodyPlant, scene_graph: SceneGraph) -> list[FixedPart]:
    """The proximity geometries of bodies welded to the world, other than the world body.

    Args:
        plant: The finalized plant (registered with ``scene_graph``).
        scene_graph: Its SceneGraph.

    Returns:
        The fixed parts, posed at the plant's default configuration (they do not move).
    """
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    world = plant.world_body()
    welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(world)} - {int(world.index())}
    parts = []
    for gid in proximity_geometry_ids(inspector):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        if body is None or int(body.index()) not in welded:
            continue
        X_WG = body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(gid)
        name = inspector.GetName(gid)
        parts.append(FixedPart(name, body.name(), Obstacle(name, inspector.GetShape(gid), X_WG)))
    return parts


def _samples(plant: MultibodyPlant, q0: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``q₀`` then ``count`` configurations uniform within the position limits."""
    lower = plant.GetPositionLowerLimits()
    upper = plant.GetPositionUpperLimits()
    lower = np.where(np.isfinite(lower), lower, -_UNLIMITED)
    upper = np.where(np.isfinite(upper), upper, _UNLIMITED)
    rng = np.random.default_rng(seed)
    return np.vstack([q0[None], rng.uniform(lower, upper, size=(count, lower.size))])


def _distance_ranges(
    task_maps: PlantTaskMaps, parts: list[FixedPart], q0: np.ndarray, samples: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The smallest and largest distance of every point pair ``(C, C)`` and point–part pair
    ``(C, P)`` over ``q₀`` and the samples: ``(point_min, point_max, part_min, part_max)``.

    Evaluated on a full-root copy of the registrations (:meth:`PlantTaskMaps.
    point_positions_and_distances`, :meth:`PlantTaskMaps.compute`'s values).
    """
    plant, points = task_maps.plant, task_maps.control_points
    probe = PlantTaskMaps(plant)
    probe.add_control_points(points)
    for part in parts:
        probe.add_obstacle(part.obstacle)
    context = plant.CreateDefaultContext()
    C, Pn = len(points), len(parts)
    radii = np.array([p.radius for p in points])
    point_min = np.full((C, C), np.inf)
    point_max = np.full((C, C), -np.inf)
    part_min = np.full((C, Pn), np.inf)
    part_max = np.full((C, Pn), -np.inf)
    for q in _samples(plant, q0, samples, seed):
        plant.SetPositions(context, q)
        p_W, part_s = probe.point_positions_and_distances(context)  # compute()'s values
        s = np.linalg.norm(p_W[:, None] - p_W[None], axis=2) - radii[:, None] - radii[None]
        point_min, point_max = np.minimum(point_min, s), np.maximum(point_max, s)
        if Pn:
            part_min, part_max = np.minimum(part_min, part_s), np.maximum(part_max, part_s)
    return point_min, point_max, part_min, part_max


def _checked_q0(
    plant: MultibodyPlant, points: list[ControlPoint], q0: np.ndarray | None, samples: int
) -> np.ndarray:
    """``q0`` (the default positions when ``None``), with the arguments of
    :func:`select_self_collision_pairs` checked (its errors)."""
    if not points:
        raise ValueError("self-collision: register control points first")
    if samples < 0:
        raise ValueError(f"self-collision: samples must be ≥ 0, got {samples}")
    q0 = plant.GetDefaultPositions() if q0 is None else np.asarray(q0, dtype=float)
    if q0.shape != (plant.num_positions(),):
        raise ValueError(f"self-collision: q0 must have shape ({plant.num_positions()},)")
    return q0


def _exclusion(
    topology: _Topology, a: int, b: int, moved: bool, same_limb: bool, always_close: bool
) -> str | None:
    """The first reason of the rule (:data:`REASONS`) that excludes a candidate between
    groups ``a`` and ``b``, or ``None`` when it is watched."""
    if a == b:
        return "same link"
    if topology.adjacent(a, b):
        return "adjacent links"
    if not moved:
        return "not moved by the root"
    if same_limb:
        return "same limb"
    if always_close:
        return "always close"
    return None


def select_self_collision_pairs(
    task_maps: PlantTaskMaps,
    parts: list[FixedPart] = (),
    q0: np.ndarray | None = None,
    *,
    within_limbs: bool = False,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    margin: float = 0.0,
) -> SelfCollisionPairs:
    """Applies the exclusion rule (module docstring) to the registered control points.

    Args:
        task_maps: The task maps whose control points (and root) are used.
        parts: Fixed parts (:func:`fixed_parts`) to watch the points against.
        q0: The reference configuration (default: the plant's default positions).
        within_limbs: Also watch pairs on one limb (non-adjacent links of one arm).
        samples: Random configurations of the always-close test (≥ 0).
        seed: Their seed.
        margin: A pair closer than this (m) at ``q₀`` and in every sample is excluded.

    Returns:
        The watched pairs and the excluded ones by reason.

    Raises:
        ValueError: if no control points are registered, for a ``q0`` of the wrong shape,
            or a negative ``samples``.
    """
    plant = task_maps.plant
    points: list[ControlPoint] = task_maps.control_points
    q0 = _checked_q0(plant, points, q0, samples)
    bodies = [int(task_maps.control_point_body(p).index()) for p in points]
    part_bodies = [int(plant.GetBodyByName(part.body).index()) for part in parts]
    topology = _Topology(plant, set(bodies) | set(part_bodies))
    groups = [topology.group[b] for b in bodies]
    limbs = [topology.limb(g) for g in groups]
    part_groups = [topology.group[b] for b in part_bodies]
    moved = task_maps.points_moved_by_root()
    point_min, point_max, part_min, part_max = _distance_ranges(task_maps, parts, q0, samples, seed)

    C, Pn = len(points), len(parts)
    excluded: dict[str, list[tuple[str, int, int]]] = {r: [] for r in REASONS}
    pairs, point_parts = [], []
    for a in range(C):
        for b in range(a + 1, C):
            reason = _exclusion(
                topology,
                groups[a],
                groups[b],
                moved[a] or moved[b],
                limbs[a] == limbs[b] and not within_limbs,
                point_max[a, b] < margin,
            )
            if reason is None:
                pairs.append((a, b))
            else:
                excluded[reason].append(("points", a, b))
        for p in range(Pn):
            # Fixed parts are on the trunk: never on a point's limb.
            reason = _exclusion(
                topology, groups[a], part_groups[p], moved[a], False, part_max[a, p] < margin
            )
            if reason is None:
                point_parts.append((a, p))
            else:
                excluded[reason].append(("part", a, p))
    return SelfCollisionPairs(
        pairs,
        point_parts,
        list(parts),
        excluded,
        np.array([point_min[a, b] for a, b in pairs]),
        np.array([part_min[c, p] for c, p in point_parts]),
        C,
    )


__all__ = [
    "DEFAULT_SAMPLES",
    "REASONS",
    "FixedPart",
    "SelfCollisionPairs",
    "fixed_parts",
    "select_self_collision_pairs",
]
