"""The Appendix E benchmark (``rmp-drake bench``): the quick run, resume after a kill,
Ray, the trial drive, the collision checker, the results store and bad input."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from numerics import assert_equal_to_rounding
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import rmp_drake.benchmark.run as bench
from rmp_drake.benchmark.collision import ExactCollisionChecker
from rmp_drake.benchmark.run import (
    QUICK,
    parse_targets,
)
from rmp_drake.benchmark.store import (
    ResultsStore,
    StoreError,
    read_trials_csv,
)
from rmp_drake.benchmark.trial import (
    CONTROLLERS,
    RESULT_FIELDS,
    TrialSpec,
    build_controller,
    run_trial,
    scenario_hash,
)
from rmp_drake.cli import main
from rmp_drake.evaluation.clearance import OBSTACLE_CATEGORY
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import targets_by_phase
from rmp_drake.systems.drive import add_kinematic_drive
from rmp_drake.yumi.controller import build_yumi_rmpflow
from rmp_drake.yumi.model import add_yumi_with_scene

ROOT = Path(__file__).resolve().parents[1]
ENV = ROOT / "sims" / "scenarios" / "env_small_0.yaml"


def _spec(controller: str, trial: int, path: Path = ENV) -> TrialSpec:
    return TrialSpec(controller, path.stem, str(path), trial, scenario_hash(path))


# ----------------------------------------------------------------------------
# The quick run (CI): RMPflow collision-free, outputs written, summary = CSV.


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench_quick")
    code = main(["bench", "--quick", "--quiet", "--out", str(out)])
    return out, code


def test_quick_run_writes_every_output_and_rmpflow_does_not_collide(quick_run):
    out, code = quick_run
    assert code == 0  # 1 would mean an RMPflow trial collided
    for name in ("trials.csv", "run.json", "summary.md", "summary.json", "fig4.png"):
        assert (out / name).stat().st_size > 0, name
    from PIL import Image

    with Image.open(out / "fig4.png") as image:
        assert image.format == "PNG" and image.size[0] > 1000
    with open(out / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    expected = len(QUICK["envs"]) * len(parse_targets(QUICK["targets"])) * 3
    assert len(rows) == expected == 18
    assert {r["controller"] for r in rows} == set(QUICK["controllers"])
    assert {r["env"] for r in rows} == set(QUICK["envs"])
    rmp = [r for r in rows if r["controller"] == "rmpflow"]
    assert rmp and all(r["collision"] == "false" for r in rmp)
    assert all(float(r["min_distance"]) > 0 for r in rmp)


def test_quick_summary_is_recomputed_from_the_csv(quick_run):
    """Every number of summary.json follows from trials.csv (read here with csv alone)."""
    out = quick_run[0]
    with open(out / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    summary = json.loads((out / "summary.json").read_text())["controllers"]
    markdown = (out / "summary.md").read_text()
    assert list(summary) == [c for c in CONTROLLERS if c in QUICK["controllers"]]
    for name, stats in summary.items():
        mine = [r for r in rows if r["controller"] == name]
        colliding = [r for r in mine if r["collision"] == "true"]
        columns = {
            "time_to_goal": [float(r["time_to_goal"]) for r in mine],
            "path_length": [float(r["path_length"]) for r in mine],
            "goal_distance": [float(r["goal_distance"]) for r in mine],
            "collision_intensity": [float(r["collision_fraction"]) for r in colliding],
            "collision_failure": [float(r["collision"] == "true") for r in mine],
        }
        for measure, values in columns.items():
            n = len(values)
            mean = sum(values) / n if n else 0.0
            std = math.sqrt(sum((v - mean) ** 2 for v in values) / n) if n else 0.0
            assert stats[measure]["n"] == n
            # Rounding only: the two computations sum the same doubles in other orders.
            assert stats[measure]["mean"] == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert stats[measure]["std"] == pytest.approx(std, rel=1e-9, abs=1e-12)
        assert stats["trials"] == len(mine)
        assert stats["reached"] == sum(r["reached"] == "true" for r in mine)
        assert stats["collisions"] == len(colliding)
        smallest = min(float(r["min_distance"]) for r in mine)
        assert stats["min_distance"] == smallest
        assert stats["self_collisions"] == sum(r["self_collision"] == "true" for r in mine)
        assert stats["min_self_distance"] == min(float(r["min_self_distance"]) for r in mine)
        row = f"| {stats['label']} | {len(mine)} | {stats['time_to_goal']['mean']:.2f} ± "
        assert row in markdown


def test_quick_run_is_resumed_without_running_anything(quick_run, capsys, monkeypatch):
    out = quick_run[0]
    before = (out / "trials.csv").read_bytes()
    # Nothing runs: no trial in this process, no pool of worker processes.
    started = []
    monkeypatch.setattr(bench, "run_trial", lambda spec: started.append(spec))
    monkeypatch.setattr(bench, "process_pool", lambda *a, **k: started.append(a))
    assert main(["bench", "--quick", "--quiet", "--out", str(out)]) == 0
    assert started == []
    assert "ran 0 trials" in capsys.readouterr().out
    assert (out / "trials.csv").read_bytes() == before


# ----------------------------------------------------------------------------
# Killing a run and re-running it finishes only the missing trials.


def test_killed_run_resumes_with_only_the_missing_trials(tmp_path):
    out = tmp_path / "bench"
    args = [
        sys.executable,
        "-m",
        "rmp_drake.cli",
        "bench",
        "--envs",
        "env_small_0",
        "--targets",
        "0-3",
        "--controllers",
        "rmpflow",
        "--workers",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    process = subprocess.Popen(args, cwd=ROOT, env=env, start_new_session=True)
    csv_path = out / "trials.csv"
    # Poll until 2 of the 4 trials are stored; the deadline only stops a hung run (a
    # trial takes seconds), it is not a claim about speed.
    deadline = time.monotonic() + 600
    done = 0
    while time.monotonic() < deadline and process.poll() is None:
        if csv_path.exists():
            done = len(csv_path.read_text().splitlines()) - 1
            if done >= 2:
                break
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)  # the run and anything it started
    process.wait()
    assert 2 <= done < 4, "the run must be killed halfway"
    kept = read_trials_csv(csv_path)
    # A kill during a write leaves a torn line: simulate one; it must be dropped.
    with open(csv_path, "a") as f:
        f.write("rmpflow,env_small_0,3,targ")
    result = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert f"ran {4 - len(kept)} trials" in result.stdout
    assert f"{len(kept)} already done" in result.stdout
    rows = read_trials_csv(csv_path)
    assert sorted(r.trial for r in rows) == [0, 1, 2, 3]
    assert rows[: len(kept)] == kept  # nothing finished was lost or rerun


# ----------------------------------------------------------------------------
# Ray gives the same results as the process pool.


def test_ray_executor_matches_the_process_pool(quick_run, tmp_path):
    pytest.importorskip("ray", reason="Ray not installed (optional extra: pip install .[cluster])")
    out = tmp_path / "ray"
    argv = ["bench", "--envs", "env_small_0", "env_large_0", "--targets", "0-1"]
    argv += ["--controllers", "rmpflow", "--quiet", "--executor", "ray", "--workers", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    ray_rows = {(r.env, r.trial): r for r in read_trials_csv(out / "trials.csv")}
    pool_rows = {
        (r.env, r.trial): r
        for r in read_trials_csv(quick_run[0] / "trials.csv")
        if r.controller == "rmpflow" and r.trial < 2
    }
    assert len(ray_rows) == len(pool_rows) == 4
    for key, row in ray_rows.items():
        a, b = row.as_row(), pool_rows[key].as_row()
        a.pop("cpu_time"), b.pop("cpu_time")
        # The same computation; between processes numpy's vectorized reductions may round
        # the last bit differently (memory alignment), so floats agree to rounding (seen:
        # 1e-15 relative after 1250 steps) and every discrete outcome exactly.
        for name in a:
            if isinstance(a[name], float) or name == "q_final":
                np.testing.assert_allclose(a[name], b[name], rtol=1e-9, atol=1e-12, err_msg=name)
            else:
                assert a[name] == b[name], (key, name)


# ----------------------------------------------------------------------------
# The trial's drive is the KinematicIntegrator's fixed-rate drive.


def test_lean_loop_equals_the_simulator_with_the_kinematic_drive():
    steps = 25
    result = run_trial(_spec("rmpflow", 0), max_steps=steps)
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    q0 = np.asarray(scenario.q0)
    _, controller = build_yumi_rmpflow(plant, scene_graph, targets, q0, None, builder)
    h = scenario.controller.control_period
    integrator = add_kinematic_drive(builder, plant, scene_graph, controller, h)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    integrator.set_state(integrator.GetMyContextFromRoot(context), q0)
    controller.GetInputPort(f"p_WT_{targets[0].arm}").FixValue(
        controller.GetMyContextFromRoot(context), np.asarray(targets[0].p_WT)
    )
    simulator.AdvanceTo(steps * h)  # updates at 0, h, ..., (steps − 1) h
    x = integrator.GetOutputPort("state").Eval(integrator.GetMyContextFromRoot(context))
    assert result.steps == steps
    # The same arithmetic in the same order: equal to rounding of the state update.
    np.testing.assert_allclose(result.q_final, x[:14], rtol=0, atol=1e-12)
    assert np.max(np.abs(x[:14] - q0)) > 1e-3  # it moved


def test_every_controller_builds_with_its_goal_port():
    scenario = load_scenario(ENV)
    targets = targets_by_phase(scenario)[0]
    for name in CONTROLLERS:
        _, diagram = build_controller(name, scenario, targets)
        assert diagram.HasInputPort(f"p_WT_{targets[0].arm}"), name
    with pytest.raises(ValueError, match="pf_basic_low"):
        build_controller("pf_basic_lo", scenario, targets)


# ----------------------------------------------------------------------------
# The collision checker: exact minima, no pair pruned that could be the closest.


def test_checker_gives_the_exact_minimum_over_every_pair():
    """The bench's minima are those of evaluating every unfiltered pair exactly (no pair
    the clearance checker prunes could have been closer), at contact and in collision."""
    scenario = load_scenario(ENV)
    checker = ExactCollisionChecker(scenario)
    plant = checker.scene.plant
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    rng = np.random.default_rng(3)
    q0 = np.asarray(scenario.q0)
    # From far away to deep penetration: random joint offsets of growing size around q0.
    qs = np.array([np.clip(q0 + rng.normal(0, s, 14), lo, hi) for s in np.linspace(0, 1.5, 200)])
    got = checker.clearances(qs)
    every = checker.clearance.pair_distances(qs)  # (N, P), no pruning
    category = np.array([p.category for p in checker.clearance.pairs])
    obstacle = category == OBSTACLE_CATEGORY
    assert obstacle.any() and (~obstacle).any()
    # The same exact formulas on the same pairs, vectorized over other batches (the
    # checker evaluates only the pairs it cannot prune): equal to a few ulps of the
    # distances (m); a pruned pair that was the closest would be off by millimetres.
    assert_equal_to_rounding(got.obstacle, every[:, obstacle].min(axis=1))
    assert_equal_to_rounding(got.robot, every[:, ~obstacle].min(axis=1))
    # The same call twice: the same bits.
    np.testing.assert_array_equal(checker.min_signed_distance(qs), got.obstacle)
    assert got.uncertified == 0
    # The sample covers clearance, contact and collision (counts of this seed).
    assert np.sum(got.obstacle < 0) >= 10 and np.sum(got.obstacle > 0.05) >= 10


# ----------------------------------------------------------------------------
# Held-out scenes: generated:SEED[:TARGETS].


def test_generated_envs_are_both_kinds_valid_and_read_back(tmp_path):
    from rmp_drake.benchmark.protocol import check_scenario
    from rmp_drake.benchmark.run import (
        BenchPlan,
        plan_benchmark,
        resolve_envs,
        save_generated,
    )

    envs, pending = resolve_envs(["generated:7:1"], tmp_path)
    assert [e.name for e in envs] == ["gen7_small", "gen7_large"]
    assert [len(e.scenario.obstacles) for e in envs] == [4, 2]
    assert len(pending) == 2 and not (tmp_path / "scenarios").exists()  # nothing written yet
    for env in envs:
        assert check_scenario(env.scenario) == [], env.name
        assert env.scenario.obstacles != load_scenario(ENV).obstacles
    plan = BenchPlan(["rmpflow"], envs, plan_benchmark(["rmpflow"], envs, None), pending)
    save_generated(plan)
    again, pending = resolve_envs(["generated:7:1"], tmp_path)  # read back, not regenerated
    assert pending == [] and [e.scenario for e in again] == [e.scenario for e in envs]
    assert {t.scene_hash for t in plan.trials} == {scenario_hash(e.path) for e in again}


# ----------------------------------------------------------------------------
# The store and bad input.


def _protocol():
    from rmp_drake.benchmark.run import protocol

    return protocol()


def test_store_refuses_another_protocol_and_a_changed_scene(tmp_path):
    ResultsStore(tmp_path, _protocol())
    with pytest.raises(StoreError, match="converged_tcp_speed"):
        ResultsStore(tmp_path, {**_protocol(), "converged_tcp_speed_m_per_s": 1.0})
    row = run_trial(_spec("pf_nonlinear_high", 0), max_steps=3)
    store = ResultsStore(tmp_path, _protocol())
    store.append(row)
    assert read_trials_csv(tmp_path / "trials.csv") == [row]
    reopened = ResultsStore(tmp_path, _protocol())
    assert list(reopened.rows.values()) == [row]
    with pytest.raises(StoreError, match="another version of its scenario"):
        reopened.check_scenes({row.env: "0" * 16})
    header = (tmp_path / "trials.csv").read_text().splitlines()[0]
    assert header == ",".join(RESULT_FIELDS)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--controllers", "pf_fancy"], "unknown controller 'pf_fancy'; valid: rmpflow"),
        (["--envs", "env_medium_0"], "valid names: env_large_0"),
        (["--envs", "generated:x"], "generated:SEED"),
        (["--targets", "3-1"], "--targets '3-1'"),
        (["--envs", "env_small_0", "--targets", "25"], "env_small_0 has 20 targets"),
        (["--quick", "--controllers", "rmpflow"], "--quick selects"),
        (["--workers", "0"], "--workers 0"),
        (["--ray-address", "auto"], "--ray-address needs --executor ray"),
        (["--envs", str(ROOT / "sims/scenarios/moving_obstacle.yaml")], "has moving_obstacles"),
        (["--envs", str(ROOT / "sims/scenarios/perception.yaml")], "has perception"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    assert main(["bench", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_scenario_failing_the_preflight_checks_is_refused_in_one_line(tmp_path, capsys):
    """The bench validates every environment before it runs (as demo and sim do)."""
    text = ENV.read_text()
    scenario = load_scenario(ENV)
    bad = tmp_path / "bad.yaml"
    q0 = list(scenario.q0)
    q0[0] = 4.0  # outside joint_1_r's limits
    from rmp_drake.scenario.io import save_scenario

    save_scenario(dataclasses.replace(scenario, q0=q0), bad)
    assert bad.read_text() != text
    out = tmp_path / "never"
    assert main(["bench", "--envs", str(bad), "--targets", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "q0[0] = 4.0" in err and "limits" in err and len(err.splitlines()) == 1
    assert not out.exists()
