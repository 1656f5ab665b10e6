"""Run every bad input of ``tests/cli_cases.py`` through ``rmp-drake`` and print a table.

For each case: its class, the exit code, the number of lines on stderr and stdout, the
wall-clock seconds of the whole command (interpreter start included), the files written,
changed or removed in its working folder, and the error line. The load average is
printed with the table (the seconds move with it).

Usage (from the repository root)::

    .venv/bin/python sims/check_bad_inputs.py [--only SUBSTRING] [--markdown]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from cli_cases import CASES, run_cli, tree  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="run the cases whose name contains this")
    parser.add_argument("--markdown", action="store_true", help="a Markdown table")
    args = parser.parse_args()
    rows = []
    start_load = os.getloadavg()
    for case in CASES:
        if args.only not in case.name:
            continue
        with tempfile.TemporaryDirectory() as folder:
            tmp = Path(folder)
            argv = case.setup(tmp)
            before = tree(tmp)
            t0 = time.perf_counter()
            proc = run_cli(argv, cwd=tmp)
            seconds = time.perf_counter() - t0
            after = tree(tmp)
        changed = sorted(str(p) for p in set(before) ^ set(after)) + sorted(
            str(p) for p in set(before) & set(after) if before[p] != after[p]
        )
        err = proc.stderr.splitlines()
        ok = proc.returncode == 2 and len(err) == 1 and all(e in err[0] for e in case.expected)
        rows.append(
            (
                case.kind,
                case.name,
                proc.returncode,
                len(err),
                len(proc.stdout.splitlines()),
                seconds,
                len(changed),
                "ok" if ok and not changed else "FAIL",
                err[0] if err else "",
            )
        )
        print(
            f"{case.kind:18s} {case.name:48s} exit {proc.returncode} {seconds:5.1f} s", flush=True
        )
    end_load = os.getloadavg()
    print(
        f"load average at start {start_load[0]:.2f}, at end {end_load[0]:.2f}"
        f" ({os.cpu_count()} cores)"
    )
    if args.markdown:
        print("\n| class | case | exit | stderr lines | stdout lines | s | files written | |")
        print("|---|---|---|---|---|---|---|---|")
        for kind, name, code, nerr, nout, sec, files, verdict, _ in rows:
            print(
                f"| {kind} | {name} | {code} | {nerr} | {nout} | {sec:.1f} | {files} | {verdict} |"
            )
    else:
        for row in rows:
            print(" | ".join(str(x) if not isinstance(x, float) else f"{x:.1f}" for x in row))
    return 0 if all(r[7] == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
