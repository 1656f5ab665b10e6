"""State fuzzing of the YuMi RMPflow controller: finite, bounded ``q̈`` on 10⁴ hostile states.

The controller is the demo's (``build_yumi_rmpflow`` for phase 0 of
``sims/scenarios/demo.yaml``: a pose target for the right arm, a position target for
the left, collision avoidance of 44 control points against the table and 3 cylinders,
joint limits, posture, damping). Its ``desired_acceleration`` is evaluated on
:data:`NUM_STATES` states drawn (seeded) from five families:

* ``inside_limits``: ``q`` uniform within the joint limits;
* ``at_limits``: every joint at its lower or upper limit exactly, or uniform;
* ``beyond_limits``: joints up to 0.5 rad past a limit;
* ``at_obstacle``: one control point exactly on an obstacle's surface (``s = 0``): an
  obstacle (chosen among the table and the cylinders) is moved there through the
  controller's ``obstacle_poses`` input;
* ``inside_obstacle``: one control point inside an obstacle (``s < 0``, down to the
  obstacle's centre), the same way;

each with velocities uniform in ±10 rad/s, a quarter of them at exactly ±10 rad/s on
every joint. The test asserts that every ``q̈`` is finite and that
``max |q̈_i| <= QDD_BOUND`` (derived below); it also checks that the families hold what
they claim. Run time ~15 s (1-1.5 ms per evaluation on a loaded 2-core machine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.runner import (
    default_scenario_path,
    target_pose,
)
from rmp_drake.yumi.controller import (
    YumiRmpParams,
    build_yumi_rmpflow,
)
from rmp_drake.yumi.model import add_yumi_with_scene

#: Number of fuzzed states (issue 12: at least 10⁴), split evenly over the five families.
NUM_STATES = 10_000
#: Largest joint speed of the fuzzed states (rad/s).
MAX_SPEED = 10.0
#: How far past a joint limit ``beyond_limits`` goes (rad).
BEYOND = 0.5

# The bound on |q̈| and its factors (YumiRmpParams defaults; the collision leaf is
# CollisionRmp, docs/math.md §5.6, whose force is bounded for bounded s and ṡ).
_PARAMS = YumiRmpParams()
#: Smallest eigenvalue of the root metric: joint limits ``λ_JL a`` (``a >= 1``,
#: ``Ξ_A >= 0``), posture ``λ_C I`` and damping ``w_d I`` are on every joint, and every
#: other pullback ``JᵀMJ`` is PSD: 0.1 + 0.1 + 0.01 = 0.21.
ROOT_METRIC_MIN = _PARAMS.joint_limit_lam + _PARAMS.posture_lam + _PARAMS.damping_weight
#: Largest ``|∂s/∂q|``: ``|∇φ| = 1`` and each of an arm's 7 joints moves a point at most
#: its distance from the joint axis, under 1 m (the reach bound of
#: ``preflight.arm_reach`` is 0.81 m, the fingertips 2 cm beyond): ``sqrt(7) · 1 m``.
DISTANCE_GRADIENT_MAX = np.sqrt(7.0)
#: Largest ``|ṡ|`` of the fuzzed states: ``|∂s/∂q| · |q̇|`` with ``|q̇_i| ≤ 10``.
RATE_MAX = DISTANCE_GRADIENT_MAX * np.sqrt(7.0) * MAX_SPEED
#: Deepest fuzzed penetration (m): a cylinder wall up to its radius plus the sphere's
#: radius inside the sphere (≤ 0.05 + 0.0625), or the table top up to its thickness
#: plus the radius above the sphere's bottom (≤ 0.05 + 0.0625).
DEPTH_MAX = 0.1125
#: Largest collision-leaf force per (control point, obstacle) pair for ``s ≥ −DEPTH_MAX``
#: and ``|ṡ| ≤ RATE_MAX`` (docs/math.md §5.6): ``εα w (1 − s/r_w) + k_d m |ṡ| + ½ u |w′| ṡ²``
#: with ``w ≤ κ (1 + |w₁| DEPTH_MAX)``, ``m ≤ w (1 + 1/e)``, ``|w′| ≤ κ |w₁|``.
_W1 = 2.0 / _PARAMS.collision_r_w + 1.0 / _PARAMS.collision_ell
_W_MAX = _PARAMS.collision_kappa * (1.0 + _W1 * DEPTH_MAX)
COLLISION_FORCE_MAX = (
    _PARAMS.collision_epsilon
    * _PARAMS.collision_alpha
    * _W_MAX
    * (1.0 + DEPTH_MAX / _PARAMS.collision_r_w)
    + _PARAMS.collision_damping * _W_MAX * (1.0 + 1.0 / np.e) * RATE_MAX
    + 0.5 * _PARAMS.collision_kappa * _W1 * RATE_MAX**2
)
#: Distance leaves of the demo tree: 44 control points x 4 scene obstacles, and the
#: self-collision RMPs' 120 point-torso and 22 x 22 arm-against-arm distances.
NUM_PAIRS = 44 * 4 + 120 + 22 * 22
#: Bound asserted on every ``|q̈_i|`` (rad/s²): every pair pushing with
#: ``COLLISION_FORCE_MAX`` through the largest gradient, resolved through the smallest
#: root metric, ``|q̈| <= |f|/λ_min <= NUM_PAIRS · F · |∂s/∂q| / λ_min ≈ 1.6e11``. The
#: other leaves are small next to it (at ±10 rad/s, ``|J̇q̇| <= (Σ|q̇|)² · 1 m ≈ 5e3``,
#: weighted by bounded metrics). It is a bound for every state of the fuzzed families
#: (the leaf's force no longer grows like 1/s near contact, so no family can exceed it);
#: measured on the seeded states: max 4.4e5, in the inside-obstacle family; a defect (a
#: singular resolve, an unbounded force, overflow) gives far more, or non-finite values.
QDD_BOUND = NUM_PAIRS * COLLISION_FORCE_MAX * DISTANCE_GRADIENT_MAX / ROOT_METRIC_MIN


@dataclass
class Fuzzed:
    """Fuzzed states: ``x`` (N, 28), obstacle poses per state, and each state's family."""

    x: np.ndarray
    poses: list[list[RigidTransform]]
    family: np.ndarray


FAMILIES = ("inside_limits", "at_limits", "beyond_limits", "at_obstacle", "inside_obstacle")


def build_controller():
    """The demo's phase-0 controller: ``(plant, task_maps, diagram, context)``, goals fixed."""
    scenario = load_scenario(default_scenario_path())
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    targets = targets_by_phase(scenario)[0]
    q0 = np.asarray(scenario.q0, dtype=float)
    rmp, diagram = build_yumi_rmpflow(plant, scene_graph, targets, q0, YumiRmpParams(), builder)
    context = diagram.CreateDefaultContext()
    for target in targets:
        if target.rpy_WT:
            diagram.GetInputPort(f"X_WT_{target.arm}").FixValue(context, target_pose(target))
        else:
            diagram.GetInputPort(f"p_WT_{target.arm}").FixValue(
                context, np.asarray(target.p_WT, dtype=float)
            )
    return plant, rmp.task_maps, diagram, context


@pytest.fixture(scope="module")
def controller():
    return build_controller()


def _obstacle_geometry(task_maps):
    """Per obstacle: ``("box", half-height)`` or ``("cylinder", radius, half-length)``."""
    out = []
    for obstacle in task_maps.obstacles:
        shape = obstacle.shape
        if type(shape).__name__ == "Box":
            out.append(("box", shape.height() / 2))
        else:
            out.append(("cylinder", shape.radius(), shape.length() / 2))
    return out


def fuzz_states(plant, task_maps, n: int, seed: int = 12) -> Fuzzed:
    """Draws ``n`` states of the five families (module docstring), deterministically."""
    rng = np.random.default_rng(seed)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    nq = lo.size
    defaults = [o.X_WO for o in task_maps.obstacles]
    geometry = _obstacle_geometry(task_maps)
    radii = np.array([p.radius for p in task_maps.control_points])
    context = plant.CreateDefaultContext()
    xs, poses, families = [], [], []
    for i in range(n):
        family = i % len(FAMILIES)
        q = rng.uniform(lo, hi)
        if family == 1:
            pick = rng.integers(0, 3, nq)  # 0: uniform, 1: lower limit, 2: upper limit
            q = np.where(pick == 1, lo, np.where(pick == 2, hi, q))
        elif family == 2:
            past = rng.uniform(0, BEYOND, nq)
            pick = rng.integers(0, 3, nq)
            q = np.where(pick == 1, lo - past, np.where(pick == 2, hi + past, q))
        if rng.random() < 0.25:
            v = MAX_SPEED * rng.choice([-1.0, 1.0], nq)
        else:
            v = rng.uniform(-MAX_SPEED, MAX_SPEED, nq)
        X = list(defaults)
        if family >= 3:
            plant.SetPositions(context, q)
            p_WC = task_maps.compute(context)["point"].y.reshape(-1, 3)
            c = rng.integers(len(p_WC))
            o = rng.integers(len(geometry))
            p, r = p_WC[c], radii[c]
            kind = geometry[o]
            if kind[0] == "box":  # the table: its top face at s below the sphere's bottom
                depth = 0.0 if family == 3 else rng.uniform(0, 2 * kind[1] + r)
                top = p[2] - r + depth
                X[o] = RigidTransform([p[0], p[1], top - kind[1]])
            else:  # a cylinder beside the point, its wall at s from the sphere
                radius = kind[1]
                gap = 0.0 if family == 3 else -rng.uniform(0, radius + r)
                angle = rng.uniform(0, 2 * np.pi)
                offset = (radius + r + gap) * np.array([np.cos(angle), np.sin(angle), 0.0])
                X[o] = RigidTransform(p + offset + [0, 0, rng.uniform(-0.5, 0.5) * kind[2]])
        xs.append(np.concatenate([q, v]))
        poses.append(X)
        families.append(family)
    return Fuzzed(np.array(xs), poses, np.array(families))


def _min_distances(plant, task_maps, fuzzed: Fuzzed, which: np.ndarray) -> np.ndarray:
    """The smallest control-point clearance ``s`` (m) of the states ``which`` (indices)."""
    context = plant.CreateDefaultContext()
    nq = plant.num_positions()
    out = []
    for i in which:
        plant.SetPositions(context, fuzzed.x[i, :nq])
        out.append(task_maps.compute(context, fuzzed.poses[i])["distance"].y.min())
    return np.array(out)


def test_fuzzed_states_give_finite_bounded_qdd(controller):
    plant, task_maps, diagram, context = controller
    fuzzed = fuzz_states(plant, task_maps, NUM_STATES)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    nq = lo.size

    # The tree the bound was derived for, and the families hold what they claim.
    leaves = sum(
        group.indices.size
        for kind in ("collision", "self_collision")
        for group in diagram.GetSubsystemByName(kind).groups
    )
    assert leaves == NUM_PAIRS
    q = fuzzed.x[:, :nq]
    assert len(fuzzed.x) >= 10_000
    assert np.all(np.abs(fuzzed.x[:, nq:]) <= MAX_SPEED)
    assert np.mean(np.all(np.abs(fuzzed.x[:, nq:]) == MAX_SPEED, axis=1)) > 0.2
    at_limit = (q == lo) | (q == hi)
    assert at_limit[fuzzed.family == 1].sum() > 0.5 * nq * (fuzzed.family == 1).sum()
    beyond = (q < lo) | (q > hi)
    assert beyond[fuzzed.family == 2].sum() > 0.5 * nq * (fuzzed.family == 2).sum()
    on = _min_distances(plant, task_maps, fuzzed, np.flatnonzero(fuzzed.family == 3))
    inside = _min_distances(plant, task_maps, fuzzed, np.flatnonzero(fuzzed.family == 4))
    # On the surface: s = 0 up to rounding (the poses are built from the same numbers).
    assert np.all(on <= 1e-9)
    assert np.all(inside < 0) and np.mean(inside < -0.01) > 0.5

    state = diagram.GetInputPort("state")
    obstacle_poses = diagram.GetInputPort("obstacle_poses")
    qdd_port = diagram.GetOutputPort("desired_acceleration")
    worst = np.zeros(NUM_STATES)
    for i, (x, X) in enumerate(zip(fuzzed.x, fuzzed.poses, strict=True)):
        state.FixValue(context, x)
        obstacle_poses.FixValue(context, X)
        qdd = qdd_port.Eval(context)
        assert np.all(np.isfinite(qdd)), (FAMILIES[fuzzed.family[i]], x)
        worst[i] = np.abs(qdd).max()
    summary = ", ".join(
        f"{name} {worst[fuzzed.family == k].max():.3g}" for k, name in enumerate(FAMILIES)
    )
    print(
        f"\n{NUM_STATES} states; max |q̈| = {worst.max():.3g} rad/s²"
        f" (bound {QDD_BOUND:.0e}); per family: {summary}"
    )
    i = int(worst.argmax())
    assert worst.max() <= QDD_BOUND, (FAMILIES[fuzzed.family[i]], fuzzed.x[i], worst[i])
