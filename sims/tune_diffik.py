"""The one tuning of the ``drake_diffik`` controller: a grid of :class:`DiffIkParams` values
on a subset of the six benchmark scenes' targets.

Each grid point runs the benchmark's own trials (``run_trial``: the 4 ms drive, the exact
clearance of every control step) and prints reached, collisions, the smallest clearance,
converged, mean time to goal and path length. The frozen defaults of ``DiffIkParams``
were chosen from these runs (docs/reports/2026-12-drake-diffik.md); the full 120 trials
are then measured with ``rmp-drake bench --controllers rmpflow drake_diffik``.

Usage (from the repository root)::

    .venv/bin/python sims/tune_diffik.py --targets 0-4 \\
        --grid k_vx=0.008,0.016,0.03 safety_distance=0.005,0.01 [--workers 2] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context

from rmp_drake.benchmark.run import (
    DEFAULT_ENVS,
    parse_targets,
    plan_benchmark,
    resolve_envs,
)
from rmp_drake.benchmark.store import summarize
from rmp_drake.benchmark.trial import run_trial
from rmp_drake.yumi.diffik import DiffIkParams


def _grid(items: list[str]) -> list[dict[str, float]]:
    """``["a=1,2", "b=3"]`` → ``[{a: 1, b: 3}, {a: 2, b: 3}]``."""
    names = {f.name for f in dataclasses.fields(DiffIkParams)}
    axes = []
    for item in items:
        name, _, values = item.partition("=")
        if name not in names:
            raise SystemExit(f"--grid {item!r}: unknown parameter; valid: {', '.join(names)}")
        axes.append([(name, float(v)) for v in values.split(",")])
    return [dict(point) for point in itertools.product(*axes)]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", default="0-4", help="target indices per scene")
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS))
    parser.add_argument("--grid", nargs="*", default=[], help="NAME=V1,V2,... per parameter")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", help="write the summaries here")
    args = parser.parse_args(argv)
    envs, _ = resolve_envs(args.envs, None)
    specs = plan_benchmark(["drake_diffik"], envs, parse_targets(args.targets))
    results = []
    for point in _grid(args.grid):
        params = dataclasses.replace(DiffIkParams(), **point)
        start = time.perf_counter()
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            rows = list(pool.map(partial(run_trial, params=params), specs))
        wall = time.perf_counter() - start
        s = summarize(rows, ["drake_diffik"])["drake_diffik"]
        missed = [f"{r.env}:{r.trial}" for r in rows if not r.reached]
        print(
            f"{point}: reached {s['reached']}/{s['trials']}, collisions {s['collisions']},"
            f" self {s['self_collisions']}, min distance {1000 * s['min_distance']:.1f} mm,"
            f" converged {s['converged']}, time {s['time_to_goal']['mean']:.2f} s, length"
            f" {s['path_length']['mean']:.2f} rad  [{wall:.0f} s wall, load"
            f" {os.getloadavg()[0]:.1f}]",
            flush=True,
        )
        results.append({"params": dataclasses.asdict(params), "summary": s, "missed": missed})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
