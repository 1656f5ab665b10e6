"""Distances to a perceived world, queried at the control rate (docs/perception.md).

Two representations of a :class:`~rmp_drake.geometry.voxel_map.VoxelMap`, built once per
camera update and then read-only, with the interface of the analytic obstacles
(:class:`~rmp_drake.geometry.obstacle_set.ObstacleSet`): for query points ``p`` (the
control points' centres) ``φ``, ``∇φ`` and ``∇²φ`` (:meth:`distance`), or ``φ``, ``∇φ`` and
``ṗᵀ∇²φṗ`` (:meth:`distance_and_curvature`, what a distance task map needs).

- :class:`PointSetDistance` (the default): a k-d tree (``scipy.spatial.cKDTree``) of
  the voxels' representative points; per query the ``k`` nearest within
  ``query_radius``, combined by a soft minimum (Appendix F's "closest points to a
  volume around each control point", which smooths the kinks of the nearest-point
  distance in concave regions):

      φ = −τ log Σᵢ exp(−dᵢ/τ),   dᵢ = ‖p − xᵢ‖,   ∇φ = Σᵢ wᵢ nᵢ,
      ∇²φ = Σᵢ wᵢ (I − nᵢnᵢᵀ)/dᵢ − (Σᵢ wᵢ nᵢnᵢᵀ − ∇φ∇φᵀ)/τ,

  with ``nᵢ = (p − xᵢ)/dᵢ`` and the softmax weights ``wᵢ = exp(−dᵢ/τ)/Σⱼ exp(−dⱼ/τ)``.
  ``φ`` is smooth and lies between ``min dᵢ − τ log k`` and ``min dᵢ`` (an under-estimate:
  the safe side). Only the ``k`` nearest within the radius enter: when one more point
  would, ``φ`` changes by less than ``τ exp(−(d₍ₖ₊₁₎ − d₍₁₎)/τ)`` (measured in the note).
- :class:`GridDistance`: a Euclidean distance transform
  (``scipy.ndimage.distance_transform_edt``) of the occupancy grid, minus half a voxel
  (about the distance to the nearest occupied voxel's boundary: it under-estimates the
  distance to a surface inside that voxel by up to one voxel), with its central-difference
  gradient; both interpolated trilinearly (continuous ``φ`` and ``∇φ``), ``∇²φ`` the
  derivative of the interpolated gradient (symmetrized).

Queries with nothing within ``query_radius`` get ``φ = query_radius``, ``∇φ = 0``, ``∇²φ = 0``:
no obstacle is seen there. The radius must exceed every control point's radius plus the
collision RMP's radius of influence, so that the leaves see every distance they act on.
Distances are unsigned (a point cloud has no inside): a control-point centre is far
inside its link, and the sphere's clearance ``φ − r`` is what the leaves keep positive.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from rmp_drake.geometry.voxel_map import VoxelMap

#: Default query radius (m): the YuMi's largest control point (6.3 cm) plus its largest
#: radius of influence (6.3 cm with the builder defaults, 5 cm with the YuMi's), plus 2 cm.
DEFAULT_QUERY_RADIUS = 0.15
#: Default number of nearest points combined by :class:`PointSetDistance`.
DEFAULT_NEIGHBOURS = 16
#: Default soft-minimum length τ (m) of :class:`PointSetDistance`.
DEFAULT_SOFTMIN = 0.002
#: The 8 corners of a grid cell, ``(8, 3)`` offsets in {0, 1}.
_CORNERS = np.array([[(c >> 2) & 1, (c >> 1) & 1, c & 1] for c in range(8)])
#: Distances below this (m) count as this: a map point at a query contributes no direction.
_TINY = 1e-12


def _query_points(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    p = p[None] if p.shape == (3,) else p
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"query points must have shape (K, 3); got {np.shape(p)}")
    if not np.all(np.isfinite(p)):
        raise ValueError("query points must be finite")
    return p


def _radius(query_radius: float) -> float:
    if not (np.isfinite(query_radius) and query_radius > 0):
        raise ValueError(f"query_radius must be finite and > 0, got {query_radius}")
    return float(query_radius)


class PointSetDistance:
    """Soft-minimum distance to a point set within a query radius (module docstring).

    Args:
        points: The obstacle points ``(N, 3)`` (m), e.g. a voxel map's representative points.
        query_radius: Points farther than this from a query are ignored (m).
        neighbours: ``k``, the nearest points combined, ≥ 1.
        softmin: ``τ`` (m), > 0.

    Raises:
        ValueError: for non-finite points or a bad parameter.
    """

    def __init__(
        self,
        points: np.ndarray,
        query_radius: float = DEFAULT_QUERY_RADIUS,
        neighbours: int = DEFAULT_NEIGHBOURS,
        softmin: float = DEFAULT_SOFTMIN,
    ) -> None:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(points)):
            raise ValueError("PointSetDistance: points must be finite")
        if int(neighbours) < 1:
            raise ValueError(f"PointSetDistance: neighbours must be >= 1, got {neighbours}")
        if not (np.isfinite(softmin) and softmin > 0):
            raise ValueError(f"PointSetDistance: softmin must be > 0, got {softmin}")
        self.points = points
        self.points.flags.writeable = False
        self.query_radius = _radius(query_radius)
        self.neighbours = min(int(neighbours), max(1, points.shape[0]))
        self.softmin = float(softmin)
        self._tree = cKDTree(points) if points.shape[0] else None
        # The points and one padding row: the index the tree gives absent neighbours.
        self._padded = np.concatenate([points, np.zeros((1, 3))])

    @classmethod
    def from_map(cls, voxel_map: VoxelMap, **kwargs) -> PointSetDistance:
        """The representation of a voxel map's representative points."""
        return cls(voxel_map.points, **kwargs)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __deepcopy__(self, memo) -> PointSetDistance:
        return self  # immutable

    def _neighbours(self, p: np.ndarray):
        """The rows with points within reach and, for those, ``(m, d, n, w, S)``: the
        nearest distance ``(K',)``, the distances ``(K', k)`` (``inf`` where fewer than
        ``k`` points are within reach), unit directions ``(K', k, 3)`` (0 where absent),
        softmax weights ``(K', k)`` and ``S = Σ exp(−(dᵢ − m)/τ)``.

        Absent neighbours need no masks: their distance is ``inf``, so their weight
        ``exp(−inf) = 0`` and their direction ``diff/inf = 0``; their index (``N``) reads a
        padding row.
        """
        if self._tree is None:
            return np.zeros(0, dtype=np.int64), None
        d, idx = self._tree.query(p, k=self.neighbours, distance_upper_bound=self.query_radius)
        d, idx = d.reshape(p.shape[0], -1), idx.reshape(p.shape[0], -1)
        rows = np.flatnonzero(d[:, 0] < np.inf)
        if rows.size < p.shape[0]:
            d, idx, p = d[rows], idx[rows], p[rows]
        m = d[:, 0]
        diff = p[:, None, :] - self._padded[idx]
        n = diff / np.maximum(d, _TINY)[:, :, None]  # (a coincident point: n = 0)
        e = np.exp((m[:, None] - d) * (1.0 / self.softmin))
        total = e.sum(axis=1)
        w = e / total[:, None]
        return rows, (m, d, n, w, total)

    def _value(self, K: int, rows: np.ndarray, parts) -> tuple[np.ndarray, np.ndarray]:
        phi, grad = np.full(K, self.query_radius), np.zeros((K, 3))
        if rows.size:
            m, _, n, w, total = parts
            phi[rows] = m - self.softmin * np.log(total)
            grad[rows] = np.einsum("kj,kjc->kc", w, n)
        return phi, grad

    def distance(self, p_WQ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ∇²φ (K, 3, 3))`` at the query points."""
        p = _query_points(p_WQ)
        rows, parts = self._neighbours(p)
        phi, grad = self._value(p.shape[0], rows, parts)
        hess = np.zeros((p.shape[0], 3, 3))
        if rows.size:
            _, d, n, w, _ = parts
            g = grad[rows]
            inv = 1.0 / np.maximum(d, _TINY)
            nn = n[:, :, :, None] * n[:, :, None, :]
            h = np.einsum("kj,kjab->kab", w * inv, np.eye(3) - nn)
            h -= (np.einsum("kj,kjab->kab", w, nn) - g[:, :, None] * g[:, None, :]) / self.softmin
            hess[rows] = h
        return phi, grad, hess

    def distance_and_curvature(
        self, p_WQ: np.ndarray, pdot_WQ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ṗᵀ∇²φṗ (K,))`` without forming the Hessians."""
        p = _query_points(p_WQ)
        v = np.asarray(pdot_WQ, dtype=float).reshape(p.shape)
        rows, parts = self._neighbours(p)
        phi, grad = self._value(p.shape[0], rows, parts)
        curvature = np.zeros(p.shape[0])
        if rows.size:
            _, d, n, w, _ = parts
            v = v[rows]
            a = np.einsum("kjc,kc->kj", n, v)  # nᵢ·ṗ
            a2 = a * a
            speed2 = np.einsum("kc,kc->k", v, v)
            g_v = np.einsum("kc,kc->k", grad[rows], v)
            wa2 = np.einsum("kj,kj->k", w, a2)
            curvature[rows] = np.einsum("kj,kj->k", w / np.maximum(d, _TINY), speed2[:, None] - a2)
            curvature[rows] -= (wa2 - g_v * g_v) / self.softmin
        return phi, grad, curvature


class GridDistance:
    """Trilinear interpolation of the distance transform of a voxel map (module docstring).

    The grid is the map's, cropped to the occupied voxels' bounding box grown by
    ``query_radius`` (what the queries can need); outside it, nothing is within reach.

    Args:
        voxel_map: The map.
        query_radius: Beyond this from every occupied voxel, ``φ = query_radius`` (m).
    """

    def __init__(self, voxel_map: VoxelMap, query_radius: float = DEFAULT_QUERY_RADIUS) -> None:
        self.query_radius = _radius(query_radius)
        self.voxel_size = v = voxel_map.voxel_size
        self.num_voxels = len(voxel_map)
        if not len(voxel_map):
            self._cells = None
            return
        shape = np.array(voxel_map.shape)
        keys = voxel_map.keys
        ijk = np.stack(
            [keys // (shape[1] * shape[2]), (keys // shape[2]) % shape[1], keys % shape[2]], axis=1
        )
        pad = int(np.ceil(self.query_radius / v)) + 2
        lo = np.maximum(ijk.min(axis=0) - pad, 0)
        hi = np.minimum(ijk.max(axis=0) + pad + 1, shape)
        occupied = np.zeros(tuple(hi - lo), dtype=bool)
        occupied[tuple((ijk - lo).T)] = True
        phi = distance_transform_edt(~occupied, sampling=v) - 0.5 * v
        grad = np.stack(np.gradient(phi, v), axis=-1)
        # φ and ∇φ per cell, one row per cell: a query gathers its 8 corners at once.
        self._cells = np.concatenate([phi[..., None], grad], axis=-1).reshape(-1, 4)
        self._origin = voxel_map.lower + (lo + 0.5) * v  # centre of cell (0, 0, 0)
        self._size = np.array(phi.shape)
        strides = np.array([phi.shape[1] * phi.shape[2], phi.shape[2], 1])
        self._corners = (_CORNERS @ strides).astype(np.int64)  # (8,) offsets
        self._strides = strides

    def __deepcopy__(self, memo) -> GridDistance:
        return self  # immutable

    def __len__(self) -> int:
        return self.num_voxels

    def distance(self, p_WQ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ∇²φ (K, 3, 3))`` at the query points."""
        p = _query_points(p_WQ)
        K = p.shape[0]
        phi, grad, hess = np.full(K, self.query_radius), np.zeros((K, 3)), np.zeros((K, 3, 3))
        if self._cells is None:
            return phi, grad, hess
        x = (p - self._origin) * (1.0 / self.voxel_size)
        i = np.floor(x).astype(np.int64)
        inside = np.flatnonzero(np.all((i >= 0) & (i < self._size - 1), axis=1))
        if not inside.size:
            return phi, grad, hess
        i, f = i[inside], x[inside] - i[inside]
        values = self._cells[(i @ self._strides)[:, None] + self._corners]  # (K', 8, 4)
        # Trilinear weights of the corners and their derivatives along x, y, z.
        lo_hi = np.stack([1.0 - f, f], axis=2)  # (K', 3, 2)
        wx, wy, wz = (lo_hi[:, a, _CORNERS[:, a]] for a in range(3))  # (K', 8) each
        sign = np.where(_CORNERS == 1, 1.0, -1.0)  # (8, 3)
        weights = wx * wy * wz
        dweights = np.stack([sign[:, 0] * wy * wz, sign[:, 1] * wx * wz, sign[:, 2] * wx * wy], 1)
        value = np.einsum("kj,kjc->kc", weights, values)
        dg = np.einsum("kaj,kjc->kac", dweights, values[:, :, 1:]) / self.voxel_size
        phi[inside], grad[inside] = value[:, 0], value[:, 1:]
        hess[inside] = 0.5 * (dg + np.swapaxes(dg, 1, 2))
        return phi, grad, hess

    def distance_and_curvature(
        self, p_WQ: np.ndarray, pdot_WQ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ṗᵀ∇²φṗ (K,))``."""
        phi, grad, hess = self.distance(p_WQ)
        v = np.asarray(pdot_WQ, dtype=float).reshape(grad.shape)
        return phi, grad, np.einsum("ka,kab,kb->k", v, hess, v)


def perceived_distance_space(
    y: np.ndarray,
    yd: np.ndarray,
    J: np.ndarray,
    Jdot_v: np.ndarray,
    radii: np.ndarray,
    field,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``s = φ(p_WC) − r_C`` of every control point to a perceived world.

    The world is static between camera updates (the field does not move), so
    ``ṡ = ∇φ·ṗ_WC``, ``J = ∇φᵀ J_WC`` and ``J̇v = ∇φ·J̇v_WC + ṗ_WCᵀ ∇²φ ṗ_WC``.

    Args:
        y, yd, J, Jdot_v: The control points' positions ``(C, 3)``, velocities ``(C, 3)``,
            Jacobians ``(C, 3, n)`` and bias accelerations ``(C, 3)``.
        radii: Their radii ``(C,)``.
        field: A :class:`PointSetDistance` or :class:`GridDistance`.

    Returns:
        ``(y, ẏ, J, J̇v)`` with one instance per control point.
    """
    phi, grad, curvature = field.distance_and_curvature(y, yd)
    C, n = J.shape[0], J.shape[2]
    g = grad[:, None, :]
    J_s = np.matmul(g, J).reshape(C, 1, n)
    rate = np.matmul(g, yd[:, :, None]).reshape(C, 1)
    bias = np.matmul(g, Jdot_v[:, :, None]).reshape(C, 1) + curvature[:, None]
    return (phi - radii)[:, None], rate, J_s, bias
