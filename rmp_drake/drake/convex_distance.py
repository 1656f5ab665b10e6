"""Exact signed distances between convex primitives (sphere, capsule, cylinder, box).

The shapes of Drake's ``Sphere``, ``Capsule``, ``Cylinder`` and ``Box``, each posed in the
world by ``X_WG`` (rotation ``R_WG``, origin ``p_WG``; the shape is centred at ``G``, its
axis is ``G``'s z). For ``M`` pairs at once :func:`signed_distance` returns Drake's signed
distance ``φ(A, B)``: the Euclidean distance when the solids are disjoint, minus the
penetration depth (the length of the smallest translation that separates them) when they
overlap.

Every primitive is a *core* dilated by a ball: ``A = core_A ⊕ ball(r_A)`` with
``core = box(h) ⊕ disk(ρ)`` in ``G`` (half-extents ``h`` along ``G``'s axes, a disk of
radius ``ρ`` in ``G``'s xy-plane)::

    Sphere(r):        h = 0,            ρ = 0,  ball r
    Capsule(r, L):    h = (0, 0, L/2),  ρ = 0,  ball r
    Cylinder(r, L):   h = (0, 0, L/2),  ρ = r,  ball 0
    Box(size):        h = size / 2,     ρ = 0,  ball 0

Since ``A − B = (core_A − core_B) ⊕ ball(r_A + r_B)`` and the signed distance of the origin
to a convex set dilated by a ball drops by the ball's radius (inside and outside),
``φ(A, B) = φ(core_A, core_B) − r_A − r_B`` exactly. The cores have closed-form support
functions ``h(n) = n·p_WG + Σ_i h_i |n_i| + ρ |n_xy|`` (``n`` in ``G``).

Methods, by pair type:

- *sphere–anything*: the closed-form point signed distance of the other shape (the region
  formulas of :mod:`rmp_drake.drake.obstacle_distance`) at the sphere's centre, minus its
  radius: exact, inside and outside;
- *capsule–capsule*: the closed-form distance of the two core segments (clamped closest
  points; two segments never have a positive penetration depth), minus both radii: exact;
- *every other pair* (capsule–box, capsule–cylinder, box–box, box–cylinder,
  cylinder–cylinder): GJK on the cores with the exact support mappings, stopped by its
  duality gap. At every iterate ``v`` (a convex combination of support points of
  ``D = core_A − core_B``, so ``|v|`` is a distance achieved by actual points of the two
  cores) and support point ``w = s_D(−v)``, ``L = max v·w/|v|`` is the separation along a
  plane (a lower bound) and ``U = min |v|`` an upper bound. Iteration stops when
  ``U − L <= tolerance``: the returned value ``L`` is *certified* to lie within
  ``tolerance`` below the true distance, whatever rounding did to the iterates;
- *overlapping cores* (detected by GJK: the origin in a tetrahedron of support points, or
  ``U`` below ``TOUCH_DISTANCE``): without a disk, the cores are polytopes and the
  separating-axis theorem over the 15 candidate axes (face normals of both, cross
  products of their edge directions) gives the penetration depth exactly; with a disk (a
  cylinder), ``max −h_D(n)`` over those axes, a Fibonacci sphere of directions and a
  pattern search. Every direction ``n`` gives ``−h_D(n) <= φ``, so that value is a
  certified *lower* bound on ``φ`` (it never understates a penetration); its accuracy is
  measured in ``tests/test_clearance.py``.

Pure numpy (pydrake only inside :meth:`Primitive.from_drake_shape`), vectorized over the
pairs: one call handles any mix of pair types.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from rmp_drake.drake.obstacle_distance import (
    BoxObstacle,
    CapsuleObstacle,
    CylinderObstacle,
    SphereObstacle,
)

__all__ = [
    "BOX",
    "CAPSULE",
    "CYLINDER",
    "DEFAULT_TOLERANCE",
    "KIND_NAMES",
    "METHOD_NAMES",
    "MAX_ITERATIONS",
    "PairDistance",
    "Primitive",
    "PrimitiveSet",
    "SPHERE",
    "TOUCH_DISTANCE",
    "core_support",
    "core_support_value",
    "local_point_signed_distance",
    "signed_distance",
]

#: Primitive kinds (codes of :attr:`Primitive.kind`).
SPHERE, CAPSULE, CYLINDER, BOX = 0, 1, 2, 3
#: Names of the kinds, by code (Drake's shape class names).
KIND_NAMES: tuple[str, ...] = ("Sphere", "Capsule", "Cylinder", "Box")
#: Methods recorded per pair in :attr:`PairDistance.method`, by code.
METHOD_NAMES: tuple[str, ...] = ("point", "segments", "gjk", "sat", "direction_search")
_POINT, _SEGMENTS, _GJK, _SAT, _SEARCH = range(5)

#: Default certified accuracy of GJK (m): the duality gap ``U − L`` at which it stops.
DEFAULT_TOLERANCE = 1e-8
#: GJK iterations without a smaller gap after which a pair stops (see :func:`_gjk`).
_STALL = 4
#: GJK iterations before giving up (the pair is then flagged ``certified = False`` and
#: reported with its lower bound). Polytope pairs finish in a handful; curved ones
#: converge linearly (tens of iterations to 1e-8 m).
MAX_ITERATIONS = 100
#: Cores closer than this (m) are treated as touching or overlapping, and their depth is
#: computed by the separating-axis / direction search (which then returns ``<= 0``).
TOUCH_DISTANCE = 1e-10

_EYE = np.eye(3)
#: Barycentric coordinates down to this (relative) count as inside a face of the simplex.
_BARYCENTRIC_SLACK = 1e-12
#: Relative determinant below which a simplex face is degenerate (skipped).
_DEGENERATE = 1e-14


def _positive(owner: str, name: str, value: Any) -> float:
    """``value`` as a float, raising ``ValueError`` naming ``name`` unless finite and > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{owner}: {name} must be a real number; got {value!r}") from error
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{owner}: {name} must be finite and > 0; got {number}")
    return number


@dataclass(frozen=True)
class Primitive:
    """A convex primitive in its frame ``G`` (Drake's shape conventions, centred at ``G``).

    Construct with :meth:`sphere`, :meth:`capsule`, :meth:`cylinder`, :meth:`box` or
    :meth:`from_drake_shape`.

    Attributes:
        kind: :data:`SPHERE`, :data:`CAPSULE`, :data:`CYLINDER` or :data:`BOX`.
        half_extents: ``h`` of the core box (m), ``(3,)``.
        disk_radius: ``ρ`` of the core disk (m), in ``G``'s xy-plane.
        ball_radius: Radius of the dilating ball (m).
        radius: Drake's radius (sphere, capsule, cylinder; 0 for a box).
        length: Drake's length (capsule, cylinder; 0 otherwise).
        size: Drake's full box widths (box; zeros otherwise), ``(3,)``.
    """

    kind: int
    half_extents: tuple[float, float, float]
    disk_radius: float
    ball_radius: float
    radius: float = 0.0
    length: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def sphere(cls, radius: float) -> Primitive:
        """A sphere of ``radius`` (> 0, finite) centred at ``G``."""
        r = _positive("Primitive.sphere", "radius", radius)
        return cls(SPHERE, (0.0, 0.0, 0.0), 0.0, r, radius=r)

    @classmethod
    def capsule(cls, radius: float, length: float) -> Primitive:
        """A capsule along ``G``'s z: ``length`` between the hemisphere centres."""
        r = _positive("Primitive.capsule", "radius", radius)
        L = _positive("Primitive.capsule", "length", length)
        return cls(CAPSULE, (0.0, 0.0, 0.5 * L), 0.0, r, radius=r, length=L)

    @classmethod
    def cylinder(cls, radius: float, length: float) -> Primitive:
        """A solid cylinder along ``G``'s z with flat caps at ``z = ±length/2``."""
        r = _positive("Primitive.cylinder", "radius", radius)
        L = _positive("Primitive.cylinder", "length", length)
        return cls(CYLINDER, (0.0, 0.0, 0.5 * L), r, 0.0, radius=r, length=L)

    @classmethod
    def box(cls, size: Any) -> Primitive:
        """A box of full widths ``size = (x, y, z)`` (each > 0, finite) centred at ``G``."""
        try:
            widths = [float(s) for s in size]
        except (TypeError, ValueError) as error:
            raise ValueError(f"Primitive.box: size must be 3 numbers; got {size!r}") from error
        if len(widths) != 3:
            raise ValueError(f"Primitive.box: size must have 3 entries; got {size!r}")
        widths = [_positive("Primitive.box", f"size[{i}]", s) for i, s in enumerate(widths)]
        half = (0.5 * widths[0], 0.5 * widths[1], 0.5 * widths[2])
        return cls(BOX, half, 0.0, 0.0, size=tuple(widths))

    @classmethod
    def from_drake_shape(cls, shape: Any) -> Primitive:
        """The primitive of a ``pydrake.geometry`` ``Sphere``, ``Capsule``, ``Cylinder`` or ``Box``.

        Raises:
            ValueError: naming the shape type if it is none of those (listed).
        """
        from pydrake.geometry import Box, Capsule, Cylinder, Sphere

        if isinstance(shape, Sphere):
            return cls.sphere(shape.radius())
        if isinstance(shape, Capsule):
            return cls.capsule(shape.radius(), shape.length())
        if isinstance(shape, Cylinder):
            return cls.cylinder(shape.radius(), shape.length())
        if isinstance(shape, Box):
            return cls.box(shape.size())
        raise ValueError(
            f"Primitive.from_drake_shape: unsupported shape {type(shape).__name__}; "
            f"supported: {', '.join(KIND_NAMES)}"
        )

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest ball about ``G``'s origin that contains the primitive."""
        h = np.asarray(self.half_extents)
        return float(math.hypot(self.disk_radius, float(np.linalg.norm(h)))) + self.ball_radius


class PrimitiveSet:
    """``G`` primitives stacked into arrays (indexed by the pair arrays of the queries).

    Args:
        primitives: The primitives, in index order.

    Attributes:
        primitives: The tuple of primitives.
        kind: ``(G,)`` kind codes.
        half_extents: ``(G, 3)``; ``disk_radius``, ``ball_radius``, ``radius``, ``length``,
            ``bounding_radius``: ``(G,)``; ``size``: ``(G, 3)``.
    """

    def __init__(self, primitives: list[Primitive] | tuple[Primitive, ...]) -> None:
        self.primitives = tuple(primitives)
        if not self.primitives:
            raise ValueError("PrimitiveSet: needs at least one primitive")
        for i, p in enumerate(self.primitives):
            if not isinstance(p, Primitive):
                raise ValueError(f"PrimitiveSet: entry {i} is not a Primitive: {p!r}")
        P = self.primitives
        self.kind = np.array([p.kind for p in P], dtype=np.int64)
        self.half_extents = np.array([p.half_extents for p in P], dtype=float)
        self.disk_radius = np.array([p.disk_radius for p in P], dtype=float)
        self.ball_radius = np.array([p.ball_radius for p in P], dtype=float)
        self.radius = np.array([p.radius for p in P], dtype=float)
        self.length = np.array([p.length for p in P], dtype=float)
        self.size = np.array([p.size for p in P], dtype=float)
        self.bounding_radius = np.array([p.bounding_radius for p in P], dtype=float)

    def __len__(self) -> int:
        return len(self.primitives)


class PairDistance(NamedTuple):
    """Signed distances of ``M`` primitive pairs (m), with their certificates.

    Attributes:
        distance: ``φ``, ``(M,)``: the certified lower bound ``lower`` (never more than
            the true value, and within ``tolerance`` of it where ``certified``).
        lower: Certified lower bound on ``φ``, ``(M,)``.
        upper: Certified upper bound on ``φ``, ``(M,)``.
        certified: ``upper − lower <= tolerance``, ``(M,)``. False only for a GJK that
            hit :data:`MAX_ITERATIONS` and for the direction search of overlapping
            cylinders (whose ``upper`` is only the overlap bound ``−r_A − r_B``).
        method: ``(M,)`` codes into :data:`METHOD_NAMES`.
        iterations: GJK iterations per pair (0 for the closed forms), ``(M,)``.
    """

    distance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    certified: np.ndarray
    method: np.ndarray
    iterations: np.ndarray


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
# Closed forms.


def _point_signed_distance(
    prims: PrimitiveSet, b: np.ndarray, R_B: np.ndarray, p_B: np.ndarray, p_W: np.ndarray
) -> np.ndarray:
    """Signed distance of world points ``p_W`` ``(M, 3)`` to the full primitives ``b``."""
    return local_point_signed_distance(prims, b, _to_local(R_B, p_W - p_B).T)


def local_point_signed_distance(prims: PrimitiveSet, b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Signed distance of points to the full primitives ``b`` ``(M,)``, the points given in
    each primitive's frame, component-major: ``q`` of shape ``(3, M)``.

    The closed-form region formulas of :mod:`rmp_drake.drake.obstacle_distance` (their
    batched ``_rates`` hooks, with zero velocities), one call per kind present.
    """
    q = np.ascontiguousarray(q)
    zero = np.zeros_like(q)
    kind = prims.kind[b]
    out = np.empty(b.shape[0])
    for code in range(len(KIND_NAMES)):
        sel = kind == code
        if not sel.any():
            continue
        every = bool(sel.all())
        qs, vs, g = (q, zero, b) if every else (q[:, sel], zero[:, sel], b[sel])
        if code == SPHERE:
            phi = SphereObstacle._rates(qs, vs, prims.radius[g])[0]
        elif code == CAPSULE:
            phi = CapsuleObstacle._rates(qs, vs, prims.radius[g], prims.length[g])[0]
        elif code == CYLINDER:
            phi = CylinderObstacle._rates(qs, vs, prims.radius[g], 0.5 * prims.length[g])[0]
        else:
            phi = BoxObstacle._rates(qs, vs, prims.size[g].T)[0]
        if every:
            return phi
        out[sel] = phi
    return out


def _segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distance between segments ``[a0, a1]`` and ``[b0, b1]`` (rows), closed form.

    The clamped closest-point parameters (Ericson, *Real-Time Collision Detection*, 5.1.9),
    with the parallel case handled by clamping.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("mi,mi->m", d1, d1)
    e = np.einsum("mi,mi->m", d2, d2)
    f = np.einsum("mi,mi->m", d2, r)
    c = np.einsum("mi,mi->m", d1, r)
    b = np.einsum("mi,mi->m", d1, d2)
    denom = a * e - b * b
    tiny = np.finfo(float).tiny
    s = np.where(
        denom > 1e-14 * a * e,
        np.clip(np.divide(b * f - c * e, denom, out=np.zeros_like(a), where=denom > 0), 0, 1),
        0.0,
    )
    t = np.divide(b * s + f, e, out=np.zeros_like(a), where=e > tiny)
    s = np.where(
        t < 0.0,
        np.clip(np.divide(-c, a, out=np.zeros_like(a), where=a > tiny), 0, 1),
        np.where(
            t > 1.0, np.clip(np.divide(b - c, a, out=np.zeros_like(a), where=a > tiny), 0, 1), s
        ),
    )
    t = np.clip(t, 0.0, 1.0)
    gap = a0 + d1 * s[:, None] - b0 - d2 * t[:, None]
    return np.sqrt(np.einsum("mi,mi->m", gap, gap))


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


def _gjk(R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B, tolerance, max_iterations):
    """GJK between cores ``A`` and ``B`` (rows); see the module docstring.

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


def _penetration(R_A, p_A, h_A, rho_A, R_B, p_B, h_B, rho_B):
    """``max_n −h_D(n)`` over candidate directions, for overlapping cores (rows).

    Without a disk the cores are polytopes and the separating-axis candidates are exact.
    With a disk, ``h_D`` is smooth on the sphere except on the great circles orthogonal to
    the generator axes (the frame axes: where a ``|n·a|`` term kinks) and at the disk
    normals; its maximum lies at a crossing of two of those circles or a disk normal (the
    separating-axis candidates), on one circle (a 1-D search along each of the six), or
    in a smooth cell (a 2-D search from the best of a Fibonacci sphere). Every value is
    ``−h_D(n)`` of a unit ``n``: a certified lower bound on ``φ_core``.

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


# ---------------------------------------------------------------------------------------
# The query.


def _check_poses(R: np.ndarray, p: np.ndarray, M: int, name: str) -> None:
    if R.shape != (M, 3, 3):
        raise ValueError(f"signed_distance: R_W{name} must have shape ({M}, 3, 3); got {R.shape}")
    if p.shape != (M, 3):
        raise ValueError(f"signed_distance: p_W{name} must have shape ({M}, 3); got {p.shape}")
    if not (np.isfinite(R).all() and np.isfinite(p).all()):
        raise ValueError(f"signed_distance: the poses of {name} must be finite")


def signed_distance(
    primitives: PrimitiveSet,
    a: np.ndarray,
    R_WA: np.ndarray,
    p_WA: np.ndarray,
    b: np.ndarray,
    R_WB: np.ndarray,
    p_WB: np.ndarray,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = MAX_ITERATIONS,
) -> PairDistance:
    """Signed distances ``φ(A_m, B_m)`` of ``M`` posed primitive pairs (see the module doc).

    Args:
        primitives: The primitives the indices refer to.
        a: ``(M,)`` indices of the first primitive of each pair.
        R_WA: ``(M, 3, 3)`` rotations of the first primitives (orthonormal; not checked
            beyond finiteness, the caller's kinematics make them).
        p_WA: ``(M, 3)`` origins of the first primitives.
        b: ``(M,)`` indices of the second primitives.
        R_WB: ``(M, 3, 3)``; ``p_WB``: ``(M, 3)``: their poses.
        tolerance: GJK's certified accuracy (m), > 0.
        max_iterations: GJK's iteration limit.

    Returns:
        A :class:`PairDistance` (signed distances in m; negative = penetration depth).

    Raises:
        ValueError: naming the argument with a wrong shape, non-finite poses, an index out
            of range, or a tolerance that is not > 0.
    """
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    M = a.shape[0]
    if a.shape != (M,) or b.shape != (M,):
        raise ValueError(
            f"signed_distance: a and b must be 1-D of one length; got {a.shape}, {b.shape}"
        )
    G = len(primitives)
    for name, idx in (("a", a), ("b", b)):
        if M and (idx.min() < 0 or idx.max() >= G):
            raise ValueError(f"signed_distance: {name} holds an index outside [0, {G})")
    R_WA, p_WA = np.asarray(R_WA, dtype=float), np.asarray(p_WA, dtype=float)
    R_WB, p_WB = np.asarray(R_WB, dtype=float), np.asarray(p_WB, dtype=float)
    _check_poses(R_WA, p_WA, M, "A")
    _check_poses(R_WB, p_WB, M, "B")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"signed_distance: tolerance must be finite and > 0; got {tolerance}")

    distance = np.empty(M)
    upper = np.empty(M)
    certified = np.ones(M, dtype=bool)
    method = np.empty(M, dtype=np.int8)
    iterations = np.zeros(M, dtype=np.int64)
    ka, kb = primitives.kind[a], primitives.kind[b]
    ball = primitives.ball_radius[a] + primitives.ball_radius[b]

    # Sphere–anything: the other shape's point distance at the centre.
    sphere_a, sphere_b = ka == SPHERE, (kb == SPHERE) & (ka != SPHERE)
    for sel, (i_s, i_o, R_o, p_o, p_s) in (
        (sphere_a, (a, b, R_WB, p_WB, p_WA)),
        (sphere_b, (b, a, R_WA, p_WA, p_WB)),
    ):
        if sel.any():
            phi = _point_signed_distance(primitives, i_o[sel], R_o[sel], p_o[sel], p_s[sel])
            distance[sel] = upper[sel] = phi - primitives.radius[i_s[sel]]
            method[sel] = _POINT
    # Capsule–capsule: the core segments.
    seg = (ka == CAPSULE) & (kb == CAPSULE)
    if seg.any():
        hA = primitives.half_extents[a[seg], 2, None] * R_WA[seg, :, 2]
        hB = primitives.half_extents[b[seg], 2, None] * R_WB[seg, :, 2]
        pa, pb = p_WA[seg], p_WB[seg]
        d = _segment_distance(pa - hA, pa + hA, pb - hB, pb + hB)
        distance[seg] = upper[seg] = d - ball[seg]
        method[seg] = _SEGMENTS
    # The rest: GJK on the cores, then the depth of the overlapping ones.
    rest = np.flatnonzero(~(sphere_a | sphere_b | seg))
    if rest.size:
        ga, gb = a[rest], b[rest]
        core = (
            R_WA[rest],
            p_WA[rest],
            primitives.half_extents[ga],
            primitives.disk_radius[ga],
            R_WB[rest],
            p_WB[rest],
            primitives.half_extents[gb],
            primitives.disk_radius[gb],
        )
        low, up, touching, its = _gjk(*core, tolerance, max_iterations)
        iterations[rest] = its
        distance[rest] = low - ball[rest]
        upper[rest] = up - ball[rest]
        certified[rest] = up - low <= tolerance
        method[rest] = _GJK
        if touching.any():
            t = np.flatnonzero(touching)
            value, exact = _penetration(*(c[t] for c in core))
            rows = rest[t]
            # ``up`` (an achieved distance, 0 when the origin is inside a simplex) bounds
            # φ_core from above; the separating-axis value is exact when the cores overlap.
            up_t = up[t]
            core_upper = np.where(exact & (up_t <= 0.0), value, np.maximum(value, up_t))
            distance[rows] = value - ball[rows]
            upper[rows] = core_upper - ball[rows]
            certified[rows] = core_upper - value <= tolerance
            method[rows] = np.where(exact, _SAT, _SEARCH)
    if not np.isfinite(distance).all():  # (a bug, not an input error: say so)
        raise RuntimeError("signed_distance: a non-finite distance was computed")
    return PairDistance(distance, distance.copy(), upper, certified, method, iterations)
