"""Clearance report of a run, checked against an independent dense computation.

Runs a scenario (or a part of it) with :func:`rmp_drake.simulation.runner.run_scenario`, or
loads a saved log, and prints the exact clearance report (the link collision geometry,
robot–obstacle and robot–robot, every logged step, approaches below the margin, the
SceneGraph cross-check). With ``--dense`` it recomputes the per-step minima independently
and compares (issue 16: ≤ 0.5 mm at every step; no isolated jump > 2 mm):

- body poses from Drake's plant (``EvalPoseInWorld``), not the batched kinematics;
- candidate pairs by a bound of their own (bounding spheres and the closed-form point
  distances of :mod:`rmp_drake.geometry.shapes`): every pair that could be
  within the reported minimum + 1 mm;
- each candidate's distance by dense, zoomed surface sampling of the smaller shape
  against the other's point distance, and by dense directions where they penetrate
  (:mod:`dense_distance`).

Examples::

    python sims/check_clearance.py sims/scenarios/demo.yaml --dense
    python sims/check_clearance.py sims/scenarios/demo.yaml --repeat 5 --json soak.json
    python sims/check_clearance.py sims/scenarios/env_small_0.yaml --phases 0 1 --dense
    python sims/check_clearance.py --log run.npz sims/scenarios/demo.yaml --dense

The log (``--save-log``/``--log``) is an ``.npz`` with ``times``, ``q`` and ``v``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

# The dense reference distances are the test suite's oracle (tests/dense_distance.py).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from dense_distance import direction_lower, obstacle_of, surface_upper  # noqa: E402

from rmp_drake.evaluation.clearance import (
    CLEARANCE_MARGIN,
    OBSTACLE_CATEGORY,
    ClearanceChecker,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import Scenario
from rmp_drake.simulation.clearance_report import (
    ARM_ARM_CATEGORY,
    clearance_lines,
    summarize_clearance,
    yumi_clearance_checker,
)

#: Acceptance of issue 16.
DENSE_AGREEMENT = 5e-4
JUMP = 2e-3
#: Joint speed (rad/s) below which the robot counts as settled for the jump check: a
#: joint at 0.1 rad/s moves a point 0.5 m out by 0.2 mm per 4 ms step, so a 2 mm jump
#: that comes back there is the distance computation's, not the motion's. (The demo's
#: phases end once every TCP is still, so a stricter threshold leaves no step to check.)
SETTLED_JOINT_SPEED = 0.1
#: A joint step (rad) larger than any one control step moves: a trial restarting at q0.
RESTART_STEP = 0.1


def select(scenario: Scenario, phases: list[int] | None, repeat: int) -> Scenario:
    """The scenario with only ``phases`` (all if ``None``), its phases repeated ``repeat``×."""
    out = copy.deepcopy(scenario)
    targets = [t for t in out.targets if phases is None or t.phase in phases]
    if not targets:
        raise SystemExit(f"no targets in phases {phases}")
    if repeat > 1:
        span = max(t.phase for t in targets) + 1
        repeated = []
        for k in range(repeat):
            for t in targets:
                c = copy.deepcopy(t)
                c.name, c.phase = f"{t.name}_{k}", t.phase + k * span
                repeated.append(c)
        targets = repeated
        out.name = f"{scenario.name}_x{repeat}"
    out.targets = targets
    return out


def _bounds(checker: ClearanceChecker, R, p) -> np.ndarray:
    """``(N, P)`` lower bounds of every pair, from the bounding spheres and the point
    distance of each shape at the other's centre (obstacle_distance's shapes)."""
    rho = checker.primitives.bounding_radius
    shapes = [obstacle_of(g.primitive) for g in checker.geometries]
    N = p.shape[0]
    out = np.empty((N, len(checker.pairs)))
    for k, pair in enumerate(checker.pairs):
        a, b = pair.a, pair.b
        centre = np.linalg.norm(p[:, a] - p[:, b], axis=1) - rho[a] - rho[b]
        local_b = np.einsum("nji,nj->ni", R[:, b], p[:, a] - p[:, b])
        local_a = np.einsum("nji,nj->ni", R[:, a], p[:, b] - p[:, a])
        point_b = shapes[b].distance_local(local_b).phi - rho[a]
        point_a = shapes[a].distance_local(local_a).phi - rho[b]
        out[:, k] = np.maximum(centre, np.maximum(point_a, point_b))
    return out


def _plant_poses(checker: ClearanceChecker, q: np.ndarray):
    """Geometry poses from Drake's own kinematics (one state at a time)."""
    plant = checker.plant
    context = plant.CreateDefaultContext()
    bodies = [plant.GetBodyByName(g.body) for g in checker.geometries]
    G = len(bodies)
    R = np.empty((q.shape[0], G, 3, 3))
    p = np.empty((q.shape[0], G, 3))
    X_BG = [checker.pose_in_body(i) for i in range(G)]
    for n in range(q.shape[0]):
        plant.SetPositions(context, q[n])
        for i, body in enumerate(bodies):
            X = body.EvalPoseInWorld(context)
            R_WB, p_WB = X.rotation().matrix(), X.translation()
            R[n, i] = R_WB @ X_BG[i][0]
            p[n, i] = p_WB + R_WB @ X_BG[i][1]
    return R, p


def dense_minima(checker: ClearanceChecker, q: np.ndarray, reported: dict[str, np.ndarray]):
    """Independent per-step minima ``{"robot–obstacle": (N,), "robot–robot": (N,)}``."""
    R, p = _plant_poses(checker, q)
    bounds = _bounds(checker, R, p)
    obstacle = np.array([pair.category == OBSTACLE_CATEGORY for pair in checker.pairs])
    out = {}
    for label, members in (("robot–obstacle", obstacle), ("robot–robot", ~obstacle)):
        threshold = reported[label] + 1e-3
        cand_s, cand_k = np.nonzero((bounds < threshold[:, None]) & members[None, :])
        values = np.full(cand_s.size, np.inf)
        for k in np.unique(cand_k):
            rows = cand_k == k
            s = cand_s[rows]
            pair = checker.pairs[k]
            A, B = checker.geometries[pair.a].primitive, checker.geometries[pair.b].primitive
            a, b = pair.a, pair.b
            if A.bounding_radius > B.bounding_radius:  # sample the smaller surface
                A, B, a, b = B, A, b, a
            d = surface_upper(A, R[s, a], p[s, a], B, R[s, b], p[s, b])
            pen = d <= 0
            if pen.any():
                sp = s[pen]
                d[pen] = direction_lower(A, R[sp, a], p[sp, a], B, R[sp, b], p[sp, b])
            values[rows] = d
        minimum = np.full(q.shape[0], np.inf)
        np.minimum.at(minimum, cand_s, values)
        out[label] = minimum
    return out


def trial_restarts(q: np.ndarray) -> np.ndarray:
    """Per logged step ``i → i+1``, whether it crosses a trial boundary (``q`` restarts:
    a joint moves more than :data:`RESTART_STEP` in one step), shape ``(N − 1,)``."""
    return np.abs(np.diff(q, axis=0)).max(axis=1) > RESTART_STEP


def isolated_jumps(
    d: np.ndarray, q: np.ndarray, keep: np.ndarray | None = None
) -> tuple[float, int]:
    """Largest isolated jump of a series (a step that comes back: ``|d_i − (d_{i−1} +
    d_{i+1})/2|``), and how many exceed 2 mm, at every step except across a trial
    boundary (:func:`trial_restarts`).

    Args:
        d: The series, one value per logged step.
        q: The logged positions (for the trial boundaries).
        keep: Optional mask of the steps ``i`` to count (e.g. those where the robot is
            settled); all steps when absent.
    """
    restart = np.flatnonzero(trial_restarts(q)) + 1
    spike = np.full(d.shape, np.nan)
    for part in np.split(np.arange(d.size), restart):
        if part.size >= 3:
            i = part[1:-1]
            spike[i] = np.abs(d[i] - 0.5 * (d[i - 1] + d[i + 1]))
    if keep is not None:
        spike = np.where(keep, spike, np.nan)
    finite = spike[np.isfinite(spike)]
    return float(finite.max(initial=0.0)), int((finite > JUMP).sum())


def main(argv: list[str] | None = None) -> int:
    """Command line entry (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", type=Path, help="scenario YAML (the scene, and what to run)")
    parser.add_argument("--phases", type=int, nargs="*", help="run only these phases")
    parser.add_argument("--repeat", type=int, default=1, help="run the phases this many times")
    parser.add_argument("--log", type=Path, help="check this saved log instead of running")
    parser.add_argument("--save-log", type=Path, help="save the run's log (.npz)")
    parser.add_argument("--margin", type=float, default=CLEARANCE_MARGIN, help="margin (m)")
    parser.add_argument("--stride", type=int, default=1, help="SceneGraph cross-check stride")
    parser.add_argument("--dense", action="store_true", help="independent dense comparison")
    parser.add_argument("--json", type=Path, help="write the numbers here")
    args = parser.parse_args(argv)

    scenario = select(load_scenario(args.scenario), args.phases, args.repeat)
    record: dict = {"scenario": scenario.name, "phases": args.phases, "repeat": args.repeat}
    if args.log:
        log = np.load(args.log)
        times, q, v = log["times"], log["q"], log["v"]
    else:
        from rmp_drake.simulation.runner import run_scenario

        start = time.perf_counter()
        result = run_scenario(scenario, "out/check_clearance", quiet=True, plots=False, html=False)
        times, q, v = result.times, result.q, result.v
        record["run_wall_s"] = time.perf_counter() - start
        record["targets_reached"] = sum(r.reached for r in result.targets)
        record["targets"] = len(result.targets)
        if args.save_log:
            np.savez(args.save_log, times=times, q=q, v=v)

    from pydrake.systems.framework import DiagramBuilder

    from rmp_drake.yumi.model import add_yumi_with_scene

    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    checker = yumi_clearance_checker(plant, scene_graph, builder.Build())
    start = time.perf_counter()
    summary = summarize_clearance(checker, times, q, margin=args.margin)
    record["check_ms_per_state"] = 1e3 * (time.perf_counter() - start) / len(times)
    if args.stride > 0:
        summary.cross_check = checker.cross_check_scene_graph(q, stride=args.stride)
    print(f"{scenario.name}: {len(times)} logged states, {times[-1]:.2f} s")
    for line in clearance_lines(summary, verbose=True):
        print(line)
    rows = {"robot–obstacle": OBSTACLE_CATEGORY, "robot–robot": "robot–robot"}
    if ARM_ARM_CATEGORY in summary.minimum:
        rows["arm–arm"] = ARM_ARM_CATEGORY
    record["minimum"] = {}
    for label, which in rows.items():
        d, t, a, b = summary.worst(which)
        record["minimum"][label] = {"distance_m": d, "time_s": t, "pair": [a, b]}
    record["approaches"] = [e.__dict__ for e in summary.approaches]
    record["collision_free"] = summary.collision_free
    cc = summary.cross_check
    if cc is not None:
        finite = [abs(s - e) for _, _, s, e in cc.disagreements if math.isfinite(s)]
        record["scene_graph"] = {
            "states": cc.states,
            "compared": cc.compared,
            "disagreements": len(cc.disagreements),
            "largest_m": max(finite, default=0.0),
            "exceptions": cc.exceptions,
        }
    ro = summary.series("robot–obstacle")
    jump, count = isolated_jumps(ro, q)
    record["isolated_jump_max_m"], record["isolated_jumps_over_2mm"] = jump, count
    # Settled: every joint slower than SETTLED_JOINT_SPEED at the step and both neighbours.
    slow = np.abs(v).max(axis=1) < SETTLED_JOINT_SPEED
    settled = slow & np.roll(slow, 1) & np.roll(slow, -1)
    settled_jump, settled_count = isolated_jumps(ro, q, settled)
    record["settled_steps"] = int(settled.sum())
    record["settled_isolated_jump_max_m"] = settled_jump
    record["settled_isolated_jumps_over_2mm"] = settled_count
    steady = ~trial_restarts(q)
    record["largest_step_m"] = float(np.abs(np.diff(ro))[steady].max(initial=0.0))
    print(f"robot–obstacle series: largest isolated jump {1000 * jump:.3f} mm "
          f"({count} above {1000 * JUMP:.0f} mm), largest step "
          f"{1000 * record['largest_step_m']:.3f} mm")  # fmt: skip
    print(f"while settled (every joint < {SETTLED_JOINT_SPEED} rad/s, {settled.sum()} steps): "
          f"largest isolated jump {1000 * settled_jump:.3f} mm "
          f"({settled_count} above {1000 * JUMP:.0f} mm)")  # fmt: skip
    ok = settled_count == 0
    if args.dense:
        start = time.perf_counter()
        reported = {"robot–obstacle": ro, "robot–robot": summary.series("robot–robot")}
        dense = dense_minima(checker, q, reported)
        record["dense_wall_s"] = time.perf_counter() - start
        for label in reported:
            diff = np.abs(dense[label] - reported[label])
            worst = int(np.argmax(diff))
            record[f"dense_{label}_max_diff_m"] = float(diff[worst])
            print(f"dense check {label}: largest |dense − exact| {1000 * diff[worst]:.4f} mm "
                  f"at t = {times[worst]:.3f} s over {len(times)} steps")  # fmt: skip
            ok &= bool(diff[worst] <= DENSE_AGREEMENT)
    if args.json:
        args.json.write_text(json.dumps(record, indent=1, default=float))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
