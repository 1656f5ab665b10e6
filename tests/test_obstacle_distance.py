"""Analytic obstacle signed distances (rmp_drake.geometry.shapes).

- phi and grad agree with Drake SceneGraph's ``ComputeSignedDistanceToPoint`` (pydrake
  1.51.1 supports all five shapes used here: Sphere, Capsule, Cylinder, Box, HalfSpace,
  so no brute-force reference is needed);
- grad and hess are the central-difference derivatives of phi and grad;
- outputs are finite (and follow the documented conventions) at degenerate points;
- bad parameters raise ``ValueError`` naming the parameter.

Points are drawn with seeded numpy generators (several seeds per shape), in the shape's
frame ``O`` and then posed at a random ``X_WO``; the reference filters below are written
independently of the module (from the shapes' definitions).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numerics import assert_equal_to_rounding

from rmp_drake.geometry.shapes import (
    DEGENERATE_DISTANCE,
    BoxObstacle,
    CapsuleObstacle,
    CylinderObstacle,
    HalfSpaceObstacle,
    Obstacle,
    SphereObstacle,
    from_drake_shape,
)

SHAPE_NAMES = ["sphere", "capsule", "cylinder", "box", "halfspace"]
SEEDS = [0, 1, 2]

#: Drake reports phi and grad to ~1e-14 for these shapes (its own precision table), so
#: 1e-6 (the brief's bar) leaves orders of magnitude for rounding in the pose.
DRAKE_TOL = 1e-6
#: Points within this of a tie (a non-unique nearest point, where the gradient is
#: undefined and Drake's convention may differ) are left out of the gradient comparison.
TIE_MARGIN = 1e-6
#: Central-difference step and tolerance. With step h, the error of a central difference
#: is ≈ h²|f'''|/6 (truncation) + ε|f|/h (rounding). For grad vs FD(phi): |∂³phi| ~ 1/ρ²
#: with ρ the distance to the nearest singular set (centre, axis, edge), so with
#: ρ >= SINGULAR_MARGIN the error is ≲ 1e-12·1e4/6 + 2e-16·10/1e-6 ≈ 4e-9. For hess vs
#: FD(grad): |∂³grad| ~ 1/ρ³ gives ≲ 1e-12·1e6/6 + 2e-16/1e-6 ≈ 2e-7 (times a small
#: constant). FD_TOL = 1e-5 is above both with margin and far below any sign or factor
#: error (hess entries are O(1/ρ), grads O(1)).
FD_STEP = 1e-6
FD_TOL = 1e-5
#: Points within this of a region boundary (where the Hessian jumps, or the gradient
#: inside) are left out of the FD tests: a ±FD_STEP stencil never crosses one.
BOUNDARY_MARGIN = 1e-4
#: Points within this of a singular set (where the Hessian is unbounded) are left out of
#: the FD tests (see FD_TOL).
SINGULAR_MARGIN = 1e-2


# ---------------------------------------------------------------------------------------
# Random shapes, poses and points.


def random_params(name: str, rng: np.random.Generator) -> dict:
    """Random shape parameters (metres)."""
    if name == "sphere":
        return {"radius": rng.uniform(0.1, 1.0)}
    if name in ("capsule", "cylinder"):
        return {"radius": rng.uniform(0.1, 0.7), "length": rng.uniform(0.2, 1.5)}
    if name == "box":
        return {"size": rng.uniform(0.2, 1.5, size=3)}
    return {}


def drake_shape(name: str, params: dict):
    from pydrake.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere

    if name == "sphere":
        return Sphere(params["radius"])
    if name == "capsule":
        return Capsule(params["radius"], params["length"])
    if name == "cylinder":
        return Cylinder(params["radius"], params["length"])
    if name == "box":
        return Box(*params["size"])
    return HalfSpace()


def our_obstacle(name: str, params: dict) -> Obstacle:
    return {
        "sphere": SphereObstacle,
        "capsule": CapsuleObstacle,
        "cylinder": CylinderObstacle,
        "box": BoxObstacle,
        "halfspace": HalfSpaceObstacle,
    }[name](**params)


def extent(name: str, params: dict) -> np.ndarray:
    """Half-widths of the shape's bounding box in O (a unit box for the half-space)."""
    if name == "sphere":
        return np.full(3, params["radius"])
    if name == "capsule":
        r = params["radius"]
        return np.array([r, r, 0.5 * params["length"] + r])
    if name == "cylinder":
        r = params["radius"]
        return np.array([r, r, 0.5 * params["length"]])
    if name == "box":
        return 0.5 * np.asarray(params["size"])
    return np.ones(3)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_local_points(name: str, params: dict, rng: np.random.Generator, n: int) -> np.ndarray:
    """Points in O: half in the bounding box (mostly inside), half in 2.5× of it."""
    ext = extent(name, params)
    near = rng.uniform(-ext, ext, size=(n // 2, 3))
    far = rng.uniform(-2.5 * ext, 2.5 * ext, size=(n - n // 2, 3))
    return np.vstack([near, far])


def reference_features(name: str, params: dict, q: np.ndarray) -> dict:
    """Independent per-point features in O: the true phi, the distances to the shape's
    ties / region boundaries / singular sets (used to filter samples) and the region."""
    K = q.shape[0]
    inf = np.full(K, np.inf)
    if name == "sphere":
        n = np.linalg.norm(q, axis=1)
        region = np.where(n < params["radius"], "inside", "outside")
        return {"phi": n - params["radius"], "tie": n, "boundary": inf, "singular": n, **_r(region)}
    if name == "capsule":
        half = 0.5 * params["length"]
        c = np.zeros_like(q)
        c[:, 2] = np.clip(q[:, 2], -half, half)
        n = np.linalg.norm(q - c, axis=1)
        boundary = np.abs(np.abs(q[:, 2]) - half)
        region = np.where(np.abs(q[:, 2]) < half, "side", "end")
        region = np.char.add(region, np.where(n < params["radius"], "-in", "-out"))
        return {
            "phi": n - params["radius"],
            "tie": n,
            "boundary": boundary,
            "singular": n,
            **_r(region),
        }
    if name == "cylinder":
        r, half = params["radius"], 0.5 * params["length"]
        rho = np.hypot(q[:, 0], q[:, 1])
        u, w = rho - r, np.abs(q[:, 2]) - half
        inside = (u <= 0) & (w <= 0)
        phi = np.where(inside, np.maximum(u, w), np.hypot(np.maximum(u, 0), np.maximum(w, 0)))
        # Inside, the curved wall is nearest where u > w; there the axis is a tie.
        tie = np.where(inside, np.abs(u - w), inf)
        tie = np.minimum(tie, np.where(inside & (u > w), rho, inf))
        boundary = np.minimum.reduce([np.abs(u), np.abs(w), tie])
        singular = np.minimum(rho, np.hypot(u, w))  # the axis and the rim circles
        region = np.select(
            [inside & (u > w), inside, u <= 0, w <= 0],
            ["in-wall", "in-cap", "cap", "radial"],
            "rim",
        )
        return {"phi": phi, "tie": tie, "boundary": boundary, "singular": singular, **_r(region)}
    if name == "box":
        e = np.abs(q) - 0.5 * np.asarray(params["size"])
        inside = np.all(e <= 0, axis=1)
        outside_dist = np.linalg.norm(np.maximum(e, 0), axis=1)
        phi = np.where(inside, np.max(e, axis=1), outside_dist)
        top2 = np.sort(e, axis=1)[:, -2:]
        tie = np.where(inside, top2[:, 1] - top2[:, 0], inf)
        boundary = np.minimum(np.min(np.abs(e), axis=1), tie)
        # Outside an edge or corner the Hessian ~ 1/phi: the edge/corner is singular.
        singular = np.where(np.sum(e > 0, axis=1) >= 2, outside_dist, inf)
        region = np.array(["inside", "face", "edge", "corner"])[np.sum(e > 0, axis=1)]
        return {"phi": phi, "tie": tie, "boundary": boundary, "singular": singular, **_r(region)}
    region = np.where(q[:, 2] < 0, "inside", "outside")
    return {"phi": q[:, 2].copy(), "tie": inf, "boundary": inf, "singular": inf, **_r(region)}


#: Every region of each shape (see reference_features); each must be sampled.
REGIONS = {
    "sphere": {"inside", "outside"},
    "capsule": {"side-in", "side-out", "end-in", "end-out"},
    "cylinder": {"in-wall", "in-cap", "cap", "radial", "rim"},
    "box": {"inside", "face", "edge", "corner"},
    "halfspace": {"inside", "outside"},
}


def _r(region: np.ndarray) -> dict:
    return {"region": np.asarray(region, dtype=str)}


# ---------------------------------------------------------------------------------------
# Agreement with Drake's SceneGraph.


def drake_signed_distances(shapes: dict, poses: dict, points: dict) -> dict:
    """Registers every shape as an anchored proximity geometry at its pose and returns
    ``{name: (phi (K,), grad (K, 3))}`` from ``ComputeSignedDistanceToPoint``."""
    from pydrake.geometry import GeometryInstance, ProximityProperties, SceneGraph
    from pydrake.math import RigidTransform, RotationMatrix

    scene_graph = SceneGraph()
    source = scene_graph.RegisterSource("obstacle_distance_test")
    ids = {}
    for name, shape in shapes.items():
        R, p = poses[name]
        instance = GeometryInstance(RigidTransform(RotationMatrix(R), p), shape, name)
        instance.set_proximity_properties(ProximityProperties())
        ids[name] = scene_graph.RegisterAnchoredGeometry(source, instance)
    context = scene_graph.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(context)
    out = {}
    for name, p_WQ in points.items():
        phi, grad = np.empty(len(p_WQ)), np.empty((len(p_WQ), 3))
        for k, p in enumerate(p_WQ):
            results = {r.id_G: r for r in query.ComputeSignedDistanceToPoint(p)}
            assert ids[name] in results, f"Drake reported no distance to the {name}"
            phi[k] = results[ids[name]].distance
            grad[k] = np.asarray(results[ids[name]].grad_W).ravel()
        out[name] = (phi, grad)
    return out


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("seed", SEEDS)
def test_matches_drake_scene_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    params = {name: random_params(name, rng) for name in SHAPE_NAMES}
    shapes = {name: drake_shape(name, params[name]) for name in SHAPE_NAMES}
    poses = {name: (random_rotation(rng), rng.normal(size=3)) for name in SHAPE_NAMES}
    local = {name: random_local_points(name, params[name], rng, 120) for name in SHAPE_NAMES}
    world = {name: local[name] @ poses[name][0].T + poses[name][1] for name in SHAPE_NAMES}
    reference = drake_signed_distances(shapes, poses, world)
    for name in SHAPE_NAMES:
        obstacle = from_drake_shape(shapes[name])  # also checks the shape mapping
        assert obstacle == our_obstacle(name, params[name])
        phi, grad, _ = obstacle.distance(world[name], *poses[name])
        drake_phi, drake_grad = reference[name]
        features = reference_features(name, params[name], local[name])
        inside = features["phi"] < 0
        assert inside.sum() >= 10 and (~inside).sum() >= 10, name  # both sides sampled
        np.testing.assert_allclose(phi, drake_phi, rtol=0, atol=DRAKE_TOL, err_msg=name)
        # Gradients: skip ties, and the surface itself (where the box's grad jumps).
        keep = (features["tie"] > TIE_MARGIN) & (np.abs(features["phi"]) > TIE_MARGIN)
        assert keep.sum() >= 0.9 * len(keep), name
        assert set(features["region"]) == REGIONS[name], name
        np.testing.assert_allclose(
            grad[keep], drake_grad[keep], rtol=0, atol=DRAKE_TOL, err_msg=name
        )


@pytest.mark.filterwarnings("ignore")
def test_degenerate_conventions_match_drake() -> None:
    """Sphere centre (grad = +x of O) and box edges/corners (average face normal)."""
    from pydrake.geometry import Box, Sphere

    rng = np.random.default_rng(7)
    R, p = random_rotation(rng), rng.normal(size=3)
    shapes = {"sphere": Sphere(0.3), "box": Box(0.5, 0.75, 1.0)}
    # Exact edge midpoints and corners in O, posed with an identity rotation and a dyadic
    # translation so that they stay exactly on the features in O (a random pose would
    # round them off the edge, into a face region).
    edges_and_corners = np.array(
        [[0.25, 0.375, 0.0], [-0.25, 0.0, 0.5], [0.25, -0.375, -0.5], [-0.25, 0.375, 0.5]]
    )
    p_box = np.array([1.0, -2.0, 0.5])
    poses = {"sphere": (R, p), "box": (np.eye(3), p_box)}
    world = {"sphere": p[None, :], "box": edges_and_corners + p_box}
    reference = drake_signed_distances(shapes, poses, world)
    for name in shapes:
        phi, grad, hess = from_drake_shape(shapes[name]).distance(world[name], *poses[name])
        np.testing.assert_allclose(phi, reference[name][0], atol=1e-12, err_msg=name)
        np.testing.assert_allclose(grad, reference[name][1], atol=1e-12, err_msg=name)
        assert np.all(hess == 0.0)


# ---------------------------------------------------------------------------------------
# Derivatives against central differences.


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_derivatives_match_finite_differences(name: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    params = random_params(name, rng)
    obstacle = our_obstacle(name, params)
    R, p = random_rotation(rng), rng.normal(size=3)
    q = random_local_points(name, params, rng, 400)
    features = reference_features(name, params, q)
    keep = (features["boundary"] > BOUNDARY_MARGIN) & (features["singular"] > SINGULAR_MARGIN)
    q = q[keep]
    assert len(q) >= 200, (name, len(q))
    regions, counts = np.unique(features["region"][keep], return_counts=True)
    assert set(regions) == REGIONS[name] and counts.min() >= 5, (name, regions, counts)
    p_WQ = q @ R.T + p
    phi, grad, hess = obstacle.distance(p_WQ, R, p)
    np.testing.assert_allclose(phi, features["phi"][keep], rtol=0, atol=1e-12)

    fd_grad = np.empty_like(grad)
    fd_hess = np.empty_like(hess)
    for j in range(3):
        step = np.zeros(3)
        step[j] = FD_STEP
        plus = obstacle.distance(p_WQ + step, R, p)
        minus = obstacle.distance(p_WQ - step, R, p)
        fd_grad[:, j] = (plus.phi - minus.phi) / (2 * FD_STEP)
        fd_hess[:, :, j] = (plus.grad - minus.grad) / (2 * FD_STEP)
    np.testing.assert_allclose(grad, fd_grad, rtol=0, atol=FD_TOL)
    np.testing.assert_allclose(hess, fd_hess, rtol=0, atol=FD_TOL)
    np.testing.assert_allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(hess, np.swapaxes(hess, 1, 2))


def test_hessian_is_nonzero_inside_cylinder_near_wall() -> None:
    """Inside near the curved wall phi = ρ − r, whose Hessian t̂t̂ᵀ/ρ is not 0."""
    obstacle = CylinderObstacle(radius=1.0, length=4.0)
    _, grad, hess = obstacle.distance(np.array([[0.5, 0.0, 0.0]]), np.eye(3), np.zeros(3))
    np.testing.assert_allclose(grad[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(hess[0], np.diag([0.0, 2.0, 0.0]))


# ---------------------------------------------------------------------------------------
# Degenerate points.


def degenerate_local_points(name: str, params: dict) -> np.ndarray:
    """Centres, axes, ends, edges, corners, surfaces, near-denormal offsets, huge points."""
    tiny = DEGENERATE_DISTANCE
    common = [
        [0.0, 0.0, 0.0],
        [tiny / 4, 0.0, 0.0],
        [5e-324, 5e-324, 5e-324],
        [tiny, tiny, 0.0],
        [1e150, -1e150, 1e150],
        [0.0, 0.0, 1e300],
    ]
    if name == "sphere":
        r = params["radius"]
        extra = [[r, 0, 0], [0, 0, -r], [1e-300, 0, 0]]
    elif name in ("capsule", "cylinder"):
        r, half = params["radius"], 0.5 * params["length"]
        extra = [[0, 0, z] for z in (half, -half, 0.5 * half, 2 * half, half / 3)]
        extra += [[r, 0, half], [0, r, -half], [r, 0, 0], [0, -r, 0.3 * half]]
        extra += [[tiny / 2, 0, 0.1 * half], [0, 0, half + r], [2 * r, 0, 2 * half]]
        # Inside ties of the cylinder: equidistant to the wall and a cap.
        d = min(r, half) / 2
        extra += [[r - d, 0, half - d], [0, 0, half - r]]
    elif name == "box":
        hx, hy, hz = 0.5 * np.asarray(params["size"])
        m = min(hx, hy, hz)
        extra = [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        extra += [[hx, hy, 0], [0, -hy, hz], [hx, 0, 0], [hx + tiny, hy + tiny, 0]]
        extra += [[hx - m / 2, hy - m / 2, hz - m / 2], [2 * hx, 2 * hy, 2 * hz]]
    else:
        extra = [[1, 2, 0], [0, 0, -3]]
    return np.array(common + extra, dtype=float)


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_finite_at_degenerate_points(name: str) -> None:
    rng = np.random.default_rng(5)
    params = random_params(name, rng)
    obstacle = our_obstacle(name, params)
    q = degenerate_local_points(name, params)
    for R, p in [(np.eye(3), np.zeros(3)), (random_rotation(rng), rng.normal(size=3))]:
        p_WQ = q @ R.T + p if p.any() else q
        phi, grad, hess = obstacle.distance(p_WQ, R, p)
        assert np.all(np.isfinite(phi)) and np.all(np.isfinite(grad))
        assert np.all(np.isfinite(hess))
        np.testing.assert_allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-12)
        np.testing.assert_array_equal(hess, np.swapaxes(hess, 1, 2))


def test_documented_degenerate_values() -> None:
    rng = np.random.default_rng(9)
    R, p = random_rotation(rng), rng.normal(size=3)
    x_O = R[:, 0]

    # Sphere centre: grad = +x of O (Drake's choice), hess = 0.
    phi, grad, hess = SphereObstacle(0.5).distance(p, R, p)
    assert phi[0] == -0.5
    np.testing.assert_array_equal(grad[0], x_O)
    assert np.all(hess == 0.0)
    # On the axis in world: rounding in R_WOᵀ(p_WQ − p_WO) leaves p_OQ ~1e-17 off the
    # axis, so grad is that (exact) radial direction, ⟂ to the axis, and hess ~1/ρ is
    # large but finite (the documented unbounded Hessian near the axis).
    for obstacle in [CapsuleObstacle(0.3, 1.0), CylinderObstacle(0.3, 1.0)]:
        phi, grad, hess = obstacle.distance(p[None, :] + 0.05 * R[:, 2], R, p)
        np.testing.assert_allclose(phi, [-0.3], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(grad[0]), 1.0, atol=1e-12)
        assert abs(grad[0] @ R[:, 2]) < 1e-12 and np.all(np.isfinite(hess))
    # Exactly on the axis in O: grad = +x of O, hess = 0.
    for obstacle in [CapsuleObstacle(0.3, 1.0), CylinderObstacle(0.3, 1.0)]:
        phi, grad, hess = obstacle.distance([0.0, 0.0, 0.05], np.eye(3), np.zeros(3))
        np.testing.assert_array_equal(grad[0], [1.0, 0.0, 0.0])
        assert np.all(hess == 0.0)
    # The cylinder's axis outside the caps is in the cap region: grad = ±z, no degeneracy.
    _, grad, hess = CylinderObstacle(0.3, 1.0).distance([0.0, 0.0, -0.7], np.eye(3), np.zeros(3))
    np.testing.assert_array_equal(grad[0], [0.0, 0.0, -1.0])
    assert np.all(hess == 0.0)
    # Box corner: the average of the three face normals.
    _, grad, hess = BoxObstacle((1.0, 2.0, 3.0)).distance([0.5, -1.0, 1.5], np.eye(3), np.zeros(3))
    np.testing.assert_allclose(grad[0], np.array([1.0, -1.0, 1.0]) / np.sqrt(3.0))
    assert np.all(hess == 0.0)


# ---------------------------------------------------------------------------------------
# Shapes of inputs, vectorization, parameters.


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_batch_matches_single_points_and_empty_batch(name: str) -> None:
    rng = np.random.default_rng(11)
    params = random_params(name, rng)
    obstacle = our_obstacle(name, params)
    R, p = random_rotation(rng), rng.normal(size=3)
    p_WQ = random_local_points(name, params, rng, 20) @ R.T + p
    batch = obstacle.distance(p_WQ, R, p)
    assert batch.phi.shape == (20,) and batch.grad.shape == (20, 3)
    assert batch.hess.shape == (20, 3, 3)
    for k in range(20):
        single = obstacle.distance(p_WQ[k], R, p)
        # The same formulas on one point and on 20: numpy's vectorized loops and its
        # one-element path may round differently (seen: 1.3e-15 on a Hessian entry of
        # ~4), so each output agrees to a few ulps of the point's largest entry.
        for a, b in zip(single, batch, strict=True):
            assert_equal_to_rounding(a[0], b[k])
    empty = obstacle.distance(np.zeros((0, 3)), R, p)
    assert empty.phi.shape == (0,) and empty.grad.shape == (0, 3)
    assert empty.hess.shape == (0, 3, 3)


@pytest.mark.parametrize(
    ("factory", "parameter"),
    [
        (lambda: SphereObstacle(0.0), "radius"),
        (lambda: SphereObstacle(-1.0), "radius"),
        (lambda: SphereObstacle(np.nan), "radius"),
        (lambda: SphereObstacle("big"), "radius"),
        (lambda: CapsuleObstacle(0.0, 1.0), "radius"),
        (lambda: CapsuleObstacle(1.0, 0.0), "length"),
        (lambda: CapsuleObstacle(1.0, -2.0), "length"),
        (lambda: CylinderObstacle(-0.1, 1.0), "radius"),
        (lambda: CylinderObstacle(0.1, 0.0), "length"),
        (lambda: CylinderObstacle(0.1, np.inf), "length"),
        (lambda: BoxObstacle((1.0, 0.0, 1.0)), "size"),
        (lambda: BoxObstacle((1.0, -1.0, 1.0)), "size"),
        (lambda: BoxObstacle((1.0, 1.0)), "size"),
        (lambda: BoxObstacle(np.ones((3, 1))), "size"),
        (lambda: BoxObstacle(1.0), "size"),
    ],
)
def test_bad_parameters_raise(factory, parameter: str) -> None:
    with pytest.raises(ValueError, match=parameter):
        factory()


@pytest.mark.parametrize(
    ("args", "parameter"),
    [
        ((np.zeros((4, 2)), np.eye(3), np.zeros(3)), "p_WQ"),
        ((np.zeros((2, 3, 1)), np.eye(3), np.zeros(3)), "p_WQ"),
        ((np.array([[np.nan, 0, 0]]), np.eye(3), np.zeros(3)), "p_WQ"),
        ((np.zeros((4, 3)), np.eye(2), np.zeros(3)), "R_WO"),
        ((np.zeros((4, 3)), 2 * np.eye(3), np.zeros(3)), "R_WO"),
        ((np.zeros((4, 3)), -np.eye(3), np.zeros(3)), "R_WO"),
        ((np.zeros((4, 3)), np.eye(3), np.zeros(2)), "p_WO"),
        ((np.zeros((4, 3)), np.eye(3), np.array([0, np.inf, 0])), "p_WO"),
    ],
)
def test_bad_distance_arguments_raise(args, parameter: str) -> None:
    for obstacle in [SphereObstacle(1.0), BoxObstacle((1, 1, 1)), HalfSpaceObstacle()]:
        with pytest.raises(ValueError, match=parameter):
            obstacle.distance(*args)


def test_from_drake_shape_maps_parameters_and_rejects_others() -> None:
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Sphere

    assert from_drake_shape(Sphere(0.25)) == SphereObstacle(0.25)
    assert from_drake_shape(Capsule(0.1, 0.7)) == CapsuleObstacle(0.1, 0.7)
    assert from_drake_shape(Cylinder(0.2, 0.9)) == CylinderObstacle(0.2, 0.9)
    assert from_drake_shape(Box(0.1, 0.2, 0.3)) == BoxObstacle((0.1, 0.2, 0.3))
    assert from_drake_shape(HalfSpace()) == HalfSpaceObstacle()
    for unsupported, type_name in [(Ellipsoid(1, 2, 3), "Ellipsoid"), ("sphere", "str")]:
        with pytest.raises(ValueError, match=type_name) as info:
            from_drake_shape(unsupported)
        for supported in ["Box", "Capsule", "Cylinder", "HalfSpace", "Sphere"]:
            assert supported in str(info.value)
    with pytest.raises(ValueError, match="radius"):
        from_drake_shape(Sphere(0.0))  # Drake allows radius 0; an obstacle does not


def test_module_does_not_import_pydrake() -> None:
    """Imports the module in a fresh interpreter: it (and its packages) stay free of pydrake."""
    code = (
        "import sys\n"
        "from rmp_drake.geometry.shapes import SphereObstacle\n"
        "SphereObstacle(1.0).distance([[0, 0, 2]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0])\n"
        "assert not any(m.split('.')[0] == 'pydrake' for m in sys.modules), 'pydrake imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
