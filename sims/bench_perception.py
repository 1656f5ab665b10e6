"""Perceived obstacles, measured: accuracy of the distances, cost per camera frame and per
control step (docs/perception.md).

Four parts (``--parts``, default all):

- ``accuracy``: the scene of a scenario (default: the demo's, ``perception.yaml``; also
  ``env_small_0`` and ``env_large_0`` with the same cameras) rendered at ``q0`` by its
  cameras and fused (one initialization update); then ``--samples`` points drawn around
  the obstacles whose true distance (exact, :class:`ObstacleSet`, equal to SceneGraph's
  to ~1e-15) to the nearest perceived obstacle is in (0, r_w] with r_w = 5 cm (the YuMi
  collision RMP's radius of influence). For each representation (``points``: the k-d tree
  soft minimum; ``grid``: the distance transform) the error ``φ_perceived − φ_true``:
  mean (the bias), median, 95th percentile and maximum of ``|e|``, the fraction within
  voxel + 2 mm; the same over the samples whose nearest true surface point was *seen*
  (a map point within one voxel of it); the gradient's angle to the true gradient; and the
  smoothness along 200 random 5 cm segments through the band (0.25 mm steps): the largest
  jump of ``φ`` beyond 1-Lipschitz (``|Δφ| − |Δp|``) and the 95th percentile / maximum of
  ``‖Δ∇φ‖/|Δp|`` (1/m), next to the true field's.
- ``softmin``: the point-set distance's bias, 95th-percentile and largest error and
  gradient variation for τ = 1, 2, 4 mm and k = 8, 16, 32 (demo scene).
- ``frames``: per camera update (all the scenario's cameras at once), wall-clock
  rendering (depth + label images of every camera, the robot moved a little each time
  so nothing is cached), and the fusion (label mask, points, voxel map, representation)
  in wall-clock and thread CPU time, for each representation; medians of ``--frames``.
- ``step``: one control step of the YuMi controller (``FixValue(state)`` +
  ``desired_acceleration.Eval``, new state each time; the tree of sims/bench_step.py:
  pose targets for both arms, 44 control points, joint and velocity limits, posture,
  damping) with the obstacles known (table + cylinders, 44 × 4 distance leaves) and
  perceived (44 perceived distances; table seen, or known and 44 × 1 distances to it),
  each representation; the variants are timed round-robin so they see the same load.
  Medians of ``--repeats``, wall-clock and thread CPU.

The machine's load average is printed with every table.

    PYTHONPATH=. .venv/bin/python sims/bench_perception.py [--parts accuracy frames step]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial import cKDTree

from rmp_drake.geometry.obstacle_set import ObstacleSet
from rmp_drake.geometry.point_set_distance import (
    GridDistance,
    PointSetDistance,
)
from rmp_drake.geometry.shapes import from_drake_shape
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import (
    Scenario,
    targets_by_phase,
)
from rmp_drake.simulation.perception import (
    add_yumi_perception,
    known_obstacle_prefix,
)
from rmp_drake.yumi.controller import build_yumi_rmpflow
from rmp_drake.yumi.model import add_yumi_with_scene

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
#: The collision RMP's radius of influence on the YuMi (YumiRmpParams.collision_r_w).
R_W = 0.05
#: Orientation given to a target without one (as in sims/bench_step.py).
DEFAULT_RPY = [math.pi, 0.0, math.pi / 2]


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def scene_scenario(name: str, table: str = "seen") -> Scenario:
    """Scenario ``name`` with the cameras of perception.yaml (the table seen or known)."""
    perception = load_scenario(SCENARIOS / "perception.yaml").perception
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    return dataclasses.replace(scenario, perception=dataclasses.replace(perception, table=table))


class Scene:
    """A scenario's plant, scene and voxel mapper at ``q0``, after the first update."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        builder = DiagramBuilder()
        self.plant, self.scene_graph = add_yumi_with_scene(builder, scenario)
        self.mapper = add_yumi_perception(builder, self.plant, self.scene_graph, scenario)
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.Initialize()
        self.context = self.mapper.GetMyContextFromRoot(self.simulator.get_context())
        self.voxel_map = self.mapper.voxel_map(self.context)
        shapes = [(Cylinder(c.radius, c.length), c.p_WC) for c in scenario.obstacles]
        if scenario.perception.table == "seen":
            shapes.append((Box(*scenario.table.size), scenario.table.p_WB))
        self.truth = ObstacleSet(
            [from_drake_shape(s) for s, _ in shapes],
            np.tile(np.eye(3), (len(shapes), 1, 1)),
            np.array([p for _, p in shapes], dtype=float),
        )

    def representation(self, kind: str):
        """The map's ``points`` or ``grid`` representation."""
        if kind == "grid":
            return GridDistance(self.voxel_map)
        return PointSetDistance.from_map(self.voxel_map)

    def true_distance(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance to the nearest perceived obstacle and its gradient."""
        d = self.truth.distance(p)
        o = d.phi.argmin(axis=1)
        k = np.arange(p.shape[0])
        return d.phi[k, o], d.grad[k, o]

    def samples(self, count: int, seed: int) -> np.ndarray:
        """``count`` points with true distance in (0, R_W] around the cylinders."""
        rng = np.random.default_rng(seed)
        centres = np.array([c.p_WC for c in self.scenario.obstacles])
        lo = centres.min(axis=0) - 0.15
        hi = centres.max(axis=0) + 0.15
        lo[2], hi[2] = 0.0, max(hi[2], 0.5)
        out = []
        while sum(len(o) for o in out) < count:
            p = rng.uniform(lo, hi, (20 * count, 3))
            phi, _ = self.true_distance(p)
            out.append(p[(phi > 0) & (phi <= R_W)])
        return np.concatenate(out)[:count]


def _segments(scene: Scene, count: int, seed: int, length=0.05, step=2.5e-4):
    """``count`` straight segments through the band, as ``(count, n, 3)`` points."""
    rng = np.random.default_rng(seed)
    starts = scene.samples(count, seed + 1)
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = np.arange(0.0, length, step)
    return starts[:, None, :] + s[None, :, None] * u[:, None, :], step


def _smoothness(evaluate, paths: np.ndarray, step: float) -> tuple[float, float, float]:
    """(largest |Δφ| − |Δp|, p95 and max of ‖Δ∇φ‖/|Δp|) along the paths."""
    n, m, _ = paths.shape
    phi, grad = evaluate(paths.reshape(-1, 3))
    phi, grad = phi.reshape(n, m), grad.reshape(n, m, 3)
    jump = np.abs(np.diff(phi, axis=1)) - step
    variation = np.linalg.norm(np.diff(grad, axis=1), axis=2) / step
    return float(jump.max()), float(np.percentile(variation, 95)), float(variation.max())


def accuracy(args) -> None:
    """The accuracy table (module docstring)."""
    print(f"\nAccuracy at q0 against the exact distances, {args.samples} samples; {_load()}")
    header = (
        f"{'scene':<12} {'repr':<6} {'bias':>7} {'med|e|':>7} {'p95|e|':>7} {'max|e|':>7} "
        f"{'<=v+2mm':>7} | {'seen':>5} {'p95|e|':>7} {'max|e|':>7} {'<=v+2mm':>7} | "
        f"{'angle med':>9} {'p95':>6} | {'jump':>7} {'dgrad p95':>9} {'max':>8}"
    )
    print(header)
    print("-" * len(header))
    for name in args.scenes:
        scene = Scene(scene_scenario(name))
        voxel = scene.scenario.perception.voxel_size
        p = scene.samples(args.samples, seed=1)
        true, true_grad = scene.true_distance(p)
        nearest = p - true[:, None] * true_grad
        seen = cKDTree(scene.voxel_map.points).query(nearest)[0] <= voxel
        paths, step = _segments(scene, 200, seed=3)
        truth_smooth = _smoothness(scene.true_distance, paths, step)
        for kind in ("points", "grid"):
            field = scene.representation(kind)
            phi, grad, _ = field.distance(p)
            e = phi - true
            a = np.abs(e)
            bound = voxel + 0.002
            norm = np.maximum(np.linalg.norm(grad, axis=1), 1e-12)
            cos = np.clip(np.einsum("kc,kc->k", grad, true_grad) / norm, -1, 1)
            angle = np.degrees(np.arccos(cos))
            smooth = _smoothness(lambda q, f=field: f.distance(q)[:2], paths, step)
            print(
                f"{name:<12} {kind:<6} {1000 * e.mean():7.2f} {1000 * np.median(a):7.2f} "
                f"{1000 * np.percentile(a, 95):7.2f} {1000 * a.max():7.2f} "
                f"{np.mean(a <= bound):7.4f} | {seen.mean():5.3f} "
                f"{1000 * np.percentile(a[seen], 95):7.2f} {1000 * a[seen].max():7.2f} "
                f"{np.mean(a[seen] <= bound):7.4f} | {np.median(angle):9.2f} "
                f"{np.percentile(angle, 95):6.2f} | "
                f"{1000 * smooth[0]:7.3f} {smooth[1]:9.1f} {smooth[2]:8.1f}"
            )
        print(
            f"{name:<12} {'true':<6} {'':>7} {'':>7} {'':>7} {'':>7} {'':>7} | {'':>5} "
            f"{'':>7} {'':>7} {'':>7} | {'':>9} {'':>6} | {1000 * truth_smooth[0]:7.3f} "
            f"{truth_smooth[1]:9.1f} {truth_smooth[2]:8.1f}"
        )
    print("(mm; angle in degrees; dgrad = |Δ∇φ|/|Δp| in 1/m; jump = |Δφ| − |Δp| in mm)")


def softmin(args) -> None:
    """Accuracy and smoothness of the point-set distance for several τ and k (demo scene)."""
    scene = Scene(scene_scenario("demo"))
    p = scene.samples(args.samples, seed=1)
    true, _ = scene.true_distance(p)
    paths, step = _segments(scene, 200, seed=3)
    print(f"\nSoft minimum: τ and k on the demo scene, {args.samples} samples; {_load()}")
    columns = ("bias", "p95|e|", "max|e|", "dgrad p95", "max")
    print(f"{'tau (mm)':>8} {'k':>3} " + " ".join(f"{c:>9}" for c in columns))
    for tau in (0.001, 0.002, 0.004):
        for k in (8, 16, 32):
            field = PointSetDistance.from_map(scene.voxel_map, neighbours=k, softmin=tau)
            e = field.distance(p)[0] - true
            smooth = _smoothness(lambda q, f=field: f.distance(q)[:2], paths, step)
            print(
                f"{1000 * tau:8.1f} {k:3d} {1000 * e.mean():9.2f} "
                f"{1000 * np.percentile(np.abs(e), 95):9.2f} {1000 * np.abs(e).max():9.2f} "
                f"{smooth[1]:9.1f} {smooth[2]:9.1f}"
            )


def frames(args) -> None:
    """The per-frame cost table (module docstring)."""
    scene = Scene(scene_scenario("demo"))
    mapper, context = scene.mapper, scene.context
    names = [c.name for c in scene.scenario.perception.cameras]
    plant_context = scene.plant.GetMyContextFromRoot(scene.simulator.get_context())
    q0 = np.asarray(scene.scenario.q0)
    rng = np.random.default_rng(0)
    render, fuse = [], {k: [] for k in ("points", "grid")}
    voxel_map = scene.voxel_map
    for i in range(args.frames):
        scene.plant.SetPositions(plant_context, q0 + 0.01 * rng.normal(size=q0.size))
        start = time.perf_counter()
        frames_ = mapper.frames(context, names)
        render.append(time.perf_counter() - start)
        for kind in fuse:
            wall, cpu = time.perf_counter(), time.thread_time()
            mapper.frames(context, names)  # (images cached now: the label mask only)
            new = voxel_map.integrate(frames_, 0.1 * (i + 1), mapper._drop)
            PointSetDistance.from_map(new) if kind == "points" else GridDistance(new)
            fuse[kind].append((time.perf_counter() - wall, time.thread_time() - cpu))
        voxel_map = new
    cams = ", ".join(f"{c.width}x{c.height}" for c in scene.scenario.perception.cameras)
    print(
        f"\nPer camera update ({len(names)} cameras: {cams}; {len(voxel_map)} voxels), "
        f"median of {args.frames}; {_load()}"
    )
    r = 1000 * np.median(render)
    print(f"  rendering (depth + label, all): {r:7.1f} ms wall ({r / len(names):.1f} per camera)")
    for kind, t in fuse.items():
        wall, cpu = (1000 * np.median([x[i] for x in t]) for i in (0, 1))
        print(
            f"  fusion, {kind:<6}: {wall:7.1f} ms wall, {cpu:7.1f} ms cpu; with rendering "
            f"{r + wall:7.1f} ms wall"
        )


def _controller(scene: Scene, known: bool, table_known: bool, field) -> tuple:
    scenario = scene.scenario
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    targets = [
        t if t.rpy_WT else dataclasses.replace(t, rpy_WT=list(DEFAULT_RPY))
        for t in targets_by_phase(scenario)[0]
    ]
    q0 = np.asarray(scenario.q0)
    if known:
        _, controller = build_yumi_rmpflow(plant, scene_graph, targets, q0)
    else:
        prefix = known_obstacle_prefix(
            dataclasses.replace(
                scenario,
                perception=dataclasses.replace(
                    scenario.perception, table="known" if table_known else "seen"
                ),
            )
        )
        _, controller = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, perceived=True, known_prefix=prefix
        )
    context = controller.CreateDefaultContext()
    for target in targets:
        X_WT = RigidTransform(RollPitchYaw(target.rpy_WT), np.asarray(target.p_WT))
        controller.GetInputPort(f"X_WT_{target.arm}").FixValue(context, X_WT)
    if field is not None:
        controller.GetInputPort("perceived_obstacles").FixValue(context, field)
    return controller, context, q0


def step(args) -> None:
    """The control-step table (module docstring)."""
    seen = Scene(scene_scenario("demo", "seen"))
    known_table = Scene(scene_scenario("demo", "known"))
    variants = [("known geometry (table + 3 cylinders)", seen, True, False, None)]
    for kind in ("points", "grid"):
        variants.append((f"perceived, table seen, {kind}", seen, False, False, kind))
        variants.append((f"perceived, table known, {kind}", known_table, False, True, kind))
    built = []
    for label, scene, known, table_known, kind in variants:
        field = None if known else scene.representation(kind)
        built.append((label, *_controller(scene, known, table_known, field)))
    rng = np.random.default_rng(0)
    q0 = built[0][3]
    total = args.warmup + args.repeats
    states = np.concatenate([q0, 0.5 * rng.normal(size=q0.size)]) + 1e-6 * rng.normal(
        size=(total, 2 * q0.size)
    )
    times = [[] for _ in built]
    for i in range(total):
        for v, (_, controller, context, _) in enumerate(built):
            wall, cpu = time.perf_counter(), time.thread_time()
            controller.GetInputPort("state").FixValue(context, states[i])
            controller.GetOutputPort("desired_acceleration").Eval(context)
            if i >= args.warmup:
                times[v].append((time.perf_counter() - wall, time.thread_time() - cpu))
    print(f"\nControl step (FixValue + Eval), median of {args.repeats}; {_load()}")
    base = np.median([t[1] for t in times[0]])
    for (label, *_), t in zip(built, times, strict=True):
        wall, cpu = (1e6 * np.median([x[i] for x in t]) for i in (0, 1))
        print(f"  {label:<40} {wall:8.1f} us wall {cpu:8.1f} us cpu ({cpu / 1e6 / base:.2f}x)")
    print(f"({len(seen.voxel_map)} voxels with the table seen, {len(known_table.voxel_map)} known)")


def main() -> None:
    """Runs the chosen parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["accuracy", "softmin", "frames", "step"])
    parser.add_argument("--scenes", nargs="+", default=["demo", "env_small_0", "env_large_0"])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=100)
    args = parser.parse_args()
    for part in args.parts:
        {"accuracy": accuracy, "softmin": softmin, "frames": frames, "step": step}[part](args)


if __name__ == "__main__":
    main()
