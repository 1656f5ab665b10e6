"""Distances between convex *cores* from their support mappings: GJK, separating axes, directions.

A core is ``box(h) ⊕ disk(ρ)`` in its frame ``G`` (half-extents ``h`` along ``G``'s axes, a
disk of radius ``ρ`` in ``G``'s xy-plane): the primitives of
:mod:`rmp_drake.geometry.shape_distance` without their dilating ball. Its support function
is ``h(n) = n·p_WG + Σ_i h_i |n_i| + ρ |n_xy|`` (``n`` in ``G``). For ``D = A − B``:

- :func:`gjk_cores`: GJK with the duality-gap certificate (``U = |v|``, an achieved
  distance; ``L = max v·w/|v|``, a separating plane), for disjoint cores;
- :func:`core_penetration`: ``max_n −h_D(n)`` for overlapping ones: the separating-axis
  theorem (exact for polytope cores), else a search over the directions where the
  maximum can lie. Every direction gives a certified lower bound on the signed distance.

Pure numpy, vectorized over the rows (pairs).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = [
    "TOUCH_DISTANCE",
    "core_penetration",
    "core_support",
    "core_support_value",
    "gjk_cores",
]

#: Cores closer than this (m) are treated as touching or overlapping, and their depth is
#: computed by the separating-axis / direction search (which then returns ``<= 0``).
TOUCH_DISTANCE = 1e-10

_EYE = np.eye(3)
#: Barycentric coordinates down to this (relative) count as inside a face of the simplex.
_BARYCENTRIC_SLACK = 1e-12
#: Relative determinant below which a simplex face is degenerate (skipped).
_DEGENERATE = 1e-14
#: GJK iterations without a smaller gap after which a pair stops (see :func:`gjk_cores`).
_STALL = 4


# ---------------------------------------------------------------------------------------
# Support mappings of the cores.


def _to_local(R: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``R_WGᵀ n`` row-wise: ``(M, 3, 3)``, ``(M, 3)`` → ``(M, 3)``."""
    return np.einsum("mji,mj->mi", R, n)


def _to_world(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``R_WG x`` row-wise."""
    return np.einsum("mij,mj->mi", R, x)


def core_support(
    R_WG: np.ndarray, p_WG: np.ndarray, h: np.ndarray, rho: np.ndarray, n_W: np.ndarray
) -> np.ndarray:
    """A point of each core farthest along ``n_W`` (a support point), in world.

    Args:
        R_WG: ``(M, 3, 3)`` rotations.
        p_WG: ``(M, 3)`` origins.
        h: ``(M, 3)`` core half-extents.
        rho: ``(M,)`` core disk radii.
        n_W: ``(M, 3)`` directions (any length; a zero direction gives some core point).

    Returns:
        ``(M, 3)`` points ``s`` with ``n·s = max_{x ∈ core} n·x``.
    """
    n = _to_local(R_WG, n_W)
    s = h * np.where(n >= 0.0, 1.0, -1.0)
    nxy = np.hypot(n[:, 0], n[:, 1])
    scale = np.divide(rho, nxy, out=np.zeros_like(nxy), where=nxy > 0.0)
    s[:, 0] += scale * n[:, 0]
    s[:, 1] += scale * n[:, 1]
    return p_WG + _to_world(R_WG, s)


def core_support_value(
    R_WG: np.ndarray, p_WG: np.ndarray, h: np.ndarray, rho: np.ndarray, n_W: np.ndarray
) -> np.ndarray:
    """The support function ``max_{x ∈ core} n·x`` per row (arguments of :func:`core_support`).

    ``n_W`` may carry extra leading axes: ``(..., M, 3)``.
    """
    n = np.einsum("mji,...mj->...mi", R_WG, n_W)
    return (
        np.einsum("...mi,mi->...m", n_W, p_WG)
        + np.einsum("...mi,mi->...m", np.abs(n), h)
        + rho * np.hypot(n[..., 0], n[..., 1])
    )


# ---------------------------------------------------------------------------------------
# GJK on the cores.

#: Every non-empty subset of the four simplex slots, as (size, slots padded with slot 0).
_SUBSETS = [s for m in (1, 2, 3, 4) for s in itertools.combinations(range(4), m)]
_SUBSET_SLOTS = np.array([list(s) + [s[0]] * (4 - len(s)) for s in _SUBSETS])
_SUBSET_SIZE = np.array([len(s) for s in _SUBSETS])
_SUBSET_MAX = np.array([max(s) for s in _SUBSETS])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _closest_on_simplex(W: np.ndarray, k: np.ndarray):
    """Point of ``conv(W[:, :k])`` nearest the origin, and the smallest subset holding it.

    Every subset of the (up to 4) points is tried: the origin's projection on its affine
    hull, kept when its barycentric coordinates are >= 0 (up to
    :data:`_BARYCENTRIC_SLACK`); the nearest kept candidate is the answer (the nearest
    point of a polytope lies in the relative interior of one of its faces, and every
    kept candidate is a point of the hull).

    Returns:
        ``(v (M, 3), W_new (M, 4, 3), k_new (M,), inside (M,))``; ``inside``: the origin
        lies in a non-degenerate tetrahedron (``v = 0``).
    """
    M = W.shape[0]
    best = np.full(M, np.inf)
    best_v = np.zeros((M, 3))
    best_s = np.zeros(M, dtype=np.int64)
    slack = _BARYCENTRIC_SLACK
    for index, subset in enumerate(_SUBSETS):
        usable = _SUBSET_MAX[index] < k
        if not usable.any():
            continue
        P = [W[:, i] for i in subset]
        if len(subset) == 1:
            v, ok = P[0], usable
        elif len(subset) == 2:
            e = P[1] - P[0]
            ee = _dot(e, e)
            t = np.divide(-_dot(P[0], e), ee, out=np.zeros(M), where=ee > 0)
            ok = usable & (ee > 0) & (t >= -slack) & (t <= 1 + slack)
            v = P[0] + t[:, None] * e
        elif len(subset) == 3:
            e1, e2 = P[1] - P[0], P[2] - P[0]
            a, b, d = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
            c1, c2 = _dot(P[0], e1), _dot(P[0], e2)
            det = a * d - b * b
            good = det > _DEGENERATE * a * d
            inv = np.divide(1.0, det, out=np.zeros(M), where=good)
            mu1 = (b * c2 - d * c1) * inv
            mu2 = (b * c1 - a * c2) * inv
            ok = usable & good & (mu1 >= -slack) & (mu2 >= -slack) & (mu1 + mu2 <= 1 + slack)
            v = P[0] + mu1[:, None] * e1 + mu2[:, None] * e2
        else:
            e1, e2, e3 = P[1] - P[0], P[2] - P[0], P[3] - P[0]
            c23 = np.cross(e2, e3)
            det = _dot(e1, c23)
            scale = np.sqrt(_dot(e1, e1) * _dot(e2, e2) * _dot(e3, e3))
            good = np.abs(det) > _DEGENERATE * scale
            inv = np.divide(1.0, det, out=np.zeros(M), where=good)
            m0 = -P[0]
            mu1 = _dot(m0, c23) * inv
            mu2 = _dot(e1, np.cross(m0, e3)) * inv
            mu3 = _dot(e1, np.cross(e2, m0)) * inv
            ok = usable & good & (mu1 > 0) & (mu2 > 0) & (mu3 > 0) & (mu1 + mu2 + mu3 < 1)
            v = np.zeros((M, 3))
        norm2 = np.where(ok, _dot(v, v), np.inf)
        better = norm2 < best
        best = np.where(better, norm2, best)
        best_v = np.where(better[:, None], v, best_v)
        best_s = np.where(better, index, best_s)
    slots = _SUBSET_SLOTS[best_s]  # (M, 4)
    W_new = np.take_along_axis(W, slots[:, :, None], axis=1)
    return best_v, W_new, _SUBSET_SIZE[best_s], _SUBSET_SIZE[best_s] == 4


def gjk_cores(R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B, tolerance: float, max_iterations: int):
    """GJK between cores ``A`` and ``B`` (rows; see the module docstring).

    Args:
        R_A, p_A, h_A, rho_A: ``(M, 3, 3)``, ``(M, 3)``, ``(M, 3)``, ``(M,)``: the poses,
            half-extents and disk radii of the first cores; ``R_B`` … ``rho_B``: the
            second ones.
        tolerance: The certified gap (m) at which a pair stops.
        max_iterations: Iteration limit.

    A pair stops when its gap ``U − L`` is within ``tolerance``, when the cores touch,
    or when the gap has not shrunk for :data:`_STALL` iterations (rounding in a nearly
    degenerate simplex; the pair keeps its bounds and is reported uncertified if the
    gap is above ``tolerance``).

    Returns:
        ``(lower, upper, touching, iterations)`` over the rows; ``touching``: the cores
        overlap or are within :data:`TOUCH_DISTANCE` (``lower``/``upper`` are then not
        meaningful and the depth is computed separately).
    """
    M = p_A.shape[0]
    v = p_A - p_B  # a point of D = A − B (the cores contain their origins)
    upper = np.sqrt(_dot(v, v))
    lower = np.full(M, -np.inf)
    W = np.zeros((M, 4, 3))
    k = np.zeros(M, dtype=np.int64)
    touching = upper <= TOUCH_DISTANCE
    iterations = np.zeros(M, dtype=np.int64)
    best_gap = np.full(M, np.inf)
    stall = np.zeros(M, dtype=np.int64)
    active = np.flatnonzero(~touching)
    for _ in range(max_iterations):
        if active.size == 0:
            break
        va = v[active]
        w = core_support(R_A[active], p_A[active], h_A[active], rho_A[active], -va)
        w -= core_support(R_B[active], p_B[active], h_B[active], rho_B[active], va)
        lower[active] = np.maximum(lower[active], _dot(va, w) / np.sqrt(_dot(va, va)))
        iterations[active] += 1
        gap = upper[active] - lower[active]
        converged = gap <= tolerance
        progress = gap < 0.999 * best_gap[active]
        stall[active] = np.where(progress, 0, stall[active] + 1)
        best_gap[active] = np.minimum(best_gap[active], gap)
        stop = converged | (stall[active] >= _STALL)
        Wa = W[active]
        ka = k[active]
        Wa[np.arange(active.size), ka] = w
        v_new, Wa, ka, inside = _closest_on_simplex(Wa, ka + 1)
        norm = np.sqrt(_dot(v_new, v_new))
        step = ~stop
        v[active] = np.where(step[:, None], v_new, va)
        W[active] = np.where(step[:, None, None], Wa, W[active])
        k[active] = np.where(step, ka, k[active])
        upper[active] = np.where(step, np.minimum(upper[active], norm), upper[active])
        hit = step & (inside | (norm <= TOUCH_DISTANCE))
        touching[active[hit]] = True
        active = active[~(stop | hit)]
    return lower, upper, touching, iterations


# ---------------------------------------------------------------------------------------
# Penetration depth of overlapping cores.


def _fibonacci_sphere(count: int) -> np.ndarray:
    """``count`` nearly uniform unit vectors (the Fibonacci lattice), ``(count, 3)``."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_SEARCH_DIRECTIONS = _fibonacci_sphere(128)
#: Samples of a ridge circle, candidates refined per search, refinement levels (the
#: final step is ~1e-9 rad).
_RIDGE_SAMPLES, _KEEP, _LEVELS = 48, 1, 20
_STEPS_1D = np.arange(-3, 4, dtype=float)  # a 7-point window, halved each level
_STEPS_2D = np.arange(-2, 3, dtype=float)  # a 5 × 5 window, halved each level


class _Directional:
    """``f(n) = −h_A(n) − h_B(−n)`` of fixed core pairs, for many directions at once.

    ``−n·(p_A − p_B) − Σ_i h_i |n·a_i| − ρ |n·(a_x, a_y)|`` over both cores' axes ``a_i``,
    with every dot product from one product against the stacked vectors.
    """

    def __init__(self, R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B) -> None:
        # (M, 7, 3): p_A − p_B, then the axes of A and of B.
        self.V = np.concatenate(
            [(p_A - p_B)[:, None, :], np.swapaxes(R_A, 1, 2), np.swapaxes(R_B, 1, 2)], axis=1
        )
        self.h = np.concatenate([h_A, h_B], axis=1)  # (M, 6)
        self.rho_A, self.rho_B = rho_A, rho_B

    def __call__(self, n: np.ndarray) -> np.ndarray:
        c = np.einsum("...mi,mji->...mj", n, self.V)  # (..., M, 7)
        value = -c[..., 0] - np.einsum("...mj,mj->...m", np.abs(c[..., 1:]), self.h)
        value -= self.rho_A * np.hypot(c[..., 1], c[..., 2])
        value -= self.rho_B * np.hypot(c[..., 4], c[..., 5])
        return value


def _candidate_axes(R_A: np.ndarray, R_B: np.ndarray) -> np.ndarray:
    """The separating-axis candidates of two posed boxes: ``(30, M, 3)`` unit vectors.

    The 3 + 3 frame axes and the 9 cross products of an axis of each (a near-zero cross
    product of near-parallel axes is replaced by the first axis of ``A``), both signs.
    """
    axes = [R_A[:, :, i] for i in range(3)] + [R_B[:, :, j] for j in range(3)]
    for i in range(3):
        for j in range(3):
            c = np.cross(R_A[:, :, i], R_B[:, :, j])
            n = np.sqrt(_dot(c, c))
            ok = n > 1e-9
            axes.append(np.where(ok[:, None], c / np.where(ok, n, 1.0)[:, None], R_A[:, :, 0]))
    stack = np.array(axes)
    return np.concatenate([stack, -stack])


def _negative_support(R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B, n):
    """``−h_D(n) = −h_A(n) − h_B(−n)`` for directions ``n`` of shape ``(..., M, 3)``."""
    return -core_support_value(R_A, p_A, h_A, rho_A, n) - core_support_value(
        R_B, p_B, h_B, rho_B, -n
    )


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing the unit rows ``n`` to orthonormal frames."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, helper)
    t1 /= np.sqrt(_dot(t1, t1))[:, None]
    return t1, np.cross(n, t1)


def _search(f, n0: np.ndarray, step: float, dims: int, basis=None) -> np.ndarray:
    """Zooming grid search for ``max f`` from the rows ``n0``; returns the best values.

    ``dims = 1``: along the great circles of the rows of ``basis = (e1, e2)`` (``n0`` given
    as angles); ``dims = 2``: over the sphere, in the tangent plane of the current best.
    Each level evaluates a 7-point (``5 × 5``) window of spacing ``step`` around the best
    point so far and halves ``step``.
    """
    M = n0.shape[0]
    rows = np.arange(M)
    best = np.full(M, -np.inf)
    x = n0
    if dims == 2:
        a, b = (g.ravel() for g in np.meshgrid(_STEPS_2D, _STEPS_2D, indexing="ij"))
    for _ in range(_LEVELS):
        if dims == 1:
            t = x[:, None] + step * _STEPS_1D[None, :]  # (M, 7) angles
            e1, e2 = basis
            cand = np.cos(t).T[:, :, None] * e1 + np.sin(t).T[:, :, None] * e2  # (7, M, 3)
        else:
            t1, t2 = _tangent_basis(x)
            cand = x[None] + step * (a[:, None, None] * t1[None] + b[:, None, None] * t2[None])
            cand /= np.sqrt(_dot(cand, cand))[..., None]
        values = f(cand)  # (7 or 25, M)
        j = values.argmax(axis=0)
        best = np.maximum(best, values[j, rows])
        x = t[rows, j] if dims == 1 else cand[j, rows]
        step *= 0.5
    return best


def core_penetration(R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B):
    """``max_n −h_D(n)`` over candidate directions, for overlapping cores (rows).

    Without a disk the cores are polytopes and the separating-axis candidates are exact.
    With a disk, ``h_D`` is smooth on the sphere except on the great circles orthogonal to
    the generator axes (the frame axes: where a ``|n·a|`` term kinks) and at the disk
    normals; its maximum lies at a crossing of two of those circles or a disk normal (the
    separating-axis candidates), on one circle (a 1-D search along each of the six), or
    in a smooth cell (a 2-D search from the best of a Fibonacci sphere). Every value is
    ``−h_D(n)`` of a unit ``n``: a certified lower bound on ``φ_core``.

    Args:
        R_A … rho_B: The cores, as :func:`gjk_cores` takes them.

    Returns:
        ``(value (M,), exact (M,))``.
    """
    args = (R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B)
    axes = _candidate_axes(R_A, R_B)
    best = _negative_support(*args, axes).max(axis=0)
    exact = (rho_A == 0.0) & (rho_B == 0.0)
    search = np.flatnonzero(~exact)
    if search.size == 0:
        return best, exact
    sub = tuple(a[search] for a in args)
    M = search.size
    rows = np.arange(M)

    f = _Directional(*sub)
    found = best[search]
    # 1-D: along the circle orthogonal to each frame axis.
    t = np.linspace(0.0, 2.0 * math.pi, _RIDGE_SAMPLES, endpoint=False)
    for R in (sub[0], sub[4]):
        for i in range(3):
            e1, e2 = _tangent_basis(R[:, :, i])
            cand = np.cos(t)[:, None, None] * e1 + np.sin(t)[:, None, None] * e2
            values = f(cand)
            found = np.maximum(found, values.max(axis=0))
            for j in np.argsort(-values, axis=0)[:_KEEP]:
                step = 2.0 * math.pi / _RIDGE_SAMPLES / 3.0
                found = np.maximum(found, _search(f, t[j], step, 1, (e1, e2)))
    # 2-D: the smooth cells, from the best directions of a Fibonacci sphere.
    grid = np.broadcast_to(_SEARCH_DIRECTIONS[:, None, :], (len(_SEARCH_DIRECTIONS), M, 3))
    values = f(grid)
    found = np.maximum(found, values.max(axis=0))
    spacing = math.sqrt(4.0 * math.pi / len(_SEARCH_DIRECTIONS))
    for j in np.argsort(-values, axis=0)[:_KEEP]:
        found = np.maximum(found, _search(f, grid[j, rows], spacing / 2.0, 2))
    best[search] = found
    return best, exact
