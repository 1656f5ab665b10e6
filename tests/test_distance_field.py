"""Distances to a perceived world: the soft-minimum point-set distance, the grid distance
transform and the perceived distance task map (rmp_drake.geometry.point_set_distance)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding, rounding_atol

from rmp_drake.geometry.point_set_distance import (
    GridDistance,
    PointSetDistance,
    perceived_distance_space,
)
from rmp_drake.geometry.voxel_map import VoxelMap

CENTRE = np.array([0.5, 0.0, 0.2])
RADIUS = 0.05


def _sphere_points(n: int = 4000, seed: int = 0) -> np.ndarray:
    """Points spread evenly on a sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    theta = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    return CENTRE + RADIUS * np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=1)


def _queries(n: int, seed: int, lo=0.01, hi=0.08) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return CENTRE + (RADIUS + rng.uniform(lo, hi, (n, 1))) * u


def test_point_set_derivatives_match_finite_differences():
    field = PointSetDistance(_sphere_points(), softmin=0.002)
    p = _queries(20, seed=1)
    phi, grad, hess = field.distance(p)
    h = 1e-6
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        phi_p, grad_p, _ = field.distance(p + e)
        phi_m, grad_m, _ = field.distance(p - e)
        # Central differences of a smooth function: O(h²) ≈ 1e-12 plus rounding/h ≈ 1e-10.
        np.testing.assert_allclose((phi_p - phi_m) / (2 * h), grad[:, a], atol=1e-8)
        # The Hessian entries are ~1/τ = 500: rounding/h gives ~1e-7 relative.
        np.testing.assert_allclose((grad_p - grad_m) / (2 * h), hess[:, a, :], atol=1e-5)
    # Symmetric to rounding of its entries (~500), and the gradient of the curvature
    # path is the distance path's, to rounding.
    assert_equal_to_rounding(hess, np.swapaxes(hess, 1, 2))
    v = np.random.default_rng(2).normal(size=p.shape)
    _, grad2, curvature = field.distance_and_curvature(p, v)
    assert_equal_to_rounding(grad2, grad)
    np.testing.assert_allclose(curvature, np.einsum("ka,kab,kb->k", v, hess, v), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    softmin=st.floats(1e-4, 1e-2),
    neighbours=st.integers(1, 32),
)
def test_soft_minimum_lies_between_min_minus_tau_log_k_and_min(seed, softmin, neighbours):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.1, 0.1, (200, 3))
    field = PointSetDistance(points, query_radius=1.0, neighbours=neighbours, softmin=softmin)
    p = rng.uniform(-0.2, 0.2, (30, 3))
    nearest = np.min(np.linalg.norm(p[:, None] - points[None], axis=2), axis=1)
    phi, grad, _ = field.distance(p)
    # 1e-12: rounding of the log-sum-exp.
    assert np.all(phi <= nearest + 1e-12)
    assert np.all(phi >= nearest - softmin * np.log(neighbours) - 1e-12)
    # ∇φ is a convex combination of unit vectors.
    assert np.all(np.linalg.norm(grad, axis=1) <= 1 + 1e-12)


def test_nothing_within_the_query_radius_reads_as_the_radius_with_zero_derivatives():
    field = PointSetDistance(_sphere_points(), query_radius=0.1)
    far = CENTRE + np.array([[0.2, 0.0, 0.0], [0.0, 0.0, -0.3]])
    phi, grad, hess = field.distance(far)
    np.testing.assert_array_equal(phi, 0.1)
    assert not grad.any() and not hess.any()
    empty = PointSetDistance(np.zeros((0, 3)), query_radius=0.1)
    phi, grad, curvature = empty.distance_and_curvature(far, np.ones_like(far))
    np.testing.assert_array_equal(phi, 0.1)
    assert not grad.any() and not curvature.any()
    assert len(empty) == 0


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="finite"):
        PointSetDistance(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="softmin"):
        PointSetDistance(_sphere_points(), softmin=0.0)
    with pytest.raises(ValueError, match="query_radius"):
        PointSetDistance(_sphere_points(), query_radius=-1.0)
    with pytest.raises(ValueError, match=r"shape \(K, 3\)"):
        PointSetDistance(_sphere_points()).distance(np.zeros((4, 2)))


def test_point_set_distance_to_a_sampled_sphere_is_close_to_the_true_distance():
    field = PointSetDistance(_sphere_points(), softmin=0.001)
    p = _queries(500, seed=3)
    true = np.linalg.norm(p - CENTRE, axis=1) - RADIUS
    phi, grad, _ = field.distance(p)
    # 4000 points on a 5 cm sphere: spacing ≈ 2.8 mm; the soft minimum under-estimates by
    # at most τ log k = 2.8 mm and the nearest sample over-estimates by < 1 mm.
    assert np.all(phi - true < 1e-3)
    assert np.all(true - phi < 1e-3 * np.log(16) + 1e-4)
    n = (p - CENTRE) / np.linalg.norm(p - CENTRE, axis=1, keepdims=True)
    norm = np.linalg.norm(grad, axis=1)
    # The gradient points away from the surface (within 3°); it is a weighted mean of the
    # neighbours' directions, so a little shorter than 1 when they are spread.
    assert np.all(np.einsum("kc,kc->k", grad, n) / norm > np.cos(np.radians(3)))
    assert np.all((norm > 0.9) & (norm <= 1 + 1e-12))


def _plane_map(voxel: float, z: float) -> VoxelMap:
    """A map whose occupied voxels are the layer containing the plane at height ``z``."""
    empty = VoxelMap([-0.3, -0.3, -0.3], [0.3, 0.3, 0.3], voxel)
    x = np.arange(-0.3, 0.3, voxel / 2) + 1e-9
    X, Y = np.meshgrid(x, x)
    points = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    keys = np.unique(empty.voxel_index(points))
    plane = VoxelMap(empty.lower, empty.upper, empty.voxel_size)
    plane.keys, plane.points = keys, empty.centers(keys)
    return plane


@pytest.mark.parametrize("offset", [0.0, 0.5, 1.0 - 1e-9])
def test_grid_distance_of_a_plane_is_the_distance_to_its_voxels_top_face(offset):
    voxel = 0.01
    z = offset * voxel  # the plane's height within the layer [0, voxel)
    grid = GridDistance(_plane_map(voxel, z), query_radius=0.1)
    rng = np.random.default_rng(4)
    p = np.column_stack([rng.uniform(-0.1, 0.1, (300, 2)), rng.uniform(0.02, 0.08, 300)])
    phi, grad, hess = grid.distance(p)
    # The layer's centres are at z = voxel/2 and the field is their distance minus
    # voxel/2, i.e. the distance to the layer's top face: it under-estimates the distance
    # to the plane by (1 − offset)·voxel, at most one voxel. Trilinear interpolation is
    # exact for this linear field.
    np.testing.assert_allclose(phi, p[:, 2] - voxel, atol=1e-9)
    assert np.all(phi <= p[:, 2] - z + 1e-9) and np.all(phi >= p[:, 2] - z - voxel - 1e-9)
    np.testing.assert_allclose(grad, np.tile([0.0, 0.0, 1.0], (300, 1)), atol=1e-9)
    np.testing.assert_allclose(hess, 0.0, atol=1e-7)
    outside = grid.distance(np.array([[0.0, 0.0, 0.29], [5.0, 0.0, 0.0]]))[0]
    assert outside[1] == 0.1


def test_perceived_distance_space_second_derivative_is_J_a_plus_bias():
    field = PointSetDistance(_sphere_points(), softmin=0.002)
    p0 = CENTRE + np.array([[0.09, 0.01, -0.02]])
    v = np.array([[-0.3, 0.2, 0.1]])
    a = np.array([[0.5, -1.0, 0.2]])
    radii = np.array([0.02])

    def s_of(t):
        p = p0 + v * t + 0.5 * a * t * t
        return field.distance(p)[0][0] - radii[0]

    # The task map of a point whose root coordinates are its position: J = I, J̇v = 0.
    y, yd, J, bias = perceived_distance_space(
        p0, v, np.eye(3)[None], np.zeros((1, 3)), radii, field
    )
    assert y[0, 0] == pytest.approx(s_of(0.0), abs=rounding_atol())  # rounding of O(1) m
    h = 1e-4
    assert yd[0, 0] == pytest.approx((s_of(h) - s_of(-h)) / (2 * h), abs=1e-7)
    s_dd = (s_of(h) - 2 * s_of(0.0) + s_of(-h)) / h**2
    # s̈ = J p̈ + J̇v: second differences at h = 1e-4 are accurate to ~1e-6 here.
    assert (J[0] @ a[0])[0] + bias[0, 0] == pytest.approx(s_dd, abs=1e-4)


def test_grid_hessian_is_the_symmetrized_derivative_of_the_interpolated_gradient():
    rng = np.random.default_rng(5)
    empty = VoxelMap([0.2, -0.3, -0.1], [0.8, 0.3, 0.5], 0.01)
    keys = np.unique(empty.voxel_index(_sphere_points(3000)))
    sphere = VoxelMap(empty.lower, empty.upper, empty.voxel_size)
    sphere.keys, sphere.points = keys, empty.centers(keys)
    grid = GridDistance(sphere)
    p = _queries(40, seed=6, lo=0.02, hi=0.06)
    p += 1e-4 * rng.normal(size=p.shape)  # (off the cell faces, where ∇ is not smooth)
    _, grad, hess = grid.distance(p)
    h = 1e-7
    fd = np.stack(
        [(grid.distance(p + h * e)[1] - grid.distance(p - h * e)[1]) / (2 * h) for e in np.eye(3)],
        axis=1,
    )  # fd[k, a, b] = ∂g_b/∂x_a, exact for a trilinear field up to rounding/h
    np.testing.assert_allclose(hess, 0.5 * (fd + np.swapaxes(fd, 1, 2)), atol=1e-6)
    # φ and ∇φ are continuous across cell faces (trilinear in both).
    x = np.array([[0.575, 0.003, 0.2]])  # x = 0.575: a face of the interpolation cells
    below, above = grid.distance(x - [1e-9, 0, 0]), grid.distance(x + [1e-9, 0, 0])
    np.testing.assert_allclose(below[0], above[0], atol=1e-8)
    np.testing.assert_allclose(below[1], above[1], atol=1e-6)
