"""Scenario files: the table, the cylindrical obstacles, the targets and the controller.

A scenario is a YAML file read into the dataclasses below with pydrake's typed
YAML (:func:`pydrake.common.yaml.yaml_load_typed`), and written with
:func:`pydrake.common.yaml.yaml_dump_typed`.

Loading (:func:`load_scenario`) refuses, with a :class:`ScenarioError` naming the
file (and the field where there is one), before anything expensive happens:

* a missing file, a folder, an unreadable file;
* a file larger than :data:`MAX_SCENARIO_BYTES` (checked with ``stat`` and by reading
  at most one byte more, so nothing larger is ever read or parsed);
* an encoding other than UTF-8: UTF-16/32 byte-order marks, NUL bytes (UTF-16/32
  without a mark, binary files), invalid UTF-8 (the byte and line are named); a UTF-8
  byte-order mark is accepted;
* an empty file or one with only comments;
* YAML syntax errors (file:line:column and the problem, on one line), more than one
  document, nesting deeper than :data:`MAX_YAML_DEPTH`, a document whose alias
  expansion exceeds :data:`MAX_YAML_NODES` nodes (counted on the event stream, so an
  "alias bomb" is refused before anything is expanded), undefined, duplicate or
  recursive anchors, and duplicate mapping keys.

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
checked by :mod:`rmp_drake.scenario_check`.

The module deliberately does not use ``from __future__ import annotations``:
pydrake's typed YAML reads ``dataclasses.fields(...).type``, which must be real
types, not strings.

Every dataclass field has a Python default (pydrake's loader default-constructs
the classes), but fields marked *required* (see :func:`required_fields`) must be
present in a file; the others may be omitted.

World frame conventions: z up, the table top at z = 0, the robot at the origin
facing +x, its right arm on the y < 0 side.
"""

import codecs
import dataclasses
import math
import reprlib
import stat
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

__all__ = [
    "ARM_NAMES",
    "ARM_POSITIONS",
    "Box",
    "CONTROLLER_KINDS",
    "ControllerConfig",
    "Cylinder",
    "MAX_QUOTED_CHARS",
    "MAX_SCENARIO_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MODES",
    "NUM_POSITIONS",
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
#: Valid ``Scenario.mode`` values: ``"trials"``: every phase is an independent trial
#: started from ``q0`` (the benchmark); ``"sequence"``: the phases are pursued one
#: after another in one run (the demo).
MODES: tuple[str, ...] = ("trials", "sequence")
#: Length of ``Scenario.q0`` (the YuMi's 14 arm joints).
NUM_POSITIONS = 14
#: Joints per arm.
ARM_POSITIONS = 7


#: Largest scenario file read (bytes): 1 MiB. The shipped files are 1.5-4.3 kB; a
#: scenario with a thousand targets is ~150 kB. Larger files are refused before reading.
MAX_SCENARIO_BYTES = 1 << 20
#: Largest number of YAML nodes a scenario document may have once its aliases are
#: expanded (the shipped files have ~50-800). Counted before anything is expanded.
MAX_YAML_NODES = 100_000
#: Deepest YAML nesting accepted (a scenario needs 4 levels: targets[k].p_WT[i]).
MAX_YAML_DEPTH = 32
#: Longest quotation of a value in an error message (characters).
MAX_QUOTED_CHARS = 80


class ScenarioError(ValueError):
    """A scenario file or object is malformed; the one-line message names the field.

    Args:
        message: the message (``"<file>: <field>: <what is wrong>"`` for files).
        field: the offending field's path (e.g. ``targets[2].arm``), or None when
            the problem is the file itself (size, encoding, syntax).
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class _BoundedRepr(reprlib.Repr):
    """``reprlib`` with bounds suited to YAML values (bounded work for any input)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 4
        self.maxset = self.maxfrozenset = 6
        self.maxstring = self.maxother = MAX_QUOTED_CHARS
        self.maxlong = 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:  # repr() of a huge int is slow or refused (3.11 limit)
            return f"<a {int(x.bit_length() * math.log10(2)) + 1}-digit integer>"
        return super().repr_int(x, level)


_REPR = _BoundedRepr()


def quote_value(value: Any, limit: int = MAX_QUOTED_CHARS) -> str:
    """Return a ``repr``-like quotation of a value, at most ``limit`` characters.

    Strings longer than fit are cut and followed by their length; containers show
    their first items. The work is bounded whatever the value's size (a 50 MB
    string, an alias-expanded tree).

    Args:
        value: any value (typically from a YAML file).
        limit: the longest result, >= 20.
    """
    note = ""
    if isinstance(value, str) and len(value) > limit - 2:
        note = f" ({len(value)} chars)"
        text = repr(value[:limit])
    else:
        try:
            text = _REPR.repr(value)
        except Exception:  # a value whose repr fails: name its type only
            text = f"<{type(value).__name__}>"
    room = limit - len(note)
    if len(text) > room:
        text = text[: room - 1] + "…"
    return text + note


def display_path(path: Path | str, limit: int = 100) -> str:
    """Return a file path as given, cut to its last ``limit`` characters for messages."""
    text = str(path)
    return text if len(text) <= limit else "…" + text[-(limit - 1) :]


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
    """

    kind: str = "rmpflow"
    scaling: str = "none"


@dataclass
class Scenario:
    """A complete scene + task description.

    Attributes:
        name: scenario name. Required.
        seed: the seed it was generated from (reproducibility). Required.
        table: the table (a box whose top is the z = 0 plane). Required.
        obstacles: the cylinders (may be an empty list). Required.
        targets: the targets (at least one). Required.
        q0: initial (ready) posture, 14 values in the plant's position order
            (``rmp_drake.yumi.YUMI_POSITION_NAMES``). Required.
        controller: controller selection.
        mode: ``"trials"`` or ``"sequence"`` (see :data:`MODES`).
        duration: time limit of one trial / phase (s), > 0.
        time_step: simulation / control time step (s), 0 < time_step <= duration.
        description: free text.
    """

    name: str = _required(default="")
    seed: int = _required(default=0)
    table: Box = _required(default_factory=Box)
    obstacles: list[Cylinder] = _required(default_factory=list)
    targets: list[Target] = _required(default_factory=list)
    q0: list[float] = _required(default_factory=list)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    mode: str = "trials"
    duration: float = 5.0
    time_step: float = 0.002
    description: str = ""


def required_fields(cls: type) -> list[str]:
    """Return the names of the fields of a scenario dataclass that a file must give.

    Args:
        cls: one of :class:`Scenario`, :class:`Box`, :class:`Cylinder`,
            :class:`Target`, :class:`ControllerConfig`.
    """
    return [f.name for f in dataclasses.fields(cls) if f.metadata.get("required", False)]


# ----------------------------------------------------------------------------
# Structural check of the raw YAML tree.


def _type_name(value: Any) -> str:
    return type(value).__name__


def _cut(text: str, limit: int = MAX_QUOTED_CHARS) -> str:
    """``text`` cut to ``limit`` characters (for field paths holding a file's keys)."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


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
                    _cut(where),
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
    0 or 3 for ``rpy_WT``, 0 or 7 for ``q_ik``, :data:`NUM_POSITIONS` for ``q0``);
    finite numbers;
    radius, length, sizes, duration and time_step > 0 and time_step <= duration;
    arm, controller kind, scaling and mode among their valid values; phase >= 0;
    at most one target per arm and phase; at least one target.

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
    _choice(scenario.controller.scaling, SCALINGS, "controller.scaling")
    _choice(scenario.mode, MODES, "mode")
    _positive(scenario.duration, "duration")
    _positive(scenario.time_step, "time_step")
    if scenario.time_step > scenario.duration:
        _fail("time_step", f"must be <= duration ({scenario.duration}), got {scenario.time_step}")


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


#: The C (libyaml) loader when PyYAML was built with it: fast, and its parser is iterative.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: Byte-order marks refused (longest first: the UTF-32-LE mark starts with UTF-16-LE's).
_FOREIGN_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)
_MUST_BE_UTF8 = "scenario files must be UTF-8"
#: Longest integer literal loaded (Python's default int-from-string limit is 4300 digits).
_MAX_INT_DIGITS = 4000


def _size_error(source: str, size: int | None) -> ScenarioError:
    how = f"{size} bytes" if size is not None else "larger than that"
    return ScenarioError(
        f"{source}: the file is {how}; scenario files are limited to"
        f" {MAX_SCENARIO_BYTES} bytes (1 MiB)"
    )


def read_scenario_text(path: Path | str) -> str:
    """Read a scenario file's text, refusing what is not a small UTF-8 text file.

    At most :data:`MAX_SCENARIO_BYTES` + 1 bytes are read, whatever the file is (a
    regular file is refused from its size before reading; a pipe or device after
    that many bytes). A UTF-8 byte-order mark is dropped.

    Args:
        path: the file.

    Returns:
        The decoded text.

    Raises:
        ScenarioError: one line naming the file: missing, a folder, unreadable,
            too large, encoded as UTF-16/32, containing NUL bytes, or not valid
            UTF-8 (naming the byte and its line).
    """
    source = display_path(path)
    path = Path(path)
    try:
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError(f"{source}: is a folder, not a scenario file")
        if stat.S_ISREG(info.st_mode) and info.st_size > MAX_SCENARIO_BYTES:
            raise _size_error(source, info.st_size)
        with path.open("rb") as f:
            data = f.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(f"{source}: no such file") from None
    except NotADirectoryError:
        raise ScenarioError(f"{source}: no such file (a parent is not a folder)") from None
    except IsADirectoryError:
        raise ScenarioError(f"{source}: is a folder, not a scenario file") from None
    except OSError as e:
        raise ScenarioError(f"{source}: cannot read the file: {e.strerror}") from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise _size_error(source, None)
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8) :]
    for bom, name in _FOREIGN_BOMS:
        if data.startswith(bom):
            raise ScenarioError(
                f"{source}: is encoded as {name} (byte-order mark {bom.hex(' ').upper()});"
                f" {_MUST_BE_UTF8}"
            )
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise ScenarioError(
            f"{source}: contains a NUL byte (line {line}, byte offset {nul}): UTF-16/32"
            f" or a binary file?; {_MUST_BE_UTF8}"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise ScenarioError(
            f"{source}: is not valid UTF-8: byte 0x{data[e.start]:02X} on line {line}"
            f" (byte offset {e.start}); {_MUST_BE_UTF8}"
        ) from None


def _yaml_error(source: str, e: Exception) -> ScenarioError:
    """One line for a PyYAML error: ``<file>:<line>:<col>: not valid YAML: <problem>``."""
    mark = getattr(e, "problem_mark", None)
    where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
    if isinstance(e, yaml.MarkedYAMLError):
        what = " ".join(str(part) for part in (e.context, e.problem) if part)
    elif isinstance(e, yaml.reader.ReaderError):
        code = ord(e.character) if isinstance(e.character, str) else int(e.character)
        where = f"{source}: byte offset {e.position}"
        what = f"character U+{code:04X} is not allowed in YAML"
    else:
        what = str(e)
    what = " ".join(what.split())  # one line
    return ScenarioError(f"{where}: not valid YAML: {_cut(what, 120)}")


def _key_path(parent: str, key: str) -> str:
    key = _cut(key, 40)
    return f"{parent}.{key}" if parent else key


def _check_yaml_events(text: str, source: str) -> None:
    """Check the YAML event stream before anything is built from it.

    One pass over the parser's events (no node or object is built, aliases are not
    expanded): at most one document, nesting at most :data:`MAX_YAML_DEPTH`, at most
    :data:`MAX_YAML_NODES` nodes counting every alias as the size of its anchored
    node, every alias defined and not inside its own anchor, no anchor defined twice,
    no duplicate mapping key.

    Raises:
        ScenarioError: naming the file, the line, and the field path where known.
    """
    nodes = 0
    anchors: dict[str, int] = {}  # finished anchor -> expanded node count
    open_anchors: set[str] = set()
    # One frame per open collection: [is_mapping, path, keys, expect_key, key, index,
    # nodes before it, anchor].
    stack: list[list[Any]] = []
    documents = 0
    try:
        for event in yaml.parse(text, Loader=_LOADER):
            line = event.start_mark.line + 1 if event.start_mark is not None else 0
            if isinstance(event, yaml.DocumentStartEvent):
                documents += 1
                if documents > 1:
                    raise ScenarioError(
                        f"{source}:{line}: holds more than one YAML document ('---');"
                        " a scenario file is one document"
                    )
                continue
            if not isinstance(event, yaml.NodeEvent):
                if isinstance(event, yaml.CollectionEndEvent):
                    frame = stack.pop()
                    if frame[7] is not None:
                        anchors[frame[7]] = nodes - frame[6]
                        open_anchors.discard(frame[7])
                continue
            # The node's place: its field path, and whether it is a mapping key.
            path, is_key = "", False
            if stack:
                top = stack[-1]
                if not top[0]:
                    path = f"{top[1]}[{top[5]}]"
                    top[5] += 1
                elif top[3]:
                    is_key, top[3] = True, False
                    key = event.value if isinstance(event, yaml.ScalarEvent) else None
                    top[4] = "?" if key is None else key
                    if key is not None:
                        if key in top[2]:
                            where = _key_path(top[1], key)
                            raise ScenarioError(
                                f"{source}:{line}: {where}: duplicate key"
                                f" (first on line {top[2][key]})",
                                field=where,
                            )
                        top[2][key] = line
                else:
                    path, top[3] = _key_path(top[1], top[4]), True
            anchor = event.anchor
            if isinstance(event, yaml.AliasEvent):
                if anchor in open_anchors:
                    raise ScenarioError(f"{source}:{line}: alias *{_cut(anchor, 40)} is recursive")
                if anchor not in anchors:
                    raise ScenarioError(
                        f"{source}:{line}: alias *{_cut(anchor, 40)} is not defined"
                    )
                nodes += anchors[anchor]
            else:
                nodes += 1
                if anchor is not None and (anchor in anchors or anchor in open_anchors):
                    raise ScenarioError(
                        f"{source}:{line}: anchor &{_cut(anchor, 40)} is defined twice"
                    )
                if isinstance(event, yaml.ScalarEvent):
                    if anchor is not None:
                        anchors[anchor] = 1
                    value = event.value
                    if (
                        len(value) > _MAX_INT_DIGITS
                        and not event.style  # plain (None, or "" from libyaml)
                        and value.lstrip("+-").replace("_", "").isdigit()
                    ):  # Python refuses to convert it (and would take long to)
                        where = "<key>" if is_key else path
                        raise ScenarioError(
                            f"{source}:{line}: {where}: a {len(value)}-digit integer"
                            f" (more than {_MAX_INT_DIGITS} digits)",
                            field=where,
                        )
                else:
                    if len(stack) >= MAX_YAML_DEPTH:
                        raise ScenarioError(
                            f"{source}:{line}: YAML nested deeper than {MAX_YAML_DEPTH} levels"
                        )
                    is_mapping = isinstance(event, yaml.MappingStartEvent)
                    where = "<key>" if is_key else path
                    stack.append([is_mapping, where, {}, True, "?", 0, nodes - 1, anchor])
                    if anchor is not None:
                        open_anchors.add(anchor)
            if nodes > MAX_YAML_NODES:
                where = _cut("<key>" if is_key else path or "the document", 60)
                raise ScenarioError(
                    f"{source}:{line}: {where}: the document expands to more than"
                    f" {MAX_YAML_NODES} YAML nodes (aliases counted expanded); refused"
                    " before expanding it (an alias bomb?)",
                    field=where,
                )
    except yaml.YAMLError as e:
        raise _yaml_error(source, e) from None


def scenario_from_yaml(text: str, *, source: str = "<string>") -> Scenario:
    """Parse and validate a scenario from YAML text.

    Args:
        text: the YAML document.
        source: a name for error messages (e.g. the file name).

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: for text longer than :data:`MAX_SCENARIO_BYTES`, empty text,
            malformed YAML (see :func:`_check_yaml_events`), an unknown, missing or
            mistyped field, or an invalid value; the one-line message starts with
            ``source`` and names the field.
    """
    if len(text) > MAX_SCENARIO_BYTES:
        raise _size_error(source, len(text.encode("utf-8", "surrogatepass")))
    _check_yaml_events(text, source)
    try:
        raw = yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as e:
        raise _yaml_error(source, e) from None
    except Exception as e:  # e.g. an integer beyond Python's digit limit
        raise ScenarioError(
            f"{source}: not valid YAML: {_cut(' '.join(str(e).split()), 120)}"
        ) from None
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
        raise ScenarioError(f"{source}: {_cut(' '.join(str(e).split()), 160)}") from None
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
            not UTF-8 (:func:`read_scenario_text`), malformed YAML, or an unknown,
            missing or mistyped field or an invalid value, naming the file and the
            field.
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
    return yaml_dump_typed(scenario)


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
