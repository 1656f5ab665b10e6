"""Active sets: the distance instances one control step has to evaluate.

A collision leaf is exactly zero, force and metric, beyond its radius of influence
(:meth:`~rmp_drake.core.leaves.base.LeafRmp.vanishes_beyond`), and in a typical state only
a handful of a robot's hundreds of (control point, obstacle) and (control point, control
point) distances are within it. Their rows would add exact zeros to the pullback
(``Jᵀ(f − M J̇v) = 0`` and ``JᵀMJ = 0`` for ``f = 0``, ``M = 0``), so the controller leaves
them out: the kinematics bounds every distance from below with a few array operations
for all of them, and computes the exact ``s``, ``ṡ``, ``J`` and ``J̇v`` only of the
*active* instances, those the bound cannot place beyond their cut-off.

Each distance instance ``i`` has a cut-off ``c_i`` (:func:`instance_cutoffs`): the
distance at and beyond which every leaf that reads it vanishes (``+inf``: some leaf
never does, the instance is always active; ``−inf``: no leaf reads it, it is never
evaluated). Instance ``i`` is left out only when its lower bound ``b_i`` satisfies
``b_i ≥ c_i + MARGIN``; since ``s_i ≥ b_i``, the exact distance is then at least
``MARGIN`` beyond the cut-off, where the leaves give exact zeros.

- obstacle distances ``s = φ_O(p_WC) − r_C``: ``b = b_O(p_WC) − r_C`` with ``b_O`` the
  distance to the obstacle's bounding rounded boxes
  (:meth:`~rmp_drake.geometry.obstacle_set.ObstacleSet.lower_bounds`), a lower bound of
  ``φ_O`` where it is positive (so only cut-offs with ``c_i + MARGIN + r_C > 0`` are
  used; others keep the instance active);
- pair distances ``s = ‖p_WA − p_WB‖ − r_a − r_b``: the norm itself (one gather and one
  row-wise dot product for all pairs), so ``b = s``.

The active instances are returned in increasing instance order, as
:class:`~rmp_drake.kinematics.task_space.TaskSpaceBatch` rows with their ``instances``.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.kinematics.distance_spaces import (
    obstacle_distance_space_at,
    pair_distance_space,
)

#: How far (m) beyond its cut-off an instance's lower bound must be for it to be left out:
#: far above the rounding of the bound and of the exact distance (~1e-16 m), far below
#: any length of a robot's scene.
MARGIN = 1e-9

Space = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def leaf_cutoffs(leaf: object, count: int) -> np.ndarray:
    """Per instance of ``leaf`` (``count`` of them), where it vanishes, for active sets.

    ``leaf.vanishes_beyond()`` broadcast to ``count`` values, or ``+inf`` (never left out)
    when the leaf declares none, or when it has per-instance parameters but cannot be
    restricted to some instances (no :meth:`~rmp_drake.core.leaves.base.LeafRmp.take`).
    """
    never = np.full(count, np.inf)
    declare = getattr(leaf, "vanishes_beyond", None)
    value = declare() if callable(declare) else None
    if value is None:
        return never
    if getattr(leaf, "batch_size", None) is not None:
        try:
            leaf.take(np.zeros(0, dtype=int))
        except NotImplementedError:
            return never
    value = np.asarray(value, dtype=float)
    if value.ndim not in (0, 1) or (value.ndim == 1 and value.size != count):
        raise ValueError(
            f"{type(leaf).__name__}.vanishes_beyond() gave shape {value.shape}; expected a "
            f"scalar or ({count},)"
        )
    return np.broadcast_to(value, (count,)).copy()


def instance_cutoffs(size: int, readers: Iterable[tuple[np.ndarray, object]]) -> np.ndarray:
    """Per instance of a distance space, the distance beyond which every reader vanishes.

    Args:
        size: The space's number of instances.
        readers: ``(indices, leaf)`` of every group of leaves on the space.

    Returns:
        ``(size,)``: the largest of the readers' :func:`leaf_cutoffs` (``−inf`` where no
        leaf reads the instance).
    """
    cutoffs = np.full(size, -np.inf)
    for indices, leaf in readers:
        indices = np.asarray(indices, dtype=int)
        np.maximum.at(cutoffs, indices, leaf_cutoffs(leaf, indices.size))
    return cutoffs


def _empty_space(n: int) -> Space:
    return np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((0, 1, n)), np.zeros((0, 1))


class ActiveDistances:
    """The active instances of the obstacle and pair distances, and their spaces.

    Args:
        radii: The control points' radii ``r_C``, ``(C,)``.
        num_obstacles: ``O``; obstacle distance ``c·O + o`` is point ``c``, obstacle ``o``.
        obstacle_cutoffs: Per obstacle distance, ``(C·O,)`` (:func:`instance_cutoffs`).
        pair_a, pair_b: The pairs' control points, ``(Kp,)`` each.
        pair_radii: ``r_a + r_b``, ``(Kp, 1)``.
        pair_cutoffs: Per pair distance, ``(Kp,)``.
    """

    def __init__(
        self,
        radii: np.ndarray,
        num_obstacles: int,
        obstacle_cutoffs: np.ndarray,
        pair_a: np.ndarray,
        pair_b: np.ndarray,
        pair_radii: np.ndarray,
        pair_cutoffs: np.ndarray,
    ) -> None:
        C, O = radii.size, num_obstacles
        self.radii, self.num_obstacles = radii, O
        # Obstacles: instance active iff b_O < T (b_O the bound of φ_O), T laid out (O, C).
        cut = np.asarray(obstacle_cutoffs, dtype=float).reshape(C, O).T
        limit = cut + MARGIN + radii[None, :]
        T = np.where(limit > 0.0, limit, np.inf)  # a bound ≤ 0 says nothing
        T[cut == -np.inf] = -np.inf  # read by no leaf
        self._obstacle_limit = T
        self._obstacle_limits: tuple | None = None  # (ObstacleSet, its bound_limits(T))
        # Pairs: active iff ‖d‖² < T·|T| with T = c + MARGIN + r_a + r_b (the norm is exact;
        # T ≤ 0: s ≥ −(r_a + r_b) ≥ c + MARGIN, never active).
        self.pair_a, self.pair_b, self.pair_radii = pair_a, pair_b, pair_radii
        limit = np.asarray(pair_cutoffs, dtype=float) + MARGIN + pair_radii[:, 0]
        self._pair_limit2 = limit * np.abs(limit)

    def obstacle_space(
        self,
        y: np.ndarray,
        yd: np.ndarray,
        J: np.ndarray,
        Jdot_v: np.ndarray,
        obstacles: ObstacleSet,
        R_WO: np.ndarray | None = None,
        p_WO: np.ndarray | None = None,
        w_WO: np.ndarray | None = None,
        v_WO: np.ndarray | None = None,
    ) -> tuple[Space, np.ndarray]:
        """The active obstacle distances' space and their instances.

        Args:
            y, yd, J, Jdot_v: The control points' quantities
                (:func:`~rmp_drake.kinematics.distance_spaces.obstacle_distance_space`).
            obstacles: The obstacles.
            R_WO, p_WO, w_WO, v_WO: Their poses and velocities (``None``: default, static).

        Returns:
            ``((y, ẏ, J, J̇v), instances)``: the space of the active instances, which are
            ``instances`` (increasing; ``c·O + o``).
        """
        R, q_O, u_O = obstacles.local_coordinates(y, yd, R_WO, p_WO, w_WO, v_WO)
        limits = self._obstacle_limits
        if limits is None or limits[0] is not obstacles:
            limits = self._obstacle_limits = (
                obstacles,
                obstacles.bound_limits(self._obstacle_limit),
            )
        # lower_bounds(q_O) < T, pair by pair (O, C): the instances c·O + o, increasing.
        instances = np.flatnonzero(obstacles.below(q_O, limits[1]).T)
        if instances.size == 0:
            return _empty_space(J.shape[2]), instances
        point, obstacle = np.divmod(instances, self.num_obstacles)
        phi, grad, curvature = obstacles.distance_and_curvature_at(
            q_O[:, obstacle, point], u_O[:, obstacle, point], obstacle, R
        )
        space = obstacle_distance_space_at(
            y, yd, J, Jdot_v, self.radii, point, obstacle, phi, grad, curvature, p_WO, w_WO, v_WO
        )
        return space, instances

    def pair_space(
        self, y: np.ndarray, yd: np.ndarray, J: np.ndarray, Jdot_v: np.ndarray
    ) -> tuple[Space, np.ndarray]:
        """The active pair distances' space and their instances (increasing).

        Args:
            y, yd, J, Jdot_v: The control points' quantities
                (:func:`~rmp_drake.kinematics.distance_spaces.pair_distance_space`).
        """
        d = y[self.pair_a]
        d -= y[self.pair_b]
        instances = np.flatnonzero(np.einsum("ki,ki->k", d, d) < self._pair_limit2)
        if instances.size == 0:
            return _empty_space(J.shape[2]), instances
        space = pair_distance_space(
            y,
            yd,
            J,
            Jdot_v,
            self.pair_a[instances],
            self.pair_b[instances],
            self.pair_radii[instances],
        )
        return space, instances
