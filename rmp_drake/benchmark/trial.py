"""One trial of the Appendix E benchmark: a controller driving the YuMi to one target.

A trial starts from ``q0`` at rest and runs the fixed-rate kinematic drive of the
controller (``controller.control_period`` of the scenario, 4 ms by default): ``q̈`` is
evaluated at each control step, held for the period, and integrated exactly,
``q⁺ = q + h v + ½h²q̈``, ``v⁺ = v + h q̈`` — the update of
:class:`~rmp_drake.systems.drive.KinematicIntegrator`, run as a lean loop (the controller
Diagram's ``desired_acceleration`` evaluated with its ``state`` input fixed). It gives
the states of a ``Simulator`` over ``add_kinematic_drive`` (``tests/test_bench.py``); it
is not faster per step (``sims/bench_drive.py``: the controller dominates), but it stops
exactly at convergence,
keeps every step's state for the batched collision check, and turns a controller's
non-finite output into a diverged trial. A velocity-commanded controller (``drake_diffik``,
whose Diagram outputs ``commanded_velocity``) has its command held for the period
instead: ``q⁺ = q + h v``, ``v⁺ = v``, the update its QP assumes.

It ends at convergence (:data:`CONVERGENCE_WINDOW`, :data:`CONVERGED_TCP_SPEED`,
:data:`CONVERGED_PROGRESS`), on divergence, or at the scenario's ``duration`` (5 s).
Measures (docs/benchmark.md): time to goal, C-space path length ``∫‖q̇‖dt``, the
smallest TCP–target distance, and, from the exact clearance checker run on the state of
every control step, the collision flag, the fraction of the trial's steps in collision
and the smallest robot–obstacle distance; beside them, the smallest robot–robot
(self-collision) distance.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from contextlib import nullcontext
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.benchmark.collision import (
    ExactCollisionChecker,
    make_collision_checker,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import (
    Scenario,
    Target,
    targets_by_phase,
)
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.diffik import build_yumi_diffik, solver_output_silenced
from rmp_drake.yumi.model import (
    add_yumi_with_scene,
    build_yumi_scene,
    tcp_frame_name,
)

#: The nine controllers in the order of the paper's Fig. 4: name → (kind, scaling).
CONTROLLERS: dict[str, tuple[str, str]] = {
    "rmpflow": ("rmpflow", "none"),
    "pf_basic": ("pf_basic", "none"),
    "pf_basic_low": ("pf_basic", "low"),
    "pf_basic_med": ("pf_basic", "med"),
    "pf_basic_high": ("pf_basic", "high"),
    "pf_nonlinear": ("pf_nonlinear", "none"),
    "pf_nonlinear_low": ("pf_nonlinear", "low"),
    "pf_nonlinear_med": ("pf_nonlinear", "med"),
    "pf_nonlinear_high": ("pf_nonlinear", "high"),
    "drake_diffik": ("drake_diffik", "none"),
}
#: Labels of the controllers in tables and figures.
LABELS: dict[str, str] = {
    "rmpflow": "RMPflow",
    **{
        name: ("PF-basic" if kind == "pf_basic" else "PF-nonlinear")
        + ("" if scaling == "none" else f" {scaling}")
        for name, (kind, scaling) in CONTROLLERS.items()
        if kind != "rmpflow"
    },
    "drake_diffik": "Drake DiffIK",
}

#: Convergence: over the last :data:`CONVERGENCE_WINDOW` seconds the TCP was slower than
#: :data:`CONVERGED_TCP_SPEED` at every step and came closer to the target by less than
#: :data:`CONVERGED_PROGRESS`. The convergence time is the start of that window.
CONVERGENCE_WINDOW = 0.3  # s
CONVERGED_TCP_SPEED = 0.01  # m/s
CONVERGED_PROGRESS = 0.001  # m
#: A target counts as reached when the final TCP distance is at most this (m).
REACHED_DISTANCE = 0.01
#: A joint speed above this (rad/s) is a divergence (the YuMi's limits are ≤ 7 rad/s).
DIVERGED_SPEED = 50.0


@dataclass
class TrialResult:
    """What one trial measured: one row of the results store.

    Attributes:
        controller: Controller name (:data:`CONTROLLERS`).
        env: Environment name.
        trial: Trial index in the environment (its phase order).
        target: Target name.
        arm: The target's arm.
        scene_hash: Hash of the scenario the trial ran on (a changed file is stale).
        converged: Whether the convergence test passed before the time-out.
        time_to_goal: Convergence time (s); the duration on time-out or divergence.
        path_length: ``∫‖q̇‖dt`` up to the convergence time (rad).
        goal_distance: Smallest TCP–target distance over the trial (m).
        final_distance: TCP–target distance at the end (m).
        reached: ``final_distance <= REACHED_DISTANCE``.
        collision: Any checked state with robot–obstacle signed distance < 0.
        collision_fraction: Fraction of the checked states in collision.
        min_distance: Smallest robot–obstacle signed distance over the states (m, exact).
        self_collision: Any checked state with robot–robot signed distance < 0.
        min_self_distance: Smallest robot–robot signed distance over the states (m,
            exact; arm against arm and arms against the torso).
        diverged: The controller raised (non-finite output) or a joint exceeded
            :data:`DIVERGED_SPEED`.
        error: The divergence message, and a note when some exact clearances could not
            be certified to the checker's tolerance or a QP controller's solves failed
            (empty otherwise).
        steps: Control steps run (the states checked are ``steps + 1``).
        control_period: The drive's period (s).
        max_tcp_step: Largest TCP displacement between two checked states (m): the
            spatial resolution of the collision check.
        max_limit_excess: Largest joint-limit excess (rad; ≤ 0: within limits).
        max_speed_ratio: Largest ``|q̇_i| / q̇_max,i``.
        cpu_time: Process CPU seconds of the trial (drive and check).
        q_final: Final positions, 14 values.
    """

    controller: str
    env: str
    trial: int
    target: str
    arm: str
    scene_hash: str
    converged: bool
    time_to_goal: float
    path_length: float
    goal_distance: float
    final_distance: float
    reached: bool
    collision: bool
    collision_fraction: float
    min_distance: float
    self_collision: bool
    min_self_distance: float
    diverged: bool
    error: str
    steps: int
    control_period: float
    max_tcp_step: float
    max_limit_excess: float
    max_speed_ratio: float
    cpu_time: float
    q_final: list[float]

    def as_row(self) -> dict:
        """The result as a dict of plain values (``q_final`` as a list)."""
        return asdict(self)


#: The columns of a result row, in order.
RESULT_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(TrialResult))


@dataclass(frozen=True)
class TrialSpec:
    """Which trial to run: a controller on one phase of a scenario file.

    Attributes:
        controller: Controller name (:data:`CONTROLLERS`).
        env: Environment name (the scenario's ``name``).
        path: The scenario file.
        trial: Index of the phase in the scenario's phase order.
        scene_hash: Hash of the file's contents.
    """

    controller: str
    env: str
    path: str
    trial: int
    scene_hash: str

    @property
    def key(self) -> tuple[str, str, int]:
        """``(controller, env, trial)``: a trial's identity in the results store."""
        return (self.controller, self.env, self.trial)


def build_controller(name: str, scenario: Scenario, targets: list[Target], params=None):
    """Builds controller ``name`` for a scene; returns ``(plant, controller Diagram)``.

    Raises:
        ValueError: for an unknown name (listing the valid ones).
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; valid: {list(CONTROLLERS)}")
    kind, scaling = CONTROLLERS[name]
    if kind == "drake_diffik":  # its own plant (a collision checker's); params: DiffIkParams
        return build_yumi_diffik(scenario, targets, params)
    plant, scene_graph = add_yumi_with_scene(DiagramBuilder(), scenario, plant_in_diagram=False)
    q0 = np.asarray(scenario.q0, dtype=float)
    if kind == "rmpflow":
        _, diagram = build_yumi_rmpflow(plant, scene_graph, targets, q0, params)
    else:
        from rmp_drake.yumi.baselines import build_baseline

        _, diagram = build_baseline(kind, scaling, plant, scene_graph, targets, q0, params)
    return plant, diagram


class _Scene:
    """What a worker keeps per scenario file: the scenario, its plant, the checker."""

    def __init__(self, path: str) -> None:
        self.scenario = load_scenario(path)
        self.phases = list(targets_by_phase(self.scenario).values())
        self.scene = build_yumi_scene(self.scenario)
        self.checker: ExactCollisionChecker = make_collision_checker(self.scenario, self.scene)
        plant = self.scene.plant
        self.plant_context = plant.CreateDefaultContext()
        self.lower = plant.GetPositionLowerLimits()
        self.upper = plant.GetPositionUpperLimits()
        self.speed_limit = plant.GetVelocityUpperLimits()


class _Controller:
    """A built controller with its context and ports (reused across an arm's targets)."""

    def __init__(self, name: str, scenario: Scenario, targets: list[Target], params) -> None:
        _, self.diagram = build_controller(name, scenario, targets, params)
        self.context = self.diagram.CreateDefaultContext()
        n = self.diagram.GetInputPort("state").size()
        self.state = self.diagram.GetInputPort("state").FixValue(self.context, np.zeros(n))
        # A velocity-commanded controller (drake_diffik) has commanded_velocity instead.
        self.velocity = _output_or_none(self.diagram, "commanded_velocity")
        self.acceleration = _output_or_none(self.diagram, "desired_acceleration")


def _output_or_none(diagram, name: str):
    return diagram.GetOutputPort(name) if diagram.HasOutputPort(name) else None


_SCENES: OrderedDict[str, _Scene] = OrderedDict()
_CONTROLLERS: OrderedDict[tuple, _Controller] = OrderedDict()
#: Built scenes and controllers a worker keeps (least recently used dropped first); the
#: benchmark submits trials grouped by scene and controller, so a few suffice.
_CACHE_SIZE = 6


def _cached(cache: OrderedDict, key, make):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = cache[key] = make()
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


@dataclass
class _Drive:
    """What the drive loop of one trial recorded (:func:`_drive`).

    Attributes:
        states: Positions of every step, ``(steps + 1, n)``.
        distance: TCP–target distance per step (m).
        path: ``∫‖q̇‖dt`` up to each step (rad).
        steps: Control steps run.
        converged_at: The step the convergence window started at (``None``: none).
        diverged: The controller raised, the state became non-finite or a joint was too
            fast.
        error: The divergence message (empty otherwise).
        max_tcp_step: Largest TCP displacement between two steps (m).
        max_speed_ratio: Largest ``|q̇_i| / q̇_max,i``.
        limit_excess: Largest joint-limit excess (rad; ``-inf`` before the first step).
    """

    states: np.ndarray
    distance: np.ndarray
    path: np.ndarray
    steps: int
    converged_at: int | None
    diverged: bool
    error: str
    max_tcp_step: float
    max_speed_ratio: float
    limit_excess: float


def _drive(scene: _Scene, ctrl: _Controller, target: Target, h: float, steps_max: int) -> _Drive:
    """Runs the fixed-rate drive from ``q0`` at rest until convergence, divergence or
    ``steps_max`` steps (module docstring)."""
    scenario, context = scene.scenario, ctrl.context
    p_WT = np.asarray(target.p_WT, dtype=float)
    ctrl.diagram.GetInputPort(f"p_WT_{target.arm}").FixValue(context, p_WT)
    plant, pctx = scene.scene.plant, scene.plant_context
    tcp = plant.GetFrameByName(tcp_frame_name(target.arm))
    n = plant.num_positions()
    window = int(round(CONVERGENCE_WINDOW / h))
    qs = np.empty((steps_max + 1, n))
    dist = np.empty(steps_max + 1)
    speed = np.zeros(steps_max + 1)
    path = np.zeros(steps_max + 1)  # ∫‖q̇‖dt up to each step
    q = np.asarray(scenario.q0, dtype=float).copy()
    v = np.zeros(n)
    qs[0] = q
    plant.SetPositions(pctx, q)
    p_tcp = tcp.CalcPoseInWorld(pctx).translation()
    dist[0] = np.linalg.norm(p_tcp - p_WT)
    max_tcp_step, max_speed_ratio, limit_excess = 0.0, 0.0, -math.inf
    converged_at, diverged, error = None, False, ""
    k = 0
    while k < steps_max:
        # GetMutableData() marks the fixed input as changed (invalidating the caches).
        ctrl.state.GetMutableData().get_mutable_value().SetFromVector(np.concatenate([q, v]))
        try:
            if ctrl.velocity is None:
                a = ctrl.acceleration.Eval(context)
            else:  # the commanded velocity, held for the period: q⁺ = q + h v, v⁺ = v
                v, a = np.array(ctrl.velocity.Eval(context)), np.zeros(n)
        except RuntimeError as e:
            diverged, error = True, " ".join(str(e).split())[:200]
            break
        path[k + 1] = path[k] + h * np.linalg.norm(v + 0.5 * h * a)  # midpoint rule
        q = q + h * v + 0.5 * h * h * a
        v = v + h * a
        k += 1
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            diverged, error = True, "non-finite state"
            k -= 1
            break
        qs[k] = q
        plant.SetPositions(pctx, q)
        p_next = tcp.CalcPoseInWorld(pctx).translation()
        step = float(np.linalg.norm(p_next - p_tcp))
        p_tcp = p_next
        max_tcp_step = max(max_tcp_step, step)
        speed[k] = step / h
        dist[k] = np.linalg.norm(p_tcp - p_WT)
        max_speed_ratio = max(max_speed_ratio, float(np.max(np.abs(v) / scene.speed_limit)))
        limit_excess = max(
            limit_excess, float(np.max(np.maximum(scene.lower - q, q - scene.upper)))
        )
        if np.max(np.abs(v)) > DIVERGED_SPEED:
            diverged, error = True, f"joint speed above {DIVERGED_SPEED:g} rad/s"
            break
        if k >= window:
            start = k - window
            slow = speed[start + 1 : k + 1].max() < CONVERGED_TCP_SPEED
            if slow and dist[start] - dist[k] < CONVERGED_PROGRESS:
                converged_at = start
                break
    return _Drive(
        qs[: k + 1],
        dist,
        path,
        k,
        converged_at,
        diverged,
        error,
        max_tcp_step,
        max_speed_ratio,
        limit_excess,
    )


def _measure(
    spec: TrialSpec, scene: _Scene, target: Target, h: float, drive: _Drive, cpu0: float
) -> TrialResult:
    """The trial's measures from its drive and the exact clearance of every state."""
    scenario, k, dist, error = scene.scenario, drive.steps, drive.distance, drive.error
    clearance = scene.checker.clearances(drive.states)
    if clearance.uncertified:
        note = f"{clearance.uncertified} exact clearances uncertified (lower bounds)"
        error = f"{error}; {note}" if error else note
    d = clearance.obstacle
    in_collision = d < 0.0
    converged_at = drive.converged_at
    t_goal = converged_at * h if converged_at is not None else scenario.duration
    length = drive.path[converged_at] if converged_at is not None else drive.path[k]
    return TrialResult(
        controller=spec.controller,
        env=spec.env,
        trial=spec.trial,
        target=target.name,
        arm=target.arm,
        scene_hash=spec.scene_hash,
        converged=converged_at is not None,
        time_to_goal=float(t_goal),
        path_length=float(length),
        goal_distance=float(dist[: k + 1].min()),
        final_distance=float(dist[k]),
        reached=bool(dist[k] <= REACHED_DISTANCE),
        collision=bool(in_collision.any()),
        collision_fraction=float(in_collision.mean()),
        min_distance=float(d.min()),
        self_collision=bool((clearance.robot < 0.0).any()),
        min_self_distance=float(clearance.robot.min()),
        diverged=drive.diverged,
        error=error,
        steps=k,
        control_period=h,
        max_tcp_step=drive.max_tcp_step,
        max_limit_excess=drive.limit_excess if k else 0.0,
        max_speed_ratio=drive.max_speed_ratio,
        cpu_time=time.process_time() - cpu0,
        q_final=[float(x) for x in drive.states[-1]],
    )


def run_trial(
    spec: TrialSpec, max_steps: int | None = None, params: YumiRmpParams | None = None
) -> TrialResult:
    """Runs one trial (see the module docstring) and measures it.

    Args:
        spec: The trial.
        max_steps: Stop after this many control steps (default: the time-out).
        params: Leaf parameters (default :class:`YumiRmpParams`, the frozen tuning; other
            values only for diagnostics, e.g. ``sims/bench_failures.py``), or for
            ``drake_diffik`` its ``DiffIkParams`` (``sims/tune_diffik.py``).

    Returns:
        Its measures.

    Raises:
        ValueError: if the phase has more than one target or the scenario's drive is
            not fixed-rate.
    """
    cpu0 = time.process_time()
    scene = _cached(_SCENES, (spec.path, spec.scene_hash), lambda: _Scene(spec.path))
    scenario = scene.scenario
    targets = scene.phases[spec.trial]
    if len(targets) != 1:
        raise ValueError(f"{spec.env}: trial {spec.trial} has {len(targets)} targets, expected 1")
    target = targets[0]
    h = float(scenario.controller.control_period)
    if not h > 0:
        raise ValueError(
            f"{spec.env}: controller.control_period = {h}: the benchmark needs the fixed-rate"
            " drive (a period > 0)"
        )
    ctrl = _cached(
        _CONTROLLERS,
        (spec.path, spec.scene_hash, spec.controller, target.arm, params),
        lambda: _Controller(spec.controller, scenario, targets, params),
    )
    steps_max = int(round(scenario.duration / h))
    if max_steps is not None:
        steps_max = min(steps_max, max_steps)
    with solver_output_silenced() if ctrl.velocity is not None else nullcontext() as solver:
        drive = _drive(scene, ctrl, target, h, steps_max)
    result = _measure(spec, scene, target, h, drive, cpu0)
    if solver is not None and solver.failures:
        result.error = "; ".join(x for x in (result.error, solver.note()) if x)
    return result


def scenario_hash(path: str | Path) -> str:
    """A short hash of a scenario file's bytes (identifies the scene a trial ran on)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
