"""The benchmark's trial drive against Drake's Simulator: CPU per control step.

Runs the same trials (the fixed-rate 4 ms drive) twice: with the lean loop of
``rmp_drake.benchmark.trial`` (controller evaluated with its ``state`` input fixed,
exact ZOH update; measured with its collision check and convergence bookkeeping, up to
convergence or the 5 s time-out) and, for 1250 steps (5 s), with a ``Simulator`` over
``add_kinematic_drive`` (the controller, the ``KinematicIntegrator``, the SceneGraph
pose wiring; no monitor, no logging, no collision check). Prints CPU seconds per step.

Usage (from the repository root)::

    .venv/bin/python sims/bench_drive.py [--controllers rmpflow pf_basic] [--trials 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.benchmark.trial import (
    CONTROLLERS,
    TrialSpec,
    run_trial,
    scenario_hash,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.systems.drive import add_kinematic_drive
from rmp_drake.yumi.baselines import build_baseline
from rmp_drake.yumi.controller import build_yumi_rmpflow
from rmp_drake.yumi.model import add_yumi_with_scene

SCENE = Path(__file__).resolve().parent / "scenarios" / "env_small_0.yaml"


def simulator_steps(name: str, trial: int, steps: int) -> float:
    """CPU seconds of ``steps`` control steps of trial ``trial`` through the Simulator."""
    scenario = load_scenario(SCENE)
    targets = list(targets_by_phase(scenario).values())[trial]
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    q0 = np.asarray(scenario.q0)
    kind, scaling = CONTROLLERS[name]
    if kind == "rmpflow":
        _, controller = build_yumi_rmpflow(plant, scene_graph, targets, q0, None, builder)
    else:
        _, controller = build_baseline(
            kind, scaling, plant, scene_graph, targets, q0, None, builder
        )
    h = scenario.controller.control_period
    integrator = add_kinematic_drive(builder, plant, scene_graph, controller, h)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    integrator.set_state(integrator.GetMyContextFromRoot(context), q0)
    controller.GetInputPort(f"p_WT_{targets[0].arm}").FixValue(
        controller.GetMyContextFromRoot(context), np.asarray(targets[0].p_WT)
    )
    simulator.Initialize()
    start = time.process_time()
    simulator.AdvanceTo(steps * h)
    return time.process_time() - start


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs="+", default=["rmpflow", "pf_basic"])
    parser.add_argument("--trials", type=int, default=2, help="trials of env_small_0")
    args = parser.parse_args(argv)
    steps = 1250
    spec_hash = scenario_hash(SCENE)
    for name in args.controllers:
        for trial in range(args.trials):
            spec = TrialSpec(name, SCENE.stem, str(SCENE), trial, spec_hash)
            run_trial(spec, max_steps=5)  # build and cache the controller first
            lean = run_trial(spec, max_steps=steps)
            sim = simulator_steps(name, trial, steps)
            print(
                f"{name} trial {trial}: lean loop {1000 * lean.cpu_time / lean.steps:.3f} ms/step"
                f" ({lean.steps} steps, with the collision check), Simulator"
                f" {1000 * sim / steps:.3f} ms/step; load {os.getloadavg()[0]:.1f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
