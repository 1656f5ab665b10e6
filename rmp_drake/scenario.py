"""Scenario files: the table, the cylindrical obstacles, moving spheres, the targets, the
controller and, optionally, the depth cameras the obstacles are seen through.

A scenario is a YAML file read into the dataclasses below with pydrake's typed
YAML (:func:`pydrake.common.yaml.yaml_load_typed`), and written with
:func:`pydrake.common.yaml.yaml_dump_typed`.

Loading (:func:`load_scenario`) first reads the file safely
(:mod:`rmp_drake.scenario_file`: size limit, UTF-8 only, a scan of the YAML events
refusing alias bombs, duplicate keys and more before anything is expanded), then
refuses an empty file or one with only comments.

pydrake's loader alone names the field for an unknown key and for most scalar
type mismatches, but it fills a *missing* field silently with its default and
fails without naming the field for e.g. ``radius: abc`` (a bare ``ValueError``
from ``float()``) or a scalar where a list is expected (``TypeError``). So the
raw YAML tree is then checked against the dataclass schema (unknown keys, missing
required fields, types), reporting the full path of the field (e.g.
``targets[3].p_WT``), then loaded with pydrake, then checked by
:func:`validate_scenario`. Every error is a :class:`ScenarioError` (a
``ValueError``) whose message is one line; every value it quotes is cut to
:data:`MAX_QUOTED_CHARS` characters (:func:`quote_value`).

Geometry and reachability (is ``q0`` in collision, can the targets be reached) are
checked by :mod:`rmp_drake.preflight` (before every run) and
:mod:`rmp_drake.scenario_check` (the benchmark protocol).

The module deliberately does not use ``from __future__ import annotations``:
pydrake's typed YAML reads ``dataclasses.fields(...).type``, which must be real
types, not strings.

Every dataclass field has a Python default (pydrake's loader default-constructs
the classes), but fields marked *required* (see :func:`required_fields`) must be
present in a file; the others may be omitted. ``Scenario.perception`` is optional
(``None`` when absent): pydrake's writer leaves a ``None`` field out, so the files
stored before it existed load and are written back unchanged.

World frame conventions: z up, the table top at z = 0, the robot at the origin
facing +x, its right arm on the y < 0 side.
"""

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from rmp_drake.scenario_file import (
    MAX_QUOTED_CHARS,
    MAX_SCENARIO_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    ScenarioError,
    cut_text,
    display_path,
    load_yaml_tree,
    one_line,
    quote_value,
    read_scenario_text,
)

__all__ = [
    "ARM_NAMES",
    "ARM_POSITIONS",
    "Box",
    "CONTROLLER_KINDS",
    "ControllerConfig",
    "Cylinder",
    "DepthCamera",
    "MAX_QUOTED_CHARS",
    "MAX_SCENARIO_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MODES",
    "MOVING_PATHS",
    "MovingSphere",
    "NUM_POSITIONS",
    "PERCEPTION_REPRESENTATIONS",
    "PERCEPTION_TABLE_MODES",
    "Perception",
    "SCALINGS",
    "Scenario",
    "ScenarioError",
    "Target",
    "display_path",
    "load_scenario",
    "quote_value",
    "read_scenario_text",
    "required_fields",
    "save_scenario",
    "scenario_from_yaml",
    "scenario_to_yaml",
    "targets_by_phase",
    "validate_scenario",
]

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
#: Valid ``Perception.representation`` values (rmp_drake.drake.perception.REPRESENTATIONS).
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
            phase at ``q0`` (checked by ``rmp_drake.scenario_check``). Not an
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
            (``rmp_drake.yumi.YUMI_POSITION_NAMES``). Required.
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


# ----------------------------------------------------------------------------
# Structural check of the raw YAML tree.


def _type_name(value: Any) -> str:
    return type(value).__name__


def _check_tree(value: Any, schema: Any, path: str) -> None:
    """Raise ScenarioError if the raw YAML ``value`` does not fit ``schema``."""
    if schema is str:
        if not isinstance(value, str):
            _fail(path, f"expected a string, got {_type_name(value)} {quote_value(value)}")
        return
    if schema in (int, float):
        ok = False
        if isinstance(value, bool):
            ok = False
        elif isinstance(value, int):
            ok = True
        elif isinstance(value, float):
            ok = schema is float or value.is_integer()
        elif isinstance(value, str):
            try:
                schema(value)
                ok = True
            except ValueError:
                ok = False
        if not ok:
            _fail(
                path,
                f"expected {'an integer' if schema is int else 'a number'},"
                f" got {_type_name(value)} {quote_value(value)}",
            )
        return
    origin = typing.get_origin(schema)
    if origin in (typing.Union, types.UnionType):  # X | None: absent or null, else an X
        (item,) = [a for a in typing.get_args(schema) if a is not type(None)]
        if value is not None:
            _check_tree(value, item, path)
        return
    if origin is list:
        (item,) = typing.get_args(schema)
        if not isinstance(value, list):
            _fail(path, f"expected a list, got {_type_name(value)} {quote_value(value)}")
        for k, sub in enumerate(value):
            _check_tree(sub, item, f"{path}[{k}]")
        return
    if dataclasses.is_dataclass(schema):
        if not isinstance(value, dict):
            _fail(
                path or "the document",
                f"expected a mapping ({schema.__name__}),"
                f" got {_type_name(value)} {quote_value(value)}",
            )
        hints = typing.get_type_hints(schema)
        names = [f.name for f in dataclasses.fields(schema)]
        prefix = f"{path}." if path else ""
        for key in value:
            if key not in names:
                where = prefix + (key if isinstance(key, str) else quote_value(key))
                _fail(
                    cut_text(where),
                    f"unknown field of {schema.__name__}; valid fields: {', '.join(names)}",
                )
        for name in required_fields(schema):
            if name not in value:
                _fail(
                    f"{prefix}{name}",
                    f"missing required field of {schema.__name__}"
                    f" (required: {', '.join(required_fields(schema))})",
                )
        for key, sub in value.items():
            _check_tree(sub, hints[key], f"{prefix}{key}")
        return
    raise TypeError(f"unsupported schema type {schema!r} at {path}")  # pragma: no cover


# ----------------------------------------------------------------------------
# Semantic validation.


def _finite_vector(values: list[float], n: int | tuple[int, ...], path: str) -> None:
    sizes = (n,) if isinstance(n, int) else n
    if len(values) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        _fail(path, f"expected {want} values, got {len(values)}: {quote_value(values)}")
    for k, v in enumerate(values):
        if not math.isfinite(v):
            _fail(f"{path}[{k}]", f"must be finite, got {v}")


def _choice(value: str, valid: tuple[str, ...], path: str) -> None:
    if value not in valid:
        _fail(path, f"{quote_value(value)} is not valid; valid values: {list(valid)}")


def _positive(value: float, path: str) -> None:
    if not (math.isfinite(value) and value > 0):
        _fail(path, f"must be a finite number > 0, got {value}")


def validate_scenario(scenario: Scenario) -> None:
    """Check a scenario's values (not its geometry or reachability).

    Checks: non-empty unique names; vector lengths (3 for positions and sizes,
    0 or 3 for ``rpy_WT``, 0 or 7 for ``q_ik``, :data:`NUM_POSITIONS` for ``q0``;
    a moving sphere's ``axis`` 3 for a circle, 0 for a line);
    finite numbers;
    radius, length, sizes, period, duration and time_step > 0 and time_step <= duration;
    arm, controller kind, scaling, mode and path among their valid values; phase >= 0;
    at most one target per arm and phase; at least one target; a moving sphere's ends
    (or centre and start) distinct, a circle's axis not zero and normal to its radius;
    moving spheres only with the ``rmpflow`` controller; and, with ``perception``, the
    rmpflow controller, at least one camera, unique camera names, cameras not looking
    straight up or down, image sizes, rates, fields of view, depth ranges, voxel size,
    ``clear_after`` and ``max_age`` in range, ``table`` and ``representation`` among
    their valid values.

    Args:
        scenario: the scenario.

    Raises:
        ScenarioError: naming the first offending field (e.g. ``targets[2].arm``)
            and, for names, listing the valid values.
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(f"expected a Scenario, got {type(scenario).__name__}")
    if not scenario.name:
        _fail("name", "must be a non-empty string")
    if isinstance(scenario.seed, bool) or not isinstance(scenario.seed, int):
        _fail("seed", f"expected an integer, got {quote_value(scenario.seed)}")
    names: dict[str, str] = {}

    def unique(name: str, path: str) -> None:
        if not name:
            _fail(path, "must be a non-empty string")
        if "::" in name:
            _fail(path, f"must not contain '::', got {quote_value(name)}")
        if name in names:
            _fail(path, f"duplicate name {quote_value(name)} (also {names[name]})")
        names[name] = path

    t = scenario.table
    unique(t.name, "table.name")
    _finite_vector(t.p_WB, 3, "table.p_WB")
    _finite_vector(t.size, 3, "table.size")
    for k, s in enumerate(t.size):
        _positive(s, f"table.size[{k}]")
    for k, c in enumerate(scenario.obstacles):
        p = f"obstacles[{k}]"
        unique(c.name, f"{p}.name")
        _finite_vector(c.p_WC, 3, f"{p}.p_WC")
        _positive(c.radius, f"{p}.radius")
        _positive(c.length, f"{p}.length")
    for k, m in enumerate(scenario.moving_obstacles):
        _validate_moving_sphere(m, f"moving_obstacles[{k}]", unique)
    if not scenario.targets:
        _fail("targets", "at least one target is required")
    target_names: dict[str, str] = {}
    slots: dict[tuple[int, str], str] = {}
    for k, tg in enumerate(scenario.targets):
        p = f"targets[{k}]"
        if not tg.name:
            _fail(f"{p}.name", "must be a non-empty string")
        if tg.name in target_names:
            _fail(
                f"{p}.name",
                f"duplicate target name {quote_value(tg.name)} (also {target_names[tg.name]})",
            )
        target_names[tg.name] = p
        _choice(tg.arm, ARM_NAMES, f"{p}.arm")
        _finite_vector(tg.p_WT, 3, f"{p}.p_WT")
        _finite_vector(tg.rpy_WT, (0, 3), f"{p}.rpy_WT")
        _finite_vector(tg.q_ik, (0, ARM_POSITIONS), f"{p}.q_ik")
        if isinstance(tg.phase, bool) or not isinstance(tg.phase, int) or tg.phase < 0:
            _fail(f"{p}.phase", f"must be an integer >= 0, got {quote_value(tg.phase)}")
        slot = (tg.phase, tg.arm)
        if slot in slots:
            _fail(
                f"{p}.phase",
                f"a second target for the {tg.arm} arm in phase {tg.phase}"
                f" (also {slots[slot]}); at most one target per arm and phase",
            )
        slots[slot] = p
    _finite_vector(scenario.q0, NUM_POSITIONS, "q0")
    _choice(scenario.controller.kind, CONTROLLER_KINDS, "controller.kind")
    if scenario.moving_obstacles and scenario.controller.kind != "rmpflow":
        _fail(
            "moving_obstacles",
            f"only the rmpflow controller reads moving obstacles; controller.kind is"
            f" {quote_value(scenario.controller.kind)}",
        )
    _choice(scenario.controller.scaling, SCALINGS, "controller.scaling")
    period = scenario.controller.control_period
    if not (math.isfinite(period) and 0.0 <= period <= MAX_CONTROL_PERIOD):
        _fail(
            "controller.control_period",
            f"must be in [0, {MAX_CONTROL_PERIOD}] s (0: continuous), got {period}",
        )
    _choice(scenario.mode, MODES, "mode")
    _positive(scenario.duration, "duration")
    _positive(scenario.time_step, "time_step")
    if scenario.time_step > scenario.duration:
        _fail("time_step", f"must be <= duration ({scenario.duration}), got {scenario.time_step}")
    if scenario.perception is not None:
        if scenario.controller.kind != "rmpflow":
            _fail(
                "perception",
                f"only the rmpflow controller reads perceived obstacles; controller.kind is"
                f" {quote_value(scenario.controller.kind)}",
            )
        _validate_perception(scenario.perception, "perception")


def _integer(value: Any, low: int, high: float, path: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        _fail(path, f"must be an integer in [{low}, {high:g}], got {quote_value(value)}")


def _validate_perception(perception: Perception, path: str) -> None:
    if not perception.cameras:
        _fail(f"{path}.cameras", "at least one camera is required")
    names: dict[str, str] = {}
    for k, camera in enumerate(perception.cameras):
        p = f"{path}.cameras[{k}]"
        if not camera.name or "::" in camera.name:
            _fail(
                f"{p}.name",
                f"must be a non-empty string without '::', got {quote_value(camera.name)}",
            )
        if camera.name in names:
            _fail(
                f"{p}.name",
                f"duplicate camera name {quote_value(camera.name)} (also {names[camera.name]})",
            )
        names[camera.name] = p
        _finite_vector(camera.p_WC, 3, f"{p}.p_WC")
        _finite_vector(camera.look_at, 3, f"{p}.look_at")
        axis = [b - a for a, b in zip(camera.p_WC, camera.look_at, strict=True)]
        length = math.sqrt(sum(c * c for c in axis))
        if length == 0.0:
            _fail(f"{p}.look_at", "equals p_WC; it must be a point the camera looks at")
        if math.hypot(axis[0], axis[1]) < 1e-3 * length:
            _fail(f"{p}.look_at", "is straight above or below p_WC; tilt the optical axis")
        _integer(camera.width, 1, MAX_IMAGE_SIZE, f"{p}.width")
        _integer(camera.height, 1, MAX_IMAGE_SIZE, f"{p}.height")
        if not (math.isfinite(camera.fov_y) and 0.0 < camera.fov_y < math.pi):
            _fail(f"{p}.fov_y", f"must be in (0, pi) rad, got {camera.fov_y}")
        if not (math.isfinite(camera.rate) and 0.0 < camera.rate <= MAX_CAMERA_RATE):
            _fail(f"{p}.rate", f"must be in (0, {MAX_CAMERA_RATE:g}] Hz, got {camera.rate}")
        _finite_vector(camera.depth_range, 2, f"{p}.depth_range")
        near, far = camera.depth_range
        if not (0.02 <= near < far <= 20.0):
            _fail(
                f"{p}.depth_range",
                f"must satisfy 0.02 <= min < max <= 20 m, got {quote_value(camera.depth_range)}",
            )
    _choice(perception.table, PERCEPTION_TABLE_MODES, f"{path}.table")
    low, high = VOXEL_SIZE_RANGE
    if not (math.isfinite(perception.voxel_size) and low <= perception.voxel_size <= high):
        _fail(f"{path}.voxel_size", f"must be in [{low}, {high}] m, got {perception.voxel_size}")
    _integer(perception.clear_after, 1, 1000, f"{path}.clear_after")
    if not (math.isfinite(perception.max_age) and perception.max_age >= 0.0):
        _fail(
            f"{path}.max_age", f"must be a finite number >= 0 (0: never), got {perception.max_age}"
        )
    _choice(perception.representation, PERCEPTION_REPRESENTATIONS, f"{path}.representation")


def _validate_moving_sphere(m: MovingSphere, p: str, unique) -> None:
    unique(m.name, f"{p}.name")
    _positive(m.radius, f"{p}.radius")
    _choice(m.path, MOVING_PATHS, f"{p}.path")
    _finite_vector(m.p_WA, 3, f"{p}.p_WA")
    _finite_vector(m.p_WB, 3, f"{p}.p_WB")
    _positive(m.period, f"{p}.period")
    radius = [b - a for a, b in zip(m.p_WA, m.p_WB, strict=True)]
    length = math.sqrt(sum(c * c for c in radius))
    if length == 0.0:
        what = "the line's other end" if m.path == "line" else "a point on the circle"
        _fail(f"{p}.p_WB", f"equals p_WA; it must be {what}")
    if m.path == "line":
        if m.axis:
            _fail(f"{p}.axis", f"must be empty for a line, got {quote_value(m.axis)}")
        return
    _finite_vector(m.axis, 3, f"{p}.axis")
    norm = math.sqrt(sum(c * c for c in m.axis))
    if norm == 0.0:
        _fail(f"{p}.axis", "must not be zero")
    off_plane = abs(sum(a * r for a, r in zip(m.axis, radius, strict=True))) / norm
    if off_plane > CIRCLE_PLANE_TOLERANCE:
        _fail(
            f"{p}.p_WB",
            f"is {off_plane:.3g} m off the circle's plane (normal to axis through p_WA);"
            f" p_WB - p_WA must be normal to axis",
        )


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


# ----------------------------------------------------------------------------
# I/O.


def scenario_from_yaml(text: str, *, source: str = "<string>") -> Scenario:
    """Parse and validate a scenario from YAML text.

    Args:
        text: the YAML document.
        source: a name for error messages (e.g. the file name).

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: for text longer than :data:`MAX_SCENARIO_BYTES`, empty text,
            malformed or unsafe YAML (see
            :func:`rmp_drake.scenario_file.load_yaml_tree`), an unknown, missing or
            mistyped field, or an invalid value; the one-line message starts with
            ``source`` and names the field.
    """
    raw = load_yaml_tree(text, source=source)
    if raw is None:
        raise ScenarioError(
            f"{source}: is empty (no YAML content); expected a scenario mapping"
            f" with {', '.join(required_fields(Scenario))}"
        )
    try:
        _check_tree(raw, Scenario, "")
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}", field=e.field) from None
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except Exception as e:  # pragma: no cover - the tree check should catch these
        raise ScenarioError(f"{source}: {one_line(str(e), 160)}") from None
    try:
        validate_scenario(scenario)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}", field=e.field) from None
    return scenario


def load_scenario(path: Path | str) -> Scenario:
    """Load and validate a scenario file.

    Args:
        path: the YAML file.

    Returns:
        The scenario.

    Raises:
        ScenarioError: for a file that is missing, a folder, unreadable, too large or
            not UTF-8 (:func:`rmp_drake.scenario_file.read_scenario_text`), malformed
            YAML, or an unknown, missing or mistyped field or an invalid value, naming
            the file and the field.
    """
    return scenario_from_yaml(read_scenario_text(path), source=display_path(path))


def scenario_to_yaml(scenario: Scenario) -> str:
    """Validate a scenario and return it as YAML text (pydrake's ``yaml_dump_typed``).

    Args:
        scenario: the scenario.

    Raises:
        ScenarioError: if :func:`validate_scenario` fails.
    """
    validate_scenario(scenario)
    text = yaml_dump_typed(scenario)
    for name in _OMITTED_WHEN_EMPTY:  # top-level keys start a line
        if not getattr(scenario, name):
            text = text.replace(f"\n{name}: []\n", "\n", 1)
    return text


def save_scenario(scenario: Scenario, path: Path | str, *, header: str = "") -> None:
    """Validate and write a scenario file.

    Args:
        scenario: the scenario.
        path: the output file (parent directories are created).
        header: optional comment text written first (each line prefixed ``# ``).

    Raises:
        ScenarioError: if :func:`validate_scenario` fails (nothing is written).
    """
    text = scenario_to_yaml(scenario)
    if header:
        text = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) + text
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
