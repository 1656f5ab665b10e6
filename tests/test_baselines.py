"""The operational-space baselines (docs/math.md §6): PF-basic and PF-nonlinear as RMP trees."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.simulation.runner import (
    run_scenario,
    target_pose,
)
from rmp_drake.yumi.baselines import (
    KINDS,
    SCALINGS,
    PotentialFieldObstacleRmp,
    build_baseline,
)
from rmp_drake.yumi.model import add_yumi_with_scene

SCENARIO = "sims/scenarios/demo.yaml"


def cylinder_leaf(nonlinear: bool, K: int = 3) -> PotentialFieldObstacleRmp:
    # A vertical cylinder of radius 0.1 at the origin; K control points of radius 0.02.
    return PotentialFieldObstacleRmp(
        [(Cylinder(0.1, 1.0), RigidTransform())],
        np.full(K, 0.02),
        influence_radius=0.2,
        weight=2.0,
        nonlinear=nonlinear,
    )


@pytest.mark.parametrize("nonlinear", [False, True])
def test_pf_obstacle_metric_is_isotropic_and_force_points_away(nonlinear):
    leaf = cylinder_leaf(nonlinear)
    # s = ρ − 0.1 − 0.02: inside r_w for the first two points, beyond for the third.
    x = np.array([[0.15, 0.0, 0.0], [0.0, 0.25, 0.1], [0.6, 0.0, 0.0]])
    xd = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    rmp = leaf(x, xd)
    for k in range(3):
        w = rmp.M[k, 0, 0]
        assert np.array_equal(rmp.M[k], w * np.eye(3))
    assert rmp.M[0, 0, 0] > 0 and rmp.M[1, 0, 0] > 0
    assert np.array_equal(rmp.M[2], np.zeros((3, 3))) and np.array_equal(rmp.f[2], np.zeros(3))
    # Forces point away from the axis (radially outward), faster approach → larger.
    assert rmp.f[0, 0] > 0 and abs(rmp.f[0, 1]) < 1e-12
    assert rmp.f[1, 1] > 0 and abs(rmp.f[1, 0]) < 1e-12
    if not nonlinear:
        assert rmp.M[0, 0, 0] == 2.0  # PF-basic: the constant weight w_max


def test_pf_nonlinear_weight_grows_toward_contact_and_stays_finite():
    leaf = cylinder_leaf(True, K=6)
    rho = np.array([0.3, 0.2, 0.15, 0.125, 0.12, 0.05])  # the last two in contact
    x = np.stack([rho, np.zeros(6), np.zeros(6)], axis=1)
    w = leaf(x, np.zeros_like(x)).M[:, 0, 0]
    assert np.all(np.isfinite(w))
    assert np.all(np.diff(w) >= 0)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(influence_radius=0.0), "influence_radius"),
        (dict(weight=-1.0), "weight"),
        (dict(repulsion=-1.0), "repulsion"),
    ],
)
def test_pf_obstacle_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PotentialFieldObstacleRmp([(Cylinder(0.1, 1.0), RigidTransform())], [0.02], **kwargs)


@pytest.fixture(scope="module")
def yumi():
    scenario = load_scenario(SCENARIO)
    plant, scene_graph = add_yumi_with_scene(DiagramBuilder(), scenario, plant_in_diagram=False)
    return scenario, plant, scene_graph


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scaling", list(SCALINGS))
def test_every_baseline_builds_and_gives_a_finite_acceleration(yumi, kind, scaling):
    scenario, plant, scene_graph = yumi
    targets = targets_by_phase(scenario)[0]
    _, controller = build_baseline(
        kind, scaling, plant, scene_graph, targets, np.asarray(scenario.q0)
    )
    context = controller.CreateDefaultContext()
    controller.GetInputPort("state").FixValue(context, np.r_[scenario.q0, np.zeros(14)])
    for t in targets:
        port = f"X_WT_{t.arm}" if t.rpy_WT else f"p_WT_{t.arm}"
        controller.GetInputPort(port).FixValue(
            context, target_pose(t) if t.rpy_WT else np.asarray(t.p_WT)
        )
    qdd = controller.GetOutputPort("desired_acceleration").Eval(context)
    assert qdd.shape == (14,) and np.all(np.isfinite(qdd)) and np.abs(qdd).max() > 0


def test_unknown_kind_and_scaling_list_valid_ones(yumi):
    scenario, plant, scene_graph = yumi
    with pytest.raises(ValueError, match="pf_basic"):
        build_baseline("pf_magic", "none", plant, scene_graph, [], np.asarray(scenario.q0))
    with pytest.raises(ValueError, match="high"):
        build_baseline("pf_basic", "huge", plant, scene_graph, [], np.asarray(scenario.q0))


def test_sim_runs_the_controller_chosen_in_the_scenario():
    """`run_scenario` honours controller.kind: a short PF-basic run moves toward the target."""
    scenario = load_scenario(SCENARIO)
    scenario.controller.kind = "pf_basic"
    scenario.controller.scaling = "med"
    scenario.targets = [t for t in scenario.targets if t.name == "left_reach"]
    scenario.duration = 0.5
    result = run_scenario(scenario, "out/test_baseline", quiet=True, plots=False, html=False)
    errors = result.errors["left_reach"][:, 0]
    assert errors[-1] < 0.8 * errors[0]
