"""Checks of a scenario: the raw YAML tree against the dataclass schema, then the values.

The structural check (:func:`check_tree`) runs before pydrake's typed loader, which
alone would fill a missing field silently with its default and fail without naming the
field for some type mismatches; :func:`validate_scenario` checks the loaded values.
Both raise a :class:`~rmp_drake.scenario.safe_yaml.ScenarioError` naming the field.
"""

import dataclasses
import math
import types
import typing
from typing import Any

from rmp_drake.scenario import limits
from rmp_drake.scenario.model import (
    ARM_NAMES,
    ARM_POSITIONS,
    CIRCLE_PLANE_TOLERANCE,
    CONTROLLER_KINDS,
    MAX_CAMERA_RATE,
    MAX_CONTROL_PERIOD,
    MAX_IMAGE_SIZE,
    MODES,
    MOVING_PATHS,
    NUM_POSITIONS,
    PERCEPTION_REPRESENTATIONS,
    PERCEPTION_TABLE_MODES,
    SCALINGS,
    VOXEL_SIZE_RANGE,
    MovingSphere,
    Perception,
    Scenario,
    _fail,
    required_fields,
)
from rmp_drake.scenario.safe_yaml import (
    ScenarioError,
    cut_text,
    quote_value,
)

# ----------------------------------------------------------------------------
# Structural check of the raw YAML tree.


def _type_name(value: Any) -> str:
    return type(value).__name__


def check_tree(value: Any, schema: Any, path: str) -> None:
    """Raise ScenarioError if the raw YAML ``value`` does not fit ``schema``.

    Args:
        value: The raw YAML tree (dicts, lists, scalars) or a part of it.
        schema: The type it must have: a scenario dataclass, ``list[...]``, an optional
            type, ``str``, ``int`` or ``float``.
        path: The field's path for the message (``""`` at the top, e.g. ``targets[3]``).
    """
    if schema is str:
        if not isinstance(value, str):
            _fail(path, f"expected a string, got {_type_name(value)} {quote_value(value)}")
        _check_string_size(value, path)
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
            check_tree(value, item, path)
        return
    if origin is list:
        (item,) = typing.get_args(schema)
        if not isinstance(value, list):
            _fail(path, f"expected a list, got {_type_name(value)} {quote_value(value)}")
        _check_list_size(value, item, path)
        for k, sub in enumerate(value):
            check_tree(sub, item, f"{path}[{k}]")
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
            check_tree(sub, hints[key], f"{prefix}{key}")
        return
    raise TypeError(f"unsupported schema type {schema!r} at {path}")  # pragma: no cover


def _fail_value(path: str, value: Any, what: str) -> typing.NoReturn:
    """Raises ``"<path> = <value> <what>"`` (the value quoted) naming the field."""
    raise ScenarioError(f"{path} = {quote_value(value)} {what}", field=path)


def _field_name(path: str) -> str:
    """The last field name of a path (``targets[3].p_WT`` -> ``p_WT``)."""
    return path.rsplit(".", 1)[-1].split("[", 1)[0]


def _check_string_size(value: str, path: str) -> None:
    """A string of the raw tree within its length (before anything is built from it)."""
    name = _field_name(path)
    limit = limits.MAX_DESCRIPTION_LENGTH if name == "description" else limits.MAX_NAME_LENGTH
    if len(value) > limit:
        _fail(path, f"{len(value)} characters; at most {limit} ({quote_value(value)})")


def _check_list_size(value: list, item: Any, path: str) -> None:
    """A list of the raw tree within its size (:data:`limits.MAX_LIST_ITEMS`), counted
    before its items are looked at."""
    name = _field_name(path)
    default = limits.MAX_VECTOR_ITEMS if item in (int, float) else None
    limit = limits.MAX_LIST_ITEMS.get(name, default)
    if limit is not None and len(value) > limit:
        what = "values" if item in (int, float) else "items"
        _fail(path, f"{len(value)} {what}; at most {limit}")


# ----------------------------------------------------------------------------
# Ranges (rmp_drake.scenario.limits), checked before the geometric checks use the values.


def _check_name(name: Any, path: str, what: str = "name") -> None:
    """A non-empty printable name of at most :data:`limits.MAX_NAME_LENGTH` characters,
    without ``::`` (the geometry-name separator)."""
    if not isinstance(name, str) or not name:
        _fail(path, f"must be a non-empty string, got {quote_value(name)}")
    if len(name) > limits.MAX_NAME_LENGTH:
        _fail(path, f"{len(name)} characters; a {what} has at most {limits.MAX_NAME_LENGTH}")
    if not name.isprintable():
        bad = next(c for c in name if not c.isprintable())
        _fail(
            path,
            f"contains the non-printable character U+{ord(bad):04X} ({quote_value(name)});"
            " names are printed and must be printable",
        )
    if "::" in name:
        _fail(path, f"must not contain '::', got {quote_value(name)}")


def _check_coordinates(values: list[float], path: str, limit: float = limits.MAX_EXTENT) -> None:
    """Every coordinate within ±``limit`` m of the robot base (finite ones; NaN and inf are
    named by the finiteness check)."""
    for i, v in enumerate(values):
        if math.isfinite(v) and abs(v) > limit:
            _fail_value(
                f"{path}[{i}]",
                v,
                f"m is more than {limit:g} m from the robot (sanity limit)",
            )


def _check_size(value: float, path: str) -> None:
    """A length in (0, :data:`limits.MAX_EXTENT`] m."""
    _positive(value, path)
    if value > limits.MAX_EXTENT:
        _fail_value(
            path,
            value,
            f"m is larger than the sanity limit of {limits.MAX_EXTENT:g} m",
        )


def _check_range(value: float, low: float, high: float, path: str, unit: str) -> None:
    """A finite number in ``[low, high]``."""
    if not (math.isfinite(value) and low <= value <= high):
        _fail(path, f"must be in [{low:g}, {high:g}] {unit}, got {quote_value(value)}")


def _check_count(items: list, limit: int, path: str) -> None:
    if len(items) > limit:
        _fail(path, f"{len(items)} items; at most {limit}")


def _check_angles(values: list[float], path: str) -> None:
    for i, v in enumerate(values):
        if math.isfinite(v) and abs(v) > limits.ANGLE_LIMIT:
            _fail_value(
                f"{path}[{i}]",
                v,
                "rad is more than one turn (2 pi); radians, not degrees?",
            )


def _check_joint_values(values: list[float], path: str) -> None:
    for i, v in enumerate(values):
        if math.isfinite(v) and abs(v) > limits.JOINT_VALUE_LIMIT:
            _fail_value(
                f"{path}[{i}]",
                v,
                f"is beyond any joint's range (±{limits.JOINT_VALUE_LIMIT:g} rad or m)",
            )


def _check_run_size(scenario: Scenario) -> None:
    """The run's duration, logging period, logged samples and camera images within range:
    a run's steps are bounded by these counts (:mod:`rmp_drake.scenario.limits`)."""
    if scenario.duration > limits.MAX_DURATION:
        _fail_value(
            "duration",
            scenario.duration,
            f"s is longer than {limits.MAX_DURATION:g} s (sanity limit of a phase)",
        )
    if scenario.time_step < limits.MIN_TIME_STEP:
        _fail_value(
            "time_step",
            scenario.time_step,
            f"s is shorter than {limits.MIN_TIME_STEP:g} s (sanity limit of the logging period)",
        )
    period = scenario.controller.control_period
    if math.isfinite(period) and 0.0 < period < limits.MIN_CONTROL_PERIOD:
        _fail_value(
            "controller.control_period",
            period,
            f"s is shorter than {limits.MIN_CONTROL_PERIOD:g} s"
            " (one evaluation of the controller); use 0 for the continuous drive",
        )
    phases = len({t.phase for t in scenario.targets})
    log_period = period if math.isfinite(period) and period > 0 else scenario.time_step
    samples = phases * math.ceil(scenario.duration / log_period)
    if samples > limits.MAX_LOGGED_SAMPLES:
        which = "controller.control_period" if period > 0 else "time_step"
        _fail_value(
            which,
            log_period,
            f"s logs {samples:.3g} samples ({phases} phases of"
            f" {scenario.duration:g} s); the limit is {limits.MAX_LOGGED_SAMPLES:.0e}",
        )
    if scenario.perception is not None:
        rate = sum(c.rate for c in scenario.perception.cameras)
        renders = rate * scenario.duration * phases
        if renders > limits.MAX_RENDERS:
            _fail(
                "perception.cameras",
                f"render {renders:.3g} images ({len(scenario.perception.cameras)} cameras,"
                f" {rate:g} images/s in all, {phases} phases of {scenario.duration:g} s);"
                f" the limit is {limits.MAX_RENDERS}",
            )


def _check_moving_sphere_motion(m: MovingSphere, p: str) -> None:
    """A sphere's period in :data:`limits.MOVING_PERIOD_RANGE` and its peak speed at most
    :data:`limits.MAX_MOVING_SPEED` (line: ``π|B − A|/T``, circle: ``2π|B − A|/T``)."""
    low, high = limits.MOVING_PERIOD_RANGE
    _check_range(m.period, low, high, f"{p}.period", "s")
    length = math.dist(m.p_WA, m.p_WB)
    speed = (math.pi if m.path == "line" else 2.0 * math.pi) * length / m.period
    if speed > limits.MAX_MOVING_SPEED:
        _fail_value(
            f"{p}.period",
            m.period,
            f"s moves the sphere at up to {speed:.3g} m/s; at most {limits.MAX_MOVING_SPEED:g} m/s",
        )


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
    their valid values. Every value within its range of
    :mod:`rmp_drake.scenario.limits` (names printable and short, coordinates and sizes
    within the workspace bound, list counts, periods, rates, durations, and the run's
    logged samples and camera images), checked before a geometric check uses it.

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
    _check_name(scenario.name, "name")
    if isinstance(scenario.seed, bool) or not isinstance(scenario.seed, int):
        _fail("seed", f"expected an integer, got {quote_value(scenario.seed)}")
    if not 0 <= scenario.seed <= limits.MAX_SEED:
        _fail("seed", f"must be an integer in [0, 2**63 - 1], got {quote_value(scenario.seed)}")
    if len(scenario.description) > limits.MAX_DESCRIPTION_LENGTH:
        _fail(
            "description",
            f"{len(scenario.description)} characters; at most {limits.MAX_DESCRIPTION_LENGTH}",
        )
    _check_count(scenario.obstacles, limits.MAX_OBSTACLES, "obstacles")
    _check_count(scenario.moving_obstacles, limits.MAX_MOVING_OBSTACLES, "moving_obstacles")
    _check_count(scenario.targets, limits.MAX_TARGETS, "targets")
    _validate_scene(scenario)
    _validate_targets(scenario.targets)
    _finite_vector(scenario.q0, NUM_POSITIONS, "q0")
    _check_joint_values(scenario.q0, "q0")
    _validate_run(scenario)
    _check_run_size(scenario)


def _validate_scene(scenario: Scenario) -> None:
    """The table, the obstacles and the moving spheres; their names unique among them."""
    names: dict[str, str] = {}

    def unique(name: str, path: str) -> None:
        if not name:
            _fail(path, "must be a non-empty string")
        if "::" in name:
            _fail(path, f"must not contain '::', got {quote_value(name)}")
        _check_name(name, path)
        if name in names:
            _fail(path, f"duplicate name {quote_value(name)} (also {names[name]})")
        names[name] = path

    t = scenario.table
    unique(t.name, "table.name")
    _finite_vector(t.p_WB, 3, "table.p_WB")
    _check_coordinates(t.p_WB, "table.p_WB")
    _finite_vector(t.size, 3, "table.size")
    for k, s in enumerate(t.size):
        _check_size(s, f"table.size[{k}]")
    for k, c in enumerate(scenario.obstacles):
        p = f"obstacles[{k}]"
        unique(c.name, f"{p}.name")
        _finite_vector(c.p_WC, 3, f"{p}.p_WC")
        _check_coordinates(c.p_WC, f"{p}.p_WC")
        _check_size(c.radius, f"{p}.radius")
        _check_size(c.length, f"{p}.length")
    for k, m in enumerate(scenario.moving_obstacles):
        _validate_moving_sphere(m, f"moving_obstacles[{k}]", unique)


def _validate_targets(targets: list) -> None:
    """At least one target; unique names; valid arms, vectors and phases; at most one
    target per arm and phase."""
    if not targets:
        _fail("targets", "at least one target is required")
    target_names: dict[str, str] = {}
    slots: dict[tuple[int, str], str] = {}
    for k, tg in enumerate(targets):
        p = f"targets[{k}]"
        if not tg.name:
            _fail(f"{p}.name", "must be a non-empty string")
        _check_name(tg.name, f"{p}.name")
        if tg.name in target_names:
            _fail(
                f"{p}.name",
                f"duplicate target name {quote_value(tg.name)} (also {target_names[tg.name]})",
            )
        target_names[tg.name] = p
        _choice(tg.arm, ARM_NAMES, f"{p}.arm")
        _finite_vector(tg.p_WT, 3, f"{p}.p_WT")
        _finite_vector(tg.rpy_WT, (0, 3), f"{p}.rpy_WT")
        _check_angles(tg.rpy_WT, f"{p}.rpy_WT")
        _finite_vector(tg.q_ik, (0, ARM_POSITIONS), f"{p}.q_ik")
        _check_joint_values(tg.q_ik, f"{p}.q_ik")
        if isinstance(tg.phase, bool) or not isinstance(tg.phase, int) or tg.phase < 0:
            _fail(f"{p}.phase", f"must be an integer >= 0, got {quote_value(tg.phase)}")
        if tg.phase > limits.MAX_PHASE:
            _fail(f"{p}.phase", f"must be at most {limits.MAX_PHASE}, got {tg.phase}")
        slot = (tg.phase, tg.arm)
        if slot in slots:
            _fail(
                f"{p}.phase",
                f"a second target for the {tg.arm} arm in phase {tg.phase}"
                f" (also {slots[slot]}); at most one target per arm and phase",
            )
        slots[slot] = p


def _validate_run(scenario: Scenario) -> None:
    """The controller, the mode, the durations and the perception settings."""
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
    _check_count(perception.cameras, limits.MAX_CAMERAS, f"{path}.cameras")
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
        _check_name(camera.name, f"{p}.name", "camera name")
        names[camera.name] = p
        _finite_vector(camera.p_WC, 3, f"{p}.p_WC")
        _check_coordinates(camera.p_WC, f"{p}.p_WC")
        _finite_vector(camera.look_at, 3, f"{p}.look_at")
        _check_coordinates(camera.look_at, f"{p}.look_at")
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
    if perception.max_age > limits.MAX_CAMERA_AGE:
        _fail_value(
            f"{path}.max_age",
            perception.max_age,
            f"s is longer than {limits.MAX_CAMERA_AGE:g} s",
        )
    _choice(perception.representation, PERCEPTION_REPRESENTATIONS, f"{path}.representation")


def _validate_moving_sphere(m: MovingSphere, p: str, unique) -> None:
    unique(m.name, f"{p}.name")
    _check_size(m.radius, f"{p}.radius")
    _choice(m.path, MOVING_PATHS, f"{p}.path")
    _finite_vector(m.p_WA, 3, f"{p}.p_WA")
    _check_coordinates(m.p_WA, f"{p}.p_WA")
    _finite_vector(m.p_WB, 3, f"{p}.p_WB")
    _check_coordinates(m.p_WB, f"{p}.p_WB")
    _positive(m.period, f"{p}.period")
    _check_moving_sphere_motion(m, p)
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
