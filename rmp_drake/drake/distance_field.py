"""Distances to a perceived world, queried at the control rate (docs/perception.md).

Two representations of a :class:`~rmp_drake.drake.voxel_map.VoxelMap`, built once per
camera update and then read-only, with the interface of the analytic obstacles
(:class:`~rmp_drake.drake.obstacle_distance.ObstacleSet`): for query points ``p`` (the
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

from rmp_drake.drake.voxel_map import VoxelMap

#: Default query radius (m): the YuMi's largest control point (6.3 cm) plus its largest
#: radius of influence (6.3 cm with the builder defaults, 5 cm with the YuMi's), plus 2 cm.
DEFAULT_QUERY_RADIUS = 0.15
#: Default number of nearest points combined by :class:`PointSetDistance`.
DEFAULT_NEIGHBOURS = 16
#: Default soft-minimum length τ (m) of :class:`PointSetDistance`.
DEFAULT_SOFTMIN = 0.002
#: Distances below this (m) count as zero: the direction falls back to ``+x``.
_TINY = 1e-12
_E_X = np.array([1.0, 0.0, 0.0])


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

    @classmethod
    def from_map(cls, voxel_map: VoxelMap, **kwargs) -> PointSetDistance:
        """The representation of a voxel map's representative points."""
        return cls(voxel_map.points, **kwargs)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __deepcopy__(self, memo) -> PointSetDistance:
        return self  # immutable

    def _neighbours(self, p: np.ndarray):
        """``(d, n, w, near, m, total)`` of the queries: distances ``(K, k)`` (``inf`` where
        absent), unit directions ``(K, k, 3)``, softmax weights ``(K, k)``, which rows have
        points, the nearest distance and the sum of ``exp(−(dᵢ − m)/τ)``."""
        K, k = p.shape[0], self.neighbours
        if self._tree is None:
            zero = np.zeros(K)
            return (
                np.full((K, k), np.inf),
                np.zeros((K, k, 3)),
                np.zeros((K, k)),
                np.zeros(K, bool),
                zero,
                zero,
            )
        d, idx = self._tree.query(p, k=k, distance_upper_bound=self.query_radius)
        d, idx = d.reshape(K, k), idx.reshape(K, k)
        present = np.isfinite(d)
        near = present[:, 0]
        x = self.points[np.where(present, idx, 0)]
        diff = p[:, None, :] - x
        safe = np.where(present & (d > _TINY), d, 1.0)
        n = np.where((present & (d > _TINY))[:, :, None], diff / safe[:, :, None], _E_X)
        n[~present] = 0.0
        m = np.where(near, d[:, 0], 0.0)
        e = np.where(present, np.exp(-(np.where(present, d, 0.0) - m[:, None]) / self.softmin), 0.0)
        total = e.sum(axis=1)
        w = e / np.where(near, total, 1.0)[:, None]
        return d, n, w, near, m, total

    def distance(self, p_WQ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ∇²φ (K, 3, 3))`` at the query points."""
        p = _query_points(p_WQ)
        d, n, w, near, m, total = self._neighbours(p)
        phi, grad = self._value(near, m, total, n, w)
        inv = np.where(np.isfinite(d) & (d > _TINY), 1.0 / np.where(np.isfinite(d), d, 1.0), 0.0)
        nn = n[:, :, :, None] * n[:, :, None, :]
        hess = np.einsum("kj,kjab->kab", w * inv, np.eye(3) - nn)
        hess -= (np.einsum("kj,kjab->kab", w, nn) - grad[:, :, None] * grad[:, None, :]) / (
            self.softmin
        )
        hess[~near] = 0.0
        return phi, grad, hess

    def distance_and_curvature(
        self, p_WQ: np.ndarray, pdot_WQ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ṗᵀ∇²φṗ (K,))`` without forming the Hessians."""
        p = _query_points(p_WQ)
        v = np.asarray(pdot_WQ, dtype=float).reshape(p.shape)
        d, n, w, near, m, total = self._neighbours(p)
        phi, grad = self._value(near, m, total, n, w)
        a = np.einsum("kjc,kc->kj", n, v)  # nᵢ·ṗ
        inv = np.where(np.isfinite(d) & (d > _TINY), 1.0 / np.where(np.isfinite(d), d, 1.0), 0.0)
        speed2 = np.einsum("kc,kc->k", v, v)
        g_v = np.einsum("kc,kc->k", grad, v)
        curvature = np.einsum("kj,kj->k", w * inv, speed2[:, None] - a * a)
        curvature -= (np.einsum("kj,kj->k", w, a * a) - g_v * g_v) / self.softmin
        curvature[~near] = 0.0
        return phi, grad, curvature

    def _value(self, near, m, total, n, w):
        phi = np.where(near, m - self.softmin * np.log(np.where(near, total, 1.0)), 0.0)
        phi = np.where(near, phi, self.query_radius)
        grad = np.einsum("kj,kjc->kc", w, n)
        return phi, grad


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
            self._phi = None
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
        self._phi = phi
        self._grad = np.stack(np.gradient(phi, v), axis=-1)
        self._origin = voxel_map.lower + (lo + 0.5) * v  # centre of cell (0, 0, 0)
        self._size = np.array(phi.shape)

    def __deepcopy__(self, memo) -> GridDistance:
        return self  # immutable

    def __len__(self) -> int:
        return self.num_voxels

    def _corners(self, p: np.ndarray):
        """Cell indices, local coordinates and which queries are inside the grid."""
        x = (p - self._origin) / self.voxel_size
        i = np.floor(x).astype(np.int64)
        inside = np.all((i >= 0) & (i < self._size - 1), axis=1)
        i = np.where(inside[:, None], i, 0)
        return i, np.where(inside[:, None], x - i, 0.0), inside

    def _interpolate(self, grid: np.ndarray, i: np.ndarray, f: np.ndarray):
        """Trilinear value ``(K, ...)`` and derivative ``(K, 3, ...)`` of ``grid``."""
        value, deriv = 0.0, [0.0, 0.0, 0.0]
        for corner in range(8):
            o = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
            c = grid[i[:, 0] + o[0], i[:, 1] + o[1], i[:, 2] + o[2]]
            wts = np.where(o == 1, f, 1.0 - f)  # (K, 3)
            sgn = np.where(o == 1, 1.0, -1.0)
            shape = (-1,) + (1,) * (c.ndim - 1)
            value = value + (wts[:, 0] * wts[:, 1] * wts[:, 2]).reshape(shape) * c
            for a in range(3):
                others = np.prod(np.delete(wts, a, axis=1), axis=1)
                deriv[a] = deriv[a] + (sgn[a] * others).reshape(shape) * c
        return value, np.stack(deriv, axis=1) / self.voxel_size

    def distance(self, p_WQ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(φ (K,), ∇φ (K, 3), ∇²φ (K, 3, 3))`` at the query points."""
        p = _query_points(p_WQ)
        K = p.shape[0]
        phi, grad, hess = np.full(K, self.query_radius), np.zeros((K, 3)), np.zeros((K, 3, 3))
        if self._phi is None:
            return phi, grad, hess
        i, f, inside = self._corners(p)
        value, _ = self._interpolate(self._phi, i, f)
        g, dg = self._interpolate(self._grad, i, f)  # dg[k, a, b] = ∂g_b/∂x_a
        phi = np.where(inside, value, self.query_radius)
        grad = np.where(inside[:, None], g, 0.0)
        hess = np.where(inside[:, None, None], 0.5 * (dg + dg.transpose(0, 2, 1)), 0.0)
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
