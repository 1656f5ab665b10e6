"""The ``drake_diffik`` controller: Drake's DifferentialInverseKinematicsSystem on the YuMi,
driven by the benchmark at its control period, and its bad inputs."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rmp_drake.benchmark.trial import (
    TrialSpec,
    build_controller,
    run_trial,
    scenario_hash,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.yumi.diffik import (
    DiffIkParams,
    build_yumi_diffik,
    solver_output_silenced,
)
from rmp_drake.yumi.model import tcp_frame_name

ROOT = Path(__file__).resolve().parents[1]
ENV = ROOT / "sims" / "scenarios" / "env_small_0.yaml"
DEMO = ROOT / "sims" / "scenarios" / "demo.yaml"


def _spec(trial: int) -> TrialSpec:
    return TrialSpec("drake_diffik", ENV.stem, str(ENV), trial, scenario_hash(ENV))


def _velocity(diagram, q: np.ndarray, goals: dict) -> np.ndarray:
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("state").FixValue(context, np.concatenate([q, np.zeros_like(q)]))
    for port, value in goals.items():
        diagram.GetInputPort(port).FixValue(context, value)
    with solver_output_silenced():
        return np.array(diagram.GetOutputPort("commanded_velocity").Eval(context))


def test_controller_builds_and_commands_a_finite_velocity_toward_the_target():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    target = targets[0]
    plant, diagram = build_controller("drake_diffik", scenario, targets)
    assert diagram.HasInputPort(f"p_WT_{target.arm}")
    q0 = np.asarray(scenario.q0, dtype=float)
    v = _velocity(diagram, q0, {f"p_WT_{target.arm}": np.asarray(target.p_WT)})
    assert v.shape == (14,) and np.all(np.isfinite(v))
    # The TCP's commanded velocity points at the target (the tracking cost, no
    # constraint active at q0: 4 cm of clearance there).
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    tcp = plant.GetFrameByName(tcp_frame_name(target.arm))
    from pydrake.multibody.tree import JacobianWrtVariable

    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, tcp, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    # No constraint is active at q0 (4 cm of clearance, joints far from their limits)
    # and the arm has 7 joints for 3 tracked axes: the TCP moves exactly at the desired
    # velocity, V_d = K_VX (p_WT − p_WTCP) / Δt with each component clamped.
    p = DiffIkParams()
    h = scenario.controller.control_period
    error = np.asarray(target.p_WT) - tcp.CalcPoseInWorld(context).translation()
    V_d = np.clip(p.k_vx * error / h, -p.max_tcp_speed, p.max_tcp_speed)
    # OSQP's solution is within 5e-5 m/s of it on env_small_0's targets 0-5.
    np.testing.assert_allclose(J @ v, V_d, rtol=0, atol=1e-3 * p.max_tcp_speed)
    # Every joint within its speed limit (the velocity-limit constraint).
    assert np.all(np.abs(v) <= plant.GetVelocityUpperLimits() * (1 + 1e-6))


def test_quick_trial_runs_the_velocity_drive_and_approaches_the_target():
    steps = 60
    result = run_trial(_spec(0), max_steps=steps)
    assert result.steps == steps and not result.diverged and result.error == ""
    assert np.all(np.isfinite(result.q_final))
    assert not result.collision and result.min_distance > 0
    assert result.max_speed_ratio <= 1 + 1e-6
    assert result.max_limit_excess < 0
    scenario = load_scenario(ENV)
    target = targets_by_phase(scenario)[0][0]
    # Moved toward the target: 60 steps at up to 0.5 m/s per axis cover ≥ 5 cm.
    plant, diagram = build_controller("drake_diffik", scenario, [target])
    context = plant.CreateDefaultContext()
    tcp = plant.GetFrameByName(tcp_frame_name(target.arm))
    plant.SetPositions(context, np.asarray(scenario.q0))
    d0 = np.linalg.norm(tcp.CalcPoseInWorld(context).translation() - target.p_WT)
    assert result.final_distance < d0 - 0.05
    # The drive holds the commanded velocity for the period: q⁺ = q + h v(q).
    h = scenario.controller.control_period
    q = np.asarray(scenario.q0, dtype=float)
    for _ in range(steps):
        q = q + h * _velocity(diagram, q, {f"p_WT_{target.arm}": np.asarray(target.p_WT)})
    np.testing.assert_allclose(result.q_final, q, rtol=0, atol=1e-9)  # the same QPs


def test_pose_targets_of_both_arms_build_one_controller():
    scenario = load_scenario(DEMO)
    targets = targets_by_phase(scenario)[0]  # right pose target, left position target
    _, diagram = build_yumi_diffik(scenario, targets)
    ports = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    assert ports == {"state", "X_WT_right", "p_WT_left"}
    assert diagram.GetOutputPort("commanded_velocity").size() == 14


def test_an_unknown_frame_is_named_with_the_valid_ones():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    arm = targets[0].arm
    with pytest.raises(ValueError, match=r"unknown frame 'gripper_x_tcp'.*gripper_r_tcp"):
        build_yumi_diffik(scenario, targets, frames={arm: "gripper_x_tcp"})


def test_a_frame_for_an_arm_without_a_target_is_refused():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    other = "left" if targets[0].arm == "right" else "right"
    with pytest.raises(ValueError, match=f"arms without a target: \\['{other}'\\]"):
        build_yumi_diffik(scenario, targets, frames={other: tcp_frame_name(other)})


def test_a_non_finite_goal_is_named_not_passed_to_the_qp():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    arm = targets[0].arm
    _, diagram = build_yumi_diffik(scenario, targets)
    with pytest.raises(RuntimeError, match=f"goal input p_WT_{arm} is not finite"):
        _velocity(diagram, np.asarray(scenario.q0), {f"p_WT_{arm}": np.array([0.5, np.nan, 0.2])})


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("safety_distance", math.nan, "safety_distance = nan: expected a finite number"),
        ("k_vx", 0.0, "k_vx = 0.0: must be > 0"),
        ("max_tcp_speed", -1.0, "max_tcp_speed = -1.0: must be > 0"),
        ("posture_gain", -1.0, "posture_gain = -1.0: must be ≥ 0"),
        ("influence_distance", 0.001, "influence_distance = 0.001 must exceed"),
        ("joint_influence_margin", 0.0, "joint_influence_margin = 0.0 must exceed"),
    ],
)
def test_a_bad_parameter_is_named(field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(DiffIkParams(), **{field: value})


def test_other_bad_inputs_give_clear_errors():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    with pytest.raises(TypeError, match="DiffIkParams, got YumiRmpParams"):
        from rmp_drake.yumi.controller import YumiRmpParams

        build_yumi_diffik(scenario, targets, YumiRmpParams())
    with pytest.raises(ValueError, match="no target"):
        build_yumi_diffik(scenario, [])
    stepped = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, control_period=0.0)
    )
    with pytest.raises(ValueError, match="control_period = 0.0"):
        build_yumi_diffik(stepped, targets)


def test_solver_output_is_silenced_and_the_rest_kept():
    """OSQP prints at every unconstrained solve (C printf on fd 1); inside the block it
    is dropped, and what is printed before and after still appears."""
    code = f"""
import numpy as np
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.yumi.diffik import build_yumi_diffik, solver_output_silenced
scenario = load_scenario({str(ENV)!r})
target = targets_by_phase(scenario)[0][0]
_, diagram = build_yumi_diffik(scenario, [target])
context = diagram.CreateDefaultContext()
q0 = np.asarray(scenario.q0)
diagram.GetInputPort("state").FixValue(context, np.concatenate([q0, 0 * q0]))
diagram.GetInputPort("p_WT_" + target.arm).FixValue(context, np.asarray(target.p_WT))
port = diagram.GetOutputPort("commanded_velocity")
print("before", flush=True)
with solver_output_silenced():
    port.Eval(context)
print("after", flush=True)
diagram.GetInputPort("state").FixValue(context, np.concatenate([q0 + 1e-3, 0 * q0]))
port.Eval(context)  # outside the block: OSQP's line shows
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout
    lines = [line for line in out.splitlines() if line]
    assert lines[0] == "before" and lines[1] == "after", out
    assert sum("Polishing not needed" in line for line in lines) == 1, out
