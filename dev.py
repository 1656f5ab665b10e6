#!/usr/bin/env python3
"""Sets up the project's environment (once) and runs its main job or its tests.

    python3 dev.py demo [ARGS...]   # set up, then run `rmp-drake demo ARGS...`
    python3 dev.py test [ARGS...]   # set up, then run `pytest ARGS...`
    python3 dev.py lock [ARGS...]   # refresh requirements.lock (see below)

The environment is ``.venv`` beside this file. It holds exactly the distributions of
``requirements.lock`` (pinned versions, each with its sha256 hash, installed with
``pip install --require-hashes``), then the package itself, editable and without
dependencies, with its ``test``, ``sims``, ``dev`` and ``cluster`` (Ray, for the
benchmark's Ray executor test) extras already among the locked ones. It is recreated
only when ``pyproject.toml`` or ``requirements.lock`` changed since the last install
(a hash stamp in ``.venv``), so a second run reuses it.

The lock's hashes are those of the files for the interpreter and platform it was
written on (its ``# target:`` line). On another one the same versions are installed
without hash checking (pip picks that platform's files), and dev.py says so.

``lock`` resolves the newest versions that ``pyproject.toml``'s ranges allow in a
scratch environment, installs exactly those (by hash), runs the test suite there
(``pytest ARGS...``) and writes ``requirements.lock`` only when the suite passed; the
current lock and ``.venv`` are left as they were otherwise.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
LOCK = ROOT / "requirements.lock"
STAMP_NAME = ".rmp_drake-install-stamp"
EXTRAS = "test,sims,dev,cluster"
#: Installed besides the project's requirements: pip itself, and setuptools, the build
#: backend of the editable install (built without isolation, so with the locked one).
TOOLS = ("pip", "setuptools")
#: Bumped when the install recipe below changes (part of the stamp).
RECIPE = "locked-2"


def target() -> str:
    """This interpreter and platform, as the lock's ``# target:`` line names them."""
    return f"cp{sys.version_info.major}{sys.version_info.minor} {sys.platform} {platform.machine()}"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def pip(python: Path, *args: str) -> None:
    subprocess.check_call(
        [str(python), "-m", "pip", "--disable-pip-version-check", "-q", *args], cwd=ROOT
    )


def lock_target(lock: Path) -> str | None:
    for line in lock.read_text().splitlines():
        if line.startswith("# target:"):
            return line.split(":", 1)[1].strip()
    return None


def locked_versions(text: str) -> list[str]:
    """The ``name==version`` lines of a lock's text."""
    return [line.split()[0] for line in text.splitlines() if "==" in line and line[0] != "#"]


def install_locked(venv: Path, lock: Path) -> None:
    """Creates ``venv`` afresh with exactly the lock's distributions, then the project."""
    subprocess.check_call([sys.executable, "-m", "venv", "--clear", str(venv)])
    python = venv_python(venv)
    if lock_target(lock) == target():
        pip(python, "install", "--require-hashes", "--no-deps", "-r", str(lock))
    else:
        print(
            f"dev.py: {lock.name} was written for {lock_target(lock)}, this is {target()}:"
            " installing its versions without hash checking",
            flush=True,
        )
        pins = locked_versions(lock.read_text())
        pins_file = venv / "locked-versions.txt"
        pins_file.write_text("\n".join(pins) + "\n")
        pip(python, "install", "--no-deps", "-r", str(pins_file))
    # Every requirement of every locked distribution is locked too (pip check), and
    # nothing outside the lock is fetched for the project (no deps, no build isolation).
    pip(python, "install", "--no-deps", "--no-build-isolation", "-e", f"{ROOT}[{EXTRAS}]")
    subprocess.check_call([str(python), "-m", "pip", "check"], cwd=ROOT)


def ensure_environment() -> None:
    """Creates ``.venv`` from the lock when missing or out of date."""
    digest = hashlib.sha256(
        RECIPE.encode() + (ROOT / "pyproject.toml").read_bytes() + LOCK.read_bytes()
    ).hexdigest()
    stamp = VENV / STAMP_NAME
    if venv_python(VENV).exists() and stamp.exists() and stamp.read_text() == digest:
        return
    print(f"dev.py: installing {VENV} from {LOCK.name} (rmp_drake with [{EXTRAS}])", flush=True)
    install_locked(VENV, LOCK)
    (VENV / STAMP_NAME).write_text(digest)


def lock_text(report: dict) -> str:
    """``requirements.lock`` from a ``pip install --report`` of the project and TOOLS."""
    lines = []
    for item in sorted(report["install"], key=lambda i: i["metadata"]["name"].lower()):
        name, version = item["metadata"]["name"], item["metadata"]["version"]
        info = item["download_info"]
        if "dir_info" in info:  # the project itself: installed editable
            continue
        sha256 = info["archive_info"]["hashes"]["sha256"]
        file = info["url"].rsplit("/", 1)[-1]
        lines.append(f"{name}=={version} \\\n    --hash=sha256:{sha256}\n    # {file}")
    header = [
        "# The tested environment of rmp_drake: every distribution `python3 dev.py` installs,",
        "# with the exact version and the sha256 of the file, installed with",
        "# `pip install --require-hashes` (the project itself then: editable, --no-deps).",
        "# Written by `python3 dev.py lock` after the test suite passed with exactly these;",
        "# do not edit by hand. The hashes are those of the files for this target:",
        f"# target: {target()}",
        f"# written: {date.today().isoformat()}",
    ]
    return "\n".join(header + lines) + "\n"


def lock(pytest_args: list[str]) -> int:
    """Resolves the newest allowed versions, tests them, writes the lock if they pass."""
    with tempfile.TemporaryDirectory(prefix="rmp_drake-lock-") as scratch:
        scratch = Path(scratch)
        venv = scratch / "venv"
        subprocess.check_call([sys.executable, "-m", "venv", str(venv)])
        python = venv_python(venv)
        pip(python, "install", "--upgrade", *TOOLS)
        report = scratch / "report.json"
        print("dev.py lock: resolving the newest versions pyproject.toml allows", flush=True)
        pip(
            python,
            "install",
            "--dry-run",
            "--ignore-installed",
            "--report",
            str(report),
            *TOOLS,
            f"{ROOT}[{EXTRAS}]",
        )
        candidate = scratch / LOCK.name
        candidate.write_text(lock_text(json.loads(report.read_text())))
        print("dev.py lock: installing them (by hash) in a scratch environment", flush=True)
        install_locked(venv, candidate)
        print("dev.py lock: running the test suite with them", flush=True)
        code = subprocess.call([str(python), "-m", "pytest", *pytest_args], cwd=ROOT)
        if code != 0:
            print(f"dev.py lock: the suite failed (exit {code}); {LOCK.name} is unchanged")
            return code
        old = LOCK.read_text() if LOCK.exists() else ""
        shutil.copyfile(candidate, LOCK)
    changes = sorted(set(locked_versions(LOCK.read_text())) - set(locked_versions(old)))
    print(f"dev.py lock: wrote {LOCK.name}; new or changed: {', '.join(changes) or 'none'}")
    return 0


def main() -> int:
    """Dispatches ``demo``, ``test`` or ``lock``; returns the command's exit code."""
    if len(sys.argv) < 2 or sys.argv[1] not in ("demo", "test", "lock"):
        print(__doc__)
        return 2
    verb, args = sys.argv[1], sys.argv[2:]
    if verb == "lock":
        return lock(args)
    ensure_environment()
    env = dict(os.environ)
    if verb == "demo":
        command = [str(VENV / "bin" / "rmp-drake"), "demo", *args]
    else:
        command = [str(venv_python(VENV)), "-m", "pytest", *args]
    return subprocess.call(command, cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main())
