"""The distance kinds of :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps` evaluated from
its plan: control point to obstacle (``"distance"``), control-point pair
(``"pair_distance"``) and control point to a perceived world (``"perceived_distance"``),
in full or as active sets.

:class:`DistanceKinds` holds what the distances need beyond the plan (the obstacles'
names for errors, each instance's active-set cut-off and the
:class:`~rmp_drake.kinematics.active_sets.ActiveDistances` built from them) and assembles the
spaces from the control points' space of the same step with
:mod:`rmp_drake.kinematics.distance_spaces` (obstacle distances: one call per shape type for
all (point, obstacle) pairs, :class:`~rmp_drake.geometry.obstacle_set.ObstacleSet`).
"""

from __future__ import annotations

import numpy as np

from rmp_drake.geometry.point_set_distance import perceived_distance_space
from rmp_drake.kinematics.active_sets import ActiveDistances
from rmp_drake.kinematics.distance_spaces import (
    obstacle_distance_space,
    pair_distance_space,
)
from rmp_drake.kinematics.plan import EvaluationPlan
from rmp_drake.kinematics.task_space import TaskSpaceBatch

#: The distance kinds that can be active sets.
ACTIVE_KINDS = ("distance", "pair_distance")


class DistanceKinds:
    """The distance spaces of one :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps`.

    Args:
        obstacles: The task maps' obstacle list (the same list object: registrations made
            later are seen), for the obstacles' count and names.
    """

    def __init__(self, obstacles: list) -> None:
        self.obstacles = obstacles
        #: Per distance kind, the cut-off of each instance (set_cutoffs), and the
        #: ActiveDistances built from them for the current plan.
        self._cutoffs: dict[str, np.ndarray] = {}
        self._active: tuple[tuple, ActiveDistances] | None = None

    def set_cutoffs(self, kind: str, cutoffs: np.ndarray, sizes: dict[str, int]) -> None:
        """Sets the active-set cut-offs of ``kind`` (see
        :meth:`~rmp_drake.kinematics.task_maps.PlantTaskMaps.set_active_cutoffs`).

        Args:
            kind: One of ``sizes``' kinds.
            cutoffs: One value per instance of the kind (m), no NaN.
            sizes: The number of instances of each kind of :data:`ACTIVE_KINDS`.

        Raises:
            ValueError: for another kind, a wrong number of values, or a NaN.
        """
        if kind not in sizes:
            raise ValueError(f"active sets are for the kinds {list(sizes)}; got {kind!r}")
        cutoffs = np.array(cutoffs, dtype=float)
        if cutoffs.shape != (sizes[kind],) or np.isnan(cutoffs).any():
            raise ValueError(
                f"{kind}: cutoffs must be {sizes[kind]} values (one per instance), no NaN; "
                f"got shape {cutoffs.shape}"
            )
        self._cutoffs[kind] = cutoffs
        self._active = None

    def cutoffs(self, kind: str) -> np.ndarray | None:
        """The cut-offs :meth:`set_cutoffs` gave ``kind`` (a read-only copy), or ``None``."""
        cutoffs = self._cutoffs.get(kind)
        if cutoffs is None:
            return None
        cutoffs = cutoffs.copy()
        cutoffs.flags.writeable = False
        return cutoffs

    def active(self, plan: EvaluationPlan) -> ActiveDistances:
        """The :class:`~rmp_drake.kinematics.active_sets.ActiveDistances` of the plan's
        registrations and the cut-offs (instances without a declared cut-off are always
        active).

        Raises:
            RuntimeError: if instances were registered after the cut-offs were set.
        """
        cached = self._active
        if cached is not None and cached[0] == plan.key:
            return cached[1]
        sizes = (plan.radii.size * len(self.obstacles), plan.pair_a.size)
        cutoffs = [
            self._cutoffs.get(kind, np.full(size, np.inf))
            for kind, size in zip(ACTIVE_KINDS, sizes, strict=True)
        ]
        if any(c.size != size for c, size in zip(cutoffs, sizes, strict=True)):
            raise RuntimeError(
                "PlantTaskMaps: instances were registered after set_active_cutoffs; set the "
                "cut-offs again"
            )
        active = ActiveDistances(
            plan.radii,
            len(self.obstacles),
            cutoffs[0],
            plan.pair_a,
            plan.pair_b,
            plan.pair_radii,
            cutoffs[1],
        )
        self._active = (plan.key, active)
        return active

    def _obstacle_arrays(self, plan: EvaluationPlan, X_WO, V_WO):
        """``(R_WO, p_WO, w_WO, v_WO)`` from the pose and velocity lists (``None``: default
        poses / static)."""
        O = len(self.obstacles)
        R_WO = p_WO = w_WO = v_WO = None  # the registered poses; static
        if X_WO is not None:
            if len(X_WO) != O:
                raise ValueError(f"expected {O} obstacle poses, got {len(X_WO)}")
            R_WO = np.array([X.rotation().matrix() for X in X_WO])
            p_WO = np.array([X.translation() for X in X_WO])
        if V_WO is not None:
            if len(V_WO) != O:
                raise ValueError(f"expected {O} obstacle velocities, got {len(V_WO)}")
            V = np.array([V.get_coeffs() for V in V_WO], dtype=float).reshape(O, 6)
            if not np.all(np.isfinite(V)):
                o = int(np.argwhere(~np.isfinite(V))[0, 0])
                raise ValueError(
                    f"obstacle {self.obstacles[o].name!r}: non-finite spatial velocity {V[o]}"
                )
            if np.any(V):
                w_WO, v_WO = V[:, :3], V[:, 3:]
                if p_WO is None:
                    R_WO, p_WO = plan.obstacle_set.default_poses
        return R_WO, p_WO, w_WO, v_WO

    def obstacle_distances(
        self, plan: EvaluationPlan, points: TaskSpaceBatch, X_WO, V_WO=None, active=None
    ) -> TaskSpaceBatch:
        """``s = φ_O(p_WC) − r_C`` for every (control point, obstacle) pair
        (:func:`~rmp_drake.kinematics.distance_spaces.obstacle_distance_space`), or the active
        ones.

        Args:
            plan: The task maps' current plan.
            points: The control points' space of the same step.
            X_WO: Obstacle poses in registration order (``None``: their default poses).
            V_WO: Obstacle spatial velocities (``None``: static).
            active: The :class:`~rmp_drake.kinematics.active_sets.ActiveDistances` to evaluate
                (``None``: every pair).

        Raises:
            ValueError: if ``X_WO`` or ``V_WO`` does not have one entry per obstacle, or a
                velocity is not finite (naming the obstacle).
        """
        poses_and_velocities = self._obstacle_arrays(plan, X_WO, V_WO)
        if active is not None:
            space, instances = active.obstacle_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.obstacle_set,
                *poses_and_velocities,
            )
            return TaskSpaceBatch(*space, instances)
        return TaskSpaceBatch(
            *obstacle_distance_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.radii,
                plan.obstacle_set,
                *poses_and_velocities,
            )
        )

    def pair_distances(
        self, plan: EvaluationPlan, points: TaskSpaceBatch, active=None
    ) -> TaskSpaceBatch:
        """``s = ‖p_WA − p_WB‖ − r_a − r_b`` for every registered control-point pair
        (:func:`~rmp_drake.kinematics.distance_spaces.pair_distance_space`), or the active ones
        (``active``, as for :meth:`obstacle_distances`)."""
        if active is not None:
            space, instances = active.pair_space(points.y, points.yd, points.J, points.Jdot_v)
            return TaskSpaceBatch(*space, instances)
        return TaskSpaceBatch(
            *pair_distance_space(
                points.y,
                points.yd,
                points.J,
                points.Jdot_v,
                plan.pair_a,
                plan.pair_b,
                plan.pair_radii,
            )
        )

    @staticmethod
    def perceived_distances(plan: EvaluationPlan, points: TaskSpaceBatch, field) -> TaskSpaceBatch:
        """``s = φ(p_WC) − r_C`` of every control point to a perceived world ``field``
        (see :meth:`~rmp_drake.kinematics.task_maps.PlantTaskMaps.perceived_distances`)."""
        return TaskSpaceBatch(
            *perceived_distance_space(
                points.y, points.yd, points.J, points.Jdot_v, plan.radii, field
            )
        )
