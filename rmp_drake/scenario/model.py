"""The scenario data model: the dataclasses a scenario file is read into, and their limits.

:mod:`rmp_drake.scenario.io` reads and writes them (and re-exports every public name
here); :mod:`rmp_drake.scenario.validation` checks them. The module deliberately does
not use ``from __future__ import annotations``: pydrake's typed YAML reads
``dataclasses.fields(...).type``, which must be real types, not strings.

World frame conventions: z up, the table top at z = 0, the robot at the origin
facing +x, its right arm on the y < 0 side.
"""

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

from rmp_drake.scenario.safe_yaml import ScenarioError

#: Valid ``Target.arm`` values.
ARM_NAMES: tuple[str, ...] = ("right", "left")
#: Valid ``ControllerConfig.kind`` values.
CONTROLLER_KINDS: tuple[str, ...] = ("rmpflow", "pf_basic", "pf_nonlinear")
#: Valid ``ControllerConfig.scaling`` values (experiment protocol: none, low (3, 10),
#: med (5, 50), high (10, 100)).
SCALINGS: tuple[str, ...] = ("none", "low", "med", "high")
#: Largest ``ControllerConfig.control_period`` (s): the leaves are tuned for 1–20 ms.
MAX_CONTROL_PERIOD = 0.05
#: Valid ``Scenario.mode`` values: ``"trials"``: every phase is an independent trial
#: started from ``q0`` (the benchmark); ``"sequence"``: the phases are pursued one
#: after another in one run (the demo).
MODES: tuple[str, ...] = ("trials", "sequence")
#: Valid ``MovingSphere.path`` values.
MOVING_PATHS: tuple[str, ...] = ("line", "circle")
#: How far (m) a circle's start point ``p_WB`` may lie off the plane through its centre
#: normal to ``axis`` (the files keep 5 decimals).
CIRCLE_PLANE_TOLERANCE = 1e-6
#: Fields written only when not empty (added after the first files were stored: an
#: empty one is left out, so those files still round-trip byte for byte).
_OMITTED_WHEN_EMPTY: tuple[str, ...] = ("moving_obstacles",)
#: Valid ``Perception.table`` values: ``"known"``: the controller is given the table and
#: its points are removed from the camera data; ``"seen"``: the table is perceived too.
PERCEPTION_TABLE_MODES: tuple[str, ...] = ("known", "seen")
#: Valid ``Perception.representation`` values (rmp_drake.perception.voxel_mapper.REPRESENTATIONS).
PERCEPTION_REPRESENTATIONS: tuple[str, ...] = ("points", "grid")
#: Largest camera image edge (pixels) and rate (Hz): rendering costs ~30 ms per image.
MAX_IMAGE_SIZE = 1280
MAX_CAMERA_RATE = 100.0
#: Range of ``Perception.voxel_size`` (m).
VOXEL_SIZE_RANGE = (0.004, 0.1)
#: Length of ``Scenario.q0`` (the YuMi's 14 arm joints).
NUM_POSITIONS = 14
#: Joints per arm.
ARM_POSITIONS = 7


def _fail(path: str, what: str) -> typing.NoReturn:
    raise ScenarioError(f"{path}: {what}", field=path)


def _required(**kwargs: Any) -> Any:
    """A dataclass field that must be present in a YAML file."""
    return field(metadata={"required": True}, **kwargs)


@dataclass
class Box:
    """An axis-aligned box welded to world (the table).

    Attributes:
        name: unique object name (geometry name ``obstacle::<name>``). Required.
        p_WB: centre of the box in world (m), 3 values. Required.
        size: edge lengths along world x, y, z (m), 3 positive values. Required.
    """

    name: str = _required(default="")
    p_WB: list[float] = _required(default_factory=list)
    size: list[float] = _required(default_factory=list)


@dataclass
class Cylinder:
    """A vertical cylinder (axis = world z) welded to world.

    Attributes:
        name: unique object name (geometry name ``obstacle::<name>``). Required.
        p_WC: centre of the cylinder in world (m), 3 values. Required.
        radius: radius (m), > 0. Required.
        length: length along z (m), > 0. Required. A cylinder standing on the
            table has ``p_WC[2] == length / 2``.
    """

    name: str = _required(default="")
    p_WC: list[float] = _required(default_factory=list)
    radius: float = _required(default=0.0)
    length: float = _required(default=0.0)


@dataclass
class MovingSphere:
    """A sphere moving on a time-parameterized path; ``t`` is the scenario's time (s),
    which runs on across phases (and trials).

    Attributes:
        name: unique object name (geometry name ``obstacle::<name>``). Required.
        radius: sphere radius (m), > 0. Required.
        path: ``"line"`` or ``"circle"`` (:data:`MOVING_PATHS`). Required.
        p_WA: line: one end; circle: its centre (m), 3 values. Required.
        p_WB: line: the other end; circle: the sphere's centre at ``t = 0``, on the
            circle (m), 3 values, different from ``p_WA``. Required.
        period: duration of one cycle (s), > 0. A line is swept ``A → B → A`` as
            ``p(t) = A + (B − A)(1 − cos 2πt/T)/2`` (at rest at the ends, starting at
            ``A``); a circle is run at constant speed, ``p(t) = A + R(â, 2πt/T)(B − A)``.
            Required.
        axis: circle only (empty for a line): the normal ``â`` of the circle's plane,
            3 values, not zero; ``p_WB − p_WA`` must be normal to it (within
            :data:`CIRCLE_PLANE_TOLERANCE`). The sphere turns counter-clockwise about it.
    """

    name: str = _required(default="")
    radius: float = _required(default=0.0)
    path: str = _required(default="")
    p_WA: list[float] = _required(default_factory=list)
    p_WB: list[float] = _required(default_factory=list)
    period: float = _required(default=0.0)
    axis: list[float] = field(default_factory=list)


@dataclass
class Target:
    """A target for one arm's tool-centre-point (TCP) frame.

    Attributes:
        name: unique target name. Required.
        arm: ``"right"`` or ``"left"``. Required.
        p_WT: target position of the TCP in world (m), 3 values. Required.
        rpy_WT: empty for a position-only target, or 3 values: roll-pitch-yaw
            (fixed X-Y-Z, rad) of the desired TCP orientation in world.
        phase: targets of the same phase are pursued simultaneously (at most one
            per arm); see ``Scenario.mode``.
        q_ik: empty, or a reachability certificate written by the generator: 7
            joint values of the target's arm (chain order) that put its TCP on
            the target without collision, with the arms without a target in this
            phase at ``q0`` (checked by ``rmp_drake.benchmark.protocol``). Not an
            input of the controllers.
    """

    name: str = _required(default="")
    arm: str = _required(default="")
    p_WT: list[float] = _required(default_factory=list)
    rpy_WT: list[float] = field(default_factory=list)
    phase: int = 0
    q_ik: list[float] = field(default_factory=list)


@dataclass
class ControllerConfig:
    """Which controller drives the robot.

    Attributes:
        kind: one of :data:`CONTROLLER_KINDS` (``rmpflow``, ``pf_basic``,
            ``pf_nonlinear``).
        scaling: potential-field weight scaling, one of :data:`SCALINGS`.
        control_period: period (s) of the fixed-rate kinematic drive, which samples
            ``q̈`` and holds it (zero-order hold) for one period; the log then has one
            sample per control step. 0 selects the continuous drive integrated by
            Drake's error-controlled integrator, logged every ``time_step``.
    """

    kind: str = "rmpflow"
    scaling: str = "none"
    control_period: float = 0.004


@dataclass
class DepthCamera:
    """A depth camera fixed in the world (rendered, headless, by Drake's VTK engine).

    Attributes:
        name: unique camera name. Required.
        p_WC: camera position in world (m), 3 values. Required.
        look_at: a point on its optical axis (m), 3 values; the image's horizontal
            axis is horizontal in the world, so the axis must not be vertical. Required.
        width: image width (pixels), 1 to :data:`MAX_IMAGE_SIZE`.
        height: image height (pixels), 1 to :data:`MAX_IMAGE_SIZE`.
        fov_y: vertical field of view (rad), in (0, π).
        rate: frames per second (Hz), in (0, :data:`MAX_CAMERA_RATE`].
        depth_range: nearest and farthest measured depth (m), 2 values,
            0.02 <= min < max <= 20.
    """

    name: str = _required(default="")
    p_WC: list[float] = _required(default_factory=list)
    look_at: list[float] = _required(default_factory=list)
    width: int = 320
    height: int = 240
    fov_y: float = 1.0
    rate: float = 10.0
    depth_range: list[float] = field(default_factory=lambda: [0.1, 3.0])


@dataclass
class Perception:
    """Obstacles seen through depth cameras instead of given to the controller.

    The cylinders are rendered, fused into a voxel map and avoided through the distances
    to it (docs/perception.md); points on the robot are removed by their render labels.

    Attributes:
        cameras: the cameras (at least one). Required.
        table: ``"known"`` (the controller is given the table; its points are dropped)
            or ``"seen"`` (perceived like the cylinders), see
            :data:`PERCEPTION_TABLE_MODES`.
        voxel_size: voxel edge of the map (m), in :data:`VOXEL_SIZE_RANGE`.
        clear_after: a voxel not seen again is removed after the cameras have seen
            through it this many times (an integer >= 1).
        max_age: voxels not seen for this long are removed (s); 0: never by age.
        representation: distances from the map, ``"points"`` (closest points, the
            default) or ``"grid"`` (distance transform), see
            :data:`PERCEPTION_REPRESENTATIONS`.
    """

    cameras: list[DepthCamera] = _required(default_factory=list)
    table: str = "known"
    voxel_size: float = 0.01
    clear_after: int = 2
    max_age: float = 0.0
    representation: str = "points"


@dataclass
class Scenario:
    """A complete scene + task description.

    Attributes:
        name: scenario name. Required.
        seed: the seed it was generated from (reproducibility). Required.
        table: the table (a box whose top is the z = 0 plane). Required.
        obstacles: the cylinders (may be an empty list). Required.
        moving_obstacles: spheres moving on time-parameterized paths (optional; written
            only when not empty).
        targets: the targets (at least one). Required.
        q0: initial (ready) posture, 14 values in the plant's position order
            (``rmp_drake.yumi.model.YUMI_POSITION_NAMES``). Required.
        controller: controller selection.
        mode: ``"trials"`` or ``"sequence"`` (see :data:`MODES`).
        duration: time limit of one trial / phase (s), > 0.
        time_step: logging (and checking) period (s) of the continuous drive,
            0 < time_step <= duration; with a fixed ``controller.control_period`` the
            log has one sample per control step instead.
        perception: ``None`` (the controller is given every obstacle), or the cameras
            the obstacles are seen through (:class:`Perception`). Optional; written
            only when set.
        description: free text.
    """

    name: str = _required(default="")
    seed: int = _required(default=0)
    table: Box = _required(default_factory=Box)
    obstacles: list[Cylinder] = _required(default_factory=list)
    moving_obstacles: list[MovingSphere] = field(default_factory=list)
    targets: list[Target] = _required(default_factory=list)
    q0: list[float] = _required(default_factory=list)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    mode: str = "trials"
    duration: float = 5.0
    time_step: float = 0.002
    perception: Perception | None = None
    description: str = ""


def required_fields(cls: type) -> list[str]:
    """Return the names of the fields of a scenario dataclass that a file must give.

    Args:
        cls: one of :class:`Scenario`, :class:`Box`, :class:`Cylinder`,
            :class:`MovingSphere`, :class:`Target`, :class:`ControllerConfig`,
            :class:`Perception`, :class:`DepthCamera`.
    """
    return [f.name for f in dataclasses.fields(cls) if f.metadata.get("required", False)]


def targets_by_phase(scenario: Scenario) -> dict[int, list[Target]]:
    """Group a scenario's targets by phase.

    Args:
        scenario: the scenario.

    Returns:
        Map phase -> targets of that phase (file order), phases in increasing order.
    """
    out: dict[int, list[Target]] = {}
    for tg in sorted(scenario.targets, key=lambda t: t.phase):
        out.setdefault(tg.phase, []).append(tg)
    return out
