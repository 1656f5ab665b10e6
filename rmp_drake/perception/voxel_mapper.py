"""Depth cameras in a SceneGraph and the system that fuses them into a perceived world.

- :func:`add_depth_cameras`: VTK-rendered ``RgbdSensor`` s (depth and label images) fixed
  in the world, from :class:`DepthCameraSpec` s.
- :class:`VoxelMapper`: renders each camera at its own rate, keeps a
  :class:`~rmp_drake.geometry.voxel_map.VoxelMap` in its state (points on the robot removed
  by their render labels, points on geometry the controller already knows removed by
  distance, voxels aged out on free-space evidence), and outputs the distance
  representation the collision leaves read (:mod:`rmp_drake.geometry.point_set_distance`).
- :func:`add_perception`: both, wired to a SceneGraph and, optionally, to a controller's
  ``perceived_obstacles`` input.

The map is updated only at the camera events; between them the controller reads the same
snapshot (the world is treated as static between frames). See docs/perception.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    GeometrySet,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, RgbdSensor

from rmp_drake.geometry.point_set_distance import (
    DEFAULT_QUERY_RADIUS,
    GridDistance,
    PointSetDistance,
)
from rmp_drake.geometry.voxel_map import (
    DepthFrame,
    PinholeCamera,
    VoxelMap,
)

#: Name of the render engine :func:`add_depth_cameras` adds.
RENDERER_NAME = "rmp_drake_vtk"
#: The distance representations :class:`VoxelMapper` can output.
REPRESENTATIONS = ("points", "grid")
#: Default workspace box (m) of the map: what a table-top robot at the origin can reach.
DEFAULT_WORKSPACE = ((-0.5, -1.0, -0.1), (1.2, 1.0, 1.2))
#: The render cameras' clipping planes are this fraction of the depth range's bounds
#: inside/outside it: a near plane close to the camera wastes the renderer's depth
#: precision (at 1 cm, table points came out 2 mm high on average at 1.2 m).
_CLIP_FRACTION = 0.9
#: Smallest valid depth (m).
_NEAR_CLIP = 0.01


def look_at(p_WC: np.ndarray, p_WT: np.ndarray) -> RigidTransform:
    """A camera pose at ``p_WC`` whose optical axis (``+z``) passes through ``p_WT``, with
    the image's ``+x`` horizontal (world ``z`` up) and ``+y`` pointing down.

    Raises:
        ValueError: if the points coincide or the axis is vertical (no horizontal ``+x``).
    """
    p_WC, p_WT = np.asarray(p_WC, dtype=float), np.asarray(p_WT, dtype=float)
    z = p_WT - p_WC
    if np.linalg.norm(z) < 1e-9:
        raise ValueError("look_at: the camera and the point it looks at coincide")
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        raise ValueError("look_at: the optical axis is vertical; tilt it a little")
    x = x / np.linalg.norm(x)
    return RigidTransform(RotationMatrix(np.column_stack([x, np.cross(z, x), z])), p_WC)


@dataclass(frozen=True)
class DepthCameraSpec:
    """A depth camera fixed in the world.

    Attributes:
        name: Unique name (port names ``depth_image_<name>``, ``label_image_<name>``).
        X_WC: Camera pose (Drake's camera frame: ``+z`` out of the lens, ``+y`` down).
        width, height: Image size (pixels).
        fov_y: Vertical field of view (rad), in (0, π).
        rate: Frames per second (Hz), > 0.
        depth_range: Valid depths ``(min, max)`` (m).
    """

    name: str
    X_WC: RigidTransform
    width: int = 320
    height: int = 240
    fov_y: float = math.radians(60.0)
    rate: float = 10.0
    depth_range: tuple[float, float] = (0.1, 3.0)

    def __post_init__(self) -> None:
        where = f"camera {self.name!r}"
        if not self.name:
            raise ValueError("DepthCameraSpec: name must not be empty")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"{where}: width and height must be >= 1")
        if not (0.0 < self.fov_y < math.pi):
            raise ValueError(f"{where}: fov_y must be in (0, π) rad, got {self.fov_y}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"{where}: rate must be > 0 Hz, got {self.rate}")
        lo, hi = self.depth_range
        if not (_NEAR_CLIP < lo < hi < math.inf):
            raise ValueError(f"{where}: depth_range must satisfy {_NEAR_CLIP} < min < max")

    def camera_info(self) -> CameraInfo:
        """Drake's intrinsics (principal point at the image centre)."""
        return CameraInfo(self.width, self.height, self.fov_y)

    def pinhole(self) -> PinholeCamera:
        """The camera as the voxel map sees it."""
        info = self.camera_info()
        X = self.X_WC
        return PinholeCamera(
            self.width,
            self.height,
            info.focal_x(),
            info.focal_y(),
            info.center_x(),
            info.center_y(),
            X.rotation().matrix(),
            X.translation(),
            *self.depth_range,
        )


def add_depth_cameras(
    builder: DiagramBuilder, scene_graph: SceneGraph, cameras: list[DepthCameraSpec]
) -> list[RgbdSensor]:
    """Adds one ``RgbdSensor`` per camera (VTK renderer, headless), fixed in the world.

    The renderer :data:`RENDERER_NAME` is added to ``scene_graph`` when missing; it renders
    the geometries with the perception role (``RegisterVisualGeometry`` of a
    MultibodyPlant gives it).

    Returns:
        The sensors, named ``camera_<name>``, their query inputs connected.

    Raises:
        ValueError: for repeated camera names.
    """
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"camera names must be unique, got {names}")
    if not scene_graph.HasRenderer(RENDERER_NAME):
        scene_graph.AddRenderer(RENDERER_NAME, MakeRenderEngineVtk(RenderEngineVtkParams()))
    sensors = []
    for spec in cameras:
        lo, hi = spec.depth_range
        core = RenderCameraCore(
            RENDERER_NAME,
            spec.camera_info(),
            ClippingRange(_CLIP_FRACTION * lo, hi / _CLIP_FRACTION),
            RigidTransform(),
        )
        sensor = builder.AddNamedSystem(
            f"camera_{spec.name}",
            RgbdSensor(
                scene_graph.world_frame_id(), spec.X_WC, DepthRenderCamera(core, DepthRange(lo, hi))
            ),
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        sensors.append(sensor)
    return sensors


def body_labels(plant: MultibodyPlant, scene_graph: SceneGraph, bodies: list) -> list[int]:
    """The render labels of the perception geometries attached to ``bodies``.

    Read from each geometry's ``("label", "id")`` perception property (MultibodyPlant
    gives its visual geometry the label of its body's index), so they are what the
    renderer writes into the label image.
    """
    inspector = scene_graph.model_inspector()
    frames = {plant.GetBodyFrameIdOrThrow(b.index()) for b in bodies}
    labels = set()
    for gid in inspector.GetGeometryIds(
        GeometrySet(inspector.GetAllGeometryIds()), Role.kPerception
    ):
        if inspector.GetFrameId(gid) not in frames:
            continue
        props = inspector.GetPerceptionProperties(gid)
        if props.HasProperty("label", "id"):
            labels.add(int(props.GetProperty("label", "id")))
    return sorted(labels)


@dataclass
class MapperTimes:
    """Wall-clock seconds of one camera update of a :class:`VoxelMapper`.

    Attributes:
        time: Simulated time of the update (s).
        cameras: Names of the cameras rendered.
        render: Rendering (the depth and label images).
        fuse: Points, integration and the distance representation.
        voxels: Occupied voxels after the update.
    """

    time: float
    cameras: tuple[str, ...]
    render: float
    fuse: float
    voxels: int


@dataclass
class _MapperState:
    """The mapper's abstract state: immutable snapshots, shared rather than copied.

    ``rendered`` holds each camera's last frame time, so that an initialization event and
    a periodic one at the same time integrate a camera once (a second integration of the
    same view would count its free-space evidence twice).
    """

    voxel_map: VoxelMap
    representation: object
    rendered: dict = field(default_factory=dict)

    def __deepcopy__(self, memo) -> _MapperState:
        return _MapperState(self.voxel_map, self.representation, dict(self.rendered))


@dataclass
class MapperConfig:
    """Parameters of a :class:`VoxelMapper`.

    Attributes:
        voxel_size: Voxel edge (m).
        workspace: ``(lower, upper)`` corners of the mapped box (m).
        clear_after: See-through misses that remove a voxel (:class:`VoxelMap`).
        max_age: Remove voxels not hit for this long (s); 0: never by age.
        representation: ``"points"`` (:class:`PointSetDistance`, the default) or
            ``"grid"`` (:class:`GridDistance`).
        query_radius: Distances beyond this are not needed (m).
        known_margin: Points closer than this to the known geometry are dropped (m).
        options: Extra keyword arguments of the representation (e.g. ``softmin``).
    """

    voxel_size: float = 0.01
    workspace: tuple = DEFAULT_WORKSPACE
    clear_after: int = 2
    max_age: float = 0.0
    representation: str = "points"
    query_radius: float = DEFAULT_QUERY_RADIUS
    known_margin: float | None = None
    options: dict = field(default_factory=dict)


class VoxelMapper(LeafSystem):
    """Fuses depth cameras into a voxel map at the camera rates; outputs its distances.

    .. pydrake_system::

        name: VoxelMapper
        input_ports:
        - depth_image_<camera> (one per camera)
        - label_image_<camera> (one per camera)
        output_ports:
        - perceived_obstacles
        - voxel_map

    ``perceived_obstacles`` is the distance representation of the current map (a
    :class:`~rmp_drake.geometry.point_set_distance.PointSetDistance` or
    :class:`~rmp_drake.geometry.point_set_distance.GridDistance`), ``voxel_map`` the
    :class:`~rmp_drake.geometry.voxel_map.VoxelMap`. Both change only at the update events:
    one at initialization (every camera) and one periodic event per camera rate (the
    cameras with that rate), each of which evaluates the image inputs — so the cameras
    render only then. A pixel is an obstacle point when its label is not one of
    ``robot_labels`` nor a reserved label (e.g. the empty background).

    Args:
        cameras: The cameras (their images come from the sensors of
            :func:`add_depth_cameras`).
        robot_labels: Render labels of the robot's geometry (:func:`body_labels`).
        config: Map and representation parameters.
        known: Optional ``points (N, 3) -> φ (N,)``: signed distance to geometry the
            controller knows; points within ``config.known_margin`` (default: one voxel)
            of it are dropped.
        initial_map: Start from this map (e.g. the end of a previous run) instead of empty.
        record: Keep every update's map in :attr:`history` (for playback).

    Raises:
        ValueError: for no camera, a bad configuration, or an initial map of another grid.
    """

    def __init__(
        self,
        cameras: list[DepthCameraSpec],
        robot_labels: list[int],
        config: MapperConfig | None = None,
        known=None,
        initial_map: VoxelMap | None = None,
        record: bool = False,
    ) -> None:
        super().__init__()
        if not cameras:
            raise ValueError("VoxelMapper: needs at least one camera")
        config = config or MapperConfig()
        if config.representation not in REPRESENTATIONS:
            raise ValueError(
                f"VoxelMapper: representation {config.representation!r} is not valid; "
                f"valid: {list(REPRESENTATIONS)}"
            )
        self.config, self.cameras = config, list(cameras)
        lower, upper = config.workspace
        empty = VoxelMap(lower, upper, config.voxel_size, config.clear_after, config.max_age)
        if initial_map is not None:
            if initial_map.shape != empty.shape or not np.allclose(initial_map.lower, empty.lower):
                raise ValueError("VoxelMapper: initial_map has another grid than config")
            empty = initial_map
        self._pinholes = {c.name: c.pinhole() for c in cameras}
        self._robot_labels = np.array(sorted(set(robot_labels)), dtype=np.int64)
        margin = config.voxel_size if config.known_margin is None else config.known_margin
        self._drop = None if known is None else (lambda p: np.asarray(known(p)) < margin)
        self._ports = {}
        for c in cameras:
            depth = self.DeclareAbstractInputPort(
                f"depth_image_{c.name}", AbstractValue.Make(ImageDepth32F())
            )
            label = self.DeclareAbstractInputPort(
                f"label_image_{c.name}", AbstractValue.Make(ImageLabel16I())
            )
            self._ports[c.name] = (depth, label)
        initial = _MapperState(empty, self._represent(empty))
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "perceived_obstacles",
            lambda: AbstractValue.Make(initial.representation),
            lambda ctx, out: out.set_value(self._current(ctx).representation),
            prerequisites_of_calc=ticket,
        )
        self.DeclareAbstractOutputPort(
            "voxel_map",
            lambda: AbstractValue.Make(empty),
            lambda ctx, out: out.set_value(self._current(ctx).voxel_map),
            prerequisites_of_calc=ticket,
        )
        names = [c.name for c in cameras]
        self.DeclareInitializationUnrestrictedUpdateEvent(
            lambda ctx, state: self._update(ctx, state, names)
        )
        by_period: dict[float, list[str]] = {}
        for c in cameras:
            by_period.setdefault(1.0 / c.rate, []).append(c.name)
        for period, group in by_period.items():
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                period, 0.0, lambda ctx, state, group=group: self._update(ctx, state, group)
            )
        # Instrumentation, not state: appended by the update events of every context of
        # this system (a run uses one), for reports and playback.
        #: Timing of every update (:class:`MapperTimes`).
        self.times: list[MapperTimes] = []
        #: ``(time, map)`` of every update, when ``record``.
        self.history: list[tuple[float, VoxelMap]] = []
        self._record = record

    def _current(self, context) -> _MapperState:
        return context.get_abstract_state(self._state).get_value()

    def _represent(self, voxel_map: VoxelMap):
        c = self.config
        if c.representation == "grid":
            return GridDistance(voxel_map, query_radius=c.query_radius, **c.options)
        return PointSetDistance.from_map(voxel_map, query_radius=c.query_radius, **c.options)

    def frames(self, context, names: list[str]) -> list[DepthFrame]:
        """Renders the named cameras now and returns their frames (obstacle pixels marked)."""
        out = []
        for name in names:
            depth_port, label_port = self._ports[name]
            depth = np.asarray(depth_port.Eval(context).data, dtype=float)[:, :, 0]
            label = np.asarray(label_port.Eval(context).data)[:, :, 0].astype(np.int64)
            obstacle = label <= int(RenderLabel.kMaxUnreserved)
            if self._robot_labels.size:
                obstacle &= ~np.isin(label, self._robot_labels)
            out.append(DepthFrame(self._pinholes[name], depth, obstacle))
        return out

    def _update(self, context, state, names: list[str]):
        # Simultaneous events (cameras of different rates, initialization) update the same
        # ``state`` in turn, all from the same context: read what the previous one wrote.
        value = state.get_mutable_abstract_state(int(self._state))
        current = value.get_value()
        t = context.get_time()
        names = [n for n in names if current.rendered.get(n) != t]
        if not names:
            return EventStatus.DidNothing()
        start = time.perf_counter()
        frames = self.frames(context, names)
        rendered = time.perf_counter()
        voxel_map = current.voxel_map.integrate(frames, t, self._drop)
        new = _MapperState(
            voxel_map, self._represent(voxel_map), {**current.rendered, **dict.fromkeys(names, t)}
        )
        value.set_value(new)
        done = time.perf_counter()
        self.times.append(
            MapperTimes(t, tuple(names), rendered - start, done - rendered, len(voxel_map))
        )
        if self._record:
            self.history.append((t, voxel_map))
        return EventStatus.Succeeded()

    def voxel_map(self, context) -> VoxelMap:
        """The current map in this system's ``context``."""
        return self._current(context).voxel_map


def add_perception(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    cameras: list[DepthCameraSpec],
    robot_labels: list[int],
    controller=None,
    **mapper_args,
) -> VoxelMapper:
    """Adds the cameras and a :class:`VoxelMapper` fed by them.

    Args:
        builder: The builder holding ``scene_graph``.
        scene_graph: The scene (rendered with its perception geometry).
        cameras: The cameras.
        robot_labels: Render labels of the robot (:func:`body_labels`).
        controller: A controller with a ``perceived_obstacles`` input to connect
            (:meth:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder.add_perceived_obstacles`).
        **mapper_args: Passed to :class:`VoxelMapper` (``config``, ``known``, ...).

    Returns:
        The mapper (named ``voxel_mapper``).
    """
    sensors = add_depth_cameras(builder, scene_graph, cameras)
    mapper = builder.AddNamedSystem(
        "voxel_mapper", VoxelMapper(cameras, robot_labels, **mapper_args)
    )
    for spec, sensor in zip(cameras, sensors, strict=True):
        builder.Connect(
            sensor.depth_image_32F_output_port(), mapper.GetInputPort(f"depth_image_{spec.name}")
        )
        builder.Connect(
            sensor.label_image_output_port(), mapper.GetInputPort(f"label_image_{spec.name}")
        )
    if controller is not None:
        builder.Connect(
            mapper.GetOutputPort("perceived_obstacles"),
            controller.GetInputPort("perceived_obstacles"),
        )
    return mapper
