"""Why ``drake_diffik`` trials miss their targets, from a benchmark run's ``trials.csv``.

For every unreached trial of the controllers given, the final state's exact
robot–obstacle clearance (the benchmark's checker) and each joint's distance to its
nearest position limit: a miss is *QP failed* when its notes count QP failures (DiffIK
then commands zero velocity and the state stays), *at an obstacle* when it ends within
``--contact`` of an obstacle (DiffIK's collision constraint, at ``φ_s`` = 5 mm, holds it
there), *at a joint limit* when a joint ends within ``--limit`` of a limit, *moving* when
it did not converge; several can hold. Also which targets one controller reaches and
the other does not.

Usage (from the repository root)::

    .venv/bin/python sims/diffik_misses.py out/bench/trials.csv [--controllers rmpflow drake_diffik]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from rmp_drake.benchmark.collision import make_collision_checker
from rmp_drake.benchmark.run import SIMS_DIR
from rmp_drake.benchmark.store import read_trials_csv
from rmp_drake.scenario.io import load_scenario


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv")
    parser.add_argument("--controllers", nargs="+", default=["rmpflow", "drake_diffik"])
    parser.add_argument("--contact", type=float, default=0.006, help="m")
    parser.add_argument("--limit", type=float, default=0.2, help="rad")
    args = parser.parse_args(argv)
    rows = [r for r in read_trials_csv(Path(args.csv)) if r.controller in args.controllers]
    checkers = {}
    reached = {c: set() for c in args.controllers}
    for name in args.controllers:
        kinds: Counter[str] = Counter()
        misses = [r for r in rows if r.controller == name and not r.reached]
        for r in rows:
            if r.controller == name and r.reached:
                reached[name].add((r.env, r.trial))
        for r in misses:
            if r.env not in checkers:
                scenario = load_scenario(SIMS_DIR / "scenarios" / f"{r.env}.yaml")
                checkers[r.env] = make_collision_checker(scenario)
            checker = checkers[r.env]
            q = np.asarray(r.q_final)[None]
            clearance = float(checker.clearances(q).obstacle[0])
            plant = checker.scene.plant
            lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
            margin = np.minimum(q[0] - lo, hi - q[0])
            reasons = []
            if "QP failures" in r.error:
                reasons.append("QP failed")
            if clearance <= args.contact:
                reasons.append("at an obstacle")
            if margin.min() <= args.limit:
                reasons.append("at a joint limit")
            if not r.converged:
                reasons.append("moving")
            kinds[" + ".join(reasons) or "other"] += 1
        print(f"{name}: {len(misses)} misses")
        for reason, count in kinds.most_common():
            print(f"  {count:3d}  {reason}")
    if len(args.controllers) == 2:
        a, b = args.controllers
        print(
            f"reached by both {len(reached[a] & reached[b])}, only {a}"
            f" {len(reached[a] - reached[b])}, only {b} {len(reached[b] - reached[a])}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
