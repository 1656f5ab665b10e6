"""Every script in sims/examples runs, and does what its docstring says."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "sims" / "examples"


def load(name: str):
    """The example ``sims/examples/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


def test_every_example_has_a_test():
    tested = {"arm_reach", "particle_2d", "appendix_c"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_arm_reach_reaches_the_pose_around_the_obstacle(capsys):
    """The README snippet, completed, on an arm built from primitives: with the builder's
    defaults the tool reaches the target pose (1 cm, 2°) in 5 s without touching the
    sphere placed on its way (clearance > 0)."""
    example = load("arm_reach")
    result = example.main(["--duration", "5"])
    assert result.position_error < 0.01
    assert result.angle_error < np.radians(2.0)
    assert 0.0 < result.min_clearance < 0.05  # the obstacle is on the way, and avoided
    assert "tool position error" in capsys.readouterr().out


def test_particle_2d_reaches_the_goal_without_touching_the_circle(capsys):
    example = load("particle_2d")
    result = example.main([])
    assert result.goal_distance < 1e-3
    assert result.min_clearance > 0.0
    assert np.all(np.isfinite(result.q))
    assert "distance to the goal" in capsys.readouterr().out


def test_appendix_c_example_matches_drake(capsys):
    example = load("appendix_c")
    worst = example.main(["--states", "3"])
    assert set(worst) == {"mass_matrix", "bias", "gravity", "acceleration"}
    # Same sums of products rounded differently; the acceleration through a solve with H.
    assert max(worst.values()) < 1e-10, worst
    assert "mass_matrix" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["arm_reach", "particle_2d", "appendix_c"])
def test_examples_do_not_import_the_tests(name):
    source = (EXAMPLES / f"{name}.py").read_text()
    assert "drake_models" not in source and "tests" not in source.split('"""', 2)[2]
