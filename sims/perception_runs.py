"""Closed-loop runs with the obstacles seen only through cameras (docs/perception.md).

- ``scenes``: the demo and one benchmark scene of each kind (``env_small_0``,
  ``env_large_0``, all 20 trials), each run twice through
  :func:`~rmp_drake.simulation.runner.run_scenario`: with the obstacles given to the
  controller (the scenario as stored) and seen by the cameras of ``perception.yaml``
  only (the table seen too). Every logged state is checked against the *true* geometry
  with the exact clearance checker; the table puts the two side by side: targets
  reached, the smallest robot–obstacle clearance, approaches below 5 mm, collisions,
  wall time, and the camera updates' median cost.
- ``moving``: the demo scene, both arms holding their ``q0`` TCP positions for 10 s
  while a sphere (radius 5 cm) sweeps back and forth along y through the right arm's
  wrist (``--path wrist``) or through the right TCP's target (``--path tcp``),
  ``p(t) = A + (B − A)(1 − cos 2πt/T)/2`` (``--period`` T, default 8 s). The sphere
  is a geometry of its own SceneGraph source: rendered (perception role) and shown
  (illustration role), never given to the controller. Run twice: seen by the cameras
  (the controller avoids only what they see), and with the obstacles known but the
  sphere unseen (what happens without perception). Clearance: robot against the static
  scene with the exact checker, robot against the sphere at its pose of each logged
  time, exact (``convex_distance.signed_distance`` with the sphere as a primitive).

- ``moving_scenario``: issue 14's ``moving_obstacle.yaml`` (a sphere sweeping through
  both hands at up to 0.8 m/s, another circling at 0.2 m/s) with the spheres given to the
  controller (poses and velocities) and seen by the cameras only; the spheres' clearance
  from SceneGraph (sphere pairs are exact there).

Each run is one after another (the machine is shared); the load average is printed.

    PYTHONPATH=. .venv/bin/python sims/perception_runs.py [--parts scenes moving] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    RenderLabel,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from rmp_drake.geometry.shape_distance import (
    Primitive,
    PrimitiveSet,
    signed_distance,
)
from rmp_drake.scenario.io import load_scenario
from rmp_drake.scenario.model import (
    Scenario,
    Target,
)
from rmp_drake.simulation.clearance_report import (
    summarize_clearance,
    yumi_clearance_checker,
)
from rmp_drake.simulation.moving_spheres import moving_sphere_clearance
from rmp_drake.simulation.perception import add_yumi_perception
from rmp_drake.simulation.runner import (
    run_scenario,
    target_pose,
)
from rmp_drake.systems.drive import add_kinematic_drive
from rmp_drake.yumi.controller import build_yumi_rmpflow
from rmp_drake.yumi.model import (
    add_yumi_with_scene,
    build_yumi_scene,
    tcp_frame_name,
)

SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def perceived(scenario: Scenario) -> Scenario:
    """``scenario`` seen through the cameras of perception.yaml (the table seen)."""
    perception = load_scenario(SCENARIOS / "perception.yaml").perception
    return dataclasses.replace(scenario, perception=perception)


def _row(label: str, result, wall: float) -> str:
    reached = sum(r.reached for r in result.targets)
    summary = result.clearance
    worst, t_worst, a, b = summary.worst("robot–obstacle")
    approaches = [x for x in summary.approaches if x.category == "robot–obstacle"]
    collisions = int(summary.in_collision("robot–obstacle").sum())
    camera = "-"
    if result.perception is not None and result.perception.times:
        times = result.perception.times
        camera = (
            f"{1000 * np.median([t.render for t in times]):.0f}+"
            f"{1000 * np.median([t.fuse for t in times]):.0f} ms x {len(times)}"
        )
    return (
        f"  {label:<34} {reached:>3}/{len(result.targets):<3} {1000 * worst:8.2f} mm "
        f"({a.split('::')[-1]} / {b.split('::')[-1]}) {len(approaches):>3} "
        f"{collisions:>5} {wall:7.0f} s  {camera}"
    )


def scenes(args) -> None:
    """The known-vs-perceived table (module docstring)."""
    print(f"\nKnown geometry vs perceived only; {_load()}")
    print(
        f"  {'run':<34} {'reached':>7} {'min robot-obstacle (closest pair)':>40} "
        f"{'<5mm':>4} {'coll.':>5} {'wall':>8}  camera update"
    )
    for name in args.scenes:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml")
        for label, run in (("known", scenario), ("perceived", perceived(scenario))):
            start = time.perf_counter()
            html = label == "perceived" and name == "demo"
            result = run_scenario(
                run,
                Path(args.out) / f"{name}_{label}",
                quiet=True,
                plots=False,
                html=html,
                scene_graph_stride=0,
            )
            print(_row(f"{name}, {label}", result, time.perf_counter() - start), flush=True)
    print(f"({_load()})")


class MovingSphere(LeafSystem):
    """A sphere on a line, ``p(t) = A + (B − A)(1 − cos 2πt/T)/2``, as a SceneGraph source.

    .. pydrake_system::

        name: MovingSphere
        output_ports:
        - geometry_pose

    Registered with the perception role (label :data:`LABEL`, so the cameras see it) and
    the illustration role; no proximity role (nothing but the cameras knows it).
    """

    LABEL = 30000

    def __init__(self, scene_graph, radius: float, A, B, period: float) -> None:
        super().__init__()
        self.radius, self.A, self.B, self.period = radius, np.asarray(A), np.asarray(B), period
        self.source = scene_graph.RegisterSource("moving_sphere")
        self.frame = scene_graph.RegisterFrame(self.source, GeometryFrame("moving_sphere"))
        geometry = GeometryInstance(RigidTransform(), Sphere(radius), "moving_sphere")
        perception = PerceptionProperties()
        perception.AddProperty("label", "id", RenderLabel(self.LABEL))
        perception.AddProperty("phong", "diffuse", Rgba(0.2, 0.45, 0.95, 1.0))
        geometry.set_perception_properties(perception)
        geometry.set_illustration_properties(
            MakePhongIllustrationProperties(np.array([0.2, 0.45, 0.95, 0.9]))
        )
        scene_graph.RegisterGeometry(self.source, self.frame, geometry)
        self.DeclareAbstractOutputPort(
            "geometry_pose",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def position(self, t) -> np.ndarray:
        """Centre at time(s) ``t``: ``(3,)`` or ``(N, 3)``."""
        s = (1.0 - np.cos(2.0 * np.pi * np.asarray(t, dtype=float) / self.period)) / 2.0
        return self.A + np.multiply.outer(s, self.B - self.A)

    def _calc(self, context, output) -> None:
        poses = FramePoseVector()
        poses.set_value(self.frame, RigidTransform(self.position(context.get_time())))
        output.set_value(poses)


#: Sphere paths (ends A, B in m) of the moving case: through the right arm's wrist
#: (``yumi_link_5_r`` at (0.365, −0.237, 0.564), the gripper base at z = 0.42 at q0; the
#: TCP target 22 cm below stays outside the path) or through the right TCP target itself.
PATHS = {
    "wrist": ([0.36, -0.55, 0.5], [0.36, -0.05, 0.5]),
    "tcp": ([0.35, -0.5, 0.3], [0.35, 0.1, 0.3]),
}


def _hold_targets(scenario: Scenario) -> list[Target]:
    """Position targets at both TCPs' ``q0`` positions."""
    scene = build_yumi_scene(scenario)
    context = scene.plant.CreateDefaultContext()
    scene.plant.SetPositions(context, np.asarray(scenario.q0))
    return [
        Target(
            name=f"hold_{arm}",
            arm=arm,
            p_WT=list(
                scene.plant.GetFrameByName(tcp_frame_name(arm))
                .CalcPoseInWorld(context)
                .translation()
            ),
        )
        for arm in ("right", "left")
    ]


def _simulate_moving(scenario: Scenario, see: bool, duration: float, sphere_args):
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario, plant_in_diagram=False)
    sphere = builder.AddSystem(MovingSphere(scene_graph, *sphere_args))
    builder.Connect(sphere.get_output_port(), scene_graph.get_source_pose_port(sphere.source))
    targets = _hold_targets(scenario)
    q0 = np.asarray(scenario.q0)
    if see:
        _, controller = build_yumi_rmpflow(
            plant, scene_graph, targets, q0, builder=builder, perceived=True, known_prefix=None
        )
        mapper = add_yumi_perception(builder, plant, scene_graph, scenario, controller)
    else:
        _, controller = build_yumi_rmpflow(plant, scene_graph, targets, q0, builder=builder)
        mapper = None
    period = scenario.controller.control_period
    integrator = add_kinematic_drive(builder, plant, scene_graph, controller, period)
    logger = LogVectorOutput(integrator.GetOutputPort("state"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    integrator.set_state(integrator.GetMyContextFromRoot(context), q0)
    controller_context = controller.GetMyContextFromRoot(context)
    for target in targets:
        controller.GetInputPort(f"p_WT_{target.arm}").FixValue(
            controller_context, target_pose(target).translation()
        )
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    log = logger.FindLog(context)
    return log.sample_times(), log.data().T[:, :14], sphere, mapper, wall, targets


def _sphere_clearance(checker, q: np.ndarray, centres: np.ndarray, radius: float):
    """Exact signed distance of every robot geometry to the sphere, per state: ``(N,)`` min
    and the closest geometry's name per state."""
    robot = [i for i, g in enumerate(checker.geometries) if g.group != "obstacle"]
    prims = PrimitiveSet(
        [checker.geometries[i].primitive for i in robot] + [Primitive.sphere(radius)]
    )
    R, p = checker.geometry_poses(q)
    N, G = q.shape[0], len(robot)
    a = np.tile(np.arange(G), N)
    b = np.full(N * G, G)
    R_a, p_a = R[:, robot].reshape(-1, 3, 3), p[:, robot].reshape(-1, 3)
    R_b = np.tile(np.eye(3), (N * G, 1, 1))
    p_b = np.repeat(centres, G, axis=0)
    d = signed_distance(prims, a, R_a, p_a, b, R_b, p_b).distance.reshape(N, G)
    closest = d.argmin(axis=1)
    return d.min(axis=1), [checker.geometries[robot[k]].name for k in closest]


def moving(args) -> None:
    """The moving-sphere runs (module docstring)."""
    scenario = perceived(load_scenario(SCENARIOS / "demo.yaml"))
    radius, period, duration = 0.05, args.period, 10.0
    A, B = (np.asarray(p, dtype=float) for p in PATHS[args.path])
    print(
        f"\nMoving sphere r = {100 * radius:g} cm ({args.path}) from {np.round(A, 3)} to "
        f"{np.round(B, 3)} and back every {period:g} s (peak "
        f"{np.pi * np.linalg.norm(B - A) / period:.2f} m/s), both TCPs holding their q0 "
        f"positions, {duration:g} s; {_load()}"
    )
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    checker = yumi_clearance_checker(plant, scene_graph, builder.Build())
    for see in (True, False):
        times, q, sphere, mapper, wall, _ = _simulate_moving(
            scenario, see, duration, (radius, A, B, period)
        )
        static = summarize_clearance(checker, times, q).worst("robot–obstacle")
        d, names = _sphere_clearance(checker, q, sphere.position(times), radius)
        k = int(np.argmin(d))
        label = "seen by the cameras" if see else "unseen (obstacles known, sphere not)"
        camera = ""
        if mapper is not None:
            camera = (
                f"; {len(mapper.times)} camera updates, median "
                f"{1000 * np.median([t.render for t in mapper.times]):.0f} ms rendering + "
                f"{1000 * np.median([t.fuse for t in mapper.times]):.0f} ms fusing"
            )
        print(
            f"  sphere {label}: min clearance to the sphere {1000 * d.min():7.2f} mm "
            f"(t = {times[k]:.2f} s, {names[k].split('::')[-1]}), {int(np.sum(d <= 0))} "
            f"states in collision with it; static scene {1000 * static[0]:6.2f} mm; "
            f"{duration:g} s in {wall:.0f} s wall{camera}",
            flush=True,
        )
    print(f"({_load()})")


def moving_scenario(args) -> None:
    """``moving_obstacle.yaml`` (issue 14's two moving spheres, up to 0.8 m/s) with the
    spheres given to the controller (poses and velocities) and seen by the cameras only."""
    scenario = load_scenario(SCENARIOS / "moving_obstacle.yaml")
    print(f"\nmoving_obstacle.yaml, given vs seen; {_load()}")
    for label, run in (("given", scenario), ("seen", perceived(scenario))):
        start = time.perf_counter()
        result = run_scenario(
            run, Path(args.out) / f"moving_{label}", quiet=True, plots=False, html=False
        )
        wall = time.perf_counter() - start
        spheres = moving_sphere_clearance(run, result.times, result.q)
        k = int(np.argmin(spheres))
        print(
            _row(f"moving_obstacle, {label}", result, wall)
            + f"; moving spheres: min {1000 * spheres.min():.2f} mm at t = {result.times[k]:.2f}"
            f" s, {int(np.sum(spheres <= 0))} states in collision",
            flush=True,
        )


def main() -> None:
    """Runs the chosen parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["scenes", "moving"])
    parser.add_argument("--scenes", nargs="+", default=["demo", "env_small_0", "env_large_0"])
    parser.add_argument("--out", default="out/perception")
    parser.add_argument("--path", choices=sorted(PATHS), default="wrist", help="moving sphere")
    parser.add_argument("--period", type=float, default=8.0, help="moving sphere's period (s)")
    args = parser.parse_args()
    for part in args.parts:
        {"scenes": scenes, "moving": moving, "moving_scenario": moving_scenario}[part](args)


if __name__ == "__main__":
    main()
