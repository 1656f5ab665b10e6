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
"""

from __future__ import annotations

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
    if not np.all(np.isfinite(points)):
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
    ok = n >= DEGENERATE_DISTANCE
    return np.where(ok, 1.0 / np.where(ok, n, 1.0), 0.0)


def _unit(d: np.ndarray, n: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``d/n`` row-wise, or ``fallback`` where ``n < DEGENERATE_DISTANCE``."""
    ok = (n >= DEGENERATE_DISTANCE)[:, None]
    return np.where(ok, d / np.where(ok, n[:, None], 1.0), fallback)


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
        n = _norm(p_OQ)
        grad = _unit(p_OQ, n, _E_X)
        return ObstacleDistance(
            n - self.radius, grad, _distance_to_point_hessian(grad, _safe_inverse(n))
        )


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
        half = 0.5 * self.length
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
        return ObstacleDistance(n - self.radius, grad, hess)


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
        r, half = self.radius, 0.5 * self.length
        K = p_OQ.shape[0]
        x, y, z = p_OQ[:, 0], p_OQ[:, 1], p_OQ[:, 2]
        rho = np.hypot(x, y)
        inv_rho = _safe_inverse(rho)
        on_axis = rho < DEGENERATE_DISTANCE
        zeros = np.zeros(K)
        # Unit radial and tangential directions (fallback r̂ = +x, t̂ = +y on the axis).
        r_hat = np.stack([np.where(on_axis, 1.0, x * inv_rho), y * inv_rho, zeros], axis=1)
        t_hat = np.stack([-r_hat[:, 1], r_hat[:, 0], zeros], axis=1)
        sigma = _sign(z)
        cap_normal = np.stack([zeros, zeros, sigma], axis=1)
        u = rho - r  # > 0 outside the infinite cylinder
        w = np.abs(z) - half  # > 0 outside the slab between the caps

        radial = (u > 0.0) & (w <= 0.0)
        cap = (w > 0.0) & (u <= 0.0)
        rim = (u > 0.0) & (w > 0.0)
        inside = (u <= 0.0) & (w <= 0.0)
        wall = radial | (inside & (u > w))  # nearest feature: the curved wall
        cap_face = cap | (inside & (u < w))  # nearest feature: a flat cap

        phi = np.where(rim, np.hypot(u, w), np.maximum(u, w))
        # Rim: distance to the circle {ρ = r, z = σL/2}; phi > 0 there.
        rim_d = u[:, None] * r_hat + w[:, None] * cap_normal
        rim_grad = _unit(rim_d, phi, (r_hat + cap_normal) / np.sqrt(2.0))
        grad = np.select(
            [wall[:, None], cap_face[:, None], rim[:, None]],
            [r_hat, cap_normal, rim_grad],
            default=(r_hat + cap_normal) / np.sqrt(2.0),  # the inside tie
        )

        hess = np.zeros((K, 3, 3))
        t_outer = _outer(t_hat, t_hat)
        # Wall (inside or out): phi = ρ − r, Hessian of ρ = t̂t̂ᵀ/ρ (0 on the axis).
        hess[wall] = t_outer[wall] * inv_rho[wall, None, None]
        # Rim: ∇(d/‖d‖) with d = q − c(q), ∂d/∂q = I − (r/ρ) t̂t̂ᵀ and (I − ggᵀ) t̂ = t̂.
        g = grad[rim]
        rim_hess = _EYE - _outer(g, g) - (r * inv_rho[rim])[:, None, None] * t_outer[rim]
        hess[rim] = rim_hess * _safe_inverse(phi[rim])[:, None, None]
        # Cap faces and exact inside ties (u = w, where the Hessian is undefined): 0.
        return ObstacleDistance(phi, grad, hess)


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
        half = 0.5 * np.asarray(self.size)
        s = _sign(p_OQ)
        e = np.abs(p_OQ) - half
        out_axes = e > 0.0
        outside = np.any(out_axes, axis=1)

        # Outside: d = q − clamp(q, −h, h), nonzero only on the axes outside their slab.
        d = np.where(out_axes, s * e, 0.0)
        n = _norm(d)
        # Fallback (only for a denormal distance): the average of the outside faces' normals.
        avg_out = s * out_axes
        avg_out = avg_out / np.maximum(_norm(avg_out), 1.0)[:, None]
        g_out = _unit(d, n, avg_out)

        # Inside: the nearest face(s) maximize e.
        e_max = np.max(e, axis=1)
        active = e == e_max[:, None]
        g_in = s * active / np.sqrt(np.sum(active, axis=1))[:, None]

        phi = np.where(outside, n, e_max)
        grad = np.where(outside[:, None], g_out, g_in)
        hess = np.zeros((p_OQ.shape[0], 3, 3))
        # (M − ggᵀ)/phi: 0 on faces (g = ±e_i exactly), distance-to-line on edges,
        # distance-to-point at corners.
        M = out_axes[:, :, None] * _EYE
        g = g_out[outside]
        hess[outside] = (M[outside] - _outer(g, g)) * _safe_inverse(n[outside])[:, None, None]
        return ObstacleDistance(phi, grad, hess)


@dataclass(frozen=True)
class HalfSpaceObstacle(Obstacle):
    """The half-space ``z <= 0`` of ``O`` (Drake ``HalfSpace``): ``phi = z``.

    ``grad = e_z`` of ``O`` and ``hess = 0`` everywhere (one linear region).
    """

    def distance_local(self, p_OQ: np.ndarray) -> ObstacleDistance:
        """See :meth:`Obstacle.distance_local`."""
        K = p_OQ.shape[0]
        return ObstacleDistance(p_OQ[:, 2].copy(), np.tile(_E_Z, (K, 1)), np.zeros((K, 3, 3)))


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
