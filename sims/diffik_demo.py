"""The demo scene (``sims/scenarios/demo.yaml``) with Drake's DiffIK beside RMPflow.

Runs the demo's phases in sequence (both arms' targets of a phase at once, a phase
starting where the previous one ended) with each controller at the scenario's 4 ms
control period: RMPflow's ``desired_acceleration`` held and integrated exactly, DiffIK's
``commanded_velocity`` held (``q⁺ = q + h v``). A phase ends at its ``duration`` or once
every target is within the demo's tolerances (1 cm, 5°) and its TCP is still (the
demo's rule, ``rmp_drake.simulation.runner``). Prints, per target, the final position
and angle errors and the time it stayed within tolerance from; per controller, the
exact clearance of every control step (the benchmark's checker), DiffIK's QP failures
and the CPU time per control step.

Usage (from the repository root)::

    .venv/bin/python sims/diffik_demo.py [--scenario sims/scenarios/demo.yaml]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.benchmark.collision import make_collision_checker
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.runner import (
    ANGLE_TOLERANCE,
    POSITION_TOLERANCE,
    SETTLED_TCP_ANGULAR_SPEED,
    SETTLED_TCP_SPEED,
    target_pose,
)
from rmp_drake.yumi.controller import build_yumi_rmpflow
from rmp_drake.yumi.diffik import build_yumi_diffik, solver_output_silenced
from rmp_drake.yumi.model import add_yumi_with_scene, build_yumi_scene, tcp_frame_name

DEMO = Path(__file__).resolve().parent / "scenarios" / "demo.yaml"


def _errors(plant, context, frame, X_WT, oriented: bool) -> tuple[float, float]:
    X_WF = frame.CalcPoseInWorld(context)
    p_err = float(np.linalg.norm(X_WF.translation() - X_WT.translation()))
    if not oriented:
        return p_err, 0.0
    return p_err, float((X_WT.rotation().inverse() @ X_WF.rotation()).ToAngleAxis().angle())


def run_phase(name, scenario, targets, q, v, plant, context):
    """One phase from ``(q, v)``; returns the states, errors per step and counters."""
    q0 = np.asarray(scenario.q0, dtype=float)
    if name == "rmpflow":
        mplant, scene_graph = add_yumi_with_scene(
            DiagramBuilder(), scenario, plant_in_diagram=False
        )
        _, diagram = build_yumi_rmpflow(mplant, scene_graph, targets, q0)
        port = diagram.GetOutputPort("desired_acceleration")
    else:
        _, diagram = build_yumi_diffik(scenario, targets)
        port = diagram.GetOutputPort("commanded_velocity")
    dctx = diagram.CreateDefaultContext()
    state = diagram.GetInputPort("state").FixValue(dctx, np.concatenate([q, v]))
    for t in targets:
        if t.rpy_WT:
            diagram.GetInputPort(f"X_WT_{t.arm}").FixValue(dctx, target_pose(t))
        else:
            diagram.GetInputPort(f"p_WT_{t.arm}").FixValue(dctx, np.asarray(t.p_WT, float))
    h = float(scenario.controller.control_period)
    steps = int(round(scenario.duration / h))
    frames = [plant.GetFrameByName(tcp_frame_name(t.arm)) for t in targets]
    poses = [target_pose(t) for t in targets]
    qs, errors, cpu = [q.copy()], [], []
    for k in range(steps):
        state.GetMutableData().get_mutable_value().SetFromVector(np.concatenate([q, v]))
        c0 = time.process_time()
        out = np.array(port.Eval(dctx))
        cpu.append(time.process_time() - c0)
        if name == "rmpflow":
            q, v = q + h * v + 0.5 * h * h * out, v + h * out
        else:
            q, v = q + h * out, out
        qs.append(q.copy())
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        e = [
            _errors(plant, context, f, X, bool(t.rpy_WT))
            for f, X, t in zip(frames, poses, targets, strict=True)
        ]
        errors.append(e)
        if k * h < 0.2:
            continue
        within = all(p <= POSITION_TOLERANCE and a <= ANGLE_TOLERANCE for p, a in e)
        still = all(
            np.linalg.norm(f.CalcSpatialVelocityInWorld(context).translational())
            <= SETTLED_TCP_SPEED
            and (
                not t.rpy_WT
                or np.linalg.norm(f.CalcSpatialVelocityInWorld(context).rotational())
                <= SETTLED_TCP_ANGULAR_SPEED
            )
            for f, t in zip(frames, targets, strict=True)
        )
        if within and still:
            break
    return np.array(qs), np.array(errors), cpu, q, v


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(DEMO))
    parser.add_argument("--controllers", nargs="+", default=["rmpflow", "drake_diffik"])
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    scene = build_yumi_scene(scenario)
    checker = make_collision_checker(scenario, scene)
    plant = scene.plant
    context = plant.CreateDefaultContext()
    h = float(scenario.controller.control_period)
    print(f"load average at the start: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for name in args.controllers:
        q = np.asarray(scenario.q0, dtype=float)
        v = np.zeros_like(q)
        all_q, all_cpu, lines = [], [], []
        # Standard output is silenced inside (OSQP's lines): the report is printed after.
        with solver_output_silenced() as solver:
            for phase, targets in targets_by_phase(scenario).items():
                qs, errors, cpu, q, v = run_phase(name, scenario, targets, q, v, plant, context)
                all_q.append(qs)
                all_cpu += cpu
                for i, t in enumerate(targets):
                    p_err, a_err = errors[:, i, 0], errors[:, i, 1]
                    ok = (p_err <= POSITION_TOLERANCE) & (a_err <= ANGLE_TOLERANCE)
                    after = np.flatnonzero(~ok)
                    since = math.nan if not ok[-1] else (after[-1] + 2 if after.size else 1) * h
                    lines.append(
                        f"{name} phase {phase} {t.name} ({'pose' if t.rpy_WT else 'position'}):"
                        f" final error {1000 * p_err[-1]:.1f} mm"
                        + (f", {math.degrees(a_err[-1]):.2f}°" if t.rpy_WT else "")
                        + f"; within 1 cm / 5° since {since:.3f} s"
                        + f" ({len(qs) - 1} steps in the phase)"
                    )
        print("\n".join(lines))
        c = checker.clearances(np.concatenate(all_q))
        cpu = 1e6 * np.asarray(all_cpu)
        print(
            f"{name}: smallest clearance robot–obstacle {1000 * c.obstacle.min():.2f} mm,"
            f" robot–robot {1000 * c.robot.min():.2f} mm; steps in collision"
            f" {int((c.obstacle < 0).sum() + (c.robot < 0).sum())}; QP failures"
            f" {solver.failures}; CPU per control step median {np.median(cpu):.0f} µs"
            f" ({cpu.size} steps)"
        )
        if solver.failures:
            print(f"  first QP failure: {solver.first}")
    print(f"load average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
