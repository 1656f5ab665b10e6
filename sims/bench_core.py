"""Times one pushforward + pullback + resolve of small and large RMP-trees in the pure core.

The trees: ``N`` 1-D leaves (a barrier-like policy on random affine maps) on a 14-D root,
for ``N = 5`` (a small tree, where the core's fixed cost shows) and ``N = 200``; each
built twice, batched (one node holding the ``N`` task spaces, one vectorized
computation) and as one node per leaf. With 5 leaves the root metric has rank 5, so
resolve takes the pseudo-inverse path (an eigen-decomposition); with 200 it is
definite (a Cholesky solve). Prints the median of ``--repeats`` runs (default 2000)
of ``RmpRoot.solve`` for each, their minimum, and the machine's load average.

    python sims/bench_core.py [--leaves 5 200] [--dim 14] [--repeats 2000]
"""

from __future__ import annotations

import argparse
import os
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


def times(root: RmpRoot, q: np.ndarray, qd: np.ndarray, repeats: int) -> np.ndarray:
    """Wall times of ``root.solve`` in seconds, after 50 untimed calls."""
    for _ in range(50):
        root.solve(q, qd)
    samples = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        root.solve(q, qd)
        samples[i] = time.perf_counter() - start
    return samples


def main() -> None:
    """Runs the benchmark and prints medians, minima and the speed-ups."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaves", type=int, nargs="+", default=[5, 200])
    parser.add_argument("--dim", type=int, default=14)
    parser.add_argument("--repeats", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    q, qd = 0.1 * rng.normal(size=args.dim), 0.1 * rng.normal(size=args.dim)
    one, five, _ = os.getloadavg()
    print(
        f"pure-core trees on a {args.dim}-D root, median (min) of {args.repeats}; "
        f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"
    )
    print(f"{'leaves':>7} {'batched (us)':>20} {'one node per leaf (us)':>24} {'speed-up':>9}")
    for leaves in args.leaves:
        batched, separate = build_trees(leaves, args.dim)
        a, b = batched.solve(q, qd), separate.solve(q, qd)
        assert np.allclose(a.qdd, b.qdd, rtol=1e-8, atol=1e-8), "batched and separate differ"
        t_batched = times(batched, q, qd, args.repeats)
        t_separate = times(separate, q, qd, args.repeats)
        mb, ms = np.median(t_batched), np.median(t_separate)
        print(
            f"{leaves:>7d} {mb * 1e6:12.1f} ({t_batched.min() * 1e6:5.1f}) "
            f"{ms * 1e6:16.1f} ({t_separate.min() * 1e6:5.1f}) {ms / mb:9.1f}x"
        )


if __name__ == "__main__":
    main()
