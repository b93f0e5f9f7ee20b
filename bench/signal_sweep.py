"""Signal sweep: SIGINT and SIGTERM sent 0-50 ms after each command starts its first child process.

(``--after temporary``: after its first temporary appears, the moment it starts to write.)

Each command (train, synth, evaluate, annotate on the sample speaker) first runs once to make
its output, which is then the output every stopped run would replace. Then, for each signal and
each delay, the command is started again; as soon as it has a child process (ffmpeg, seen in
``/proc``) the sweep waits the delay and sends the signal. A run is right when it exits 130
(SIGINT) or 143 (SIGTERM), its earlier output is byte for byte what it was, no temporary is left
beside it and no child it started is still running. A run that finished before the signal
reached it (exit 0) is counted apart: it did its work and the stop came too late.

    .venv/bin/python bench/signal_sweep.py [--max-ms 50] [--step-ms 1] [--after child|temporary] [--code DIR]

``--code DIR`` runs the hierface in another checkout (``git worktree add DIR COMMIT``) with this
Python, for the figures before a change.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TMP_PREFIX = ".hierface-tmp-"


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                out += [int(x) for x in fh.read().split()]
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def _alive(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie is dead: its parent has only to reap it)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "\nState:\tZ" not in status


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for p in files:
        h.update(str(p.relative_to(path.parent)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _copy(src: Path, dst: Path) -> None:
    """``src`` (a file or a folder) as ``dst``, replacing what is there."""
    if dst.is_dir():
        shutil.rmtree(dst)
    elif dst.exists():
        dst.unlink()
    dst.parent.mkdir(parents=True, exist_ok=True)
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy2(src, dst)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(TMP_PREFIX))


def _setup(work: Path, env: dict) -> dict[str, tuple[list[str], Path]]:
    """The sample speaker, its model and a seed file; the command lines of the sweep with their outputs."""
    sys.path.insert(0, str(ROOT))
    from hierface_core.files.landmarks import read_landmarks_json, write_landmarks_json
    from hierface_core.sample.speaker import make_sample_clip, make_sample_speaker

    sp = make_sample_speaker(work / "sample")
    clip = make_sample_clip("the moon was good upon the farm", work / "clip")
    seq = read_landmarks_json(sp.landmarks_path)
    import dataclasses

    import numpy as np

    keep = np.zeros(len(seq.points), bool)
    keep[:: max(1, len(seq.points) // 5)] = True
    pts = seq.points.copy()
    pts[~keep] = np.nan
    states = tuple("confirmed" if k else "empty" for k in keep)
    seeds = work / "seeds.landmarks.json"
    write_landmarks_json(seeds, dataclasses.replace(seq, points=pts, states=states))
    out = work / "out"
    out.mkdir()
    model = work / "model"
    hf = [sys.executable, "-m", "hierface_core.cli"]
    v, lm = str(sp.video_path), str(sp.landmarks_path)
    subprocess.run([*hf, "train", v, "--landmarks", lm, "-o", str(model)], check=True, env=env, cwd=work,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return {
        "train": ([*hf, "train", v, "--landmarks", lm, "-o", str(out / "m")], out / "m"),
        "synth": ([*hf, "synth", str(model), str(clip.audio_path), "-o", str(out / "o.mp4")], out / "o.mp4"),
        "evaluate": ([*hf, "evaluate", str(model), str(clip.video_path), "--landmarks", str(clip.landmarks_path),
                      "-o", str(out / "r")], out / "r"),
        "annotate": ([*hf, "annotate", v, "--landmarks", str(seeds), "-o", str(out / "a.json")], out / "a.json"),
    }


def _one(argv: list[str], sig: int, delay_s: float, output: Path, env: dict, after: str) -> dict:
    before = _digest(output)
    proc = subprocess.Popen(argv, env=env, cwd=output.parent, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen: set[int] = set()
    t0 = time.monotonic()

    def started() -> bool:
        if after == "child":
            return bool(seen)
        return bool(_temporaries(output.parent))

    while proc.poll() is None and time.monotonic() - t0 < 120:
        seen.update(_children(proc.pid))
        if started():
            break
    if proc.poll() is None:
        t_sig = time.monotonic() + delay_s
        while time.monotonic() < t_sig:
            seen.update(_children(proc.pid))
        proc.send_signal(sig)
    seen.update(_children(proc.pid))
    err = proc.communicate(timeout=300)[1].decode(errors="replace")
    time.sleep(0.05)
    return {"rc": proc.returncode, "replaced": _digest(output) != before,
            "left": _temporaries(output.parent), "alive": [p for p in seen if _alive(p)],
            "ignored": "Exception ignored" in err, "traceback": "Traceback" in err, "err": err}


def main() -> int:
    # A shell's background job (``nohup ... &``) starts with SIGINT ignored, and its children inherit that: a
    # handler here makes theirs the default again, so that the runs can be stopped by SIGINT at all.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-ms", type=int, default=50)
    ap.add_argument("--step-ms", type=int, default=1)
    ap.add_argument("--code", type=Path, default=ROOT, help="the checkout whose hierface runs (default: this one)")
    ap.add_argument("--commands", default="train,synth,evaluate,annotate")
    ap.add_argument("--after", choices=("child", "temporary"), default="child",
                    help="count the delay from the first child process (default) or from the moment the "
                         "command's first temporary appears beside its output")
    args = ap.parse_args()
    # ``python -m`` puts the working folder first on the path: every run starts in the sweep's own folder, so
    # that the hierface imported is the one of --code
    env = {**os.environ, "PYTHONPATH": str(args.code.resolve()), "PYTHONDONTWRITEBYTECODE": "1"}
    work = Path(tempfile.mkdtemp(prefix="hierface-sweep-"))
    try:
        commands = _setup(work, env)
        delays = range(0, args.max_ms + 1, args.step_ms)
        where = subprocess.run([sys.executable, "-c", "import hierface_core, os; print(os.path.dirname("
                                "os.path.dirname(hierface_core.__file__)))"], env=env, cwd=work,
                               capture_output=True, text=True).stdout.strip()
        assert Path(where) == args.code.resolve(), f"the runs would import hierface from {where}"
        print(f"code: {where}  delays 0..{args.max_ms} ms step {args.step_ms} "
              f"after the first {args.after}")
        print(f"{'command':<9} {'signal':<7} {'runs':>5} {'stopped':>8} {'finished':>9} {'wrong exit':>11} "
              f"{'replaced':>9} {'left':>5} {'alive':>6} {'ignored':>8}")
        bad = 0
        for name in args.commands.split(","):
            argv, output = commands[name]
            subprocess.run(argv, env=env, cwd=work, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            pristine = work / "pristine" / output.name           # each run starts from the same earlier output
            _copy(output, pristine)
            for sig in (signal.SIGINT, signal.SIGTERM):
                rows = []
                for d in delays:
                    rows.append(_one(argv, sig, d / 1000, output, env, args.after))
                    if _digest(output) != _digest(pristine):
                        _copy(pristine, output)
                    for name_left in rows[-1]["left"]:         # counted; gone before the next run
                        _remove(output.parent / name_left)
                stopped = [r for r in rows if r["rc"] == 128 + sig]
                finished = [r for r in rows if r["rc"] == 0]
                wrong = [r for r in rows if r["rc"] not in (0, 128 + sig)]
                replaced = [r for r in rows if r["replaced"] and r["rc"] != 0]
                left = [r for r in rows if r["left"]]
                alive = [r for r in rows if r["alive"]]
                ignored = [r for r in rows if r["ignored"] or r["traceback"]]
                bad += len(wrong) + len(replaced) + len(left) + len(alive) + len(ignored)
                print(f"{name:<9} {sig.name:<7} {len(rows):>5} {len(stopped):>8} {len(finished):>9} "
                      f"{len(wrong):>11} {len(replaced):>9} {len(left):>5} {len(alive):>6} {len(ignored):>8}",
                      flush=True)
                for r in (wrong + ignored)[:2]:
                    print("    e.g. exit", r["rc"], "|", r["err"].strip().splitlines()[-1:] if r["err"] else "")
                for name_left in sorted({n for r in left for n in r["left"]})[:3]:
                    print("    left:", name_left)
        print(f"runs that went wrong: {bad}")
        return 1 if bad else 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
