"""How PF-basic's collisions depend on its obstacle weight ``w_o^max`` (a sensitivity check).

The benchmark's PF-basic uses ``w_o^max = κ`` (RMPflow's collision weight at contact,
docs/benchmark.md). This runs unscaled PF-basic on the six benchmark scenes with other
values of ``w_o^max`` (through ``YumiRmpParams.collision_kappa``, which only the
baselines' obstacle metric reads in a PF tree) and prints the Fig. 4 measures, so the
collision claim can be judged against the one free choice of the baseline.

Usage (from the repository root; heavy, ~1.5 s CPU per trial: run it alone)::

    .venv/bin/python sims/bench_pf_weight.py [--weights 1 10] [--controllers pf_basic ...]
        [--workers 2] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context

from rmp_drake.benchmark.run import (
    DEFAULT_ENVS,
    plan_benchmark,
    resolve_envs,
)
from rmp_drake.benchmark.store import summarize
from rmp_drake.benchmark.trial import run_trial
from rmp_drake.yumi.controller import YumiRmpParams


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=float, nargs="+", default=[1.0, 10.0])
    parser.add_argument(
        "--controllers", nargs="+", default=["pf_basic"], help="PF controllers (bench names)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", help="write the summaries here")
    args = parser.parse_args(argv)
    envs, _ = resolve_envs(list(DEFAULT_ENVS), None)
    bad = [c for c in args.controllers if not c.startswith("pf_")]
    if bad:
        parser.error(f"--controllers: only the PF baselines read w_o^max; got {bad}")
    specs = plan_benchmark(args.controllers, envs, None)
    results = {}
    for w in args.weights:
        params = dataclasses.replace(YumiRmpParams(), collision_kappa=w)
        start = time.perf_counter()
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            rows = list(pool.map(partial(run_trial, params=params), specs))
        wall = time.perf_counter() - start
        for name, s in summarize(rows, args.controllers).items():
            results[f"{name}@{w:g}"] = s
            print(
                f"{name} w_o^max = {w:g}: collision failure {s['collision_failure']['mean']:.3f},"
                f" intensity {s['collision_intensity']['mean']:.3f}"
                f" (n = {s['collision_intensity']['n']}), time {s['time_to_goal']['mean']:.2f} s,"
                f" length {s['path_length']['mean']:.2f}, goal distance"
                f" {s['goal_distance']['mean']:.3f} m, reached {s['reached']}/{s['trials']},"
                f" min distance {1000 * s['min_distance']:.1f} mm",
                flush=True,
            )
        print(f"[{len(rows)} trials in {wall:.0f} s wall, load {os.getloadavg()[0]:.1f}]")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
