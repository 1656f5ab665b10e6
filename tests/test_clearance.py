"""Exact clearance (issue 16, issue 12 item 2): convex_distance, pose_batch, clearance.

- the demo's SceneGraph misreading (a capsule–cylinder pair read 74.4 mm instead of
  59.98 mm) is gone: a stored state pair from the old controller;
- every shape pair type of the YuMi and its scenes, through >= 10^4 random relative
  poses (a fifth of them axis-aligned, about half penetrating), agrees with the dense
  brute-force reference of :mod:`dense_distance`;
- the checker's pruning loses nothing (against every pair computed), its pairs are
  exactly SceneGraph's unfiltered ones, its kinematics are the plant's;
- the control points cover their link's collision geometry (largest gap reported);
- the report lists approaches below the margin and counts penetration as collision.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from dense_distance import (
    direction_lower,
    surface_patches,
    surface_points,
    surface_upper,
)
from numerics import assert_equal_to_rounding
from pydrake.geometry import Box, Ellipsoid, GeometrySet, Role
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.evaluation.clearance import OBSTACLE_CATEGORY
from rmp_drake.geometry.shape_distance import (
    KIND_NAMES,
    METHOD_NAMES,
    Primitive,
    PrimitiveSet,
    signed_distance,
)
from rmp_drake.kinematics.pose_batch import BodyPoseBatch
from rmp_drake.scenario.io import load_scenario
from rmp_drake.simulation.clearance_report import (
    clearance_lines,
    summarize_clearance,
    yumi_clearance_checker,
)
from rmp_drake.yumi.model import (
    ARMS,
    YUMI_Q0,
    add_yumi_with_scene,
    arm_body_names,
    load_control_points,
)

DATA = Path(__file__).resolve().parent / "data"
FIXTURE = DATA / "demo_fcl_jump_states.json"
ROOT = DATA.parents[1]

#: |exact − dense reference| (m), disjoint and penetrating poses. The reference converges
#: to the signed distance from below, zoomed to ~1e-9 rad in direction; GJK is certified
#: to 1e-8 m, the closed forms and separating axes are exact, and the cylinder direction
#: search is refined like the reference. Measured largest difference: see the note in
#: docs/clearance.md (about 0.01 µm); 1 µm leaves room for the reference's own error and
#: is still 50× below the 0.05 mm the issue asks about.
TOLERANCE = 1e-6


def _checker(scenario_path: Path):
    scenario = load_scenario(scenario_path)
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    diagram = builder.Build()
    return yumi_clearance_checker(plant, scene_graph, diagram)


@pytest.fixture(scope="module")
def fixture():
    return json.loads(FIXTURE.read_text())


@pytest.fixture(scope="module")
def demo_checker(fixture):
    return _checker(ROOT / fixture["scenario"])


# ---------------------------------------------------------------------------------------
# The regression of issue 16.


def test_demo_capsule_cylinder_regression(fixture, demo_checker):
    """The pair SceneGraph read as 59.99 → 74.43 mm is 59.98 ± 0.05 mm at both states."""
    states = fixture["states"]
    assert [round(s["t"], 3) for s in states[:2]] == [3.374, 3.376]
    q = np.array([s["q"] for s in states[:2]])
    names = [demo_checker.pair_names(p.index) for p in demo_checker.pairs]
    k = names.index(("yumi::yumi_link_5_r_collision_0", "obstacle::cylinder_1"))
    d = demo_checker.pair_distances(q, [k])[:, 0]
    assert np.all(np.abs(d - 0.05998) <= 0.00005), d
    # Every stored state (the three jumps of the old report): the exact minimum stays on
    # the smooth 60 mm series (the old report jumped to 71–72 mm).
    all_q = np.array([s["q"] for s in states])
    minimum = demo_checker.check(all_q).robot_obstacle()
    old = np.array([s["scenegraph_min_distance"] for s in states])
    assert np.all(np.abs(minimum - 0.060) < 0.0002), minimum
    assert np.max(old - minimum) > 0.010  # what the fixture records: the old jump


def test_scene_graph_cross_check_counts_its_errors(fixture, demo_checker):
    """The cross-check flags exactly the pairs where SceneGraph's value is off (here the
    fixture's capsule–cylinder pair, wherever FCL misreads it)."""
    q = np.array([s["q"] for s in fixture["states"][:2]])
    names = [demo_checker.pair_names(p.index) for p in demo_checker.pairs]
    k = names.index(("yumi::yumi_link_5_r_collision_0", "obstacle::cylinder_1"))
    exact = demo_checker.pair_distances(q, [k])[:, 0]
    # SceneGraph's own value of that pair, queried directly.
    context = demo_checker.diagram.CreateDefaultContext()
    plant_context = demo_checker.plant.GetMyContextFromRoot(context)
    sg_context = demo_checker.scene_graph.GetMyContextFromRoot(context)
    inspector = demo_checker.scene_graph.model_inspector()
    proximity = inspector.GetGeometryIds(
        GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity
    )
    ids = {inspector.GetName(g): g for g in proximity}
    expected = set()
    for i in range(2):
        demo_checker.plant.SetPositions(plant_context, q[i])
        query = demo_checker.scene_graph.get_query_output_port().Eval(sg_context)
        sg = query.ComputeSignedDistancePairClosestPoints(ids[names[k][0]], ids[names[k][1]])
        if abs(sg.distance - exact[i]) > 1e-4:
            expected.add(i)
    cross = demo_checker.cross_check_scene_graph(q, max_distance=0.1)
    flagged = {s for s, pair, _, _ in cross.disagreements if pair == k}
    assert flagged == expected
    assert cross.states == 2 and cross.compared > 0


# ---------------------------------------------------------------------------------------
# Random relative poses against the dense reference.

#: The shapes of the YuMi (links 1–7, gripper, fingers, body) and of the scenes.
SHAPES = {
    "link_2 capsule": Primitive.capsule(0.055, 0.118271),
    "link_5 capsule": Primitive.capsule(0.045, 0.0436807),
    "link_6 sphere": Primitive.sphere(0.048),
    "link_7 cylinder": Primitive.cylinder(0.032, 0.024),
    "gripper box": Primitive.box((0.084, 0.07, 0.093)),
    "finger box": Primitive.box((0.011, 0.022, 0.052)),
    "body box": Primitive.box((0.3, 0.32, 0.26)),
    "obstacle cylinder": Primitive.cylinder(0.04, 0.3),
    "table": Primitive.box((1.4, 1.4, 0.05)),
}
#: Every kind pair the YuMi has with itself, and every robot kind with both scene kinds.
PAIRS = [
    ("link_6 sphere", "link_6 sphere"),
    ("link_6 sphere", "link_5 capsule"),
    ("link_6 sphere", "link_7 cylinder"),
    ("link_6 sphere", "gripper box"),
    ("link_2 capsule", "link_5 capsule"),
    ("link_5 capsule", "link_7 cylinder"),
    ("link_5 capsule", "gripper box"),
    ("link_7 cylinder", "link_7 cylinder"),
    ("link_7 cylinder", "finger box"),
    ("gripper box", "body box"),
    ("link_6 sphere", "obstacle cylinder"),
    ("link_5 capsule", "obstacle cylinder"),
    ("link_7 cylinder", "obstacle cylinder"),
    ("gripper box", "obstacle cylinder"),
    ("link_6 sphere", "table"),
    ("link_2 capsule", "table"),
    ("link_7 cylinder", "table"),
    ("finger box", "table"),
]
POSES_PER_PAIR = 560  # 18 × 560 = 10 080 poses


def _rotations(rng: np.random.Generator, M: int) -> np.ndarray:
    """Uniform random rotations; a fifth snapped to the 24 axis-aligned ones (faces and
    axes parallel: the degenerate cases of GJK and the separating axes)."""
    w, x, y, z = (rng.normal(size=(4, M)) / 1.0).reshape(4, M)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    R = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )
    snap = rng.random(M) < 0.2
    perms = [np.eye(3)[list(p)] for p in itertools.permutations(range(3))]
    signs = [np.diag(s) for s in itertools.product([1, -1], repeat=3)]
    aligned = [P @ S for P in perms for S in signs if np.linalg.det(P @ S) > 0]
    R[snap] = np.array(aligned)[rng.integers(len(aligned), size=snap.sum())]
    return R


def _random_poses(rng, A: Primitive, B: Primitive, table: bool, M: int):
    R_A, R_B = _rotations(rng, M), _rotations(rng, M)
    if table:  # A over the table top (B at the origin, unrotated), some poses inside it
        R_B = np.broadcast_to(np.eye(3), (M, 3, 3)).copy()
        p_B = np.zeros((M, 3))
        p_A = np.column_stack([rng.uniform(-0.6, 0.6, (M, 2)), rng.uniform(-0.1, 0.2, M)])
        return R_A, p_A, R_B, p_B
    direction = rng.normal(size=(M, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    reach = rng.uniform(0.2, 1.3, (M, 1)) * (A.bounding_radius + B.bounding_radius)
    return R_A, np.zeros((M, 3)), R_B, direction * reach


#: Reference settings: a cheap pass for every pose, a dense one where they disagree.
CHEAP = dict(directions=200, ridge_samples=64, keep=1, levels=20)
DENSE = dict(directions=4000, ridge_samples=720, keep=4, levels=40)


def test_random_poses_against_dense_reference():
    """>= 10^4 relative poses over every pair type: exact vs the dense reference.

    The reference is :func:`direction_lower`: ``max −h_A(n) − h_B(−n)`` over dense,
    zoomed unit directions, the great circles where the support functions kink and their
    crossings, with the support functions written afresh. Its maximum *is* the signed
    distance, disjoint or penetrating, approached from below. A cheap pass runs on every
    pose; a disagreement is re-checked with the dense settings before it counts. Also,
    every sample of ``A``'s surface is an achieved distance to ``B`` (an upper bound on a
    disjoint pair's distance): the exact value never exceeds any.
    """
    rng = np.random.default_rng(20240416)
    total = penetrating = rechecked = 0
    worst = {}
    for name_a, name_b in PAIRS:
        A, B = SHAPES[name_a], SHAPES[name_b]
        R_A, p_A, R_B, p_B = _random_poses(rng, A, B, name_b == "table", POSES_PER_PAIR)
        M = p_A.shape[0]
        result = signed_distance(
            PrimitiveSet([A, B]), np.zeros(M, int), R_A, p_A, np.ones(M, int), R_B, p_B
        )
        e = result.distance
        assert np.isfinite(e).all()
        assert np.all(result.lower <= result.upper + 1e-15)
        reference = direction_lower(A, R_A, p_A, B, R_B, p_B, **CHEAP)
        off = np.flatnonzero(np.abs(e - reference) > TOLERANCE)
        if off.size:
            rechecked += off.size
            reference[off] = direction_lower(A, R_A[off], p_A[off], B, R_B[off], p_B[off], **DENSE)
        error = np.abs(e - reference)
        worst[(name_a, name_b)] = float(error.max())
        assert error.max() <= TOLERANCE, (name_a, name_b, error.max())
        # Independent of the support functions: sampled surface points of A.
        upper = surface_upper(A, R_A, p_A, B, R_B, p_B, spacing=0.01, keep=1, levels=0)
        disjoint = reference > 0
        assert np.all(e[disjoint] <= upper[disjoint] + 1e-12), (name_a, name_b)
        # Separated GJK pairs carry a certificate within the tolerance.
        gjk = (result.method == METHOD_NAMES.index("gjk")) & disjoint
        assert np.all(result.certified[gjk]), (name_a, name_b)
        total += M
        penetrating += int((reference < 0).sum())
    assert total >= 10_000 and 0.3 * total < penetrating < 0.7 * total
    assert rechecked < 0.05 * total  # the cheap pass is itself a dense reference
    print(f"largest |exact − reference| per pair (m): {worst}; re-checked {rechecked}")


def _centre_inside(A: Primitive, R_A, p_A, p_W) -> np.ndarray:
    """Whether the points ``p_W`` lie in ``A`` (its closed-form point distance < 0)."""
    from dense_distance import obstacle_of

    local = np.einsum("mji,mj->mi", R_A, p_W - p_A)
    return obstacle_of(A).distance_local(local).phi < 0


def test_touching_and_coincident_poses_are_finite():
    """Exact contact (a box on the table), coincident centres, identical shapes."""
    kinds = [
        SHAPES[n] for n in ("link_6 sphere", "link_5 capsule", "link_7 cylinder", "gripper box")
    ]
    prims = PrimitiveSet(kinds)
    pairs = list(itertools.product(range(4), repeat=2))
    M = len(pairs)
    a = np.array([i for i, _ in pairs])
    b = np.array([j for _, j in pairs])
    eye = np.broadcast_to(np.eye(3), (M, 3, 3)).copy()
    zero = np.zeros((M, 3))
    r = signed_distance(prims, a, eye, zero, b, eye, zero)
    assert np.isfinite(r.distance).all() and np.all(r.distance < 0)
    # Same shape, same pose: the depth is its smallest width (e.g. the sphere: 2r).
    for i, p in enumerate(kinds):
        d = r.distance[pairs.index((i, i))]
        width = {
            "Sphere": 2 * p.radius,
            "Capsule": 2 * p.radius,
            "Cylinder": min(2 * p.radius, p.length),
            "Box": min(p.size),
        }[KIND_NAMES[p.kind]]
        assert d == pytest.approx(-width, abs=1e-9), KIND_NAMES[p.kind]
    # A box resting on the table (touching): distance 0.
    table, box = SHAPES["table"], SHAPES["gripper box"]
    prims = PrimitiveSet([box, table])
    p_box = np.array([[0.1, 0.2, 0.025 + 0.093 / 2]])
    r = signed_distance(prims, [0], np.eye(3)[None], p_box, [1], np.eye(3)[None], np.zeros((1, 3)))
    assert abs(r.distance[0]) <= 1e-12


def test_bad_input_raises_naming_it():
    with pytest.raises(ValueError, match="radius"):
        Primitive.capsule(-1.0, 0.1)
    with pytest.raises(ValueError, match=r"size\[1\]"):
        Primitive.box((0.1, math.nan, 0.1))
    with pytest.raises(ValueError, match="Ellipsoid.*Sphere, Capsule, Cylinder, Box"):
        Primitive.from_drake_shape(Ellipsoid(1, 2, 3))
    prims = PrimitiveSet([Primitive.sphere(0.1)])
    eye, zero = np.eye(3)[None], np.zeros((1, 3))
    with pytest.raises(ValueError, match="p_WB"):
        signed_distance(prims, [0], eye, zero, [0], eye, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        signed_distance(prims, [0], eye, zero, [0], eye, np.full((1, 3), np.nan))
    with pytest.raises(ValueError, match="index"):
        signed_distance(prims, [0], eye, zero, [1], eye, zero)


# ---------------------------------------------------------------------------------------
# The checker on the YuMi.


def _random_states(rng, n: int) -> np.ndarray:
    """States around q0 and wild ones (self-collisions included)."""
    near = YUMI_Q0 + rng.normal(scale=0.6, size=(n // 2, 14))
    wild = rng.uniform(-2.5, 2.5, size=(n - n // 2, 14))
    return np.vstack([near, wild])


def test_pruning_loses_nothing(demo_checker):
    """``check`` (pruned) equals the minimum over every pair computed, per category, and
    lists exactly the pairs below the margin."""
    rng = np.random.default_rng(3)
    q = _random_states(rng, 120)
    margin = 0.03
    full = demo_checker.pair_distances(q)  # (N, P), no pruning
    result = demo_checker.check(q, margin)
    category = np.array([p.category for p in demo_checker.pairs])
    for c in demo_checker.categories:
        expected = full[:, category == c].min(axis=1)
        # The same exact formulas vectorized over other batches of pairs: a few ulps of
        # the distances (m); a lost pair that was the closest would be off by mm.
        assert_equal_to_rounding(result.minimum[c], expected)
    s, k = np.nonzero(full < margin)
    assert set(zip(result.below_state, result.below_pair, strict=True)) == set(
        zip(s, k, strict=True)
    )
    assert np.any(full < 0)  # the sample does exercise collisions
    assert result.evaluated < 0.25 * full.size  # and the pruning prunes


def test_pairs_are_scene_graph_unfiltered_pairs(demo_checker):
    """The checker's pairs are exactly those SceneGraph's own query returns (it honours the
    model's collision filters), minus scene–scene pairs."""
    context = demo_checker.diagram.CreateDefaultContext()
    sg = demo_checker.scene_graph
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    inspector = sg.model_inspector()
    from_sg = {
        frozenset((inspector.GetName(r.id_A), inspector.GetName(r.id_B)))
        for r in query.ComputeSignedDistancePairwiseClosestPoints(math.inf)
    }
    ours = {frozenset(demo_checker.pair_names(p.index)) for p in demo_checker.pairs}
    assert ours == from_sg
    # The wrist groups and adjacent links are filtered; the arms see each other.
    assert (
        frozenset(("yumi::yumi_link_5_r_collision_0", "yumi::gripper_r_base_collision_0"))
        not in ours
    )
    assert (
        frozenset(("yumi::yumi_link_1_r_collision_0", "yumi::yumi_link_2_r_collision_0"))
        not in ours
    )
    assert (
        frozenset(("yumi::gripper_l_base_collision_0", "yumi::gripper_r_base_collision_0")) in ours
    )
    assert {"left–right", OBSTACLE_CATEGORY, "body–right"} <= set(demo_checker.categories)


def test_batched_kinematics_match_the_plant(demo_checker):
    plant = demo_checker.plant
    batch = BodyPoseBatch(plant)
    rng = np.random.default_rng(5)
    q = rng.uniform(-3, 3, size=(6, 14))
    R, p = batch.poses(q)
    context = plant.CreateDefaultContext()
    for i in range(q.shape[0]):
        plant.SetPositions(context, q[i])
        for j, name in enumerate(batch.body_names):
            X = plant.GetBodyByName(name).EvalPoseInWorld(context)
            # Two implementations of the chain of joint transforms (entries ≤ 1, metres of
            # O(1)): rounding of a few products each, ~1e-15; 1e-13 leaves a margin.
            np.testing.assert_allclose(R[i, j], X.rotation().matrix(), atol=1e-13)
            np.testing.assert_allclose(p[i, j], X.translation(), atol=1e-13)
    with pytest.raises(ValueError, match="shape"):
        batch.poses(np.zeros((2, 13)))
    with pytest.raises(ValueError, match="unknown bodies.*nonexistent"):
        BodyPoseBatch(plant, ["nonexistent"])


def test_free_body_is_refused():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    plant.AddRigidBody("floater", SpatialInertia(1.0, np.zeros(3), UnitInertia(1, 1, 1)))
    plant.Finalize()
    with pytest.raises(ValueError, match="floater"):
        BodyPoseBatch(plant, ["floater"])


def test_checker_refuses_unsupported_shapes():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("b", SpatialInertia(1.0, np.zeros(3), UnitInertia(1, 1, 1)))
    plant.WeldFrames(plant.world_frame(), body.body_frame())
    from pydrake.multibody.plant import CoulombFriction

    plant.RegisterCollisionGeometry(
        body, RigidTransform(), Ellipsoid(1, 2, 3), "egg", CoulombFriction()
    )
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), Box(1, 1, 1), "obstacle::b", CoulombFriction()
    )
    plant.Finalize()
    from rmp_drake.evaluation.clearance import ClearanceChecker

    with pytest.raises(ValueError, match="egg.*Ellipsoid"):
        ClearanceChecker(plant, scene_graph, obstacle_prefix="obstacle::")


def test_margin_must_be_positive(demo_checker):
    with pytest.raises(ValueError, match="margin"):
        demo_checker.check(YUMI_Q0, 0.0)


# ---------------------------------------------------------------------------------------
# Control points against the link geometry (issue 12, item 2).

#: The spheres are built to contain the geometry (models/yumi/generate_model.py), so the
#: largest gap must be 0 up to the file's rounding of centres and radii to 0.01 mm.
COVERAGE_BOUND = 1e-5


def test_control_points_cover_their_link_geometry(demo_checker):
    """Sample each body's collision geometry surface (a 120 × 120 grid per patch) and
    report the largest gap to the union of that body's control-point spheres."""
    points = load_control_points()
    gaps = {}
    for i, geometry in enumerate(demo_checker.geometries):
        if geometry.group == "obstacle" or geometry.body not in {p.body for p in points}:
            continue
        spheres = [p for p in points if p.body == geometry.body]
        centres = np.array([p.p_BC for p in spheres])
        radii = np.array([p.radius for p in spheres])
        samples = []
        for patch, (u0, u1), (v0, v1) in surface_patches(geometry.primitive):
            U, V = np.meshgrid(np.linspace(u0, u1, 120), np.linspace(v0, v1, 120), indexing="ij")
            samples.append(surface_points(geometry.primitive, patch, U.ravel(), V.ravel()))
        R_BG, p_BG = demo_checker.pose_in_body(i)
        p_B = np.concatenate(samples) @ R_BG.T + p_BG
        excess = np.min(np.linalg.norm(p_B[:, None] - centres[None], axis=2) - radii, axis=1)
        gaps[geometry.body] = max(0.0, float(excess.max()))
    assert set(gaps) == {n for arm in ARMS for n in arm_body_names(arm)}
    largest = max(gaps, key=gaps.get)
    print(f"largest control-point gap: {1000 * gaps[largest]:.4f} mm ({largest})")
    assert gaps[largest] <= COVERAGE_BOUND, gaps


# ---------------------------------------------------------------------------------------
# The report.


def _scene_checker(scenario):
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    return yumi_clearance_checker(plant, scene_graph, builder.Build())


def test_report_lists_approaches_and_collisions(fixture):
    """cylinder_1 moved toward the right gripper at q0 until the exact clearance is 3 mm (a
    warning naming the closest pair) or −2 mm (a collision)."""
    path = ROOT / fixture["scenario"]
    scenario = load_scenario(path)
    checker = _scene_checker(scenario)
    q0 = np.asarray(scenario.q0)
    R, p = checker.geometry_poses(q0)
    b = next(i for i, g in enumerate(checker.geometries) if g.name == "obstacle::cylinder_1")
    pairs = [pair for pair in checker.pairs if pair.b == b]
    a = np.array([pair.a for pair in pairs])
    start = checker.pair_distances(q0, [pair.index for pair in pairs])[0]
    nearest = a[np.argmin(start)]

    def clearance_at(x):  # exact, the cylinder's centre at x
        n = a.size
        return signed_distance(
            checker.primitives, a, R[0, a], p[0, a], np.full(n, b),
            np.tile(R[0, b], (n, 1, 1)), np.tile(x, (n, 1)),
        ).distance.min()  # fmt: skip

    # Move along the contact normal (the distance's gradient in the cylinder's position).
    h = 1e-6
    grad = np.array(
        [
            (clearance_at(p[0, b] + h * e) - clearance_at(p[0, b] - h * e)) / (2 * h)
            for e in np.eye(3)
        ]
    )
    u = -grad / np.linalg.norm(grad)

    def clearance(t):
        return clearance_at(p[0, b] + t * u)

    summaries = {}
    for want in (0.003, -0.002):
        lo, hi = 0.0, float(start.min()) + 0.05  # clearance(lo) > want > clearance(hi)
        assert clearance(lo) > want > clearance(hi)
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if clearance(mid) > want else (lo, mid)
        moved = load_scenario(path)
        cylinder = next(c for c in moved.obstacles if c.name == "cylinder_1")
        cylinder.p_WC = list(np.asarray(cylinder.p_WC) + lo * u)
        times = np.array([0.0, 0.002, 0.004])
        summary = summarize_clearance(
            _scene_checker(moved), times, np.tile(q0, (3, 1)), margin=0.005
        )
        summaries[want] = summary
        closest = min(summary.approaches, key=lambda e: e.distance)
        assert closest.geometry_b == "obstacle::cylinder_1"
        assert closest.geometry_a == checker.geometries[nearest].name
        assert closest.category == OBSTACLE_CATEGORY and closest.steps == 3
        assert closest.distance == pytest.approx(want, abs=1e-6)
        lines = "\n".join(clearance_lines(summary))
        assert f"{checker.geometries[nearest].name.split('::')[1]} / cylinder_1" in lines
    assert summaries[0.003].collision_free
    assert summaries[0.003].collision_intensity() == 0.0
    assert summaries[-0.002].collision_intensity("robot–obstacle") == 1.0
    assert "WARNING" in "\n".join(clearance_lines(summaries[0.003]))
    assert not summaries[-0.002].collision_free
    report = "\n".join(clearance_lines(summaries[-0.002]))
    assert "COLLISION" in report and "collision: YES" in report


def test_batched_target_errors_match_the_per_state_ones(fixture):
    """The demo's post-processing computes TCP errors for all states at once; they equal
    the per-state plant computation (``_errors``) it replaced."""
    from rmp_drake.simulation.runner import (
        _batch_errors,
        _Checker,
        _errors,
    )
    from rmp_drake.yumi.model import tcp_frame_name

    scenario = load_scenario(ROOT / fixture["scenario"])
    checker = _Checker(scenario)
    rng = np.random.default_rng(11)
    q = YUMI_Q0 + rng.normal(scale=0.8, size=(8, 14))
    poses = checker.tcp_poses(q)
    plant = checker.plant
    context = plant.CreateDefaultContext()
    for target in scenario.targets:
        R_WF, p_WF = poses[target.arm]
        batch = _batch_errors(R_WF, p_WF, target)
        frame = plant.GetFrameByName(tcp_frame_name(target.arm))
        for i in range(q.shape[0]):
            plant.SetPositions(context, q[i])
            np.testing.assert_allclose(
                batch[i], _errors(frame, context, _pose(target), target), atol=1e-9
            )


def _pose(target):
    from rmp_drake.simulation.runner import target_pose

    return target_pose(target)


def test_isolated_jumps_counts_returning_steps_within_a_trial_and_mask():
    # sims/check_clearance.py's jump measure: a 3 mm spike that comes back counts (2nd
    # difference 3 mm > 2 mm), a ramp does not, the trial restart is not a step, and
    # the mask keeps only the chosen steps.
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "check_clearance", ROOT / "sims" / "check_clearance.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    d = np.array([0.05, 0.05, 0.053, 0.05, 0.051, 0.052, 0.08, 0.08, 0.08])
    q = np.zeros((d.size, 1))
    q[6:] = 1.0  # a restart between steps 5 and 6: the 28 mm step there is not a jump
    jump, count = module.isolated_jumps(d, q)
    assert jump == pytest.approx(0.003) and count == 1
    keep = np.ones(d.size, bool)
    keep[2] = False
    jump, count = module.isolated_jumps(d, q, keep)
    # Left: step 3 (0.050 between 0.053 and 0.051: 2 mm, not above 2 mm) and step 1 (1.5 mm).
    assert jump == pytest.approx(0.002) and count == 0
