"""Cost per state of the exact clearance check (``ClearanceChecker.check``).

The YuMi in a benchmark scene (4 cylinders and the table: 5 obstacles), every
robot–obstacle and robot–robot pair SceneGraph does not filter. States: a saved log
(``--log run.npz`` with ``q``) or smooth random trajectories around q0 (a random walk of
the joints, 2 ms apart, like a logged run). Prints the median over repeats of
``check`` (kinematics, bounds, exact pairs) per state, the exact pair evaluations per
state, and, for comparison, SceneGraph's ``ComputeSignedDistancePairwiseClosestPoints``
(0.1 m) per state. State the machine load with the numbers (printed).

    python sims/bench_clearance.py [--scenario sims/scenarios/env_small_0.yaml] [--states 20000]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.scenario.io import load_scenario
from rmp_drake.simulation.clearance_report import yumi_clearance_checker
from rmp_drake.yumi.model import add_yumi_with_scene

ROOT = Path(__file__).resolve().parents[1]


def random_walk(q0: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """``count`` states of smooth random joint motion around ``q0`` (≈1 rad/s, 2 ms apart)."""
    rng = np.random.default_rng(seed)
    v = np.zeros_like(q0)
    q = np.empty((count, q0.size))
    x = q0.copy()
    for i in range(count):
        v = 0.99 * v + 0.02 * rng.normal(size=q0.size) - 0.01 * (x - q0)
        x = x + 0.002 * v * 20.0
        q[i] = x
    return q


def main() -> None:
    """Command line entry (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "sims/scenarios/env_small_0.yaml")
    parser.add_argument("--log", type=Path, help="states from this .npz (key q)")
    parser.add_argument("--states", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    diagram = builder.Build()
    checker = yumi_clearance_checker(plant, scene_graph, diagram)
    if args.log:
        q = np.load(args.log)["q"]
    else:
        q = random_walk(np.asarray(scenario.q0, dtype=float), args.states)
    print(f"load average {os.getloadavg()} on {os.cpu_count()} cores")
    print(f"{scenario.name}: {len(checker.pairs)} pairs, {len(q)} states")
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = checker.check(q)
        times.append(time.perf_counter() - start)
    per_state = 1e3 * float(np.median(times)) / len(q)
    print(
        f"check: {per_state:.3f} ms/state (median of {args.repeats}), "
        f"{result.evaluated / len(q):.1f} exact pairs/state, {result.uncertified} uncertified; "
        f"min robot–obstacle {1000 * result.robot_obstacle().min():.2f} mm, "
        f"robot–robot {1000 * result.robot_robot().min():.2f} mm"
    )
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    sample = q[:: max(1, len(q) // 2000)]
    start = time.perf_counter()
    for x in sample:
        plant.SetPositions(plant_context, x)
        scene_graph.get_query_output_port().Eval(
            sg_context
        ).ComputeSignedDistancePairwiseClosestPoints(0.1)
    sg = 1e3 * (time.perf_counter() - start) / len(sample)
    print(f"SceneGraph pairwise query (0.1 m), for comparison: {sg:.3f} ms/state")


if __name__ == "__main__":
    main()
