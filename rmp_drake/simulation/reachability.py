"""Reachability of a scenario's targets on the YuMi: clearance at a posture and Drake IK.

Shared by the pre-run validation (:mod:`rmp_drake.simulation.preflight`) and the
benchmark protocol (:mod:`rmp_drake.benchmark.protocol`):

* :func:`min_distance`: the closest pair of collision geometries at a posture;
* :func:`solve_targets_ik`: a posture with the TCP of every targeted arm at its target
  (within :data:`IK_POSITION_TOL` and :data:`IK_ORIENTATION_TOL`), within joint limits,
  every collision pair at least :data:`IK_CLEARANCE` apart, the other arm held; Drake
  ``InverseKinematics`` with ``MinimumDistanceLowerBoundConstraint``, initial guess the
  start posture, then :data:`IK_RESTARTS` deterministic random restarts;
* :func:`posture_problems`: a stored posture (a target's ``q_ik``) verified instead of
  searched;
* the point distances to the scenario's cylinders and boxes, the table top's height.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import IpoptSolver, SnoptSolver, Solve, SolverOptions

from rmp_drake.scenario.model import Box, Cylinder, Scenario, Target, targets_by_phase
from rmp_drake.scenario.safe_yaml import cut_name
from rmp_drake.yumi.model import (
    YumiScene,
    arm_position_indices,
    tcp_frame_name,
)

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
        scene: a built :class:`rmp_drake.yumi.model.YumiScene`.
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
    iterations: int | None = None,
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
        iterations: the most major iterations of each solve (SNOPT's ``Major iterations
            limit``, IPOPT's ``max_iter``); None: the solvers' defaults.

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

    options = None  # the solvers' defaults
    if iterations is not None:
        options = SolverOptions()
        options.SetOption(SnoptSolver.id(), "Major iterations limit", int(iterations))
        options.SetOption(IpoptSolver.id(), "max_iter", int(iterations))
    for guess in guesses:
        qa = Solve(free_prog, guess, options).GetSolution(free_q)
        if ok(qa):
            return qa
        starts = [qa, guess] if np.all(np.isfinite(qa)) else [guess]
        for start in starts:
            qb = Solve(coll_prog, start, options).GetSolution(coll_q)
            if ok(qb):
                return qb
    return None
