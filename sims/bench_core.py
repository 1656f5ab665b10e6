"""Times one pushforward + pullback + resolve of a tree of 200 1-D leaves on a 14-D root.

Batched (one node holding the 200 task spaces, one vectorized computation) against one
node per leaf. Prints the median of ``--repeats`` runs (default 2000) for each.

    python sims/bench_core.py [--leaves 200] [--dim 14] [--repeats 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rmp_drake.core import AffineMap, Rmp, RmpRoot


def barrier_like(x: np.ndarray, xd: np.ndarray) -> Rmp:
    """A vectorized 1-D policy: force and metric grow as the distance ``x`` shrinks."""
    s = np.maximum(x, 1e-3)
    w = 1.0 / s**2
    return Rmp(w * (1.0 / s - xd), w[:, :, None])


def build_trees(leaves: int, dim: int, seed: int = 0) -> tuple[RmpRoot, RmpRoot]:
    """Returns (batched, one-node-per-leaf) trees over the same random linear task maps."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(leaves, 1, dim))
    b = rng.uniform(1.0, 2.0, size=(leaves, 1))
    batched = RmpRoot(dim)
    batched.add_child("distances", AffineMap(A, b), barrier_like)
    separate = RmpRoot(dim)
    for k in range(leaves):
        separate.add_child(f"d{k}", AffineMap(A[k], b[k]), barrier_like)
    return batched, separate


def median_time(root: RmpRoot, q: np.ndarray, qd: np.ndarray, repeats: int) -> float:
    """Median wall time of ``root.solve`` in seconds."""
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        root.solve(q, qd)
        times[i] = time.perf_counter() - start
    return float(np.median(times))


def main() -> None:
    """Runs the benchmark and prints both medians and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaves", type=int, default=200)
    parser.add_argument("--dim", type=int, default=14)
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args()
    batched, separate = build_trees(args.leaves, args.dim)
    rng = np.random.default_rng(1)
    q, qd = 0.1 * rng.normal(size=args.dim), 0.1 * rng.normal(size=args.dim)
    a, b = batched.solve(q, qd), separate.solve(q, qd)
    assert np.allclose(a.qdd, b.qdd, rtol=1e-8, atol=1e-8), "batched and separate trees differ"
    t_batched = median_time(batched, q, qd, args.repeats)
    t_separate = median_time(separate, q, qd, args.repeats)
    print(f"tree: {args.leaves} 1-D leaves on a {args.dim}-D root, median of {args.repeats}")
    print(f"batched (one node)      : {t_batched * 1e6:9.1f} us")
    print(f"one node per leaf       : {t_separate * 1e6:9.1f} us")
    print(f"speed-up                : {t_separate / t_batched:9.1f} x")


if __name__ == "__main__":
    main()
