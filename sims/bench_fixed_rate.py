"""Fixed-rate stability of the YuMi RMPflow controller across control periods.

For each control period (default 1, 2, 4, 10, 20 ms) it runs the same trials with the
kinematic drive at that period (``q̈`` sampled and held, integrated exactly:
``rmp_drake.simulation.runner._simulate_phase`` with the scenario's
``controller.control_period`` replaced) and prints one row:

- reached: trials whose targets are all within the report's tolerances (1 cm, 5°) at
  the end of the trial;
- diverged: trials that raised (a non-finite value anywhere in the controller) or whose
  joint speed exceeded ``DIVERGED_SPEED`` (50 rad/s);
- collisions: trials in which some robot collision geometry touched an obstacle or the
  other arm at a logged state (the exact signed distance of ``rmp_drake.evaluation.clearance``
  ``<= 0``, one state per control step); ``min clear`` is the smallest robot–obstacle
  clearance over the trials;
- joint limits: trials in which a joint left its position limits by more than 1e-3 rad;
- max |q̇|/limit: the largest joint speed over the trials, relative to its limit;
- CPU s / sim s: process CPU time of the simulations over simulated time (the closed
  loop only; the collision checks of the logged states are not counted).

Trials (stated in the output): the demo scenario (sequence mode, both phases) and, from
each of the six benchmark scenes ``sims/scenarios/env_*.yaml``, its first
``--per-scene`` targets (default 4) as independent 5 s trials from ``q0`` at rest.

    .venv/bin/python sims/bench_fixed_rate.py [--periods 1 2 4 10 20] [--per-scene 4]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.clearance_report import summarize_clearance
from rmp_drake.simulation.runner import (
    ANGLE_TOLERANCE,
    POSITION_TOLERANCE,
    _Checker,
    _errors,
    _simulate_phase,
    target_pose,
)
from rmp_drake.yumi.model import tcp_frame_name

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
#: A joint speed above this (rad/s) counts as divergence (the YuMi's limits: 3.1–7.0).
DIVERGED_SPEED = 50.0
#: Largest excursion past a joint limit that still counts as within it (rad).
LIMIT_TOLERANCE = 1e-3
#: Benchmark trials time out after this long (s), as in the benchmark protocol.
TRIAL_DURATION = 5.0


@dataclasses.dataclass
class Trial:
    """One closed-loop run: a scenario and the phases it runs (sequence or trials)."""

    name: str
    scenario: object
    phases: list[list]
    sequence: bool


def _trials(per_scene: int) -> list[Trial]:
    demo = load_scenario(SCENARIOS / "demo.yaml")
    trials = [Trial("demo", demo, list(targets_by_phase(demo).values()), True)]
    for path in sorted(SCENARIOS.glob("env_*.yaml")):
        scenario = dataclasses.replace(load_scenario(path), duration=TRIAL_DURATION)
        for targets in list(targets_by_phase(scenario).values())[:per_scene]:
            trials.append(Trial(f"{scenario.name}/{targets[0].name}", scenario, [targets], False))
    return trials


def _run(trial: Trial, period: float) -> dict:
    """Runs one trial at ``period``; returns its measurements."""
    controller = dataclasses.replace(trial.scenario.controller, control_period=period)
    scenario = dataclasses.replace(trial.scenario, controller=controller)
    x0 = np.concatenate([np.asarray(scenario.q0, float), np.zeros(14)])
    x, t, cpu, states, diverged = x0, 0.0, 0.0, [], False
    finals = []
    for targets in trial.phases:
        start = time.process_time()
        try:
            times, log = _simulate_phase(scenario, targets, x, t, None, None)
        except RuntimeError:
            diverged = True
            cpu += time.process_time() - start
            break
        cpu += time.process_time() - start
        states.append(log)
        finals.append((targets, log[-1]))
        x, t = log[-1], float(times[-1])
    all_states = np.concatenate(states) if states else x0[None]
    speeds = np.abs(all_states[:, 14:])
    diverged |= bool(speeds.max() > DIVERGED_SPEED) or not np.all(np.isfinite(all_states))
    return dict(states=all_states, finals=finals, diverged=diverged, cpu=cpu, sim=t)


def _measure(trial: Trial, run: dict, checker: _Checker, plant) -> dict:
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    v_max = plant.GetVelocityUpperLimits()
    q, v = run["states"][:, :14], run["states"][:, 14:]
    finite = np.all(np.isfinite(run["states"]), axis=1)
    q, v = q[finite], v[finite]
    overshoot = float(np.max(np.maximum(lower - q, q - upper))) if q.size else math.inf
    collided, clearance = True, -math.inf
    if not run["diverged"]:
        summary = summarize_clearance(checker.clearance, np.arange(len(q)), q)
        collided = not summary.collision_free
        clearance = float(summary.series("robot–obstacle").min())
    reached = not run["diverged"] and len(run["finals"]) == len(trial.phases)
    context = plant.CreateDefaultContext()
    for targets, x in run["finals"]:
        plant.SetPositions(context, x[:14])
        for target in targets:
            frame = plant.GetFrameByName(tcp_frame_name(target.arm))
            p_err, a_err = _errors(frame, context, target_pose(target), target)
            reached &= p_err <= POSITION_TOLERANCE and a_err <= ANGLE_TOLERANCE
    return dict(
        reached=bool(reached),
        diverged=run["diverged"],
        collided=collided,
        clearance=clearance,
        limits=overshoot > LIMIT_TOLERANCE,
        speed_ratio=float(np.max(np.abs(v) / v_max)) if v.size else math.inf,
        max_speed=float(np.max(np.abs(v))) if v.size else math.inf,
        cpu=run["cpu"],
        sim=run["sim"],
    )


def main() -> None:
    """Runs the trials at every period and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=float, nargs="+", default=[1, 2, 4, 10, 20])
    parser.add_argument("--per-scene", type=int, default=4)
    args = parser.parse_args()
    trials = _trials(args.per_scene)
    checkers = {}
    print(
        f"trials: demo (sequence, {len(trials[0].phases)} phases) + the first "
        f"{args.per_scene} targets of each env_* scene (5 s each): {len(trials)} runs; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    header = (
        f"{'period':>7s} {'reached':>8s} {'diverged':>9s} {'collisions':>11s} "
        f"{'min clear':>9s} {'limits':>7s} {'max|qd|':>8s} {'|qd|/lim':>9s} {'CPU s/sim s':>12s}"
    )
    print(header)
    for period_ms in args.periods:
        rows = []
        for trial in trials:
            if trial.scenario.name not in checkers:
                checker = _Checker(trial.scenario)
                checkers[trial.scenario.name] = (checker, checker.plant)
            checker, plant = checkers[trial.scenario.name]
            rows.append(_measure(trial, _run(trial, period_ms / 1000.0), checker, plant))
        n = len(rows)
        print(
            f"{period_ms:5g} ms {sum(r['reached'] for r in rows):4d}/{n:<3d} "
            f"{sum(r['diverged'] for r in rows):9d} {sum(r['collided'] for r in rows):11d} "
            f"{1000 * min(r['clearance'] for r in rows):6.2f} mm "
            f"{sum(r['limits'] for r in rows):7d} {max(r['max_speed'] for r in rows):8.2f} "
            f"{max(r['speed_ratio'] for r in rows):9.3f} "
            f"{sum(r['cpu'] for r in rows) / sum(r['sim'] for r in rows):12.3f}",
            flush=True,
        )
        scenes: dict[str, list[bool]] = {}
        for trial, row in zip(trials, rows, strict=True):
            scenes.setdefault(trial.name.split("/")[0], []).append(row["reached"])
        print(
            "        reached per scene: "
            + ", ".join(f"{name} {sum(r)}/{len(r)}" for name, r in scenes.items()),
            flush=True,
        )


if __name__ == "__main__":
    main()
