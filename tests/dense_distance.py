"""Brute-force signed distances between primitives: the slow, independent reference.

For checking :mod:`rmp_drake.geometry.shape_distance` (tests, ``sims/check_clearance.py``),
never for production use. It shares no code with that module's algorithms: it samples
instead of iterating, and it writes the support functions of the *full* shapes afresh.
Two one-sided estimates of ``φ(A, B)`` (Drake's signed distance: the distance when
disjoint, minus the penetration depth when overlapping):

- :func:`surface_upper`: ``min sd_B(x)`` over dense samples ``x`` of the surface of ``A``,
  with ``sd_B`` the closed-form point signed distance of
  :mod:`rmp_drake.geometry.shapes`. Every sample gives an upper bound
  (``φ(A, B) <= sd_B(x)`` for every ``x ∈ A``: a penetration is at least as deep as any
  point's); for disjoint solids the minimum over ``∂A`` *is* ``φ``, so the estimate
  converges to it from above. Not meaningful for penetration (it gives the depth of the
  deepest boundary point, not the separating translation).
- :func:`direction_lower`: ``max −(h_A(n) + h_B(−n))`` over dense unit directions ``n``
  (``h`` the support functions). Every direction gives a lower bound; the maximum over
  the sphere *is* ``φ``, inside and outside, so this converges from below.

Both start from a dense grid and refine the best few candidates by zooming grids
(parameters on the surface patches; tangent-plane offsets of the direction). Vectorized
over ``M`` poses of one pair of primitives.
"""

from __future__ import annotations

import math

import numpy as np

from rmp_drake.geometry.shape_distance import (
    CAPSULE,
    CYLINDER,
    SPHERE,
    Primitive,
)
from rmp_drake.geometry.shapes import (
    BoxObstacle,
    CapsuleObstacle,
    CylinderObstacle,
    Obstacle,
    SphereObstacle,
)

__all__ = ["direction_lower", "obstacle_of", "surface_patches", "surface_points", "surface_upper"]

_TAU = 2.0 * math.pi


def obstacle_of(primitive: Primitive) -> Obstacle:
    """The :mod:`~rmp_drake.geometry.shapes` shape of a primitive (its point distance)."""
    if primitive.kind == SPHERE:
        return SphereObstacle(primitive.radius)
    if primitive.kind == CAPSULE:
        return CapsuleObstacle(primitive.radius, primitive.length)
    if primitive.kind == CYLINDER:
        return CylinderObstacle(primitive.radius, primitive.length)
    return BoxObstacle(primitive.size)


#: The cube map of the unit sphere: face (axis, sign), with the two other axes as (u, v).
_CUBE_FACES = [(axis, sign) for axis in range(3) for sign in (1.0, -1.0)]


def surface_patches(
    primitive: Primitive,
) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    """The surface of a primitive as parameter rectangles ``(name, (u0, u1), (v0, v1))``.

    :func:`surface_points` maps ``(u, v)`` of a patch to a point in the primitive's frame.
    No chart is singular (no poles): round surfaces use the cube map of the sphere
    (``"cube<axis><sign>"``, ``u, v ∈ [−1, 1]``; a capsule's caps keep the half of each
    side face on their side), the cylinder's side its angle ``u`` and height ``v``, its
    disks Cartesian coordinates clamped radially to the rim, a box its faces.
    """
    r, L = primitive.radius, primitive.length
    if primitive.kind == SPHERE:
        return [
            (f"cube{a}{'+' if s > 0 else '-'}", (-1.0, 1.0), (-1.0, 1.0)) for a, s in _CUBE_FACES
        ]
    if primitive.kind == CAPSULE:
        patches = [("side", (0.0, _TAU), (-L / 2, L / 2))]
        for cap in ("+", "-"):
            sign = 1.0 if cap == "+" else -1.0
            for a, s in _CUBE_FACES:
                if a == 2 and s != sign:
                    continue
                # Side faces: v is the z coordinate of the cube point; keep z on the cap's side.
                v = (-1.0, 1.0) if a == 2 else ((0.0, 1.0) if sign > 0 else (-1.0, 0.0))
                patches.append((f"cap{cap}cube{a}{'+' if s > 0 else '-'}", (-1.0, 1.0), v))
        return patches
    if primitive.kind == CYLINDER:
        return [
            ("side", (0.0, _TAU), (-L / 2, L / 2)),
            ("disk+", (-r, r), (-r, r)),
            ("disk-", (-r, r), (-r, r)),
        ]
    hx, hy, hz = (0.5 * s for s in primitive.size)
    return [
        ("x+", (-hy, hy), (-hz, hz)),
        ("x-", (-hy, hy), (-hz, hz)),
        ("y+", (-hx, hx), (-hz, hz)),
        ("y-", (-hx, hx), (-hz, hz)),
        ("z+", (-hx, hx), (-hy, hy)),
        ("z-", (-hx, hx), (-hy, hy)),
    ]


def _cube(name: str, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit vectors of the cube-map face ``"cube<axis><sign>"`` at ``(u, v)``."""
    axis, sign = int(name[4]), 1.0 if name[5] == "+" else -1.0
    others = [i for i in range(3) if i != axis]
    out = np.empty(u.shape + (3,))
    out[..., axis] = sign
    out[..., others[0]] = u
    out[..., others[1]] = v
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def surface_points(primitive: Primitive, patch: str, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Points ``(..., 3)`` of a surface patch (see :func:`surface_patches`) in the frame ``G``."""
    r, L = primitive.radius, primitive.length
    u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
    if patch.startswith("cube"):
        return r * _cube(patch, u, v)
    if patch.startswith("cap"):
        centre = np.array([0.0, 0.0, (L / 2) if patch[3] == "+" else (-L / 2)])
        return centre + r * _cube(patch[4:], u, v)
    if patch == "side":
        return np.stack([r * np.cos(u), r * np.sin(u), v], -1)
    if patch in ("disk+", "disk-"):
        rho = np.hypot(u, v)
        scale = np.minimum(1.0, np.divide(r, rho, out=np.ones_like(rho), where=rho > 0))
        z = np.full(u.shape, (L / 2) if patch == "disk+" else (-L / 2))
        return np.stack([u * scale, v * scale, z], -1)
    half = 0.5 * np.asarray(primitive.size)
    axis, sign = "xyz".index(patch[0]), 1.0 if patch[1] == "+" else -1.0
    others = [i for i in range(3) if i != axis]
    out = np.empty(u.shape + (3,))
    out[..., axis] = sign * half[axis]
    out[..., others[0]] = u
    out[..., others[1]] = v
    return out


def _grid(lo: float, hi: float, spacing: float) -> np.ndarray:
    count = max(8, int(math.ceil((hi - lo) / spacing)) + 1)
    return np.linspace(lo, hi, count)


def _point_distance(obstacle: Obstacle, x_W: np.ndarray, R: np.ndarray, p: np.ndarray):
    """``sd`` of points ``x_W (M, S, 3)`` to the obstacle posed at ``(R (M,3,3), p (M,3))``."""
    local = np.einsum("mji,msj->msi", R, x_W - p[:, None, :])
    M, S = local.shape[:2]
    return obstacle.distance_local(local.reshape(M * S, 3)).phi.reshape(M, S)


def surface_upper(
    A: Primitive,
    R_WA: np.ndarray,
    p_WA: np.ndarray,
    B: Primitive,
    R_WB: np.ndarray,
    p_WB: np.ndarray,
    *,
    spacing: float = 0.004,
    keep: int = 4,
    levels: int = 10,
) -> np.ndarray:
    """``min sd_B(x)`` over samples of ``∂A`` (an upper bound on ``φ``; see the module doc).

    Args:
        A, B: The primitives; ``R_WA (M, 3, 3)``, ``p_WA (M, 3)``, ``R_WB``, ``p_WB``: ``M``
            poses of each.
        spacing: Grid spacing of the first pass (m on flat patches; angles scaled by the
            radius).
        keep: Candidates refined per pose: the best sample of each of the ``keep`` best
            patches, and the ``keep`` best samples.
        levels: Zoom levels (a 7 × 7 window around the best point, halved unless that
            point is on the window's border).

    Returns:
        ``(M,)`` estimates.
    """
    obstacle = obstacle_of(B)
    patches = surface_patches(A)
    M = p_WA.shape[0]
    values, params = [], []
    for k, (name, (u0, u1), (v0, v1)) in enumerate(patches):
        # Parameter spacing: angles and cube-map coordinates are scaled by the radius.
        su = spacing / A.radius if name.startswith(("cube", "cap", "side")) else spacing
        sv = spacing / A.radius if name.startswith(("cube", "cap")) else spacing
        us, vs = _grid(u0, u1, su), _grid(v0, v1, sv)
        U, V = (g.ravel() for g in np.meshgrid(us, vs, indexing="ij"))
        pts = surface_points(A, name, U, V)
        x_W = p_WA[:, None, :] + np.einsum("mij,sj->msi", R_WA, pts)
        values.append(_point_distance(obstacle, x_W, R_WB, p_WB))
        du, dv = us[1] - us[0], vs[1] - vs[0]
        params.append(
            np.stack([np.full(U.size, k), U, V, np.full(U.size, du), np.full(U.size, dv)], 1)
        )
    values = np.concatenate(values, axis=1)  # (M, S)
    params = np.concatenate(params, axis=0)  # (S, 5): patch, u, v, du, dv
    best = values.min(axis=1)
    # Refine the best sample of each of the ``keep`` best patches (distinct patches: a
    # minimum on a seam is then approached from both sides) ...
    patch_of = params[:, 0].astype(int)
    per_patch = np.full((M, len(patches)), np.inf)
    arg_patch = np.zeros((M, len(patches)), dtype=int)
    for k in range(len(patches)):
        cols = np.flatnonzero(patch_of == k)
        j = values[:, cols].argmin(axis=1)
        arg_patch[:, k] = cols[j]
        per_patch[:, k] = values[np.arange(M), cols[j]]
    pick = np.argsort(per_patch, axis=1)[:, : min(keep, len(patches))]
    # ... and the ``keep`` best samples overall (other basins of a curved patch).
    order = np.concatenate(
        [np.take_along_axis(arg_patch, pick, axis=1), np.argsort(values, axis=1)[:, :keep]],
        axis=1,
    )
    offsets = np.linspace(-1.0, 1.0, 7)
    OU, OV = (o.ravel() for o in np.meshgrid(offsets, offsets, indexing="ij"))
    border = (np.abs(OU) == 1.0) | (np.abs(OV) == 1.0)
    for c in range(order.shape[1]):
        start = params[order[:, c]]  # (M, 5)
        patch = start[:, 0].astype(int)
        u, v, du, dv = start[:, 1], start[:, 2], start[:, 3], start[:, 4]
        for _ in range(levels):
            cand_u = u[:, None] + du[:, None] * OU
            cand_v = v[:, None] + dv[:, None] * OV
            f = np.full(cand_u.shape, np.inf)
            free_u, free_v = cand_u.copy(), cand_v.copy()
            for k, (name, (u0, u1), (v0, v1)) in enumerate(patches):
                rows = np.flatnonzero(patch == k)
                if rows.size == 0:
                    continue
                cu, cv = cand_u[rows], cand_v[rows]
                if name != "side":  # (the side's angle is periodic)
                    cu = np.clip(cu, u0, u1)
                cv = np.clip(cv, v0, v1)
                if name.startswith("disk"):  # keep the parameters of the clamped point
                    rho = np.hypot(cu, cv)
                    scale = np.minimum(
                        1.0, np.divide(A.radius, rho, out=np.ones_like(rho), where=rho > 0)
                    )
                    cu, cv = cu * scale, cv * scale
                pts = surface_points(A, name, cu, cv)  # (m, 81, 3)
                x_W = p_WA[rows, None, :] + np.einsum("mij,msj->msi", R_WA[rows], pts)
                f[rows] = _point_distance(obstacle, x_W, R_WB[rows], p_WB[rows])
                cand_u[rows], cand_v[rows] = cu, cv
            j = f.argmin(axis=1)
            rows = np.arange(M)
            best = np.minimum(best, f[rows, j])
            u, v = cand_u[rows, j], cand_v[rows, j]
            # Walk while the best point is on the window's border (a long valley) and was
            # not moved onto the patch's edge, else zoom in.
            clipped = (cand_u[rows, j] != free_u[rows, j]) | (cand_v[rows, j] != free_v[rows, j])
            shrink = np.where(border[j] & ~clipped, 1.0, 0.5)
            du, dv = du * shrink, dv * shrink
    return best


def _support_value(A: Primitive, R: np.ndarray, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``h_A(n) = max_{x ∈ A} n·x`` of the full shape, for ``n (M, S, 3)`` unit vectors."""
    local = np.einsum("mji,msj->msi", R, n)  # n in A's frame
    value = np.einsum("msi,mi->ms", n, p)
    if A.kind == SPHERE:
        return value + A.radius
    if A.kind == CAPSULE:
        return value + 0.5 * A.length * np.abs(local[..., 2]) + A.radius
    if A.kind == CYLINDER:
        lateral = np.sqrt(np.maximum(0.0, 1.0 - local[..., 2] ** 2))
        return value + 0.5 * A.length * np.abs(local[..., 2]) + A.radius * lateral
    return value + np.abs(local) @ (0.5 * np.asarray(A.size))


def _fibonacci(count: int) -> np.ndarray:
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    t = math.pi * (3.0 - math.sqrt(5.0)) * k
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(t), s * np.sin(t), z], axis=1)


def _zoom(f, start: np.ndarray, step: np.ndarray, chart, dims: int, levels: int, width: int):
    """Grid search for ``max f`` around ``start`` in a chart; the window shrinks 2× per level.

    ``chart(x, offsets)`` maps the current points ``x`` and offsets ``(M, K, dims)`` to unit
    directions ``(M, K, 3)`` and the points' new parameters ``(M, K, ...)``.
    """
    d = dims
    axis = np.linspace(-1.0, 1.0, width)
    offsets = np.stack([g.ravel() for g in np.meshgrid(*[axis] * d, indexing="ij")], axis=1)
    M = start.shape[0]
    rows = np.arange(M)
    best = np.full(M, -np.inf)
    x = start
    for _ in range(levels):
        n, params = chart(x, offsets * step[:, None, None])
        values = f(n)
        j = values.argmax(axis=1)
        best = np.maximum(best, values[rows, j])
        x = params[rows, j]
        step = step / 2.0
    return best


def direction_lower(
    A: Primitive,
    R_WA: np.ndarray,
    p_WA: np.ndarray,
    B: Primitive,
    R_WB: np.ndarray,
    p_WB: np.ndarray,
    *,
    directions: int = 4000,
    ridge_samples: int = 720,
    keep: int = 4,
    levels: int = 40,
) -> np.ndarray:
    """``max −(h_A(n) + h_B(−n))`` over unit directions (a lower bound on ``φ``).

    The function is smooth on the sphere except on the great circles orthogonal to the
    shapes' frame axes and at their axes, so three families of candidates are searched:
    the axes and their cross products, each such great circle (dense, then zoomed along
    it), and the sphere (a Fibonacci grid, then zoomed in the tangent plane).

    Args:
        A, B: The primitives, with ``M`` poses each (as :func:`surface_upper`).
        directions: Size of the Fibonacci grid.
        ridge_samples: Samples per great circle.
        keep: Candidates refined per family and pose.
        levels: Zoom levels (the window halves per level).

    Returns:
        ``(M,)`` estimates.
    """
    M = p_WA.shape[0]

    def f(n: np.ndarray) -> np.ndarray:
        return -_support_value(A, R_WA, p_WA, n) - _support_value(B, R_WB, p_WB, -n)

    frame_axes = [R_WA[:, :, i] for i in range(3)] + [R_WB[:, :, i] for i in range(3)]
    # Axes and cross products.
    cands = list(frame_axes)
    for i in range(3):
        for j in range(3, 6):
            c = np.cross(frame_axes[i], frame_axes[j])
            norm = np.linalg.norm(c, axis=1, keepdims=True)
            cands.append(np.where(norm > 1e-12, c / np.maximum(norm, 1e-300), frame_axes[0]))
    cands = np.stack(cands, axis=1)
    best = f(np.concatenate([cands, -cands], axis=1)).max(axis=1)
    # Great circles orthogonal to each axis.
    angles = np.linspace(0.0, 2.0 * math.pi, ridge_samples, endpoint=False)
    for a in frame_axes:
        helper = np.where(np.abs(a[:, :1]) < 0.6, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        e1 = np.cross(a, helper)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(a, e1)

        def circle(t, offsets, e1=e1, e2=e2):
            tt = t[:, None, :] + offsets  # (M, K, 1)
            n = np.cos(tt) * e1[:, None, :] + np.sin(tt) * e2[:, None, :]
            return n, tt

        n, _ = circle(np.zeros((M, 1)), angles[None, :, None])
        values = f(n)
        best = np.maximum(best, values.max(axis=1))
        for c in np.argsort(-values, axis=1)[:, :keep].T:
            step = np.full(M, 2.0 * math.pi / ridge_samples)
            best = np.maximum(best, _zoom(f, angles[c][:, None], step, circle, 1, levels, 9))
    # The whole sphere.
    grid = np.broadcast_to(_fibonacci(directions), (M, directions, 3))
    values = f(grid)
    best = np.maximum(best, values.max(axis=1))

    def tangent(x, offsets):
        # x: (M, 3) unit directions; offsets (M, K, 2) in its tangent plane.
        helper = np.where(np.abs(x[:, :1]) < 0.6, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        t1 = np.cross(x, helper)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = np.cross(x, t1)
        n = x[:, None, :] + offsets[..., :1] * t1[:, None] + offsets[..., 1:] * t2[:, None]
        n /= np.linalg.norm(n, axis=2, keepdims=True)
        return n, n

    rows = np.arange(M)
    for c in np.argsort(-values, axis=1)[:, :keep].T:
        step = np.full(M, 2.0 * math.sqrt(4.0 * math.pi / directions))
        best = np.maximum(best, _zoom(f, grid[rows, c], step, tangent, 2, levels, 7))
    return best
