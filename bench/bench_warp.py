"""Piecewise-affine warp to a new destination shape, the map built on every call (as synthesis needs),
against scikit-image's PiecewiseAffineTransform + warp on the same image and shapes.

    .venv/bin/python bench/bench_warp.py [--repeats 15]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import Row, interleaved, median_ms, require_data
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """Both warps timed alternately on ``args.repeats`` new shapes; prints the script's report."""
    data = require_data()
    import cv2
    from skimage.transform import PiecewiseAffineTransform, warp

    from hierface_core.appearance.warp import triangulate, warp_image
    from hierface_core.files.pts import read_landmarks
    from hierface_core.files.video import read_frame

    seq = read_landmarks(data / "cnn2" / "cnn2_train.landmarks.json")
    image = read_frame(data / "cnn2" / "cnn2_train.mp4", 0)
    src = seq.points[0]
    dests = [seq.points[i] for i in range(10, 10 + args.repeats)]
    tri = triangulate(src)
    size = (image.shape[1], image.shape[0])
    it = {"ours": iter(dests * 2), "skimage": iter(dests * 2)}

    def ours():
        warp_image(image, src, next(it["ours"]), tri, size)

    def skimage_warp():
        dst = next(it["skimage"])
        t = PiecewiseAffineTransform.from_estimate(dst, src)  # output coords -> input coords
        warp(image, t, output_shape=image.shape[:2], order=1, preserve_range=True)

    with threadpool_limits(1):
        ours(), skimage_warp()  # warm-up
        times = interleaved({"hierface warp_image": ours, "skimage PiecewiseAffine": skimage_warp}, args.repeats)
        # Agreement check on one pair (inside the mesh).
        dst = dests[0]
        a = warp_image(image, src, dst, tri, size).astype(np.float64)
        t = PiecewiseAffineTransform.from_estimate(dst, src)
        b = warp(image, t, output_shape=image.shape[:2], order=1, preserve_range=True)
        mask = np.zeros(image.shape[:2], np.uint8)
        cv2.fillConvexPoly(mask, cv2.convexHull(dst.astype(np.int32)), 1)
        mask = cv2.erode(mask, np.ones((5, 5), np.uint8)) > 0
        diff = np.abs(a - b)[mask].mean()
    m_ours = median_ms(times["hierface warp_image"])
    m_sk = median_ms(times["skimage PiecewiseAffine"])
    print(f"{image.shape[1]}x{image.shape[0]} image, 82 points, {len(tri)} triangles, {args.repeats} new shapes each")
    print(f"  hierface warp_image (map built per call): median {m_ours:7.2f} ms")
    print(f"  skimage PiecewiseAffineTransform + warp : median {m_sk:7.2f} ms")
    print(f"  ratio: {m_sk / m_ours:.1f}x faster (target >= 20x); mean |difference| inside the face {diff:.2f} "
          "grey levels")
    size = f"{image.shape[1]}x{image.shape[0]}"
    return [Row.of(BENCH, f"{size} hierface warp_image median", m_ours, "ms"),
            Row.of(BENCH, f"{size} skimage PiecewiseAffine median", m_sk, "ms"),
            Row.of(BENCH, "ratio skimage / hierface", m_sk / m_ours, "x", ">= 20"),
            Row.of(BENCH, "mean |difference| inside the face", diff, "grey levels")]


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
