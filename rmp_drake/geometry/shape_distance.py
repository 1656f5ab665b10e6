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
  formulas of :mod:`rmp_drake.geometry.shapes`) at the sphere's centre, minus its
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

The iterative methods on the cores (GJK, separating axes, the direction search) are in
:mod:`rmp_drake.geometry.gjk`. Pure numpy (pydrake only inside
:meth:`Primitive.from_drake_shape`), vectorized over the pairs: one call handles any mix
of pair types.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from rmp_drake.geometry.gjk import (
    TOUCH_DISTANCE,
    _to_local,
    core_penetration,
    core_support,
    core_support_value,
    gjk_cores,
)
from rmp_drake.geometry.shapes import (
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
#: GJK iterations before giving up (the pair is then flagged ``certified = False`` and
#: reported with its lower bound). Polytope pairs finish in a handful; curved ones
#: converge linearly (tens of iterations to 1e-8 m).
MAX_ITERATIONS = 100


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
# Closed forms.


def _point_signed_distance(
    prims: PrimitiveSet, b: np.ndarray, R_B: np.ndarray, p_B: np.ndarray, p_W: np.ndarray
) -> np.ndarray:
    """Signed distance of world points ``p_W`` ``(M, 3)`` to the full primitives ``b``."""
    return local_point_signed_distance(prims, b, _to_local(R_B, p_W - p_B).T)


def local_point_signed_distance(prims: PrimitiveSet, b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Signed distance of points to the full primitives ``b`` ``(M,)``, the points given in
    each primitive's frame, component-major: ``q`` of shape ``(3, M)``.

    The closed-form region formulas of :mod:`rmp_drake.geometry.shapes` (their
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
# The query.


def _check_poses(R: np.ndarray, p: np.ndarray, M: int, name: str) -> None:
    if R.shape != (M, 3, 3):
        raise ValueError(f"signed_distance: R_W{name} must have shape ({M}, 3, 3); got {R.shape}")
    if p.shape != (M, 3):
        raise ValueError(f"signed_distance: p_W{name} must have shape ({M}, 3); got {p.shape}")
    if not (np.isfinite(R).all() and np.isfinite(p).all()):
        raise ValueError(f"signed_distance: the poses of {name} must be finite")


def _check_query(primitives: PrimitiveSet, a, R_WA, p_WA, b, R_WB, p_WB, tolerance: float):
    """The indices and poses of :func:`signed_distance` as arrays, checked (its errors)."""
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
    return a, R_WA, p_WA, b, R_WB, p_WB


def _core_pairs(
    primitives: PrimitiveSet,
    ga: np.ndarray,
    R_WA: np.ndarray,
    p_WA: np.ndarray,
    gb: np.ndarray,
    R_WB: np.ndarray,
    p_WB: np.ndarray,
    ball: np.ndarray,
    tolerance: float,
    max_iterations: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs that are neither sphere–anything nor capsule–capsule: GJK on the cores, then
    the depth of the overlapping ones.

    Returns:
        Their ``(distance, upper, certified, method, iterations)`` (see
        :class:`PairDistance`).
    """
    core = (
        R_WA,
        p_WA,
        primitives.half_extents[ga],
        primitives.disk_radius[ga],
        R_WB,
        p_WB,
        primitives.half_extents[gb],
        primitives.disk_radius[gb],
    )
    low, up, touching, iterations = gjk_cores(*core, tolerance, max_iterations)
    distance = low - ball
    upper = up - ball
    certified = up - low <= tolerance
    method = np.full(ga.size, _GJK, dtype=np.int8)
    if touching.any():
        t = np.flatnonzero(touching)
        value, exact = core_penetration(*(c[t] for c in core))
        # ``up`` (an achieved distance, 0 when the origin is inside a simplex) bounds
        # φ_core from above; the separating-axis value is exact when the cores overlap.
        up_t = up[t]
        core_upper = np.where(exact & (up_t <= 0.0), value, np.maximum(value, up_t))
        distance[t] = value - ball[t]
        upper[t] = core_upper - ball[t]
        certified[t] = core_upper - value <= tolerance
        method[t] = np.where(exact, _SAT, _SEARCH)
    return distance, upper, certified, method, iterations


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
    a, R_WA, p_WA, b, R_WB, p_WB = _check_query(primitives, a, R_WA, p_WA, b, R_WB, p_WB, tolerance)
    M = a.shape[0]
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
        pairs = (a[rest], R_WA[rest], p_WA[rest], b[rest], R_WB[rest], p_WB[rest])
        found = _core_pairs(primitives, *pairs, ball[rest], tolerance, max_iterations)
        outputs = (distance, upper, certified, method, iterations)
        for out, values in zip(outputs, found, strict=True):
            out[rest] = values
    if not np.isfinite(distance).all():  # (a bug, not an input error: say so)
        raise RuntimeError("signed_distance: a non-finite distance was computed")
    return PairDistance(distance, distance.copy(), upper, certified, method, iterations)
