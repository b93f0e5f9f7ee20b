"""Every benchmark of the project in one run: one table of the headline figures, each with its target, and a CSV.

Each registered benchmark script is imported and its ``measure(args)`` called in this process, with the
script's default arguments, or with ``--quick`` its quick variant (fewer repeats, shorter durations; labelled
in the output and in the CSV's ``quick`` column, and compared only with other quick runs). BLAS/OpenMP run
one thread (threadpoolctl) around every benchmark, as each script pins them itself. Each script prints its own
report as it goes; at the end comes one table: bench, figure, value, unit, target, met (yes / NO / -) and the
wall time of each bench. A benchmark that needs something absent here (../shared/data, the PulseAudio
server's programs, a display) is SKIPPED with the reason; one that raises is FAILED with the error (its
traceback above the table); the suite goes on. Ctrl-C stops it: the table of the benches that ended is
printed, and their rows are in the CSV already.

Every row is appended to ``--csv`` (default bench/results.csv, git-ignored), with the columns of
:data:`CSV_COLUMNS`; the header is written only when the file is new. A bench's rows are written when that
bench ends, in one write, flushed to disk, so an interrupted suite leaves whole rows only. ``--compare``
puts beside each figure its value in the latest earlier run of the CSV (same bench, figure and quick mode)
and the ratio new / previous: the machine is shared and noisy, so read a change against the others measured
in the same run (each benchmark's own ratios measure its two sides in one run), not as an absolute time.

    .venv/bin/python bench/run_all.py [--quick] [--only NAME ...] [--skip NAME ...] [--csv PATH] [--compare]
    .venv/bin/python bench/run_all.py --list

Exit status: 0 when no benchmark FAILED (a missed target is a result, not a failure), 1 otherwise, 130 when
interrupted.
"""

from __future__ import annotations

import argparse
import ast
import csv
import datetime
import gc
import importlib
import importlib.util
import io
import math
import os
import socket
import subprocess
import sys
import textwrap
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from _common import DATA, ROOT, Row, Skipped

BENCH_DIR = Path(__file__).resolve().parent
DEFAULT_CSV = BENCH_DIR / "results.csv"
CSV_COLUMNS = ("run_id", "git_commit", "host", "bench", "figure", "value", "unit", "target", "met", "quick",
               "seconds")


@dataclass(frozen=True)
class Bench:
    """A benchmark the suite runs: its module (bench/NAME.py), the arguments of its quick variant, what it needs."""

    name: str
    quick: tuple[str, ...] = ()     # arguments of the --quick variant; () = the defaults
    needs: tuple[str, ...] = ()     # "data" (../shared/data), "qt" (PySide6 and a display or offscreen),
                                    # "pulseaudio" (the programs of tests/audio_server.PulseServer)


#: The benchmarks, in the order they run. The Qt ones share one QApplication; bench_mode_slider applies the
#: app's theme to it (as the app does), so it runs after the other Qt ones, which run unthemed on their own.
SUITE: tuple[Bench, ...] = (
    Bench("bench_warp", ("--repeats", "5"), ("data",)),
    Bench("bench_mfcc", ("--repeats", "5", "--cold-repeats", "2"), ("data",)),
    Bench("bench_plots", ("--repeats", "3")),
    Bench("bench_train", ("--runs", "1"), ("data",)),
    Bench("bench_synth", ("--runs", "1"), ("data",)),
    Bench("bench_live", ("--minutes", "1"), ("data",)),
    Bench("annotate_cnn2", ("--only", "cnn2"), ("data",)),
    Bench("bench_train_gui", ("--runs", "1"), ("qt",)),
    Bench("gui_heartbeat", ("--runs", "2"), ("qt",)),
    Bench("bench_timeline", ("--repeats", "3", "--seconds", "30"), ("qt",)),
    Bench("av_drift", ("--seconds", "20"), ("qt", "pulseaudio")),
    Bench("live_latency", ("--minutes", "0.5"), ("data", "qt", "pulseaudio")),
    Bench("bench_mode_slider", ("--steps", "40"), ("qt",)),
    # the evaluations (hierface evaluate's runs); a script without a measure(args) is SKIPPED, not imported
    Bench("eval_cv", ("--seeds", "0"), ("data",)),
    Bench("eval_speakers", (), ("data",)),
    Bench("seam_step", (), ("data",)),
)

#: The other bench/*.py: tools, not benchmarks with figures and targets. Never run by the suite.
NOT_RUN: dict[str, str] = {
    "mutants": "mutation testing of the test suite (breaks code on purpose, runs tests): a check of the tests, "
               "no measured figure",
    "fuzz_readers": "runs the readers' fuzz tests with 10,000 examples each: failures found, not a figure "
                    "with a target",
    "bad_inputs": "the command line's answers to the bad inputs of the robustness review: a behaviour table to read, "
                  "not a figure with a target",
    "kill_while_saving": "SIGKILLs processes while they save, hundreds of times: a robustness check, "
                         "not a measured figure",
    "figure_demo": "draws docs/demo_frames.png from a `hierface demo` folder given on its command line: "
                   "a figure for the docs, nothing measured",
    "signal_sweep": "SIGINT and SIGTERM sent 0-50 ms after each command starts a child, hundreds of times: a "
                    "robustness check (every run stops, nothing replaced or left), not a measured figure",
    "probes": "the review's probes of outputs, hangs and damaged files on two checkouts side by side: a behaviour "
              "table to read, not a figure with a target",
}

#: Files of bench/ that are not scripts of their own.
NOT_SCRIPTS = ("_common.py", "run_all.py")


@dataclass
class Outcome:
    """What one bench gave: status "ok", "SKIPPED", "FAILED" or "INTERRUPTED", its rows and its wall time."""

    bench: Bench
    status: str
    seconds: float
    rows: list[Row] = field(default_factory=list)
    reason: str = ""


# -- what a bench needs ----------------------------------------------------------------------------------------

def _missing_data() -> str:
    if not (DATA / "cnn2" / "cnn2_train.mp4").exists():
        return f"shared data not found at {DATA}"
    return ""


def _missing_qt() -> str:
    if importlib.util.find_spec("PySide6") is None:
        return "PySide6 is not installed"
    platform = os.environ.get("QT_QPA_PLATFORM", "")
    if platform.startswith("xcb") and not os.environ.get("DISPLAY"):
        return "QT_QPA_PLATFORM=xcb but no display (DISPLAY is not set; unset it for offscreen)"
    if platform.startswith("wayland") and not os.environ.get("WAYLAND_DISPLAY"):
        return "QT_QPA_PLATFORM=wayland but no display (WAYLAND_DISPLAY is not set; unset it for offscreen)"
    return ""


def _missing_pulseaudio() -> str:
    sys.path.insert(0, str(ROOT / "tests"))
    from audio_server import INSTALL_HINT, PulseServer

    missing = PulseServer.missing_tools()
    return f"PulseAudio server programs not found: {', '.join(missing)} ({INSTALL_HINT})" if missing else ""


NEEDS = {"data": _missing_data, "qt": _missing_qt, "pulseaudio": _missing_pulseaudio}


def missing_need(bench: Bench) -> str:
    """Why ``bench`` cannot run here ("" when it can)."""
    for need in bench.needs:
        reason = NEEDS[need]()
        if reason:
            return reason
    return ""


# -- running -------------------------------------------------------------------------------------------------

def _error_text(e: BaseException) -> str:
    if isinstance(e, SystemExit):
        return f"SystemExit: {e.code}"
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}".rstrip(": ")


def defines_measure(name: str) -> bool:
    """Whether bench/NAME.py defines a top-level ``measure`` (read from its source: a script without one is not
    imported, so one being rewritten need not import yet)."""
    path = BENCH_DIR / f"{name}.py"
    if not path.exists():
        return name in sys.modules and hasattr(sys.modules[name], "measure")
    tree = ast.parse(path.read_text(), str(path))
    return any(isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Assign, ast.ImportFrom))
               and "measure" in _bound_names(node) for node in tree.body)


def _bound_names(node: ast.stmt) -> set[str]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return {node.name}
    if isinstance(node, ast.Assign):
        return {t.id for t in node.targets if isinstance(t, ast.Name)}
    return {a.asname or a.name for a in node.names}     # from X import measure


def run_bench(bench: Bench, quick: bool) -> Outcome:
    """Import ``bench``'s module and call its ``measure`` (threads pinned to 1); never raises but KeyboardInterrupt."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()

    def done(status: str, rows=(), reason: str = "") -> Outcome:
        return Outcome(bench, status, time.perf_counter() - t0, list(rows), reason)

    try:
        if not defines_measure(bench.name):
            return done("SKIPPED", reason="no measure() yet")
    except SyntaxError as e:              # a script half rewritten
        return done("FAILED", reason=_error_text(e))
    reason = missing_need(bench)
    if reason:
        return done("SKIPPED", reason=reason)
    try:
        module = importlib.import_module(bench.name)
        measure = module.measure
        make_parser = getattr(module, "parser", None)
        argv = list(bench.quick) if quick else []
        args = make_parser().parse_args(argv) if make_parser is not None else argparse.Namespace()
        gc.collect()                      # the last bench's garbage is not collected inside this one's timings
        with threadpool_limits(1):
            rows = measure(args)
    except KeyboardInterrupt:
        raise
    except Skipped as e:
        return done("SKIPPED", reason=str(e.code))
    except BaseException as e:            # SystemExit too: a script's "failed: ..." ends that bench, not the suite
        traceback.print_exc()
        return done("FAILED", reason=_error_text(e))
    bad = [r for r in rows if not isinstance(r, Row)] if isinstance(rows, list) else [rows]
    if bad:
        return done("FAILED", reason=f"measure() returned {bad[0]!r}, not a list of Row")
    return done("ok", rows)


# -- the CSV -------------------------------------------------------------------------------------------------

def git_commit() -> str:
    """``git rev-parse --short HEAD``, "+dirty" when a tracked file differs from it; "unknown" outside git."""
    def git(*a: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True, check=True).stdout.strip()
    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def _number(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:.6g}"


def csv_text(rows: list[Row], run: dict[str, str], quick: bool, seconds: float, header: bool) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    if header:
        w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([run["run_id"], run["git_commit"], run["host"], r.bench, r.figure, _number(r.value), r.unit,
                    r.target, {True: "yes", False: "no", None: ""}[r.met], "yes" if quick else "no",
                    f"{seconds:.1f}"])
    return out.getvalue()


def append_rows(path: Path, rows: list[Row], run: dict[str, str], quick: bool, seconds: float) -> None:
    """Append ``rows`` (and the header, when the file is new) in one write, flushed to disk."""
    if not rows:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = csv_text(rows, run, quick, seconds, header=os.fstat(fd).st_size == 0).encode()
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of an existing results CSV ([] when absent or empty); SystemExit when its columns differ."""
    if not path.exists() or path.stat().st_size == 0:
        return []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
            raise SystemExit(f"{path} has the columns {reader.fieldnames}, not {list(CSV_COLUMNS)}: "
                             f"give another --csv")
        return list(reader)


def previous_values(history: list[dict[str, str]], quick: bool) -> dict[tuple[str, str], dict[str, str]]:
    """(bench, figure) -> the latest earlier CSV row of that figure run in the same quick mode."""
    mode = "yes" if quick else "no"
    return {(r["bench"], r["figure"]): r for r in history if r["quick"] == mode}


# -- the table -------------------------------------------------------------------------------------------------

def fmt_value(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if v == int(v) and abs(v) < 1e7:
        return f"{int(v)}"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    if abs(v) >= 100:
        return f"{v:.1f}"
    return f"{v:#.4g}"     # 4 significant digits, trailing zeros kept (0.99998 shows as 1.000, not 1)


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def table(outcomes: list[Outcome], previous: dict | None) -> str:
    """The suite's table: one line per figure, one per bench that gave none (SKIPPED / FAILED / INTERRUPTED)."""
    head = ["bench", "figure", "value", "unit", "target", "met"] + (["previous", "new/prev"] if previous is not None
                                                                    else []) + ["bench s"]
    lines: list[list[str]] = []
    for o in outcomes:
        wall = f"{o.seconds:.0f}"
        if o.status != "ok" or not o.rows:
            note = o.reason if o.status != "ok" else "measure() returned no figures"
            lines.append([o.bench.name, f"{o.status}: {note}", "", "", "", ""]
                         + (["", ""] if previous is not None else []) + [wall])
            continue
        for i, r in enumerate(o.rows):
            met = {True: "yes", False: "NO", None: "-"}[r.met]
            cells = [o.bench.name if i == 0 else "", r.figure, fmt_value(r.value), r.unit, r.target, met]
            if previous is not None:
                p = previous.get((r.bench, r.figure))
                try:
                    pv = float(p["value"]) if p else math.nan
                except ValueError:
                    pv = math.nan
                ratio = r.value / pv if p and pv and not math.isnan(pv) else math.nan
                cells += [fmt_value(pv) if p else "-", f"{ratio:.3f}" if not math.isnan(ratio) else "-"]
            lines.append(cells + [wall if i == 0 else ""])
    def spans(cells: list[str]) -> bool:       # a bench without figures: its status spans the figure columns
        return cells[1].startswith(("SKIPPED: ", "FAILED: ", "INTERRUPTED: ", "ok: "))

    widths = [max(len(c) for c in col) for col in zip(head, *(c for c in lines if not spans(c)))]
    widths[0] = max(len(c[0]) for c in [head] + lines)
    right = {"value", "previous", "new/prev", "bench s"}

    def fmt(cells: list[str]) -> str:
        if spans(cells):
            span = sum(widths[1:-1]) + 2 * (len(widths) - 3)
            return f"{cells[0]:<{widths[0]}}  {_clip(cells[1], max(span, 60)):<{span}}  {cells[-1]:>{widths[-1]}}"
        return "  ".join(f"{c:>{w}}" if h in right else f"{c:<{w}}" for c, w, h in zip(cells, widths, head)).rstrip()

    rule = "-" * len(fmt(head))
    return "\n".join([fmt(head), rule] + [fmt(c) for c in lines])


def summary(outcomes: list[Outcome], quick: bool, csv_path: Path, history_runs: list[str] | None) -> str:
    rows = [r for o in outcomes for r in o.rows]
    judged = [r for r in rows if r.met is not None]
    missed = [f"{r.bench}: {r.figure}" for r in judged if r.met is False]
    def wrap(text: str) -> str:
        return textwrap.fill(text, 120, subsequent_indent="    ", break_on_hyphens=False)

    out = [f"{len(rows)} figures from {sum(o.status == 'ok' for o in outcomes)} benches; targets met "
           f"{len(judged) - len(missed)} of {len(judged)}"]
    out += [f"MISSED  {m}" for m in missed]
    out += [wrap(f"{o.status:<7} {o.bench.name}: {o.reason}") for o in outcomes if o.status != "ok"]
    if quick:
        variants = [f"{o.bench.name} {' '.join(o.bench.quick) or '(its defaults)'}" for o in outcomes
                    if o.status == "ok"]
        out.append(wrap("QUICK variants (fewer repeats / shorter durations, noisier than the defaults): "
                        + "; ".join(variants)))
    if history_runs is not None:
        out.append(wrap("previous = the latest earlier value of the figure in the CSV with the same --quick: "
                        + (", ".join(history_runs) if history_runs else "none yet")))
    out.append(f"rows appended to {csv_path}")
    return "\n".join(out)


# -- the command -------------------------------------------------------------------------------------------

def registry_text() -> str:
    lines = ["run by the suite (in this order; quick variant):"]
    lines += [f"  {b.name:<18} {' '.join(b.quick) or '(no quick variant: its defaults)'}"
              + (f"   needs {', '.join(b.needs)}" if b.needs else "") for b in SUITE]
    lines.append("not run by the suite:")
    lines += [f"  {name:<18} {reason}" for name, reason in NOT_RUN.items()]
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    names = [b.name for b in SUITE]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="benchmarks: " + ", ".join(names))
    ap.add_argument("--quick", action="store_true", help="each bench's quick variant (fewer repeats, shorter)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these benches")
    ap.add_argument("--skip", nargs="+", metavar="NAME", default=[], help="do not run these benches")
    ap.add_argument("--csv", type=Path, default=DEFAULT_CSV, help=f"results file to append to (default {DEFAULT_CSV})")
    ap.add_argument("--compare", action="store_true",
                    help="show each figure's previous value in the CSV and the ratio new / previous")
    ap.add_argument("--list", action="store_true", help="print the registry and exit")
    return ap


def selected(args: argparse.Namespace, ap: argparse.ArgumentParser) -> list[Bench]:
    known = {b.name for b in SUITE}
    for name in (args.only or []) + args.skip:
        if name in NOT_RUN:
            ap.error(f"{name} is not run by the suite: {NOT_RUN[name]}")
        if name not in known:
            ap.error(f"no benchmark {name!r}; the suite runs: {', '.join(b.name for b in SUITE)}")
    return [b for b in SUITE if (args.only is None or b.name in args.only) and b.name not in args.skip]


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.list:
        print(registry_text())
        return 0
    benches = selected(args, ap)
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")   # as each Qt script does
    csv_path = args.csv.resolve()
    history = read_csv(csv_path)                            # before this run: its own rows are not "previous"
    previous = previous_values(history, args.quick) if args.compare else None
    run = {"run_id": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "git_commit": git_commit(), "host": socket.gethostname()}
    load = os.getloadavg()
    print(f"hierface benchmark suite, run {run['run_id']} at {run['git_commit']} on {run['host']} "
          f"({os.cpu_count()} CPUs, load average {load[0]:.2f}); {len(benches)} benches"
          + ("; QUICK variants" if args.quick else "") + f"; rows to {csv_path}", flush=True)
    outcomes: list[Outcome] = []
    interrupted = False
    t_suite = time.perf_counter()
    for bench in benches:
        label = f"quick: {' '.join(bench.quick) or 'its defaults'}" if args.quick else "defaults"
        print(f"\n===== {bench.name} ({label}) " + "=" * max(0, 60 - len(bench.name) - len(label)), flush=True)
        t0 = time.perf_counter()
        try:
            outcome = run_bench(bench, args.quick)
        except KeyboardInterrupt:
            outcomes.append(Outcome(bench, "INTERRUPTED", time.perf_counter() - t0, [], "Ctrl-C, nothing written"))
            interrupted = True
            break
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
        outcomes.append(outcome)
        if outcome.status != "ok":
            print(f"----- {bench.name}: {outcome.status}: {outcome.reason}", flush=True)
        try:
            append_rows(csv_path, outcome.rows, run, args.quick, outcome.seconds)
        except KeyboardInterrupt:
            interrupted = True
            break
    used = None
    if previous is not None:
        keys = {(r.bench, r.figure) for o in outcomes for r in o.rows}
        used = sorted({f"{p['run_id']} ({p['git_commit']})" for k, p in previous.items() if k in keys})
    print(f"\n===== results{' (QUICK)' if args.quick else ''}: run {run['run_id']}, {run['git_commit']}, "
          f"{run['host']}, {time.perf_counter() - t_suite:.0f} s in all")
    print(table(outcomes, previous))
    print(summary(outcomes, args.quick, csv_path, used))
    if interrupted:
        return 130
    return 1 if any(o.status == "FAILED" for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
