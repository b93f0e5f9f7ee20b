"""Seam step (METRICS.md) of synthesized video at the mouth node's boundary and at the face's outer boundary, in
both background modes (``hierface evaluate`` on sound alone: still and loop), and, in the same run, the mouth pasted
without parent-approximation (section 5's "obvious approach") to show what it removes. Target: <= 1.5.

The reference is the model's own training frames (its background video) with their landmarks.

    .venv/bin/python bench/seam_step.py [--model MODEL] [--audio AUDIO] [--frames 200]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import Row, require_data, trained_model

BENCH = Path(__file__).stem


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path)
    ap.add_argument("--audio", type=Path)
    ap.add_argument("--frames", type=int, default=200, help="synthesized frames scored for the plain paste")
    return ap


def _plain_paste_ring(model, audio, n: int) -> float:
    """Mean ring step at the mouth boundary of ``n`` frames rendered without parent-approximation."""
    from hierface_core.appearance.colour import bgr_to_luma
    from hierface_core.evaluation import metrics
    from hierface_core.evaluation.evaluate import node_boundary
    from hierface_core.synthesis.predict import speech_features, synthesize
    from hierface_core.synthesis.render import FrameRenderer

    res = synthesize(model, speech_features(model, audio))
    params = {k: v[:n] for k, v in res.params.items()}
    out = FrameRenderer(model, parent_approximation=False).render(params)
    luma = [bgr_to_luma(f) for f in out.frames]
    return metrics.ring_step(luma, node_boundary(model, "mouth", out.shapes))


def measure(args: argparse.Namespace) -> list[Row]:
    data = require_data()
    from hierface_core.evaluation.evaluate import evaluate_audio
    from hierface_core.files.audio import load_audio
    from hierface_core.progress import run
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.animate import SynthOptions

    audio_path = args.audio or data / "speech" / "codec2_speech_orig_16k.wav"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = args.model or trained_model(Path(tmp), data)
        model = HierfaceModel.load(path)
        seams = {}
        for background in ("still", "loop"):
            if background == "loop" and model.background_video is None:
                print("  the model holds no background video: loop skipped")
                continue
            rep = run(evaluate_audio(model, audio_path, options=SynthOptions(background=background)))
            seams[background] = rep.data["figures"]["seam_step"]
            ref_text = rep.data["figures"]["reference"]
        plain = _plain_paste_ring(model, load_audio(audio_path), args.frames)
    print(f"seam step of {audio_path.name} synthesized, against {ref_text}")
    for background, seam in seams.items():
        for node, s in seam.items():
            where = "face outer boundary" if node == "face" else f"{node} node boundary"
            print(f"  background {background:<5} {where:<20}: {s['output_grey_levels']:.2f} grey levels against "
                  f"{s['reference_grey_levels']:.2f} -> seam step {s['step']:.2f} (target <= 1.5)")
            rows.append(Row.of(BENCH, f"{background}: seam step at the {where}", s["step"], "x", "<= 1.5"))
    ref = seams["still"]["mouth"]["reference_grey_levels"]
    print(f"  plain paste (no parent-approximation), mouth: {plain:.2f} grey levels -> seam step {plain / ref:.2f}")
    rows.append(Row.of(BENCH, "plain paste: seam step at the mouth node boundary", plain / ref, "x"))
    rows.append(Row.of(BENCH, "plain paste / parent-approximation", plain / ref / seams["still"]["mouth"]["step"], "x",
                       "> 1"))
    return rows


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
