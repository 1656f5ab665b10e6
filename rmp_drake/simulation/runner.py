"""The main job: the dual-arm YuMi reaching through clutter with RMPflow, with Meshcat playback.

:func:`run_scenario` simulates a scenario phase by phase (targets of one phase are
pursued at the same time, one per arm), with the kinematic drive of the paper's
experiments (``q̈`` integrated exactly). Afterwards it checks every logged state with
the exact clearance checker (link collision geometry vs obstacles and vs itself),
prints a report, writes plots, and replays the motion into Meshcat to save one
self-contained HTML file.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, Rgba, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput
from pydrake.visualization import AddFrameTriadIllustration

from rmp_drake.builder.rmpflow_builder import RmpFlowBuilder
from rmp_drake.evaluation.clearance import CLEARANCE_MARGIN
from rmp_drake.kinematics.pose_batch import BodyPoseBatch
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.limits import MIN_TIME_STEP
from rmp_drake.scenario.model import (
    Scenario,
    Target,
    targets_by_phase,
)
from rmp_drake.simulation.clearance_report import (
    ClearanceSummary,
    clearance_lines,
    summarize_clearance,
    yumi_clearance_checker,
)
from rmp_drake.simulation.moving_spheres import (
    add_moving_spheres,
    moving_sphere_clearance,
    moving_sphere_obstacles,
)
from rmp_drake.simulation.perception import (
    PerceptionLog,
    add_yumi_perception,
    camera_specs,
    known_obstacle_prefix,
    perception_lines,
    show_voxel_history,
)
from rmp_drake.systems.drive import add_kinematic_drive
from rmp_drake.visualization.browser import frame_camera
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    arm_obstructions,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    add_yumi_with_scene,
    load_control_points,
    tcp_frame_name,
)

#: Reach tolerances of the report (and the acceptance of the demo).
POSITION_TOLERANCE = 0.01  # m
ANGLE_TOLERANCE = math.radians(5.0)
#: Accuracy tolerances an unobstructed target converges to (printed by the report).
ACCURACY_POSITION = 1e-3  # m
ACCURACY_ANGLE = math.radians(0.5)
#: Target accuracy of the simulator's error-controlled integrator (RK3), used when the
#: scenario's ``controller.control_period`` is 0 (the continuous drive).
INTEGRATION_ACCURACY = 1e-3
#: A phase ends early once every target is within tolerance and its TCP is still (the
#: null space, e.g. a wrist roll returning to the posture, may still move slowly).
SETTLED_TCP_SPEED = 5e-5  # m/s
SETTLED_TCP_ANGULAR_SPEED = 5e-4  # rad/s

#: Control-point colours by distance to the nearest obstacle (upper bound of each bin, m):
#: magenta < 2 cm, orange < 5 cm, yellow < 12 cm, green beyond; translucent so the
#: links stay visible.
_CP_BINS = (
    (0.02, Rgba(0.9, 0.1, 0.9, 0.6)),
    (0.05, Rgba(1.0, 0.55, 0.0, 0.45)),
    (0.12, Rgba(0.95, 0.9, 0.1, 0.35)),
    (math.inf, Rgba(0.2, 0.75, 0.3, 0.3)),
)
#: Axis length and radius of the target and camera triads in the playback (m).
TRIAD_LENGTH, TRIAD_RADIUS = 0.06, 0.004


def default_scenario_path() -> Path:
    """The demo scenario shipped with the package: ``sims/scenarios/demo.yaml``."""
    return Path(__file__).resolve().parents[2] / "sims" / "scenarios" / "demo.yaml"


def perception_scenario_path() -> Path:
    """The demo scene seen only through cameras: ``sims/scenarios/perception.yaml``."""
    return default_scenario_path().with_name("perception.yaml")


@dataclass
class TargetReport:
    """How one target was reached.

    Attributes:
        name: Target name.
        arm: ``"right"`` or ``"left"``.
        phase: Its phase.
        reached: Within :data:`POSITION_TOLERANCE` (and :data:`ANGLE_TOLERANCE` for pose
            targets) at the end of its phase.
        time_to_reach: Time from the phase start until it stayed within tolerance (s),
            ``nan`` when never reached.
        position_error: Final TCP position error (m).
        angle_error: Final orientation error (rad), ``nan`` for a position target.
        obstructions: What holds the arm away from an exact convergence at the end of
            the phase (:func:`~rmp_drake.yumi.controller.arm_obstructions`); empty
            when unobstructed (then the target converges to :data:`ACCURACY_POSITION`
            and :data:`ACCURACY_ANGLE`).
    """

    name: str
    arm: str
    phase: int
    reached: bool
    time_to_reach: float
    position_error: float
    angle_error: float
    obstructions: list[str] = field(default_factory=list)

    @property
    def accurate(self) -> bool:
        """Within the accuracy tolerances (1 mm, 0.5°) at the end of its phase."""
        angle_ok = math.isnan(self.angle_error) or self.angle_error <= ACCURACY_ANGLE
        return self.position_error <= ACCURACY_POSITION and angle_ok


@dataclass
class DemoResult:
    """Everything a run measured.

    Attributes:
        times: Logged times (s), ``(N,)``.
        q: Logged positions, ``(N, 14)``.
        v: Logged velocities, ``(N, 14)``.
        min_distance: Smallest signed distance between any robot collision geometry and
            any obstacle per logged step (exact, see :attr:`clearance`), ``(N,)``.
        targets: One report per target.
        tcp: TCP positions per arm, ``{arm: (N, 3)}``.
        errors: Per logged step, each phase's target errors ``{target: (position, angle)}``.
        wall_time: Wall-clock seconds of the simulation.
        cpu_time: CPU seconds of the simulation (this process, all threads): what it
            costs, the wall time less the time the machine's other work took the
            processors.
        html: Path of the saved Meshcat recording (or ``None``).
        plots: Paths of the PNG plots.
        clearance: The exact clearance of every logged step: robot–obstacle and
            robot–robot minima, the approaches below the margin, the SceneGraph
            cross-check (see :class:`~rmp_drake.simulation.clearance_report.ClearanceSummary`).
        perception: With ``scenario.perception``: the maps the cameras built and the
            timing of their updates (:class:`~rmp_drake.simulation.perception.PerceptionLog`).
        moving_clearance: With moving spheres: the smallest signed distance from the
            robot to any of them per logged step (m), ``(N,)`` (part of
            :attr:`min_distance`); ``None`` without.
    """

    times: np.ndarray
    q: np.ndarray
    v: np.ndarray
    min_distance: np.ndarray
    targets: list[TargetReport]
    tcp: dict[str, np.ndarray]
    errors: dict[str, np.ndarray] = field(default_factory=dict)
    wall_time: float = 0.0
    html: Path | None = None
    plots: list[Path] = field(default_factory=list)
    clearance: ClearanceSummary | None = None
    perception: PerceptionLog | None = None
    cpu_time: float = 0.0
    moving_clearance: np.ndarray | None = None

    @property
    def collision_free(self) -> bool:
        """Whether every exact signed distance (robot–obstacle and robot–robot) and every
        distance to a moving sphere stayed > 0 at every logged step."""
        free = bool(np.all(self.min_distance > 0.0))
        if self.clearance is not None:
            free &= self.clearance.collision_free
        return free


def target_pose(target: Target) -> RigidTransform:
    """The target's pose ``X_WT`` (identity rotation for a position-only target)."""
    R = RotationMatrix(RollPitchYaw(target.rpy_WT)) if target.rpy_WT else RotationMatrix()
    return RigidTransform(R, np.asarray(target.p_WT, dtype=float))


def _add_phase_controller(builder, plant, scene_graph, scenario, targets, params, perception):
    """Adds the scenario's controller for ``targets`` (and, for rmpflow, the moving spheres
    and the cameras); returns ``(controller, mapper)``, the mapper ``None`` without
    perception."""
    q0 = np.asarray(scenario.q0, dtype=float)
    kind = scenario.controller.kind
    if kind == "rmpflow" and scenario.perception is not None:
        # Seen, not given: the controller knows at most the table; the moving spheres'
        # geometry is posed (rendered) but not fed to the controller.
        _, controller = build_yumi_rmpflow(
            plant,
            scene_graph,
            targets,
            q0,
            params,
            builder,
            perceived=True,
            known_prefix=known_obstacle_prefix(scenario),
        )
        add_moving_spheres(builder, scene_graph, scenario)
        initial = perception.last_map if scenario.mode == "sequence" else None
        mapper = add_yumi_perception(
            builder, plant, scene_graph, scenario, controller, initial_map=initial
        )
        return controller, mapper
    if kind == "rmpflow":
        rmp, controller = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, params, builder, moving_sphere_obstacles(scenario)
        )
        # The moving spheres' poses and velocities (time-parameterized) feed the
        # controller's obstacle inputs and pose their SceneGraph geometry.
        add_moving_spheres(builder, scene_graph, scenario, rmp.task_maps.obstacles, controller)
        return controller, None
    from rmp_drake.yumi.baselines import build_baseline

    scaling = scenario.controller.scaling
    _, controller = build_baseline(kind, scaling, plant, scene_graph, targets, q0, params, builder)
    return controller, None


def _fix_targets(controller, controller_context, targets: list[Target]) -> None:
    """Fixes each target's goal input: ``X_WT_<arm>`` for a pose, ``p_WT_<arm>`` else."""
    for target in targets:
        if target.rpy_WT:
            controller.GetInputPort(f"X_WT_{target.arm}").FixValue(
                controller_context, target_pose(target)
            )
        else:
            controller.GetInputPort(f"p_WT_{target.arm}").FixValue(
                controller_context, np.asarray(target.p_WT, dtype=float)
            )


def _settled_monitor(diagram, plant, integrator, targets: list[Target], t0: float, progress):
    """The simulator monitor of a phase: advances ``progress`` and ends the phase once
    every target is within tolerance and its TCP is still (from 0.2 s into the phase)."""
    plant_context = plant.CreateDefaultContext()
    frames = {t.name: plant.GetFrameByName(tcp_frame_name(t.arm)) for t in targets}
    poses = {t.name: target_pose(t) for t in targets}
    last = [t0]
    # Looked up once: the monitor runs after every control step.
    state_port = integrator.GetOutputPort("state")
    checks = [(frames[t.name], poses[t.name], t, bool(t.rpy_WT)) for t in targets]
    succeeded = EventStatus.Succeeded()

    def monitor(root_context):
        t = root_context.get_time()
        if progress is not None:
            progress.update(t - last[0])
            last[0] = t
        if t - t0 < 0.2:
            return succeeded
        x = state_port.Eval(integrator.GetMyContextFromRoot(root_context))
        plant.SetPositionsAndVelocities(plant_context, x)
        for frame, X_WT, target, oriented in checks:
            V_WF = frame.CalcSpatialVelocityInWorld(plant_context)
            if _norm(V_WF.translational()) > SETTLED_TCP_SPEED or (
                oriented and _norm(V_WF.rotational()) > SETTLED_TCP_ANGULAR_SPEED
            ):
                return succeeded
            p_err, a_err = _errors(frame, plant_context, X_WT, target)
            if p_err > POSITION_TOLERANCE or a_err > ANGLE_TOLERANCE:
                return succeeded
        return EventStatus.ReachedTermination(diagram, "all targets reached")

    return monitor


def _simulate_phase(scenario, targets, x0, t0, params, progress, perception=None):
    """Simulates one phase from state ``x0`` at time ``t0``; returns (times, states).

    With ``scenario.perception``, the obstacles are seen through its cameras and
    ``perception`` (a :class:`PerceptionLog`) collects the maps; a sequence's phase
    starts from the previous phase's map.
    """
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    controller, mapper = _add_phase_controller(
        builder, plant, scene_graph, scenario, targets, params, perception
    )
    # The fixed-rate drive (q̈ sampled and held for one control period) logged once per
    # control step, or, with control_period 0, the continuous closed loop with an
    # error-controlled integrator logged every time_step (see KinematicIntegrator).
    period = scenario.controller.control_period
    integrator = add_kinematic_drive(builder, plant, scene_graph, controller, period)
    log_period = period if period > 0 else scenario.time_step
    logger = LogVectorOutput(integrator.GetOutputPort("state"), builder, log_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if period == 0:
        simulator.get_mutable_integrator().set_target_accuracy(INTEGRATION_ACCURACY)
        # Steps of at least the finest logging period (accepted at that size even when
        # the accuracy is not met): a phase is at most duration / MIN_TIME_STEP steps.
        simulator.get_mutable_integrator().set_requested_minimum_step_size(MIN_TIME_STEP)
        simulator.get_mutable_integrator().set_throw_on_minimum_step_size_violation(False)
    context = simulator.get_mutable_context()
    context.SetTime(t0)
    integrator.set_state(integrator.GetMyContextFromRoot(context), x0[:14], x0[14:])
    _fix_targets(controller, controller.GetMyContextFromRoot(context), targets)
    simulator.set_monitor(_settled_monitor(diagram, plant, integrator, targets, t0, progress))
    simulator.AdvanceTo(t0 + scenario.duration)
    log = logger.FindLog(context)
    if mapper is not None:
        perception.add(mapper, mapper.voxel_map(mapper.GetMyContextFromRoot(context)))
    return log.sample_times(), log.data().T


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a float vector (its ``sqrt(v·v)``, the same value) without
    its per-call overhead: the monitor takes two per target and control step."""
    return math.sqrt(float(v @ v))


def _errors(frame, plant_context, X_WT: RigidTransform, target: Target) -> tuple[float, float]:
    X_WF = frame.CalcPoseInWorld(plant_context)
    p_err = float(np.linalg.norm(X_WF.translation() - X_WT.translation()))
    if not target.rpy_WT:
        return p_err, 0.0
    R = X_WT.rotation().inverse() @ X_WF.rotation()
    return p_err, float(R.ToAngleAxis().angle())


class _Checker:
    """Exact clearance and batched TCP kinematics of logged states, in one plant + scene.

    The plant and SceneGraph are the source of truth for shapes, poses and collision
    filters; the distances are exact (:func:`yumi_clearance_checker`).
    """

    def __init__(self, scenario: Scenario) -> None:
        builder = DiagramBuilder()
        self.plant, self.scene_graph = add_yumi_with_scene(builder, scenario)
        self.diagram = builder.Build()
        self.clearance = yumi_clearance_checker(self.plant, self.scene_graph, self.diagram)
        self.tcp = BodyPoseBatch(self.plant, [tcp_frame_name(arm) for arm in ("right", "left")])

    def tcp_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{arm: (R_WF (N, 3, 3), p_WF (N, 3))}`` of the TCP frames at ``q`` ``(N, 14)``."""
        R, p = self.tcp.poses(q)
        return {arm: (R[:, i], p[:, i]) for i, arm in enumerate(("right", "left"))}


def _batch_errors(R_WF: np.ndarray, p_WF: np.ndarray, target: Target) -> np.ndarray:
    """:func:`_errors` for ``N`` TCP poses at once: ``(N, 2)`` (position, angle)."""
    X_WT = target_pose(target)
    out = np.zeros((p_WF.shape[0], 2))
    out[:, 0] = np.linalg.norm(p_WF - X_WT.translation(), axis=1)
    if target.rpy_WT:
        R = X_WT.rotation().matrix().T @ R_WF  # R_TF
        # The rotation angle from the skew part and the trace (robust at 0 and π).
        skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]])
        trace = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
        out[:, 1] = np.arctan2(0.5 * np.linalg.norm(skew, axis=0), 0.5 * (trace - 1.0))
    return out


def _simulate_phases(scenario: Scenario, params, quiet: bool):
    """Simulates the phases in order (see :func:`run_scenario`).

    Returns:
        ``(times, states, phase_of, wall, cpu, perception)``: the logged times and
        states of every phase, each sample's phase, the wall-clock and CPU seconds, and
        the perception log (``None`` without ``scenario.perception``).
    """
    phases = targets_by_phase(scenario)
    progress = None
    if not quiet:
        from tqdm import tqdm

        total_time = scenario.duration * len(phases)
        progress = tqdm(total=total_time, unit="sim s", desc=scenario.name, leave=False)
    x = np.concatenate([np.asarray(scenario.q0, dtype=float), np.zeros(14)])
    t = 0.0
    all_t, all_x, phase_of = [], [], []
    start, start_cpu = time.perf_counter(), time.process_time()
    start_state = x.copy()
    perception = PerceptionLog() if scenario.perception is not None else None
    for phase, targets in phases.items():
        if scenario.mode == "trials":
            x = start_state  # every trial starts from q0 at rest; time runs on
        times, states = _simulate_phase(scenario, targets, x, t, params, progress, perception)
        all_t.append(times)
        all_x.append(states)
        phase_of.append(np.full(times.size, phase))
        x, t = states[-1], float(times[-1])
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    if progress is not None:
        progress.close()
    times, states, phase_of = np.concatenate(all_t), np.concatenate(all_x), np.concatenate(phase_of)
    return times, states, phase_of, wall, cpu, perception


def _target_reports(
    scenario: Scenario,
    checker: _Checker,
    poses: dict[str, tuple[np.ndarray, np.ndarray]],
    times: np.ndarray,
    q: np.ndarray,
    phase_of: np.ndarray,
    params,
) -> tuple[dict[str, np.ndarray], list[TargetReport]]:
    """Each target's errors at every logged step of its phase (from the TCP ``poses``,
    :meth:`_Checker.tcp_poses`), and its report."""
    phases = targets_by_phase(scenario)
    errors = {t.name: np.full((times.size, 2), np.nan) for t in scenario.targets}
    for phase, targets in phases.items():
        in_phase = phase_of == phase
        for target in targets:
            R_WF, p_WF = poses[target.arm]
            errors[target.name][in_phase] = _batch_errors(R_WF[in_phase], p_WF[in_phase], target)
    reports = []
    for phase, targets in phases.items():
        in_phase = phase_of == phase
        t_phase = times[in_phase]
        blocked = arm_obstructions(checker.plant, checker.scene_graph, q[in_phase][-1], params)
        for target in targets:
            e = errors[target.name][in_phase]
            ok = (e[:, 0] <= POSITION_TOLERANCE) & (e[:, 1] <= ANGLE_TOLERANCE)
            reached = bool(ok[-1])
            # Time to reach: the first time after which the target stays within tolerance.
            bad = np.flatnonzero(~ok)
            first_ok = 0 if bad.size == 0 else bad[-1] + 1
            ttr = float(t_phase[first_ok] - t_phase[0]) if reached else math.nan
            angle = float(e[-1, 1]) if target.rpy_WT else math.nan
            reports.append(
                TargetReport(
                    target.name,
                    target.arm,
                    phase,
                    reached,
                    ttr,
                    float(e[-1, 0]),
                    angle,
                    blocked[target.arm],
                )
            )
    return errors, reports


def run_scenario(
    scenario: Scenario,
    out_dir: Path | str = "out/demo",
    *,
    params: YumiRmpParams | None = None,
    quiet: bool = False,
    meshcat: Meshcat | None = None,
    plots: bool = True,
    html: bool = True,
    clearance_margin: float = CLEARANCE_MARGIN,
    scene_graph_stride: int = 1,
) -> DemoResult:
    """Simulates ``scenario`` phase by phase, checks it, and writes its outputs.

    Args:
        scenario: The scenario. Its phases run in order; in ``"sequence"`` mode each
            starts where the previous ended, in ``"trials"`` mode each starts from ``q0``.
        out_dir: Folder for ``playback.html`` and the PNG plots.
        params: Leaf parameters (default :class:`YumiRmpParams`).
        quiet: No progress bar.
        meshcat: A live Meshcat to show the playback in (one is made for the HTML if
            ``None``).
        plots: Write the PNG plots.
        html: Write the Meshcat recording as one self-contained HTML file.
        clearance_margin: Approaches of the link collision geometry closer than this (m)
            are listed as warnings in the report.
        scene_graph_stride: Cross-check SceneGraph's distances against the exact ones at
            every ``stride``-th logged step (0: never); the counters are in the verbose
            report.

    Returns:
        The measurements (see :class:`DemoResult`).

    The controller is the scenario's ``controller.kind``: ``rmpflow``, or the
    baselines ``pf_basic`` / ``pf_nonlinear`` at ``controller.scaling``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    times, states, phase_of, wall, cpu, perception = _simulate_phases(scenario, params, quiet)
    checker = _Checker(scenario)
    q = states[:, :14]
    clearance = summarize_clearance(
        checker.clearance,
        times,
        q,
        margin=clearance_margin,
        scene_graph_stride=scene_graph_stride,
    )
    poses = checker.tcp_poses(q)
    tcp = {arm: p for arm, (_, p) in poses.items()}
    errors, reports = _target_reports(scenario, checker, poses, times, q, phase_of, params)
    min_distance = clearance.series("robot–obstacle")
    moving = None
    if scenario.moving_obstacles:  # the robot against the moving spheres, at each logged time
        # (SceneGraph's sphere distances are exact; the exact checker sees static geometry).
        moving = moving_sphere_clearance(scenario, times, q)
        min_distance = np.minimum(min_distance, moving)
    result = DemoResult(
        times,
        q,
        states[:, 14:],
        min_distance,
        reports,
        tcp,
        errors,
        wall,
        clearance=clearance,
        perception=perception,
        cpu_time=cpu,
        moving_clearance=moving,
    )
    if plots:
        from rmp_drake.simulation.plots import write_plots

        result.plots = write_plots(result, checker.plant, out)
    if html:
        result.html = _record_html(scenario, result, checker, out / "playback.html", meshcat)
    return result


def _record_html(scenario, result: DemoResult, checker: _Checker, path: Path, meshcat) -> Path:
    """Replays the logged motion into Meshcat (recording) and saves the static HTML."""
    meshcat = meshcat or Meshcat(MeshcatParams(host="localhost"))
    frame_camera(meshcat)
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    add_moving_spheres(builder, scene_graph, scenario)  # posed by the context's time
    # Targets (and the cameras) as frame triads, fixed in world.
    triads = [(f"targets/{t.name}", target_pose(t)) for t in scenario.targets]
    if scenario.perception is not None:
        triads += [(f"cameras/{c.name}", c.X_WC) for c in camera_specs(scenario.perception)]
    for name, X_WF in triads:
        AddFrameTriadIllustration(
            scene_graph=scene_graph,
            body=plant.world_body(),
            name=name,
            length=TRIAD_LENGTH,
            radius=TRIAD_RADIUS,
            opacity=1.0,
            X_FT=X_WF,
        )
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    # End-effector trails.
    for arm, points in result.tcp.items():
        meshcat.SetLine(f"trails/{arm}", points.T.copy(), 2.0, Rgba(0.1, 0.3, 0.9, 1))
    # Control points, one sphere per distance bin; the visible one shows the bin.
    points = load_control_points()
    bodies = [plant.GetBodyByName(p.body) for p in points]
    for i, p in enumerate(points):
        for b, (_, rgba) in enumerate(_CP_BINS):
            meshcat.SetObject(f"control_points/{i}/bin{b}", Sphere(p.radius), rgba)
    rmp_task_maps = _control_point_distances(plant, scene_graph)
    visualizer.StartRecording(False)
    if result.perception is not None:  # the perceived voxels
        show_voxel_history(meshcat, result.perception, scenario.perception.voxel_size)
    stride = max(1, int(round((1 / 30) / scenario.time_step)))  # ~30 frames per second
    for k in range(0, result.times.size, stride):
        t = float(result.times[k])
        context.SetTime(t)
        plant.SetPositions(plant_context, result.q[k])
        visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(context))
        distances = rmp_task_maps(plant_context)
        for i, (p, body) in enumerate(zip(points, bodies, strict=True)):
            X_WC = body.EvalPoseInWorld(plant_context) @ RigidTransform(np.asarray(p.p_BC))
            active = next(b for b, (limit, _) in enumerate(_CP_BINS) if distances[i] < limit)
            for b in range(len(_CP_BINS)):
                node = f"control_points/{i}/bin{b}"
                meshcat.SetTransform(node, X_WC, t)
                meshcat.SetProperty(node, "visible", b == active, t)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    path.write_text(meshcat.StaticHtml())
    return path


def _control_point_distances(plant, scene_graph):
    """Returns ``plant_context -> (C,)``: each control point's distance to its nearest obstacle."""
    rmp = RmpFlowBuilder(plant)
    rmp.add_control_points(load_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix=OBSTACLE_PREFIX)
    maps = rmp.task_maps
    C, O = len(maps.control_points), len(maps.obstacles)

    def distances(plant_context):
        return maps.compute(plant_context)["distance"].y.reshape(C, O).min(axis=1)

    return distances


def print_report(result: DemoResult, scenario: Scenario, *, verbose: bool = False) -> None:
    """Prints the per-target report and the clearance summary.

    Args:
        result: The run's measurements.
        scenario: Its scenario.
        verbose: Add the SceneGraph cross-check counters (disagreements with the exact
            distances, FCL exceptions) and the checker's statistics.
    """
    period = scenario.controller.control_period
    drive = f"fixed-rate drive, {1000 * period:g} ms" if period > 0 else "continuous drive"
    print(
        f"scenario {scenario.name}: {len(result.targets)} targets, {drive}; "
        f"{result.times[-1]:.2f} s simulated in {result.wall_time:.1f} s wall "
        f"({result.times[-1] / max(result.wall_time, 1e-9):.1f}x real time; "
        f"{result.cpu_time:.1f} s CPU, {result.times[-1] / max(result.cpu_time, 1e-9):.1f}x; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    print(
        f"reached: within {1000 * POSITION_TOLERANCE:g} mm and "
        f"{math.degrees(ANGLE_TOLERANCE):g} deg at the end of the phase "
        f"(an unobstructed target converges to {1000 * ACCURACY_POSITION:g} mm and "
        f"{math.degrees(ACCURACY_ANGLE):g} deg)"
    )
    print(
        f"{'target':12s} {'arm':5s} {'ph':>2s} {'reached':7s} {'t_reach[s]':>10s} "
        f"{'pos err[mm]':>11s} {'ang err[deg]':>12s}  accuracy"
    )
    for r in result.targets:
        angle = "-" if math.isnan(r.angle_error) else f"{math.degrees(r.angle_error):.2f}"
        ttr = "-" if math.isnan(r.time_to_reach) else f"{r.time_to_reach:.2f}"
        if r.obstructions:
            accuracy = "obstructed: " + "; ".join(r.obstructions)
        else:
            accuracy = "unobstructed, " + ("within" if r.accurate else "NOT within")
            accuracy += f" {1000 * ACCURACY_POSITION:g} mm / {math.degrees(ACCURACY_ANGLE):g} deg"
        print(
            f"{r.name:12s} {r.arm:5s} {r.phase:2d} {str(r.reached):7s} {ttr:>10s} "
            f"{1000 * r.position_error:11.2f} {angle:>12s}  {accuracy}"
        )
    if result.perception is not None:
        for line in perception_lines(result.perception, scenario):
            print(line)
    if result.clearance is not None:
        # The verdict is the run's own (DemoResult.collision_free: every distance it
        # measured, the moving spheres' too), so the report cannot say "none" for a run
        # that recorded a collision.
        lines = clearance_lines(
            result.clearance,
            verbose=verbose,
            moving_clearance=result.moving_clearance,
            collision_free=result.collision_free,
        )
        for line in lines:
            print(line)
    else:
        print(f"minimum robot-obstacle distance: {1000 * result.min_distance.min():.1f} mm")
        print(f"collision: {'none' if result.collision_free else 'YES'}")


def load_demo_scenario(path: str | Path | None) -> Scenario:
    """Loads ``path`` or the default demo scenario."""
    return load_scenario(path or default_scenario_path())
