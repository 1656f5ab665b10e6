"""Geometric validity checks of a scenario: clearances and reachability (Drake IK).

:func:`check_scenario` checks the protocol of the generated benchmark files
(``sims/make_scenarios.py``); it returns the list of problems found (empty = valid):

* the values are valid (:func:`rmp_drake.scenario.validate_scenario`);
* every cylinder stands on the table top (bottom at the table's top face);
* ``q0`` is within the joint limits and collision-free with a clearance of at
  least :data:`Q0_CLEARANCE` (self-collision, with Drake's and the model's
  collision filters, and robot-obstacle);
* no target is inside an obstacle: every target is at least
  :data:`TARGET_MARGIN` from every cylinder's surface and above the table top;
* in ``"trials"`` mode (the benchmark), every target is on the far side of the
  obstacle field (its x beyond every cylinder's centre) and on its arm's side
  (right arm: y < 0, left arm: y > 0);
* every phase is reachable: there is a posture with the TCP frame of each
  targeted arm at its target position (within :data:`IK_POSITION_TOL`) and
  orientation (within :data:`IK_ORIENTATION_TOL`, when given), within joint
  limits, with every collision pair (self and obstacles) at least
  :data:`IK_CLEARANCE` apart, the other arm held at ``q0``. Such a posture is
  searched with Drake ``InverseKinematics`` (position, orientation and
  ``MinimumDistanceLowerBoundConstraint``; initial guess ``q0``, then a few
  deterministic random restarts). The generator stores the posture found in
  each target's ``q_ik``; a stored posture is verified instead of searched,
  which makes the check fast and independent of the solver's luck.

The milder checks every command runs before simulating (:func:`validate_for_run`,
:class:`Problem`, :func:`arm_reach` and their limits) live in
:mod:`rmp_drake.preflight`; they are importable from here too.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from rmp_drake.scenario import (
    Box,
    Cylinder,
    Scenario,
    ScenarioError,
    Target,
    targets_by_phase,
    validate_scenario,
)
from rmp_drake.scenario_file import cut_name
from rmp_drake.yumi import (
    YumiScene,
    arm_position_indices,
    build_yumi_scene,
    tcp_frame_name,
)

#: Names defined in :mod:`rmp_drake.preflight` and importable from here (resolved
#: lazily by :func:`__getattr__`: preflight imports this module).
_PREFLIGHT_NAMES = (
    "MAX_EXTENT",
    "MAX_LOGGED_SAMPLES",
    "Problem",
    "REACH_SLACK",
    "arm_reach",
    "validate_for_run",
)

__all__ = [
    "IK_CLEARANCE",
    "IK_ORIENTATION_TOL",
    "IK_POSITION_TOL",
    "IK_RESTARTS",
    "Q0_CLEARANCE",
    "TARGET_MARGIN",
    "check_phase_reachable",
    "phase_posture",
    "posture_problems",
    "check_q0",
    "check_scenario",
    "check_target_placement",
    "min_distance",
    "point_box_distance",
    "point_cylinder_distance",
    "solve_targets_ik",
    "table_top_z",
    *_PREFLIGHT_NAMES,
]


#: Minimum distance (m) from every target to every cylinder surface and the table top.
TARGET_MARGIN = 0.05
#: Minimum distance (m) between collision geometries at q0.
Q0_CLEARANCE = 0.02
#: Minimum distance (m) between collision geometries in an IK solution.
IK_CLEARANCE = 0.01
#: TCP position tolerance (m) of an IK solution (per axis).
IK_POSITION_TOL = 1e-3
#: TCP orientation tolerance (rad) of an IK solution.
IK_ORIENTATION_TOL = 0.02
#: Number of random restarts after the q0 initial guess fails.
IK_RESTARTS = 6


def point_cylinder_distance(p_W: np.ndarray, cylinder: Cylinder) -> float:
    """Signed distance from a point to a vertical cylinder's surface (negative inside).

    Args:
        p_W: the point in world, shape (3,).
        cylinder: the cylinder (axis = world z).
    """
    d = np.asarray(p_W, float) - np.asarray(cylinder.p_WC, float)
    dr = math.hypot(d[0], d[1]) - cylinder.radius
    dz = abs(d[2]) - cylinder.length / 2
    if dr <= 0 and dz <= 0:
        return max(dr, dz)
    return math.hypot(max(dr, 0.0), max(dz, 0.0))


def point_box_distance(p_W: np.ndarray, box: Box) -> float:
    """Signed distance from a point to an axis-aligned box's surface (negative inside).

    Args:
        p_W: the point in world, shape (3,).
        box: the box.
    """
    q = np.abs(np.asarray(p_W, float) - np.asarray(box.p_WB, float)) - np.asarray(box.size) / 2
    outside = np.linalg.norm(np.maximum(q, 0.0))
    return float(outside if outside > 0 else q.max())


def table_top_z(scenario: Scenario) -> float:
    """Return the z of the table's top face."""
    return scenario.table.p_WB[2] + scenario.table.size[2] / 2


def min_distance(scene: YumiScene, q: np.ndarray, max_distance: float = 1.0):
    """Smallest signed distance between unfiltered collision geometries at ``q``.

    Args:
        scene: a built :class:`rmp_drake.yumi.YumiScene`.
        q: plant positions (14).
        max_distance: pairs farther apart than this are ignored.

    Returns:
        ``(distance, name_A, name_B)`` of the closest pair, or
        ``(inf, "", "")`` when no pair is within ``max_distance``.
    """
    context = scene.diagram.CreateDefaultContext()
    scene.plant.SetPositions(scene.plant.GetMyMutableContextFromRoot(context), q)
    query = scene.scene_graph.get_query_output_port().Eval(
        scene.scene_graph.GetMyContextFromRoot(context)
    )
    inspector = query.inspector()
    best = (math.inf, "", "")
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
        if pair.distance < best[0]:
            best = (pair.distance, inspector.GetName(pair.id_A), inspector.GetName(pair.id_B))
    return best


def check_q0(scenario: Scenario, scene: YumiScene) -> list[str]:
    """Problems with the scenario's q0: joint limits and clearance.

    Args:
        scenario: the scenario.
        scene: the scenario's built scene (:func:`rmp_drake.yumi.build_yumi_scene`).
    """
    problems = []
    q0 = np.asarray(scenario.q0, float)
    lo = scene.plant.GetPositionLowerLimits()
    hi = scene.plant.GetPositionUpperLimits()
    names = scene.plant.GetPositionNames(scene.model, always_add_suffix=False)
    for k in np.flatnonzero((q0 < lo) | (q0 > hi)):
        problems.append(f"q0[{k}] ({names[k]}) = {q0[k]} outside [{lo[k]}, {hi[k]}]")
    d, a, b = min_distance(scene, q0, max_distance=Q0_CLEARANCE + 0.01)
    if d < Q0_CLEARANCE:
        problems.append(
            f"q0: {cut_name(a)} and {cut_name(b)} are {d:.4f} m apart (< {Q0_CLEARANCE} m)"
        )
    return problems


def check_target_placement(scenario: Scenario, index: int) -> list[str]:
    """Problems with where a target is: obstacle margins, far side, arm side.

    Args:
        scenario: the scenario.
        index: the target's index in ``scenario.targets``.
    """
    tg = scenario.targets[index]
    where = f"targets[{index}] ({cut_name(tg.name)})"
    p = np.asarray(tg.p_WT, float)
    problems = []
    for cyl in scenario.obstacles:
        d = point_cylinder_distance(p, cyl)
        if d < TARGET_MARGIN:
            problems.append(
                f"{where}: {d:.4f} m from obstacle {cut_name(cyl.name)} (< {TARGET_MARGIN} m)"
            )
    height = p[2] - table_top_z(scenario)
    if height < TARGET_MARGIN:
        problems.append(f"{where}: {height:.4f} m above the table top (< {TARGET_MARGIN} m)")
    if scenario.mode == "trials":
        if scenario.obstacles:
            x_far = max(c.p_WC[0] for c in scenario.obstacles)
            if p[0] <= x_far:
                problems.append(
                    f"{where}: x = {p[0]:.3f} is not beyond the obstacle field (x > {x_far:.3f})"
                )
        if (tg.arm == "right" and p[1] >= 0) or (tg.arm == "left" and p[1] <= 0):
            problems.append(f"{where}: y = {p[1]:.3f} is on the wrong side for the {tg.arm} arm")
    return problems


def phase_posture(scenario: Scenario, phase: int, plant) -> np.ndarray | None:
    """Assemble a phase's stored reachability certificate (``Target.q_ik``).

    Args:
        scenario: the scenario.
        phase: the phase number.
        plant: a finalized plant holding the YuMi.

    Returns:
        ``q0`` with each of the phase's targeted arms set to its target's
        ``q_ik``, or None if the phase has no targets or one lacks ``q_ik``.
    """
    targets = targets_by_phase(scenario).get(phase, [])
    if not targets or any(not tg.q_ik for tg in targets):
        return None
    q = np.asarray(scenario.q0, float).copy()
    for tg in targets:
        q[arm_position_indices(plant, tg.arm)] = tg.q_ik
    return q


def posture_problems(
    scene: YumiScene,
    targets: list[Target],
    q: np.ndarray,
    q_start: np.ndarray,
    *,
    clearance: float = IK_CLEARANCE,
) -> list[str]:
    """Why a posture does not reach targets without collision (empty if it does).

    Checks joint limits, that the arms without a target are at ``q_start``,
    the TCP position (per axis, within 1.5 :data:`IK_POSITION_TOL`) and
    orientation (within 1.5 :data:`IK_ORIENTATION_TOL`), and that every
    unfiltered collision pair is at least ``clearance - 1 mm`` apart (the slack
    covers the solver's tolerance on the smoothed distance constraint).

    Args:
        scene: the built scene (robot + obstacles).
        targets: the targets (at most one per arm).
        q: the posture (14).
        q_start: the posture of the arms without a target.
        clearance: the required clearance.
    """
    plant = scene.plant
    q = np.asarray(q, float)
    if q.shape != (plant.num_positions(),) or not np.all(np.isfinite(q)):
        return [f"posture is not {plant.num_positions()} finite values"]
    problems = []
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    if np.any(q < lo - 1e-6) or np.any(q > hi + 1e-6):
        problems.append("posture outside the joint limits")
    free = [k for tg in targets for k in arm_position_indices(plant, tg.arm)]
    fixed = [k for k in range(len(q)) if k not in free]
    if np.any(np.abs(q[fixed] - np.asarray(q_start, float)[fixed]) > 1e-9):
        problems.append("an arm without a target is not at q0")
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    for tg in targets:
        X = plant.GetFrameByName(tcp_frame_name(tg.arm)).CalcPoseInWorld(context)
        err = float(np.max(np.abs(X.translation() - np.asarray(tg.p_WT))))
        if err > 1.5 * IK_POSITION_TOL:
            problems.append(f"{cut_name(tg.name)}: TCP {err:.4f} m from the target")
        if tg.rpy_WT:
            R_err = RollPitchYaw(tg.rpy_WT).ToRotationMatrix().inverse() @ X.rotation()
            angle = R_err.ToAngleAxis().angle()
            if angle > 1.5 * IK_ORIENTATION_TOL:
                problems.append(f"{cut_name(tg.name)}: TCP orientation {angle:.4f} rad off")
    d, a, b = min_distance(scene, q, max_distance=clearance + 0.01)
    if d < clearance - 1e-3:
        problems.append(f"{cut_name(a)} and {cut_name(b)} are {d:.4f} m apart (< {clearance} m)")
    return problems


def _ik_program(scene, targets, q_start, fixed, clearance):
    """An IK program for ``targets``; collision constraint when clearance is given."""
    plant = scene.plant
    context = scene.diagram.CreateDefaultContext()
    ik = InverseKinematics(plant, plant.GetMyMutableContextFromRoot(context))
    prog = ik.get_mutable_prog()
    q = ik.q()
    for tg in targets:
        frame = plant.GetFrameByName(tcp_frame_name(tg.arm))
        p = np.asarray(tg.p_WT, float)
        ik.AddPositionConstraint(
            frame, np.zeros(3), plant.world_frame(), p - IK_POSITION_TOL, p + IK_POSITION_TOL
        )
        if tg.rpy_WT:
            R_WT = RollPitchYaw(tg.rpy_WT).ToRotationMatrix()
            ik.AddOrientationConstraint(
                plant.world_frame(), R_WT, frame, RotationMatrix(), IK_ORIENTATION_TOL
            )
    for k in fixed:
        prog.AddBoundingBoxConstraint(q_start[k], q_start[k], q[k])
    if clearance is not None:
        ik.AddMinimumDistanceLowerBoundConstraint(clearance, 0.02)
    prog.AddQuadraticErrorCost(np.eye(len(q)), q_start, q)
    # The context must outlive the program's constraints: keep it with them.
    return prog, q, context


def solve_targets_ik(
    scene: YumiScene,
    targets: list[Target],
    q_start: np.ndarray,
    *,
    clearance: float = IK_CLEARANCE,
    restarts: int = IK_RESTARTS,
    seed: int = 0,
) -> np.ndarray | None:
    """Search a collision-free posture reaching targets (at most one per arm).

    For each initial guess (``q_start``, then ``restarts`` random ones from
    ``seed``): solve without the collision constraint (fast; accepted if the
    result happens to be collision-free), then with it from that result, then
    with it from the guess itself. Deterministic for given inputs.

    Args:
        scene: the built scene (robot + obstacles).
        targets: the targets (one per arm at most).
        q_start: initial guess and posture of the arms without a target (14).
        clearance: minimum distance between any unfiltered collision pair.
        restarts: random restarts after ``q_start``.
        seed: seed of the restarts' random initial guesses.

    Returns:
        A posture (14) passing :func:`posture_problems`, or None.
    """
    plant = scene.plant
    q_start = np.asarray(q_start, float)
    free = [k for tg in targets for k in arm_position_indices(plant, tg.arm)]
    fixed = [k for k in range(plant.num_positions()) if k not in free]
    free_prog, free_q, _c1 = _ik_program(scene, targets, q_start, fixed, None)
    coll_prog, coll_q, _c2 = _ik_program(scene, targets, q_start, fixed, clearance)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    rng = np.random.default_rng(seed)
    guesses = [q_start]
    for _ in range(restarts):
        g = q_start.copy()
        g[free] = rng.uniform(lo[free], hi[free])
        guesses.append(g)

    def ok(qs: np.ndarray) -> bool:
        return not posture_problems(scene, targets, qs, q_start, clearance=clearance)

    for guess in guesses:
        qa = Solve(free_prog, guess).GetSolution(free_q)
        if ok(qa):
            return qa
        starts = [qa, guess] if np.all(np.isfinite(qa)) else [guess]
        for start in starts:
            qb = Solve(coll_prog, start).GetSolution(coll_q)
            if ok(qb):
                return qb
    return None


def check_phase_reachable(
    scenario: Scenario,
    scene: YumiScene,
    phase: int,
    *,
    search: bool = False,
    seed: int = 0,
    restarts: int = IK_RESTARTS,
) -> list[str]:
    """Problems reaching one phase's targets from q0 (empty if reachable).

    A phase whose targets all carry ``q_ik`` is checked by verifying that
    stored posture (:func:`posture_problems`, fast and deterministic); otherwise,
    or with ``search=True``, by an IK search (:func:`solve_targets_ik`).

    Args:
        scenario: the scenario.
        scene: its built scene.
        phase: the phase number.
        search: ignore the stored postures and search.
        seed: seed of the IK restarts.
        restarts: random restarts of the search after q0.
    """
    targets = targets_by_phase(scenario).get(phase, [])
    if not targets:
        return [f"phase {phase}: no targets"]
    names = ", ".join(cut_name(t.name) for t in targets)
    q0 = np.asarray(scenario.q0, float)
    stored = None if search else phase_posture(scenario, phase, scene.plant)
    if stored is not None:
        problems = posture_problems(scene, targets, stored, q0)
        return [f"phase {phase} ({names}): stored q_ik invalid: {p}" for p in problems]
    if solve_targets_ik(scene, targets, q0, seed=seed, restarts=restarts) is None:
        return [f"phase {phase} ({names}): no collision-free IK solution found"]
    return []


def check_scenario(
    scenario: Scenario,
    *,
    ik: bool = True,
    search: bool = False,
    phases: list[int] | None = None,
    scene: YumiScene | None = None,
    restarts: int = IK_RESTARTS,
) -> list[str]:
    """Run every validity check on a scenario (see the module docstring).

    Args:
        scenario: the scenario.
        ik: check reachability (stored ``q_ik`` postures are verified in
            milliseconds; phases without them need an IK search, 0.02-5 s each).
        search: search IK solutions even where ``q_ik`` is stored.
        phases: the phases whose reachability to check (default: all).
        scene: a prebuilt scene for ``scenario`` (built if omitted).
        restarts: random restarts of each IK search after q0.

    Returns:
        The problems found, one message each; empty when the scenario is valid.
    """
    try:
        validate_scenario(scenario)
    except ScenarioError as e:
        return [str(e)]
    problems = []
    top = table_top_z(scenario)
    for k, cyl in enumerate(scenario.obstacles):
        bottom = cyl.p_WC[2] - cyl.length / 2
        if abs(bottom - top) > 1e-6:
            problems.append(
                f"obstacles[{k}] ({cut_name(cyl.name)}): bottom z = {bottom:.4f} is not on the"
                f" table top z = {top:.4f}"
            )
    if scene is None:
        scene = build_yumi_scene(scenario)
    problems += check_q0(scenario, scene)
    for k in range(len(scenario.targets)):
        problems += check_target_placement(scenario, k)
    if ik:
        all_phases = list(targets_by_phase(scenario))
        for phase in all_phases if phases is None else phases:
            problems += check_phase_reachable(
                scenario, scene, phase, search=search, restarts=restarts
            )
    return problems


def __getattr__(name: str) -> Any:
    """Resolves the pre-run validation names of :mod:`rmp_drake.preflight` (PEP 562)."""
    if name in _PREFLIGHT_NAMES:
        from rmp_drake import preflight

        return getattr(preflight, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
