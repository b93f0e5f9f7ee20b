"""Run the file readers' fuzz tests with many examples; report, per test, the examples run and the failures found.

    .venv/bin/python bench/fuzz_readers.py [FILES_OR_NODE_IDS ...] [--profile bench] [-k EXPR]
                                           [--timeout SECONDS] [--verbose]

Runs ``pytest`` on each fuzz test file (default: every ``tests/fuzz/test_fuzz_*.py``) with
``HIERFACE_FUZZ_PROFILE=bench`` (10,000 examples per test; see tests/fuzz/conftest.py) and
``--hypothesis-show-statistics``, one pytest process per file so that a file that runs past
``--timeout`` loses only its own figures. Prints one row per test:

- ``examples``: test cases run (passing + failing, in the reuse and generate phases);
- ``invalid``: cases Hypothesis discarded (``assume`` or filters);
- ``failing``: failing cases met while generating (0 when the reader kept its promises);
- ``outcome``: pytest's verdict; a failed test's minimal falsifying example is in pytest's
  output (``--verbose`` prints it).

Exit status: 0 when every test passed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_HEADER = re.compile(r"^(\S+::\S+):\s*$")
_PHASE = re.compile(r"^\s*- during (\w+) phase")
_COUNTS = re.compile(r"(\d+) passing(?: examples)?, (\d+) failing(?: examples)?,? (?:and )?(\d+) invalid")


def parse_statistics(text: str) -> dict[str, dict[str, int]]:
    """``test id -> {"examples", "failing", "invalid", "shrinks"}`` from ``--hypothesis-show-statistics`` output."""
    stats: dict[str, dict[str, int]] = {}
    current, phase = None, None
    for line in text.splitlines():
        m = _HEADER.match(line)
        if m:
            current = m.group(1)
            stats[current] = {"examples": 0, "failing": 0, "invalid": 0, "shrinks": 0}
            continue
        m = _PHASE.match(line)
        if m:
            phase = m.group(1)
            continue
        m = _COUNTS.search(line)
        if m and current is not None:
            passing, failing, invalid = (int(v) for v in m.groups())
            s = stats[current]
            if phase == "shrink":
                s["shrinks"] += passing + failing
            else:
                s["examples"] += passing + failing
                s["failing"] += failing if phase == "generate" else 0
                s["invalid"] += invalid
    return stats


def parse_outcomes(junit: Path) -> dict[str, tuple[str, float]]:
    """``test id -> (outcome, seconds)`` from pytest's JUnit XML."""
    out: dict[str, tuple[str, float]] = {}
    if not junit.exists():
        return out
    for case in ET.parse(junit).getroot().iter("testcase"):
        path = case.get("classname", "").replace(".", "/") + ".py"
        test_id = f"{path}::{case.get('name')}"
        outcome = "passed"
        for child in case:
            if child.tag in ("failure", "error"):
                outcome = "FAILED" if child.tag == "failure" else "ERROR"
            elif child.tag == "skipped":
                outcome = "skipped"
        out[test_id] = (outcome, float(case.get("time", 0.0)))
    return out


def run_file(target: str, profile: str, keyword: str | None, timeout: float, verbose: bool
             ) -> tuple[dict[str, dict[str, int]], dict[str, tuple[str, float]], int, str]:
    """Run pytest on one file (or node id); returns (statistics, outcomes, return code, output)."""
    with tempfile.TemporaryDirectory(prefix="hierface-fuzz-bench-") as tmp:
        junit = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--hypothesis-show-statistics",
               f"--junitxml={junit}", "-o", "junit_family=xunit1", target]
        if keyword:
            cmd += ["-k", keyword]
        env = dict(os.environ, HIERFACE_FUZZ_PROFILE=profile, QT_QPA_PLATFORM="offscreen")
        try:
            proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
            text, code = proc.stdout + proc.stderr, proc.returncode
        except subprocess.TimeoutExpired as exc:
            text = (exc.stdout or b"").decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
            text += f"\n(timed out after {timeout:.0f} s)"
            code = -1
        if verbose:
            print(text)
        return parse_statistics(text), parse_outcomes(junit), code, text


def failure_summary(text: str) -> str:
    """From pytest's output: each failing test's location lines, its error lines and its replay blob (the
    falsifying example itself can be hundreds of kilobytes of JSON, and is left out)."""
    keep = [ln for ln in text.splitlines()
            if re.match(r"^(_{3,} \S+ _{3,}|\S+\.py:\d+: in \w+|E\s+\w*(Error|Exception|Failed|assert)\b.*|"
                        r"E\s+You can reproduce.*|E\s+@reproduce_failure.*)", ln)]
    return "\n".join(ln[:300] for ln in keep)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="*", help="test files or node ids (default: tests/fuzz/test_fuzz_*.py)")
    ap.add_argument("--profile", default="bench", help="HIERFACE_FUZZ_PROFILE (default: bench)")
    ap.add_argument("-k", dest="keyword", help="pytest -k expression")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per file before it is stopped")
    ap.add_argument("--verbose", action="store_true", help="print pytest's output")
    args = ap.parse_args(argv)
    targets = args.targets or [str(p.relative_to(ROOT))
                               for p in sorted((ROOT / "tests" / "fuzz").glob("test_fuzz_*.py"))]
    rows = []
    ok = True
    t0 = time.perf_counter()
    for target in targets:
        t = time.perf_counter()
        stats, outcomes, code, text = run_file(target, args.profile, args.keyword, args.timeout, args.verbose)
        ok &= code == 0
        if code == -1:
            rows.append((target, "-", "-", "-", "timed out", time.perf_counter() - t))
            continue
        for test_id in sorted(set(stats) | set(outcomes)):
            s = stats.get(test_id, {})
            outcome, secs = outcomes.get(test_id, ("?", 0.0))
            rows.append((test_id, s.get("examples", "-"), s.get("invalid", "-"), s.get("failing", "-"), outcome, secs))
        if code not in (0, 1) and not outcomes:
            rows.append((target, "-", "-", "-", f"pytest exit {code}", time.perf_counter() - t))
            if not args.verbose:
                print(text[-3000:], file=sys.stderr)
        elif code == 1 and not args.verbose:
            print(failure_summary(text), file=sys.stderr)     # the error and how to replay it, not the example
    width = max([len(r[0]) for r in rows] + [4])
    print(f"\nprofile {args.profile!r}, {time.perf_counter() - t0:.0f} s in all")
    print(f"{'test':<{width}}  {'examples':>8}  {'invalid':>7}  {'failing':>7}  {'outcome':<9}  {'seconds':>7}")
    for name, ex, inv, fail, outcome, secs in rows:
        print(f"{name:<{width}}  {ex!s:>8}  {inv!s:>7}  {fail!s:>7}  {outcome:<9}  {secs:7.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
