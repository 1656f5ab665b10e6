"""The Appendix E benchmark: controllers × trials, in parallel, resumable (``rmp-drake bench``).

:func:`plan_benchmark` turns the command's selections (controllers, environments,
targets) into trials; :func:`run_benchmark` runs the ones the results store does not
hold yet on a process pool (default: all local cores) or as Ray tasks, with a tqdm
bar over trials, appending each finished trial to the store; then it writes the
summary (Markdown, JSON) and the Fig. 4 PNG of the selected trials.

Environments are named as ``env_small_0`` (a file in ``sims/scenarios``), given as a
path to a scenario file, or ``generated:SEED[:TARGETS]`` for the two held-out environments of
``sims/make_scenarios.py --seed SEED`` (generated into ``<out>/scenarios`` on first
use, read back afterwards; 10 targets each by default).
"""

from __future__ import annotations

import importlib.util
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from pathlib import Path

from rmp_drake.benchmark.collision import ExactCollisionChecker
from rmp_drake.benchmark.executors import (
    check_ray_address,
    process_pool,
)
from rmp_drake.benchmark.store import (
    ResultsStore,
    StoreLock,
    summarize,
    write_summary,
)
from rmp_drake.benchmark.trial import (
    CONTROLLERS,
    CONVERGED_PROGRESS,
    CONVERGED_TCP_SPEED,
    CONVERGENCE_WINDOW,
    REACHED_DISTANCE,
    TrialResult,
    TrialSpec,
    run_trial,
    scenario_hash,
)
from rmp_drake.scenario.io import (
    load_scenario,
    save_scenario,
)
from rmp_drake.scenario.limits import MAX_SEED, MAX_TARGETS
from rmp_drake.scenario.model import (
    Scenario,
    targets_by_phase,
)

#: The repository's ``sims`` folder (scenarios and the generator script).
SIMS_DIR = Path(__file__).resolve().parents[2] / "sims"
#: The six benchmark environments of the protocol.
DEFAULT_ENVS: tuple[str, ...] = tuple(
    f"env_{kind}_{k}" for kind in ("small", "large") for k in range(3)
)
#: ``--quick``: two environments (one of each kind), three targets, three controllers.
QUICK = dict(
    envs=("env_small_0", "env_large_0"),
    targets="0-2",
    controllers=("rmpflow", "pf_basic", "pf_nonlinear"),
)
#: Targets per held-out environment (``generated:SEED``): 3 seeds × 2 kinds × 10 targets
#: make the 60 held-out trials of the protocol.
HELD_OUT_TARGETS = 10
#: The Fig. 4 PNG's file name.
FIGURE_PNG = "fig4.png"
#: The executors.
EXECUTORS = ("process", "ray")
#: Most environments of one run (each is loaded and checked before the run).
MAX_ENVS = 100


class BenchError(ValueError):
    """A bad benchmark selection (one line, naming the option and the valid values)."""


@dataclass
class Environment:
    """One environment of a run.

    Attributes:
        name: The scenario's name (unique in a run).
        path: Its scenario file.
        scenario: The loaded scenario.
        source: How the user named it (for messages).
    """

    name: str
    path: Path
    scenario: Scenario
    source: str


@dataclass
class BenchPlan:
    """What a run will do.

    Attributes:
        controllers: Controller names, in the paper's order.
        envs: The environments.
        trials: Every selected trial, grouped by environment, controller and arm.
        generated: Held-out scenarios still to be written (``(scenario, path)``).
    """

    controllers: list[str]
    envs: list[Environment]
    trials: list[TrialSpec] = field(default_factory=list)
    generated: list[tuple[Scenario, Path]] = field(default_factory=list)


def protocol() -> dict:
    """The measurement protocol a results store is tied to (``run.json``)."""
    return {
        "drive": "fixed-rate kinematic drive (scenario controller.control_period), lean loop",
        "convergence_window_s": CONVERGENCE_WINDOW,
        "converged_tcp_speed_m_per_s": CONVERGED_TCP_SPEED,
        "converged_progress_m": CONVERGED_PROGRESS,
        "reached_distance_m": REACHED_DISTANCE,
        "collision_checker": ExactCollisionChecker.__name__,
    }


def parse_controllers(values: Iterable[str] | None) -> list[str]:
    """Controller names (comma or space separated) in the paper's order; all by default.

    Raises:
        BenchError: naming an unknown controller and listing the valid ones, or
            ``--controllers`` given without a name.
    """
    names = [n for v in (values or []) for n in v.replace(",", " ").split()]
    if values is not None and not names:
        raise BenchError(
            f"--controllers {' '.join(values)!r}: no controller named (leave the option out"
            f" for all); valid: {', '.join(CONTROLLERS)}"
        )
    if not names:
        return list(CONTROLLERS)
    for n in names:
        if n not in CONTROLLERS:
            raise BenchError(
                f"--controllers: unknown controller {n!r}; valid: {', '.join(CONTROLLERS)}"
            )
    return [n for n in CONTROLLERS if n in names]


def parse_targets(text: str | None) -> list[int] | None:
    """``"0-9"``, ``"0,3,5"`` or ``"0-2,7"`` → sorted indices; None (all) for None.

    Every index is below :data:`~rmp_drake.scenario.limits.MAX_TARGETS` (no scenario has
    more targets), checked before a range is expanded.

    Raises:
        BenchError: naming ``--targets`` for a malformed, empty or too large value.
    """
    if text is None:
        return None
    form = f"--targets {text[:80]!r}: expected indices like 0-9 or 0,3,5 (from 0)"
    if not text.strip():
        raise BenchError(f"{form}; leave the option out for all")
    out: set[int] = set()
    for part in text.replace(" ", "").split(","):
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
            else:
                a = b = int(part)
        except ValueError:
            raise BenchError(form) from None
        if a < 0:
            raise BenchError(f"--targets {text[:80]!r}: indices start at 0")
        if b >= MAX_TARGETS:
            raise BenchError(
                f"--targets {text[:80]!r}: index {b} does not exist (a scenario has at most"
                f" {MAX_TARGETS} targets: 0-{MAX_TARGETS - 1})"
            )
        out.update(range(a, b + 1))
    return sorted(out)


def _generator():
    """The ``sims/make_scenarios.py`` module (the scene generator of the protocol)."""
    path = SIMS_DIR / "make_scenarios.py"
    spec = importlib.util.spec_from_file_location("rmp_drake_make_scenarios", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _parse_generated(name: str) -> tuple[int, int]:
    """``generated:SEED[:TARGETS]`` → ``(seed, targets)`` (default :data:`HELD_OUT_TARGETS`)."""
    parts = name.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        seed = int(parts[1])
        count = int(parts[2]) if len(parts) == 3 else HELD_OUT_TARGETS
        if not (0 <= seed <= MAX_SEED and 1 <= count <= MAX_TARGETS):
            raise ValueError
    except ValueError:
        raise BenchError(
            f"--envs {name[:80]!r}: expected generated:SEED or generated:SEED:TARGETS"
            f" (integers, SEED in [0, 2**63 - 1], TARGETS in [1, {MAX_TARGETS}])"
        ) from None
    return seed, count


def resolve_envs(
    values: Iterable[str] | None, out: Path
) -> tuple[list[Environment], list[tuple[Scenario, Path]]]:
    """The environments named by ``--envs`` (default :data:`DEFAULT_ENVS`).

    Args:
        values: Names (``env_small_0``), scenario file paths or
            ``generated:SEED[:TARGETS]`` (the two held-out environments of that seed,
            :data:`HELD_OUT_TARGETS` targets each unless given).
        out: The run's output folder (held-out scenes live in ``out/scenarios``).

    Returns:
        The environments, and the generated scenarios still to be saved (nothing is
        written here).

    Raises:
        BenchError: for an unknown name, a missing file, a duplicate environment or one
            with moving obstacles or perception.
    """
    names = [n for v in (values or []) for n in v.replace(",", " ").split()]
    if values is not None and not names:
        raise BenchError(
            f"--envs {' '.join(values)!r}: no environment named (leave the option out for"
            f" the six env_*)"
        )
    if len(names) > MAX_ENVS:
        raise BenchError(f"--envs: {len(names)} environments; at most {MAX_ENVS} in one run")
    names = names or list(DEFAULT_ENVS)
    envs: list[Environment] = []
    pending: list[tuple[Scenario, Path]] = []
    for name in names:
        if name.startswith("generated:"):
            seed, count = _parse_generated(name)
            gen = _generator()
            paths = [out / "scenarios" / f"{n}.yaml" for n in gen.held_out_names(seed)]
            if all(p.exists() for p in paths):
                for p in paths:
                    scenario = load_scenario(p)
                    if len(targets_by_phase(scenario)) != count:
                        raise BenchError(
                            f"--envs {name!r}: {p} has {len(scenario.targets)} targets, not"
                            f" {count}; use another --out"
                        )
                    envs.append(Environment(p.stem, p, scenario, name))
                continue
            for (scenario, _), p in zip(
                gen.make_held_out(seed, num_targets=count), paths, strict=True
            ):
                envs.append(Environment(scenario.name, p, scenario, name))
                pending.append((scenario, p))
            continue
        path = Path(name)
        if not (name.endswith((".yaml", ".yml")) or path.exists()):
            path = SIMS_DIR / "scenarios" / f"{name}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in (SIMS_DIR / "scenarios").glob("env_*.yaml"))
            raise BenchError(
                f"--envs {name!r}: no such environment or file; valid names: {', '.join(known)},"
                " a scenario file, or generated:SEED"
            )
        envs.append(Environment("", path, load_scenario(path), name))
        envs[-1].name = envs[-1].scenario.name
    seen: dict[str, str] = {}
    for env in envs:
        if env.name in seen:
            raise BenchError(
                f"--envs: {env.source!r} and {seen[env.name]!r} are both environment {env.name!r}"
            )
        seen[env.name] = env.source
        if env.scenario.moving_obstacles:
            # The trials' controllers get no obstacle poses: a moving sphere would be
            # neither avoided nor checked.
            raise BenchError(
                f"--envs {env.source!r}: environment {env.name!r} has moving_obstacles; the"
                " benchmark's scenes are static"
            )
        if env.scenario.perception is not None:
            # The trials' controllers are given the scene's geometry, not camera maps.
            raise BenchError(
                f"--envs {env.source!r}: environment {env.name!r} has perception; the"
                " benchmark's controllers are given the obstacles' geometry"
            )
    return envs, pending


def plan_benchmark(
    controllers: list[str], envs: list[Environment], targets: list[int] | None
) -> list[TrialSpec]:
    """Every selected trial, ordered by environment, controller, arm and trial (so a
    worker's cached controllers are reused by consecutive trials).

    Raises:
        BenchError: if a selected target index does not exist in an environment.
    """
    specs = []
    for env in envs:
        phases = list(targets_by_phase(env.scenario).values())
        chosen = range(len(phases)) if targets is None else targets
        missing = [k for k in chosen if k >= len(phases)]
        if missing:
            raise BenchError(
                f"--targets: {env.name} has {len(phases)} targets (0-{len(phases) - 1});"
                f" {missing[0]} does not exist"
            )
        digest = "" if not env.path.exists() else scenario_hash(env.path)
        for name in controllers:
            for k in sorted(chosen, key=lambda k: (phases[k][0].arm, k)):
                specs.append(TrialSpec(name, env.name, str(env.path), k, digest))
    return specs


def _fill_hashes(plan: BenchPlan) -> None:
    """Sets the scene hash of the trials of environments written just now."""
    hashes = {env.name: scenario_hash(env.path) for env in plan.envs}
    plan.trials = [
        TrialSpec(t.controller, t.env, t.path, t.trial, hashes[t.env]) for t in plan.trials
    ]


def save_generated(plan: BenchPlan) -> None:
    """Writes the held-out scenarios generated for this run and hashes their files."""
    for scenario, path in plan.generated:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_scenario(
            scenario,
            path,
            header=f"Held-out scenario {scenario.name}: GENERATED by sims/make_scenarios.py"
            f" (seed {scenario.seed}) for rmp-drake bench; do not edit by hand.",
        )
    plan.generated = []
    _fill_hashes(plan)


def _run_process_pool(
    specs: list[TrialSpec], workers: int, on_result: Callable[[TrialResult], None]
) -> None:
    """Runs trials on a pool of ``workers`` processes (spawned: no forked Drake state)."""
    if workers == 1:
        for spec in specs:
            on_result(run_trial(spec))
        return
    pool = process_pool(workers)
    try:
        pending = {pool.submit(run_trial, spec) for spec in specs}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                on_result(future.result())
    except BaseException:
        # Ctrl-C (also delivered to the workers) or a failed trial: drop the queue; what
        # finished is in the store already.
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _run_ray(
    specs: list[TrialSpec],
    workers: int,
    address: str | None,
    on_result: Callable[[TrialResult], None],
) -> None:
    """Runs trials as Ray tasks (``ray.init(address)``; a local Ray of ``workers`` CPUs
    when no address is given)."""
    try:
        import ray
    except ImportError:
        raise BenchError(
            "--executor ray: Ray is not installed (pip install 'rmp_drake[cluster]')"
        ) from None
    started = not ray.is_initialized()
    if started:
        if address:
            check_ray_address(address)
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(run_trial)
        pending = [task.remote(spec) for spec in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_result(ray.get(ref))
    finally:
        if started:
            ray.shutdown()


@dataclass
class BenchRun:
    """The outcome of :func:`run_benchmark`.

    Attributes:
        rows: The selected trials' results (finished earlier or now), in plan order.
        ran: Trials run by this call.
        skipped: Trials already in the store.
        wall_time: Seconds this call spent running trials.
        outputs: Files written (CSV, summary, figure).
        summary: The per-controller statistics.
    """

    rows: list[TrialResult]
    ran: int
    skipped: int
    wall_time: float
    outputs: list[Path]
    summary: dict


def run_benchmark(
    plan: BenchPlan,
    out: Path,
    *,
    workers: int | None = None,
    executor: str = "process",
    ray_address: str | None = None,
    quiet: bool = False,
    command: str = "",
) -> BenchRun:
    """Runs the plan's missing trials and writes the outputs into ``out`` (which exists).

    Args:
        plan: From :func:`plan_benchmark` (generated scenes saved, :func:`save_generated`).
        out: The output folder: ``trials.csv`` (the store), ``run.json``,
            ``summary.md``, ``summary.json``, ``fig4.png``.
        workers: Parallel trials (default: the machine's cores).
        executor: ``"process"`` or ``"ray"``.
        ray_address: Ray cluster address (``executor="ray"``; local Ray when None).
        quiet: No progress bar.
        command: The command line, recorded in the summary.

    The run holds the folder's :class:`~rmp_drake.benchmark.store.StoreLock` while it
    writes it.

    Raises:
        StoreError: if ``out`` holds results of another protocol or stale scenes, cannot
            be read, or another run holds its lock.
        BenchError: for an unknown executor or a missing Ray.
    """
    if executor not in EXECUTORS:
        raise BenchError(f"--executor {executor!r}: valid: {', '.join(EXECUTORS)}")
    with StoreLock(out):
        return _run_locked(plan, out, workers, executor, ray_address, quiet, command)


def _run_locked(
    plan: BenchPlan,
    out: Path,
    workers: int | None,
    executor: str,
    ray_address: str | None,
    quiet: bool,
    command: str,
) -> BenchRun:
    """:func:`run_benchmark` once the folder is locked."""
    workers = max(1, workers or os.cpu_count() or 1)
    store = ResultsStore(out, protocol())
    store.check_scenes({t.env: t.scene_hash for t in plan.trials})
    todo = [t for t in plan.trials if t.key not in store.rows]
    skipped = len(plan.trials) - len(todo)
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(plan.trials), initial=skipped, unit="trial", desc="bench")

    def on_result(result: TrialResult) -> None:
        store.append(result)
        if bar is not None:
            bar.update(1)

    load_start = os.getloadavg()
    start = time.perf_counter()
    try:
        if todo and executor == "ray":
            _run_ray(todo, workers, ray_address, on_result)
        elif todo:
            _run_process_pool(todo, workers, on_result)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    rows = [store.rows[t.key] for t in plan.trials]
    summary = summarize(rows, plan.controllers)
    info = {
        "command": command or "(python API)",
        "trials": len(rows),
        "environments": ", ".join(e.name for e in plan.envs),
        "run now": f"{len(todo)} trials in {wall:.1f} s wall ({workers} {executor} workers)",
        "CPU-seconds of all the trials (their cpu_time)": f"{sum(r.cpu_time for r in rows):.1f}",
        "already in the store": skipped,
        "load average at the start (1, 5, 15 min)": ", ".join(f"{x:.2f}" for x in load_start),
        "load average at the end (1, 5, 15 min)": ", ".join(f"{x:.2f}" for x in os.getloadavg()),
    }
    outputs = [store.csv_path, *write_summary(summary, out, info)]
    from rmp_drake.benchmark.plots import plot_fig4

    title = (
        f"{len(rows)} trials: {len(plan.envs)} environments × {len(plan.controllers)} controllers"
    )
    outputs.append(plot_fig4(summary, out / FIGURE_PNG, title))
    return BenchRun(rows, len(todo), skipped, wall, outputs, summary)
