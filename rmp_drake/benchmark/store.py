"""The benchmark's results: a resumable per-trial CSV store and the summary tables.

:class:`ResultsStore` keeps ``trials.csv`` (one row per finished trial, appended and
flushed to disk as each trial finishes) beside ``run.json`` (the protocol the rows were
measured under). Re-opening the store with the same protocol reads the finished rows
back, so an interrupted run continues where it stopped; a different protocol, or a row
measured on a scenario file that has changed since, is refused (its numbers would not
be comparable).

A run holds :class:`StoreLock` on the folder while it writes it: a second run on the same
folder is refused (no duplicate rows). ``run.json`` and the summaries are written whole
or not at all (a temporary file renamed over the old one). A store that cannot be read
(a truncated, empty or binary ``run.json``, a folder in place of a file, a file that is
not UTF-8 or not CSV) is refused with a :class:`StoreError` naming the file;
:func:`check_store` does that before anything is written.

:func:`summarize` computes the Fig. 4 measures per controller (mean and standard
deviation over the trials); :func:`write_summary` writes them as Markdown and JSON.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import stat
from dataclasses import fields
from pathlib import Path

import numpy as np

from rmp_drake.benchmark.trial import (
    LABELS,
    RESULT_FIELDS,
    TrialResult,
)

#: File names inside a benchmark's output folder.
TRIALS_CSV = "trials.csv"
RUN_JSON = "run.json"
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"

#: The five measures of Fig. 4: key → (label, unit).
MEASURES: dict[str, tuple[str, str]] = {
    "time_to_goal": ("time to goal", "s"),
    "path_length": ("C-space path length", "rad"),
    "goal_distance": ("goal distance", "m"),
    "collision_intensity": ("collision intensity", "fraction of time"),
    "collision_failure": ("collision failure", "fraction of trials"),
}

#: Largest ``run.json`` read (bytes): the protocol is ~300 bytes.
MAX_RUN_JSON_BYTES = 1 << 20
#: Largest ``trials.csv`` read (bytes): a row is ~600 bytes, so ~400,000 trials.
MAX_TRIALS_CSV_BYTES = 256 << 20

_TYPES = {f.name: f.type for f in fields(TrialResult)}


class StoreError(ValueError):
    """The results store cannot be used for this run (message is one line)."""


def _damaged(path: Path, what: str) -> StoreError:
    return StoreError(
        f"{path}: {what}; the results store is damaged (move it away or use another --out)"
    )


def _read_store_file(path: Path, limit: int) -> str | None:
    """The UTF-8 text of a store file, or None when there is none.

    Raises:
        StoreError: naming the file: a folder or any other non-regular file, larger than
            ``limit`` bytes, unreadable, or not UTF-8.
    """
    try:
        info = path.stat()
    except FileNotFoundError:
        return None
    except OSError as e:
        raise StoreError(f"{path}: cannot read it: {e.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise _damaged(path, "is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise _damaged(path, "is not a regular file")
    if info.st_size > limit:
        raise _damaged(path, f"is {info.st_size} bytes, more than a store file has ({limit})")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise _damaged(path, "is not a regular file")
            data = f.read(limit + 1)
    except OSError as e:
        raise StoreError(f"{path}: cannot read it: {e.strerror}") from None
    if len(data) > limit:
        raise _damaged(path, f"is more than {limit} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise _damaged(
            path, f"is not UTF-8 text (byte 0x{data[e.start]:02X} on line {line})"
        ) from None


def read_run_json(path: Path | str) -> dict | None:
    """The protocol stored in a ``run.json``, or None when there is none.

    Raises:
        StoreError: naming the file when it is not a JSON object (truncated, empty,
            binary), or not a readable regular file.
    """
    path = Path(path)
    text = _read_store_file(path, MAX_RUN_JSON_BYTES)
    if text is None:
        return None
    try:
        stored = json.loads(text)
    except json.JSONDecodeError as e:
        raise _damaged(path, f"is not valid JSON ({e.msg}, line {e.lineno})") from None
    except RecursionError:
        raise _damaged(path, "is not valid JSON (nested too deeply)") from None
    if not isinstance(stored, dict):
        raise _damaged(path, f"holds a JSON {type(stored).__name__}, not the protocol object")
    return stored


def write_atomic(path: Path | str, text: str) -> None:
    """Writes a text file whole or not at all: a temporary file beside it, synced, then
    renamed over ``path`` (readers see the old file or the new one, never a part)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(temporary, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)  # the rename itself is durable
    finally:
        os.close(folder)


#: The folders this process holds a :class:`StoreLock` on (real path -> depth).
_HELD: dict[str, list] = {}


class StoreLock:
    """An exclusive lock on a results folder while a run writes it (a context manager).

    The lock is the kernel's ``flock`` on the folder itself (no lock file is written);
    it is released when the run ends, however it ends (a kill too). Taking it again in
    the same process nests.

    Args:
        folder: The results folder (it must exist).

    Raises:
        StoreError: on entering, when another process holds the lock (another run
            writes this folder) or the folder cannot be opened.
    """

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        self._key: str | None = None

    def __enter__(self) -> StoreLock:
        key = os.path.realpath(self.folder)
        held = _HELD.get(key)
        if held is not None:
            held[1] += 1
            self._key = key
            return self
        try:
            fd = os.open(self.folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        except OSError as e:
            raise StoreError(
                f"{self.folder}: cannot lock the results folder: {e.strerror}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(
                f"{self.folder}: another rmp-drake bench run is writing these results"
                " (the folder is locked); wait for it to finish or use another --out"
            ) from None
        except OSError as e:
            os.close(fd)
            raise StoreError(
                f"{self.folder}: cannot lock the results folder: {e.strerror}"
            ) from None
        _HELD[key] = [fd, 1]
        self._key = key
        return self

    def __exit__(self, *exc) -> None:
        key, self._key = self._key, None
        if key is None:
            return
        held = _HELD[key]
        held[1] -= 1
        if held[1] == 0:
            del _HELD[key]
            os.close(held[0])  # closing the last descriptor releases the flock


def _encode(name: str, value) -> str:
    if name == "q_final":
        return " ".join(repr(float(x)) for x in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _decode(name: str, text: str):
    kind = _TYPES[name]
    if name == "q_final":
        return [float(x) for x in text.split()]
    if kind == "bool":
        if text not in ("true", "false"):
            raise ValueError(f"{name}: expected true or false, got {text!r}")
        return text == "true"
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    return text


def read_trials_csv(path: Path | str) -> list[TrialResult]:
    """Reads every complete row of a ``trials.csv`` (a torn last line is ignored).

    Raises:
        StoreError: naming the file (and the line) if it is missing, not a readable
            regular UTF-8 file, not CSV, its header is not :data:`RESULT_FIELDS`, or a
            row is malformed.
    """
    path = Path(path)
    text = _read_store_file(path, MAX_TRIALS_CSV_BYTES)
    if text is None:
        raise StoreError(f"{path}: no such file")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a row cut by a kill mid-write
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as e:  # a NUL byte, a field beyond csv's size limit
        raise _damaged(path, f"is not CSV ({e})") from None
    if not rows:
        return []
    if tuple(rows[0]) != RESULT_FIELDS:
        raise _damaged(path, f"has an unexpected header (expected {','.join(RESULT_FIELDS)})")
    out = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(RESULT_FIELDS):
            raise StoreError(f"{path}:{line}: {len(row)} columns, expected {len(RESULT_FIELDS)}")
        try:
            values = {n: _decode(n, t) for n, t in zip(RESULT_FIELDS, row, strict=True)}
        except ValueError as e:
            raise StoreError(f"{path}:{line}: {e}") from None
        out.append(TrialResult(**values))
    return out


def _protocol_difference(folder: Path, stored: dict, protocol: dict) -> StoreError:
    diff = sorted(k for k in set(stored) | set(protocol) if stored.get(k) != protocol.get(k))
    return StoreError(
        f"{folder} holds results measured under another protocol"
        f" (differs in {', '.join(diff)}); use another --out"
    )


def _stale_scene(csv_path: Path, rows: dict, hashes: dict[str, str]) -> StoreError | None:
    for (_, env, trial), row in rows.items():
        if env in hashes and row.scene_hash != hashes[env]:
            return StoreError(
                f"{csv_path}: trial {trial} of {env} was measured on another version"
                f" of its scenario file (hash {row.scene_hash}, now {hashes[env]});"
                " use another --out"
            )
    return None


def check_store(folder: Path | str, protocol: dict, hashes: dict[str, str] | None = None) -> None:
    """Checks, writing nothing, that a run may use a results folder (a missing or empty
    folder may): its ``run.json`` and ``trials.csv`` readable, the same protocol, no row
    measured on another version of a scenario in ``hashes``.

    Args:
        folder: The results folder (it may not exist).
        protocol: The run's protocol.
        hashes: ``{env name: hash of its scenario file now}``.

    Raises:
        StoreError: naming the file that cannot be used and why.
    """
    folder = Path(folder)
    protocol = json.loads(json.dumps(protocol))
    stored = read_run_json(folder / RUN_JSON)
    if stored is not None and stored != protocol:
        raise _protocol_difference(folder, stored, protocol)
    csv_path = folder / TRIALS_CSV
    if _read_store_file(csv_path, MAX_TRIALS_CSV_BYTES) is None:
        return
    rows = {(r.controller, r.env, r.trial): r for r in read_trials_csv(csv_path)}
    stale = _stale_scene(csv_path, rows, hashes or {})
    if stale is not None:
        raise stale


class ResultsStore:
    """``trials.csv`` + ``run.json`` in a folder: append-only, resumable.

    Args:
        folder: The output folder (created by the caller).
        protocol: What the rows are measured under (drive, time-out, convergence
            thresholds, checker); stored in ``run.json`` by the first run and compared
            by every later one.

    Raises:
        StoreError: if the folder holds a run with another protocol, or a malformed
            ``trials.csv``.
    """

    def __init__(self, folder: Path | str, protocol: dict) -> None:
        self.folder = Path(folder)
        self.csv_path = self.folder / TRIALS_CSV
        self.run_path = self.folder / RUN_JSON
        protocol = json.loads(json.dumps(protocol))  # plain JSON values, comparable
        stored = read_run_json(self.run_path)
        rows = None
        if _read_store_file(self.csv_path, MAX_TRIALS_CSV_BYTES) is not None:
            rows = read_trials_csv(self.csv_path)  # read (and refused) before any write
        if stored is None:
            write_atomic(self.run_path, json.dumps(protocol, indent=2) + "\n")
        elif stored != protocol:
            raise _protocol_difference(self.folder, stored, protocol)
        self.protocol = protocol
        self.rows: dict[tuple[str, str, int], TrialResult] = {}
        if rows is not None:
            for row in rows:
                self.rows[(row.controller, row.env, row.trial)] = row
            self._repair_tail()
        else:
            self._write_line(RESULT_FIELDS)

    def _repair_tail(self) -> None:
        """Cuts a torn last line (a kill mid-write) so appends start on a fresh line."""
        data = self.csv_path.read_bytes()
        if data and not data.endswith(b"\n"):
            with open(self.csv_path, "r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def _write_line(self, values) -> None:
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(values)
        with open(self.csv_path, "a", encoding="utf-8") as f:
            f.write(buffer.getvalue())
            f.flush()
            os.fsync(f.fileno())

    def check_scenes(self, hashes: dict[str, str]) -> None:
        """Refuses rows measured on another version of a scenario file.

        Args:
            hashes: ``{env name: hash of its file now}``.

        Raises:
            StoreError: naming the environment whose file changed.
        """
        stale = _stale_scene(self.csv_path, self.rows, hashes)
        if stale is not None:
            raise stale

    def append(self, result: TrialResult) -> None:
        """Writes one finished trial (flushed and synced before returning)."""
        self._write_line([_encode(n, getattr(result, n)) for n in RESULT_FIELDS])
        self.rows[(result.controller, result.env, result.trial)] = result


def _mean_std(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"mean": 0.0, "std": 0.0, "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size)}


def summarize(rows: list[TrialResult], controllers: list[str]) -> dict:
    """The Fig. 4 measures per controller (experiment protocol, docs/benchmark.md).

    Mean and (population) standard deviation over the controller's trials of time to
    goal, path length and goal distance; collision intensity over the trials *with* a
    collision (0 with ``n = 0`` when none collided, as the paper plots it); collision
    failure as the fraction of trials with a collision (its std that of the 0/1 flags).
    Also counts: trials, reached, converged, diverged, collisions, self-collisions, and
    the smallest robot–obstacle and robot–robot distances (exact).

    Args:
        rows: The trials.
        controllers: The controllers to summarize, in output order.
    """
    out = {}
    for name in controllers:
        mine = [r for r in rows if r.controller == name]
        colliding = [r for r in mine if r.collision]
        out[name] = {
            "label": LABELS.get(name, name),
            "time_to_goal": _mean_std([r.time_to_goal for r in mine]),
            "path_length": _mean_std([r.path_length for r in mine]),
            "goal_distance": _mean_std([r.goal_distance for r in mine]),
            "collision_intensity": _mean_std([r.collision_fraction for r in colliding]),
            "collision_failure": _mean_std([float(r.collision) for r in mine]),
            "trials": len(mine),
            "reached": sum(r.reached for r in mine),
            "converged": sum(r.converged for r in mine),
            "diverged": sum(r.diverged for r in mine),
            "collisions": len(colliding),
            "min_distance": min((r.min_distance for r in mine), default=math.nan),
            "self_collisions": sum(r.self_collision for r in mine),
            "min_self_distance": min((r.min_self_distance for r in mine), default=math.nan),
        }
    return out


def _fmt(stat: dict, digits: int) -> str:
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"


def summary_markdown(summary: dict, title: str = "Benchmark summary") -> str:
    """The summary as a Markdown table (one row per controller)."""
    lines = [
        f"## {title}",
        "",
        "Mean ± standard deviation over each controller's trials; collision intensity over"
        " the colliding trials only.",
        "",
        "| controller | trials | time to goal (s) | path length (rad) | goal distance (m) "
        "| collision intensity | collision failure | reached (≤ 1 cm) | converged | diverged "
        "| min distance (mm) | self-collisions | min self distance (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary.values():
        lines.append(
            f"| {s['label']} | {s['trials']} | {_fmt(s['time_to_goal'], 2)} "
            f"| {_fmt(s['path_length'], 2)} | {_fmt(s['goal_distance'], 3)} "
            f"| {_fmt(s['collision_intensity'], 3)} (n = {s['collision_intensity']['n']}) "
            f"| {_fmt(s['collision_failure'], 3)} | {s['reached']} | {s['converged']} "
            f"| {s['diverged']} | {1000 * s['min_distance']:.1f} "
            f"| {s['self_collisions']} | {1000 * s['min_self_distance']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def write_summary(summary: dict, folder: Path | str, info: dict | None = None) -> list[Path]:
    """Writes ``summary.md`` and ``summary.json`` (with ``info``, e.g. the run's command).

    Returns:
        The two paths.
    """
    folder = Path(folder)
    md, js = folder / SUMMARY_MD, folder / SUMMARY_JSON
    text = summary_markdown(summary)
    if info:
        text += "\n" + "\n".join(f"- {k}: {v}" for k, v in info.items()) + "\n"
    write_atomic(md, text)
    write_atomic(js, json.dumps({"controllers": summary, "info": info or {}}, indent=2) + "\n")
    return [md, js]
