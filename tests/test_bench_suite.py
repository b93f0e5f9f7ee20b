"""bench/run_all.py, the benchmark suite: its registry covers every script of bench/, targets are read right, a
bench that raises or has no measure() does not stop the suite, and a quick run writes and compares its CSV.

None of these asserts a time: the figures are the benchmarks' business (house rule: benchmarks, not timed tests).
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH_DIR = REPO / "bench"
sys.path.insert(0, str(BENCH_DIR))

import run_all  # noqa: E402
from _common import Row, Skipped, target_met  # noqa: E402

#: Rewritten around `hierface evaluate` by name; registered from the start, SKIPPED while without measure(args).
PENDING = ("eval_cv", "eval_speakers", "seam_step")


def test_every_bench_script_is_in_the_registry():
    scripts = {p.name for p in BENCH_DIR.glob("*.py")} - set(run_all.NOT_SCRIPTS)
    run = {b.name for b in run_all.SUITE}
    not_run = set(run_all.NOT_RUN)
    assert not run & not_run, f"both run and not run: {run & not_run}"
    assert {f"{n}.py" for n in run | not_run} == scripts, (
        f"not in the registry: {sorted(scripts - {f'{n}.py' for n in run | not_run})}; "
        f"registered but no such script: {sorted({f'{n}.py' for n in run | not_run} - scripts)}")
    assert len(run) == len(run_all.SUITE), "a bench registered twice"
    for name, reason in run_all.NOT_RUN.items():
        assert reason.strip() and "\n" not in reason, f"{name}: the reason must be one line"
    for b in run_all.SUITE:
        assert set(b.needs) <= set(run_all.NEEDS), f"{b.name} needs {b.needs}"


def test_the_evaluations_are_registered_and_every_other_bench_defines_measure():
    names = [b.name for b in run_all.SUITE]
    for name in PENDING:
        assert name in names
    for b in run_all.SUITE:
        if b.name in PENDING and not run_all.defines_measure(b.name):
            continue
        assert run_all.defines_measure(b.name), f"bench/{b.name}.py has no measure(args)"
        module = __import__(b.name)
        assert callable(module.measure)
        # its defaults and its quick variant parse
        module.parser().parse_args([])
        module.parser().parse_args(list(b.quick))


@pytest.mark.parametrize("value, target, met", [
    (49.9, ">= 50", False), (50, ">= 50", True), (50.1, ">=50", True),
    (60, "<= 60", True), (60.01, "<= 60", False),
    (1.0, "0.8-1.2", True), (0.8, "0.8-1.2", True), (1.2, "0.8-1.2", True), (1.21, "0.8-1.2", False),
    (0.79, "0.8-1.2", False), (0.0, "-1-1", True), (-1.5, "-1-1", False),
    (0, "== 0", True), (1, "== 0", False), (3, "> 2", True), (2, "> 2", False), (1, "< 2", True),
    (math.nan, ">= 50", False), (math.nan, "0.8-1.2", False),
    (5, "", None), (5, "  ", None),
])
def test_target_met(value, target, met):
    assert target_met(value, target) is met


@pytest.mark.parametrize("target", ["about 50", "50", ">= fifty", "1.2-0.8", "within 10%"])
def test_an_unreadable_target_is_an_error(target):
    with pytest.raises(ValueError):
        target_met(1.0, target)


def test_row_of_decides_met():
    assert Row.of("bench_x", "speed", 49.9, "frames/s", ">= 50") == Row("bench_x", "speed", 49.9, "frames/s",
                                                                          ">= 50", False)
    assert Row.of("bench_x", "ratio", 1, "x", "0.8-1.2").met is True
    assert Row.of("bench_x", "size", 3, "MB").met is None


def _fake(monkeypatch, name: str, **attrs) -> run_all.Bench:
    module = types.ModuleType(name)
    for k, v in attrs.items():
        setattr(module, k, v)
    monkeypatch.setitem(sys.modules, name, module)
    return run_all.Bench(name)


def test_a_bench_that_raises_fails_one_that_cannot_run_skips_and_the_suite_goes_on(monkeypatch, capsys):
    def broken(args):
        raise RuntimeError("disk on fire")

    def absent(args):
        raise Skipped("needs a thing that is not here")

    def leaves(args):
        raise SystemExit("hierface train exited with 1")

    def fine(args):
        return [Row.of("fake_fine", "ratio", 2.0, "x", ">= 1")]

    outcomes = [run_all.run_bench(_fake(monkeypatch, name, measure=fn), quick=False)
                for name, fn in (("fake_broken", broken), ("fake_absent", absent), ("fake_exits", leaves),
                                 ("fake_fine", fine))]
    outcomes.append(run_all.run_bench(_fake(monkeypatch, "fake_pending"), quick=False))
    status = {o.bench.name: (o.status, o.reason) for o in outcomes}
    assert status["fake_broken"] == ("FAILED", "RuntimeError: disk on fire")
    assert status["fake_absent"] == ("SKIPPED", "needs a thing that is not here")
    assert status["fake_exits"] == ("FAILED", "SystemExit: hierface train exited with 1")
    assert status["fake_fine"] == ("ok", "")
    assert status["fake_pending"] == ("SKIPPED", "no measure() yet")
    assert "disk on fire" in capsys.readouterr().err          # the traceback, above the table
    text = run_all.table(outcomes, None)
    assert "FAILED: RuntimeError: disk on fire" in text and "SKIPPED: no measure() yet" in text
    assert [line.split()[-2:] for line in text.splitlines() if "ratio" in line] == [["yes", "0"]]


def test_a_script_without_measure_is_skipped_without_importing_it(monkeypatch, tmp_path):
    """As eval_cv, eval_speakers and seam_step were while being rewritten: no measure(), maybe not importable."""
    (tmp_path / "being_rewritten.py").write_text("import no_such_module_here\n\ndef main():\n    pass\n")
    (tmp_path / "rewritten.py").write_text("def measure(args):\n    return []\n")
    monkeypatch.setattr(run_all, "BENCH_DIR", tmp_path)
    outcome = run_all.run_bench(run_all.Bench("being_rewritten"), quick=True)
    assert (outcome.status, outcome.reason) == ("SKIPPED", "no measure() yet")
    assert "being_rewritten" not in sys.modules
    assert run_all.defines_measure("rewritten")
    (tmp_path / "half_written.py").write_text("def measure(args:\n")
    assert run_all.run_bench(run_all.Bench("half_written"), quick=False).status == "FAILED"


def test_a_missing_need_skips_with_its_reason(monkeypatch):
    monkeypatch.setattr(run_all, "DATA", Path("/nonexistent/shared/data"))
    bench = _fake(monkeypatch, "fake_needs_data", measure=lambda args: pytest.fail("measure() was called"))
    bench = run_all.Bench(bench.name, needs=("data",))
    outcome = run_all.run_bench(bench, quick=False)
    assert (outcome.status, outcome.reason) == ("SKIPPED", "shared data not found at /nonexistent/shared/data")


def _suite(csv_path: Path, *extra: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(BENCH_DIR / "run_all.py"), "--only", "bench_warp", "--quick",
                           "--csv", str(csv_path), *extra], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_quick_warp_run_appends_to_the_csv_and_compares(shared_data, tmp_path):
    path = tmp_path / "results.csv"
    first = _suite(path)
    assert "QUICK" in first.stdout and "--repeats 5" in first.stdout
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(run_all.CSV_COLUMNS)
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    figures = [r["figure"] for r in rows]
    assert len(figures) == len(set(figures)) >= 2, figures                      # one row per figure
    assert {r["bench"] for r in rows} == {"bench_warp"} and {r["quick"] for r in rows} == {"yes"}
    assert len({r["run_id"] for r in rows}) == 1
    ratio = next(r for r in rows if r["figure"] == "ratio skimage / hierface")
    assert ratio["target"] == ">= 20" and ratio["met"] in ("yes", "no") and float(ratio["value"]) > 0
    for r in rows:                                         # every figure is in the printed table
        assert r["figure"] in first.stdout

    second = _suite(path, "--compare")
    text = path.read_text()
    assert text.count("run_id,") == 1, "a second header"
    with open(path, newline="") as f:
        rows2 = list(csv.DictReader(f))
    assert len(rows2) == 2 * len(rows) and len({r["run_id"] for r in rows2}) == 2
    table = second.stdout[second.stdout.index("===== results"):]
    header = next(line for line in table.splitlines() if line.startswith("bench "))
    assert header.split()[-3:] == ["new/prev", "bench", "s"] and "previous" in header
    line = next(line for line in table.splitlines() if "ratio skimage / hierface" in line)
    cells = line.split()
    previous, new_over_prev = float(cells[-2]), float(cells[-1])
    assert previous == pytest.approx(float(ratio["value"]), rel=1e-3)
    assert new_over_prev > 0


@pytest.mark.parametrize("argv, message", [
    (["--only", "no_such_bench"], "no benchmark 'no_such_bench'"),
    (["--skip", "mutants"], "mutants is not run by the suite"),
])
def test_only_and_skip_name_registered_benches(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        run_all.main(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_only_and_skip_select_in_suite_order():
    ap = run_all.parser()
    picked = run_all.selected(ap.parse_args(["--only", "bench_live", "bench_warp", "--skip", "bench_live"]), ap)
    assert [b.name for b in picked] == ["bench_warp"]
    assert [b.name for b in run_all.selected(ap.parse_args(["--skip", "bench_warp"]), ap)] == \
        [b.name for b in run_all.SUITE if b.name != "bench_warp"]
