"""Generate the reaching-through-clutter scenario files in ``sims/scenarios/``.

Six benchmark environments (``env_small_{0,1,2}``: four smaller cylinders;
``env_large_{0,1,2}``: two large ones), each with 20 targets on the far side of
the obstacle field (the same targets for every method), and the demo scenario
``demo.yaml``. Everything is drawn from ``numpy.random.default_rng(seed)`` in a
fixed order; a candidate obstacle set or target that fails its validity check
(:mod:`rmp_drake.benchmark.protocol`) is dropped and the next draw from the same
stream is used, so the files are reproducible from their seeds.

Usage (from the repository root)::

    .venv/bin/python sims/make_scenarios.py [--out sims/scenarios] [--only env_small_0]
    .venv/bin/python sims/make_scenarios.py --seed 7 --out held_out   # gen7_small, gen7_large

``--seed S`` generates held-out environments of both kinds by the same protocol from
their own random streams (:func:`make_held_out`); ``rmp-drake bench --envs generated:S``
generates and runs them.

or, from Python, :func:`make_env`, :func:`make_held_out`, :func:`make_demo`, :func:`make_all`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from rmp_drake.benchmark.protocol import check_q0, check_scenario, check_target_placement
from rmp_drake.scenario.io import save_scenario
from rmp_drake.scenario.model import (
    Box,
    Cylinder,
    Scenario,
    Target,
    targets_by_phase,
)
from rmp_drake.simulation.reachability import solve_targets_ik
from rmp_drake.yumi.model import (
    YUMI_Q0,
    YumiScene,
    arm_position_indices,
    build_yumi_scene,
)

#: Default output directory.
SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
#: The table: top face at z = 0, from behind the robot to well past the targets.
TABLE = Box(name="table", p_WB=[0.25, 0.0, -0.025], size=[1.4, 1.4, 0.05])
#: Seeds of the environments.
SEEDS = {
    "env_small_0": 101,
    "env_small_1": 102,
    "env_small_2": 103,
    "env_large_0": 201,
    "env_large_1": 202,
    "env_large_2": 203,
    "demo": 301,
}
#: Targets per environment.
NUM_TARGETS = 20
#: Target sampling box: x range, |y| range (sign from the arm), z range (m).
TARGET_X = (0.62, 0.74)
TARGET_ABS_Y = (0.02, 0.38)
TARGET_Z = (0.08, 0.40)
#: Obstacle sampling: (count, nominal y centres, y jitter, x range, radius range, height range).
OBSTACLES = {
    "small": (4, (-0.27, -0.09, 0.09, 0.27), 0.04, (0.50, 0.57), (0.030, 0.045), (0.30, 0.50)),
    "large": (2, (-0.16, 0.16), 0.05, (0.54, 0.60), (0.070, 0.090), (0.30, 0.45)),
}
#: IK restarts while generating: the guesses are a prefix of the checker's
#: (rmp_drake.benchmark.protocol.IK_RESTARTS), so whatever the generator finds, a
#: search with the checker's defaults finds too; fewer restarts make rejections cheap.
GENERATION_IK_RESTARTS = 3
_R = 5  # decimals kept in the files (0.01 mm, 0.01 mrad)


def _round(values) -> list[float]:
    return [round(float(v), _R) for v in values]


def _sample_obstacles(rng: np.random.Generator, kind: str) -> list[Cylinder]:
    n, ys, jitter, xr, rr, hr = OBSTACLES[kind]
    out = []
    for k in range(n):
        x = rng.uniform(*xr)
        y = ys[k] + rng.uniform(-jitter, jitter)
        r = rng.uniform(*rr)
        h = rng.uniform(*hr)
        out.append(
            Cylinder(
                name=f"cylinder_{k}",
                p_WC=_round([x, y, h / 2]),
                radius=round(r, _R),
                length=round(2 * round(h / 2, _R), _R),
            )
        )
    return out


def _sample_target(rng: np.random.Generator, k: int) -> Target:
    arm = "right" if k % 2 == 0 else "left"
    sign = -1.0 if arm == "right" else 1.0
    x = rng.uniform(*TARGET_X)
    y = sign * rng.uniform(*TARGET_ABS_Y)
    z = rng.uniform(*TARGET_Z)
    return Target(name=f"target_{k:02d}", arm=arm, p_WT=_round([x, y, z]), phase=k)


def certify_phase(scenario: Scenario, scene: YumiScene, phase: int) -> bool:
    """Search an IK posture for a phase and store it in its targets' ``q_ik``.

    Args:
        scenario: the scenario (its targets of ``phase`` are modified).
        scene: the scenario's built scene.
        phase: the phase.

    Returns:
        True if a posture was found (and stored).
    """
    targets = targets_by_phase(scenario)[phase]
    for tg in targets:
        tg.q_ik = []
    q = solve_targets_ik(
        scene, targets, np.asarray(scenario.q0, float), restarts=GENERATION_IK_RESTARTS
    )
    if q is None:
        return False
    lo = scene.plant.GetPositionLowerLimits()
    hi = scene.plant.GetPositionUpperLimits()
    for tg in targets:
        idx = arm_position_indices(scene.plant, tg.arm)
        # Rounding must not step over a joint limit (limits have 5 decimals).
        tg.q_ik = _round(np.clip(np.round(q[idx], _R), lo[idx], hi[idx]))
    return True


def make_env(
    name: str, *, num_targets: int = NUM_TARGETS, verbose: bool = False
) -> tuple[Scenario, dict[str, int]]:
    """Generate one benchmark environment.

    Args:
        name: ``env_small_{0,1,2}`` or ``env_large_{0,1,2}`` (see :data:`SEEDS`).
        num_targets: how many targets (the first ``n`` targets do not depend on
            ``num_targets``: the draws are sequential).
        verbose: print progress.

    Returns:
        The scenario and counts of rejected draws (``obstacles``, ``placement``, ``ik``).

    Raises:
        ValueError: for an unknown name.
    """
    if name not in SEEDS or not name.startswith("env_"):
        raise ValueError(
            f"unknown environment {name!r}; valid: {[s for s in SEEDS if s != 'demo']}"
        )
    kind = name.split("_")[1]
    seed = SEEDS[name]
    return _draw_env(name, kind, seed, np.random.default_rng(seed), num_targets, verbose)


#: Environment kinds, in the order of their index in a held-out stream (see
#: :func:`make_held_out`).
KINDS = ("small", "large")


def held_out_names(seed: int) -> list[str]:
    """The names of the held-out environments of ``seed``: ``gen<seed>_small``, ``..._large``."""
    return [f"gen{seed}_{kind}" for kind in KINDS]


def make_held_out(
    seed: int, *, num_targets: int = NUM_TARGETS, verbose: bool = False
) -> list[tuple[Scenario, dict[str, int]]]:
    """Generate held-out environments of both kinds (scenes nobody tuned on).

    The same protocol as :func:`make_env` (obstacle and target sampling, validity
    checks, IK certificates), drawn from ``numpy.random.default_rng([seed, k])`` with
    ``k`` the kind's index in :data:`KINDS` (streams disjoint from the six benchmark
    scenes' ``default_rng(101..203)``).

    Args:
        seed: A non-negative integer.
        num_targets: Targets per environment.
        verbose: print progress.

    Returns:
        ``[(gen<seed>_small, rejected draws), (gen<seed>_large, rejected draws)]``.

    Raises:
        ValueError: for a negative seed or fewer than one target.
    """
    if seed < 0 or num_targets < 1:
        raise ValueError(f"seed must be >= 0 and num_targets >= 1; got {seed}, {num_targets}")
    return [
        _draw_env(name, kind, seed, np.random.default_rng([seed, k]), num_targets, verbose)
        for k, (kind, name) in enumerate(zip(KINDS, held_out_names(seed), strict=True))
    ]


def _draw_env(
    name: str,
    kind: str,
    seed: int,
    rng: np.random.Generator,
    num_targets: int,
    verbose: bool,
) -> tuple[Scenario, dict[str, int]]:
    """Draws an environment of ``kind`` from ``rng`` (see :func:`make_env`)."""
    rejected = {"obstacles": 0, "placement": 0, "ik": 0}
    scenario = Scenario(
        name=name,
        seed=seed,
        table=TABLE,
        obstacles=[],
        targets=[Target(name="placeholder", arm="right", p_WT=[0.6, -0.2, 0.3])],
        q0=_round(YUMI_Q0),
        mode="trials",
        duration=5.0,
        description=(
            f"Reaching through clutter: {OBSTACLES[kind][0]} {kind} cylinders between the"
            " robot and the targets; one trial per target (phase), each from q0."
            " Generated by sims/make_scenarios.py."
        ),
    )
    while True:
        scenario.obstacles = _sample_obstacles(rng, kind)
        scene = build_yumi_scene(scenario)
        if not check_q0(scenario, scene):
            break
        rejected["obstacles"] += 1
    targets: list[Target] = []
    while len(targets) < num_targets:
        k = len(targets)
        candidate = _sample_target(rng, k)
        scenario.targets = targets + [candidate]
        if check_target_placement(scenario, k):
            rejected["placement"] += 1
            continue
        if not certify_phase(scenario, scene, k):
            rejected["ik"] += 1
            continue
        targets.append(candidate)
        if verbose:
            print(f"  {name}: {candidate.name} {candidate.arm} {candidate.p_WT}")
    scenario.targets = targets
    return scenario, rejected


def make_demo() -> Scenario:
    """The demo scenario for the main job (two phases, both arms at once).

    Phase 0: the right arm reaches a full pose (position + orientation) behind
    the clutter while the left arm reaches a position target; phase 1: other
    targets (the left one a full pose). Fixed numbers (no sampling); ``seed`` is
    recorded for the record only.
    """
    # Placed so that RMPflow, a reactive (local) method, reaches every target from q0:
    # the right hand passes the 15 cm gap between cylinder_0 and cylinder_1.
    h = (0.30, 0.30, 0.24)
    return Scenario(
        name="demo",
        seed=SEEDS["demo"],
        table=TABLE,
        obstacles=[
            Cylinder("cylinder_0", [0.45, -0.27, h[0] / 2], 0.04, h[0]),
            Cylinder("cylinder_1", [0.48, -0.02, h[1] / 2], 0.04, h[1]),
            Cylinder("cylinder_2", [0.46, 0.24, h[2] / 2], 0.05, h[2]),
        ],
        targets=[
            # Phase 0: right hand behind the gap between cylinder_0 and cylinder_1,
            # a top grasp: approach axis (TCP z) pointing down (rpy (pi, 0, 0)).
            Target("right_grasp", "right", [0.58, -0.15, 0.17], [math.pi, 0.0, 0.0], phase=0),
            Target("left_reach", "left", [0.40, 0.40, 0.28], phase=0),
            # Phase 1: other targets; the left one a full pose between cylinder_1 and
            # cylinder_2, pointing down, yawed.
            Target("right_reach", "right", [0.40, -0.42, 0.25], phase=1),
            Target("left_grasp", "left", [0.58, 0.10, 0.20], [math.pi, 0.0, math.pi / 2], phase=1),
        ],
        q0=_round(YUMI_Q0),
        mode="sequence",
        duration=6.0,
        description=(
            "Demo: phase 0, the right arm reaches a full pose through the clutter while"
            " the left arm reaches its own target; phase 1, other targets."
        ),
    )


def make_all(
    out_dir: Path | str = SCENARIO_DIR, only: list[str] | None = None, verbose: bool = True
) -> dict[str, Scenario]:
    """Generate, check and write every scenario file.

    Args:
        out_dir: output directory.
        only: names to generate (default: all of :data:`SEEDS`).
        verbose: print progress and rejection counts.

    Returns:
        The scenarios by name.

    Raises:
        RuntimeError: if a generated scenario fails :func:`check_scenario`.
    """
    out_dir = Path(out_dir)
    out: dict[str, Scenario] = {}
    for name in only or list(SEEDS):
        t0 = time.time()
        if name == "demo":
            scenario, rejected = make_demo(), {}
            scene = build_yumi_scene(scenario)
            for phase in targets_by_phase(scenario):
                if not certify_phase(scenario, scene, phase):
                    raise RuntimeError(f"demo: phase {phase} not reachable")
        else:
            scenario, rejected = make_env(name)
        problems = check_scenario(scenario)
        if problems:
            raise RuntimeError(f"{name} failed its checks:\n  " + "\n  ".join(problems))
        save_scenario(
            scenario,
            out_dir / f"{name}.yaml",
            header=(
                f"Scenario {name}: GENERATED by sims/make_scenarios.py (seed {scenario.seed});"
                " do not edit by hand.\nSchema: rmp_drake/scenario/io.py; see docs/yumi.md."
            ),
        )
        out[name] = scenario
        if verbose:
            print(f"{name}: ok in {time.time() - t0:.1f} s, rejected draws {rejected}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SCENARIO_DIR, help="output directory")
    parser.add_argument("--only", nargs="*", help="scenario names (default: all)")
    parser.add_argument(
        "--seed",
        type=int,
        help="write the held-out environments gen<SEED>_small and gen<SEED>_large instead",
    )
    parser.add_argument(
        "--targets", type=int, default=NUM_TARGETS, help="targets per held-out environment"
    )
    args = parser.parse_args(argv)
    if args.seed is None:
        make_all(args.out, args.only)
        return 0
    if args.only:
        parser.error("--only and --seed are exclusive")
    for scenario, rejected in make_held_out(args.seed, num_targets=args.targets):
        path = write_scenario(scenario, args.out)
        print(f"{path}: ok, rejected draws {rejected}")
    return 0


def write_scenario(scenario: Scenario, out_dir: Path | str) -> Path:
    """Checks a generated scenario and writes it as ``<out_dir>/<name>.yaml``.

    Raises:
        RuntimeError: if it fails :func:`rmp_drake.benchmark.protocol.check_scenario`.
    """
    problems = check_scenario(scenario)
    if problems:
        raise RuntimeError(f"{scenario.name} failed its checks:\n  " + "\n  ".join(problems))
    path = Path(out_dir) / f"{scenario.name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_scenario(
        scenario,
        path,
        header=(
            f"Scenario {scenario.name}: GENERATED by sims/make_scenarios.py (seed"
            f" {scenario.seed}); do not edit by hand.\nSchema: rmp_drake/scenario/io.py;"
            " see docs/yumi.md."
        ),
    )
    return path


if __name__ == "__main__":
    sys.exit(main())
