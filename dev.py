#!/usr/bin/env python3
"""Sets up the project's environment (once) and runs its main job or its tests.

    python3 dev.py demo [ARGS...]   # set up, then run `rmp-drake demo ARGS...`
    python3 dev.py test [ARGS...]   # set up, then run `pytest ARGS...`

The environment is ``.venv`` beside this file, with the package installed editable with
its ``test``, ``sims``, ``dev`` and ``cluster`` (Ray, for the benchmark's Ray executor
test) extras. It is (re)installed only when ``pyproject.toml`` changed since the last
install, so a second run reuses it.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYTHON = VENV / "bin" / "python"
STAMP = VENV / ".rmp_drake-install-stamp"


def ensure_environment() -> None:
    """Creates ``.venv`` and installs the package when missing or out of date."""
    if not PYTHON.exists():
        print(f"dev.py: creating {VENV}", flush=True)
        subprocess.check_call([sys.executable, "-m", "venv", str(VENV)])
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if STAMP.exists() and STAMP.read_text() == digest:
        return
    print("dev.py: installing rmp_drake with its test, sims, dev and cluster extras", flush=True)
    pip = [str(PYTHON), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    subprocess.check_call([*pip, "--upgrade", "pip"])
    subprocess.check_call([*pip, "-e", f"{ROOT}[test,sims,dev,cluster]"])
    STAMP.write_text(digest)


def main() -> int:
    """Dispatches ``demo`` or ``test``; returns the command's exit code."""
    if len(sys.argv) < 2 or sys.argv[1] not in ("demo", "test"):
        print(__doc__)
        return 2
    verb, args = sys.argv[1], sys.argv[2:]
    ensure_environment()
    env = dict(os.environ)
    if verb == "demo":
        command = [str(VENV / "bin" / "rmp-drake"), "demo", *args]
    else:
        command = [str(PYTHON), "-m", "pytest", *args]
    return subprocess.call(command, cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main())
