"""Bad inputs of the ``rmp-drake`` command, by class, and how to run them.

Each :class:`Case` sets up a bad input in a fresh folder (a scenario file edited from a
shipped one, a FIFO, a damaged results store, a command line) and names the substrings
the command's one-line refusal must contain. ``tests/test_bad_inputs.py`` runs every case
through the installed entry point; ``sims/check_bad_inputs.py`` runs them too and prints
the acceptance table (exit code, lines, seconds, files written).

The classes are those of the issue that listed them: a false safety report, a crash, a
hang, an internal error, a silent acceptance, and a damaged results store.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import rmp_drake
from rmp_drake.scenario.io import load_scenario, save_scenario
from rmp_drake.scenario.model import MovingSphere, Scenario

ROOT = Path(rmp_drake.__file__).resolve().parents[1]
SCENARIOS = ROOT / "sims" / "scenarios"
DEMO = SCENARIOS / "demo.yaml"
MOVING = SCENARIOS / "moving_obstacle.yaml"
PERCEPTION = SCENARIOS / "perception.yaml"
#: A point inside the right hand's fingers at the shipped q0 (a 5 cm sphere there
#: penetrates the finger geometry by ~37 mm).
HAND = [0.35, -0.2, 0.3]
#: The quick valid selection the store cases run against (one trial).
ONE_TRIAL = ["--envs", "env_small_0", "--targets", "0", "--controllers", "rmpflow"]
#: Longest error line allowed.
MAX_LINE = 300


def command() -> list[str]:
    """The installed ``rmp-drake`` script beside the interpreter, else ``python -m``."""
    script = Path(sys.executable).with_name("rmp-drake")
    return [str(script)] if script.exists() else [sys.executable, "-m", "rmp_drake.cli"]


def environment() -> dict[str, str]:
    """The environment of a subprocess importing the same ``rmp_drake`` as the caller."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def run_cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Runs ``rmp-drake args...`` in ``cwd`` and returns the finished process.

    ``timeout`` only stops a hung command so that the failure is reported: it is a
    guard, not a claim about speed.
    """
    return subprocess.run(
        [*command(), *args],
        cwd=cwd,
        env=environment(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def tree(folder: Path) -> dict[Path, bytes | None]:
    """Every path under ``folder`` with its contents (``None`` for folders and special
    files): what a run wrote, changed or removed."""
    out: dict[Path, bytes | None] = {}
    for p in folder.rglob("*"):
        out[p.relative_to(folder)] = p.read_bytes() if p.is_file() else None
    return out


@dataclass(frozen=True)
class Case:
    """One bad input.

    Attributes:
        name: A short identifier.
        kind: Its class (:data:`KINDS`).
        setup: Prepares the input in a fresh folder; returns the command's arguments.
        expected: Substrings the one error line must contain.
    """

    name: str
    kind: str
    setup: Callable[[Path], list[str]]
    expected: tuple[str, ...]


#: The classes of bad input.
KINDS = ("false report", "crash", "hang", "internal error", "silent acceptance", "store")


def edit_text(source: Path, *edits: tuple[str, str]) -> Callable[[Path], list[str]]:
    """A setup writing ``source`` with each ``(old, new)`` replaced once, run with ``sim``."""

    def setup(tmp: Path) -> list[str]:
        text = source.read_text()
        for old, new in edits:
            assert old in text, old
            text = text.replace(old, new, 1)
        (tmp / "bad.yaml").write_text(text)
        return ["sim", "bad.yaml"]

    return setup


def write_scenario(source: Path, change: Callable[[Scenario], None]) -> Callable[[Path], list[str]]:
    """A setup writing ``source`` changed by ``change`` (values in range: the pre-run checks
    refuse it), run with ``sim``."""

    def setup(tmp: Path) -> list[str]:
        scenario = copy.deepcopy(load_scenario(source))
        change(scenario)
        save_scenario(scenario, tmp / "bad.yaml")
        return ["sim", "bad.yaml"]

    return setup


def bench(*args: str) -> Callable[[Path], list[str]]:
    """A setup of a ``bench`` command line (output folder ``out`` in the fresh folder)."""
    return lambda tmp: ["bench", *args, "--out", "out", "--quiet"]


def damaged_store(make: Callable[[Path], None]) -> Callable[[Path], list[str]]:
    """A setup of a one-trial ``bench`` run on a store folder ``out`` made by ``make``."""

    def setup(tmp: Path) -> list[str]:
        out = tmp / "out"
        out.mkdir()
        make(out)
        return ["bench", *ONE_TRIAL, "--out", "out", "--quiet", "--workers", "1"]

    return setup


def _protocol_text() -> str:
    from rmp_drake.benchmark.run import protocol

    return json.dumps(protocol(), indent=2) + "\n"


def _header() -> str:
    from rmp_drake.benchmark.trial import RESULT_FIELDS

    return ",".join(RESULT_FIELDS) + "\n"


def _fifo(tmp: Path) -> list[str]:
    os.mkfifo(tmp / "bad.yaml")
    return ["sim", "bad.yaml"]


def _moving(sphere: MovingSphere) -> Callable[[Scenario], None]:
    def change(scenario: Scenario) -> None:
        scenario.moving_obstacles = [sphere]

    return change


def _many_obstacles(tmp: Path) -> list[str]:
    text = DEMO.read_text()
    cylinders = "".join(
        f"- name: c{k}\n  p_WC: [{1 + k % 50 * 0.1:.1f}, {-2 + k // 50 * 0.04:.2f}, 0.1]\n"
        "  radius: 0.01\n  length: 0.2\n"
        for k in range(5000)
    )
    start, end = text.index("obstacles:\n") + len("obstacles:\n"), text.index("targets:")
    (tmp / "bad.yaml").write_text(text[:start] + cylinders + text[end:])
    return ["sim", "bad.yaml"]


def _long_target(tmp: Path) -> list[str]:
    values = ", ".join(["0.3"] * 50_000)
    return edit_text(DEMO, ("p_WT: [0.58, -0.15, 0.17]", f"p_WT: [{values}]"))(tmp)


def _bench_file(tmp: Path) -> list[str]:
    text = SCENARIOS.joinpath("env_small_0.yaml").read_text()
    (tmp / "env.yaml").write_text(text.replace("control_period: 0.004", "control_period: 1e-7"))
    return ["bench", "--envs", "env.yaml", "--targets", "0", "--out", "out", "--quiet"]


def _target_near_cylinder(scenario: Scenario) -> None:
    c = scenario.obstacles[0]
    scenario.targets[0].p_WT = [c.p_WC[0] - c.radius - 1e-4, c.p_WC[1], c.p_WC[2]]
    scenario.targets[0].q_ik = []


CASES: list[Case] = [
    # A false safety report: the run went on and said "collision: none".
    Case(
        "moving sphere at the hand at t = 0",
        "false report",
        write_scenario(
            MOVING,
            _moving(MovingSphere("ball", 0.05, "line", HAND, [HAND[0], 0.5, HAND[2]], 4.0)),
        ),
        ("moving_obstacles[0]: sphere ball and yumi::", "at t = 0", "penetrate by"),
    ),
    Case(
        "2 m moving sphere around the robot",
        "false report",
        write_scenario(
            MOVING, _moving(MovingSphere("big", 2.0, "line", [0.2, 0, 0.3], [0.3, 0, 0.3], 4.0))
        ),
        ("moving_obstacles[0]: sphere big and yumi::", "at t = 0"),
    ),
    Case(
        "moving sphere through the torso later",
        "false report",
        write_scenario(
            MOVING,
            _moving(MovingSphere("bolt", 0.05, "line", [0.0, -0.9, 0.35], [0.0, 0.9, 0.35], 4.0)),
        ),
        ("moving_obstacles[0]: sphere bolt passes through the robot's fixed yumi::",),
    ),
    # Crashes (Drake's geometry registration on huge names).
    Case(
        "obstacle name of 44k characters",
        "crash",
        edit_text(DEMO, ("name: cylinder_0", "name: " + "x" * 44_000)),
        ("obstacles[0].name: 44000 characters; at most 64",),
    ),
    Case(
        "table name of 44k characters",
        "crash",
        edit_text(DEMO, ("  name: table", "  name: " + "t" * 44_000)),
        ("table.name: 44000 characters; at most 64",),
    ),
    Case(
        "target name of 44k characters",
        "crash",
        edit_text(DEMO, ("name: right_grasp", "name: " + "g" * 44_000)),
        ("targets[0].name: 44000 characters; at most 64",),
    ),
    # Hangs.
    Case(
        "control period 1e-7",
        "hang",
        edit_text(DEMO, ("control_period: 0.004", "control_period: 1e-7")),
        ("controller.control_period = 1e-07 s is shorter than 0.0005 s",),
    ),
    Case(
        "control period 1e-7 through bench --envs FILE",
        "hang",
        _bench_file,
        ("env.yaml", "controller.control_period = 1e-07 s is shorter"),
    ),
    Case("a FIFO as the scenario", "hang", _fifo, ("bad.yaml: is a FIFO (named pipe)",)),
    Case(
        "a device as the scenario",
        "hang",
        lambda tmp: ["sim", "/dev/zero"],
        ("/dev/zero: is a character device",),
    ),
    Case("5000 obstacles", "hang", _many_obstacles, ("obstacles: 5000 items; at most 200",)),
    Case(
        "bench --envs generated:1:100000",
        "hang",
        bench("--envs", "generated:1:100000"),
        ("--envs 'generated:1:100000'", "TARGETS in [1, 200]"),
    ),
    Case(
        "--ray-address 127.0.0.1:1",
        "hang",
        bench(*ONE_TRIAL, "--executor", "ray", "--ray-address", "127.0.0.1:1"),
        ("--ray-address '127.0.0.1:1': cannot connect to", "refused"),
    ),
    Case(
        "fixed-rate run with duration = time_step = 1e5",
        "hang",
        edit_text(DEMO, ("duration: 6.0", "duration: 1e5"), ("time_step: 0.002", "time_step: 1e5")),
        ("duration = 100000.0 s is longer than 600 s",),
    ),
    Case(
        "600 s phases at the shortest control period",
        "hang",
        edit_text(
            SCENARIOS / "env_small_0.yaml",
            ("control_period: 0.004", "control_period: 0.0005"),
            ("duration: 5.0", "duration: 600.0"),
        ),
        ("controller.control_period = 0.0005 s logs", "the limit is 1e+06"),
    ),
    # Internal errors (exit 3) before.
    Case(
        "duration 1e308",
        "internal error",
        edit_text(DEMO, ("duration: 6.0", "duration: 1e308")),
        ("duration = 1e+308 s is longer than 600 s",),
    ),
    Case(
        "time_step 1e-308",
        "internal error",
        edit_text(DEMO, ("time_step: 0.002", "time_step: 1e-308")),
        ("time_step = 1e-308 s is shorter than 0.0001 s",),
    ),
    Case(
        "camera position 1e308",
        "internal error",
        edit_text(PERCEPTION, ("p_WC: [-0.15, 0.0, 0.95]", "p_WC: [1e308, 0.0, 0.95]")),
        ("perception.cameras[0].p_WC[0] = 1e+308 m is more than 10 m from the robot",),
    ),
    Case(
        "camera look-at 1e308",
        "internal error",
        edit_text(PERCEPTION, ("look_at: [0.5, 0.0, 0.1]", "look_at: [0.5, 1e308, 0.1]")),
        ("perception.cameras[0].look_at[1] = 1e+308 m is more than 10 m",),
    ),
    Case(
        "moving sphere period 1e-300",
        "internal error",
        edit_text(MOVING, ("period: 4.0", "period: 1e-300")),
        ("moving_obstacles[0].period: must be in [0.1, 3600] s, got 1e-300",),
    ),
    Case(
        "moving sphere radius 1e300",
        "internal error",
        edit_text(MOVING, ("radius: 0.05", "radius: 1e300")),
        ("moving_obstacles[0].radius = 1e+300 m is larger than the sanity limit of 10 m",),
    ),
    Case(
        "moving sphere end 1e308",
        "internal error",
        edit_text(MOVING, ("p_WB: [0.36, 0.5, 0.30006]", "p_WB: [0.36, 1e308, 0.30006]")),
        ("moving_obstacles[0].p_WB[1] = 1e+308 m is more than 10 m from the robot",),
    ),
    Case(
        "bench --targets 0-1000000000",
        "internal error",
        bench("--targets", "0-1000000000"),
        ("--targets '0-1000000000': index 1000000000 does not exist",),
    ),
    Case(
        "--ray-address not_an_address",
        "internal error",
        bench(*ONE_TRIAL, "--executor", "ray", "--ray-address", "not_an_address"),
        ("--ray-address 'not_an_address': expected HOST:PORT",),
    ),
    # Silent acceptance.
    Case(
        "bench --targets ' '",
        "silent acceptance",
        bench("--targets", " "),
        ("--targets ' '", "leave the option out for all"),
    ),
    Case(
        "bench --controllers ''",
        "silent acceptance",
        bench("--controllers", ""),
        ("--controllers '': no controller named",),
    ),
    Case(
        "bench --envs ''",
        "silent acceptance",
        bench("--envs", ""),
        ("--envs '': no environment named",),
    ),
    Case(
        "bench --workers 1000000",
        "silent acceptance",
        bench("--workers", "1000000"),
        ("--workers 1000000: at most",),
    ),
    Case(
        "p_WT of 50,000 values",
        "silent acceptance",
        _long_target,
        ("targets[0].p_WT: 50000 values; at most 16",),
    ),
    Case(
        "target 0.1 mm outside a cylinder",
        "silent acceptance",
        write_scenario(DEMO, _target_near_cylinder),
        ("targets[0].p_WT", "is not reachable"),
    ),
    Case(
        "a name with an ANSI escape",
        "silent acceptance",
        edit_text(DEMO, ("name: cylinder_0", 'name: "\\e[31mred"')),
        ("obstacles[0].name: contains the non-printable character U+001B", "\\x1b[31mred"),
    ),
    Case(
        "a name with a NUL",
        "silent acceptance",
        edit_text(DEMO, ("name: right_grasp", 'name: "right\\0grasp"')),
        ("targets[0].name: contains the non-printable character U+0000",),
    ),
    Case(
        "a name with a newline",
        "silent acceptance",
        edit_text(DEMO, ("name: cylinder_1", 'name: "two\\nlines"')),
        ("obstacles[1].name: contains the non-printable character U+000A",),
    ),
    Case(
        "camera at 1e200",
        "silent acceptance",
        edit_text(PERCEPTION, ("p_WC: [-0.15, 0.0, 0.95]", "p_WC: [-0.15, 1e200, 0.95]")),
        ("perception.cameras[0].p_WC[1] = 1e+200 m is more than 10 m from the robot",),
    ),
    # A damaged results store.
    Case(
        "truncated run.json",
        "store",
        damaged_store(lambda out: (out / "run.json").write_text(_protocol_text()[:40])),
        ("out/run.json: is not valid JSON", "damaged"),
    ),
    Case(
        "empty run.json",
        "store",
        damaged_store(lambda out: (out / "run.json").write_text("")),
        ("out/run.json: is not valid JSON",),
    ),
    Case(
        "binary run.json",
        "store",
        damaged_store(lambda out: (out / "run.json").write_bytes(b"\x89PNG\r\n\x1a\n\xff\x00")),
        ("out/run.json: is not UTF-8 text",),
    ),
    Case(
        "a folder in place of run.json",
        "store",
        damaged_store(lambda out: (out / "run.json").mkdir()),
        ("out/run.json: is a folder, not a file",),
    ),
    Case(
        "a folder in place of trials.csv",
        "store",
        damaged_store(lambda out: (out / "trials.csv").mkdir()),
        ("out/trials.csv: is a folder, not a file",),
    ),
    Case(
        "non-UTF-8 trials.csv",
        "store",
        damaged_store(
            lambda out: (
                (out / "run.json").write_text(_protocol_text()),
                (out / "trials.csv").write_bytes(_header().encode() + b"rmpflow,\xe9\n"),
            )
        ),
        ("out/trials.csv: is not UTF-8 text (byte 0xE9 on line 2)",),
    ),
    Case(
        "trials.csv with a NUL",
        "store",
        damaged_store(
            lambda out: (out / "trials.csv").write_bytes(_header().encode() + b"rmpflow\x00\n")
        ),
        ("out/trials.csv:2: 1 columns, expected",),
    ),
    Case(
        "trials.csv with a 200 kB field",
        "store",
        damaged_store(
            lambda out: (out / "trials.csv").write_text(_header() + '"' + "x" * 200_000 + '"\n')
        ),
        ("out/trials.csv: is not CSV (field larger than field limit",),
    ),
]
assert {c.kind for c in CASES} == set(KINDS)
