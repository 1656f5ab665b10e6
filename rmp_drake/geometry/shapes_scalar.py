"""The shapes' distance rates one pair at a time, in Python floats.

:class:`~rmp_drake.geometry.obstacle_set.ObstacleSet` evaluates a handful of chosen pairs
(the active set of a control step) with these instead of the shapes' vectorized
``_rates`` (:mod:`rmp_drake.geometry.shapes`): a numpy call costs ~1 µs whatever
its size, a float operation ~30 ns, and a shape's closed form is some 30–50 calls, so
for a few pairs the scalar form is several times faster. Each function is a transcription
of the same shape's ``_rates``: the same regions, the same expressions in the same order,
the same documented values on region boundaries and at degenerate points (tested against
``_rates`` on random and degenerate points; equal to the last bits of ``hypot``/``sqrt``).

Every function takes the point ``q = (x, y, z)`` and its velocity ``v`` in the obstacle's
frame and the shape's ``_rate_parameters()``, and returns
``(phi, gx, gy, gz, vᵀ hess v)``.
"""

from __future__ import annotations

import math

from rmp_drake.geometry.shapes import (
    _SQRT_HALF,
    DEGENERATE_DISTANCE,
    BoxObstacle,
    CapsuleObstacle,
    CylinderObstacle,
    HalfSpaceObstacle,
    SphereObstacle,
)

_hypot = math.hypot
_TINY = DEGENERATE_DISTANCE


def _inverse(n: float) -> float:
    """``1/n`` where ``n ≥ DEGENERATE_DISTANCE``, else 0 (``_safe_inverse``)."""
    return 1.0 / n if n >= _TINY else 0.0


def _sign(x: float) -> float:
    """``+1`` where ``x ≥ 0`` (zero included), else ``−1`` (``_sign``)."""
    return 1.0 if x >= 0.0 else -1.0


def sphere_rate(x, y, z, vx, vy, vz, radius):
    """:meth:`SphereObstacle._rates` for one pair."""
    n = _hypot(_hypot(x, y), z)
    if n >= _TINY:
        gx, gy, gz = x / n, y / n, z / n
    else:
        gx, gy, gz = 1.0, 0.0, 0.0
    g_v = gx * vx + gy * vy + gz * vz
    v2 = vx * vx + vy * vy + vz * vz
    return n - radius, gx, gy, gz, (v2 - g_v * g_v) * _inverse(n)


def capsule_rate(x, y, z, vx, vy, vz, radius, length):
    """:meth:`CapsuleObstacle._rates` for one pair."""
    half = 0.5 * length
    dz = z - min(max(z, -half), half)
    n = _hypot(_hypot(x, y), dz)
    if n >= _TINY:
        gx, gy, gz = x / n, y / n, dz / n
    else:
        gx, gy, gz = 1.0, 0.0, 0.0
    g_v = gx * vx + gy * vy + gz * vz
    v2 = vx * vx + vy * vy + vz * vz
    v_z2 = vz * vz if abs(z) < half else 0.0
    return n - radius, gx, gy, gz, (v2 - g_v * g_v - v_z2) * _inverse(n)


def cylinder_rate(x, y, z, vx, vy, vz, radius, half):
    """:meth:`CylinderObstacle._rates` for one pair (``half``: half the length)."""
    rho = _hypot(x, y)
    inv_rho = _inverse(rho)
    rx, ry = (1.0 if rho < _TINY else x * inv_rho), y * inv_rho
    sigma = _sign(z)
    u = rho - radius
    w = abs(z) - half
    out_u, out_w = u > 0.0, w > 0.0
    rim = out_u and out_w
    wall, cap = out_u and not rim, out_w and not rim
    if not (out_u or out_w):  # inside: the nearer face (ties: neither)
        wall, cap = u > w, u < w
    phi = _hypot(u, w) if rim else max(u, w)
    inv_phi = _inverse(phi)
    if wall:
        alpha, beta = 1.0, 0.0
    elif rim and phi >= _TINY:
        alpha, beta = u * inv_phi, w * inv_phi
    elif cap:
        alpha, beta = 0.0, 1.0
    else:
        alpha, beta = _SQRT_HALF, _SQRT_HALF
    gx, gy, gz = alpha * rx, alpha * ry, beta * sigma
    t_v = rx * vy - ry * vx
    k = inv_rho if wall else (-radius * inv_rho * inv_phi if rim else 0.0)
    curvature = k * (t_v * t_v)
    if rim:
        g_v = gx * vx + gy * vy + gz * vz
        curvature = curvature + (vx * vx + vy * vy + vz * vz - g_v * g_v) * inv_phi
    return phi, gx, gy, gz, curvature


def box_rate(x, y, z, vx, vy, vz, size):
    """:meth:`BoxObstacle._rates` for one pair (``size``: the 3 full widths)."""
    sx, sy, sz = (
        (1.0 if x >= 0.0 else -1.0),
        (1.0 if y >= 0.0 else -1.0),
        (1.0 if z >= 0.0 else -1.0),
    )
    ex, ey, ez = abs(x) - 0.5 * size[0], abs(y) - 0.5 * size[1], abs(z) - 0.5 * size[2]
    ox, oy, oz = ex > 0.0, ey > 0.0, ez > 0.0
    e_max = max(ex, ey, ez)
    dx, dy, dz = (sx * ex if ox else 0.0), (sy * ey if oy else 0.0), (sz * ez if oz else 0.0)
    n = _hypot(_hypot(dx, dy), dz)
    if e_max > 0.0:  # outside
        if n >= _TINY:
            gx, gy, gz = dx / n, dy / n, dz / n
        else:  # a denormal distance: the average of the outside faces' normals
            ax, ay, az = (sx if ox else 0.0), (sy if oy else 0.0), (sz if oz else 0.0)
            scale = max(_hypot(_hypot(ax, ay), az), 1.0)
            gx, gy, gz = ax / scale, ay / scale, az / scale
        g_v = gx * vx + gy * vy + gz * vz
        v2_out = (vx * vx if ox else 0.0) + (vy * vy if oy else 0.0) + (vz * vz if oz else 0.0)
        return n, gx, gy, gz, (v2_out - g_v * g_v) * _inverse(n)
    # Inside: the nearest face(s), normals averaged on exact ties; no curvature.
    ax, ay, az = (
        (1.0 if ex == e_max else 0.0),
        (1.0 if ey == e_max else 0.0),
        (1.0 if ez == e_max else 0.0),
    )
    norm = math.sqrt(ax + ay + az)
    return e_max, sx * ax / norm, sy * ay / norm, sz * az / norm, 0.0


def half_space_rate(x, y, z, vx, vy, vz):
    """:meth:`HalfSpaceObstacle._rates` for one pair."""
    return z, 0.0, 0.0, 1.0, 0.0


#: The scalar form of each shipped shape.
SCALAR_RATES = {
    SphereObstacle: sphere_rate,
    CapsuleObstacle: capsule_rate,
    CylinderObstacle: cylinder_rate,
    BoxObstacle: box_rate,
    HalfSpaceObstacle: half_space_rate,
}
