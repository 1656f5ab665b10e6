"""A voxel map of the ambient world, fused from depth images (docs/perception.md).

Pure numpy (scipy for one image filter): the Drake system that renders the cameras and
keeps the map in its state is :class:`~rmp_drake.perception.voxel_mapper.VoxelMapper`.

A :class:`PinholeCamera` turns a depth image into world points (and projects world
points back into it). A :class:`VoxelMap` holds the occupied voxels of a fixed grid over
a workspace box, each with a *representative point*: the mean of the points that fell in
it at its last hit (a point on the seen surface, not the voxel centre, so that distances
to the map are not off by half a voxel). :meth:`VoxelMap.integrate` fuses one update
(one or more cameras' images taken at the same time) into a new map:

1. **Hits.** Every valid obstacle pixel (finite depth inside the camera's range, a label
   that is not the robot's, outside the known geometry) gives a point; points outside the
   workspace are dropped. A voxel with points is occupied now: its representative point
   is their mean, its miss count 0, its last hit time ``t``.
2. **Free-space evidence (ageing).** Every other occupied voxel is projected into every
   camera of the update. If the camera sees *through* it — the nearest depth within
   :data:`SEE_THROUGH_WINDOW` pixels of its projection (a minimum filter, so a voxel at a
   silhouette is not seen through a neighbouring background pixel) is farther than the
   voxel by more than the margin, or no surface at all is there within range — the
   voxel gets a miss. A voxel that no camera sees (outside every view, or hidden behind
   something nearer, e.g. the robot's own arm) keeps its count: occlusion is no evidence.
3. A voxel is removed after ``clear_after`` misses since its last hit, or, with
   ``max_age > 0``, when it was last hit more than ``max_age`` seconds ago.

So an obstacle that appears is in the map from the first frame that sees it; one that
moves leaves its old voxels to be cleared as soon as the cameras see through them
(``clear_after`` frames later), and one that vanishes likewise. Maps are immutable: an
update returns a new map (cheap to share between Drake contexts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter

#: Side (pixels) of the minimum filter of the see-through test.
SEE_THROUGH_WINDOW = 5


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A fixed pinhole depth camera: intrinsics, pose and valid depth range.

    The camera frame ``C`` has ``+z`` along the optical axis, ``+x`` right and ``+y``
    down in the image (Drake's ``RgbdSensor`` convention); pixel ``(u, v)`` (column, row)
    sees the ray ``((u + ½ − c_x)/f_x, (v + ½ − c_y)/f_y, 1)`` in ``C``: its centre is at
    ``(u + ½, v + ½)`` in the coordinates of ``CameraInfo``'s principal point (measured on
    Drake's VTK renderer: points of a rendered plane lie on it to 1e-6 m with the ½, and
    up to 4.5 mm off at 1.7 m without). A depth is the ``z`` of the surface point in ``C``.

    Attributes:
        width, height: Image size (pixels).
        fx, fy, cx, cy: Focal lengths and principal point (pixels).
        R_WC: Camera orientation in world ``(3, 3)``.
        p_WC: Camera position in world ``(3,)`` (m).
        depth_min, depth_max: Valid depth range (m); Drake reports depths below it as 0
            and beyond it (or no surface) as ``+inf``.
        rays_W: (computed) The pixels' unit-depth rays in world, ``(H·W, 3)`` row-major:
            pixel ``(u, v)`` at depth ``d`` is the point ``p_WC + d · rays_W[v·W + u]``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    R_WC: np.ndarray
    p_WC: np.ndarray
    depth_min: float
    depth_max: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f"PinholeCamera: image size must be > 0, got {self.width}x{self.height}"
            )
        if not (0.0 <= self.depth_min < self.depth_max < np.inf):
            raise ValueError(
                f"PinholeCamera: need 0 <= depth_min < depth_max < inf, got "
                f"[{self.depth_min}, {self.depth_max}]"
            )
        R = np.asarray(self.R_WC, dtype=float).reshape(3, 3)
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise ValueError("PinholeCamera: R_WC must be a rotation matrix")
        object.__setattr__(self, "R_WC", R)
        object.__setattr__(self, "p_WC", np.asarray(self.p_WC, dtype=float).reshape(3))
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        rays_C = np.stack(
            [(u + 0.5 - self.cx) / self.fx, (v + 0.5 - self.cy) / self.fy, np.ones(u.shape)],
            axis=-1,
        )
        object.__setattr__(self, "rays_W", rays_C.reshape(-1, 3) @ R.T)

    def valid(self, depth: np.ndarray) -> np.ndarray:
        """Pixels with a surface inside the depth range, ``(H, W)`` bool."""
        return (depth >= self.depth_min) & (depth <= self.depth_max)

    def points(self, depth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """World points of the valid pixels (and of ``mask``), ``(N, 3)``.

        Args:
            depth: Depth image ``(H, W)`` (m).
            mask: Pixels to use ``(H, W)`` bool (default: every valid one).
        """
        depth = self._image(depth)
        keep = self.valid(depth)
        if mask is not None:
            keep &= mask
        index = np.flatnonzero(keep)
        points = self.rays_W.take(index, axis=0)
        points *= depth.ravel().take(index)[:, None]
        points += self.p_WC
        return points

    def project(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels of world points: ``(row, column, z)``; row/column are ``−1`` outside the
        image or behind the camera."""
        p_C = (np.asarray(p_W, dtype=float) - self.p_WC) @ self.R_WC
        z = p_C[:, 2]
        ahead = z > 1e-9
        safe = np.where(ahead, z, 1.0)
        u = np.floor(self.fx * p_C[:, 0] / safe + self.cx).astype(np.int64)
        v = np.floor(self.fy * p_C[:, 1] / safe + self.cy).astype(np.int64)
        inside = ahead & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return np.where(inside, v, -1), np.where(inside, u, -1), z

    def sees_through(self, p_W: np.ndarray, depth: np.ndarray, margin: float) -> np.ndarray:
        """Whether this image shows free space at and beyond the points (module doc, step 2).

        Args:
            p_W: World points ``(N, 3)``.
            depth: The image ``(H, W)``.
            margin: How far behind a point the nearest surface must be (m).

        Returns:
            ``(N,)`` bool: inside the image and the depth range, and the nearest depth
            around its pixel (no surface counts as ``depth_max``) more than ``margin``
            beyond it. Pixels too close to measure (depth 0) count as occluding.
        """
        depth = self._image(depth)
        row, col, z = self.project(p_W)
        inside = (row >= 0) & (z >= self.depth_min) & (z + margin < self.depth_max)
        if not np.any(inside):
            return inside
        seen = np.where(depth > self.depth_max, self.depth_max, depth)
        nearest = minimum_filter(seen, size=SEE_THROUGH_WINDOW, mode="nearest")
        out = np.zeros(z.shape, dtype=bool)
        out[inside] = nearest[row[inside], col[inside]] > z[inside] + margin
        return out

    def _image(self, depth: np.ndarray) -> np.ndarray:
        depth = np.asarray(depth, dtype=float)
        if depth.ndim == 3 and depth.shape[2] == 1:
            depth = depth[:, :, 0]
        if depth.shape != (self.height, self.width):
            raise ValueError(
                f"PinholeCamera: depth image must be {self.height}x{self.width}, "
                f"got shape {depth.shape}"
            )
        return depth


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One camera's depth image and which of its pixels show obstacles.

    Attributes:
        camera: The camera.
        depth: Depth image ``(H, W)`` (m).
        obstacle: Pixels whose points are obstacles ``(H, W)`` bool (e.g. a label that is
            not the robot's); the other pixels still occlude (step 2 of the module doc).
    """

    camera: PinholeCamera
    depth: np.ndarray
    obstacle: np.ndarray


class VoxelMap:
    """Occupied voxels of a grid over a workspace box, with ageing (module docstring).

    Build an empty map with the constructor, then :meth:`integrate` updates; each returns
    a new map (the arrays of a map are never changed).

    Args:
        lower, upper: Workspace box corners in world (m); points outside are ignored.
        voxel_size: Edge of a voxel (m), > 0.
        clear_after: Misses (see-through observations) after which a voxel not hit again
            is removed, ≥ 1.
        max_age: Remove voxels last hit more than this long ago (s); 0: never by age.
        margin: See-through margin (m), default ``2 · voxel_size``.

    Raises:
        ValueError: for an empty box, a non-positive voxel size, a grid of more than
            2⁶² voxels, ``clear_after < 1`` or a negative ``max_age``.
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        voxel_size: float,
        clear_after: int = 2,
        max_age: float = 0.0,
        margin: float | None = None,
    ) -> None:
        lower = np.asarray(lower, dtype=float).reshape(3)
        upper = np.asarray(upper, dtype=float).reshape(3)
        if not (
            np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(upper > lower)
        ):
            raise ValueError(f"VoxelMap: need lower < upper, got {lower} and {upper}")
        if not (np.isfinite(voxel_size) and voxel_size > 0):
            raise ValueError(f"VoxelMap: voxel_size must be > 0, got {voxel_size}")
        if int(clear_after) < 1:
            raise ValueError(f"VoxelMap: clear_after must be >= 1, got {clear_after}")
        if not (max_age >= 0):
            raise ValueError(f"VoxelMap: max_age must be >= 0, got {max_age}")
        shape = np.ceil((upper - lower) / voxel_size).astype(np.int64)
        if float(np.prod(shape.astype(float))) > 2.0**62:
            raise ValueError(f"VoxelMap: grid {shape} is too large")
        self.lower, self.voxel_size = lower, float(voxel_size)
        self.shape = tuple(int(n) for n in shape)
        self.upper = lower + shape * self.voxel_size
        self.clear_after, self.max_age = int(clear_after), float(max_age)
        self.margin = 2.0 * self.voxel_size if margin is None else float(margin)
        self._strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        #: Occupied voxels' linear indices, increasing ``(M,)``.
        self.keys = np.zeros(0, dtype=np.int64)
        #: Their representative points ``(M, 3)`` (m).
        self.points = np.zeros((0, 3))
        #: Time of their last hit ``(M,)`` (s).
        self.last_hit = np.zeros(0)
        #: See-through observations since their last hit ``(M,)``.
        self.misses = np.zeros(0, dtype=np.int64)
        #: Time of the last update (s), ``-inf`` before the first.
        self.time = -np.inf
        for array in (self.keys, self.points, self.last_hit, self.misses):
            array.flags.writeable = False

    def __len__(self) -> int:
        return int(self.keys.size)

    def __deepcopy__(self, memo) -> VoxelMap:
        return self  # immutable

    def voxel_index(self, points: np.ndarray) -> np.ndarray:
        """Linear voxel index of world points ``(N,)`` (``−1`` outside the workspace)."""
        scaled = (np.asarray(points, dtype=float) - self.lower) * (1.0 / self.voxel_size)
        i, j, k = np.floor(scaled, out=scaled).astype(np.int64).T
        nx, ny, nz = self.shape
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (k >= 0) & (k < nz)
        return np.where(inside, i * self._strides[0] + j * self._strides[1] + k, -1)

    def centers(self, keys: np.ndarray | None = None) -> np.ndarray:
        """Centres of voxels ``(N, 3)`` (default: the occupied ones)."""
        keys = self.keys if keys is None else np.asarray(keys, dtype=np.int64)
        i = keys // self._strides[0]
        j = (keys // self._strides[1]) % self.shape[1]
        k = keys % self.shape[2]
        return self.lower + (np.stack([i, j, k], axis=1) + 0.5) * self.voxel_size

    def integrate(self, frames: list[DepthFrame], t: float, drop=None) -> VoxelMap:
        """Fuses one update of images taken at time ``t`` (module docstring).

        Args:
            frames: The images of the update.
            t: Their time (s).
            drop: Optional ``points (N, 3) -> (N,) bool``: points to ignore (e.g. on
                geometry the controller knows).

        Returns:
            The new map.
        """
        clouds = [f.camera.points(f.depth, f.obstacle) for f in frames]
        points = np.concatenate(clouds) if clouds else np.zeros((0, 3))
        keys = self.voxel_index(points)
        keep = keys >= 0
        if drop is not None and points.shape[0]:
            keep &= ~np.asarray(drop(points), dtype=bool)
        points, keys = points[keep], keys[keep]
        hit_keys, inverse = np.unique(keys, return_inverse=True)
        counts = np.bincount(inverse, minlength=hit_keys.size).astype(float)
        hit_points = (
            np.stack([np.bincount(inverse, points[:, c], hit_keys.size) for c in range(3)], axis=1)
            / np.maximum(counts, 1.0)[:, None]
        )

        # Old voxels not hit now: free-space evidence from every camera of the update.
        old_hit = np.isin(self.keys, hit_keys, assume_unique=True)
        rest = np.flatnonzero(~old_hit)
        misses = self.misses[rest].copy()
        if rest.size and frames:
            seen_through = np.zeros(rest.size, dtype=bool)
            for frame in frames:
                seen_through |= frame.camera.sees_through(
                    self.points[rest], frame.depth, self.margin
                )
            misses += seen_through
        alive = misses < self.clear_after
        if self.max_age > 0:
            alive &= t - self.last_hit[rest] <= self.max_age
        rest, misses = rest[alive], misses[alive]

        keys = np.concatenate([hit_keys, self.keys[rest]])
        order = np.argsort(keys, kind="stable")
        out = self._like()
        out.keys = keys[order]
        out.points = np.concatenate([hit_points, self.points[rest]])[order]
        out.last_hit = np.concatenate([np.full(hit_keys.size, float(t)), self.last_hit[rest]])[
            order
        ]
        out.misses = np.concatenate([np.zeros(hit_keys.size, dtype=np.int64), misses])[order]
        out.time = float(t)
        for array in (out.keys, out.points, out.last_hit, out.misses):
            array.flags.writeable = False
        return out

    def _like(self) -> VoxelMap:
        """An empty map with the same grid and parameters."""
        return VoxelMap(
            self.lower,
            self.upper,
            self.voxel_size,
            self.clear_after,
            self.max_age,
            self.margin,
        )
