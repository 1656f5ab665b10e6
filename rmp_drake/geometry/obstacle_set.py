"""Many obstacles at once: every (point, obstacle) pair, lower bounds, chosen pairs.

:class:`ObstacleSet` gives, for ``K`` points and ``O`` obstacles (the shapes of
:mod:`rmp_drake.geometry.shapes`, each posed in the world):

- :meth:`ObstacleSet.distance` and :meth:`ObstacleSet.distance_and_curvature`: every pair,
  one vectorized call per shape type (the per-call overhead dominates for a few dozen
  points); the latter gives what a distance task map needs, ``phi``, ``grad`` and
  ``uᵀ hess u``, without forming the Hessians;
- :meth:`ObstacleSet.lower_bounds`: for every pair a lower bound of ``phi`` from each
  obstacle's bounding rounded boxes (a few array operations for all pairs), exact
  outside spheres, capsules, boxes and half-spaces, and within a fraction of the radius
  near a cylinder's rims;
- :meth:`ObstacleSet.distance_and_curvature_at`: ``distance_and_curvature`` of chosen
  pairs only (the same closed forms, value for value), for the pairs a bound could not
  rule out (active sets, docs/architecture.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmp_drake.geometry.shapes import (
    _EYE,
    ROTATION_TOLERANCE,
    Obstacle,
    ObstacleDistance,
    _points,
)
from rmp_drake.geometry.shapes_scalar import SCALAR_RATES

#: Up to this many chosen pairs, :meth:`ObstacleSet.distance_and_curvature_at` evaluates
#: them one at a time in floats (:mod:`rmp_drake.geometry.shapes_scalar`): below it that is
#: faster than one vectorized call per shape type (measured crossover ~60 pairs on two
#: shape types; ~6 against ~70 µs for a few pairs).
SCALAR_MAX_PAIRS = 48


def _poses(R_WO: Any, p_WO: Any, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Validates ``count`` obstacle poses at once (the checks of :func:`_pose`)."""
    R = np.asarray(R_WO, dtype=float)
    p = np.asarray(p_WO, dtype=float)
    if R.shape != (count, 3, 3):
        raise ValueError(f"R_WO must have shape ({count}, 3, 3); got {np.shape(R_WO)}")
    if p.shape != (count, 3):
        raise ValueError(f"p_WO must have shape ({count}, 3); got {np.shape(p_WO)}")
    if not np.isfinite(R).all():
        raise ValueError("R_WO must be finite")
    if not np.isfinite(p).all():
        raise ValueError("p_WO must be finite")
    orthonormal = np.abs(np.matmul(np.swapaxes(R, 1, 2), R) - _EYE).max(initial=0.0)
    if orthonormal > ROTATION_TOLERANCE or (count and np.linalg.det(R).min() <= 0.0):
        raise ValueError("R_WO must be rotation matrices (orthonormal, det = +1)")
    return R, p


class ObstacleSet:
    """Several obstacles evaluated together: one vectorized call per shape type.

    Gives what each obstacle's :meth:`Obstacle.distance` gives (equal up to rounding),
    but the ``K × O`` (point, obstacle) pairs of all the obstacles of one type (e.g.
    every cylinder) go through that type's closed form in one call, with the shape
    parameters repeated per pair. That removes the per-call overhead, which dominates
    for a few dozen points. Obstacles of a type without the batching hooks (a user
    subclass) are evaluated one by one through their ``distance_local``.

    Args:
        obstacles: The obstacles, in the order of the pose arrays and of the outputs.
        R_WO: Default rotations in world, ``(O, 3, 3)`` (default: identities); used
            when a method gets ``R_WO=None``. Validated once, here.
        p_WO: Default origins in world, ``(O, 3)`` (default: zeros).

    Raises:
        ValueError: naming ``R_WO`` or ``p_WO`` if a default pose is invalid.
    """

    def __init__(
        self,
        obstacles: list[Obstacle],
        R_WO: np.ndarray | None = None,
        p_WO: np.ndarray | None = None,
    ) -> None:
        self.obstacles = tuple(obstacles)
        O = len(self.obstacles)
        R = np.tile(_EYE, (O, 1, 1)) if R_WO is None else R_WO
        p = np.zeros((O, 3)) if p_WO is None else p_WO
        R, p = (np.array(a) for a in _poses(R, p, O))
        R.flags.writeable = p.flags.writeable = False
        self._default_poses = (R, p)
        self._default_transforms = (R, *self._transforms(R, p))
        by_type: dict[object, list[int]] = {}
        for o, obstacle in enumerate(self.obstacles):
            batched = type(obstacle)._local is not None and type(obstacle)._rates is not None
            by_type.setdefault(type(obstacle) if batched else id(obstacle), []).append(o)
        # Per group: members (a slice when contiguous), their number, the shape class
        # (None: a user shape), the parameters of _local and _rates (one row per
        # obstacle), and the first obstacle.
        self._groups: list[tuple] = []
        for members in by_type.values():
            first = self.obstacles[members[0]]
            index = np.array(members)
            if members == list(range(members[0], members[-1] + 1)):
                index = slice(members[0], members[-1] + 1)
            if type(first)._local is None or type(first)._rates is None:
                self._groups.append((index, 1, None, (), (), first))
                continue
            local = [self.obstacles[o]._parameters() for o in members]
            rates = [self.obstacles[o]._rate_parameters() for o in members]
            self._groups.append(
                (
                    index,
                    len(members),
                    type(first),
                    tuple(np.array(c, dtype=float) for c in zip(*local, strict=True)),
                    tuple(np.array(c, dtype=float) for c in zip(*rates, strict=True)),
                    first,
                )
            )
        self._per_point: dict[int, tuple[list, list]] = {}
        # For chosen pairs (distance_and_curvature_at): each obstacle's group and row in
        # it, and the groups' _rates parameters as (n,) or (3, n) arrays (one column per
        # obstacle).
        self._group_of = np.zeros(O, dtype=int)
        self._row_in_group = np.zeros(O, dtype=int)
        self._rate_columns = []
        for g, (members, *_rest) in enumerate(self._groups):
            obstacles_in = np.arange(O)[members]
            self._group_of[obstacles_in] = g
            self._row_in_group[obstacles_in] = np.arange(obstacles_in.size)
            rates = self._groups[g][4]
            self._rate_columns.append(tuple(r if r.ndim == 1 else r.T.copy() for r in rates))
        self._bounds = self._bounding_arrays()
        # The scalar form and float parameters of each obstacle (None: some obstacle is a
        # user shape, for which there is none).
        self._scalar_forms: list | None = []
        for obstacle in self.obstacles:
            form = SCALAR_RATES.get(type(obstacle))
            if form is None:
                self._scalar_forms = None
                break
            params = tuple(
                tuple(float(c) for c in a) if np.ndim(a) else float(a)
                for a in obstacle._rate_parameters()
            )
            self._scalar_forms.append((form, params))

    def _bounding_arrays(self) -> tuple:
        """The obstacles' bounding rounded boxes (:meth:`Obstacle._bounding_boxes`) as
        arrays ``lo``, ``hi`` ``(3, F, 1)`` and ``ρ`` ``(F, 1)``: the first box of every
        obstacle in order (an obstacle without boxes gets the whole space), then the
        second boxes; ``owner`` ``(F − O,)``, the obstacle of each second box, and the
        obstacle of every box ``(F,)``."""
        first, second, owner = [], [], []
        unbounded = (np.full(3, -np.inf), np.full(3, np.inf), 0.0)
        for o, obstacle in enumerate(self.obstacles):
            boxes = obstacle._bounding_boxes() or (unbounded,)
            if len(boxes) > 2:
                raise ValueError(f"{type(obstacle).__name__}: at most two bounding boxes")
            first.append(boxes[0])
            if len(boxes) == 2:
                second.append(boxes[1])
                owner.append(o)
        boxes = first + second
        lo = np.array([b[0] for b in boxes], dtype=float).reshape(-1, 3).T[:, :, None]
        hi = np.array([b[1] for b in boxes], dtype=float).reshape(-1, 3).T[:, :, None]
        rho = np.array([b[2] for b in boxes], dtype=float).reshape(-1, 1)
        owner = np.array(owner, dtype=int)
        return lo, hi, rho, owner, np.concatenate([np.arange(len(self.obstacles)), owner])

    def _params_for(self, K: int) -> tuple[list, list]:
        """The groups' parameters repeated for ``K`` points, cached per ``K``: point major
        for ``_local`` (pair ``k·n + o``), obstacle major for ``_rates`` (pair ``o·K + k``)."""
        cached = self._per_point.get(K)
        if cached is None:
            local = [
                tuple(np.tile(q, (K,) + (1,) * (q.ndim - 1)) for q in group[3])
                for group in self._groups
            ]
            rates = [
                tuple(np.repeat(q, K, axis=0).T.copy() for q in group[4])  # (M,) or (3, M)
                for group in self._groups
            ]
            cached = self._per_point[K] = (local, rates)
        return cached

    @staticmethod
    def _transforms(R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``R_rows`` ``(3O, 3)`` and ``offset`` ``(3, O, 1)`` with, component-major,
        ``(R_rows pᵀ)[i·O + o, k] − offset[i, o] = (R_WO[o]ᵀ (p_k − p_WO[o]))_i``: row
        ``i·O + o`` of ``R_rows`` is ``(R_WO[o] e_i)ᵀ``, ``offset[:, o] = R_WO[o]ᵀ p_WO[o]``."""
        O = R.shape[0]
        R_rows = np.swapaxes(R, 1, 2).transpose(1, 0, 2).reshape(3 * O, 3)
        offset = np.matmul(p[:, None, :], R)[:, 0, :].T[:, :, None]
        return R_rows, offset

    def _poses_or_default(self, R_WO, p_WO) -> tuple[np.ndarray, np.ndarray]:
        if R_WO is None and p_WO is None:
            return self._default_poses
        return _poses(R_WO, p_WO, len(self.obstacles))

    def distance(
        self, p_WQ: np.ndarray, R_WO: np.ndarray | None = None, p_WO: np.ndarray | None = None
    ) -> ObstacleDistance:
        """Signed distances of ``K`` world points to each of the ``O`` obstacles.

        Args:
            p_WQ: Query points in world, shape ``(K, 3)``.
            R_WO: The obstacles' rotations in world, shape ``(O, 3, 3)`` (None with
                ``p_WO`` None: the default poses).
            p_WO: The obstacles' origins in world, shape ``(O, 3)``.

        Returns:
            ``ObstacleDistance(phi (K, O), grad (K, O, 3), hess (K, O, 3, 3))`` in world:
            entry ``[k, o]`` is what ``obstacles[o].distance`` gives for point ``k``.

        Raises:
            ValueError: naming ``p_WQ``, ``R_WO`` or ``p_WO`` (as :meth:`Obstacle.distance`).
        """
        points = _points(p_WQ)
        R, p = self._poses_or_default(R_WO, p_WO)
        K, O = points.shape[0], len(self.obstacles)
        p_OQ = np.matmul((points[:, None, :] - p[None])[:, :, None, :], R)[:, :, 0, :]
        phi, grad_O, hess_O = np.empty((K, O)), np.empty((K, O, 3)), np.empty((K, O, 3, 3))
        for (members, n, shape, *_, first), params in zip(
            self._groups, self._params_for(K)[0], strict=True
        ):
            local = shape._local if shape is not None else first.distance_local
            result = local(p_OQ[:, members].reshape(K * n, 3), *params)
            phi[:, members] = result.phi.reshape(K, n)
            grad_O[:, members] = result.grad.reshape(K, n, 3)
            hess_O[:, members] = result.hess.reshape(K, n, 3, 3)
        # Back to world: grad_W = R_WO grad_O, hess_W = R_WO hess_O R_WOᵀ (symmetrized).
        grad = np.matmul(R, grad_O[..., None])[..., 0]
        hess = np.matmul(np.matmul(R, hess_O), np.swapaxes(R, 1, 2))
        return ObstacleDistance(phi, grad, 0.5 * (hess + np.swapaxes(hess, -1, -2)))

    @property
    def default_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """The default ``(R_WO (O, 3, 3), p_WO (O, 3))``, read-only."""
        return self._default_poses

    def local_coordinates(
        self,
        p_WQ: np.ndarray,
        v_WQ: np.ndarray,
        R_WO: np.ndarray | None = None,
        p_WO: np.ndarray | None = None,
        w_WO: np.ndarray | None = None,
        v_WO: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every (point, obstacle) pair in the obstacle's frame, component-major.

        Args: as :meth:`distance_and_curvature`.

        Returns:
            ``(R (O, 3, 3), q_O (3, O, K), u_O (3, O, K))``: the obstacles' rotations, the
            points ``R_WOᵀ (p_WQ − p_WO)`` and their velocities relative to the
            obstacle-fixed points, ``R_WOᵀ u`` (:meth:`distance_and_curvature`), per pair.

        Raises:
            ValueError: as :meth:`distance_and_curvature`.
        """
        points = _points(p_WQ)
        velocities = np.asarray(v_WQ, dtype=float)
        if velocities.shape != points.shape:
            raise ValueError(f"v_WQ must have shape {points.shape}; got {velocities.shape}")
        K, O = points.shape[0], len(self.obstacles)
        if R_WO is None and p_WO is None:
            R, R_rows, offset = self._default_transforms
        else:
            R, p = _poses(R_WO, p_WO, O)
            R_rows, offset = self._transforms(R, p)
        q_O = (R_rows @ points.T).reshape(3, O, K) - offset
        v_O = (R_rows @ velocities.T).reshape(3, O, K)
        if w_WO is not None or v_WO is not None:
            if w_WO is None or v_WO is None:
                raise ValueError("w_WO and v_WO must be given together")
            w, v = np.asarray(w_WO, dtype=float), np.asarray(v_WO, dtype=float)
            if w.shape != (O, 3) or v.shape != (O, 3):
                raise ValueError(
                    f"w_WO and v_WO must have shape ({O}, 3); got {w.shape} and {v.shape}"
                )
            # In the obstacle frame: u_O = R_WOᵀ(v_WQ − v_WO) − (R_WOᵀ w_WO) × q_O.
            w_O = np.einsum("oji,oj->io", R, w)[:, :, None]  # (3, O, 1)
            v_O = v_O - np.einsum("oji,oj->io", R, v)[:, :, None]
            v_O = v_O - np.stack(
                [
                    w_O[1] * q_O[2] - w_O[2] * q_O[1],
                    w_O[2] * q_O[0] - w_O[0] * q_O[2],
                    w_O[0] * q_O[1] - w_O[1] * q_O[0],
                ]
            )
        return R, q_O, v_O

    def distance_and_curvature(
        self,
        p_WQ: np.ndarray,
        v_WQ: np.ndarray,
        R_WO: np.ndarray | None = None,
        p_WO: np.ndarray | None = None,
        w_WO: np.ndarray | None = None,
        v_WO: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``phi``, ``grad`` (in world) and the curvature term ``uᵀ hess u`` per pair.

        ``u`` is the point's velocity relative to the obstacle-fixed point at Q:
        ``u = v_WQ − v_WO − w_WO × (p_WQ − p_WO)`` for obstacles moving with angular
        velocity ``w_WO`` and origin velocity ``v_WO``, ``u = v_WQ`` for static ones.
        What a distance task map needs (``s̈ = gradᵀ u̇ + uᵀ hess u``), without forming
        the Hessians: ``uᵀ hess_W u = u_Oᵀ hess_O u_O`` with ``u_O = R_WOᵀ u``, and each
        shape evaluates ``u_Oᵀ hess_O u_O`` from its region expressions directly.
        Evaluated component-major (an array per coordinate, contiguous over the pairs).

        Args:
            p_WQ: Query points in world, shape ``(K, 3)``.
            v_WQ: Their velocities in world, shape ``(K, 3)``.
            R_WO: The obstacles' rotations in world, shape ``(O, 3, 3)`` (None with
                ``p_WO`` None: the default poses).
            p_WO: The obstacles' origins in world, shape ``(O, 3)``.
            w_WO: The obstacles' angular velocities in world, ``(O, 3)`` (None with
                ``v_WO`` None: static obstacles).
            v_WO: The velocities of the obstacles' origins in world, ``(O, 3)``.

        Returns:
            ``(phi (K, O), grad (K, O, 3), curvature (K, O))``.

        Raises:
            ValueError: naming ``p_WQ``, ``R_WO`` or ``p_WO`` (as :meth:`Obstacle.distance`);
                ``v_WQ`` if it is not of the shape of ``p_WQ``; ``w_WO`` or ``v_WO`` if
                one is given without the other or not of shape ``(O, 3)``.
        """
        R, q_O, v_O = self.local_coordinates(p_WQ, v_WQ, R_WO, p_WO, w_WO, v_WO)
        O, K = q_O.shape[1:]
        phi, grad_O, curvature = np.empty((O, K)), np.empty((3, O, K)), np.empty((O, K))
        for (members, n, shape, *_, first), params in zip(
            self._groups, self._params_for(K)[1], strict=True
        ):
            q = q_O[:, members].reshape(3, n * K)  # pair o·K + k (a view for a slice)
            v = v_O[:, members].reshape(3, n * K)
            if shape is not None:
                phi_g, g, curvature_g = shape._rates(q, v, *params)
            else:  # a user shape: from its Hessians
                phi_g, g, curvature_g = _user_rates(first, q, v)
            phi[members] = phi_g.reshape(n, K)
            grad_O[:, members] = g.reshape(3, n, K)
            curvature[members] = curvature_g.reshape(n, K)
        grad = np.einsum("oij,jok->koi", R, grad_O)  # grad_W = R_WO grad_O
        return phi.T, grad, curvature.T

    def lower_bounds(self, q_O: np.ndarray) -> np.ndarray:
        """A lower bound ``b`` of the signed distance of every pair, where it is positive.

        ``b`` is the largest distance from the point to one of the obstacle's bounding
        rounded boxes (:meth:`Obstacle._bounding_boxes`, ``‖max(lo − q, q − hi, 0)‖ − ρ``),
        so ``b > 0`` puts the point outside the solid and ``phi ≥ b`` (``b ≤ 0`` says
        nothing). Exact (``b = phi`` up to rounding) outside spheres, capsules, boxes and
        half-spaces; outside a cylinder below ``phi`` by at most ``(√2 − 1)·r`` near its
        rims. A user shape without bounding boxes gets ``b = 0``.

        Args:
            q_O: The points in the obstacles' frames, ``(3, O, K)``
                (:meth:`local_coordinates`).

        Returns:
            ``b`` of shape ``(O, K)``.
        """
        lo, hi, rho, owner, box_of = self._bounds
        O = len(self.obstacles)
        q = q_O if owner.size == 0 else q_O[:, box_of]
        e = np.maximum(lo - q, q - hi)
        np.maximum(e, 0.0, out=e)
        bound = np.sqrt(np.einsum("ifk,ifk->fk", e, e)) - rho
        out = bound[:O]
        out[owner] = np.maximum(out[owner], bound[O:])
        return out

    def bound_limits(self, limit: np.ndarray) -> np.ndarray:
        """``limit`` ``(O, K)`` prepared for :meth:`below`: per bounding box, the square of
        ``limit + ρ`` with its sign, ``(F, K)``."""
        _, _, rho, owner, box_of = self._bounds
        limit = np.asarray(limit, dtype=float)
        shifted = (limit if owner.size == 0 else limit[box_of]) + rho  # ±inf stay ±inf
        return shifted * np.abs(shifted)

    def below(self, q_O: np.ndarray, limits: np.ndarray) -> np.ndarray:
        """Whether :meth:`lower_bounds` is below ``limit``, per pair: ``(O, K)`` booleans.

        The same test as ``lower_bounds(q_O) < limit`` with ``limits =
        bound_limits(limit)``, on squared distances: ``‖max(lo − q, q − hi, 0)‖ − ρ < L``
        iff ``‖·‖² < (L + ρ)·|L + ρ|``, and ``max(b₁, b₂) < L`` iff both are (the two
        boxes of a cylinder). It can differ from it only by rounding at the limit.

        Args:
            q_O: The points in the obstacles' frames, ``(3, O, K)``.
            limits: :meth:`bound_limits` of the limits.
        """
        lo, hi, _, owner, box_of = self._bounds
        O = len(self.obstacles)
        q = q_O if owner.size == 0 else q_O[:, box_of]
        e = np.maximum(lo - q, q - hi)
        np.maximum(e, 0.0, out=e)
        inside = np.einsum("ifk,ifk->fk", e, e) < limits
        out = inside[:O]
        if owner.size:
            out[owner] &= inside[O:]
        return out

    def distance_and_curvature_at(
        self, q: np.ndarray, u: np.ndarray, obstacle: np.ndarray, R: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`distance_and_curvature` of ``M`` chosen (point, obstacle) pairs.

        The same closed forms on the same local coordinates, so the same values pair for
        pair; one call per shape type that has chosen pairs.

        Args:
            q: The pairs' points in their obstacle's frame, ``(3, M)`` (columns of
                :meth:`local_coordinates`' ``q_O``).
            u: Their relative velocities in that frame, ``(3, M)`` (of its ``u_O``).
            obstacle: Each pair's obstacle, ``(M,)`` integers.
            R: The obstacles' rotations in world, ``(O, 3, 3)``.

        Returns:
            ``(phi (M,), grad (M, 3) in world, curvature (M,))``.
        """
        M = obstacle.size
        forms = self._scalar_forms
        if forms is not None and M <= SCALAR_MAX_PAIRS:  # a few pairs: one at a time
            rates = np.array(
                [
                    forms[o][0](*q_k, *u_k, *forms[o][1])
                    for o, q_k, u_k in zip(
                        obstacle.tolist(), q.T.tolist(), u.T.tolist(), strict=True
                    )
                ]
            ).reshape(M, 5)
            grad = np.einsum("mij,mj->mi", R[obstacle], rates[:, 1:4])
            return rates[:, 0], grad, rates[:, 4]
        groups = self._group_of[obstacle]
        phi, grad_O, curvature = np.empty(M), np.empty((3, M)), np.empty(M)
        for g, (_members, _n, shape, *_, first) in enumerate(self._groups):
            chosen = np.flatnonzero(groups == g) if len(self._groups) > 1 else slice(None)
            if type(chosen) is not slice and chosen.size == 0:
                continue
            q_g, u_g = q[:, chosen], u[:, chosen]
            if shape is not None:
                rows = self._row_in_group[obstacle[chosen]]
                params = tuple(c[..., rows] for c in self._rate_columns[g])
                phi[chosen], grad_O[:, chosen], curvature[chosen] = shape._rates(q_g, u_g, *params)
            else:
                phi[chosen], grad_O[:, chosen], curvature[chosen] = _user_rates(first, q_g, u_g)
        grad = np.einsum("mij,jm->mi", R[obstacle], grad_O)  # grad_W = R_WO grad_O
        return phi, grad, curvature


def _box_distance(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``‖max(lo − q, q − hi, 0)‖`` over the first axis: the distance to the box."""
    e = np.maximum(lo - q, q - hi)
    np.maximum(e, 0.0, out=e)
    return np.sqrt(np.einsum("i...,i...->...", e, e))


def _user_rates(obstacle: Obstacle, q: np.ndarray, v: np.ndarray) -> tuple:
    """``_rates`` of a shape without the batching hooks, from its Hessians."""
    result = obstacle.distance_local(q.T)
    curvature = np.einsum("ki,kij,kj->k", v.T, result.hess, v.T)
    return result.phi, result.grad.T, curvature


__all__ = ["ObstacleSet"]
