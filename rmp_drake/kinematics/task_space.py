"""The value of every task space of :class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps`:
``K`` instances of one kind as a :class:`TaskSpaceBatch` (also importable from
:mod:`rmp_drake.kinematics.task_maps`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TaskSpaceBatch:
    """``K`` instances of one kind of task space at the current state.

    Attributes:
        y: Coordinates, ``(K, m)``.
        yd: Velocities ``J v``, ``(K, m)``.
        J: Jacobians with respect to ``v``, ``(K, m, nv)``.
        Jdot_v: Bias accelerations ``J̇v``, ``(K, m)``.
        instances: ``None`` when the rows are every instance of the kind, in order; else
            which instances the rows are, ``(K,)`` increasing (an active set:
            :meth:`~rmp_drake.kinematics.task_maps.PlantTaskMaps.compute` with ``active_only``).
    """

    y: np.ndarray
    yd: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    instances: np.ndarray | None = None
