"""The voxel map (rmp_drake.geometry.voxel_map) on depth images ray-cast in numpy: points
from pixels, hits, free-space evidence, occlusion and ageing."""

from __future__ import annotations

import numpy as np
import pytest

from rmp_drake.geometry.voxel_map import (
    DepthFrame,
    PinholeCamera,
    VoxelMap,
)

VOXEL = 0.01


def _camera(p_WC, target, width=120, height=90, f=100.0) -> PinholeCamera:
    """A camera at ``p_WC`` looking at ``target``, image x horizontal."""
    z = np.subtract(target, p_WC) / np.linalg.norm(np.subtract(target, p_WC))
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R_WC = np.column_stack([x, np.cross(z, x), z])
    return PinholeCamera(
        width, height, f, f, width / 2 - 0.5, height / 2 - 0.5, R_WC, p_WC, 0.1, 3.0
    )


def _render(camera: PinholeCamera, spheres, floor: bool = True) -> np.ndarray:
    """Depth image of the floor z = 0 and spheres ``(centre, radius)``: +inf for no hit."""
    d = camera.rays_W  # p = p_WC + t d, t the depth
    o = camera.p_WC
    t = np.full(d.shape[0], np.inf)
    if floor:
        with np.errstate(divide="ignore"):
            t_floor = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
        t = np.minimum(t, t_floor)
    for c, r in spheres:
        oc = o - np.asarray(c)
        a = np.einsum("kc,kc->k", d, d)
        b = 2 * d @ oc
        disc = b * b - 4 * a * (oc @ oc - r * r)
        hit = disc >= 0
        t_hit = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a), np.inf)
        t = np.minimum(t, np.where(t_hit > 0, t_hit, np.inf))
    t = np.where(t > camera.depth_max, np.inf, t)
    return t.reshape(camera.height, camera.width)


def _frame(camera, spheres, floor=True) -> DepthFrame:
    depth = _render(camera, spheres, floor)
    return DepthFrame(camera, depth, np.ones(depth.shape, dtype=bool))


def _near(voxel_map: VoxelMap, centre, radius, tol=2 * VOXEL) -> int:
    """How many map points lie within ``tol`` of the sphere's surface."""
    r = np.linalg.norm(voxel_map.points - np.asarray(centre), axis=1)
    return int(np.sum(np.abs(r - radius) < tol))


CAMERA = _camera([1.2, 0.0, 0.8], [0.4, 0.0, 0.0])
EMPTY = VoxelMap([-0.2, -0.6, -0.05], [1.0, 0.6, 0.6], VOXEL, clear_after=2)
A = ([0.4, 0.15, 0.1], 0.06)
B = ([0.4, -0.15, 0.1], 0.06)


def test_points_lie_on_the_surfaces_they_come_from():
    frame = _frame(CAMERA, [A])
    points = CAMERA.points(frame.depth)
    r = np.linalg.norm(points - A[0], axis=1)
    on_floor = np.abs(points[:, 2]) < 1e-9
    assert np.all(on_floor | (np.abs(r - A[1]) < 1e-9))
    assert np.sum(~on_floor) > 100
    # Projection is the inverse of points(): every point falls in its own pixel.
    row, col, z = CAMERA.project(points)
    valid = np.flatnonzero(CAMERA.valid(frame.depth).ravel())
    np.testing.assert_array_equal(row * CAMERA.width + col, valid)
    np.testing.assert_allclose(z, frame.depth.ravel()[valid], rtol=1e-12)


def test_representative_points_are_on_the_surface_and_one_per_voxel():
    m = EMPTY.integrate([_frame(CAMERA, [A])], 0.0)
    assert len(m) == np.unique(m.keys).size == m.points.shape[0]
    assert np.all(np.diff(m.keys) > 0)
    # Each point is the mean of its voxel's points, so it lies in its voxel ...
    np.testing.assert_array_equal(m.voxel_index(m.points), m.keys)
    # ... and within the surface's sagitta over a voxel of it (here < 1 mm).
    r = np.linalg.norm(m.points - A[0], axis=1)
    assert np.all((np.abs(m.points[:, 2]) < 1e-9) | (np.abs(r - A[1]) < 1e-3))


def test_a_moved_obstacle_leaves_after_clear_after_frames_and_appears_at_once():
    m0 = EMPTY.integrate([_frame(CAMERA, [A])], 0.0)
    assert _near(m0, *A) > 50 and _near(m0, *B) == 0
    m1 = m0.integrate([_frame(CAMERA, [B])], 0.1)  # moved to B: seen through once
    assert _near(m1, *B) > 50
    assert _near(m1, *A) == _near(m0, *A)
    m2 = m1.integrate([_frame(CAMERA, [B])], 0.2)  # seen through twice: gone
    assert _near(m2, *A) == 0 and _near(m2, *B) > 50
    vanished = m2.integrate([_frame(CAMERA, [])], 0.3).integrate([_frame(CAMERA, [])], 0.4)
    assert _near(vanished, *B) == 0
    # The floor stays (hit every frame), and the floor the spheres hid appears.
    floor0 = m0.keys[np.abs(m0.points[:, 2]) < 1e-9]
    floor = vanished.keys[np.abs(vanished.points[:, 2]) < 1e-9]
    assert np.all(np.isin(floor0, floor)) and floor.size > floor0.size


def test_occluded_voxels_are_kept_and_max_age_removes_them():
    m0 = EMPTY.integrate([_frame(CAMERA, [A])], 0.0)
    # A wall between the camera and A: A is hidden, not seen through.
    wall = ([0.8, 0.1, 0.3], 0.25)
    m = m0
    for k in range(1, 6):
        m = m.integrate([_frame(CAMERA, [A, wall])], 0.1 * k)
    behind = m.points[np.linalg.norm(m.points - wall[0], axis=1) > wall[1] + 2 * VOXEL]
    r = np.linalg.norm(behind - A[0], axis=1)
    assert np.sum(np.abs(r - A[1]) < 2 * VOXEL) == _near(m0, *A)  # every A voxel kept
    aged = VoxelMap(EMPTY.lower, EMPTY.upper, VOXEL, max_age=0.25).integrate(
        [_frame(CAMERA, [A])], 0.0
    )
    for k in range(1, 4):
        aged = aged.integrate([_frame(CAMERA, [A, wall])], 0.1 * k)
    assert _near(aged, *A, tol=VOXEL / 2) == 0  # unseen for 0.3 s > 0.25 s


def test_points_outside_the_workspace_or_dropped_are_ignored():
    small = VoxelMap([0.2, -0.3, 0.02], [0.6, 0.3, 0.3], VOXEL)
    m = small.integrate([_frame(CAMERA, [A])], 0.0)
    assert len(m) and np.all((m.points >= small.lower) & (m.points <= small.upper))
    m = EMPTY.integrate([_frame(CAMERA, [A])], 0.0, drop=lambda p: p[:, 2] < 0.005)
    assert np.all(m.points[:, 2] >= 0.005) and _near(m, *A) > 50


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="lower < upper"):
        VoxelMap([0, 0, 0], [1, -1, 1], VOXEL)
    with pytest.raises(ValueError, match="voxel_size"):
        VoxelMap([0, 0, 0], [1, 1, 1], 0.0)
    with pytest.raises(ValueError, match="clear_after"):
        VoxelMap([0, 0, 0], [1, 1, 1], VOXEL, clear_after=0)
    with pytest.raises(ValueError, match="depth image must be 90x120"):
        CAMERA.points(np.zeros((10, 10)))
    with pytest.raises(ValueError, match="depth_min"):
        PinholeCamera(4, 3, 1.0, 1.0, 1.5, 1.0, np.eye(3), np.zeros(3), 0.5, 0.2)
