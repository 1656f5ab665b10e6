"""Scenario files: the table, the cylindrical obstacles, moving spheres, the targets, the
controller and, optionally, the depth cameras the obstacles are seen through.

A scenario is a YAML file read into the dataclasses of :mod:`rmp_drake.scenario.model`
with pydrake's typed YAML (:func:`pydrake.common.yaml.yaml_load_typed`), and written
with :func:`pydrake.common.yaml.yaml_dump_typed`.

Loading (:func:`load_scenario`) first reads the file safely
(:mod:`rmp_drake.scenario.safe_yaml`: size limit, UTF-8 only, a scan of the YAML events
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
checked by :mod:`rmp_drake.simulation.preflight` (before every run) and
:mod:`rmp_drake.benchmark.protocol` (the benchmark protocol).

Every dataclass field has a Python default (pydrake's loader default-constructs
the classes), but fields marked *required* (see :func:`required_fields`) must be
present in a file; the others may be omitted. ``Scenario.perception`` is optional
(``None`` when absent): pydrake's writer leaves a ``None`` field out, so the files
stored before it existed load and are written back unchanged.

The dataclasses and their limits are in :mod:`rmp_drake.scenario.model`, the checks in
:mod:`rmp_drake.scenario.validation`; this module reads and writes files and re-exports
the public names of both.
"""

from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from rmp_drake.scenario.model import (
    _OMITTED_WHEN_EMPTY,
    ARM_NAMES,
    ARM_POSITIONS,
    CONTROLLER_KINDS,
    MODES,
    MOVING_PATHS,
    NUM_POSITIONS,
    PERCEPTION_REPRESENTATIONS,
    PERCEPTION_TABLE_MODES,
    SCALINGS,
    Box,
    ControllerConfig,
    Cylinder,
    DepthCamera,
    MovingSphere,
    Perception,
    Scenario,
    Target,
    required_fields,
    targets_by_phase,
)
from rmp_drake.scenario.safe_yaml import (
    MAX_QUOTED_CHARS,
    MAX_SCENARIO_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    ScenarioError,
    display_path,
    load_yaml_tree,
    one_line,
    quote_value,
    read_scenario_text,
)
from rmp_drake.scenario.validation import (
    check_tree,
    validate_scenario,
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
            :func:`rmp_drake.scenario.safe_yaml.load_yaml_tree`), an unknown, missing or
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
        check_tree(raw, Scenario, "")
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
            not UTF-8 (:func:`rmp_drake.scenario.safe_yaml.read_scenario_text`), malformed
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
