"""Configuration shared by the whole test suite.

Helpers. The modules beside this file that are not tests (``drake_models``,
``leaf_checks``, ``numerics``, ``random_systems``) are imported by name, e.g.
``from leaf_checks import assert_rel_close``: pyproject.toml's ``pythonpath = ["tests"]``
makes pytest put this folder first on ``sys.path`` before any test module is imported,
whatever the working folder and the import mode (``--import-mode=importlib`` too).

Hypothesis. The property tests bound their work by counting (``max_examples``), never by
the clock: no deadline, and no ``too_slow`` health check (a loaded machine is slow). They
draw the same examples on every machine and every run (``derandomize``, no example
database), so a fresh machine tests what every other one tested; set
``HYPOTHESIS_PROFILE=explore`` to draw new random examples instead.

Counting. :func:`record_opened` records which files a test's code opens (Python's audit
events), for tests that assert a file is refused before it is read.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "default",
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    database=None,
)
settings.register_profile("explore", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

#: The lists that :func:`_audit` appends every opened path to (one per open fixture).
_OPEN_RECORDS: list[list[Path]] = []


def _audit(event: str, args: tuple) -> None:
    if event == "open" and _OPEN_RECORDS and isinstance(args[0], str | bytes | os.PathLike):
        path = Path(os.fsdecode(args[0]))
        for record in _OPEN_RECORDS:
            record.append(path)


sys.addaudithook(_audit)  # audit hooks cannot be removed: it records only inside the fixture


@contextlib.contextmanager
def _recording_opened():
    record: list[Path] = []
    _OPEN_RECORDS.append(record)
    try:
        yield record
    finally:
        _OPEN_RECORDS.remove(record)


@pytest.fixture
def record_opened():
    """A context manager: ``with record_opened() as paths:`` lists the files opened inside
    it (``open``, ``Path.open``, ... of any module), in order."""
    return _recording_opened
