"""Times each leaf kind's evaluation at the YuMi controller's instance counts and inputs.

The leaves and their inputs are taken from the demo controller of ``sims/bench_step.py``
(its :func:`build_controller`) at the scenario's start with a random velocity: each
batch's leaf and the ``(x, ẋ)`` its system passes it. For every batch it prints the
median of ``--repeats`` calls of the leaf's ``_evaluate`` (what the Drake layer calls)
and, for the leaves with a float path for few instances (``AttractorRmp``,
``JointLimitRmp``), of the numpy path alone on the same input, with the machine's load
average.

    PYTHONPATH=. .venv/bin/python sims/bench_leaves.py [--repeats 5000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_step import build_controller  # noqa: E402


def captured_inputs(seed: int = 0) -> list[tuple[str, object, np.ndarray, np.ndarray]]:
    """``(system, leaf, x, ẋ)`` of every leaf batch of the demo controller at one state."""
    rmp, controller, targets, q0 = build_controller()
    context = controller.CreateDefaultContext()
    for target in targets:
        X_WT = RigidTransform(RollPitchYaw(target.rpy_WT), np.asarray(target.p_WT))
        controller.GetInputPort(f"X_WT_{target.arm}").FixValue(context, X_WT)
    rng = np.random.default_rng(seed)
    state = np.concatenate([q0, 0.5 * rng.normal(size=q0.size)])
    controller.GetInputPort("state").FixValue(context, state)
    combiner = controller.GetSubsystemByName("combiner")
    captured = []
    for i in range(combiner.num_input_ports()):
        name = combiner.get_input_port(i).get_name()
        if not name.startswith("rmp_"):
            continue
        system = controller.GetSubsystemByName(name.removeprefix("rmp_"))
        originals = [batch.evaluate for batch in system._batches]
        for batch, original in zip(system._batches, originals, strict=True):

            def record(x, xd, leaf=batch.leaf, original=original, system=name):
                captured.append((system, leaf, x.copy(), xd.copy()))
                return original(x, xd)

            batch.evaluate = record
        system.GetOutputPort("rmp").Eval(controller.GetSubsystemContext(system, context))
        for batch, original in zip(system._batches, originals, strict=True):
            batch.evaluate = original
    return captured


def median_us(fn, x, xd, repeats: int) -> float:
    """Median wall time of ``fn(x, xd)`` in µs, after 200 untimed calls."""
    for _ in range(200):
        fn(x, xd)
    samples = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn(x, xd)
        samples[i] = time.perf_counter() - start
    return float(np.median(samples)) * 1e6


def numpy_path(leaf):
    """The leaf's all-numpy evaluation, for the leaves that also have a float path for few
    instances (their module's ``SCALAR_MAX_INSTANCES``, set to 0 during the call)."""
    modules = [sys.modules[cls.__module__] for cls in type(leaf).__mro__]
    module = next((m for m in modules if hasattr(m, "SCALAR_MAX_INSTANCES")), None)
    if module is None:
        return None

    def evaluate(x, xd):
        limit = module.SCALAR_MAX_INSTANCES
        module.SCALAR_MAX_INSTANCES = 0
        try:
            return leaf._evaluate(x, xd)
        finally:
            module.SCALAR_MAX_INSTANCES = limit

    return evaluate


def main() -> None:
    """Prints one row per leaf batch."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5000)
    args = parser.parse_args()
    one, five, _ = os.getloadavg()
    print(f"median of {args.repeats}; load average {one:.2f} (1 min), {five:.2f} (5 min)")
    print(f"{'system':<20} {'leaf':<18} {'K':>4} {'_evaluate (us)':>15} {'numpy path (us)':>16}")
    for system, leaf, x, xd in captured_inputs():
        t = median_us(leaf._evaluate, x, xd, args.repeats)
        other = numpy_path(leaf)
        t_np = f"{median_us(other, x, xd, args.repeats):16.1f}" if other else f"{'':>16}"
        print(f"{system:<20} {type(leaf).__name__:<18} {x.shape[0]:>4} {t:15.1f} {t_np}")


if __name__ == "__main__":
    main()
