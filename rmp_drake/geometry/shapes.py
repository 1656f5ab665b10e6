"""Analytic signed distances from points to obstacle shapes, with exact derivatives.

Each obstacle is described in its own frame ``O`` and posed in the world by ``X_WO``
(rotation ``R_WO``, translation ``p_WO``). For ``K`` query points ``p_WQ`` (the centres
of the control spheres) :meth:`Obstacle.distance` returns

- ``phi`` ``(K,)``: the signed distance to the obstacle's surface (negative inside),
- ``grad`` ``(K, 3)``: ``∂phi/∂p_WQ`` in world (a unit vector),
- ``hess`` ``(K, 3, 3)``: ``∂²phi/∂p_WQ²`` in world (symmetric),

so that the distance task map ``s = phi(p)`` has ``J = gradᵀ`` and
``J̇ṗ = ṗᵀ hess ṗ`` (``s̈ = gradᵀ p̈ + ṗᵀ hess ṗ``). A control sphere of radius ``ρ_c``
has clearance ``phi − ρ_c``, with the same derivatives.

The signed distance of a convex solid is smooth except on a measure-zero set: it is
piecewise smooth, and each shape's docstring lists its *regions* (where one closed-form
expression holds) and the value returned on their boundaries. Inside every region the
gradient and Hessian are the exact derivatives of that region's expression. On region
boundaries the gradient is continuous outside the solid (the distance of a convex set
is C¹ there) and the Hessian jumps; inside, at points equidistant to two faces, the
gradient itself is undefined and a documented, deterministic choice is returned.

Degenerate points (where the gradient is undefined because every direction is a
nearest direction: a sphere's centre, a capsule's core segment, a cylinder's axis where
the curved wall is nearest) follow Drake's convention for a sphere's centre: the
gradient is ``+x`` of ``O`` and the Hessian, which is unbounded there (it grows like
``1/distance``), is returned as ``0``. Points closer than ``DEGENERATE_DISTANCE`` (the
smallest normal float) to such a set are treated as on it, so that no ``1/distance``
overflows: every output is finite for every finite input whose offset
``R_WOᵀ (p_WQ − p_WO)`` is representable.

Pure numpy: pydrake is imported only inside :func:`from_drake_shape`, so this module is
cheap to import. Everything is vectorized over ``K`` (no Python loop over points).

Many obstacles at once: :class:`~rmp_drake.geometry.obstacle_set.ObstacleSet` (its own
module; importable from here too) evaluates every (point, obstacle) pair of the
obstacles of one shape type in one call, bounds the distances from below, and evaluates
chosen pairs only. Each shape gives it the batching hooks ``_local``/``_rates`` and its
bounding rounded boxes (:meth:`Obstacle._bounding_boxes`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

#: Distances below this (the smallest normal float64, ≈2.2e-308) from a degenerate set
#: (a sphere's centre, a capsule's segment, a cylinder's axis, an outside point on the
#: surface) are treated as zero: the gradient takes its documented fallback and the
#: ``1/distance`` factor of the Hessian is replaced by ``0``, so nothing overflows.
DEGENERATE_DISTANCE = float(np.finfo(float).tiny)

#: Tolerance of the rotation check in :meth:`Obstacle.distance`: ``‖R_WOᵀ R_WO − I‖``
#: must not exceed it (Drake's ``RotationMatrix`` is orthonormal to ~1e-15).
ROTATION_TOLERANCE = 1e-6

#: The pydrake.geometry shape types :func:`from_drake_shape` maps.
SUPPORTED_DRAKE_SHAPES = ("Box", "Capsule", "Cylinder", "HalfSpace", "Sphere")

_EYE = np.eye(3)
_E_X = np.array([1.0, 0.0, 0.0])
_E_Z = np.array([0.0, 0.0, 1.0])
_SQRT_HALF = 1.0 / np.sqrt(2.0)  # the inside-tie weights of CylinderObstacle


class ObstacleDistance(NamedTuple):
    """The signed distance of ``K`` points to one obstacle, and its derivatives.

    A tuple, so ``phi, grad, hess = obstacle.distance(...)`` works.

    Args:
        phi: Signed distances, shape ``(K,)`` (negative inside).
        grad: ``∂phi/∂p``, shape ``(K, 3)``, unit vectors.
        hess: ``∂²phi/∂p²``, shape ``(K, 3, 3)``, symmetric.
    """

    phi: np.ndarray
    grad: np.ndarray
    hess: np.ndarray


# ---------------------------------------------------------------------------------------
# Validation and small vectorized helpers.


def _positive(owner: str, name: str, value: Any) -> float:
    """Returns ``value`` as a float, raising ``ValueError`` naming ``name`` unless > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{owner}: {name} must be a real number; got {value!r}") from error
    if not (np.isfinite(number) and number > 0.0):
        raise ValueError(f"{owner}: {name} must be finite and > 0; got {number}")
    return number


def _points(p_WQ: Any) -> np.ndarray:
    """``p_WQ`` as a finite ``(K, 3)`` float array (``(3,)`` is one point)."""
    points = np.asarray(p_WQ, dtype=float)
    if points.shape == (3,):
        points = points[None, :]
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"p_WQ must have shape (K, 3) or (3,); got {np.shape(p_WQ)}")
    # (A finite sum proves every entry finite; otherwise the exact test.)
    if not math.isfinite(points.sum()) and not np.all(np.isfinite(points)):
        raise ValueError("p_WQ must be finite")
    return points


def _pose(R_WO: Any, p_WO: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validates the obstacle pose: ``R_WO`` a rotation ``(3, 3)``, ``p_WO`` ``(3,)``."""
    R = np.asarray(R_WO, dtype=float)
    p = np.asarray(p_WO, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_WO must have shape (3, 3); got {np.shape(R_WO)}")
    if not np.all(np.isfinite(R)):
        raise ValueError("R_WO must be finite")
    if np.max(np.abs(R.T @ R - _EYE)) > ROTATION_TOLERANCE or np.linalg.det(R) <= 0.0:
        raise ValueError("R_WO must be a rotation matrix (orthonormal, det = +1)")
    if p.shape != (3,):
        raise ValueError(f"p_WO must have shape (3,); got {np.shape(p_WO)}")
    if not np.all(np.isfinite(p)):
        raise ValueError("p_WO must be finite")
    return R, p


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis, without overflow or underflow (``hypot``)."""
    return np.hypot(np.hypot(v[..., 0], v[..., 1]), v[..., 2])


def _safe_inverse(n: np.ndarray) -> np.ndarray:
    """``1/n`` where ``n >= DEGENERATE_DISTANCE``, else ``0`` (the degenerate Hessian)."""
    return np.divide(1.0, n, out=np.zeros(np.shape(n)), where=n >= DEGENERATE_DISTANCE)


def _unit(d: np.ndarray, n: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``d/n`` row-wise, or ``fallback`` where ``n < DEGENERATE_DISTANCE``."""
    out = np.array(np.broadcast_to(fallback, d.shape))
    return np.divide(d, n[:, None], out=out, where=(n >= DEGENERATE_DISTANCE)[:, None])


def _divide(a: np.ndarray, n: np.ndarray, ok: np.ndarray, fallback: float) -> np.ndarray:
    """``a/n`` where ``ok``, else ``fallback``."""
    return np.divide(a, n, out=np.full(np.shape(a), fallback), where=ok)


def _columns(K: int, x, y, z) -> np.ndarray:
    """The ``(K, 3)`` array with columns ``x``, ``y``, ``z`` (arrays or scalars)."""
    out = np.empty((K, 3))
    out[:, 0], out[:, 1], out[:, 2] = x, y, z
    return out


def _outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise outer products ``a_k b_kᵀ``, shape ``(K, 3, 3)``."""
    return a[:, :, None] * b[:, None, :]


def _distance_to_point_hessian(g: np.ndarray, inv_n: np.ndarray) -> np.ndarray:
    """Hessian of ``‖p − c‖`` for a fixed point ``c``: ``(I − ggᵀ)/n``."""
    return (_EYE - _outer(g, g)) * inv_n[:, None, None]


def _sign(x: np.ndarray) -> np.ndarray:
    """``+1`` where ``x >= 0`` (zero included, so the result is never 0), else ``−1``."""
    return np.where(x >= 0.0, 1.0, -1.0)


# ---------------------------------------------------------------------------------------
# Shapes.


class Obstacle(ABC):
    """An obstacle shape described in its own frame ``O``.

    Subclasses implement :meth:`distance_local`; :meth:`distance` validates the inputs,
    maps the points into ``O`` and the derivatives back into the world.
    """

    def distance(self, p_WQ: np.ndarray, R_WO: np.ndarray, p_WO: np.ndarray) -> ObstacleDistance:
        """Signed distances of ``K`` world points to this obstacle posed at ``X_WO``.

        With ``p_OQ = R_WOᵀ (p_WQ − p_WO)``: ``phi_W = phi_O``, ``grad_W = R_WO grad_O``
        and ``hess_W = R_WO hess_O R_WOᵀ`` (the map is a rigid motion).

        Args:
            p_WQ: Query points in world, shape ``(K, 3)`` (``(3,)`` is one point, ``K = 1``).
            R_WO: Rotation of the obstacle frame in world, shape ``(3, 3)``.
            p_WO: Position of the obstacle frame's origin in world, shape ``(3,)``.

        Returns:
            ``ObstacleDistance(phi (K,), grad (K, 3), hess (K, 3, 3))``, in world.

        Raises:
            ValueError: naming ``p_WQ``, ``R_WO`` or ``p_WO`` if it has the wrong shape,
                is not finite, or (``R_WO``) is not a rotation.
        """
        points = _points(p_WQ)
        R, p = _pose(R_WO, p_WO)
        p_OQ = (points - p) @ R  # rows are R_WOᵀ (p_WQ − p_WO)
        phi, grad_O, hess_O = self.distance_local(p_OQ)
        hess = R @ hess_O @ R.T
        return ObstacleDistance(phi, grad_O @ R.T, 0.5 * (hess + np.swapaxes(hess, 1, 2)))

    @abstractmethod
    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """Signed distances of ``K`` points given in the obstacle frame ``O``.

        Args:
            p_OQ: Query points in ``O``, shape ``(K, 3)``, finite (not validated).

        Returns:
            ``ObstacleDistance`` with ``grad`` and ``hess`` expressed in ``O``.
        """

    # Batching hooks for :class:`ObstacleSet`. The shipped shapes implement
    # ``distance_local`` as ``_local(p_OQ, *_parameters())``, where ``_local`` takes the
    # parameters per point (arrays with one row per point, or scalars), so obstacles of
    # one type are evaluated in one call with their parameters stacked. ``_rates(q, v,
    # *_rate_parameters())`` takes the points and their velocities in ``O``
    # component-major, ``q`` and ``v`` of shape ``(3, M)`` (rows ``x, y, z``; vector
    # parameters ``(3, M)`` too), and returns ``(phi (M,), grad (3, M), vᵀ hess v (M,))``:
    # the same region expressions without forming the ``(M, 3, 3)`` Hessians (what a
    # distance task map needs). A subclass without the hooks is evaluated on its own
    # through ``distance_local``.
    _local: Any = None
    _rates: Any = None

    def _bounding_boxes(self) -> tuple[tuple[np.ndarray, np.ndarray, float], ...]:
        """Rounded boxes containing the solid, in ``O``: ``(lo (3,), hi (3,), ρ)`` each, the
        points within ``ρ`` of the box ``[lo, hi]`` (entries may be ±inf). A point outside
        one of them is outside the solid, at least its distance to it away. Empty: no
        bound is known (the shape is never pruned; the default for a user shape)."""
        return ()

    def _parameters(self) -> tuple:
        """The shape parameters ``_local`` takes, as scalars (or ``(3,)`` arrays)."""
        return ()

    def _rate_parameters(self) -> tuple:
        """The shape parameters ``_rates`` takes, as scalars (or ``(3,)`` arrays)."""
        return self._parameters()


@dataclass(frozen=True)
class SphereObstacle(Obstacle):
    """A solid sphere of ``radius`` centred at ``O`` (Drake ``Sphere``).

    ``phi = ‖q‖ − r``, ``grad = q/‖q‖``, ``hess = (I − grad gradᵀ)/‖q‖`` (one region,
    inside and outside). At the centre: ``grad = +x`` of ``O`` (Drake's choice) and
    ``hess = 0`` (the true Hessian is unbounded there).

    Args:
        radius: Radius, finite and > 0.

    Raises:
        ValueError: naming ``radius`` if it is not finite and > 0.
    """

    radius: float

    def __post_init__(self) -> None:
        """Validates and normalizes ``radius`` to a float."""
        object.__setattr__(self, "radius", _positive("SphereObstacle", "radius", self.radius))

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        return self._local(p_OQ, self.radius)

    def _parameters(self) -> tuple:
        return (self.radius,)

    def _bounding_boxes(self) -> tuple:
        """The sphere itself: the point ``O`` rounded by the radius (exact outside)."""
        return ((np.zeros(3), np.zeros(3), self.radius),)

    @staticmethod
    def _local(p_OQ: np.ndarray, radius: np.ndarray) -> ObstacleDistance:
        n = _norm(p_OQ)
        grad = _unit(p_OQ, n, _E_X)
        return ObstacleDistance(
            n - radius, grad, _distance_to_point_hessian(grad, _safe_inverse(n))
        )

    @staticmethod
    def _rates(q, v, radius):
        """See :meth:`Obstacle._rates`: ``vᵀ hess v = (‖v‖² − (g·v)²)/n``."""
        x, y, z = q
        n = np.hypot(np.hypot(x, y), z)
        ok = n >= DEGENERATE_DISTANCE
        g = np.array([_divide(x, n, ok, 1.0), _divide(y, n, ok, 0.0), _divide(z, n, ok, 0.0)])
        g_v, v2 = np.einsum("im,im->m", g, v), np.einsum("im,im->m", v, v)
        return n - radius, g, (v2 - g_v * g_v) * _safe_inverse(n)


@dataclass(frozen=True)
class CapsuleObstacle(Obstacle):
    """A capsule: the points within ``radius`` of the segment ``z ∈ [−L/2, L/2]`` of ``O``'s z axis.

    Drake ``Capsule`` convention: the axis is ``O``'s z, ``length`` is the distance
    between the two hemisphere centres, and the capsule is centred at ``O``.

    ``phi = ‖q − c‖ − r`` with ``c = (0, 0, clamp(z, −L/2, L/2))`` the nearest point of
    the segment, ``grad = (q − c)/‖q − c‖``, inside and outside. Regions of the Hessian:

    - side (``|z| < L/2``): distance to the axis line, ``(I − e_z e_zᵀ − ggᵀ)/‖q − c‖``;
    - ends (``|z| >= L/2``): distance to an end point, ``(I − ggᵀ)/‖q − c‖``.

    On the segment (``q = c``): ``grad = +x`` of ``O`` and ``hess = 0``.

    Args:
        radius: Radius, finite and > 0.
        length: Length of the core segment, finite and > 0.

    Raises:
        ValueError: naming ``radius`` or ``length`` if it is not finite and > 0.
    """

    radius: float
    length: float

    def __post_init__(self) -> None:
        """Validates and normalizes ``radius`` and ``length`` to floats."""
        object.__setattr__(self, "radius", _positive("CapsuleObstacle", "radius", self.radius))
        object.__setattr__(self, "length", _positive("CapsuleObstacle", "length", self.length))

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        return self._local(p_OQ, self.radius, self.length)

    def _parameters(self) -> tuple:
        return (self.radius, self.length)

    def _bounding_boxes(self) -> tuple:
        """The capsule itself: its core segment rounded by the radius (exact outside)."""
        core = np.array([0.0, 0.0, 0.5 * self.length])
        return ((-core, core, self.radius),)

    @staticmethod
    def _local(p_OQ: np.ndarray, radius: np.ndarray, length: np.ndarray) -> ObstacleDistance:
        half = 0.5 * length
        z = p_OQ[:, 2]
        d = p_OQ.copy()
        d[:, 2] = z - np.clip(z, -half, half)  # q − c; exactly 0 in the side region
        n = _norm(d)
        grad = _unit(d, n, _E_X)
        hess = _distance_to_point_hessian(grad, _safe_inverse(n))
        # Side region: the nearest point slides along the axis, so the distance does not
        # change along e_z (grad ⟂ e_z there): remove that direction too.
        side = np.abs(z) < half
        hess[side, 2, 2] -= _safe_inverse(n[side])
        return ObstacleDistance(n - radius, grad, hess)

    @staticmethod
    def _rates(q, v, radius, length):
        """See :meth:`Obstacle._rates`: ``vᵀ hess v = (‖v‖² − (g·v)² − side·v_z²)/n``."""
        x, y, z = q
        half = 0.5 * length
        dz = z - np.clip(z, -half, half)
        n = np.hypot(np.hypot(x, y), dz)
        ok = n >= DEGENERATE_DISTANCE
        g = np.array([_divide(x, n, ok, 1.0), _divide(y, n, ok, 0.0), _divide(dz, n, ok, 0.0)])
        g_v, v2 = np.einsum("im,im->m", g, v), np.einsum("im,im->m", v, v)
        v_z2 = np.where(np.abs(z) < half, v[2] * v[2], 0.0)
        curvature = (v2 - g_v * g_v - v_z2) * _safe_inverse(n)
        return n - radius, g, curvature


@dataclass(frozen=True)
class CylinderObstacle(Obstacle):
    """A solid cylinder of ``radius`` and ``length``, axis ``O``'s z, centred at ``O``.

    Drake ``Cylinder`` convention: flat caps at ``z = ±L/2``. With ``ρ = √(x² + y²)``,
    ``r̂ = (x, y, 0)/ρ``, ``t̂ = (−y, x, 0)/ρ``, ``u = ρ − r``, ``w = |z| − L/2`` and
    ``σ = sign(z)`` (``+1`` at ``z = 0``), the regions are:

    - outside, radial (``u > 0 >= w``): nearest point on the curved wall; ``phi = u``,
      ``grad = r̂``, ``hess = t̂t̂ᵀ/ρ`` (distance to the axis line);
    - outside, cap (``w > 0 >= u``): nearest point on a flat cap; ``phi = w``,
      ``grad = σ e_z``, ``hess = 0``;
    - outside, rim (``u > 0``, ``w > 0``): nearest point on a rim circle; ``phi = √(u² + w²)``,
      ``grad = (u r̂ + w σ e_z)/phi`` and the Hessian of the distance to a circle,
      ``hess = (I − ggᵀ − (r/ρ) t̂t̂ᵀ)/phi``;
    - inside (``u <= 0``, ``w <= 0``): ``phi = max(u, w) = −min(r − ρ, L/2 − |z|)``. Nearer
      the curved wall (``u > w``): ``grad = r̂`` and ``hess = t̂t̂ᵀ/ρ`` — *not* 0, since
      ``ρ − r`` is not linear; nearer a cap (``u < w``): ``grad = σ e_z``, ``hess = 0``; at
      an exact tie (``u = w``, e.g. on the rim circle): ``grad = (r̂ + σ e_z)/√2`` (the
      average of the two face normals, as Drake does on a box's edges) and ``hess = 0``.

    On the axis (``ρ = 0``) ``r̂`` is undefined; ``r̂ = +x`` of ``O`` is used. This only
    matters inside where the curved wall is nearest (everywhere else on the axis the
    cap region applies): there ``grad = +x`` and ``hess = 0``, although the true
    Hessian is undefined (it grows like ``1/ρ`` as the axis is approached).

    Args:
        radius: Radius, finite and > 0.
        length: Length along z, finite and > 0.

    Raises:
        ValueError: naming ``radius`` or ``length`` if it is not finite and > 0.
    """

    radius: float
    length: float

    def __post_init__(self) -> None:
        """Validates and normalizes ``radius`` and ``length`` to floats."""
        object.__setattr__(self, "radius", _positive("CylinderObstacle", "radius", self.radius))
        object.__setattr__(self, "length", _positive("CylinderObstacle", "length", self.length))

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        return self._local(p_OQ, self.radius, self.length)

    def _parameters(self) -> tuple:
        return (self.radius, self.length)

    @staticmethod
    def _local(p_OQ: np.ndarray, radius: np.ndarray, length: np.ndarray) -> ObstacleDistance:
        # Every region's expression is evaluated for every point and the right one
        # selected with ``where`` (no boolean indexing): fewer, larger numpy calls.
        K = p_OQ.shape[0]
        x, y, z = p_OQ[:, 0], p_OQ[:, 1], p_OQ[:, 2]
        rho = np.hypot(x, y)
        inv_rho = _safe_inverse(rho)
        # Unit radial and tangential directions (fallback r̂ = +x, t̂ = +y on the axis).
        rx, ry = np.where(rho < DEGENERATE_DISTANCE, 1.0, x * inv_rho), y * inv_rho
        r_hat = _columns(K, rx, ry, 0.0)
        t_hat = _columns(K, -ry, rx, 0.0)
        cap_normal = _columns(K, 0.0, 0.0, _sign(z))
        u = rho - radius  # > 0 outside the infinite cylinder
        w = np.abs(z) - 0.5 * length  # > 0 outside the slab between the caps

        out_u, out_w = u > 0.0, w > 0.0
        rim = out_u & out_w
        inside = ~(out_u | out_w)
        wall = (out_u & ~out_w) | (inside & (u > w))  # nearest feature: the curved wall
        cap_face = (out_w & ~out_u) | (inside & (u < w))  # nearest feature: a flat cap

        phi = np.where(rim, np.hypot(u, w), np.maximum(u, w))
        # Rim: distance to the circle {ρ = r, z = σL/2}; phi > 0 there.
        tie = (r_hat + cap_normal) / np.sqrt(2.0)  # also the inside tie's gradient
        rim_grad = _unit(u[:, None] * r_hat + w[:, None] * cap_normal, phi, tie)
        grad = np.where(
            wall[:, None],
            r_hat,
            np.where(cap_face[:, None], cap_normal, np.where(rim[:, None], rim_grad, tie)),
        )

        # hess = (rim·(I − ggᵀ) + k t̂t̂ᵀ)·c:
        # - wall (inside or out): phi = ρ − r, Hessian of ρ = t̂t̂ᵀ/ρ (0 on the axis):
        #   k = 1, c = 1/ρ;
        # - rim: ∇(d/‖d‖) with d = q − c(q), ∂d/∂q = I − (r/ρ) t̂t̂ᵀ and (I − ggᵀ) t̂ = t̂,
        #   so (I − ggᵀ − (r/ρ) t̂t̂ᵀ)/phi: k = −r/ρ, c = 1/phi;
        # - cap faces and exact inside ties (u = w, where the Hessian is undefined): 0.
        k = np.where(wall, 1.0, np.where(rim, -radius * inv_rho, 0.0))
        c = np.where(wall, inv_rho, np.where(rim, _safe_inverse(phi), 0.0))
        hess = rim[:, None, None] * (_EYE - _outer(grad, grad)) + k[:, None, None] * _outer(
            t_hat, t_hat
        )
        hess *= c[:, None, None]
        return ObstacleDistance(phi, grad, hess)

    def _rate_parameters(self) -> tuple:
        return (self.radius, 0.5 * self.length)

    def _bounding_boxes(self) -> tuple:
        """The box around it (exact at the caps) and the capsule of its axis segment rounded
        by the radius (exact at the curved wall): together exact except near the rims."""
        half = np.array([self.radius, self.radius, 0.5 * self.length])
        core = np.array([0.0, 0.0, 0.5 * self.length])
        return ((-half, half, 0.0), (-core, core, self.radius))

    @staticmethod
    def _rates(q, v, radius, half):
        """See :meth:`Obstacle._rates`; the regions and values of :meth:`_local`.

        ``half`` is half the length. ``grad = α r̂ + β σ e_z`` with ``(α, β)``: wall
        ``(1, 0)``, cap ``(0, 1)``, rim ``(u, w)/phi``, inside tie ``(1, 1)/√2``;
        ``vᵀ hess v = (t̂·v)²/ρ`` on the wall, ``(‖v‖² − (g·v)² − (r/ρ)(t̂·v)²)/phi`` on
        the rim, 0 elsewhere.
        """
        x, y, z = q
        vx, vy = v[0], v[1]
        rho = np.hypot(x, y)
        inv_rho = _safe_inverse(rho)
        rx, ry = np.where(rho < DEGENERATE_DISTANCE, 1.0, x * inv_rho), y * inv_rho
        sigma = _sign(z)
        u = rho - radius
        w = np.abs(z) - half
        out_u, out_w = u > 0.0, w > 0.0
        rim = out_u & out_w
        wall, cap_face = out_u ^ rim, out_w ^ rim  # outside: radial and cap regions
        outside = out_u | out_w
        if not bool(outside.all()):  # inside: the nearer face (ties: neither)
            inside = ~outside
            wall |= inside & (u > w)
            cap_face |= inside & (u < w)
        phi = np.where(rim, np.hypot(u, w), np.maximum(u, w))
        inv_phi = _safe_inverse(phi)
        rim_ok = rim & (phi >= DEGENERATE_DISTANCE)  # (else the rim takes the tie's value)
        alpha = np.where(
            wall, 1.0, np.where(rim_ok, u * inv_phi, np.where(cap_face, 0.0, _SQRT_HALF))
        )
        beta = np.where(
            wall, 0.0, np.where(rim_ok, w * inv_phi, np.where(cap_face, 1.0, _SQRT_HALF))
        )
        g = np.array([alpha * rx, alpha * ry, beta * sigma])
        t_v = rx * vy - ry * vx
        k = np.where(wall, inv_rho, np.where(rim, -radius * inv_rho * inv_phi, 0.0))
        curvature = k * (t_v * t_v)
        if bool(rim.any()):
            g_v, v2 = np.einsum("im,im->m", g, v), np.einsum("im,im->m", v, v)
            curvature = curvature + np.where(rim, (v2 - g_v * g_v) * inv_phi, 0.0)
        return phi, g, curvature


@dataclass(frozen=True)
class BoxObstacle(Obstacle):
    """A solid box centred at ``O`` with full widths ``size = (x, y, z)`` (Drake ``Box``).

    With ``h = size/2``, ``e = |q| − h`` (per axis) and ``s = sign(q)`` (``+1`` at 0):

    - outside (some ``e_i > 0``): the nearest point is ``clamp(q, −h, h)``, ``d = q − clamp``,
      ``phi = ‖d‖``, ``grad = d/‖d‖``. With ``M = diag(e > 0)`` (the axes outside the
      slab), ``hess = (M − ggᵀ)/phi``, i.e. by region: face (one ``e_i > 0``): ``0``;
      edge (two): the distance-to-line Hessian; corner (three): the distance-to-point one;
    - inside (all ``e_i <= 0``): ``phi = max_i e_i = −min_i (h_i − |q_i|)`` (distance to the
      nearest face), ``grad = s_i e_i`` for that face, ``hess = 0`` (piecewise linear).
      Where several faces are equally near (an exact tie, including the box's edges and
      corners, which count as inside), ``grad`` is the normalized sum of their outward
      normals (Drake's choice on edges and corners; inside ties Drake picks one face).

    Args:
        size: Full widths along ``O``'s x, y, z, shape ``(3,)``, each finite and > 0.

    Raises:
        ValueError: naming ``size`` if it is not shape ``(3,)`` with entries finite and > 0.
    """

    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        """Validates ``size`` and stores it as a tuple of three floats."""
        try:
            size = np.asarray(self.size, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(
                f"BoxObstacle: size must be 3 real numbers; got {self.size!r}"
            ) from error
        if size.shape != (3,):
            raise ValueError(f"BoxObstacle: size must have shape (3,); got {size.shape}")
        if not (np.all(np.isfinite(size)) and np.all(size > 0.0)):
            raise ValueError(f"BoxObstacle: size entries must be finite and > 0; got {size}")
        object.__setattr__(self, "size", tuple(float(v) for v in size))

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        return self._local(p_OQ, np.asarray(self.size))

    def _parameters(self) -> tuple:
        return (np.asarray(self.size),)

    def _rate_parameters(self) -> tuple:
        return (np.asarray(self.size),)

    def _bounding_boxes(self) -> tuple:
        """The box itself (exact outside)."""
        half = 0.5 * np.asarray(self.size)
        return ((-half, half, 0.0),)

    @staticmethod
    def _local(p_OQ: np.ndarray, size: np.ndarray) -> ObstacleDistance:
        half = 0.5 * size  # (3,), or (K, 3): one box per point
        s = _sign(p_OQ)
        e = np.abs(p_OQ) - half
        out_axes = e > 0.0
        e_max = e.max(axis=1)
        outside = e_max > 0.0  # some e_i > 0

        # Outside: d = q − clamp(q, −h, h), nonzero only on the axes outside their slab.
        d = np.where(out_axes, s * e, 0.0)
        n = _norm(d)
        # Fallback (only for a denormal distance): the average of the outside faces' normals.
        # Inside (d = 0) that average is 0, as is g_out; formed only when needed.
        all_outside = bool(outside.all())
        if bool((outside & (n < DEGENERATE_DISTANCE)).any()):
            avg_out = s * out_axes
            avg_out = avg_out / np.maximum(_norm(avg_out), 1.0)[:, None]
            g_out = _unit(d, n, avg_out)
        else:
            g_out = _unit(d, n, 0.0)

        if all_outside:  # (the common case: the inside branch is not needed)
            phi, grad, c = n, g_out, _safe_inverse(n)
        else:
            # Inside: the nearest face(s) maximize e.
            active = e == e_max[:, None]
            g_in = s * active / np.sqrt(active.sum(axis=1))[:, None]
            phi = np.where(outside, n, e_max)
            grad = np.where(outside[:, None], g_out, g_in)
            c = np.where(outside, _safe_inverse(n), 0.0)
        # Outside: (M − ggᵀ)/phi: 0 on faces (g = ±e_i exactly), distance-to-line on
        # edges, distance-to-point at corners. Inside M = 0 and g_out = 0, so the same
        # expression with the factor 0 gives the inside Hessian 0 (no boolean indexing).
        hess = out_axes[:, :, None] * _EYE - _outer(g_out, g_out)
        hess *= c[:, None, None]
        return ObstacleDistance(phi, grad, hess)

    @staticmethod
    def _rates(q, v, size):
        """See :meth:`Obstacle._rates`; the regions and values of :meth:`_local`.

        ``size`` is ``(3, M)`` (a box per point). Outside ``vᵀ hess v = (Σ_{e_i > 0} v_i²
        − (g·v)²)/phi``; inside 0. Computed on ``(3, M)`` arrays (all axes per call).
        """
        s = _sign(q)
        e = np.abs(q) - 0.5 * size
        out_axes = e > 0.0
        e_max = e.max(axis=0)
        outside = e_max > 0.0  # some e_i > 0
        d = np.where(out_axes, s * e, 0.0)
        n = np.hypot(np.hypot(d[0], d[1]), d[2])
        ok = n >= DEGENERATE_DISTANCE
        if bool((outside & ~ok).any()):  # the denormal fallback: average outside normal
            avg = s * out_axes
            avg = avg / np.maximum(np.hypot(np.hypot(avg[0], avg[1]), avg[2]), 1.0)
            g_out = np.where(ok, d / np.where(ok, n, 1.0), avg)
        else:
            g_out = np.divide(d, n, out=np.zeros(d.shape), where=ok)
        g_v = np.einsum("im,im->m", g_out, v)
        v2_out = np.einsum("im,im->m", out_axes * v, v)
        if bool(outside.all()):  # (the common case: the inside branch is not needed)
            return n, g_out, (v2_out - g_v * g_v) * _safe_inverse(n)
        active = e == e_max
        g = np.where(outside, g_out, s * active / np.sqrt(active.sum(axis=0)))
        c = np.where(outside, _safe_inverse(n), 0.0)
        return np.where(outside, n, e_max), g, (v2_out - g_v * g_v) * c


@dataclass(frozen=True)
class HalfSpaceObstacle(Obstacle):
    """The half-space ``z <= 0`` of ``O`` (Drake ``HalfSpace``): ``phi = z``.

    ``grad = e_z`` of ``O`` and ``hess = 0`` everywhere (one linear region).
    """

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        return self._local(p_OQ)

    def _bounding_boxes(self) -> tuple:
        """The half-space itself, ``z ≤ 0`` (exact outside)."""
        return ((np.full(3, -np.inf), np.array([np.inf, np.inf, 0.0]), 0.0),)

    @staticmethod
    def _local(p_OQ: np.ndarray) -> ObstacleDistance:
        K = p_OQ.shape[0]
        return ObstacleDistance(p_OQ[:, 2].copy(), np.tile(_E_Z, (K, 1)), np.zeros((K, 3, 3)))

    @staticmethod
    def _rates(q, v):
        """See :meth:`Obstacle._rates`: linear, no curvature."""
        g = np.zeros(np.shape(q))
        g[2] = 1.0
        return q[2].copy(), g, np.zeros(np.shape(q[2]))


def from_drake_shape(shape: Any) -> Obstacle:
    """Maps a ``pydrake.geometry`` shape to the matching obstacle.

    Imports pydrake lazily. ``Sphere → SphereObstacle``, ``Capsule → CapsuleObstacle``,
    ``Cylinder → CylinderObstacle``, ``Box → BoxObstacle``, ``HalfSpace →
    HalfSpaceObstacle``; the obstacle's frame ``O`` is the shape's geometry frame, so
    pose it with the geometry's ``X_WG``.

    Args:
        shape: A ``pydrake.geometry.Shape`` instance.

    Returns:
        The obstacle with the same parameters.

    Raises:
        ValueError: naming the type if it is not one of ``SUPPORTED_DRAKE_SHAPES``
            (listed in the message), or if its parameters are invalid here (e.g. a
            ``Sphere`` of radius 0, which Drake allows).
    """
    from pydrake.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere

    if isinstance(shape, Sphere):
        return SphereObstacle(shape.radius())
    if isinstance(shape, Capsule):
        return CapsuleObstacle(shape.radius(), shape.length())
    if isinstance(shape, Cylinder):
        return CylinderObstacle(shape.radius(), shape.length())
    if isinstance(shape, Box):
        return BoxObstacle(tuple(shape.size()))
    if isinstance(shape, HalfSpace):
        return HalfSpaceObstacle()
    raise ValueError(
        f"from_drake_shape: unsupported shape type {type(shape).__name__}; "
        f"supported: {', '.join(SUPPORTED_DRAKE_SHAPES)}"
    )


__all__ = [
    "DEGENERATE_DISTANCE",
    "ROTATION_TOLERANCE",
    "SUPPORTED_DRAKE_SHAPES",
    "BoxObstacle",
    "CapsuleObstacle",
    "CylinderObstacle",
    "HalfSpaceObstacle",
    "Obstacle",
    "ObstacleDistance",
    "SphereObstacle",
    "from_drake_shape",
]
