"""Landmark annotation from a few seed frames (against the annotation targets).

On ``../shared/data/cnn2/`` the 10 frames round(i*749/9), i = 0..9, are seeded from the reference landmarks
and ``hierface annotate`` labels the other 740; the point error (overall and lips, METRICS.md), the r_open of
the labelled frames against the reference and the time per labelled frame are printed beside two simple
trackers measured in the same run: linear interpolation between the seeds, and pyramidal Lucas-Kanade optical
flow of the points from the preceding seed. For generality the same is done with the seeds moved 40 frames
(round(i*749/9) + 40, the last clipped to frame 749) and on the three GRID clips of ``../shared/data/speech``
with 3 seeds each (frames 0, 37, 74).

    .venv/bin/python bench/annotate_cnn2.py [--rounds R] [--profile-search] [--only cnn2|offset|grid] [--json F]

Annotation targets: <= 0.015 overall, <= 0.02 lips, r_open >= 0.8, <= 100 ms per frame; menpofit 0.7.1's
holistic AAM (POIC, 2 scales) reached 0.013 / 0.017 / r_open 0.72 at about 280 ms per frame on the first task.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Row, require_data
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem
#: The annotation targets, for hierface annotate on the first task (cnn2, seeds round(i*749/9)).
TARGETS = {"overall": "<= 0.015", "lips": "<= 0.02", "r_open": ">= 0.8", "ms_per_frame": "<= 100"}


def _seed_file(path: Path, ref, seeds: list[int]) -> None:
    from hierface_core.files.landmarks import LandmarkSequence, write_landmarks_json

    pts = np.full_like(ref.points, np.nan)
    pts[seeds] = ref.points[seeds]
    states = tuple("confirmed" if i in set(seeds) else "empty" for i in range(ref.n_frames))
    write_landmarks_json(path, LandmarkSequence(pts, states, ref.image_size, ref.fps, ref.video,
                                                "seed frames from the reference landmarks"))


def interpolate(P: np.ndarray, seeds: list[int]) -> np.ndarray:
    """Linear interpolation between consecutive seeds; the nearest seed before the first and after the last."""
    Q = np.empty_like(P)
    s = sorted(seeds)
    Q[: s[0]] = P[s[0]]
    Q[s[-1]:] = P[s[-1]]
    for a, b in itertools.pairwise(s):
        w = (np.arange(a, b + 1) - a) / (b - a)
        Q[a:b + 1] = (1 - w)[:, None, None] * P[a] + w[:, None, None] * P[b]
    return Q


def optical_flow(video: Path, P: np.ndarray, seeds: list[int]) -> np.ndarray:
    """Pyramidal Lucas-Kanade flow of each point, frame to frame, from the preceding seed (the first seed backwards)."""
    import cv2

    from hierface_core.files.video import iter_frames

    grey = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in iter_frames(video)]
    n = len(grey)
    Q = np.empty_like(P)
    s = sorted(seeds)
    lk = {"winSize": (21, 21), "maxLevel": 3,
          "criteria": (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)}

    def run(order, start):
        x = P[start].astype(np.float32).reshape(-1, 1, 2) - 0.5
        prev = start
        for f in order:
            y, st, _ = cv2.calcOpticalFlowPyrLK(grey[prev], grey[f], x, None, **lk)
            ok = st.ravel() == 1
            x[ok] = y[ok]
            Q[f] = x.reshape(-1, 2) + 0.5
            prev = f

    for k, a in enumerate(s):
        Q[a] = P[a]
        end = s[k + 1] if k + 1 < len(s) else n
        run(range(a + 1, end), a)
    run(range(s[0] - 1, -1, -1), s[0])
    return Q


def score(Q: np.ndarray, P: np.ndarray, frames: np.ndarray) -> dict:
    from hierface_core.evaluation.metrics import point_error_report, r_open

    rep = point_error_report(Q[frames], P[frames])
    return {"overall": rep["overall"], "lips": rep["lips"], "r_open": r_open(Q[frames], P[frames])}


def run_task(name: str, video: Path, ref_path: Path, seeds: list[int], args) -> dict:
    from hierface_core import cli
    from hierface_core.files.landmarks import read_landmarks_json

    ref = read_landmarks_json(ref_path)
    P = ref.points
    frames = np.setdiff1d(np.arange(ref.n_frames), seeds)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        seed_path, out_path = Path(tmp) / "seed.json", Path(tmp) / "out.json"
        _seed_file(seed_path, ref, seeds)
        argv = ["annotate", str(video), "--landmarks", str(seed_path), "-o", str(out_path)]
        if args.rounds is not None:
            argv += ["--rounds", str(args.rounds)]
        if args.profile_search:
            argv += ["--profile-search"]
        t = time.perf_counter()
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(argv)
        dt = time.perf_counter() - t
        if code != 0:
            raise SystemExit(f"hierface annotate failed on {name} (exit {code})")
        Q = read_landmarks_json(out_path).points
        assert np.array_equal(Q[seeds], P[seeds]), "confirmed frames changed"
    out["hierface annotate"] = {**score(Q, P, frames), "ms_per_frame": 1e3 * dt / len(frames)}
    t = time.perf_counter()
    Qi = interpolate(P, seeds)
    out["linear interpolation"] = {**score(Qi, P, frames),
                                   "ms_per_frame": 1e3 * (time.perf_counter() - t) / len(frames)}
    t = time.perf_counter()
    Qf = optical_flow(video, P, seeds)
    out["Lucas-Kanade flow"] = {**score(Qf, P, frames), "ms_per_frame": 1e3 * (time.perf_counter() - t) / len(frames)}
    print(f"\n{name}: {len(seeds)} seeds {seeds if len(seeds) <= 10 else ''}, {len(frames)} frames labelled")
    print(f"  {'method':<22}{'overall':>9}{'lips':>9}{'r_open':>9}{'ms/frame':>10}")
    for method, r in out.items():
        print(f"  {method:<22}{r['overall']:>9.4f}{r['lips']:>9.4f}{r['r_open']:>9.3f}{r['ms_per_frame']:>10.1f}")
    return out


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, help="--rounds for hierface annotate (default: its own)")
    ap.add_argument("--profile-search", action="store_true", help="pass --profile-search to hierface annotate")
    ap.add_argument("--only", choices=["cnn2", "offset", "grid"], action="append",
                    help="run only these tasks (repeatable; default all)")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    return ap


def rows_of(results: dict) -> list[Row]:
    """hierface annotate's four figures on every task (the targets on the first), the two trackers' errors and
    r_open beside them on the first task."""
    units = {"overall": "error", "lips": "error", "r_open": "r", "ms_per_frame": "ms"}
    names = {"overall": "overall error", "lips": "lips error", "r_open": "r_open",
             "ms_per_frame": "time per labelled frame"}
    rows = []
    for task, methods in results.items():
        for method, r in methods.items():
            if method != "hierface annotate" and task != "cnn2":
                continue
            for key in units:
                if method != "hierface annotate" and key == "ms_per_frame":
                    continue
                target = TARGETS[key] if task == "cnn2" and method == "hierface annotate" else ""
                rows.append(Row.of(BENCH, f"{task}: {method} {names[key]}", r[key], units[key], target))
    return rows


def measure(args: argparse.Namespace) -> list[Row]:
    """The tasks ``args.only`` names (default all); prints the script's report, writes ``args.json`` if given."""
    data = require_data()
    only = set(args.only or ["cnn2", "offset", "grid"])
    video, ref = data / "cnn2" / "cnn2_train.mp4", data / "cnn2" / "cnn2_train.landmarks.json"
    results = {}
    with threadpool_limits(1):
        if "cnn2" in only:
            results["cnn2"] = run_task("cnn2, seeds round(i*749/9)", video, ref,
                                       [round(i * 749 / 9) for i in range(10)], args)
        if "offset" in only:
            seeds = [min(round(i * 749 / 9) + 40, 749) for i in range(10)]
            results["cnn2 offset 40"] = run_task("cnn2, seeds round(i*749/9)+40", video, ref, seeds, args)
        if "grid" in only:
            for clip in sorted((data / "speech").glob("*.mpg")):
                lm = clip.with_suffix(".landmarks.json")
                results[clip.stem] = run_task(f"GRID {clip.stem}", clip, lm, [0, 37, 74], args)
    print("\ntargets on cnn2: overall <= 0.015, lips <= 0.02, r_open >= 0.8, <= 100 ms per frame "
          "(menpofit 0.7.1 holistic AAM: 0.013, 0.017, 0.72, ~280 ms)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return rows_of(results)


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
