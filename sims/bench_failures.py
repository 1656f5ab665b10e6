"""Why RMPflow did not reach a target: diagnostics of a benchmark run's RMPflow trials.

For every RMPflow trial of a ``rmp-drake bench`` output folder, this measures
(docs/benchmark.md, "Trials that do not reach their target"):

- ``ik_free``: a local IK from ``q0`` without obstacles (Drake ``InverseKinematics``,
  SNOPT, TCP within 1 mm per axis of the target, the other arm at ``q0``, cost
  ``‖q − q0‖²``, initial guess ``q0``) finds a posture: whether any local method
  started at ``q0`` reaches the target even in free space;
- ``free_reached``: the same RMPflow tree (frozen parameters) with the cylinders
  removed (table kept) reaches it (≤ 1 cm);
- ``weak_posture_reached``: in the real scene, with the posture metric ``λ_C``
  divided by 100 (a diagnostic variant, not a tuning), it reaches it;
- ``ik_free_inside_barrier``: the local IK with the arm's joint limits moved inward by
  the joint-limit barrier's width (0.2 rad) still solves: whether the target needs a
  joint inside the barrier;
- for a trial that timed out: its last second (C-space path, progress), and whether
  it converges / reaches at a 1 ms control period (``converged_at_1ms``);
- at the trial's final state: the smallest joint-limit margin of the target arm and
  which joint, the smallest control-point sphere distance to a cylinder, and whether
  the trial converged or timed out with the TCP still moving.

and classifies each trial that did not reach its target (first rule that applies):

1. ``kinematic``: ``ik_free`` fails: no local solution from ``q0`` exists even without
   obstacles (the certificate ``q_ik`` lies in another IK branch);
2. ``oscillation``: the trial timed out without converging, moving (> 0.05 rad of
   C-space path in its last second) without coming closer (< 2 mm); otherwise
   ``still approaching at the time-out``;
3. ``obstacle local minimum``: it reaches without cylinders but not with them, and a
   control point ends within the collision radius of influence of a cylinder;
4. ``joint limit``: a joint of the arm ends inside its limit barrier (0.2 rad) and
   the target needs that (``ik_free_inside_barrier`` fails) or RMPflow does not reach
   it in free space either;
5. ``posture pull``: it reaches with the weak posture;
6. ``other``.

Usage (from the repository root; heavy: ~2 s per trial, run it alone)::

    .venv/bin/python sims/bench_failures.py out/bench [--json out/bench/failures.json]
        [--markdown table.md] [--from-json out/bench/failures.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from rmp_drake.benchmark.collision import sphere_scene_distances
from rmp_drake.benchmark.store import read_trials_csv
from rmp_drake.benchmark.trial import (
    REACHED_DISTANCE,
    TrialSpec,
    run_trial,
    scenario_hash,
)
from rmp_drake.scenario.io import (
    load_scenario,
    save_scenario,
)
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.yumi.controller import YumiRmpParams
from rmp_drake.yumi.model import (
    arm_joint_names,
    arm_position_indices,
    build_yumi_scene,
    load_control_points,
    tcp_frame_name,
)

#: Width of the joint-limit barrier of the frozen parameters (rad).
BARRIER = YumiRmpParams().joint_limit_barrier_length
#: Radius of influence of the collision RMPs (m).
R_W = YumiRmpParams().collision_r_w
#: IK position tolerance per axis (m).
IK_TOL = 1e-3


def local_ik(
    scene, arm: str, p_WT: np.ndarray, q0: np.ndarray, shrink: float = 0.0
) -> np.ndarray | None:
    """A local IK from ``q0`` for the arm's TCP at ``p_WT`` (no collision constraint),
    with the arm's joint limits moved inward by ``shrink`` (rad)."""
    plant = scene.plant
    context = scene.diagram.CreateDefaultContext()
    ik = InverseKinematics(plant, plant.GetMyMutableContextFromRoot(context))
    q = ik.q()
    prog = ik.get_mutable_prog()
    frame = plant.GetFrameByName(tcp_frame_name(arm))
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p_WT - IK_TOL, p_WT + IK_TOL)
    free = arm_position_indices(plant, arm)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for k in range(plant.num_positions()):
        if k not in free:
            prog.AddBoundingBoxConstraint(q0[k], q0[k], q[k])
        elif shrink > 0:
            prog.AddBoundingBoxConstraint(lo[k] + shrink, hi[k] - shrink, q[k])
    prog.AddQuadraticErrorCost(np.eye(len(q0)), q0, q)
    result = Solve(prog, q0)
    if not result.is_success():
        return None
    qs = result.GetSolution(q)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, qs)
    err = np.linalg.norm(frame.CalcPoseInWorld(ctx).translation() - p_WT)
    return qs if err <= 2 * IK_TOL else None


def _cylinder_clearance(scenario, scene, q: np.ndarray) -> float:
    """Smallest control-point sphere distance to a cylinder at ``q`` (m)."""
    if not scenario.obstacles:
        return np.inf
    no_table = dataclasses.replace(
        scenario,
        table=dataclasses.replace(scenario.table, p_WB=[0.0, 0.0, -100.0], size=[1, 1, 1]),
    )
    points = load_control_points()
    plant = scene.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    p = []
    for c in points:
        X = plant.GetBodyByName(c.body).EvalPoseInWorld(ctx)
        p.append(X.translation() + X.rotation().matrix() @ np.asarray(c.p_BC))
    radii = np.array([c.radius for c in points])
    return float(sphere_scene_distances(no_table, np.array(p), radii).min())


def diagnose(folder: Path, work: Path) -> list[dict]:
    """Diagnoses every RMPflow trial of a bench folder (see the module docstring)."""
    rows = [r for r in read_trials_csv(folder / "trials.csv") if r.controller == "rmpflow"]
    scenarios = {}
    weak = dataclasses.replace(YumiRmpParams(), posture_lam=YumiRmpParams().posture_lam / 100)
    work.mkdir(parents=True, exist_ok=True)
    out = []
    for row in sorted(rows, key=lambda r: (r.env, r.trial)):
        if row.env not in scenarios:
            path = _scenario_path(folder, row.env)
            scenario = load_scenario(path)
            free = dataclasses.replace(scenario, obstacles=[], name=f"{scenario.name}_free")
            free_path = work / f"{free.name}.yaml"
            save_scenario(free, free_path)
            scenarios[row.env] = (path, scenario, build_yumi_scene(scenario), free_path)
        path, scenario, scene, free_path = scenarios[row.env]
        target = list(targets_by_phase(scenario).values())[row.trial][0]
        q0 = np.asarray(scenario.q0, dtype=float)
        p_WT = np.asarray(target.p_WT, dtype=float)
        ik = local_ik(scene, target.arm, p_WT, q0)
        idx = arm_position_indices(scene.plant, target.arm)
        free_spec = TrialSpec(
            "rmpflow", free_path.stem, str(free_path), row.trial, scenario_hash(free_path)
        )
        free_row = run_trial(free_spec)
        q_final = np.asarray(row.q_final)
        lo = scene.plant.GetPositionLowerLimits()[idx]
        hi = scene.plant.GetPositionUpperLimits()[idx]
        margins = np.minimum(q_final[idx] - lo, hi - q_final[idx])
        entry = {
            "env": row.env,
            "trial": row.trial,
            "target": row.target,
            "arm": row.arm,
            "reached": row.reached,
            "final_distance": row.final_distance,
            "converged": row.converged,
            "ik_free": ik is not None,
            # How far the scene's certificate is from q0 (the largest joint change, rad).
            "q_ik_offset": float(np.max(np.abs(np.asarray(target.q_ik) - q0[idx]))),
            "free_reached": free_row.reached,
            "free_final_distance": free_row.final_distance,
            "joint_margin": float(margins.min()),
            "joint": arm_joint_names(target.arm)[int(np.argmin(margins))],
            "cylinder_clearance": _cylinder_clearance(scenario, scene, q_final),
            "weak_posture_reached": None,
        }
        entry["ik_free_inside_barrier"] = local_ik(scene, target.arm, p_WT, q0, BARRIER) is not None
        entry["last_second_path"] = entry["last_second_progress"] = None
        entry["reached_at_1ms"] = entry["converged_at_1ms"] = None
        if not row.reached:
            spec = TrialSpec("rmpflow", row.env, str(path), row.trial, scenario_hash(path))
            entry["weak_posture_reached"] = run_trial(spec, params=weak).reached
            if not row.converged:  # what the last second of the timed-out trial did
                earlier = run_trial(
                    spec, max_steps=row.steps - int(round(1.0 / row.control_period))
                )
                entry["last_second_path"] = row.path_length - earlier.path_length
                entry["last_second_progress"] = earlier.final_distance - row.final_distance
                # The same trial at a 1 ms control period: is it the 4 ms discretization?
                fine = dataclasses.replace(
                    scenario,
                    name=f"{scenario.name}_1ms",
                    controller=dataclasses.replace(scenario.controller, control_period=0.001),
                )
                fine_path = work / f"{fine.name}.yaml"
                if not fine_path.exists():
                    save_scenario(fine, fine_path)
                fine_spec = TrialSpec(
                    "rmpflow", fine.name, str(fine_path), row.trial, scenario_hash(fine_path)
                )
                fine_row = run_trial(fine_spec)
                entry["reached_at_1ms"] = fine_row.reached
                entry["converged_at_1ms"] = fine_row.converged
        entry["class"] = classify(entry)
        out.append(entry)
        print(json.dumps(entry), flush=True)
    return out


def classify(e: dict) -> str:
    """The first rule of the module docstring that applies ('reached' if reached)."""
    if e["reached"]:
        return "reached"
    if not e["ik_free"]:
        return "kinematic"
    if not e["converged"]:
        # Moving (> 0.05 rad of C-space path in the last second) without coming closer
        # (< 2 mm): an oscillation; else still approaching when the time ran out.
        if e["last_second_path"] > 0.05 and e["last_second_progress"] < 0.002:
            return "oscillation"
        return "still approaching at the time-out"
    if e["free_reached"] and e["cylinder_clearance"] < R_W:
        return "obstacle local minimum"
    if e["joint_margin"] < BARRIER and (not e["ik_free_inside_barrier"] or not e["free_reached"]):
        return "joint limit"
    if e["weak_posture_reached"]:
        return "posture pull"
    return "other"


def markdown_table(entries: list[dict]) -> str:
    """The unreached trials as a Markdown table, grouped by class."""

    def mm(x) -> str:
        return "–" if x is None else f"{1000 * x:.0f}"

    lines = [
        "| class | scene | trial | arm | final (mm) | converged | IK from q0 | IK inside barrier "
        "| q_ik offset (rad) | no cylinders (mm) | joint margin (rad) | cylinder clearance (mm) "
        "| weak posture | last 1 s: path (rad), progress (mm) | at 1 ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {c: k for k, c in enumerate(CLASSES)}
    failed = sorted(
        (e for e in entries if not e["reached"]),
        key=lambda e: (order.get(e["class"], 99), e["env"], e["trial"]),
    )
    for e in failed:
        last = "–"
        if e["last_second_path"] is not None:
            last = f"{e['last_second_path']:.3f}, {mm(e['last_second_progress'])}"
        fine = "–"
        if e.get("reached_at_1ms") is not None:
            fine = "converged" if e["converged_at_1ms"] else "timed out"
            fine += ", reached" if e["reached_at_1ms"] else ", not reached"
        lines.append(
            f"| {e['class']} | {e['env']} | {e['trial']} | {e['arm']} | {mm(e['final_distance'])} "
            f"| {'yes' if e['converged'] else 'no'} | {'yes' if e['ik_free'] else 'no'} "
            f"| {'yes' if e['ik_free_inside_barrier'] else 'no'} | {e['q_ik_offset']:.2f} "
            f"| {'reached' if e['free_reached'] else 'no'} ({mm(e['free_final_distance'])}) "
            f"| {e['joint_margin']:.3f} {e['joint']} | {mm(e['cylinder_clearance'])} "
            f"| {'reached' if e['weak_posture_reached'] else 'no'} | {last} | {fine} |"
        )
    return "\n".join(lines) + "\n"


#: The classes, in rule order.
CLASSES = (
    "kinematic",
    "oscillation",
    "still approaching at the time-out",
    "obstacle local minimum",
    "joint limit",
    "posture pull",
    "other",
)


def _scenario_path(folder: Path, env: str) -> Path:
    """The scenario file of ``env``: a held-out one in the folder, else sims/scenarios."""
    held_out = folder / "scenarios" / f"{env}.yaml"
    if held_out.exists():
        return held_out
    return Path(__file__).resolve().parent / "scenarios" / f"{env}.yaml"


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a rmp-drake bench output folder")
    parser.add_argument("--json", type=Path, help="write the diagnoses here")
    parser.add_argument(
        "--from-json", type=Path, help="read the diagnoses from here instead of computing them"
    )
    parser.add_argument("--markdown", type=Path, help="write the table of unreached trials")
    args = parser.parse_args(argv)
    if args.from_json:
        entries = json.loads(args.from_json.read_text())
    else:
        entries = diagnose(args.folder, args.folder / "diagnostics")
    if args.json:
        args.json.write_text(json.dumps(entries, indent=1) + "\n")
    if args.markdown:
        args.markdown.write_text(markdown_table(entries))
    failed = [e for e in entries if not e["reached"]]
    print(f"{len(entries)} RMPflow trials, {len(failed)} not reached (> {REACHED_DISTANCE} m):")
    for name in sorted({e["class"] for e in failed}):
        print(f"  {name}: {sum(e['class'] == name for e in failed)}")
    print(f"  local IK from q0 without obstacles solves {sum(e['ik_free'] for e in entries)}")
    print(f"  RMPflow without cylinders reaches {sum(e['free_reached'] for e in entries)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
