"""Active sets (rmp_drake.kinematics.active_sets): the pruned controller is the full one.

- ``ObstacleSet.lower_bounds`` bounds the signed distance from below wherever it is
  positive (every shape, random poses, points inside, near and far), exactly outside
  spheres, capsules, boxes and half-spaces, within ``(√2 − 1) r`` of a cylinder;
- ``ObstacleSet.distance_and_curvature_at`` gives ``distance_and_curvature``'s values pair
  for pair, for the shipped shapes and a user shape, one at a time in floats
  (``obstacle_scalar``, checked against each shape's ``_rates`` on random and degenerate
  points) or vectorized;
- the collision leaves are exactly zero (``f = 0``, ``M = 0``) at and beyond
  ``vanishes_beyond`` for every velocity, and ``take(indices)`` gives their rows;
- ``compute(active_only=True)``: every distance below its cut-off is in the active set
  (none is pruned that a leaf could see), with the rows of the full evaluation, and the
  pruned ones are at or beyond their cut-offs; on the YuMi's fuzzed states (limits,
  contact, inside obstacles), states with a distance at the cut-off (``± 1e-12`` m, at
  ``MARGIN``) and in contact, and on two test arms with all five shapes, self-collision
  pairs, per-instance leaves and a second reader;
- the controllers with and without active sets give the same ``q̈``, root ``f`` and ``M``
  to rounding on all those states.
"""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import make_two_arm_plant, two_arm_control_points
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding
from pydrake.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder
from test_fuzz_controller import fuzz_states

from rmp_drake import RmpFlowBuilder
from rmp_drake.core.leaves import BarrierCollisionRmp, CollisionRmp, D3CollisionRmp
from rmp_drake.core.leaves.base import GdsSpec, LeafRmp, evaluator
from rmp_drake.core.rmp import Rmp
from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.geometry.shapes import (
    BoxObstacle,
    CapsuleObstacle,
    CylinderObstacle,
    HalfSpaceObstacle,
    Obstacle,
    SphereObstacle,
)
from rmp_drake.geometry.shapes_scalar import SCALAR_RATES
from rmp_drake.kinematics.active_sets import (
    MARGIN,
    instance_cutoffs,
    leaf_cutoffs,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.runner import (
    default_scenario_path,
    target_pose,
)
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.model import add_yumi_with_scene

SETTINGS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)
#: Rounding of a distance of a point within ~1 m of an obstacle: a few ulps of 1 m.
ROUNDING = 1e-12


def _random_rotation(rng) -> np.ndarray:
    return RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)).ToRotationMatrix().matrix()


class _UserSphere(Obstacle):
    """A shape without the batching hooks or bounding boxes (a user's subclass)."""

    def __init__(self, radius: float) -> None:
        self.radius = radius

    def distance_local(self, p_OQ):
        return SphereObstacle(self.radius).distance_local(p_OQ)


def _random_set(rng, user: bool = False):
    """Every shape once (and a user shape), random parameters and poses, and points
    around each: inside, near the surface and up to 0.3 m away (in its frame)."""
    r, L = rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.5)
    obstacles = [
        SphereObstacle(r),
        CapsuleObstacle(r, L),
        CylinderObstacle(rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.5)),
        BoxObstacle(tuple(rng.uniform(0.02, 0.5, 3))),
        HalfSpaceObstacle(),
    ] + ([_UserSphere(r)] if user else [])
    O = len(obstacles)
    R = np.array([_random_rotation(rng) for _ in range(O)])
    p = rng.uniform(-1.0, 1.0, (O, 3))
    points = []
    for o in range(O):
        local = rng.uniform(-0.6, 0.6, (40, 3))
        local[:10] *= 0.1  # inside or near the centre
        points.append(local @ R[o].T + p[o])
    return obstacles, R, p, np.concatenate(points)


@SETTINGS
@given(seeds)
def test_lower_bounds_are_lower_bounds_and_exact_where_promised(seed):
    rng = np.random.default_rng(seed)
    obstacles, R, p, points = _random_set(rng, user=True)
    oset = ObstacleSet(obstacles, R, p)
    phi = oset.distance(points).phi  # (K, O)
    _, q_O, _ = oset.local_coordinates(points, np.zeros_like(points))
    bound = oset.lower_bounds(q_O).T
    positive = bound > 0.0
    assert np.all(bound[positive] <= phi[positive] + ROUNDING)
    outside = phi > 0.0
    for o, obstacle in enumerate(obstacles):
        rows = outside[:, o]
        if isinstance(obstacle, CylinderObstacle):  # the rims: at most (√2 − 1) r below
            gap = (np.sqrt(2.0) - 1.0) * obstacle.radius
            assert np.all(bound[rows, o] >= phi[rows, o] - gap - ROUNDING)
        elif isinstance(obstacle, _UserSphere):  # no bounding boxes: no bound
            assert np.all(bound[:, o] == 0.0)
        else:
            np.testing.assert_allclose(bound[rows, o], phi[rows, o], rtol=0, atol=ROUNDING)
    assert positive.sum() > positive.size // 2  # most pairs are outside, and bounded
    # below() is the comparison with a limit on squared distances: the same answer except
    # within rounding of the limit.
    limit = rng.choice([-np.inf, np.inf, 0.0, 0.1], bound.T.shape) + rng.uniform(
        -0.2, 0.5, bound.T.shape
    )
    below = oset.below(q_O, oset.bound_limits(limit))
    clear = np.abs(bound.T - limit) > ROUNDING
    np.testing.assert_array_equal(below[clear], (bound.T < limit)[clear])


@SETTINGS
@given(seeds, st.booleans())
def test_chosen_pairs_give_the_full_evaluation(seed, moving):
    rng = np.random.default_rng(seed)
    obstacles, R, p, points = _random_set(rng, user=True)
    oset = ObstacleSet(obstacles, R, p)
    K, O = points.shape[0], len(obstacles)
    velocities = rng.normal(size=(K, 3))
    motion = (rng.normal(size=(O, 3)), rng.normal(size=(O, 3))) if moving else (None, None)
    phi, grad, curvature = oset.distance_and_curvature(points, velocities, R, p, *motion)
    R_used, q_O, u_O = oset.local_coordinates(points, velocities, R, p, *motion)
    chosen = rng.choice(K * O, size=rng.integers(1, 40), replace=False)
    point, obstacle = np.divmod(chosen, O)
    phi_at, grad_at, curvature_at = oset.distance_and_curvature_at(
        q_O[:, obstacle, point], u_O[:, obstacle, point], obstacle, R_used
    )
    # The same closed forms on the same local coordinates: the same values up to the
    # last bits (numpy's vectorized hypot/sqrt on contiguous arrays and its scalar libm
    # path on gathered ones may round differently by an ulp or two; the world gradient is
    # one 3-term product per entry, written with another einsum).
    assert_equal_to_rounding(phi_at, phi[point, obstacle])
    # The curvature sums terms of size ~‖u‖²/distance that may cancel (seed 18, moving:
    # 0.0077 off by 3e-14), so its rounding is relative to ‖u‖² as well as to itself.
    u2 = np.sum(u_O[:, obstacle, point] ** 2, axis=0)
    scale = np.maximum(np.maximum(1.0, np.abs(curvature[point, obstacle])), u2)
    assert np.all(np.abs(curvature_at - curvature[point, obstacle]) <= 1e-13 * scale)
    assert_equal_to_rounding(grad_at, grad[point, obstacle])


def _degenerate_points(rng, obstacle) -> np.ndarray:
    """Points on the shape's region boundaries and degenerate sets, in its frame: the
    centre, the axis, faces, edges, corners, rims, exact inside ties, denormal offsets."""
    tiny = 1e-310  # a denormal offset, below DEGENERATE_DISTANCE
    if isinstance(obstacle, BoxObstacle):
        h = 0.5 * np.array(obstacle.size)
        signs = rng.choice([-1.0, 1.0], (30, 3))
        corner = signs * h
        face = corner * np.array([1.0, 0.3, -0.2])
        tie = np.full((10, 3), 0.5 * h.min()) * signs[:10]  # equidistant to faces?
        tie[:, :2] = signs[:10, :2] * (h[:2] - h.min() * 0.5)  # two faces equally near
        return np.concatenate([corner, face, tie, corner + tiny, np.zeros((1, 3))])
    if isinstance(obstacle, HalfSpaceObstacle):
        return np.array([[0.0, 0.0, 0.0], [1.0, 2.0, tiny], [0.3, -0.1, -tiny]])
    r = obstacle.radius
    half = 0.5 * getattr(obstacle, "length", 0.0)
    angle = rng.uniform(0.0, 2.0 * np.pi, 20)
    ring = np.stack([np.cos(angle), np.sin(angle), np.zeros(20)], axis=1)
    z = rng.choice([-1.0, 1.0], (20, 1)) * half
    axis = np.stack([np.zeros(20), np.zeros(20), rng.uniform(-2, 2, 20) * half], axis=1)
    return np.concatenate(
        [np.zeros((1, 3)), axis, ring * r + z, ring * r, ring * (r + tiny) + z, [[tiny, 0, 0]]]
    )


@SETTINGS
@given(seeds)
def test_scalar_rates_are_the_vectorized_rates(seed):
    """obstacle_scalar's one-pair forms against each shape's _rates, point for point."""
    rng = np.random.default_rng(seed)
    obstacles, *_ = _random_set(rng)
    for obstacle in obstacles:
        form = SCALAR_RATES[type(obstacle)]
        q = np.concatenate([rng.uniform(-0.6, 0.6, (60, 3)), _degenerate_points(rng, obstacle)])
        v = rng.normal(size=q.shape) * rng.choice([0.0, 1.0, 10.0], (q.shape[0], 1))
        M = q.shape[0]
        params = obstacle._rate_parameters()
        vector_params = tuple(
            np.repeat(np.asarray(a, float)[None], M, axis=0).T.copy() for a in params
        )
        phi, g, curvature = type(obstacle)._rates(q.T.copy(), v.T.copy(), *vector_params)
        floats = tuple(tuple(float(c) for c in a) if np.ndim(a) else float(a) for a in params)
        pairs = zip(q.tolist(), v.tolist(), strict=True)  # floats, as ObstacleSet passes
        scalar = np.array([form(*q_k, *v_k, *floats) for q_k, v_k in pairs])
        name = type(obstacle).__name__
        # The same expressions in the same order; only hypot and sqrt (libm against
        # numpy's vectorized loops) may round differently, by an ulp of the terms
        # (coordinates of O(1) m: phi = |q| − r cancels them, so not of phi itself).
        assert_equal_to_rounding(scalar[:, 0], phi, err_msg=name)
        assert_equal_to_rounding(scalar[:, 1:4], g.T, err_msg=name)
        # The curvature is a sum of terms of size ~‖v‖²/distance that may cancel (a box
        # point with ‖v‖ ≈ 20 m/s: terms ~400, sum 0.03), so its rounding is relative to
        # ‖v‖² as well as to its own size.
        scale = np.maximum(np.maximum(1.0, np.abs(curvature)), np.sum(v * v, axis=1))
        assert np.all(np.abs(scalar[:, 4] - curvature) <= 1e-13 * scale), name


def _collision_leaves(rng, K: int) -> list[LeafRmp]:
    r_w = rng.uniform(0.02, 0.2, K)
    return [
        CollisionRmp(
            influence_radius=r_w,
            contact_length=rng.uniform(0.002, 0.05, K),
            weight=rng.uniform(1.0, 200.0, K),
            rest_fraction=rng.uniform(0.01, 1.0, K),
            speed_scale=rng.uniform(0.05, 1.0, K),
            repulsion=rng.uniform(0.0, 30.0, K),
            damping=rng.uniform(0.0, 100.0, K),
        ),
        D3CollisionRmp(
            influence_radius=r_w,
            speed_scale=rng.uniform(0.05, 1.0, K),
            repulsion=rng.uniform(0.0, 30.0, K),
            damping=rng.uniform(0.0, 10.0, K),
            distance_floor=rng.uniform(1e-6, 1e-3, K),
        ),
        BarrierCollisionRmp(
            rest_fraction=rng.uniform(0.01, 1.0, K),
            gain=rng.uniform(0.0, 1e-4, K),
            damping=rng.uniform(0.0, 10.0, K),
            influence_radius=r_w,
            distance_floor=rng.uniform(1e-4, 1e-2, K),
        ),
    ]


@SETTINGS
@given(seeds, st.integers(1, 30))
def test_collision_leaves_vanish_beyond_their_cutoff(seed, K):
    rng = np.random.default_rng(seed)
    for leaf in _collision_leaves(rng, K):
        cutoff = leaf.vanishes_beyond()
        beyond = cutoff + rng.choice([0.0, 1e-12, 1e-3, 10.0], K) * rng.random(K)
        xd = rng.normal(size=(K, 1)) * rng.choice([0.0, 0.1, 10.0, 1e3], (K, 1))
        rmp = leaf(beyond[:, None], xd)
        assert np.all(rmp.f == 0.0) and np.all(rmp.M == 0.0), type(leaf).__name__
        # Just inside and approaching, the metric is not zero: the cut-off is tight.
        inside = leaf((0.99 * cutoff)[:, None], -np.ones((K, 1)))
        assert np.all(inside.M > 0.0), type(leaf).__name__
    assert BarrierCollisionRmp().vanishes_beyond() is None
    assert CollisionRmp(influence_radius=0.07).vanishes_beyond() == 0.07


@SETTINGS
@given(seeds, st.integers(1, 30))
def test_take_gives_the_rows_of_the_full_leaf(seed, K):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.05, 0.3, (K, 1))
    xd = rng.normal(size=(K, 1))
    indices = rng.choice(K, size=rng.integers(0, K + 1), replace=bool(rng.integers(2)))
    for leaf in _collision_leaves(rng, K):
        full = evaluator(leaf)(x, xd)
        part = leaf.take(indices)
        assert part.batch_size == indices.size and leaf.batch_size == K
        rows = evaluator(part)(x[indices], xd[indices])
        # The same formulas on a subset of the rows: numpy's loops over arrays of another
        # length may round differently, by a few ulps of the entries.
        assert_equal_to_rounding(rows.f, full.f[indices])
        assert_equal_to_rounding(rows.M, full.M[indices])
        checked = part(x[indices], xd[indices])  # the checked call: the same evaluation
        np.testing.assert_array_equal(checked.f, rows.f)
    shared = CollisionRmp()
    assert shared.take(np.array([3, 1])) is shared


class _PerInstanceWithoutTake(LeafRmp):
    """Declares a cut-off but has per-instance parameters and no take()."""

    dim = 1

    def __init__(self, K: int) -> None:
        self.batch_size = K

    def __call__(self, x, xd):
        return Rmp(np.zeros_like(x), np.zeros((x.shape[0], 1, 1)))

    def gds(self, k: int = 0) -> GdsSpec:
        raise NotImplementedError

    def vanishes_beyond(self):
        return 0.1


def test_cutoffs_of_instances_and_leaves():
    leaf = CollisionRmp(influence_radius=np.array([0.1, 0.2, 0.3]))
    np.testing.assert_array_equal(leaf_cutoffs(leaf, 3), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(leaf_cutoffs(CollisionRmp(), 2), [0.05, 0.05])
    assert np.all(leaf_cutoffs(BarrierCollisionRmp(), 2) == np.inf)  # no cut-off
    assert np.all(leaf_cutoffs(_PerInstanceWithoutTake(2), 2) == np.inf)  # cannot take
    cutoffs = instance_cutoffs(
        5, [(np.array([0, 1, 2]), leaf), (np.array([2]), CollisionRmp(influence_radius=0.5))]
    )
    np.testing.assert_array_equal(cutoffs, [0.1, 0.2, 0.5, -np.inf, -np.inf])


# ---- the Drake layer ------------------------------------------------------------------


def _check_active_spaces(task_maps, context, poses=None) -> dict[str, int]:
    """compute(active_only=True) against compute(): returns the active counts."""
    full = task_maps.compute(context, poses)
    active = task_maps.compute(context, poses, active_only=True)
    counts = {}
    for kind in ("distance", "pair_distance"):
        if kind not in full:
            continue
        cutoffs = task_maps.active_cutoffs(kind)
        rows, instances = active[kind], active[kind].instances
        assert np.all(np.diff(instances) > 0)
        # Safety: every distance a leaf can see (below its cut-off) is active ...
        needed = np.flatnonzero(full[kind].y[:, 0] < cutoffs)
        assert np.isin(needed, instances).all(), (kind, np.setdiff1d(needed, instances))
        # ... and every pruned one is at or beyond its cut-off, where its leaves are 0.
        pruned = np.setdiff1d(np.arange(cutoffs.size), instances)
        assert np.all(full[kind].y[pruned, 0] >= cutoffs[pruned])
        # The active rows are the full evaluation's: the same formulas, rounded in another
        # order (3-term products as another einsum, vectorized or scalar libm): a few ulps
        # of the largest term, e.g. of a curvature term ‖u‖²/ρ in the bias that cancels.
        for name in ("y", "yd", "J", "Jdot_v"):
            a, b = getattr(rows, name), getattr(full[kind], name)[instances]
            scale = max(1.0, float(np.abs(b).max(initial=0.0)))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * scale, err_msg=f"{kind}.{name}")
        counts[kind] = instances.size
    return counts


def _same_controller_output(pruned, full, context_p, context_f) -> None:
    """The two controllers' root RMPs and q̈ agree to rounding."""
    a = pruned.GetOutputPort("root_rmp").Eval(context_p)
    b = full.GetOutputPort("root_rmp").Eval(context_f)
    # f and M sum the same nonzero terms (the pruned rows are exact zeros), in another
    # order: rounding of the order of eps times the sum of the terms' magnitudes, which
    # 1e-12 of the largest entry covers for these few-hundred-term sums.
    np.testing.assert_allclose(a.f, b.f, rtol=0, atol=1e-12 * max(1.0, np.abs(b.f).max()))
    np.testing.assert_allclose(a.M, b.M, rtol=0, atol=1e-12 * max(1.0, np.abs(b.M).max()))
    # q̈ = M⁻¹f: a relative perturbation δ of f and M moves it by ≲ 2κ(M)δ (relative).
    scale = np.linalg.cond(b.M) * max(1.0, np.abs(b.qdd).max())
    np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=1e-11 * scale)


def _yumi_controllers():
    scenario = load_scenario(default_scenario_path())
    out = []
    for active_sets in (True, False):
        builder = DiagramBuilder()
        plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
        targets = targets_by_phase(scenario)[0]
        q0 = np.asarray(scenario.q0, dtype=float)
        rmp, diagram = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, YumiRmpParams(), active_sets=active_sets
        )
        context = diagram.CreateDefaultContext()
        for target in targets:
            if target.rpy_WT:
                diagram.GetInputPort(f"X_WT_{target.arm}").FixValue(context, target_pose(target))
            else:
                diagram.GetInputPort(f"p_WT_{target.arm}").FixValue(context, target.p_WT)
        out.append((plant, rmp.task_maps, diagram, context))
    return out, np.asarray(scenario.q0, dtype=float)


def _at_cutoff_states(plant, task_maps, q0, rng, n: int):
    """States with one control point at a chosen distance from the table or a cylinder:
    at the cut-off r_w (± 1e-12 m, + MARGIN), just inside it, in contact, inside."""
    r_w = YumiRmpParams().collision_r_w
    targets = [r_w, r_w - 1e-12, r_w + 1e-12, r_w + MARGIN, r_w - 1e-6, 0.0, -0.01]
    context = plant.CreateDefaultContext()
    radii = np.array([p.radius for p in task_maps.control_points])
    defaults = [o.X_WO for o in task_maps.obstacles]
    states = []
    for i in range(n):
        q = q0 + 0.3 * rng.normal(size=q0.size)
        v = rng.normal(size=q0.size)
        plant.SetPositions(context, q)
        p_WC = task_maps.compute(context)["point"].y
        c = rng.integers(len(p_WC))
        s = targets[i % len(targets)]
        poses = list(defaults)
        o = int(rng.integers(4))  # the table (a box) or one of the three cylinders
        shape = task_maps.obstacles[o].shape
        if isinstance(shape, Box):  # the table's top face at s below the sphere
            poses[o] = RigidTransform(p_WC[c] - [0.0, 0.0, radii[c] + s + shape.height() / 2])
        else:  # a cylinder's wall at s beside it, at mid-height
            angle = rng.uniform(0.0, 2.0 * np.pi)
            offset = (shape.radius() + radii[c] + s) * np.array([np.cos(angle), np.sin(angle), 0])
            poses[o] = RigidTransform(p_WC[c] + offset)
        states.append((np.concatenate([q, v]), poses))
    return states


def test_yumi_active_sets_are_safe_and_give_the_same_controller():
    (pruned, full), q0 = _yumi_controllers()
    plant, task_maps, diagram_p, context_p = pruned
    _, _, diagram_f, context_f = full
    kinematics_context = plant.CreateDefaultContext()
    # Typical states (the demo's posture): a small fraction of the distances is active.
    plant.SetPositions(kinematics_context, q0)
    counts = _check_active_spaces(task_maps, kinematics_context)
    assert counts["distance"] < 0.1 * task_maps.active_cutoffs("distance").size
    assert counts["pair_distance"] < 0.1 * task_maps.active_cutoffs("pair_distance").size

    fuzzed = fuzz_states(plant, task_maps, 100, seed=3)
    states = list(zip(fuzzed.x, fuzzed.poses, strict=True))
    states += _at_cutoff_states(plant, task_maps, q0, np.random.default_rng(5), 70)
    nq = plant.num_positions()
    seen = {"distance": 0, "pair_distance": 0}
    for x, poses in states:
        plant.SetPositionsAndVelocities(kinematics_context, x)
        for kind, n in _check_active_spaces(task_maps, kinematics_context, poses).items():
            seen[kind] += n
        for diagram, context in ((diagram_p, context_p), (diagram_f, context_f)):
            diagram.GetInputPort("state").FixValue(context, x)
            diagram.GetInputPort("obstacle_poses").FixValue(
                context, poses + [o.X_WO for o in task_maps.obstacles[len(poses) :]]
            )
        _same_controller_output(diagram_p, diagram_f, context_p, context_f)
    assert nq == 14 and seen["distance"] > 0 and seen["pair_distance"] > 0  # both exercised


def _two_arm_controllers():
    """Two test arms against all five shapes, self-collision pairs, the default collision
    leaf (per-instance radii) and a second reader of some distances (a barrier without a
    cut-off, per-instance: always active, restricted with take())."""
    out = []
    for active_sets in (True, False):
        _, plant, scene_graph = make_two_arm_plant()
        rmp = RmpFlowBuilder(plant)
        rmp.add_position_target("left", "left_tool")
        rmp.add_control_points(two_arm_control_points())
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
        rmp.add_obstacle("capsule", Capsule(0.04, 0.2), RigidTransform([0.3, -0.3, 0.4]))
        rmp.add_obstacle("cylinder", Cylinder(0.05, 0.3), RigidTransform([0.0, 0.4, 0.3]))
        rmp.add_obstacle("box", Box(0.2, 0.1, 0.3), RigidTransform([-0.3, -0.3, 0.3]))
        rmp.add_obstacle("ground", HalfSpace(), RigidTransform([0.0, 0.0, 0.05]))
        rmp.add_obstacle("ball", Sphere(0.06), RigidTransform([0.25, 0.25, 0.5]))
        rmp.add_self_collision(scene_graph, np.zeros(plant.num_positions()), samples=20)
        rmp.add_joint_limits()
        rmp.add_damping()
        O = len(rmp.task_maps.obstacles)
        extra = np.arange(0, len(rmp.task_maps.control_points) * O, 5)
        rmp.add_leaf(
            "barrier",
            "distance",
            extra,
            BarrierCollisionRmp(rest_fraction=np.full(extra.size, 1e-6), gain=1e-12),
        )
        diagram = rmp.build(active_sets=active_sets)
        context = diagram.CreateDefaultContext()
        diagram.GetInputPort("p_WT_left").FixValue(context, [0.3, 0.2, 0.4])
        out.append((plant, rmp.task_maps, diagram, context))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_two_arms_all_shapes_active_sets_are_safe_and_give_the_same_controller(seed):
    pruned, full = _two_arm_controllers()
    plant, task_maps, diagram_p, context_p = pruned
    _, _, diagram_f, context_f = full
    rng = np.random.default_rng(seed)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    kinematics_context = plant.CreateDefaultContext()
    seen = {"distance": 0, "pair_distance": 0}
    for _ in range(60):
        x = np.concatenate([rng.uniform(lo, hi), rng.normal(size=lo.size)])
        plant.SetPositionsAndVelocities(kinematics_context, x)
        for kind, n in _check_active_spaces(task_maps, kinematics_context).items():
            seen[kind] += n
        for diagram, context in ((diagram_p, context_p), (diagram_f, context_f)):
            diagram.GetInputPort("state").FixValue(context, x)
        _same_controller_output(diagram_p, diagram_f, context_p, context_f)
    assert seen["distance"] > 0 and seen["pair_distance"] > 0


def test_set_active_cutoffs_errors():
    _, plant, scene_graph = make_two_arm_plant()
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(two_arm_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    tm = rmp.task_maps
    size = len(tm.control_points) * len(tm.obstacles)
    with pytest.raises(ValueError, match="kinds .*'distance', 'pair_distance'.*'joint'"):
        tm.set_active_cutoffs("joint", np.zeros(3))
    with pytest.raises(ValueError, match=f"distance: cutoffs must be {size} values"):
        tm.set_active_cutoffs("distance", np.zeros(size + 1))
    with pytest.raises(ValueError, match="no NaN"):
        tm.set_active_cutoffs("distance", np.full(size, np.nan))
    tm.set_active_cutoffs("distance", np.full(size, 0.05))
    np.testing.assert_array_equal(tm.active_cutoffs("distance"), np.full(size, 0.05))
    assert tm.active_cutoffs("pair_distance") is None


def test_demo_closed_loop_is_the_same_with_and_without_active_sets():
    """The demo's first phase at its 4 ms fixed rate for 1.2 s (300 control steps, through
    the approach of cylinder_0): the trajectories with and without active sets agree to
    rounding, so the pruning changes nothing the demo reports."""
    from pydrake.systems.analysis import Simulator

    from rmp_drake.systems.drive import add_kinematic_drive

    scenario = load_scenario(default_scenario_path())
    targets = targets_by_phase(scenario)[0]
    q0 = np.asarray(scenario.q0, dtype=float)
    finals = []
    for active_sets in (True, False):
        builder = DiagramBuilder()
        plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
        _, controller = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, YumiRmpParams(), builder, active_sets=active_sets
        )
        period = scenario.controller.control_period
        integrator = add_kinematic_drive(builder, plant, scene_graph, controller, period)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        integrator.set_state(integrator.GetMyContextFromRoot(context), q0)
        controller_context = controller.GetMyContextFromRoot(context)
        for target in targets:
            if target.rpy_WT:
                port = controller.GetInputPort(f"X_WT_{target.arm}")
                port.FixValue(controller_context, target_pose(target))
            else:
                port = controller.GetInputPort(f"p_WT_{target.arm}")
                port.FixValue(controller_context, np.asarray(target.p_WT, dtype=float))
        simulator.AdvanceTo(1.2)
        x = integrator.GetOutputPort("state").Eval(integrator.GetMyContextFromRoot(context))
        finals.append(np.array(x))
    assert np.linalg.norm(finals[1][14:]) > 1e-3  # still moving: a trajectory, not a rest
    # Per step the controllers' q̈ differ by rounding (~1e-15 relative); 300 steps of a
    # contracting closed loop keep that far below 1e-9 rad and rad/s.
    np.testing.assert_allclose(finals[0], finals[1], rtol=0, atol=1e-9)
