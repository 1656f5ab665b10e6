"""Dual-arm coordination measurements: self-collision RMPs, moving obstacles, per-arm trees.

Three commands (each prints its table and the machine's load average)::

    PYTHONPATH=. .venv/bin/python sims/dual_arm.py scenarios [--only crossing]
    PYTHONPATH=. .venv/bin/python sims/dual_arm.py benchmark [--no-self-collision]
    PYTHONPATH=. .venv/bin/python sims/dual_arm.py step [--repeats 2000]

- ``scenarios``: ``sims/scenarios/crossing.yaml`` and ``moving_obstacle.yaml`` with the
  joint 14-D tree without and with self-collision RMPs and with one tree per arm: per
  target reached (≤ 1 cm) and its final error, robot–robot contact, the closest
  arm-to-arm and arm-to-torso distances (SceneGraph, every logged step), the closest
  robot–obstacle distance (scene and moving spheres), and the simulation's wall time
  per logged (control) step;
- ``benchmark``: the six ``env_*`` scenes (120 trials, each from ``q0``, 5 s time-out) at
  a fixed control period: reached, divergences, SceneGraph robot–obstacle collisions,
  control-point sphere penetrations of the scene obstacles, joints outside their
  position limits and above their speed limits, the closest arm-to-arm distance;
- ``step``: the median control step (``FixValue(state)`` + ``desired_acceleration``,
  as ``sims/bench_step.py``) of the joint tree without and with self-collision, of the
  per-arm trees together, and of each arm's tree alone (what it costs where each runs
  on its own processor).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.moving_spheres import moving_sphere_obstacles
from rmp_drake.simulation.runner import (
    POSITION_TOLERANCE,
    run_scenario,
    target_pose,
)
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.dual_arm import RobotSelfDistance
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    add_yumi_with_scene,
    arm_position_indices,
    build_yumi_scene,
    load_control_points,
)

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
ENVS = [f"env_{kind}_{i}" for kind in ("small", "large") for i in range(3)]
CONFIGS = {
    "joint, no self-collision": YumiRmpParams(self_collision=False),
    "joint tree": YumiRmpParams(),
    "per-arm trees": YumiRmpParams(per_arm_trees=True),
}


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def scenarios(args) -> None:
    """The issue's scenarios under the three controllers (module docstring)."""
    print(f"# {_load()}")
    for name in args.only or ["crossing", "moving_obstacle"]:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml")
        self_distance = RobotSelfDistance(scenario)
        for label, params in CONFIGS.items():
            result = run_scenario(scenario, params=params, quiet=True, plots=False, html=False)
            d = self_distance.distances(result.q)
            targets = ", ".join(
                f"{r.name} {'reached' if r.reached else 'not reached'} "
                f"({1000 * r.position_error:.1f} mm)"
                for r in result.targets
            )
            print(
                f"{name} | {label} | {targets} | contact {'YES' if d.contact else 'no'} | "
                f"arm-arm {1000 * d.arm_to_arm.min():.1f} mm | arm-torso "
                f"{1000 * d.arm_to_torso.min():.1f} mm | robot-obstacle "
                f"{1000 * result.min_distance.min():.1f} mm | "
                f"{1e3 * result.wall_time / result.times.size:.2f} ms/step"
            )
    print(f"# {_load()}")


def _sphere_clearance(plant, scene_graph, q: np.ndarray) -> float:
    """Smallest control-point sphere distance to the scene obstacles over ``q`` (N, 14)."""
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(load_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix=OBSTACLE_PREFIX)
    maps = rmp.task_maps
    context = plant.CreateDefaultContext()
    best = math.inf
    for qi in q:
        plant.SetPositions(context, qi)
        best = min(best, float(maps.compute(context)["distance"].y.min()))
    return best


def benchmark(args) -> None:
    """The six benchmark scenes, every trial (module docstring)."""
    params = YumiRmpParams(self_collision=not args.no_self_collision)
    print(
        f"# self-collision {'off' if args.no_self_collision else 'on'}, control period "
        f"{1000 * args.period:g} ms; {_load()}"
    )
    totals = dict(trials=0, reached=0, divergences=0, collisions=0, penetrations=0)
    totals.update(limits=0, speeding=0, contact=0)
    extremes = dict(clearance=math.inf, sphere=math.inf, arm=math.inf, torso=math.inf)
    extremes.update(limit_margin=math.inf, speed_ratio=0.0)
    wall = sim_time = 0.0
    for name in args.only or ENVS:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml")
        scenario = dataclasses.replace(
            scenario,
            controller=dataclasses.replace(scenario.controller, control_period=args.period),
        )
        try:
            result = run_scenario(scenario, params=params, quiet=True, plots=False, html=False)
        except RuntimeError as error:  # a non-finite state or leaf output: a divergence
            print(f"{name}: diverged ({error})")
            totals["divergences"] += len(scenario.targets)
            totals["trials"] += len(scenario.targets)
            continue
        wall += result.wall_time
        sim_time += float(result.times[-1])
        scene = build_yumi_scene(scenario)
        plant = scene.plant
        lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        v_max = plant.GetVelocityUpperLimits()
        self_distance = RobotSelfDistance(scenario).distances(result.q)
        reached = 0
        for r in result.targets:
            in_trial = ~np.isnan(result.errors[r.name][:, 0])
            q, v = result.q[in_trial], result.v[in_trial]
            totals["trials"] += 1
            reached += r.reached
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                totals["divergences"] += 1
            totals["collisions"] += bool(np.any(result.min_distance[in_trial] <= 0.0))
            totals["limits"] += bool(np.any((q < lo) | (q > hi)))
            totals["speeding"] += bool(np.any(np.abs(v) > v_max))
            contact = (self_distance.arm_to_arm[in_trial] <= 0) | (
                self_distance.arm_to_torso[in_trial] <= 0
            )
            totals["contact"] += bool(np.any(contact))
            extremes["limit_margin"] = min(
                extremes["limit_margin"], float(np.min(np.minimum(q - lo, hi - q)))
            )
            extremes["speed_ratio"] = max(extremes["speed_ratio"], float(np.max(np.abs(v) / v_max)))
        sphere = _sphere_clearance(plant, scene.scene_graph, result.q)
        totals["penetrations"] += sphere < 0
        totals["reached"] += reached
        extremes["clearance"] = min(extremes["clearance"], float(result.min_distance.min()))
        extremes["sphere"] = min(extremes["sphere"], sphere)
        extremes["arm"] = min(extremes["arm"], float(self_distance.arm_to_arm.min()))
        extremes["torso"] = min(extremes["torso"], float(self_distance.arm_to_torso.min()))
        print(
            f"{name}: {reached}/{len(result.targets)} reached (≤ {1000 * POSITION_TOLERANCE:g} "
            f"mm); SceneGraph robot-obstacle min {1000 * result.min_distance.min():.1f} mm; "
            f"sphere clearance min {1000 * sphere:.1f} mm; arm-arm min "
            f"{1000 * self_distance.arm_to_arm.min():.1f} mm, arm-torso min "
            f"{1000 * self_distance.arm_to_torso.min():.1f} mm"
        )
    print(
        f"total: {totals['reached']}/{totals['trials']} reached, {totals['divergences']} "
        f"divergences, {totals['collisions']} trials with a SceneGraph collision (min "
        f"{1000 * extremes['clearance']:.1f} mm), {totals['penetrations']} scenes with a "
        f"sphere penetration (min clearance {1000 * extremes['sphere']:.1f} mm), "
        f"{totals['limits']} trials outside a joint limit (min margin "
        f"{extremes['limit_margin']:.4f} rad), {totals['speeding']} above a speed limit "
        f"(max {100 * extremes['speed_ratio']:.0f} % of it), {totals['contact']} with "
        f"robot-robot contact (arm-arm min {1000 * extremes['arm']:.1f} mm, arm-torso min "
        f"{1000 * extremes['torso']:.1f} mm)"
    )
    if sim_time:
        print(
            f"simulation (without the checks): {wall / sim_time:.2f} s wall per simulated "
            f"second; {_load()}"
        )


def _timer(controller, targets, q0, count: int, seed: int = 0):
    """``(context, step(i) -> seconds)``: FixValue(state) + Eval on new states."""
    context = controller.CreateDefaultContext()
    for target in targets:
        port = f"X_WT_{target.arm}" if target.rpy_WT else f"p_WT_{target.arm}"
        value = target_pose(target) if target.rpy_WT else np.asarray(target.p_WT)
        controller.GetInputPort(port).FixValue(context, value)
    rng = np.random.default_rng(seed)
    base = np.concatenate([q0, 0.5 * rng.normal(size=q0.size)])
    states = base + 1e-6 * rng.normal(size=(count, base.size))
    state = controller.GetInputPort("state")
    qdd = controller.GetOutputPort("desired_acceleration")

    def step(i: int) -> float:
        start = time.perf_counter()
        state.FixValue(context, states[i])
        qdd.Eval(context)
        return time.perf_counter() - start

    return step


def step(args) -> None:
    """Median control step of the trees on the demo scene (module docstring)."""
    scenario = load_scenario(SCENARIOS / "demo.yaml")
    targets = targets_by_phase(scenario)[0]
    q0 = np.asarray(scenario.q0, dtype=float)
    count = args.warmup + args.repeats
    timers = {}
    for label, params in CONFIGS.items():
        builder = DiagramBuilder()
        plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
        rmp, controller = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, params, None, moving_sphere_obstacles(scenario)
        )
        timers[label] = _timer(controller, targets, q0, count)
        if params.per_arm_trees:
            for arm in ("right", "left"):
                sub = controller.GetSubsystemByName(arm)
                mine = [t for t in targets if t.arm == arm]
                timers[f"  {arm} arm's tree alone"] = _subtree_timer(sub, mine, q0, count, arm)
    samples = {label: [] for label in timers}
    for i in range(count):  # interleaved, so that every tree sees the same load
        for label, timer in timers.items():
            dt = timer(i)
            if i >= args.warmup:
                samples[label].append(dt)
    print(f"median of {args.repeats} control steps on the demo scene; {_load()}")
    for label, values in samples.items():
        print(f"{label:32s} {1e6 * np.median(values):8.1f} us (min {1e6 * np.min(values):.1f})")


def _subtree_timer(controller, targets, q0, count: int, arm: str):
    """A subtree controller timed alone: its own state and the other arm's as inputs."""
    context = controller.CreateDefaultContext()
    for target in targets:
        port = f"X_WT_{target.arm}" if target.rpy_WT else f"p_WT_{target.arm}"
        value = target_pose(target) if target.rpy_WT else np.asarray(target.p_WT)
        controller.GetInputPort(port).FixValue(context, value)
    rng = np.random.default_rng(0)
    x = np.concatenate([q0, 0.5 * rng.normal(size=q0.size)])
    states = x + 1e-6 * rng.normal(size=(count, x.size))
    scene = build_yumi_scene()
    own = np.array(arm_position_indices(scene.plant, arm))
    other = np.setdiff1d(np.arange(14), own)
    own_x, other_x = np.concatenate([own, 14 + own]), np.concatenate([other, 14 + other])
    state, other_state = controller.GetInputPort("state"), controller.GetInputPort("other_state")
    qdd = controller.GetOutputPort("desired_acceleration")

    def step(i: int) -> float:
        start = time.perf_counter()
        state.FixValue(context, states[i][own_x])
        other_state.FixValue(context, states[i][other_x])
        qdd.Eval(context)
        return time.perf_counter() - start

    return step


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenarios", help="crossing.yaml and moving_obstacle.yaml")
    p.add_argument("--only", nargs="*", help="scenario names")
    p.set_defaults(run=scenarios)
    p = sub.add_parser("benchmark", help="the six env_* scenes, 120 trials")
    p.add_argument("--no-self-collision", action="store_true")
    p.add_argument("--period", type=float, default=0.004, help="control period (s)")
    p.add_argument("--only", nargs="*", help="scene names")
    p.set_defaults(run=benchmark)
    p = sub.add_parser("step", help="control step time of the trees")
    p.add_argument("--repeats", type=int, default=2000)
    p.add_argument("--warmup", type=int, default=100)
    p.set_defaults(run=step)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
