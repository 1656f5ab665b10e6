"""Pre-run validation of a scenario: what every command checks before it simulates.

:func:`validate_for_run` runs the checks (see its docstring): a scenario that fails
them would run to a meaningless result, so the command line refuses it (exit code 2)
unless forced. Each finding is a :class:`Problem` naming the field and its value on
one line. The stricter protocol of the generated benchmark files, and the IK
certificate checks both use, are in :mod:`rmp_drake.benchmark.protocol`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import RigidBody

from rmp_drake.scenario.model import (
    Scenario,
    targets_by_phase,
)
from rmp_drake.scenario.safe_yaml import (
    ScenarioError,
    cut_name,
    quote_value,
)
from rmp_drake.scenario.validation import validate_scenario
from rmp_drake.simulation.moving_spheres import sphere_position_velocity
from rmp_drake.simulation.reachability import (
    IK_RESTARTS,
    Q0_CLEARANCE,
    min_distance,
    phase_posture,
    point_cylinder_distance,
    posture_problems,
    solve_targets_ik,
    table_top_z,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    YUMI_MODEL_NAME,
    YumiScene,
    arm_joint_names,
    build_yumi_scene,
    tcp_frame_name,
)

__all__ = [
    "MOVING_SWEEP_SAMPLES",
    "PREFLIGHT_IK_ITERATIONS",
    "Problem",
    "REACH_SLACK",
    "arm_reach",
    "validate_for_run",
]

#: Slack (m) of the reach test: the IK position tolerance (per axis) over three axes.
REACH_SLACK = 2e-3
#: Most major iterations of each solve of the pre-run IK search (SNOPT's default is 1000):
#: a search that fails runs (1 + restarts) x 3 solves, each ending at this count at the
#: latest. Every phase of the shipped scenarios is found within it (checked without
#: their certificates); a phase it misses is refused, and ``--force`` runs it anyway.
PREFLIGHT_IK_ITERATIONS = 400
#: Positions of each moving sphere's path checked against the robot's fixed parts (one
#: cycle, or the run when it is shorter): a sphere that passes through the torso at one
#: of them is a certain collision. A count, so the check's work is bounded.
MOVING_SWEEP_SAMPLES = 256


def _metres(d: float) -> str:
    return f"{d:.3f} m" if abs(d) < 1e3 else f"{d:.3g} m"


@dataclass(frozen=True)
class Problem:
    """One reason a scenario should not run, as one line naming the field and value.

    Attributes:
        field: the offending field's path, e.g. ``q0[0]`` or ``targets[2].p_WT``.
        value: the field's value quoted (at most 80 characters), or ``""`` when the
            problem is not about one value (e.g. ``q0`` in collision).
        message: the whole line, starting with the field, e.g.
            ``q0[0] = 4.0 is outside joint_1_r's limits [-2.941, 2.941]``.
    """

    field: str
    value: str
    message: str

    def __str__(self) -> str:
        return self.message


def _problem(field: str, value, what: str) -> Problem:
    """A :class:`Problem` ``"<field> = <value> <what>"`` (``"<field>: <what>"`` without value)."""
    if value is None:
        return Problem(field, "", f"{field}: {what}")
    quoted = quote_value(value)
    return Problem(field, quoted, f"{field} = {quoted} {what}")


def arm_reach(plant, arm: str) -> tuple[np.ndarray, float]:
    """The shoulder point of an arm and an upper bound of its TCP's distance from it.

    The shoulder ``S`` is the origin of the arm's first joint (fixed in world). Each
    revolute joint's origin is fixed in both bodies it joins, so the distance between
    consecutive joint origins (and from the last one to the TCP, welded to the last
    link) does not depend on ``q``; by the triangle inequality their sum bounds
    ``|p_WTcp − p_WS|`` for every posture. Measured at any posture (the default).

    Args:
        plant: a finalized plant holding the YuMi.
        arm: ``"right"`` or ``"left"``.

    Returns:
        ``(p_WS, reach)``: the shoulder point in world (3,) and the bound (m).
    """
    context = plant.CreateDefaultContext()
    model = plant.GetModelInstanceByName(YUMI_MODEL_NAME)
    points = [
        plant.GetJointByName(name, model).frame_on_child().CalcPoseInWorld(context).translation()
        for name in arm_joint_names(arm)
    ]
    points.append(plant.GetFrameByName(tcp_frame_name(arm)).CalcPoseInWorld(context).translation())
    reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:], strict=False))
    return points[0], reach


def _q0_problems(scenario: Scenario, scene: YumiScene) -> list[Problem]:
    """``q0`` within the joint limits and at least :data:`Q0_CLEARANCE` from collision."""
    problems = []
    q0 = np.asarray(scenario.q0, float)
    plant = scene.plant
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    names = plant.GetPositionNames(scene.model, always_add_suffix=False)
    for k in np.flatnonzero((q0 < lo) | (q0 > hi)):
        problems.append(
            _problem(
                f"q0[{k}]",
                float(q0[k]),
                f"is outside {names[k]}'s limits [{lo[k]:.3f}, {hi[k]:.3f}]",
            )
        )
    d, a, b = min_distance(scene, q0, max_distance=Q0_CLEARANCE + 0.01)
    if d < Q0_CLEARANCE:
        how = f"penetrate by {-1000 * d:.1f} mm" if d < 0 else f"are only {1000 * d:.1f} mm apart"
        problems.append(
            _problem(
                "q0",
                None,
                f"{cut_name(a)} and {cut_name(b)} {how} at q0"
                f" (clearance needed: {1000 * Q0_CLEARANCE:.0f} mm)",
            )
        )
    return problems


def _robot_geometries(scene: YumiScene, context) -> tuple[dict, set]:
    """The robot's proximity geometries ``{id: name}`` and the ids of those on bodies
    welded to the world (its fixed parts: base and torso)."""
    plant, inspector = scene.plant, scene.scene_graph.model_inspector()
    welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
    names, fixed = {}, set()
    for gid in inspector.GetAllGeometryIds():
        name = inspector.GetName(gid)
        if inspector.GetProximityProperties(gid) is None or name.startswith(OBSTACLE_PREFIX):
            continue
        names[gid] = name
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        if isinstance(body, RigidBody) and int(body.index()) in welded:
            fixed.add(gid)
    return names, fixed


def _sphere_distance(query, sphere, t: float, ids, names: dict, threshold: float):
    """``(signed distance, geometry name)`` of the closest of the geometries ``ids`` to a
    moving sphere at time ``t`` (``(inf, "")`` when none is within ``threshold`` of its
    centre)."""
    p_WS, _ = sphere_position_velocity(sphere, t)
    found = [
        (d.distance - sphere.radius, names[d.id_G])
        for d in query.ComputeSignedDistanceToPoint(p_WS, threshold)
        if d.id_G in ids
    ]
    return min(found, default=(math.inf, ""))


def _moving_sphere_problems(scenario: Scenario, scene: YumiScene) -> list[Problem]:
    """Each moving sphere at least :data:`Q0_CLEARANCE` from the robot at ``q0`` at
    ``t = 0`` (as a static obstacle must be), and never through the robot's fixed parts
    (torso, base) at :data:`MOVING_SWEEP_SAMPLES` positions of its path over the run.

    A sphere's signed distance to a geometry is the distance from its centre less its
    radius (SceneGraph's point query, exact for the robot's primitives).
    """
    if not scenario.moving_obstacles:
        return []
    context = scene.diagram.CreateDefaultContext()
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    scene.plant.SetPositions(plant_context, np.asarray(scenario.q0, float))
    query = scene.scene_graph.get_query_output_port().Eval(
        scene.scene_graph.GetMyContextFromRoot(context)
    )
    names, fixed = _robot_geometries(scene, context)
    span = len(targets_by_phase(scenario)) * scenario.duration  # time runs on over phases
    problems = []
    for k, m in enumerate(scenario.moving_obstacles):
        where = f"sphere {cut_name(m.name)}"

        d, name = _sphere_distance(query, m, 0.0, names, names, m.radius + Q0_CLEARANCE)
        if d < Q0_CLEARANCE:
            how = (
                f"penetrate by {-1000 * d:.1f} mm" if d < 0 else f"are only {1000 * d:.1f} mm apart"
            )
            problems.append(
                _problem(
                    f"moving_obstacles[{k}]",
                    None,
                    f"{where} and {cut_name(name)} {how} at t = 0 with the robot at q0"
                    f" (clearance needed: {1000 * Q0_CLEARANCE:.0f} mm)",
                )
            )
            continue
        if not fixed:
            continue
        times = np.linspace(0.0, min(m.period, span), MOVING_SWEEP_SAMPLES)
        for t in times:
            d, name = _sphere_distance(query, m, float(t), fixed, names, m.radius)
            if d <= 0.0:
                problems.append(
                    _problem(
                        f"moving_obstacles[{k}]",
                        None,
                        f"{where} passes through the robot's fixed {cut_name(name)} at"
                        f" t = {t:.3f} s (by {-1000 * d:.1f} mm); the robot cannot move out"
                        " of its way",
                    )
                )
                break
    return problems


def _target_problems(scenario: Scenario, index: int, reach: dict) -> list[Problem]:
    """A target outside every obstacle, above the table top, within its arm's reach."""
    tg = scenario.targets[index]
    field_ = f"targets[{index}].p_WT"
    p = np.asarray(tg.p_WT, float)
    problems = []
    for cyl in scenario.obstacles:
        d = point_cylinder_distance(p, cyl)
        if d <= 0:
            problems.append(
                _problem(
                    field_,
                    tg.p_WT,
                    f"is inside obstacle {cut_name(cyl.name)}"
                    f" ({-1000 * d:.0f} mm from its surface)",
                )
            )
    top = table_top_z(scenario)
    if p[2] <= top:
        problems.append(
            _problem(
                field_, tg.p_WT, f"is below the table top (z = {p[2]:g}, the top is at {top:g})"
            )
        )
    p_WS, limit = reach[tg.arm]
    d = math.hypot(*(p - p_WS))
    if d > limit + REACH_SLACK:
        problems.append(
            _problem(
                field_,
                tg.p_WT,
                f"is {_metres(d)} from the {tg.arm} shoulder, beyond the arm's reach of"
                f" {_metres(limit)}",
            )
        )
    return problems


def _target_indices_by_phase(scenario: Scenario) -> dict[int, list[int]]:
    """:func:`rmp_drake.scenario.model.targets_by_phase` as indices into ``scenario.targets``."""
    out: dict[int, list[int]] = {}
    for k in sorted(range(len(scenario.targets)), key=lambda k: scenario.targets[k].phase):
        out.setdefault(scenario.targets[k].phase, []).append(k)
    return out


def _reach_problem(
    scenario: Scenario,
    scene: YumiScene,
    phase: int,
    indices: list[int],
    restarts: int,
    search: bool,
) -> Problem | None:
    """The problem of a phase (its targets' ``indices``) not reachable by its certificate
    nor, with ``search``, by an IK search; None when reachable."""
    targets = [scenario.targets[k] for k in indices]
    q0 = np.asarray(scenario.q0, float)
    stored = phase_posture(scenario, phase, scene.plant)
    if stored is not None:
        bad = posture_problems(scene, targets, stored, q0)
        if not bad:
            return None
        reason = f"q_ik certificate invalid ({bad[0]})"
    else:
        reason = "no q_ik certificate"
    if (
        search
        and solve_targets_ik(
            scene, targets, q0, restarts=restarts, iterations=PREFLIGHT_IK_ITERATIONS
        )
        is not None
    ):
        return None
    first, *others = indices
    together = f", with {', '.join(f'targets[{k}]' for k in others)}" if others else ""
    how = (
        f", and IK (q0 + {restarts} restarts) found no collision-free posture"
        if search
        else " (IK search disabled)"
    )
    return _problem(
        f"targets[{first}].p_WT",
        targets[0].p_WT,
        f"is not reachable (phase {phase}{together}): {reason}{how}",
    )


def validate_for_run(
    scenario: Scenario,
    *,
    scene: YumiScene | None = None,
    ik_search: bool = True,
    restarts: int = IK_RESTARTS,
) -> list[Problem]:
    """The checks a scenario must pass before it is simulated; empty when it may run.

    In order (a stage runs only when the ones it depends on passed):

    1. the values and their ranges
       (:func:`rmp_drake.scenario.validation.validate_scenario`,
       :mod:`rmp_drake.scenario.limits`: coordinates and sizes, counts, the run's
       logged samples), before any scene is built;
    2. ``q0`` within the joint limits, and every unfiltered collision pair (robot–robot
       and robot–obstacle, SceneGraph) at least :data:`Q0_CLEARANCE` apart at ``q0``;
    3. every moving sphere at least :data:`Q0_CLEARANCE` from the robot at ``q0`` at
       ``t = 0``, and not passing through the robot's fixed parts (torso, base) at any
       of :data:`MOVING_SWEEP_SAMPLES` positions of its path during the run;
    4. every target outside every cylinder (signed distance > 0), above the table
       top's plane, and within its arm's reach: the reach test is
       ``|p_WT − p_WS| <= reach + REACH_SLACK`` with the shoulder ``S`` and the bound
       of :func:`arm_reach` (a necessary condition, exact for the kinematic chain,
       instant for targets metres away);
    5. (when ``q0`` and the phase's targets passed) every phase reachable from ``q0``:
       its stored ``q_ik`` certificate verified (:func:`posture_problems`: TCP on the
       target, within limits, collision pairs >=
       :data:`rmp_drake.benchmark.protocol.IK_CLEARANCE`); failing that, with
       ``ik_search``, a Drake IK search (:func:`solve_targets_ik`). A target is
       refused only when it has no valid certificate *and* the search fails. In
       ``sequence`` mode a phase really starts where the previous one ended; the
       certificate (like the generator's) is for the arms at ``q0``.

    Unlike :func:`rmp_drake.benchmark.protocol.check_scenario`, it does not enforce the
    benchmark protocol (cylinders standing on the table, targets beyond the obstacle
    field and on their arm's side, :data:`rmp_drake.benchmark.protocol.TARGET_MARGIN`).

    Args:
        scenario: the scenario.
        scene: its built scene (built here when omitted; not built when stage 1
            fails).
        ik_search: search IK for phases without a valid certificate (0.02-5 s per
            phase; a failing search is the slow case: (1 + ``restarts``) x 3 solves of
            at most :data:`PREFLIGHT_IK_ITERATIONS` major iterations each).
        restarts: random restarts of that search after ``q0``.

    Returns:
        The problems, each one line naming the field and its value.
    """
    try:
        validate_scenario(scenario)
    except ScenarioError as e:
        return [Problem(e.field or "", "", str(e))]
    if scene is None:
        scene = build_yumi_scene(scenario)
    problems = _q0_problems(scenario, scene)
    q0_ok = not problems
    problems += _moving_sphere_problems(scenario, scene)
    reach = {arm: arm_reach(scene.plant, arm) for arm in {t.arm for t in scenario.targets}}
    placed = []
    for k in range(len(scenario.targets)):
        found = _target_problems(scenario, k, reach)
        problems += found
        placed.append(not found)
    if not q0_ok:
        return problems
    for phase, indices in _target_indices_by_phase(scenario).items():
        if all(placed[k] for k in indices):
            problem = _reach_problem(scenario, scene, phase, indices, restarts, ik_search)
            if problem is not None:
                problems.append(problem)
    return problems
