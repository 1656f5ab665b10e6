"""Scenario loading limits (size, encoding, YAML budget, duplicate keys, quoting) and the
pre-run validation :func:`rmp_drake.simulation.preflight.validate_for_run`, in process.

The same cases through the ``rmp-drake`` entry point are in ``test_cli_errors.py``.
"""

from __future__ import annotations

import codecs
import copy
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml

import rmp_drake.simulation.preflight
from rmp_drake.scenario.io import load_scenario, scenario_from_yaml
from rmp_drake.scenario.limits import (
    MAX_EXTENT,
    MAX_LOGGED_SAMPLES,
)
from rmp_drake.scenario.model import Scenario
from rmp_drake.scenario.safe_yaml import (
    MAX_QUOTED_CHARS,
    MAX_SCENARIO_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    ScenarioError,
    quote_value,
)
from rmp_drake.simulation.preflight import (
    Problem,
    arm_reach,
    validate_for_run,
)
from rmp_drake.simulation.reachability import Q0_CLEARANCE
from rmp_drake.yumi.model import (
    build_yumi_scene,
    tcp_frame_name,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sims" / "scenarios"
DEMO_TEXT = (SCENARIOS / "demo.yaml").read_text()
#: Line of the demo's description (which says 'Demo: ...'), after one more comment line.
DESCRIPTION_LINE = 2 + next(i for i, x in enumerate(DEMO_TEXT.splitlines()) if "'Demo:" in x)


@pytest.fixture(scope="module")
def demo() -> Scenario:
    return load_scenario(SCENARIOS / "demo.yaml")


@pytest.fixture(scope="module")
def demo_scene(demo):
    return build_yumi_scene(demo)


def _error(text: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        scenario_from_yaml(text, source="s.yaml")
    message = str(info.value)
    assert "\n" not in message and len(message) <= 300, message
    return info.value


# ----------------------------------------------------------------------------
# Quoting.


class _CountedLeaf:
    """A leaf value that counts how often it is quoted (and stops a runaway quotation)."""

    quoted = 0

    def __repr__(self) -> str:
        type(self).quoted += 1
        if type(self).quoted > 10_000:
            raise RuntimeError("quoted more than 10,000 leaves")
        return "'lol'"


def test_quote_value_is_bounded_for_any_value():
    assert quote_value(4.0) == "4.0" and quote_value("abc") == "'abc'"
    long = quote_value("x" * 50_000_000)
    assert len(long) <= MAX_QUOTED_CHARS and long.endswith("(50000000 chars)")
    # Shared, alias-expanded trees: 9**9 leaves 9 levels deep, and 10**9 leaves 3 levels
    # deep. A quotation shows at most 6 items of each of its first 3 levels, so it quotes
    # at most 6**3 leaves whatever the tree's size (none of the deep one).
    leaf = _CountedLeaf()
    deep = [leaf] * 9
    for _ in range(8):
        deep = [deep] * 9
    wide = [[[leaf] * 1000] * 1000] * 1000
    for tree, quoted in ((deep, 0), (wide, 6**3)):
        _CountedLeaf.quoted = 0
        text = quote_value(tree)
        assert len(text) <= MAX_QUOTED_CHARS and _CountedLeaf.quoted == quoted, text
    assert len(quote_value(10**5000)) <= MAX_QUOTED_CHARS  # no int->str conversion limit hit
    assert len(quote_value({"k" * 1000: list(range(1000))})) <= MAX_QUOTED_CHARS


# ----------------------------------------------------------------------------
# Files: size, encodings, folders.


def test_files_refused_before_reading_and_parsing(tmp_path, record_opened):
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# a comment line of a large file\n" * 1_600_000)  # 52.8 MB
    with record_opened() as opened:
        with pytest.raises(
            ScenarioError, match=r"big\.yaml: the file is 52800000 bytes; .*1048576"
        ):
            load_scenario(big)
    assert big not in opened  # refused from its size (a stat): not a byte read
    text = DEMO_TEXT.replace("seed: 301", "seed: " + "x" * (MAX_SCENARIO_BYTES - len(DEMO_TEXT)))
    (tmp_path / "edge.yaml").write_text(text)  # just below the limit: read and parsed
    with record_opened() as opened:
        with pytest.raises(ScenarioError, match=r"seed: expected an integer, got str 'xxx") as info:
            load_scenario(tmp_path / "edge.yaml")
    assert tmp_path / "edge.yaml" in opened  # (what the record would show if big were read)
    assert len(str(info.value)) <= 300
    with pytest.raises(ScenarioError, match=r"no such file$"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match=r"is a folder, not a scenario file$"):
        load_scenario(tmp_path)
    with pytest.raises(ScenarioError, match=r"a parent is not a folder"):
        load_scenario(big / "x.yaml")


@pytest.mark.parametrize(
    ("encode", "match"),
    [
        (lambda t: t.encode("utf-16"), "encoded as UTF-16 .byte-order mark FF FE"),
        (lambda t: t.encode("utf-16-be"), "NUL byte"),
        (lambda t: t.encode("utf-32"), "encoded as UTF-32"),
        (
            lambda t: t.encode().replace(b"'Demo", b"'D\xe9mo"),
            f"byte 0xE9 on line {DESCRIPTION_LINE} ",
        ),
        (lambda t: b"", "is empty"),
        (lambda t: b"\n# only a comment\n", "is empty"),
    ],
)
def test_encodings_refused_naming_the_file(tmp_path, encode, match):
    path = tmp_path / "enc.yaml"
    text = "# a comment\n" + DEMO_TEXT
    path.write_bytes(encode(text))
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(path)
    assert str(info.value).startswith(str(path))


def test_utf8_bom_and_crlf_are_accepted(tmp_path, demo):
    path = tmp_path / "bom.yaml"
    path.write_bytes(codecs.BOM_UTF8 + DEMO_TEXT.replace("\n", "\r\n").encode())
    assert load_scenario(path) == demo


# ----------------------------------------------------------------------------
# YAML structure: budget, depth, duplicates, anchors.


def test_alias_bomb_refused_unexpanded_with_bounded_memory(monkeypatch):
    lines = ['  a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"  {cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    text = DEMO_TEXT[: DEMO_TEXT.index("description:")] + "description:\n" + "\n".join(lines)
    assert len(text.encode()) < 2200  # the bomb: 1,257 bytes in description:
    # The work, counted: the parser's events of the text as written (aliases are single
    # events), not of the 9**9-leaf expansion (which took 76 s and 6.15 GB before); and
    # no YAML tree is ever built from it.
    written = sum(1 for _ in yaml.parse(text))
    events, built, parse = [], [], yaml.parse

    def counted_parse(stream, Loader=yaml.Loader):
        for event in parse(stream, Loader=Loader):
            events.append(event)
            yield event

    monkeypatch.setattr(yaml, "parse", counted_parse)
    monkeypatch.setattr(yaml, "load", lambda *args, **kwargs: built.append(args))
    tracemalloc.start()
    error = _error(text)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert f"more than {MAX_YAML_NODES} YAML nodes" in str(error)
    assert error.field.startswith("description.")
    assert 0 < len(events) <= written < 2000 and built == []
    assert peak < 10e6, peak  # bytes: nothing was expanded


def test_node_budget_counts_exactly():
    # A mapping, its key, a sequence and n scalars: n + 3 nodes.
    def plain(n: int) -> str:
        return "x: [" + ",".join(["1"] * n) + "]\n"

    # At the budget the event scan passes and the schema check speaks; one more is refused.
    assert "x: unknown field of Scenario" in str(_error(plain(MAX_YAML_NODES - 3)))
    error = _error(plain(MAX_YAML_NODES - 2))
    assert f"more than {MAX_YAML_NODES} YAML nodes" in str(error) and error.field == "x[99997]"

    # An alias counts as the size of the node it names: an anchored sequence of 999
    # scalars (1,000 nodes) named 96 more times is 97,000 nodes, + 3, + padding.
    def aliased(padding: int) -> str:
        items = ["&a [" + ",".join(["1"] * 999) + "]"] + ["*a"] * 96 + ["1"] * padding
        return "x: [" + ",".join(items) + "]\n"

    assert "unknown field" in str(_error(aliased(MAX_YAML_NODES - 97_003)))
    assert "more than" in str(_error(aliased(MAX_YAML_NODES - 97_003 + 1)))


def test_aliases_within_budget_load(demo):
    assert DEMO_TEXT.count("radius: 0.04\n") == 2  # cylinders 0 and 1
    text = DEMO_TEXT.replace("radius: 0.04\n", "radius: &r 0.04\n", 1)
    text = text.replace("radius: 0.04\n", "radius: *r\n", 1)
    assert "*r" in text and scenario_from_yaml(text) == demo


TABLE_BLOCK = "table:\n  name: table\n  p_WB: [0.25, 0.0, -0.025]\n  size: [1.4, 1.4, 0.05]\n"


@pytest.mark.parametrize(
    ("old", "new", "match", "field"),
    [
        (
            "seed: 301",
            "seed: 301\nseed: 302",
            r"s\.yaml:5: seed: duplicate key \(first on line 4\)",
            "seed",
        ),
        (
            "  arm: left\n",
            "  arm: left\n  arm: right\n",
            r"targets\[1\]\.arm: dup",
            "targets[1].arm",
        ),
        (
            TABLE_BLOCK,
            "table: {name: table, p_WB: [0.25, 0.0, -0.025], p_WB: [0, 0, 0], size: [1, 1, 1]}\n",
            r"table\.p_WB: duplicate key",
            "table.p_WB",
        ),
        ("seed: 301", "seed: 301\n---\nname: second", "more than one YAML document", None),
        ("seed: 301", "seed: *nowhere", r"alias \*nowhere is not defined", None),
        ("seed: 301", "seed: &r [*r]", r"alias \*r is recursive", None),
        ("seed: 301", "seed: &t 1\nmode: &t x", r"anchor &t is defined twice", None),
        ("seed: 301", "seed: " + "[" * 40 + "]" * 40, f"deeper than {MAX_YAML_DEPTH}", None),
        ("seed: 301", "seed: " + "9" * 5000, "seed: a 5000-digit integer", "seed"),
        (
            "seed: 301",
            "seed: !!python/object:os.system 1",
            "could not determine a constructor",
            None,
        ),
        ("seed: 301", "seed: 301\n\tmode: x", r"s\.yaml:\d+:\d+: not valid YAML", None),
    ],
)
def test_yaml_structure_errors_name_the_line(old, new, match, field):
    assert old in DEMO_TEXT
    error = _error(DEMO_TEXT.replace(old, new, 1))
    assert re.search(match, str(error)), str(error)
    assert error.field == field


# ----------------------------------------------------------------------------
# Pre-run validation.


def test_shipped_scenarios_pass(demo_scene):
    for path in sorted(SCENARIOS.glob("*.yaml")):
        scenario = load_scenario(path)
        scene = demo_scene if path.stem == "demo" else None
        assert validate_for_run(scenario, scene=scene) == [], path.name


def _problems(demo, change, **kw) -> list[Problem]:
    scenario = copy.deepcopy(demo)
    change(scenario)
    return validate_for_run(scenario, **kw)


def test_problems_name_field_and_value(demo):
    (p,) = _problems(demo, lambda s: s.q0.__setitem__(0, 4.0))
    assert (p.field, p.value) == ("q0[0]", "4.0")
    assert str(p) == "q0[0] = 4.0 is outside joint_1_r's limits [-2.941, 2.941]"

    def collide(s):
        s.obstacles[0].p_WC = [0.35, -0.2, s.obstacles[0].length / 2]

    (p,) = _problems(demo, collide)
    assert p.field == "q0" and "obstacle::cylinder_0" in p.message
    assert f"clearance needed: {1000 * Q0_CLEARANCE:.0f} mm" in p.message

    (p,) = _problems(demo, lambda s: setattr(s.targets[1], "p_WT", list(s.obstacles[2].p_WC)))
    assert p.field == "targets[1].p_WT" and "inside obstacle cylinder_2" in p.message

    (p,) = _problems(demo, lambda s: setattr(s.targets[0], "p_WT", [0.5, -0.2, -0.01]))
    assert p.value == "[0.5, -0.2, -0.01]" and "below the table top" in p.message

    (p,) = _problems(demo, lambda s: setattr(s.targets[3], "p_WT", [6.0, 0.2, 0.2]))
    assert p.field == "targets[3].p_WT" and "5.9" in p.message and "beyond" in p.message


def test_sanity_limits_refuse_before_building_the_scene(demo, monkeypatch):
    built = []  # no scene: no SceneGraph query, no run (the 1e300 radius once ran 61 s)
    monkeypatch.setattr(rmp_drake.simulation.preflight, "build_yumi_scene", built.append)
    (p,) = _problems(demo, lambda s: setattr(s.obstacles[0], "radius", 1e300))
    assert p.field == "obstacles[0].radius" and "= 1e+300 m is larger" in p.message
    (p,) = _problems(demo, lambda s: setattr(s.obstacles[1], "p_WC", [0.4, 2 * MAX_EXTENT, 0.15]))
    assert p.field == "obstacles[1].p_WC[1]"

    def long_fine_log(s):
        s.duration, s.time_step, s.controller.control_period = 600.0, 1e-4, 0.0

    (p,) = _problems(demo, long_fine_log)
    assert p.field == "time_step" and f"{MAX_LOGGED_SAMPLES:.0e}" in p.message
    assert built == []


def test_reachability_certificate_then_ik(demo):
    # An invalid certificate of a reachable target: the IK search rescues it.
    assert _problems(demo, lambda s: setattr(s.targets[2], "q_ik", [0.0] * 7)) == []
    # Without the search the invalid certificate is reported.
    (p,) = _problems(demo, lambda s: setattr(s.targets[2], "q_ik", [0.0] * 7), ik_search=False)
    assert "q_ik certificate invalid" in p.message and "phase 1, with targets[3]" in p.message

    # Within the reach bound (0.79 m of 0.81) but straight above the shoulder: no posture.
    def above(s):
        s.targets[2].p_WT = [0.05, -0.07, 1.3]
        s.targets[2].q_ik = []

    (p,) = _problems(demo, above, restarts=0)
    assert p.field == "targets[2].p_WT" and "no q_ik certificate, and IK" in p.message


def test_reach_bound_holds_for_every_posture(demo_scene):
    """The chain-length bound of arm_reach is never exceeded (triangle inequality)."""
    plant = demo_scene.plant
    context = plant.CreateDefaultContext()
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    rng = np.random.default_rng(12)
    for arm in ("right", "left"):
        p_WS, reach = arm_reach(plant, arm)
        assert 0.5 < reach < 1.0  # the YuMi's arm: ~0.56 m from shoulder to flange + gripper
        frame = plant.GetFrameByName(tcp_frame_name(arm))
        distances = []
        for _ in range(300):
            plant.SetPositions(context, rng.uniform(lo, hi))
            distances.append(np.linalg.norm(frame.CalcPoseInWorld(context).translation() - p_WS))
        assert max(distances) <= reach + 1e-12
