"""The ``rmp-drake`` command line.

Subcommands:
    demo: the dual-arm YuMi reaching through clutter (the main job).
    sim: run any scenario file the same way.
    demo2d: the Section 5.1 1-D and 2-D demonstrations (figures into docs/figures).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _run(scenario_path, args: argparse.Namespace) -> int:
    from rmp_drake.apps.yumi_demo import load_demo_scenario, print_report, run_scenario

    scenario = load_demo_scenario(scenario_path)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}")
    result = run_scenario(scenario, args.out, quiet=args.quiet, meshcat=meshcat)
    print_report(result, scenario)
    for path in result.plots:
        print(f"plot: {path}")
    print(f"playback: {result.html}")
    if args.meshcat:
        input("Meshcat is serving the playback; press Enter to quit.")
    ok = result.collision_free and all(r.reached for r in result.targets)
    return 0 if ok else 1


def _demo(args: argparse.Namespace) -> int:
    return _run(None, args)


def _sim(args: argparse.Namespace) -> int:
    return _run(args.scenario, args)


def _demo2d(args: argparse.Namespace) -> int:
    from rmp_drake.apps.section51 import run_section51

    return int(run_section51(out_dir=args.out, quiet=args.quiet) or 0)


def _add_run_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--meshcat", action="store_true", help="also serve the playback live on localhost"
    )


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="rmp-drake",
        description="RMPflow motion generation in Drake: demos, simulations and benchmarks.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser("demo", help="the YuMi reaching through clutter, with Meshcat playback")
    _add_run_options(demo, "out/demo")
    demo.set_defaults(func=_demo)
    sim = sub.add_parser("sim", help="run a scenario file (YAML) the same way as the demo")
    sim.add_argument("scenario", help="path of the scenario YAML")
    _add_run_options(sim, "out/sim")
    sim.set_defaults(func=_sim)
    demo2d = sub.add_parser("demo2d", help="the Section 5.1 1-D and 2-D demonstrations")
    demo2d.add_argument("--out", default="docs/figures", help="figure folder")
    demo2d.add_argument("--quiet", action="store_true", help="no progress bar")
    demo2d.set_defaults(func=_demo2d)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rmp-drake``; returns the exit code."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
