"""Times one control step of the YuMi RMPflow controller: state in, q̈ out.

The tree is :func:`~rmp_drake.apps.yumi_rmpflow.build_yumi_rmpflow`'s on the demo
scenario's scene (``sims/scenarios/demo.yaml``: the table box and three cylinders): 14
DOF, every control point of ``models/yumi/control_points.yaml`` against the 4 obstacles,
a pose target per arm (origin + x and z axes; the left target, which has no orientation
in the scenario, gets ``rpy = (π, 0, π/2)``), joint limits, posture and damping.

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
  evaluation overhead, and the rows add up to about the step time.

Medians over ``--repeats`` (default 2000) repetitions after ``--warmup`` untimed ones,
of the wall-clock time (``time.perf_counter``) and of the thread's CPU time
(``time.thread_time``, which leaves out the time the thread is descheduled and so is
the steadier number on a loaded machine; the two agree on an idle one).

    PYTHONPATH=. .venv/bin/python sims/bench_step.py [--repeats 2000]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.apps.yumi_rmpflow import build_yumi_rmpflow
from rmp_drake.scenario import load_scenario, targets_by_phase
from rmp_drake.yumi import add_yumi_with_scene

DEMO = Path(__file__).resolve().parent / "scenarios" / "demo.yaml"
#: Orientation given to a scenario target that has none, so both arms get pose targets.
DEFAULT_RPY = [math.pi, 0.0, math.pi / 2]


def build_controller():
    """The YuMi RMPflow controller on the demo scene, with a pose target per arm.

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
    rmp, controller = build_yumi_rmpflow(plant, scene_graph, targets, np.asarray(scenario.q0))
    return rmp, controller, targets, np.asarray(scenario.q0)


def _median_us(samples) -> float:
    """The median of ``samples`` (seconds) in microseconds."""
    return float(np.median(samples)) * 1e6


def _clocks() -> tuple[float, float]:
    """Wall-clock and thread CPU time now (seconds)."""
    return time.perf_counter(), time.thread_time()


def main() -> None:
    """Builds the controller, runs both timing loops and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rmp, controller, targets, q0 = build_controller()
    tm = rmp.task_maps
    context = controller.CreateDefaultContext()
    for target in targets:
        X_WT = RigidTransform(RollPitchYaw(target.rpy_WT), np.asarray(target.p_WT))
        controller.GetInputPort(f"X_WT_{target.arm}").FixValue(context, X_WT)
    state_port = controller.GetInputPort("state")
    qdd_port = controller.GetOutputPort("desired_acceleration")

    rng = np.random.default_rng(args.seed)
    nv = q0.size
    base = np.concatenate([q0, 0.5 * rng.normal(size=nv)])
    total = args.warmup + args.repeats
    states = base + 1e-6 * rng.normal(size=(total, base.size))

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

    # Both loops run interleaved, so that both see the same machine load.
    step = []  # (wall, cpu) per repetition
    samples: list[list[tuple[float, float]]] = [[] for _ in range(len(rows) + 1)]
    for i in range(total):
        # Step: FixValue + Eval of the controller's output.
        wall, cpu = _clocks()
        state_port.FixValue(context, states[i])
        qdd_port.Eval(context)
        wall_end, cpu_end = _clocks()
        if i >= args.warmup:
            step.append((wall_end - wall, cpu_end - cpu))
        # Breakdown: a new state (FixValue timed alone), then each system's output.
        wall, cpu = _clocks()
        state_port.FixValue(context, states[i] + 1e-7)
        wall_end, cpu_end = _clocks()
        times = [(wall_end - wall, cpu_end - cpu)]
        for port, sub in zip(ports, sub_contexts, strict=True):
            wall, cpu = _clocks()
            port.Eval(sub)
            wall_end, cpu_end = _clocks()
            times.append((wall_end - wall, cpu_end - cpu))
        if i >= args.warmup:
            for row, t in zip(samples, times, strict=True):
                row.append(t)
    rows.insert(0, ("input (FixValue)", None, None))

    C, O = len(tm.control_points), len(tm.obstacles)
    print(
        f"YuMi RMPflow step: {nv} DOF, {C} control points x {O} obstacles "
        f"({C * O} distance leaves), {len(targets)} pose targets, joint limits, posture, "
        f"damping; median of {args.repeats}"
    )
    width = 30
    print(f"{'part':<{width}} {'wall (us)':>10} {'cpu (us)':>10}")
    print("-" * (width + 22))
    medians = [(_median_us([t[0] for t in s]), _median_us([t[1] for t in s])) for s in samples]
    for (name, _, _), (wall, cpu) in zip(rows, medians, strict=True):
        print(f"{name:<{width}} {wall:10.1f} {cpu:10.1f}")
    print("-" * (width + 22))
    wall_sum, cpu_sum = (sum(m[i] for m in medians) for i in (0, 1))
    print(f"{'sum of parts':<{width}} {wall_sum:10.1f} {cpu_sum:10.1f}")
    step_wall, step_cpu = (_median_us([t[i] for t in step]) for i in (0, 1))
    print(f"{'step (FixValue + Eval)':<{width}} {step_wall:10.1f} {step_cpu:10.1f}")


if __name__ == "__main__":
    main()
