"""The run report's ``collision:`` line is the run's own verdict, for every kind of obstacle.

Each test puts one kind of obstacle around the YuMi's right hand at ``q0`` (a static
cylinder, a moving sphere, a cylinder seen only through the cameras), runs a few control
steps (the pre-run checks, which would refuse these scenes, are not run: this is what
``--force`` runs), and asserts that the run records a collision, that the printed report
says ``collision: YES`` (never ``collision: none``), and that the report's verdict is
``DemoResult.collision_free``, the value the command's exit code is computed from.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import MovingSphere, Scenario
from rmp_drake.simulation.runner import print_report, run_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios"
#: A point inside the right hand's fingers at q0 (the shipped ready posture): a sphere of
#: 5 cm there penetrates the finger geometry by ~37 mm (measured by the pre-run check).
HAND = [0.35, -0.2, 0.3]


def _short(scenario: Scenario) -> Scenario:
    """The scenario's first phase, 0.04 s long (10 control steps of 4 ms)."""
    scenario = copy.deepcopy(scenario)
    first = min(t.phase for t in scenario.targets)
    scenario.targets = [t for t in scenario.targets if t.phase == first]
    scenario.duration = 0.04
    return scenario


def _static(scenario: Scenario) -> Scenario:
    scenario.obstacles[0].p_WC = list(HAND)
    scenario.obstacles[0].length = 0.1
    return scenario


def _moving(scenario: Scenario) -> Scenario:
    scenario.moving_obstacles = [
        MovingSphere("ball", 0.05, "line", list(HAND), [HAND[0], 0.5, HAND[2]], 4.0)
    ]
    return scenario


KINDS = {
    "static": lambda: _static(_short(load_scenario(SCENARIOS / "demo.yaml"))),
    "moving": lambda: _moving(_short(load_scenario(SCENARIOS / "moving_obstacle.yaml"))),
    "perceived": lambda: _static(_short(load_scenario(SCENARIOS / "perception.yaml"))),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_an_obstacle_around_the_hand_is_reported_as_a_collision(kind, tmp_path, capsys):
    scenario = KINDS[kind]()
    if kind == "perceived":  # the controller is given no obstacle: it sees the cylinder
        assert scenario.perception is not None
    result = run_scenario(scenario, tmp_path, quiet=True, plots=False, html=False)
    assert not result.collision_free
    assert np.min(result.min_distance) < 0.0  # the hand is inside it at t = 0
    capsys.readouterr()
    print_report(result, scenario)
    report = capsys.readouterr().out.splitlines()
    collision = [line for line in report if line.startswith("collision:")]
    assert collision == ["collision: YES"], report


def test_the_moving_sphere_distance_is_in_the_report(tmp_path, capsys):
    """The moving sphere's measured minimum is printed, and counted as a collision."""
    scenario = KINDS["moving"]()
    result = run_scenario(scenario, tmp_path, quiet=True, plots=False, html=False)
    # The static obstacles alone are clear: only the sphere's distance makes it a collision.
    assert result.clearance.collision_free
    assert result.moving_clearance is not None and result.moving_clearance.min() < 0.0
    capsys.readouterr()
    print_report(result, scenario)
    out = capsys.readouterr().out
    (line,) = [x for x in out.splitlines() if x.strip().startswith("robot–moving")]
    assert f"{1000 * result.moving_clearance.min():.2f} mm" in line
    assert "COLLISION with a moving sphere" in out
