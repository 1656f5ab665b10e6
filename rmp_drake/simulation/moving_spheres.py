"""A scenario's moving spheres (:class:`~rmp_drake.scenario.model.MovingSphere`): their paths as
functions of time, their geometry in a diagram, and their clearance to the robot.

The controller sees them as obstacles whose poses and spatial velocities come from
:class:`~rmp_drake.kinematics.obstacle_motion.ObstacleMotion`; the same system poses their
SceneGraph geometry (named ``obstacle::<name>``), so the simulation, the checks and the
Meshcat playback show them where the controller saw them.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.kinematics.obstacle_motion import (
    Motion,
    ObstacleMotion,
    add_obstacle_motion,
)
from rmp_drake.kinematics.registrations import Obstacle
from rmp_drake.scenario.model import (
    MovingSphere,
    Scenario,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    add_yumi_with_scene,
)


def sphere_position_velocity(sphere: MovingSphere, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The sphere's centre and its velocity at time ``t`` (the paths of MovingSphere).

    Args:
        sphere: A validated moving sphere.
        t: Scenario time (s).

    Returns:
        ``(p_WS, v_WS)``, 3 values each (m, m/s).
    """
    A, B = np.asarray(sphere.p_WA, dtype=float), np.asarray(sphere.p_WB, dtype=float)
    rate = 2.0 * math.pi / sphere.period
    if sphere.path == "line":  # A → B → A, at rest at both ends
        return A + (B - A) * (1.0 - math.cos(rate * t)) / 2.0, (B - A) * rate * math.sin(
            rate * t
        ) / 2.0
    axis = np.asarray(sphere.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    r0 = B - A
    # Rodrigues: R(â, θ) r0 = r0 cos θ + (â × r0) sin θ (r0 ⟂ â); its rate is θ̇ â × (R r0).
    c, s = math.cos(rate * t), math.sin(rate * t)
    r = r0 * c + np.cross(axis, r0) * s
    return A + r, rate * np.cross(axis, r)


def sphere_motion(sphere: MovingSphere) -> Motion:
    """The sphere's motion: ``t ↦ (X_WS, V_WS)`` (it translates; no rotation)."""

    def motion(t: float) -> tuple[RigidTransform, SpatialVelocity]:
        p, v = sphere_position_velocity(sphere, t)
        return RigidTransform(p), SpatialVelocity(np.zeros(3), v)

    return motion


def moving_sphere_obstacles(scenario: Scenario) -> list[Obstacle]:
    """The scenario's moving spheres as obstacles, posed at ``t = 0``."""
    return [
        Obstacle(m.name, Sphere(m.radius), sphere_motion(m)(0.0)[0])
        for m in scenario.moving_obstacles
    ]


def add_moving_spheres(
    builder: DiagramBuilder,
    scene_graph,
    scenario: Scenario,
    obstacles: list[Obstacle] | None = None,
    controller=None,
) -> ObstacleMotion | None:
    """Adds the scenario's moving spheres: geometry ``obstacle::<name>`` posed with time.

    Args:
        builder: The DiagramBuilder holding ``scene_graph``.
        scene_graph: The SceneGraph to register and pose the spheres' geometry in.
        scenario: The scenario.
        obstacles: The controller's obstacles (its ``task_maps.obstacles``), to feed its
            ``obstacle_poses`` and ``obstacle_velocities``; default: the spheres alone.
        controller: The controller whose obstacle inputs to connect (optional).

    Returns:
        The motion source, or ``None`` when the scenario has no moving spheres.
    """
    if not scenario.moving_obstacles:
        return None
    motions = {m.name: sphere_motion(m) for m in scenario.moving_obstacles}
    names = {m.name: OBSTACLE_PREFIX + m.name for m in scenario.moving_obstacles}
    return add_obstacle_motion(
        builder,
        moving_sphere_obstacles(scenario) if obstacles is None else obstacles,
        motions,
        scene_graph,
        names,
        controller,
    )


def moving_sphere_clearance(
    scenario: Scenario, times: np.ndarray, q: np.ndarray, max_distance: float = 0.5
) -> np.ndarray:
    """Smallest signed distance between the robot's collision geometry and any moving
    sphere per logged state (SceneGraph; spheres against any shape are exact there).

    Args:
        scenario: The scenario (its spheres' paths).
        times: Logged times (s), ``(N,)``.
        q: Logged positions, ``(N, 14)``.
        max_distance: Pairs farther apart are not computed (the result is at most this).

    Returns:
        ``(N,)`` distances (m); ``max_distance`` everywhere without moving spheres.
    """
    out = np.full(len(times), float(max_distance))
    if not scenario.moving_obstacles:
        return out
    builder = DiagramBuilder()
    plant, scene_graph = add_yumi_with_scene(builder, scenario)
    add_moving_spheres(builder, scene_graph, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    inspector = scene_graph.model_inspector()
    spheres = {OBSTACLE_PREFIX + m.name for m in scenario.moving_obstacles}
    for i, (t, qi) in enumerate(zip(times, q, strict=True)):
        context.SetTime(float(t))
        plant.SetPositions(plant_context, qi)
        query = scene_graph.get_query_output_port().Eval(sg_context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            a, b = inspector.GetName(pair.id_A), inspector.GetName(pair.id_B)
            if (a in spheres) != (b in spheres) and not (
                a.startswith(OBSTACLE_PREFIX) and b.startswith(OBSTACLE_PREFIX)
            ):
                out[i] = min(out[i], pair.distance)
    return out


__all__ = [
    "add_moving_spheres",
    "moving_sphere_clearance",
    "moving_sphere_obstacles",
    "sphere_motion",
    "sphere_position_velocity",
]
