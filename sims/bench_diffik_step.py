"""CPU cost of one control step: RMPflow's tree against Drake's DiffIK QP, the same run.

Runs benchmark trials (the lean 4 ms drive of ``rmp_drake.benchmark.trial``, up to
convergence or the 5 s time-out) of both controllers, alternating trial by trial so both
see the same machine load, and times every evaluation of the controller Diagram's output
(``desired_acceleration`` of ``rmpflow``, ``commanded_velocity`` of ``drake_diffik``:
the state was just set, so every cache below it is recomputed) with
``time.process_time``. Prints the median, mean and 90th percentile per controller and
the load average.

Usage (from the repository root)::

    .venv/bin/python sims/bench_diffik_step.py [--envs env_small_0 env_large_0] [--targets 0-4]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import rmp_drake.benchmark.trial as trial
from rmp_drake.benchmark.run import SIMS_DIR, parse_targets
from rmp_drake.yumi.diffik import solver_output_silenced

CONTROLLERS = ("rmpflow", "drake_diffik")


class _TimedPort:
    """An output port whose ``Eval`` records its process CPU time."""

    def __init__(self, port, times: list[float]) -> None:
        self.port, self.times = port, times

    def Eval(self, context):  # noqa: N802 (the port's method name)
        t0 = time.process_time()
        value = self.port.Eval(context)
        self.times.append(time.process_time() - t0)
        return value


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["env_small_0", "env_large_0"])
    parser.add_argument("--targets", default="0-4")
    args = parser.parse_args(argv)
    times: dict[str, list[float]] = {name: [] for name in CONTROLLERS}
    load0 = os.getloadavg()
    for env in args.envs:
        path = Path(SIMS_DIR / "scenarios" / f"{env}.yaml")
        scene = trial._Scene(str(path))
        h = float(scene.scenario.controller.control_period)
        steps = int(round(scene.scenario.duration / h))
        for k in parse_targets(args.targets):
            targets = scene.phases[k]
            for name in CONTROLLERS:
                ctrl = trial._Controller(name, scene.scenario, targets, None)
                if ctrl.velocity is not None:
                    ctrl.velocity = _TimedPort(ctrl.velocity, times[name])
                    with solver_output_silenced():
                        drive = trial._drive(scene, ctrl, targets[0], h, steps)
                else:
                    ctrl.acceleration = _TimedPort(ctrl.acceleration, times[name])
                    drive = trial._drive(scene, ctrl, targets[0], h, steps)
                print(f"{env}:{k} {name}: {drive.steps} steps", flush=True)
    load1 = os.getloadavg()
    for name, t in times.items():
        t = 1e6 * np.asarray(t)
        print(
            f"{name}: {t.size} control steps, CPU per step median {np.median(t):.0f} µs,"
            f" mean {t.mean():.0f} µs, p90 {np.percentile(t, 90):.0f} µs"
        )
    print(
        "load average (1, 5, 15 min) at the start "
        + ", ".join(f"{x:.2f}" for x in load0)
        + "; at the end "
        + ", ".join(f"{x:.2f}" for x in load1)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
