"""Section 5.1 demonstrations (Figs. 2 and 3): why ``J̇ẋ`` and the curvature terms matter.

Writes ``fig2_barrier_1d.png``, ``fig3_particle_2d.png`` and ``section51_numbers.json``
to ``--out`` (default ``docs/figures``); see ``docs/figures.md``. Same as
``rmp-drake demo2d``.

    PYTHONPATH=. python sims/section51.py [--out docs/figures] [--quiet]
"""

from __future__ import annotations

import argparse
import sys

from rmp_drake.section51 import run_section51


def main() -> int:
    """Parses the arguments and runs :func:`rmp_drake.section51.run_section51`."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures", help="output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or summary")
    args = parser.parse_args()
    return run_section51(out_dir=args.out, quiet=args.quiet)


if __name__ == "__main__":
    sys.exit(main())
