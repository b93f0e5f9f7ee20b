"""docs/demo_frames.png: frames of the demo's unseen sentence, the exact rendering above the synthesized one.

    .venv/bin/python bench/figure_demo.py DEMO_DIR     (DEMO_DIR from `hierface demo -o DEMO_DIR`)
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hierface_core.files.video import iter_frames  # noqa: E402


def main() -> None:
    demo = Path(sys.argv[1])
    truth = list(iter_frames(demo / "test" / "clip.mp4"))
    synth = list(iter_frames(demo / "demo.mp4"))
    picks = np.linspace(16, min(len(truth), len(synth)) - 8, 8).astype(int)
    crop = (slice(60, 220), slice(48, 208))
    rows = []
    for label, frames in (("exact (never trained on)", truth), ("synthesized from its audio", synth)):
        tiles = [frames[i][crop] for i in picks]
        row = np.hstack(tiles)
        bar = np.full((26, row.shape[1], 3), 30, np.uint8)
        cv2.putText(bar, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (235, 235, 235), 1, cv2.LINE_AA)
        rows += [bar, row]
    out = ROOT / "docs" / "demo_frames.png"
    cv2.imwrite(str(out), np.vstack(rows))
    print(out)


if __name__ == "__main__":
    main()
