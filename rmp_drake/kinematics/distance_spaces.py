"""The two distance kinds of :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps`, assembled
from the control points' positions, velocities, Jacobians and bias accelerations.

- :func:`obstacle_distance_space`: ``s = φ_O(p_WC) − r_C`` for every (control point,
  obstacle) pair, the obstacles static or moving with a spatial velocity
  (docs/math.md §1.6); :func:`obstacle_distance_space_at` for chosen pairs (active sets,
  :mod:`rmp_drake.kinematics.active_sets`);
- :func:`pair_distance_space`: ``s = ‖p_WA − p_WB‖ − r_a − r_b`` between pairs of control
  points on moving bodies, robot against robot (docs/math.md §1.7).

Both take the point quantities of one evaluation (``y (C, 3)``, ``ẏ (C, 3)``,
``J (C, 3, n)``, ``J̇v (C, 3)``) and return the space's ``(y, ẏ, J, J̇v)`` with one
instance per pair, vectorized over the pairs. ``ẏ`` and ``J̇v`` may include motion outside
the Jacobian's columns (a subtree root's external velocities, a moving obstacle).
"""

from __future__ import annotations

import numpy as np

from rmp_drake.geometry.obstacle_set import ObstacleSet

#: Pair distances with centres closer than this (m) take ``n̂ = x`` (see pair_distance_space).
COINCIDENT = 1e-12
_X_AXIS = np.array([1.0, 0.0, 0.0])
_X_AXIS.flags.writeable = False

Space = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def obstacle_distance_space(
    y: np.ndarray,
    yd: np.ndarray,
    J: np.ndarray,
    Jdot_v: np.ndarray,
    radii: np.ndarray,
    obstacles: ObstacleSet,
    R_WO: np.ndarray | None = None,
    p_WO: np.ndarray | None = None,
    w_WO: np.ndarray | None = None,
    v_WO: np.ndarray | None = None,
) -> Space:
    """``s = φ_O(p_WC) − r_C`` for every (control point, obstacle) pair, point major.

    With ``u = ṗ_WC − v_O − ω_O × (p_WC − p_WO)`` the point's velocity relative to the
    obstacle-fixed point at C (``u = ṗ_WC`` for static obstacles): ``ṡ = ∇φ·u``,
    ``J = ∇φᵀ J_WC`` and ``J̇v = ∇φ·(J̇v_WC − ω_O × (ṗ_WC − v_O) − ω_O × u) + uᵀ∇²φ u``
    (the obstacles' spatial accelerations taken as zero).

    Args:
        y, yd, J, Jdot_v: The control points' quantities (module docstring).
        radii: Their radii ``r_C``, ``(C,)``.
        obstacles: The obstacles.
        R_WO, p_WO: Their poses (``None``: the default poses).
        w_WO, v_WO: Their angular and origin velocities in world, ``(O, 3)`` each, with
            ``p_WO`` given (``None``: static).

    Returns:
        ``(y, ẏ, J, J̇v)`` of the ``C·O`` distances, instance ``c·O + o``.
    """
    phi, grad, curvature = obstacles.distance_and_curvature(y, yd, R_WO, p_WO, w_WO, v_WO)
    C, O = phi.shape
    n = J.shape[2]
    J_s = np.matmul(grad, J).reshape(C * O, 1, n)
    bias = np.matmul(grad, Jdot_v[:, :, None]).reshape(C * O, 1)
    bias += curvature.reshape(C * O, 1)
    if w_WO is None:
        rate = np.matmul(grad, yd[:, :, None]).reshape(C * O, 1)
    else:
        r = y[:, None, :] - p_WO[None]  # (C, O, 3)
        relative = yd[:, None, :] - v_WO[None]  # ṗ_WC − v_O
        w = np.broadcast_to(w_WO[None], r.shape)
        u = relative - np.cross(w, r)
        rate = np.sum(grad * u, axis=2).reshape(C * O, 1)
        # The obstacle frame's rate terms: d/dt of ∇φ_W·u beyond ∇φ·p̈ and uᵀ∇²φ u.
        bias -= np.sum(grad * np.cross(w, relative + u), axis=2).reshape(C * O, 1)
    return (phi - radii[:, None]).reshape(C * O, 1), rate, J_s, bias


def obstacle_distance_space_at(
    y: np.ndarray,
    yd: np.ndarray,
    J: np.ndarray,
    Jdot_v: np.ndarray,
    radii: np.ndarray,
    point: np.ndarray,
    obstacle: np.ndarray,
    phi: np.ndarray,
    grad: np.ndarray,
    curvature: np.ndarray,
    p_WO: np.ndarray | None = None,
    w_WO: np.ndarray | None = None,
    v_WO: np.ndarray | None = None,
) -> Space:
    """:func:`obstacle_distance_space` of ``M`` chosen (control point, obstacle) pairs.

    The same formulas, from the pairs' ``phi``, ``grad`` and curvature
    (:meth:`~rmp_drake.geometry.obstacle_set.ObstacleSet.distance_and_curvature_at`).

    Args:
        y, yd, J, Jdot_v: The control points' quantities (module docstring).
        radii: Their radii ``r_C``, ``(C,)``.
        point, obstacle: Each pair's control point and obstacle, ``(M,)`` each.
        phi, grad, curvature: ``φ_O``, ``∇φ_O`` in world ``(M, 3)`` and ``uᵀ∇²φ u`` per pair.
        p_WO, w_WO, v_WO: The obstacles' origins and velocities, ``(O, 3)`` each
            (``w_WO`` ``None``: static).

    Returns:
        ``(y, ẏ, J, J̇v)`` of the ``M`` distances, in the order of the pairs.
    """
    J_s = np.einsum("mi,mij->mj", grad, J[point])[:, None, :]
    bias = np.einsum("mi,mi->m", grad, Jdot_v[point])
    bias += curvature
    if w_WO is None:
        rate = np.einsum("mi,mi->m", grad, yd[point])
    else:
        r = y[point] - p_WO[obstacle]
        relative = yd[point] - v_WO[obstacle]  # ṗ_WC − v_O
        w = w_WO[obstacle]
        u = relative - np.cross(w, r)
        rate = np.einsum("mi,mi->m", grad, u)
        # The obstacle frame's rate terms (as obstacle_distance_space).
        bias -= np.einsum("mi,mi->m", grad, np.cross(w, relative + u))
    return (phi - radii[point])[:, None], rate[:, None], J_s, bias[:, None]


def pair_distance_space(
    y: np.ndarray,
    yd: np.ndarray,
    J: np.ndarray,
    Jdot_v: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    pair_radii: np.ndarray,
) -> Space:
    """``s = ‖d‖ − r_a − r_b``, ``d = p_WA − p_WB``, for the control-point pairs ``(a, b)``.

    With ``n̂ = d/‖d‖``: ``J = n̂ᵀ(J_WA − J_WB)``, ``ṡ = n̂·ḋ`` and
    ``J̇v = n̂·(J̇v_WA − J̇v_WB) + (‖ḋ‖² − (n̂·ḋ)²)/‖d‖`` — the last term is ``n̂̇·ḋ`` with
    ``n̂̇ = (I − n̂n̂ᵀ) ḋ/‖d‖``. For coincident centres (``‖d‖ <`` :data:`COINCIDENT`)
    ``n̂ = x`` and that term is dropped, so the space stays finite.

    The differences of all the pairs are one gather and subtraction of the stacked point
    quantities (a product with a ±1 pair matrix would be ``C`` times the work).

    Args:
        y, yd, J, Jdot_v: The control points' quantities (module docstring).
        a, b: The pairs' control-point indices, ``(Kp,)`` each.
        pair_radii: ``r_a + r_b``, ``(Kp, 1)``.

    Returns:
        ``(y, ẏ, J, J̇v)`` of the ``Kp`` pair distances.
    """
    C, _, n = J.shape
    Kp = a.size
    stacked = np.concatenate([y, yd, Jdot_v, J.reshape(C, 3 * n)], axis=1)
    # In place: `stacked[a] - stacked[b]` allocates one more (Kp, 9 + 3n) temporary, and
    # temporaries of this size (~200 kB for the YuMi's 484 pairs) cost several times the
    # arithmetic (measured 230 µs against 50 µs).
    diff = stacked[a]
    diff -= stacked[b]
    d, dd, d_bias = diff[:, :3], diff[:, 3:6], diff[:, 6:9]
    J_diff = diff[:, 9:].reshape(Kp, 3, n)
    # Row-wise dot products by einsum: np.sum(·, axis=1) over 3 columns is several times
    # slower for a few hundred rows.
    norm = np.sqrt(np.einsum("ki,ki->k", d, d))
    degenerate = norm < COINCIDENT
    if np.any(degenerate):
        safe = np.where(degenerate, 1.0, norm)
        unit = np.where(degenerate[:, None], _X_AXIS, d / safe[:, None])
        inverse = np.where(degenerate, 0.0, 1.0 / safe)
    else:
        inverse = 1.0 / norm
        unit = d * inverse[:, None]
    rate = np.einsum("ki,ki->k", unit, dd)
    bias = np.einsum("ki,ki->k", unit, d_bias)
    bias += (np.einsum("ki,ki->k", dd, dd) - rate * rate) * inverse
    # n̂ᵀ(J_A − J_B) per pair: an einsum (a stacked matmul of 1×3 by 3×n products is
    # several times slower).
    J_s = np.einsum("ki,kij->kj", unit, J_diff)[:, None, :]
    return norm[:, None] - pair_radii, rate[:, None], J_s, bias[:, None]
