"""The benchmark's results: a resumable per-trial CSV store and the summary tables.

:class:`ResultsStore` keeps ``trials.csv`` (one row per finished trial, appended and
flushed to disk as each trial finishes) beside ``run.json`` (the protocol the rows were
measured under). Re-opening the store with the same protocol reads the finished rows
back, so an interrupted run continues where it stopped; a different protocol, or a row
measured on a scenario file that has changed since, is refused (its numbers would not
be comparable).

:func:`summarize` computes the Fig. 4 measures per controller (mean and standard
deviation over the trials); :func:`write_summary` writes them as Markdown and JSON.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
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

_TYPES = {f.name: f.type for f in fields(TrialResult)}


class StoreError(ValueError):
    """The results store cannot be used for this run (message is one line)."""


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
        StoreError: if the header is not :data:`RESULT_FIELDS` or a row is malformed.
    """
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a row cut by a kill mid-write
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return []
    if tuple(rows[0]) != RESULT_FIELDS:
        raise StoreError(f"{path}: unexpected header (expected {','.join(RESULT_FIELDS)})")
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
        if self.run_path.exists():
            stored = json.loads(self.run_path.read_text(encoding="utf-8"))
            if stored != protocol:
                diff = sorted(
                    k for k in set(stored) | set(protocol) if stored.get(k) != protocol.get(k)
                )
                raise StoreError(
                    f"{self.folder} holds results measured under another protocol"
                    f" (differs in {', '.join(diff)}); use another --out"
                )
        else:
            self.run_path.write_text(json.dumps(protocol, indent=2) + "\n", encoding="utf-8")
        self.protocol = protocol
        self.rows: dict[tuple[str, str, int], TrialResult] = {}
        if self.csv_path.exists():
            for row in read_trials_csv(self.csv_path):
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
        for (_, env, trial), row in self.rows.items():
            if env in hashes and row.scene_hash != hashes[env]:
                raise StoreError(
                    f"{self.csv_path}: trial {trial} of {env} was measured on another version"
                    f" of its scenario file (hash {row.scene_hash}, now {hashes[env]});"
                    " use another --out"
                )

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
    md.write_text(text, encoding="utf-8")
    js.write_text(
        json.dumps({"controllers": summary, "info": info or {}}, indent=2) + "\n",
        encoding="utf-8",
    )
    return [md, js]
