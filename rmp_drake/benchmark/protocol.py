"""Geometric validity checks of a scenario: clearances and reachability (Drake IK).

:func:`check_scenario` checks the protocol of the generated benchmark files
(``sims/make_scenarios.py``); it returns the list of problems found (empty = valid):

* the values are valid (:func:`rmp_drake.scenario.validation.validate_scenario`);
* every cylinder stands on the table top (bottom at the table's top face);
* ``q0`` is within the joint limits and collision-free with a clearance of at
  least :data:`Q0_CLEARANCE` (self-collision, with Drake's and the model's
  collision filters, and robot-obstacle);
* no target is inside an obstacle: every target is at least
  :data:`TARGET_MARGIN` from every cylinder's surface and above the table top;
* in ``"trials"`` mode (the benchmark), every target is on the far side of the
  obstacle field (its x beyond every cylinder's centre) and on its arm's side
  (right arm: y < 0, left arm: y > 0);
* every phase is reachable: there is a posture with the TCP frame of each
  targeted arm at its target position (within :data:`IK_POSITION_TOL`) and
  orientation (within :data:`IK_ORIENTATION_TOL`, when given), within joint
  limits, with every collision pair (self and obstacles) at least
  :data:`IK_CLEARANCE` apart, the other arm held at ``q0``. Such a posture is
  searched with Drake ``InverseKinematics`` (position, orientation and
  ``MinimumDistanceLowerBoundConstraint``; initial guess ``q0``, then a few
  deterministic random restarts). The generator stores the posture found in
  each target's ``q_ik``; a stored posture is verified instead of searched,
  which makes the check fast and independent of the solver's luck.

The IK search and the clearance at a posture are :mod:`rmp_drake.simulation.reachability`;
the milder checks every command runs before simulating are
:mod:`rmp_drake.simulation.preflight`.
"""

from __future__ import annotations

import numpy as np

from rmp_drake.scenario.model import (
    Scenario,
    targets_by_phase,
)
from rmp_drake.scenario.safe_yaml import ScenarioError, cut_name
from rmp_drake.scenario.validation import validate_scenario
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
    YumiScene,
    build_yumi_scene,
)

__all__ = [
    "TARGET_MARGIN",
    "check_phase_reachable",
    "check_q0",
    "check_scenario",
    "check_target_placement",
]


#: Minimum distance (m) from every target to every cylinder surface and the table top.
TARGET_MARGIN = 0.05


def check_q0(scenario: Scenario, scene: YumiScene) -> list[str]:
    """Problems with the scenario's q0: joint limits and clearance.

    Args:
        scenario: the scenario.
        scene: the scenario's built scene (:func:`rmp_drake.yumi.model.build_yumi_scene`).
    """
    problems = []
    q0 = np.asarray(scenario.q0, float)
    lo = scene.plant.GetPositionLowerLimits()
    hi = scene.plant.GetPositionUpperLimits()
    names = scene.plant.GetPositionNames(scene.model, always_add_suffix=False)
    for k in np.flatnonzero((q0 < lo) | (q0 > hi)):
        problems.append(f"q0[{k}] ({names[k]}) = {q0[k]} outside [{lo[k]}, {hi[k]}]")
    d, a, b = min_distance(scene, q0, max_distance=Q0_CLEARANCE + 0.01)
    if d < Q0_CLEARANCE:
        problems.append(
            f"q0: {cut_name(a)} and {cut_name(b)} are {d:.4f} m apart (< {Q0_CLEARANCE} m)"
        )
    return problems


def check_target_placement(scenario: Scenario, index: int) -> list[str]:
    """Problems with where a target is: obstacle margins, far side, arm side.

    Args:
        scenario: the scenario.
        index: the target's index in ``scenario.targets``.
    """
    tg = scenario.targets[index]
    where = f"targets[{index}] ({cut_name(tg.name)})"
    p = np.asarray(tg.p_WT, float)
    problems = []
    for cyl in scenario.obstacles:
        d = point_cylinder_distance(p, cyl)
        if d < TARGET_MARGIN:
            problems.append(
                f"{where}: {d:.4f} m from obstacle {cut_name(cyl.name)} (< {TARGET_MARGIN} m)"
            )
    height = p[2] - table_top_z(scenario)
    if height < TARGET_MARGIN:
        problems.append(f"{where}: {height:.4f} m above the table top (< {TARGET_MARGIN} m)")
    if scenario.mode == "trials":
        if scenario.obstacles:
            x_far = max(c.p_WC[0] for c in scenario.obstacles)
            if p[0] <= x_far:
                problems.append(
                    f"{where}: x = {p[0]:.3f} is not beyond the obstacle field (x > {x_far:.3f})"
                )
        if (tg.arm == "right" and p[1] >= 0) or (tg.arm == "left" and p[1] <= 0):
            problems.append(f"{where}: y = {p[1]:.3f} is on the wrong side for the {tg.arm} arm")
    return problems


def check_phase_reachable(
    scenario: Scenario,
    scene: YumiScene,
    phase: int,
    *,
    search: bool = False,
    seed: int = 0,
    restarts: int = IK_RESTARTS,
) -> list[str]:
    """Problems reaching one phase's targets from q0 (empty if reachable).

    A phase whose targets all carry ``q_ik`` is checked by verifying that
    stored posture (:func:`posture_problems`, fast and deterministic); otherwise,
    or with ``search=True``, by an IK search (:func:`solve_targets_ik`).

    Args:
        scenario: the scenario.
        scene: its built scene.
        phase: the phase number.
        search: ignore the stored postures and search.
        seed: seed of the IK restarts.
        restarts: random restarts of the search after q0.
    """
    targets = targets_by_phase(scenario).get(phase, [])
    if not targets:
        return [f"phase {phase}: no targets"]
    names = ", ".join(cut_name(t.name) for t in targets)
    q0 = np.asarray(scenario.q0, float)
    stored = None if search else phase_posture(scenario, phase, scene.plant)
    if stored is not None:
        problems = posture_problems(scene, targets, stored, q0)
        return [f"phase {phase} ({names}): stored q_ik invalid: {p}" for p in problems]
    if solve_targets_ik(scene, targets, q0, seed=seed, restarts=restarts) is None:
        return [f"phase {phase} ({names}): no collision-free IK solution found"]
    return []


def check_scenario(
    scenario: Scenario,
    *,
    ik: bool = True,
    search: bool = False,
    phases: list[int] | None = None,
    scene: YumiScene | None = None,
    restarts: int = IK_RESTARTS,
) -> list[str]:
    """Run every validity check on a scenario (see the module docstring).

    Args:
        scenario: the scenario.
        ik: check reachability (stored ``q_ik`` postures are verified in
            milliseconds; phases without them need an IK search, 0.02-5 s each).
        search: search IK solutions even where ``q_ik`` is stored.
        phases: the phases whose reachability to check (default: all).
        scene: a prebuilt scene for ``scenario`` (built if omitted).
        restarts: random restarts of each IK search after q0.

    Returns:
        The problems found, one message each; empty when the scenario is valid.
    """
    try:
        validate_scenario(scenario)
    except ScenarioError as e:
        return [str(e)]
    problems = []
    top = table_top_z(scenario)
    for k, cyl in enumerate(scenario.obstacles):
        bottom = cyl.p_WC[2] - cyl.length / 2
        if abs(bottom - top) > 1e-6:
            problems.append(
                f"obstacles[{k}] ({cut_name(cyl.name)}): bottom z = {bottom:.4f} is not on the"
                f" table top z = {top:.4f}"
            )
    if scene is None:
        scene = build_yumi_scene(scenario)
    problems += check_q0(scenario, scene)
    for k in range(len(scenario.targets)):
        problems += check_target_placement(scenario, k)
    if ik:
        all_phases = list(targets_by_phase(scenario))
        for phase in all_phases if phases is None else phases:
            problems += check_phase_reachable(
                scenario, scene, phase, search=search, restarts=restarts
            )
    return problems
