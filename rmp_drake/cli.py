"""The ``rmp-drake`` command line.

Subcommands:
    demo: the dual-arm YuMi reaching through clutter (the main job); ``--perception``:
        the same scene seen only through depth cameras.
    sim: run any scenario file the same way.
    demo2d: the Section 5.1 1-D and 2-D demonstrations (figures into docs/figures).
    bench: the Appendix E benchmark (RMPflow against the potential-field baselines).

Before ``demo``, ``sim`` and ``bench`` simulate, the scenario is loaded
(:func:`rmp_drake.scenario.io.load_scenario`) and checked
(:func:`rmp_drake.simulation.preflight.validate_for_run`: joint limits and clearance at
``q0``, targets outside obstacles, above the table and reachable, sane sizes), and
``--out`` is checked; only then is the output folder created. ``--force`` runs a
scenario that fails the checks anyway, printing each problem as a warning.

Every bad input ends in **one line** on stderr, ``rmp-drake: <what>``, naming the
file and field (values quoted at most 80 characters), with no traceback unless
``--debug`` is given. Exit codes (:data:`EXIT_CODES`):

    0    finished: every target reached, no collision
    1    finished, but a target was not reached or a collision happened
    2    bad input (argument, file, scenario, --out): nothing was run or written
    3    internal error (a bug; --debug shows the traceback)
    130  interrupted (Ctrl-C); outputs already written are left as they are
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from rmp_drake.scenario.safe_yaml import (
    ScenarioError,
    display_path,
    one_line,
    quote_value,
)

if TYPE_CHECKING:  # pragma: no cover
    from rmp_drake.scenario.model import Scenario

#: Exit code of a bad input (nothing run, nothing written).
EXIT_BAD_INPUT = 2
#: Exit code of an internal error.
EXIT_INTERNAL = 3
#: Exit code after Ctrl-C (128 + SIGINT, the shell convention).
EXIT_INTERRUPTED = 130
#: Every exit code of ``rmp-drake`` and its meaning.
EXIT_CODES: dict[int, str] = {
    0: "finished: every target reached, no collision",
    1: "finished, but a target was not reached or a collision happened",
    EXIT_BAD_INPUT: "bad input (argument, file, scenario, --out): nothing was run or written",
    EXIT_INTERNAL: "internal error (a bug; --debug shows the traceback)",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); outputs already written are left as they are",
}
#: Longest line ``rmp-drake`` prints on stderr for an error (a last guard: the messages
#: are bounded where they are made, quoting values at most 80 characters).
MAX_MESSAGE_CHARS = 300


class CliError(Exception):
    """A bad input found by the command line; its message is one line (exit code 2)."""


def printable(text: str) -> str:
    """``text`` with every non-printable character (an escape, a NUL, a control or format
    character) written as its Python escape (``\\x1b``), so printing it cannot change the
    terminal or split the line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _say(message: str) -> None:
    """Prints one ``rmp-drake: ...`` line on stderr (non-printable characters escaped)."""
    line = one_line(f"rmp-drake: {message}", 4 * MAX_MESSAGE_CHARS)
    print(one_line(printable(line), MAX_MESSAGE_CHARS), file=sys.stderr, flush=True)


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        _say(f"{message} (see {self.prog} --help)")
        sys.exit(EXIT_BAD_INPUT)


# ----------------------------------------------------------------------------
# Checks before anything is written (usable by any run command).


def _quote_path(value: str) -> str:
    return quote_value(display_path(value))


def check_output_folder(value: str) -> Path:
    """Checks an ``--out`` value without writing anything.

    Refuses an empty value (it would write into the current folder silently), an
    existing file, a path below a file, and a folder whose nearest existing ancestor
    is not writable.

    Args:
        value: the ``--out`` argument.

    Returns:
        The folder (it may not exist yet; :func:`make_output_folder` creates it).

    Raises:
        CliError: one line naming ``--out`` and its value.
    """
    if not value.strip():
        raise CliError(f"--out {value!r}: an empty folder name (use --out . for this folder)")
    out = Path(value)
    where = f"--out {_quote_path(value)}"
    try:
        if out.exists() and not out.is_dir():
            raise CliError(f"{where}: is a file, not a folder")
        ancestor = out
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise CliError(f"{where}: cannot create it: {_quote_path(str(ancestor))} is a file")
    except OSError as e:
        raise CliError(f"{where}: cannot use it: {e.strerror}") from None
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise CliError(f"{where}: cannot write in {_quote_path(str(ancestor))}: permission denied")
    return out


def make_output_folder(out: Path) -> list[Path]:
    """Creates the output folder (and its parents) and checks that a file can be written.

    Args:
        out: the folder (checked by :func:`check_output_folder`).

    Returns:
        The folders created, deepest first (for :func:`remove_if_empty`).

    Raises:
        CliError: one line naming ``--out`` when it cannot be created or written;
            what was created is removed again.
    """
    created = [p for p in [out, *out.parents] if not p.exists()]
    where = f"--out {_quote_path(str(out))}"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        remove_if_empty(created)
        raise CliError(f"{where}: cannot create or write the folder: {e.strerror}") from None
    return created


def remove_if_empty(folders: list[Path]) -> None:
    """Removes folders (deepest first) that are still empty; stops at the first that is not."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


def check_before_run(scenario: Scenario, source: str, *, force: bool = False) -> None:
    """Runs the pre-run validation of a scenario; refuses it or, forced, warns.

    Args:
        scenario: the loaded scenario.
        source: how to name it in messages (its file).
        force: print each problem as a warning line and return instead of refusing.

    Raises:
        CliError: the first problem (and how many more there are), when not forced.
    """
    from rmp_drake.simulation.preflight import validate_for_run

    problems = validate_for_run(scenario)
    if not problems:
        return
    if force:
        for problem in problems:
            _say(f"warning: {source}: {problem}; running anyway (--force)")
        return
    more = len(problems) - 1
    tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    raise CliError(f"{source}: {problems[0]}{tail}")


# ----------------------------------------------------------------------------
# Subcommands.


def _run(scenario_path: str | None, args: argparse.Namespace) -> int:
    from rmp_drake.scenario.io import load_scenario
    from rmp_drake.scenario.model import targets_by_phase

    out = check_output_folder(args.out)
    if scenario_path is None:
        from rmp_drake.simulation.runner import default_scenario_path

        scenario_path = default_scenario_path()
    source = printable(display_path(scenario_path))  # printed: no raw control characters
    scenario = load_scenario(scenario_path)
    check_before_run(scenario, source, force=args.force)
    created = make_output_folder(out)
    try:
        from rmp_drake.simulation.runner import (
            print_report,
            run_scenario,
        )

        phases = len(targets_by_phase(scenario))
        print(
            f"rmp-drake: running {source}: {phases} phase(s) of up to {scenario.duration:g} s;"
            f" outputs in {display_path(out)}",
            flush=True,
        )
        meshcat = None
        if args.meshcat:
            from pydrake.geometry import Meshcat, MeshcatParams

            meshcat = Meshcat(MeshcatParams(host="localhost"))
            print(f"Meshcat: {meshcat.web_url()}")
        result = run_scenario(scenario, out, quiet=args.quiet, meshcat=meshcat)
    except BaseException:
        remove_if_empty(created)  # interrupted or failed before writing anything
        raise
    print_report(result, scenario)
    for path in result.plots:
        print(f"plot: {path}")
    print(f"playback: {result.html}")
    if args.meshcat:
        try:
            input("Meshcat is serving the playback; press Enter to quit.")
        except EOFError:
            pass
    ok = result.collision_free and all(r.reached for r in result.targets)
    return 0 if ok else 1


def _demo(args: argparse.Namespace) -> int:
    if args.perception:
        from rmp_drake.simulation.runner import perception_scenario_path

        return _run(perception_scenario_path(), args)
    return _run(None, args)


def _sim(args: argparse.Namespace) -> int:
    return _run(args.scenario, args)


def _demo2d(args: argparse.Namespace) -> int:
    out = check_output_folder(args.out)
    make_output_folder(out)
    from rmp_drake.section51 import run_section51

    return int(run_section51(out_dir=str(out), quiet=args.quiet) or 0)


def _bench(args: argparse.Namespace) -> int:
    """``rmp-drake bench``: exit 0 when every selected trial finished and no RMPflow
    trial collided, 1 when an RMPflow trial collided."""
    import shlex

    from rmp_drake.benchmark.executors import (
        ExecutorError,
        check_ray_address,
        check_workers,
    )
    from rmp_drake.benchmark.run import (
        QUICK,
        BenchError,
        BenchPlan,
        parse_controllers,
        parse_targets,
        plan_benchmark,
        protocol,
        resolve_envs,
        run_benchmark,
        save_generated,
    )
    from rmp_drake.benchmark.store import StoreError, StoreLock, check_store

    out = check_output_folder(args.out)
    if args.ray_address is not None and args.executor != "ray":
        raise CliError("--ray-address needs --executor ray")
    try:
        check_workers(args.workers, args.executor, args.ray_address)
        if args.executor == "ray":
            import importlib.util

            if importlib.util.find_spec("ray") is None:
                raise CliError(
                    "--executor ray: Ray is not installed (pip install 'rmp_drake[cluster]')"
                )
            if args.ray_address is not None:
                check_ray_address(args.ray_address)
        if out.is_dir():  # another run writing it: refused before the scenes are checked
            with StoreLock(out):
                pass
    except (ExecutorError, StoreError) as e:
        raise CliError(str(e)) from None
    try:
        if args.quick:
            if args.controllers or args.envs or args.targets:
                raise CliError("--quick selects its own controllers, envs and targets")
            controllers = list(QUICK["controllers"])
            env_names, targets = list(QUICK["envs"]), parse_targets(QUICK["targets"])
        else:
            controllers = parse_controllers(args.controllers)
            env_names, targets = args.envs, parse_targets(args.targets)
        envs, generated = resolve_envs(env_names, out)
        for env in envs:
            check_before_run(env.scenario, display_path(str(env.path)), force=args.force)
        plan = BenchPlan(controllers, envs, plan_benchmark(controllers, envs, targets), generated)
        # The store as it is (corrupted, another protocol, stale rows): refused before
        # anything is written; checked again under the lock.
        check_store(out, protocol(), {t.env: t.scene_hash for t in plan.trials if t.scene_hash})
    except (BenchError, StoreError) as e:
        raise CliError(str(e)) from None
    created = make_output_folder(out)
    command = "rmp-drake " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        with StoreLock(out):  # a second run on this --out is refused (exit 2)
            save_generated(plan)
            print(
                f"rmp-drake: bench: {len(plan.trials)} trials ({len(controllers)} controllers,"
                f" {len(envs)} environments); outputs in {display_path(str(out))}",
                flush=True,
            )
            run = run_benchmark(
                plan,
                out,
                workers=args.workers,
                executor=args.executor,
                ray_address=args.ray_address,
                quiet=args.quiet,
                command=command,
            )
    except (BenchError, StoreError, ExecutorError) as e:
        remove_if_empty(created)
        raise CliError(str(e)) from None
    print(
        f"rmp-drake: bench: ran {run.ran} trials in {run.wall_time:.1f} s wall,"
        f" {run.skipped} already done"
    )
    for path in run.outputs:
        print(f"output: {display_path(str(path))}")
    rmp = run.summary.get("rmpflow")
    return 1 if rmp and rmp["collisions"] else 0


def _add_common_options(parser: argparse.ArgumentParser) -> None:
    # SUPPRESS: a subcommand's default must not overwrite a --debug given before it.
    parser.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="tracebacks on errors"
    )


def _add_run_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--meshcat", action="store_true", help="also serve the playback live on localhost"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="run even if the pre-run checks fail (each problem is printed as a warning)",
    )
    _add_common_options(parser)


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser with every subcommand."""
    codes = "\n".join(f"  {code:<4d} {text}" for code, text in EXIT_CODES.items())
    parser = _Parser(
        prog="rmp-drake",
        description="RMPflow motion generation in Drake: demos, simulations and benchmarks.",
        epilog=f"exit codes:\n{codes}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser("demo", help="the YuMi reaching through clutter, with Meshcat playback")
    demo.add_argument(
        "--perception",
        action="store_true",
        help="the obstacles seen only through depth cameras (sims/scenarios/perception.yaml)",
    )
    _add_run_options(demo, "out/demo")
    demo.set_defaults(func=_demo)
    sim = sub.add_parser("sim", help="run a scenario file (YAML) the same way as the demo")
    sim.add_argument("scenario", help="path of the scenario YAML")
    _add_run_options(sim, "out/sim")
    sim.set_defaults(func=_sim)
    demo2d = sub.add_parser("demo2d", help="the Section 5.1 1-D and 2-D demonstrations")
    demo2d.add_argument("--out", default="docs/figures", help="figure folder")
    demo2d.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_common_options(demo2d)
    demo2d.set_defaults(func=_demo2d)
    bench = sub.add_parser(
        "bench",
        help="the Appendix E benchmark: controllers x trials, resumable (docs/benchmark.md)",
        description="Runs RMPflow and the potential-field baselines on the reaching-through-"
        "clutter trials in parallel; re-running the same command finishes only the trials "
        "missing from --out. Exit 0 when done, 1 if an RMPflow trial collided.",
    )
    bench.add_argument(
        "--controllers",
        nargs="+",
        help="controllers (default: all): rmpflow, pf_basic[_low|_med|_high],"
        " pf_nonlinear[_low|_med|_high], drake_diffik",
    )
    bench.add_argument(
        "--envs",
        nargs="+",
        help="environments (default: the six env_*): names in sims/scenarios, scenario"
        " files, or generated:SEED (held-out scenes of both kinds)",
    )
    bench.add_argument("--targets", help="target indices per environment, e.g. 0-9 or 0,3,5")
    bench.add_argument(
        "--quick", action="store_true", help="2 environments x 3 targets x 3 controllers"
    )
    bench.add_argument("--out", default="out/bench", help="output folder (default out/bench)")
    bench.add_argument("--workers", type=int, help="parallel trials (default: all local cores)")
    bench.add_argument(
        "--executor", choices=("process", "ray"), default="process", help="process pool or Ray"
    )
    bench.add_argument("--ray-address", help="Ray cluster address (default: a local Ray)")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.add_argument(
        "--force",
        action="store_true",
        help="run scenarios that fail the pre-run checks (each problem printed as a warning)",
    )
    _add_common_options(bench)
    bench.set_defaults(func=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rmp-drake``; returns the exit code (see :data:`EXIT_CODES`)."""
    args = build_parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        _say("interrupted (Ctrl-C); outputs already written are left as they are")
        return EXIT_INTERRUPTED
    except (CliError, ScenarioError) as e:
        if debug:
            traceback.print_exc()
        _say(str(e))
        return EXIT_BAD_INPUT
    except Exception as e:
        if debug:
            traceback.print_exc()
        hint = "" if debug else " (rerun with --debug for the traceback)"
        _say(f"internal error: {type(e).__name__}: {one_line(str(e), 160)}{hint}")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
