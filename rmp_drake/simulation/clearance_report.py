"""The clearance part of a run's report: exact minima, approaches below a margin, collisions.

Shared by the demo (:mod:`rmp_drake.simulation.runner`) and the benchmark: every logged
state is checked with :class:`~rmp_drake.evaluation.clearance.ClearanceChecker` (the real link
collision geometry, not the control-point spheres), robot against obstacles and robot
against itself (arm against arm, arms against the body, within an arm; SceneGraph's
collision filters honoured). Consecutive logged steps in which one pair stays below the
margin form one :class:`Approach`; an approach at or below zero is a collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram

from rmp_drake.evaluation.clearance import (
    CLEARANCE_MARGIN,
    OBSTACLE_CATEGORY,
    ClearanceChecker,
    CrossCheck,
)
from rmp_drake.yumi.model import (
    ARMS,
    OBSTACLE_PREFIX,
    arm_body_names,
)

__all__ = [
    "ARM_ARM_CATEGORY",
    "Approach",
    "ClearanceSummary",
    "clearance_lines",
    "summarize_clearance",
    "yumi_clearance_checker",
]

#: Category of the pairs between the YuMi's two arms.
ARM_ARM_CATEGORY = "left–right"


def yumi_clearance_checker(
    plant: MultibodyPlant, scene_graph: SceneGraph, diagram: Diagram | None = None
) -> ClearanceChecker:
    """The checker of a YuMi scene: groups ``right``/``left`` (the arms' bodies) and ``body``.

    Args:
        plant: The finalized plant with the YuMi and the scene (:func:`add_yumi_with_scene`).
        scene_graph: Its SceneGraph.
        diagram: The diagram holding both (for the SceneGraph cross-check).
    """
    groups = {name: arm for arm in ARMS for name in arm_body_names(arm)}
    return ClearanceChecker(
        plant, scene_graph, obstacle_prefix=OBSTACLE_PREFIX, groups=groups, diagram=diagram
    )


@dataclass(frozen=True)
class Approach:
    """One pair's consecutive logged steps closer than the margin.

    Attributes:
        geometry_a: The robot geometry (SceneGraph name).
        geometry_b: The obstacle or other robot geometry.
        category: ``robot–obstacle`` or the robot groups, e.g. ``left–right``.
        start: Time of the first step below the margin (s).
        end: Time of the last one (s).
        steps: Logged steps below the margin.
        time: Time of the closest step (s).
        distance: The smallest signed distance (m); ``<= 0`` is a collision.
    """

    geometry_a: str
    geometry_b: str
    category: str
    start: float
    end: float
    steps: int
    time: float
    distance: float

    @property
    def collision(self) -> bool:
        """Contact or penetration (signed distance ``<= 0``) at some step."""
        return self.distance <= 0.0


@dataclass
class ClearanceSummary:
    """Exact clearances of a run, every logged step.

    Attributes:
        times: Logged times (s), ``(N,)``.
        minimum: Per category, the smallest signed distance per step (m), ``(N,)``.
        closest: Per category, the names ``(geometry_a, geometry_b)`` of the closest pair
            per step, as an index into :attr:`pair_names` ``(N,)``.
        pair_names: Names of the checker's pairs.
        approaches: Every approach below the margin, in time order.
        margin: The margin (m).
        evaluated: Exact pair evaluations made.
        uncertified: Positive clearances not certified to the checker's tolerance (lower
            bounds).
        cross_check: SceneGraph against the exact values (``None`` when not run).
    """

    times: np.ndarray
    minimum: dict[str, np.ndarray]
    closest: dict[str, np.ndarray]
    pair_names: tuple[tuple[str, str], ...]
    approaches: list[Approach] = field(default_factory=list)
    margin: float = CLEARANCE_MARGIN
    evaluated: int = 0
    uncertified: int = 0
    cross_check: CrossCheck | None = None

    def series(self, which: str) -> np.ndarray:
        """``"robot–obstacle"``, ``"robot–robot"`` (every robot pair) or a category, ``(N,)``."""
        if which == "robot–robot":
            rows = [v for k, v in self.minimum.items() if k != OBSTACLE_CATEGORY]
            return np.min(rows, axis=0) if rows else np.full(self.times.shape, np.inf)
        if which not in self.minimum:
            raise ValueError(
                f"unknown clearance series {which!r}; valid: "
                f"{['robot–robot', *sorted(self.minimum)]}"
            )
        return self.minimum[which]

    def worst(self, which: str) -> tuple[float, float, str, str]:
        """``(distance, time, geometry_a, geometry_b)`` of the smallest value of a series."""
        values = self.series(which)
        if values.size == 0 or not np.isfinite(values).any():
            return math.inf, math.nan, "-", "-"
        i = int(np.argmin(values))
        categories = (
            [c for c in self.minimum if c != OBSTACLE_CATEGORY]
            if which == "robot–robot"
            else [which]
        )
        c = min(categories, key=lambda c: self.minimum[c][i])
        a, b = self.pair_names[int(self.closest[c][i])]
        return float(values[i]), float(self.times[i]), a, b

    def in_collision(self, which: str | None = None) -> np.ndarray:
        """Per logged step, contact or penetration (signed distance ``<= 0``), ``(N,)``.

        Args:
            which: A series of :meth:`series` (e.g. ``"robot–obstacle"``: the benchmark's
                collisions); ``None``: any pair, robot–obstacle or robot–robot.
        """
        if which is None:
            rows = list(self.minimum.values())
            return np.min(rows, axis=0) <= 0.0 if rows else np.zeros(self.times.shape, bool)
        return self.series(which) <= 0.0

    def collision_intensity(self, which: str | None = None) -> float:
        """The fraction of logged steps in collision (the benchmark's collision intensity)."""
        hits = self.in_collision(which)
        return float(hits.mean()) if hits.size else 0.0

    @property
    def collision_free(self) -> bool:
        """No contact or penetration (robot–obstacle or robot–robot) at any logged step."""
        return not bool(self.in_collision().any())


def _approaches(checker: ClearanceChecker, times: np.ndarray, result) -> list[Approach]:
    """Groups the (state, pair) values below the margin into runs of consecutive steps."""
    out = []
    order = np.lexsort((result.below_state, result.below_pair))  # by pair, then state
    s, k, d = (a[order] for a in (result.below_state, result.below_pair, result.below_distance))
    if s.size == 0:
        return out
    new = np.ones(s.size, dtype=bool)
    new[1:] = (k[1:] != k[:-1]) | (s[1:] != s[:-1] + 1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], s.size)
    for i, j in zip(starts, ends, strict=True):
        m = i + int(np.argmin(d[i:j]))
        pair = checker.pairs[int(k[i])]
        a, b = checker.pair_names(pair.index)
        out.append(
            Approach(
                a, b, pair.category, float(times[s[i]]), float(times[s[j - 1]]), int(j - i),
                float(times[s[m]]), float(d[m]),
            )
        )  # fmt: skip
    return sorted(out, key=lambda e: (e.start, e.geometry_a, e.geometry_b))


def summarize_clearance(
    checker: ClearanceChecker,
    times: np.ndarray,
    q: np.ndarray,
    *,
    margin: float = CLEARANCE_MARGIN,
    scene_graph_stride: int = 0,
) -> ClearanceSummary:
    """Checks every logged state exactly and summarizes it.

    Args:
        checker: The scene's checker (:func:`yumi_clearance_checker`).
        times: Logged times ``(N,)`` (s).
        q: Logged positions ``(N, nq)``.
        margin: Approaches closer than this (m) are listed.
        scene_graph_stride: Cross-check SceneGraph at every ``stride``-th step (0: not at
            all); needs the checker's diagram.

    Returns:
        The :class:`ClearanceSummary`.
    """
    result = checker.check(q, margin)
    cross = None
    if scene_graph_stride > 0:
        cross = checker.cross_check_scene_graph(q, stride=scene_graph_stride)
    names = tuple(checker.pair_names(p.index) for p in checker.pairs)
    return ClearanceSummary(
        np.asarray(times, dtype=float),
        result.minimum,
        result.closest,
        names,
        _approaches(checker, np.asarray(times, dtype=float), result),
        margin,
        result.evaluated,
        result.uncertified,
        cross,
    )


def _short(name: str) -> str:
    return name.split("::", 1)[-1]


def clearance_lines(
    summary: ClearanceSummary,
    *,
    verbose: bool = False,
    moving_clearance: np.ndarray | None = None,
    collision_free: bool | None = None,
) -> list[str]:
    """The report's clearance lines: minima, every approach below the margin, collisions.

    The last line, ``collision: none`` or ``collision: YES``, says whether any measured
    distance was at or below zero: the exact link clearances of ``summary`` and, when
    given, the distances to the moving spheres.

    Args:
        summary: The run's :class:`ClearanceSummary`.
        verbose: Add the SceneGraph cross-check counters and the checker's statistics.
        moving_clearance: The smallest signed distance from the robot to any moving sphere
            per logged step (m), ``(N,)``, at ``summary.times``; ``None`` without spheres.
        collision_free: The run's own verdict on the same distances (e.g.
            ``DemoResult.collision_free``); when ``None``, computed here from them.
    """
    lines = ["minimum clearance of the link collision geometry (exact, every logged step):"]
    rows = [("robot–obstacle", OBSTACLE_CATEGORY), ("robot–robot", "robot–robot")]
    if ARM_ARM_CATEGORY in summary.minimum:
        rows.append(("arm–arm", ARM_ARM_CATEGORY))
    for label, which in rows:
        d, t, a, b = summary.worst(which)
        if math.isinf(d):
            lines.append(f"  {label:15s} -")
        else:
            lines.append(
                f"  {label:15s} {1000 * d:8.2f} mm  t = {t:6.3f} s  {_short(a)} / {_short(b)}"
            )
    moving_hits = 0
    if moving_clearance is not None and len(moving_clearance):
        i = int(np.argmin(moving_clearance))
        d = float(moving_clearance[i])
        lines.append(
            f"  {'robot–moving':15s} {1000 * d:8.2f} mm  t = {float(summary.times[i]):6.3f} s"
            "  (moving spheres)"
        )
        moving_hits = int(np.count_nonzero(moving_clearance <= 0.0))
    below = [e for e in summary.approaches if not e.collision]
    hits = [e for e in summary.approaches if e.collision]
    lines.append(
        f"clearance margin {1000 * summary.margin:.1f} mm: {len(below)} approach(es) below it, "
        f"{len(hits)} collision(s)"
    )
    if moving_hits:
        lines.append(f"  COLLISION with a moving sphere at {moving_hits} logged step(s)")
    for e in summary.approaches:
        tag = "COLLISION" if e.collision else "WARNING"
        span = f"{e.start:.3f}-{e.end:.3f} s, {e.steps} step(s)"
        lines.append(
            f"  {tag} t = {e.time:.3f} s ({span}): {_short(e.geometry_a)} / "
            f"{_short(e.geometry_b)} [{e.category}] {1000 * e.distance:.3f} mm"
        )
    if collision_free is None:
        collision_free = summary.collision_free and moving_hits == 0
    lines.append(f"collision: {'none' if collision_free else 'YES'}")
    if verbose:
        lines.append(
            f"clearance checker: {summary.evaluated} exact pair evaluations, "
            f"{summary.uncertified} uncertified"
        )
        cc = summary.cross_check
        if cc is None:
            lines.append("SceneGraph cross-check: not run")
        else:
            worst = max(
                (abs(s - e) for _, _, s, e in cc.disagreements if math.isfinite(s)), default=0.0
            )
            missed = sum(1 for _, _, s, _ in cc.disagreements if not math.isfinite(s))
            lines.append(
                f"SceneGraph cross-check: {cc.states} states, {cc.compared} pair values compared, "
                f"{len(cc.disagreements)} disagreements > {1000 * cc.tolerance:.2f} mm "
                f"(largest {1000 * worst:.3f} mm, {missed} pairs missed), "
                f"{cc.exceptions} FCL exceptions; the exact values are used"
            )
    return lines
