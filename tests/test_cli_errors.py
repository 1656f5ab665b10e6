"""Bad input through the real ``rmp-drake`` entry point: one line, exit code 2, nothing written.

Every case runs the installed console script (``rmp-drake`` beside the interpreter, as
``pip install -e .`` puts it; ``python -m rmp_drake.cli`` where there is none) in a
subprocess whose working folder is a fresh temporary folder, with ``PYTHONPATH`` set so
the subprocess imports the same ``rmp_drake`` as these tests. Each asserts the exit
code, that stderr is exactly one ``rmp-drake: ...`` line naming the field or file (no
traceback, at most 300 characters), that stdout is empty, and that no file or folder
appeared (the default ``out/sim`` included).
"""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import rmp_drake
from rmp_drake.scenario.io import (
    load_scenario,
    save_scenario,
)
from rmp_drake.scenario.model import Scenario

ROOT = Path(rmp_drake.__file__).resolve().parents[1]
DEMO = ROOT / "sims" / "scenarios" / "demo.yaml"
#: Longest error line allowed (issue 12).
MAX_LINE = 300


def _command() -> list[str]:
    script = Path(sys.executable).with_name("rmp-drake")
    return [str(script)] if script.exists() else [sys.executable, "-m", "rmp_drake.cli"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def run_cli(args: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Runs ``rmp-drake args...`` in ``cwd``; returns the finished process (text output).

    ``timeout`` only stops a hung CLI (a refusal takes about a second, several on a
    loaded machine): it is a guard, not a claim about speed.
    """
    return subprocess.run(
        [*_command(), *args],
        cwd=cwd,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _tree(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*")}


def _demo() -> Scenario:
    return load_scenario(DEMO)


def _write_scenario(change: Callable[[Scenario], None]) -> Callable[[Path], list[str]]:
    def setup(tmp: Path) -> list[str]:
        scenario = copy.deepcopy(_demo())
        change(scenario)
        # save_scenario validates values only, so geometric problems are written as-is.
        save_scenario(scenario, tmp / "bad.yaml")
        return ["sim", "bad.yaml"]

    return setup


def _edit_text(old: str, new: str) -> Callable[[Path], list[str]]:
    def setup(tmp: Path) -> list[str]:
        text = DEMO.read_text()
        assert old in text
        (tmp / "bad.yaml").write_text(text.replace(old, new, 1))
        return ["sim", "bad.yaml"]

    return setup


def _write_bytes(data: Callable[[], bytes]) -> Callable[[Path], list[str]]:
    def setup(tmp: Path) -> list[str]:
        (tmp / "bad.yaml").write_bytes(data())
        return ["sim", "bad.yaml"]

    return setup


def _set(path: str, value) -> Callable[[Scenario], None]:
    """A change setting ``scenario.<path>`` (dots and [k]) to ``value``."""

    def change(scenario: Scenario) -> None:
        *parents, last = path.replace("[", ".").replace("]", "").split(".")
        obj = scenario
        for part in parents:
            obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
        if last.isdigit():
            obj[int(last)] = value
        else:
            setattr(obj, last, value)

    return change


def _bomb() -> bytes:
    """The issue's 1,257-byte "billion laughs" in ``description:`` (9 levels of 9 aliases)."""
    lines = ['  a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"  {cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    text = DEMO.read_text().replace("description: '", "description_: '")
    head = text[: text.index("description_:")]
    return (head + "description:\n" + "\n".join(lines) + "\n").encode()


def _out_at_file(tmp: Path) -> list[str]:
    (tmp / "taken").write_text("a file")
    return ["sim", str(DEMO), "--out", "taken"]


def _out_below_file(tmp: Path) -> list[str]:
    (tmp / "taken").write_text("a file")
    return ["sim", str(DEMO), "--out", "taken/run1"]


def _q0_in_collision(scenario: Scenario) -> None:
    scenario.obstacles[0].p_WC = [0.35, -0.2, scenario.obstacles[0].length / 2]  # at the hand


def _target_in_cylinder(scenario: Scenario) -> None:
    scenario.targets[0].p_WT = list(scenario.obstacles[0].p_WC)


# (id, setup(tmp) -> argv, substrings the line must contain)
CASES = [
    (
        "q0_outside_limits",
        _write_scenario(_set("q0[0]", 4.0)),
        ["bad.yaml", "q0[0] = 4.0 is outside joint_1_r's limits [-2.941, 2.941]"],
    ),
    ("q0_in_collision", _write_scenario(_q0_in_collision), ["bad.yaml", "q0:", "obstacle::"]),
    (
        "target_in_obstacle",
        _write_scenario(_target_in_cylinder),
        ["targets[0].p_WT = [0.45, -0.27, 0.15] is inside obstacle cylinder_0"],
    ),
    (
        "target_below_table",
        _write_scenario(_set("targets[0].p_WT", [0.5, -0.2, -0.05])),
        ["targets[0].p_WT = [0.5, -0.2, -0.05] is below the table top"],
    ),
    (
        "target_6_m_away",
        _write_scenario(_set("targets[0].p_WT", [6.0, -0.2, 0.2])),
        ["targets[0].p_WT = [6.0, -0.2, 0.2]", "beyond the arm's reach"],
    ),
    (
        "target_1e154_m_away",
        _write_scenario(_set("targets[1].p_WT", [1e154, 0.2, 0.2])),
        ["targets[1].p_WT = [1e+154, 0.2, 0.2]", "beyond the arm's reach"],
    ),
    (
        "radius_1e300",
        _edit_text("radius: 0.04", "radius: 1e300"),
        ["obstacles[0].radius = 1e+300", "sanity limit"],
    ),
    ("unknown_key", _edit_text("seed: 301", "seed: 301\ncolour: red"), ["colour: unknown field"]),
    (
        "missing_field",
        _edit_text("seed: 301\n", ""),
        ["bad.yaml", "seed: missing required field"],
    ),
    (
        "wrong_type",
        _edit_text("radius: 0.04", "radius: abc"),
        ["obstacles[0].radius: expected a number, got str 'abc'"],
    ),
    (
        "nan_obstacle",
        _edit_text("p_WC: [0.45, -0.27, 0.15]", "p_WC: [.nan, -0.27, 0.15]"),
        ["obstacles[0].p_WC[0]: must be finite"],
    ),
    (
        "duplicate_key",
        _edit_text("seed: 301", "seed: 301\nseed: 302"),
        ["bad.yaml:", "seed: duplicate key"],
    ),
    (
        "yaml_syntax",
        _edit_text("size: [1.4, 1.4, 0.05]", "size: [1.4, 1.4, 0.05"),
        ["bad.yaml:", "not valid YAML"],
    ),
    (
        "non_utf8",
        _write_bytes(lambda: DEMO.read_bytes().replace(b"Demo:", b"D\xe9mo:")),
        ["bad.yaml", "not valid UTF-8", "0xE9"],
    ),
    ("utf16", _write_bytes(lambda: DEMO.read_text().encode("utf-16")), ["bad.yaml", "UTF-16"]),
    (
        "utf16_no_bom",
        _write_bytes(lambda: DEMO.read_text().encode("utf-16-le")),
        ["bad.yaml", "NUL byte", "UTF-8"],
    ),
    ("empty_file", _write_bytes(lambda: b""), ["bad.yaml", "is empty"]),
    ("only_comments", _write_bytes(lambda: b"# nothing\n\n# here\n"), ["bad.yaml", "is empty"]),
    ("directory", lambda tmp: ["sim", str(tmp)], ["is a folder, not a scenario file"]),
    ("missing_file", lambda tmp: ["sim", "nowhere.yaml"], ["nowhere.yaml: no such file"]),
    ("out_at_file", _out_at_file, ["--out 'taken': is a file"]),
    ("out_below_file", _out_below_file, ["--out 'taken/run1'", "'taken' is a file"]),
    ("out_empty", lambda tmp: ["sim", str(DEMO), "--out", ""], ["--out ''", "empty"]),
    (
        "alias_bomb",
        _write_bytes(_bomb),
        ["bad.yaml:", ": description.", "more than 100000 YAML nodes"],
    ),
    (
        "huge_seed_value",
        _edit_text("seed: 301", "seed: " + "x" * 900_000),
        ["seed: expected an integer, got str 'xxx", "(900000 chars)"],
    ),
    (
        "file_50_MB_seed",
        _edit_text("seed: 301", "seed: " + "x" * 50_000_000),
        ["bad.yaml", "limited to 1048576 bytes"],
    ),
    (
        "file_50_MB_comments",
        _write_bytes(lambda: b"# comment line of a large file\n" * 1_700_000),
        ["bad.yaml", "limited to 1048576 bytes"],
    ),
    ("usage_error", lambda tmp: ["sim"], ["required: scenario"]),
]


@pytest.mark.parametrize(("setup", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, setup, expected):
    argv = setup(tmp_path)
    before = _tree(tmp_path)
    proc = run_cli(argv, cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1, proc.stderr[-2000:]
    line = lines[0]
    assert line.startswith("rmp-drake: ") and "Traceback" not in proc.stderr
    assert len(line) <= MAX_LINE, len(line)
    for text in expected:
        assert text in line, line
    # The refusals are checks, not runs: the CLI prints "rmp-drake: running ..." on stdout
    # before any simulation starts, and a run writes its output folder.
    assert proc.stdout == ""
    assert _tree(tmp_path) == before  # nothing written (no out/sim, no --out folder)
    # (A 61 s simulation of the 1e300 radius would print that line.) That the checks do
    # bounded work themselves (no scene built for the sanity limits, the alias bomb never
    # expanded) is counted in process in test_scenario_validation.py.


def test_out_unwritable(tmp_path):
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        out = locked / "run"
    elif Path("/sys").is_dir():
        out = Path("/sys/rmp_drake_test_out")  # not creatable even by root
    else:  # pragma: no cover - no read-only place to try
        pytest.skip("running as root without /sys: no unwritable folder to try")
    proc = run_cli(["sim", str(DEMO), "--out", str(out)], cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"rmp-drake: --out '{out}'") and "Traceback" not in proc.stderr
    assert not out.exists()


def test_debug_shows_the_traceback(tmp_path):
    proc = run_cli(["sim", "nowhere.yaml", "--debug"], cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr
    assert proc.stderr.splitlines()[-1] == "rmp-drake: nowhere.yaml: no such file"


def _short_scenario(tmp: Path, q0_joint_1_r: float) -> Path:
    """The demo's first phase, 0.1 s long (a run of a few seconds)."""
    scenario = copy.deepcopy(_demo())
    scenario.targets = [t for t in scenario.targets if t.phase == 0]
    scenario.duration = 0.1
    scenario.q0[0] = q0_joint_1_r
    path = tmp / "short.yaml"
    save_scenario(scenario, path)
    return path


def test_force_runs_anyway_with_a_warning(tmp_path):
    path = _short_scenario(tmp_path, 4.0)
    proc = run_cli(["sim", str(path), "--force", "--quiet", "--out", "run"], cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("rmp-drake: ")]
    assert warnings == [
        f"rmp-drake: warning: {path}: q0[0] = 4.0 is outside joint_1_r's limits"
        " [-2.941, 2.941]; running anyway (--force)"
    ]
    assert "Traceback" not in proc.stderr
    assert (tmp_path / "run" / "playback.html").is_file()


def test_ctrl_c_is_one_line_exit_130_and_keeps_finished_outputs(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "earlier.txt").write_text("an output of an earlier run")
    proc = subprocess.Popen(
        [*_command(), "demo", "--quiet", "--out", str(out)],
        cwd=tmp_path,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # The CLI prints "rmp-drake: running ..." once the checks passed and the
        # simulation (~25 s for the demo) starts; interrupt it then.
        first = proc.stdout.readline()
        assert first.startswith("rmp-drake: running"), first
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # pragma: no cover - only when the test already failed
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert err.splitlines() == [
        "rmp-drake: interrupted (Ctrl-C); outputs already written are left as they are"
    ]
    assert _tree(out) == {Path("earlier.txt")}
    assert (out / "earlier.txt").read_text() == "an output of an earlier run"


def test_internal_error_is_one_line_exit_3(monkeypatch, capsys):
    """An unexpected exception (a bug) is one line with exit code 3, in process."""
    from rmp_drake import cli

    def broken(args):
        raise RuntimeError("something\nbroke " + "x" * 1000)

    monkeypatch.setattr(cli, "_sim", broken)
    assert cli.main(["sim", "any.yaml"]) == cli.EXIT_INTERNAL
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("rmp-drake: internal error: RuntimeError: something broke xxx")
    assert line.endswith("(rerun with --debug for the traceback)") and len(line) <= MAX_LINE
