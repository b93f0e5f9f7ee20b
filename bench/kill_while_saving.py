"""Kill-while-saving at scale: SIGKILL a process saving a model, a project and a recovery copy, many times.

Runs tests/core/test_kill_while_saving.py with ``HIERFACE_KILLS=N`` (default 200 per kind) and
prints, per kind, the kills made, how many landed inside a save (the file on disk one version
ahead of the last save the child reported, or the sidecar ahead of its document) and the
failures found: a file that did not load, a half-written array, or a lost save.

    .venv/bin/python bench/kill_while_saving.py [--kills N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=200, help="kills per kind of file (default 200)")
    args = ap.parse_args()
    import tempfile

    print(f"{'kind':<10} {'kills':>6} {'inside a save':>14} {'failures':>9} {'time s':>8}")
    worst = 0
    report = Path(tempfile.mkdtemp()) / "kills.txt"
    for kind in ("model", "project", "recovery"):
        t = time.perf_counter()
        env = {**os.environ, "HIERFACE_KILLS": str(args.kills), "QT_QPA_PLATFORM": "offscreen",
               "HIERFACE_KILL_REPORT": str(report)}
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                               "tests/core/test_kill_while_saving.py", "-k", kind], cwd=ROOT, env=env,
                              capture_output=True, text=True)
        failed = proc.returncode != 0
        worst = max(worst, int(failed))
        inside = "?"
        if report.exists():
            for line in report.read_text().splitlines():
                k, _, n_inside = line.split()
                if k == kind:
                    inside = n_inside
        print(f"{kind:<10} {args.kills:>6} {inside:>14} {int(failed):>9} {time.perf_counter() - t:>8.0f}")
        if failed:
            print(proc.stdout[-3000:])
    return worst


if __name__ == "__main__":
    sys.exit(main())
