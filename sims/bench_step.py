"""Times one control step of the YuMi RMPflow controller: state in, q̈ out.

The tree is :func:`~rmp_drake.yumi.controller.build_yumi_rmpflow`'s on the demo
scenario's scene (``sims/scenarios/demo.yaml``: the table box and three cylinders): 14
DOF, every control point of ``models/yumi/control_points.yaml`` against the 4 obstacles,
a pose target per arm (origin + x and z axes; the left target, which has no orientation
in the scenario, gets ``rpy = (π, 0, π/2)``), joint and velocity limits, posture and
damping.

Method. Every evaluation follows a new value fixed on the controller's ``state`` input
(the scenario's ``q0`` and a random velocity, plus a fresh 1e-6 perturbation), which
invalidates every cache entry downstream of it. Each repetition measures both (so both
see the same machine load):

- *step*: ``FixValue(state)`` + ``desired_acceleration.Eval`` on the controller
  Diagram, timed together: the cost of one control step as a simulator pays it.
- *breakdown*: after ``FixValue(state)`` (timed alone: "input"), each system's output
  is evaluated on its own subsystem context in data-flow order: the kinematics'
  ``task_spaces`` (nothing cached yet), then each leaf kind's ``rmp`` (kinematics
  cached), then the combiner's ``desired_acceleration`` (everything else cached:
  pullback + resolve). Each row is then exactly one system's Calc plus its port
  evaluation overhead, and the rows add up to about the step time (the joint-space
  kinds, joint limits, velocity limits, posture and damping, are one system,
  ``joint_space``). The indented "of which" rows time, inside those systems, the
  obstacle and pair distances (``DistanceKinds.obstacle_distances`` and
  ``pair_distances`` of the task maps' ``distance_kinds``, the active sets' or every
  instance's) and each system's leaf
  evaluations (the leaves' ``_evaluate``, what the system calls); they are measured by
  wrapping those calls during the breakdown only (the wrapper adds ~1 µs per call).

Medians over ``--repeats`` (default 2000) repetitions after ``--warmup`` untimed ones,
of the wall-clock time (``time.perf_counter``) and of the thread's CPU time
(``time.thread_time``, which leaves out the time the thread is descheduled and so is
the steadier number on a loaded machine; the two agree on an idle one), and the step's
minimum (the least load-sensitive figure). The machine's load average is printed with
the figures.

Scaling (``--scaling-repeats``, default 300 per cell; 0 skips it): the step median for
11, 22, 44 and 88 control points (every 4th, every 2nd, all, all twice with a 1 cm
shift) against 1, 4, 16 and 32 obstacles (the table; the demo scene; plus boxes,
cylinders and spheres placed with a fixed seed), and the least-squares fit
``t = t0 + a·C + b·C·O``: ``a`` is the cost of a control point's kinematics, ``b`` that
of one distance leaf, and the residuals show how linear the growth is.

    PYTHONPATH=. .venv/bin/python sims/bench_step.py [--repeats 2000] [--scaling-repeats 300]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.kinematics.control_point import ControlPoint
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    add_joint_space_leaves,
    add_tcp_targets,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    add_yumi_with_scene,
    load_control_points,
)

DEMO = Path(__file__).resolve().parent / "scenarios" / "demo.yaml"
#: Orientation given to a scenario target that has none, so both arms get pose targets.
DEFAULT_RPY = [math.pi, 0.0, math.pi / 2]
#: The scaling table's axes.
SCALING_POINTS = (11, 22, 44, 88)
SCALING_OBSTACLES = (1, 4, 16, 32)


def build_controller(num_points: int | None = None, num_obstacles: int | None = None):
    """The YuMi RMPflow controller on the demo scene, with a pose target per arm.

    Args:
        num_points: ``None`` for the YuMi's control points as they are; else one of
            :data:`SCALING_POINTS` (a subset, or every point twice).
        num_obstacles: ``None`` for the demo scene's 4 obstacles; else one of
            :data:`SCALING_OBSTACLES` (the table alone, or the scene plus extra shapes).

    Returns:
        ``(rmp_builder, controller, targets, q0)``: the :class:`RmpFlowBuilder` (for its
        task maps), the controller Diagram, the two targets and the scenario's posture.
    """
    scenario = load_scenario(DEMO)
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    targets = [
        t if t.rpy_WT else dataclasses.replace(t, rpy_WT=list(DEFAULT_RPY))
        for t in targets_by_phase(scenario)[0]
    ]
    q0 = np.asarray(scenario.q0)
    if num_points is None and num_obstacles is None:
        rmp, controller = build_yumi_rmpflow(plant, scene_graph, targets, q0)
        return rmp, controller, targets, q0
    # The same tree as build_yumi_rmpflow's, with other control points and obstacles.
    p = YumiRmpParams()
    rmp = RmpFlowBuilder(plant)
    add_tcp_targets(rmp, targets, p.attractor_leaf(), p.axis_leaf())
    rmp.add_control_points(_scaled_points(num_points or 44), leaf=p.collision_leaf())
    _add_obstacles(rmp, scene_graph, num_obstacles or 4)
    add_joint_space_leaves(rmp, p, q0)
    return rmp, rmp.build(), targets, q0


def _scaled_points(count: int) -> list[ControlPoint]:
    """``count`` of :data:`SCALING_POINTS` control points from the YuMi's 44."""
    points = load_control_points()
    if count == 88:  # every point twice, the copy shifted by 1 cm along the body's z
        shifted = [
            dataclasses.replace(c, p_BC=(c.p_BC[0], c.p_BC[1], c.p_BC[2] + 0.01)) for c in points
        ]
        return points + shifted
    step = {11: 4, 22: 2, 44: 1}[count]
    return points[::step]


def _add_obstacles(rmp: RmpFlowBuilder, scene_graph, count: int) -> None:
    """The table (1), the demo scene (4) or the scene plus boxes, cylinders and spheres."""
    if count == 1:
        rmp.add_obstacles_from_scene_graph(scene_graph, prefix=f"{OBSTACLE_PREFIX}table")
        return
    names = rmp.add_obstacles_from_scene_graph(scene_graph, prefix=OBSTACLE_PREFIX)
    rng = np.random.default_rng(7)
    shapes = (Box(0.08, 0.1, 0.12), Cylinder(0.03, 0.2), Sphere(0.04))
    for k in range(count - len(names)):
        X = RigidTransform(
            RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)),
            [rng.uniform(0.3, 0.7), rng.uniform(-0.5, 0.5), rng.uniform(0.05, 0.4)],
        )
        rmp.add_obstacle(f"extra_{k}", shapes[k % 3], X)


def _median_us(samples) -> float:
    """The median of ``samples`` (seconds) in microseconds."""
    return float(np.median(samples)) * 1e6


def _clocks() -> tuple[float, float]:
    """Wall-clock and thread CPU time now (seconds)."""
    return time.perf_counter(), time.thread_time()


class _CallTimer:
    """Wraps a callable and adds up the wall-clock time spent in it."""

    def __init__(self, fn) -> None:
        self.fn, self.total = fn, 0.0

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - start


class _Controller:
    """A built controller with its context, ports and a stream of new states."""

    def __init__(self, rmp, controller, targets, q0, count: int, seed: int) -> None:
        self.rmp, self.controller = rmp, controller
        self.context = controller.CreateDefaultContext()
        for target in targets:
            X_WT = RigidTransform(RollPitchYaw(target.rpy_WT), np.asarray(target.p_WT))
            controller.GetInputPort(f"X_WT_{target.arm}").FixValue(self.context, X_WT)
        self.state = controller.GetInputPort("state")
        self.qdd = controller.GetOutputPort("desired_acceleration")
        rng = np.random.default_rng(seed)
        base = np.concatenate([q0, 0.5 * rng.normal(size=q0.size)])
        self.states = base + 1e-6 * rng.normal(size=(count, base.size))

    def step(self, i: int) -> tuple[float, float]:
        """One timed step (FixValue + Eval) on state ``i``: (wall, cpu) seconds."""
        wall, cpu = _clocks()
        self.state.FixValue(self.context, self.states[i])
        self.qdd.Eval(self.context)
        wall_end, cpu_end = _clocks()
        return wall_end - wall, cpu_end - cpu


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def breakdown(args) -> None:
    """The YuMi tree's step and per-system breakdown (module docstring)."""
    rmp, controller, targets, q0 = build_controller()
    tm = rmp.task_maps
    total = args.warmup + args.repeats
    c = _Controller(rmp, controller, targets, q0, total, args.seed)
    context = c.context

    # The breakdown's rows: each system's output in data-flow order.
    kinematics = controller.GetSubsystemByName("kinematics")
    combiner = controller.GetSubsystemByName("combiner")
    # The leaf kinds: the combiner's rmp_<kind> inputs, in its order.
    kinds = [
        combiner.get_input_port(i).get_name().removeprefix("rmp_")
        for i in range(combiner.num_input_ports())
        if combiner.get_input_port(i).get_name().startswith("rmp_")
    ]
    rows = [("kinematics", kinematics.GetOutputPort("task_spaces"), kinematics)]
    for kind in kinds:
        system = controller.GetSubsystemByName(kind)
        rows.append((f"leaf: {kind}", system.GetOutputPort("rmp"), system))
    rows.append(
        ("combiner (pullback+resolve)", combiner.GetOutputPort("desired_acceleration"), combiner)
    )
    ports = [port for _, port, _ in rows]
    sub_contexts = [controller.GetSubsystemContext(system, context) for _, _, system in rows]

    # "Of which" timers, installed during the breakdown only: the obstacle and pair
    # distances in the kinematics (the task maps' distance kinds, full or active sets) and the
    # leaf calls of each kind.
    distances = tm.distance_kinds
    # (owner, attribute, row)
    hooks = [(distances, "obstacle_distances", 0), (distances, "pair_distances", 0)]
    for r, (_, _, system) in enumerate(rows[1:-1], start=1):
        hooks += [(batch, "evaluate", r) for batch in system._batches]
    originals = [getattr(owner, name) for owner, name, _ in hooks]
    timers = [_CallTimer(fn) for fn in originals]

    def install(on: bool) -> None:
        for (owner, name, _), fn, timer in zip(hooks, originals, timers, strict=True):
            if on:
                setattr(owner, name, timer)
            elif owner is distances:  # back to the class's method
                delattr(owner, name)
            else:
                setattr(owner, name, fn)

    step = []  # (wall, cpu) per repetition
    samples: list[list[tuple[float, float]]] = [[] for _ in range(len(rows) + 1)]
    inner: list[list[float]] = [[] for _ in range(len(rows))]  # "of which" per row
    for i in range(total):
        times_step = c.step(i)
        # Breakdown: a new state (FixValue timed alone), then each system's output.
        install(True)
        for timer in timers:
            timer.total = 0.0
        wall, cpu = _clocks()
        c.state.FixValue(context, c.states[i] + 1e-7)
        wall_end, cpu_end = _clocks()
        times = [(wall_end - wall, cpu_end - cpu)]
        for port, sub in zip(ports, sub_contexts, strict=True):
            wall, cpu = _clocks()
            port.Eval(sub)
            wall_end, cpu_end = _clocks()
            times.append((wall_end - wall, cpu_end - cpu))
        install(False)
        if i >= args.warmup:
            step.append(times_step)
            for row, t in zip(samples, times, strict=True):
                row.append(t)
            per_row = [0.0] * len(rows)
            for (_, _, r), timer in zip(hooks, timers, strict=True):
                per_row[r] += timer.total
            for r in range(len(rows)):
                inner[r].append(per_row[r])

    C, O = len(tm.control_points), len(tm.obstacles)
    print(
        f"YuMi RMPflow step: {q0.size} DOF, {C} control points x {O} obstacles "
        f"({C * O} distance leaves), {len(targets)} pose targets, joint limits, posture, "
        f"damping; median of {args.repeats}; {_load()}"
    )
    width = 34
    print(f"{'part':<{width}} {'wall (us)':>10} {'cpu (us)':>10}")
    print("-" * (width + 22))
    medians = [(_median_us([t[0] for t in s]), _median_us([t[1] for t in s])) for s in samples]
    labels = ["input (FixValue)"] + [name for name, _, _ in rows]
    inner_names = ["obstacle + pair distances"] + ["leaf calls"] * (len(rows) - 2)
    for r, (name, (wall, cpu)) in enumerate(zip(labels, medians, strict=True)):
        print(f"{name:<{width}} {wall:10.1f} {cpu:10.1f}")
        if 1 <= r <= len(rows) - 1 and r - 1 < len(inner_names):
            label = f"  of which {inner_names[r - 1]}"
            print(f"{label:<{width}} {_median_us(inner[r - 1]):10.1f}")
    print("-" * (width + 22))
    wall_sum, cpu_sum = (sum(m[i] for m in medians) for i in (0, 1))
    print(f"{'sum of parts':<{width}} {wall_sum:10.1f} {cpu_sum:10.1f}")
    step_wall, step_cpu = (_median_us([t[i] for t in step]) for i in (0, 1))
    print(f"{'step (FixValue + Eval)':<{width}} {step_wall:10.1f} {step_cpu:10.1f}")
    print(f"{'step, minimum':<{width}} {min(t[0] for t in step) * 1e6:10.1f}")
    print(f"({_load()} at the end)")


def scaling(args) -> None:
    """The step median (and minimum) over control points × obstacles, and their linear fits."""
    repeats, warmup = args.scaling_repeats, 50
    shape = (len(SCALING_POINTS), len(SCALING_OBSTACLES))
    medians, minima = np.zeros(shape), np.zeros(shape)
    for a, C in enumerate(SCALING_POINTS):
        for b, O in enumerate(SCALING_OBSTACLES):
            rmp, controller, targets, q0 = build_controller(C, O)
            assert len(rmp.task_maps.control_points) == C and len(rmp.task_maps.obstacles) == O
            c = _Controller(rmp, controller, targets, q0, warmup + repeats, args.seed)
            times = [c.step(i)[0] for i in range(warmup + repeats)][warmup:]
            medians[a, b], minima[a, b] = _median_us(times), min(times) * 1e6
    Cs, Os = np.meshgrid(SCALING_POINTS, SCALING_OBSTACLES, indexing="ij")
    design = np.stack([np.ones(Cs.size), Cs.ravel(), (Cs * Os).ravel()], axis=1)
    for label, grid in (("median", medians), ("minimum", minima)):
        print(
            f"\nScaling: step {label} (us) of {repeats}; rows control points C, columns obstacles O"
        )
        print(f"{'C / O':>8}" + "".join(f"{O:>10d}" for O in SCALING_OBSTACLES))
        for a, C in enumerate(SCALING_POINTS):
            print(f"{C:>8d}" + "".join(f"{t:10.1f}" for t in grid[a]))
        coefficients, *_ = np.linalg.lstsq(design, grid.ravel(), rcond=None)
        residual = grid.ravel() - design @ coefficients
        t0, per_point, per_leaf = coefficients
        print(
            f"fit t = t0 + a*C + b*C*O: t0 = {t0:.1f} us, a = {per_point:.2f} us per control "
            f"point, b = {per_leaf:.3f} us per distance leaf; largest residual "
            f"{np.abs(residual).max():.1f} us ({100 * np.abs(residual / grid.ravel()).max():.1f}%)"
        )
    print(f"({_load()})")


def main() -> None:
    """Runs the breakdown, then the scaling table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scaling-repeats", type=int, default=300)
    args = parser.parse_args()
    breakdown(args)
    if args.scaling_repeats > 0:
        scaling(args)


if __name__ == "__main__":
    main()
