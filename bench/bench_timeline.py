"""What the Playback timeline costs per frame while a clip plays: the CPU of one playhead move and its repaint.

The sample speaker's model (trained into a temporary folder) synthesizes ``--seconds`` of its sentences; the
Playback tab's timeline (offscreen, 1280x360, the size of a laptop window's) draws the clip, then the playhead
is moved ``--frames`` times, one frame apart, each move painted before the next. Two cases, interleaved:

- ``fixed``: the timeline as it ships: a clip's plot ranges are set once when it is drawn;
- ``autorange``: the same plots left on pyqtgraph's autorange (what the timeline did before), where every move of
  the playhead re-ranged the plots and repainted each curve whole.

At 25 frames a second, ``ms per frame x 2.5`` is the percentage of a core the timeline takes while playing.

    .venv/bin/python bench/bench_timeline.py [--seconds 60] [--frames 200] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _common import Row, sample_model  # (importing _common puts the repository on sys.path)

BENCH = Path(__file__).stem
TARGET_MS = 10.0        # a quarter of a 25 fps frame, so that playback leaves the GUI thread time for the rest


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the clip drawn")
    ap.add_argument("--frames", type=int, default=200, help="playhead moves per measurement")
    ap.add_argument("--repeats", type=int, default=5, help="measurements per case, interleaved")
    return ap


def _clip(tmp: Path, seconds: float):
    import numpy as np

    from hierface_core.files.audio import Audio
    from hierface_core.progress import run
    from hierface_core.sample.speaker import TEST_SENTENCE, speak_phrases
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.clip import synthesize_clip

    model = HierfaceModel.load(sample_model(tmp))
    s, rate, _ = speak_phrases([TEST_SENTENCE])
    n = int(seconds * rate)
    audio = Audio(np.tile(s, int(np.ceil(n / len(s))))[:n].astype(np.float32), rate)
    return model, run(synthesize_clip(model, audio, render=False))


def _moves(app, timeline, fps: float, n_frames: int, frames: int, start: int) -> float:
    """CPU seconds per playhead move, over ``frames`` moves from frame ``start``."""
    c0 = time.process_time()
    for i in range(frames):
        timeline.set_position(((start + i) % n_frames + 0.5) / fps)
        app.processEvents()
    return (time.process_time() - c0) / frames


def measure(args: argparse.Namespace) -> list[Row]:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    from app.playback.timeline import Timeline

    app = QApplication.instance() or QApplication(sys.argv[:1])
    with tempfile.TemporaryDirectory() as tmp:
        model, clip = _clip(Path(tmp), args.seconds)
    timeline = Timeline()
    timeline.resize(1280, 360)
    timeline.show()
    cases = {"fixed": [], "autorange": []}
    start = 0
    for _ in range(args.repeats):
        for case, times in cases.items():
            timeline.set_clip(clip, model)
            if case == "autorange":
                for p in timeline.plots.values():
                    p.enableAutoRange(y=True)
            for _ in range(5):
                app.processEvents()
            times.append(_moves(app, timeline, clip.fps, clip.n_frames, args.frames, start))
            start += args.frames
    timeline.close()
    fixed, auto = (1000 * statistics.median(cases[k]) for k in ("fixed", "autorange"))
    print(f"timeline of a {clip.duration_s:.0f} s clip ({clip.n_frames} frames), 1280x360 offscreen; "
          f"{args.frames} playhead moves, {args.repeats} runs a case, interleaved")
    for label, ms in (("ranges fixed (as shipped)", fixed), ("plots on autorange       ", auto)):
        print(f"  {label}: median {ms:6.2f} ms CPU per frame ({2.5 * ms:4.1f}% of a core at 25 fps)")
    print(f"  ratio autorange / fixed  : {auto / fixed:.1f}x")
    return [Row.of(BENCH, "playhead move and repaint, ranges fixed", fixed, "ms", f"<= {TARGET_MS:g}"),
            Row.of(BENCH, "playhead move and repaint, autorange", auto, "ms"),
            Row.of(BENCH, "ratio autorange / fixed", auto / fixed, "x")]


def main() -> int:
    measure(parser().parse_args())
    return 0


if __name__ == "__main__":
    sys.exit(main())
