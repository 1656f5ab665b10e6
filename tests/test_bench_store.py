"""The benchmark's results store under concurrency and kills, and its damaged files.

* Two runs on one ``--out``: the second is refused (exit 2, one line) while the first
  writes, and the first finishes with one row per trial (no duplicates).
* SIGKILL of a run's main process: its pool workers exit by themselves; none is left
  after 10 s (checked through ``/proc`` and ``os.kill(pid, 0)``).
* ``run.json`` is replaced whole (a temporary file renamed over it) and a damaged store is
  refused naming the file, before anything is written (in process; the command-line
  cases are in ``cli_cases.py``).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_cases import ONE_TRIAL, command, environment

from rmp_drake.benchmark.run import protocol
from rmp_drake.benchmark.store import (
    RUN_JSON,
    ResultsStore,
    StoreError,
    StoreLock,
    check_store,
    read_run_json,
    write_atomic,
)

#: Guard of the polls below: it only stops a hung test, it is not a claim about speed.
GUARD = 600.0
#: How long the workers of a killed run may take to exit (the acceptance's 10 s).
ORPHAN_GRACE = 10.0


def _bench(out: Path, *args: str) -> list[str]:
    return [*command(), "bench", *args, "--out", str(out), "--quiet"]


def _wait_for_line(process: subprocess.Popen, prefix: str) -> str:
    line = process.stdout.readline()
    assert line.startswith(prefix), line
    return line


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from ``/proc/<pid>/stat``)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) "
        if int(fields[1]) == pid:
            out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs: it exists (``os.kill(pid, 0)``) and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - someone else's process took the pid
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def test_a_second_run_on_the_same_out_is_refused_while_the_first_writes(tmp_path):
    out = tmp_path / "out"
    args = ["--envs", "env_small_0", "--targets", "0-1", "--controllers", "rmpflow"]
    first = subprocess.Popen(
        [*_bench(out, *args), "--workers", "1"],
        cwd=tmp_path,
        env=environment(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # "rmp-drake: bench: N trials ..." is printed once the first run holds the lock.
        _wait_for_line(first, "rmp-drake: bench: 2 trials")
        second = subprocess.run(
            [*_bench(out, *args), "--workers", "1"],
            cwd=tmp_path,
            env=environment(),
            capture_output=True,
            text=True,
            timeout=GUARD,
        )
        stdout, stderr = first.communicate(timeout=GUARD)
    finally:
        if first.poll() is None:  # pragma: no cover - only when the test already failed
            first.kill()
            first.wait()
    assert second.returncode == 2, second.stderr
    (line,) = second.stderr.splitlines()
    assert line.startswith(f"rmp-drake: {out}: another rmp-drake bench run is writing")
    assert second.stdout == ""
    assert first.returncode == 0, stderr
    with open(out / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    keys = [(r["controller"], r["env"], r["trial"]) for r in rows]
    assert sorted(keys) == [("rmpflow", "env_small_0", "0"), ("rmpflow", "env_small_0", "1")]


_TAKE_LOCK = """
import sys
from rmp_drake.benchmark.store import StoreError, StoreLock
try:
    StoreLock(sys.argv[1]).__enter__()
except StoreError as e:
    print(e)
    sys.exit(2)
"""


def _take_lock_elsewhere(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _TAKE_LOCK, str(folder)],
        env=environment(),
        capture_output=True,
        text=True,
        timeout=GUARD,
    )


def test_the_lock_is_refused_across_processes_and_nests_within_one(tmp_path):
    with StoreLock(tmp_path), StoreLock(tmp_path):  # the same process: nested
        probe = _take_lock_elsewhere(tmp_path)
        assert probe.returncode == 2 and "is writing these results" in probe.stdout
    again = _take_lock_elsewhere(tmp_path)  # released: another process takes it now
    assert again.returncode == 0, again.stdout + again.stderr
    assert list(tmp_path.iterdir()) == []  # the lock writes no file


def test_sigkill_of_the_main_process_leaves_no_worker_behind(tmp_path):
    out = tmp_path / "out"
    args = ["--envs", "env_small_0", "--targets", "0-5", "--controllers", "pf_basic"]
    main = subprocess.Popen(
        [*_bench(out, *args), "--workers", "2"],
        cwd=tmp_path,
        env=environment(),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # its own group: the cleanup below can reach every process
    )
    workers: list[int] = []
    try:
        _wait_for_line(main, "rmp-drake: bench: 6 trials")
        deadline = time.monotonic() + GUARD
        # The pool spawns its workers (and multiprocessing's resource tracker) as the
        # first trials are submitted; wait until both workers run.
        while time.monotonic() < deadline:
            workers = _children(main.pid)
            if len(workers) >= 2:
                break
            time.sleep(0.05)
        assert len(workers) >= 2, workers
        main.send_signal(signal.SIGKILL)  # the main process alone, not its group
        main.wait()
        killed = time.monotonic()
        while time.monotonic() - killed < ORPHAN_GRACE and any(_alive(p) for p in workers):
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        assert left == [], f"orphans {ORPHAN_GRACE:g} s after the kill: {left}"
    finally:
        for pid in workers:  # only what this test started
            if _alive(pid):  # pragma: no cover - only when the test already failed
                os.kill(pid, signal.SIGKILL)
        if main.poll() is None:  # pragma: no cover
            main.kill()
            main.wait()


def test_run_json_is_replaced_whole(tmp_path, monkeypatch):
    path = tmp_path / RUN_JSON
    write_atomic(path, '{"a": 1}\n')
    assert read_run_json(path) == {"a": 1}

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_atomic(path, '{"a": 2, "b": "' + "x" * 100_000 + '"}\n')
    assert read_run_json(path) == {"a": 1}  # the old file, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == [RUN_JSON]  # no temporary left


def test_a_new_store_writes_run_json_through_a_rename(tmp_path, monkeypatch):
    renamed = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (renamed.append(Path(b).name), real(a, b)))
    ResultsStore(tmp_path, protocol())
    assert renamed == [RUN_JSON]
    assert json.loads((tmp_path / RUN_JSON).read_text()) == json.loads(json.dumps(protocol()))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda d: (d / "run.json").write_text('{"drive": "fixed'), "run.json: is not valid JSON"),
        (lambda d: (d / "run.json").write_text("[1, 2]"), "holds a JSON list"),
        (lambda d: (d / "run.json").write_bytes(b"\xff\xfe\x00"), "run.json: is not UTF-8"),
        (lambda d: (d / "run.json").mkdir(), "run.json: is a folder"),
        (lambda d: (d / "trials.csv").mkdir(), "trials.csv: is a folder"),
        (lambda d: os.mkfifo(d / "trials.csv"), "trials.csv: is not a regular file"),
        (lambda d: (d / "trials.csv").write_text("a,b\n1,2\n"), "unexpected header"),
    ],
)
def test_a_damaged_store_is_refused_naming_the_file_and_nothing_is_written(
    tmp_path, damage, message
):
    damage(tmp_path)
    before = sorted(tmp_path.iterdir())
    with pytest.raises(StoreError, match=message) as error:
        check_store(tmp_path, protocol())
    assert str(tmp_path) in str(error.value) and len(str(error.value).splitlines()) == 1
    with pytest.raises(StoreError, match=message):
        ResultsStore(tmp_path, protocol())
    assert sorted(tmp_path.iterdir()) == before


def test_check_store_accepts_a_missing_or_empty_folder(tmp_path):
    check_store(tmp_path / "nowhere", protocol())
    check_store(tmp_path, protocol())
    assert ONE_TRIAL  # the one-trial selection the command-line store cases use
