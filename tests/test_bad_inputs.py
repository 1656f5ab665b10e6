"""Every bad input of :mod:`cli_cases` through the real ``rmp-drake`` entry point.

Each class of the cases (a false safety report, a crash, a hang, an internal error, a
silent acceptance, a damaged results store) is refused the same way: exit code 2, one
``rmp-drake: ...`` line on stderr naming the field, file or option (no traceback, at
most 300 characters, no raw control character), nothing on stdout, and nothing written,
changed or removed in the working folder. That the refusals do bounded work is by
construction (the ranges of :mod:`rmp_drake.scenario.limits` are counts and sizes); the
``timeout`` of the subprocess only stops a hung command.

Beside them: the forced run of a scene the checks refuse reports its collision, and the
API arguments named at the call that receives them.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest
from cli_cases import CASES, HAND, KINDS, MAX_LINE, MOVING, run_cli, tree, write_scenario

from rmp_drake.scenario.model import MovingSphere


def _check_refusal(tmp_path: Path, case) -> None:
    argv = case.setup(tmp_path)
    if "ray" in argv and importlib.util.find_spec("ray") is None:
        pytest.skip("Ray not installed (optional extra: pip install .[cluster])")
    before = tree(tmp_path)
    proc = run_cli(argv, cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1, proc.stderr[-2000:]
    (line,) = lines
    assert line.startswith("rmp-drake: ") and "Traceback" not in proc.stderr
    assert len(line) <= MAX_LINE, len(line)
    assert line.isprintable(), repr(line)  # no escape, NUL or newline reaches the terminal
    for text in case.expected:
        assert text in line, line
    assert proc.stdout == ""
    assert tree(tmp_path) == before  # nothing written, changed or removed


@pytest.mark.parametrize("kind", KINDS)
def test_every_case_of_a_class_is_refused_in_one_line_writing_nothing(tmp_path, kind):
    cases = [c for c in CASES if c.kind == kind]
    assert cases
    for k, case in enumerate(cases):
        folder = tmp_path / str(k)
        folder.mkdir()
        try:
            _check_refusal(folder, case)
        except AssertionError as e:
            raise AssertionError(f"{case.name}: {e}") from None


def test_a_forced_run_inside_a_moving_sphere_reports_the_collision(tmp_path):
    """The issue's false report: the sphere contains the hand at t = 0; forced past the
    refusal, the run measures the penetration and the report says so (exit 1)."""
    sphere = MovingSphere("ball", 0.05, "line", HAND, [HAND[0], 0.5, HAND[2]], 4.0)

    def change(scenario):
        scenario.moving_obstacles = [sphere]
        scenario.targets = [t for t in scenario.targets if t.phase == 0]
        scenario.duration = 0.04

    argv = write_scenario(MOVING, change)(tmp_path)
    proc = run_cli([*argv, "--force", "--quiet", "--out", "run"], cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    warnings = [x for x in proc.stderr.splitlines() if x.startswith("rmp-drake: ")]
    assert len(warnings) == 1 and "moving_obstacles[0]: sphere ball" in warnings[0]
    report = proc.stdout.splitlines()
    assert "collision: YES" in report and "collision: none" not in report
    assert any(x.strip().startswith("robot–moving") for x in report)
    assert (tmp_path / "run" / "playback.html").is_file()


def test_the_fifo_case_never_opens_the_fifo_for_reading(tmp_path):
    """A FIFO without a writer blocks a plain open(); the refusal does not wait for one."""
    os.mkfifo(tmp_path / "pipe.yaml")
    from rmp_drake.scenario.safe_yaml import ScenarioError, read_scenario_text

    with pytest.raises(ScenarioError, match="is a FIFO"):
        read_scenario_text(tmp_path / "pipe.yaml")
