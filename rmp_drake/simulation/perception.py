"""The YuMi scene seen through depth cameras: a scenario's ``perception`` as Drake systems.

:func:`add_yumi_perception` adds the scenario's cameras and a
:class:`~rmp_drake.perception.voxel_mapper.VoxelMapper` to a simulation diagram, with the robot's
render labels removed and, when the scenario's table is ``known``, the table's points
dropped (the controller is given the table itself). :class:`PerceptionLog` collects what
the runs of all phases saw (maps for the playback, update timings), and
:func:`show_voxel_history` puts those maps into a Meshcat recording.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, Rgba, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import DiagramBuilder

from rmp_drake.geometry.voxel_map import VoxelMap
from rmp_drake.perception.voxel_mapper import (
    DepthCameraSpec,
    MapperConfig,
    MapperTimes,
    VoxelMapper,
    add_perception,
    body_labels,
    look_at,
)
from rmp_drake.scenario.model import (
    Perception,
    Scenario,
)
from rmp_drake.yumi.model import (
    OBSTACLE_PREFIX,
    YUMI_MODEL_NAME,
)

#: Colour of the perceived voxels in Meshcat (cyan).
VOXEL_RGBA = Rgba(0.1, 0.85, 0.95, 1.0)
#: Meshcat path of the perceived voxels.
VOXEL_PATH = "perception/voxels"


def camera_specs(perception: Perception) -> list[DepthCameraSpec]:
    """The scenario's cameras as Drake camera specifications (poses by :func:`look_at`)."""
    return [
        DepthCameraSpec(
            c.name,
            look_at(c.p_WC, c.look_at),
            c.width,
            c.height,
            c.fov_y,
            c.rate,
            (float(c.depth_range[0]), float(c.depth_range[1])),
        )
        for c in perception.cameras
    ]


def mapper_config(perception: Perception) -> MapperConfig:
    """The map parameters of a scenario's ``perception``."""
    return MapperConfig(
        voxel_size=perception.voxel_size,
        clear_after=perception.clear_after,
        max_age=perception.max_age,
        representation=perception.representation,
    )


def known_obstacle_prefix(scenario: Scenario) -> str | None:
    """Geometry-name prefix of the obstacles the controller is given under perception
    (the table when ``table: known``), ``None`` when none is."""
    perception = scenario.perception
    if perception is None or perception.table != "known":
        return None
    return OBSTACLE_PREFIX + scenario.table.name


def table_distance(scenario: Scenario):
    """``points (N, 3) -> (N,)``: signed distance to the scenario's table (exact).

    The table is an axis-aligned box (``scenario.Box``): with ``q = |p − c| − h`` (``h``
    the half sizes), ``φ = ‖max(q, 0)‖ + min(max_i q_i, 0)`` — the value of
    :class:`~rmp_drake.geometry.shapes.BoxObstacle` without its derivatives, for
    the ~10⁵ points of a camera update.
    """
    centre = np.asarray(scenario.table.p_WB, dtype=float)
    half = 0.5 * np.asarray(scenario.table.size, dtype=float)

    def distance(points: np.ndarray) -> np.ndarray:
        q = np.abs(np.asarray(points, dtype=float) - centre) - half
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    return distance


@dataclass
class PerceptionLog:
    """What a run's cameras saw, over all its phases.

    Attributes:
        history: ``(time, map)`` of every camera update, in time order.
        times: Timing of every update.
        last_map: The map at the end of the last phase (the next phase of a sequence
            starts from it).
    """

    history: list[tuple[float, VoxelMap]] = field(default_factory=list)
    times: list[MapperTimes] = field(default_factory=list)
    last_map: VoxelMap | None = None

    def add(self, mapper: VoxelMapper, final_map: VoxelMap) -> None:
        """Appends one phase's mapper records and keeps its final map."""
        self.history += mapper.history
        self.times += mapper.times
        self.last_map = final_map


def yumi_robot_labels(plant: MultibodyPlant, scene_graph: SceneGraph) -> list[int]:
    """The render labels of the YuMi's geometry (every body of its model instance)."""
    model = plant.GetModelInstanceByName(YUMI_MODEL_NAME)
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model)]
    return body_labels(plant, scene_graph, bodies)


def add_yumi_perception(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    scenario: Scenario,
    controller=None,
    initial_map: VoxelMap | None = None,
    record: bool = True,
) -> VoxelMapper:
    """Adds the scenario's cameras and the voxel mapper (connected to ``controller``).

    Args:
        builder: The simulation's builder (holding ``scene_graph``).
        plant: The YuMi plant (registered with ``scene_graph``).
        scene_graph: The scene.
        scenario: A scenario with ``perception``.
        controller: A controller with a ``perceived_obstacles`` input.
        initial_map: Start from this map.
        record: Keep every update's map (for the playback).

    Raises:
        ValueError: if the scenario has no ``perception``.
    """
    if scenario.perception is None:
        raise ValueError(f"scenario {scenario.name!r} has no perception section")
    known = table_distance(scenario) if scenario.perception.table == "known" else None
    return add_perception(
        builder,
        scene_graph,
        camera_specs(scenario.perception),
        yumi_robot_labels(plant, scene_graph),
        controller,
        config=mapper_config(scenario.perception),
        known=known,
        initial_map=initial_map,
        record=record,
    )


def _cloud(points: np.ndarray) -> PointCloud:
    cloud = PointCloud(points.shape[0], Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = points.T
    return cloud


def show_voxel_history(
    meshcat: Meshcat,
    log: PerceptionLog,
    voxel_size: float,
    min_change: int = 20,
) -> list[float]:
    """Adds the perceived voxels to a Meshcat recording (call while recording).

    One point cloud per shown map (Meshcat records visibility over time, not geometry):
    a map is shown when it differs from the last shown one by at least ``min_change``
    voxels, or when it is the first; each is visible from its time until the next.

    Args:
        meshcat: The Meshcat (its recording is active).
        log: The run's maps.
        voxel_size: Point size (m).
        min_change: Voxels added or removed that make a new map worth showing.

    Returns:
        The times of the shown maps.
    """
    shown: list[tuple[float, VoxelMap]] = []
    for t, voxel_map in log.history:
        if shown:
            keys = shown[-1][1].keys
            changed = np.setxor1d(keys, voxel_map.keys, assume_unique=True).size
            if changed < min_change:
                continue
        shown.append((t, voxel_map))
    for k, (_, voxel_map) in enumerate(shown):
        path = f"{VOXEL_PATH}/{k}"
        meshcat.SetObject(path, _cloud(voxel_map.points), voxel_size, VOXEL_RGBA)
        meshcat.SetTransform(path, RigidTransform())
    times = [t for t, _ in shown]
    start = times[0] if times else 0.0
    for k, t in enumerate(times):
        path = f"{VOXEL_PATH}/{k}"
        if k > 0:  # hidden until its time, then the previous one is hidden
            meshcat.SetProperty(path, "visible", False, start)
            meshcat.SetProperty(f"{VOXEL_PATH}/{k - 1}", "visible", False, t)
        meshcat.SetProperty(path, "visible", True, t)
    return times


def perception_lines(log: PerceptionLog, scenario: Scenario) -> list[str]:
    """The report's lines about the cameras: what the controller was given, the updates,
    their median cost and the map's size."""
    perception = scenario.perception
    cameras = ", ".join(
        f"{c.name} {c.width}x{c.height} @ {c.rate:g} Hz" for c in perception.cameras
    )
    known = "the table is given" if perception.table == "known" else "nothing is given"
    lines = [
        f"perception: obstacles seen by {len(perception.cameras)} camera(s) ({cameras}); "
        f"{known}; voxels {1000 * perception.voxel_size:g} mm, "
        f"distances from {perception.representation}"
    ]
    if log.times:
        render = 1000 * np.median([t.render for t in log.times])
        fuse = 1000 * np.median([t.fuse for t in log.times])
        voxels = [t.voxels for t in log.times]
        lines.append(
            f"  {len(log.times)} camera updates: median {render:.1f} ms rendering + "
            f"{fuse:.1f} ms fusing; {min(voxels)}-{max(voxels)} occupied voxels"
        )
    return lines
