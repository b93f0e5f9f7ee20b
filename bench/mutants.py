"""Tests that can fail: break the implementation on purpose and check that the tests meant to catch it fail.

Each mutant below replaces one exact snippet of a core module by a broken one (a sign, a factor, a swapped
axis, a step left out) in a throw-away copy of the committed tree (``git archive HEAD``; ../shared is linked
beside it), runs the tests named for it there, and counts a mutant as *caught* when at least one of them
fails. A snippet that no longer occurs exactly once makes the mutant *stale*: the list must follow the code.
The working tree is never touched.

    .venv/bin/python bench/mutants.py [--only NAME_SUBSTRING] [--list]

Exit status 0 when every mutant is caught and none is stale.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    name: str
    module: str  # path inside the repository
    old: str
    new: str
    tests: tuple[str, ...]  # pytest node ids (files or file::test)


T_CLUSTERS = "tests/core/speech_appearance/test_clusters.py"
T_WARP = "tests/core/appearance/test_warp.py"
T_APPEARANCE = "tests/core/appearance/test_appearance.py"
T_PCA = "tests/core/appearance/test_pca.py"
T_COLOUR = "tests/core/appearance/test_colour.py"
T_HIERARCHY = "tests/core/appearance/test_hierarchy.py"
T_RENDER = "tests/core/synthesis/test_render.py"
T_PREDICT = "tests/core/synthesis/test_predict.py"
T_CLIP = "tests/core/synthesis/test_clip.py"
T_PLAYBACK = "tests/app/test_playback.py"
T_PLAYBACK_LOGIC = "tests/app/test_playback_logic.py"
T_METRICS = "tests/core/evaluation/test_metrics.py"
T_EVALUATE = "tests/core/evaluation/test_evaluate.py"
T_KERNEL = "tests/core/speech_appearance/test_kernel.py"
T_CONTEXT = "tests/core/speech/test_context.py"
T_SPEAKER = "tests/core/synthesis/test_speaker_map.py"
T_DETAIL = "tests/core/synthesis/test_detail.py"
T_TEMPORAL = "tests/core/speech_appearance/test_temporal.py"
T_SILENCE_SYNTH = "tests/core/synthesis/test_silence_synthesis.py"
T_BACKGROUND = "tests/core/synthesis/test_background.py"

MUTANTS = (
    # the four named tests: each is what its name says
    Mutant("eq 11 d twice as large", "hierface_core/speech_appearance/clusters.py",
           "d = ds @ Rs  # eq 11", "d = 2 * (ds @ Rs)  # eq 11",
           (f"{T_CLUSTERS}::test_paper_projection_exact_when_speech_rows_orthonormal",)),
    Mutant("eq 9 R_c off by 1%", "hierface_core/speech_appearance/clusters.py",
           "wc = mean_c + d @ Rc.T", "wc = mean_c + d @ (1.01 * Rc).T",
           (f"{T_CLUSTERS}::test_cluster_model_on_exactly_linear_data_predicts_exactly",
            f"{T_CLUSTERS}::test_paper_projection_exact_when_speech_rows_orthonormal")),
    Mutant("no clamp of d", "hierface_core/speech_appearance/clusters.py",
           "d = np.clip(d, -lim, lim)", "d = d", (f"{T_CLUSTERS}::test_clamps_limit_d_and_c",)),
    Mutant("no clamp of c", "hierface_core/speech_appearance/clusters.py",
           "c_out[rows] = np.clip(c, centre_c - spread, centre_c + spread)", "c_out[rows] = c",
           (f"{T_CLUSTERS}::test_clamps_limit_d_and_c",)),
    Mutant("texture sampled with x and y swapped", "hierface_core/appearance/warp.py",
           "out = cv2.remap(image, mx, my, interpolation", "out = cv2.remap(image, my, mx, interpolation",
           (f"{T_WARP}::test_an_affine_move_of_image_and_landmarks_is_undone_by_sampling",)),
    # the appearance model (eqs 1-3, W_s)
    Mutant("W_s = 1 / r", "hierface_core/appearance/combined.py",
           "r = float(np.sqrt(texture_pca.total_variance / max(shape_pca.total_variance, 1e-12)))",
           "r = float(np.sqrt(shape_pca.total_variance / max(texture_pca.total_variance, 1e-12)))",
           (T_APPEARANCE,)),
    Mutant("W_s from the kept modes only", "hierface_core/appearance/combined.py",
           "r = float(np.sqrt(texture_pca.total_variance / max(shape_pca.total_variance, 1e-12)))",
           "r = float(np.sqrt(texture_pca.variances.sum() / max(shape_pca.variances.sum(), 1e-12)))",
           (T_APPEARANCE,)),
    Mutant("eq 1 without W_s^-1", "hierface_core/appearance/combined.py",
           "return b[..., :ns] / self.shape_weight, b[..., ns:]", "return b[..., :ns], b[..., ns:]",
           (T_APPEARANCE,)),
    # PCA
    Mutant("clamp at 2 s.d. whatever is asked", "hierface_core/appearance/pca.py",
           "lim = n_std * self.std", "lim = 2.0 * self.std", (T_PCA,)),
    Mutant("one mode too many", "hierface_core/appearance/pca.py",
           "k = int(np.searchsorted(cum, variance_kept - 1e-12) + 1)",
           "k = int(np.searchsorted(cum, variance_kept - 1e-12) + 2)", (T_PCA,)),
    Mutant("float32 rank cut at float64 precision", "hierface_core/appearance/pca.py",
           "rank_tol = max(1e-12, float(np.finfo(dtype).eps) * min(n, f))", "rank_tol = 1e-12", (T_PCA,)),
    # colour
    Mutant("luma weight of red 0.30", "hierface_core/appearance/colour.py",
           "RGB_TO_YIQ = np.array([[0.299, 0.587, 0.114],", "RGB_TO_YIQ = np.array([[0.300, 0.587, 0.114],",
           (T_COLOUR,)),
    Mutant("RGB order instead of BGR", "hierface_core/appearance/colour.py",
           "_BGR_TO_YIQ = RGB_TO_YIQ[:, ::-1].copy()", "_BGR_TO_YIQ = RGB_TO_YIQ.copy()", (T_COLOUR,)),
    # the hierarchy and parent-approximation
    Mutant("children merge root first", "hierface_core/files/hierarchy.py",
           "return sorted(self.nodes[1:], key=lambda n: -depth[n.name])",
           "return sorted(self.nodes[1:], key=lambda n: depth[n.name])", (T_HIERARCHY,)),
    Mutant("parent-approximation skipped", "hierface_core/synthesis/parent_approximation.py",
           "tex[spec.parent] = tex[spec.parent] + delta @ p.parent_basis", "tex[spec.parent] = tex[spec.parent]",
           (T_HIERARCHY,)),
    Mutant("delta not over the parent's scale", "hierface_core/synthesis/parent_approximation.py",
           "delta = (child_grey - parent_grey) / scale[spec.parent][:, None]", "delta = child_grey - parent_grey",
           (T_HIERARCHY,)),
    Mutant("plain paste at the parent's pixel indices", "hierface_core/synthesis/parent_approximation.py",
           "if spec.parent == root:", "if True:", (T_HIERARCHY,)),
    # rendering
    Mutant("renderer ignores the pose", "hierface_core/synthesis/render.py",
           "dest = pose(mesh) * self.scale", "dest = mesh * self.scale", (T_RENDER,)),
    Mutant("renderer ignores the output scale", "hierface_core/synthesis/render.py",
           "dest = pose(mesh) * self.scale", "dest = pose(mesh)", (T_RENDER,)),
    # the per-frame pipeline
    Mutant("smoothing not renormalised at the edges", "hierface_core/speech/context.py",
           "return (w / w.sum()) @ frames", "return (w / self.weights.sum()) @ frames", (T_PREDICT,)),
    Mutant("a flat window instead of the binomial", "hierface_core/speech/context.py",
           "self.weights = smoothing_weights(width)", "self.weights = np.ones(len(smoothing_weights(width)))",
           (T_PREDICT,)),
    Mutant("no look-ahead wait", "hierface_core/speech/context.py",
           "return self._output() if self._seen - 1 - self._done >= self.lag else None",
           "return self._output()", (T_PREDICT,)),
    # playback and live
    Mutant("the picture runs on its own: one frame per poll", "app/playback/follow.py",
           "return None if f == self.current else f",
           "return f if self.current is None else min(self.current + 1, self.n_frames - 1)",
           (f"{T_PLAYBACK}::test_load_synthesize_and_the_picture_follows_the_fake_stream_clock",)),
    Mutant("drift measured before drawing", "app/playback/follow.py",
           "        t = self.player.position_s()\n        playing = frame_at(t, self.fps, self.n_frames)",
           "        t = frame / self.fps\n        playing = frame_at(t, self.fps, self.n_frames)",
           (T_PLAYBACK_LOGIC,)),
    Mutant("clip frames rendered by a fresh renderer per batch", "hierface_core/synthesis/clip.py",
           "            batch = renderer.render(",
           "            renderer = FrameRenderer(model, output_size=size)\n            batch = renderer.render(",
           (T_CLIP,)),
    Mutant("live latency counted from the drawing, not the arrival", "app/playback/live.py",
           "o = LiveOutput(f, block.arrival_time, ready,", "o = LiveOutput(f, ready, ready,",
           (T_PLAYBACK_LOGIC,)),
    Mutant("the position ignores the output latency", "app/audio/player.py",
           "dac = float(time.outputBufferDacTime)", "dac = float(time.currentTime)",
           (f"{T_PLAYBACK}::test_latency_delays_the_picture_with_the_sound",)),
    # the evaluation's figures and its folds
    Mutant("opening amplitude without the IOD", "hierface_core/evaluation/metrics.py",
           "    v = opening(s) / iod(s)\n", "    v = opening(s)\n",
           (f"{T_METRICS}::test_opening_amplitude_known_answers",)),
    Mutant("sharpness: mean over frames, not the median", "hierface_core/evaluation/metrics.py",
           "    return float(np.median(v)) if v.size else float(\"nan\")",
           "    return float(np.mean(v)) if v.size else float(\"nan\")",
           (f"{T_METRICS}::test_blurred_copy_is_less_sharp",)),
    Mutant("sharpness box without its margin", "hierface_core/evaluation/metrics.py",
           "def lip_box(shape, image_size: tuple[int, int], margin: int = SHARPNESS_MARGIN)",
           "def lip_box(shape, image_size: tuple[int, int], margin: int = 0)",
           (f"{T_METRICS}::test_mouth_sharpness_checkerboard_exact",)),
    Mutant("share within 2 s.d. against the variance", "hierface_core/evaluation/metrics.py",
           "inside = np.abs(c) <= k * sd[None, :] + 1e-12", "inside = np.abs(c) <= k * sd[None, :] ** 2 + 1e-12",
           (f"{T_METRICS}::test_share_within_known_answer",)),
    Mutant("a fold's model trained on every frame", "hierface_core/evaluation/evaluate.py",
           "        fold_seq = _masked(seq, keep)\n", "        fold_seq = seq\n",
           (f"{T_EVALUATE}::test_cross_validation_never_trains_on_the_fold_it_scores",)),
    Mutant("synthesized frames paired one frame late", "hierface_core/evaluation/evaluate.py",
           "    Q = merged_shapes(model, res.params)                               # (T, 82, 2)",
           "    Q = np.roll(merged_shapes(model, res.params), 1, axis=0)            # (T, 82, 2)",
           (f"{T_EVALUATE}::test_r_open_in_the_report_is_the_metric_on_the_same_frames",)),
    Mutant("the energy of the whole video, not the range", "hierface_core/evaluation/evaluate.py",
           "n_frames=info.n_frames)[start:end]", "n_frames=info.n_frames)[:end - start]",
           (f"{T_EVALUATE}::test_a_video_whose_sound_is_late_shows_it_as_the_persons_av_offset",
            f"{T_EVALUATE}::test_a_range_is_the_same_frames_of_the_whole")),
    # beyond the paper
    Mutant("kernel gain ignored", "hierface_core/speech_appearance/kernel.py",
           "(rbf_kernel(z, self.support, self.gamma) @ self.dual) * self.gain",
           "(rbf_kernel(z, self.support, self.gamma) @ self.dual)",
           (f"{T_KERNEL}::test_gain_restores_the_spread_a_regression_loses",)),
    Mutant("kernel width not per window dimension", "hierface_core/speech_appearance/kernel.py",
           "    gamma = best[\"gamma\"] / D\n", "    gamma = best[\"gamma\"]\n",
           (f"{T_KERNEL}::test_recovers_a_smooth_function_of_the_window",)),
    Mutant("context window pads the past with the newest frame", "hierface_core/speech/context.py",
           "idx = np.clip(np.arange(t - k, t + k + 1), 0, last) - self._first",
           "idx = np.clip(np.arange(t - k, t + k + 1), t, last) - self._first",
           (T_CONTEXT,)),
    Mutant("speaker mapping adds the offset instead of removing it", "hierface_core/speech/normalisation.py",
           "    return f - f.mean(0) + np.asarray(train_mean, dtype=np.float64)",
           "    return f + f.mean(0) - np.asarray(train_mean, dtype=np.float64)",
           (f"{T_SPEAKER}::test_map_to_mean_known_answer",)),
    Mutant("auto maps the same speaker", "hierface_core/synthesis/predict.py",
           "    used = d > threshold\n", "    used = d < threshold\n",
           (f"{T_SPEAKER}::test_modes_on_the_sample_speaker",)),
    Mutant("detail layer added from the first training frame, not the nearest", "hierface_core/synthesis/detail.py",
           "        d = self.residuals[np.asarray(sources, np.int64)]",
           "        d = self.residuals[np.zeros_like(np.asarray(sources, np.int64))]",
           (f"{T_DETAIL}::test_with_its_own_detail_a_training_frame_is_rebuilt_in_the_roots_frame",)),
    Mutant("detail region without its fade", "hierface_core/appearance/detail.py",
           "    weight = np.clip((margin - dist[root_frame.pixels]) / max(fade, 1e-6), 0.0, 1.0)",
           "    weight = (dist[root_frame.pixels] < margin).astype(np.float64)",
           (f"{T_DETAIL}::test_the_region_covers_the_paste_pixels_and_fades_outside",)),
    Mutant("gain measured before the smoothing window", "hierface_core/speech_appearance/kernel.py",
           "p = smooth_frames(held_out[name][best[\"gamma\"], best[\"alpha\"]], smoothing, segments)",
           "p = held_out[name][best[\"gamma\"], best[\"alpha\"]]",
           (f"{T_KERNEL}::test_the_gain_restores_the_spread_after_the_smoothing_window",)),
    Mutant("slivers drawn last: a closed lens owns the lip line's pixels", "hierface_core/appearance/warp.py",
           "    for t in np.argsort(area, kind=\"stable\").tolist():", "    for t in range(len(corners)):",
           (f"{T_WARP}::test_a_sliver_does_not_claim_the_pixels_its_larger_neighbours_hold",)),
    Mutant("kernel speech parameters always whitened", "hierface_core/speech_appearance/kernel.py",
           "    if not config.whiten:\n", "    if config.whiten:\n",
           (f"{T_KERNEL}::test_unwhitened_distances_let_a_quiet_speech_mode_weigh_less",)),
    Mutant("kernel taper not applied", "hierface_core/speech_appearance/kernel.py",
           "sd = sd / np.repeat(frame_weights(config.context, config.taper), s.shape[1])", "sd = sd * 1.0",
           (f"{T_KERNEL}::test_the_taper_weighs_the_frames_of_the_window",)),
    Mutant("predictable gain ignores how well a mode is predicted", "hierface_core/speech_appearance/kernel.py",
           "gain = 1.0 + (gain - 1.0) * np.clip(_correlation(p, y), 0.0, 1.0)", "gain = gain * 1.0",
           (f"{T_KERNEL}::test_the_predictable_gain_leaves_a_mode_speech_does_not_predict",)),
    Mutant("Viterbi ignores the emissions after the first frame", "hierface_core/speech_appearance/temporal.py",
           "                self._delta = scores[b, np.arange(k)] + row",
           "                self._delta = scores[b, np.arange(k)]",
           (T_TEMPORAL,)),
    Mutant("transitions counted across segments", "hierface_core/speech_appearance/temporal.py",
           "        same = np.ones(labels.size - 1, bool) if segments is None else "
           "(np.diff(np.asarray(segments)) == 0)",
           "        same = np.ones(labels.size - 1, bool)",
           (f"{T_TEMPORAL}::test_transitions_are_counted_within_segments",)),
    Mutant("silence weights not applied", "hierface_core/synthesis/predict.py",
           "        if self._closed is not None and rest.any():",
           "        if self._closed is not None and rest.any() and False:",
           (T_SILENCE_SYNTH,)),
    Mutant("background fitted to the synthesized outline backwards", "hierface_core/synthesis/render.py",
           "                self._outline_warp(background, bg_shape, dest[:n], out=frames[t])",
           "                self._outline_warp(background, dest[:n], bg_shape, out=frames[t])",
           (T_BACKGROUND, T_RENDER)),
)


def _copy_tree(dest: Path) -> Path:
    """The committed tree (HEAD) unpacked in ``dest/repo``, with ``dest/shared`` linked to ../shared."""
    repo = dest / "repo"
    repo.mkdir()
    archive = subprocess.run(["git", "archive", "--format=tar", "HEAD"], cwd=ROOT, check=True,
                             capture_output=True).stdout
    tar_path = dest / "head.tar"
    tar_path.write_bytes(archive)
    with tarfile.open(tar_path) as tar:
        tar.extractall(repo, filter="data")
    tar_path.unlink()
    shared = ROOT.parent / "shared"
    if shared.exists():
        (dest / "shared").symlink_to(shared)
    return repo


def _run_tests(repo: Path, tests: tuple[str, ...]) -> tuple[int, str]:
    env = dict(os.environ, PYTHONPATH=str(repo), QT_QPA_PLATFORM="offscreen", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
                          cwd=repo, env=env, capture_output=True, text=True, timeout=900)
    summary = next((line for line in reversed(proc.stdout.splitlines()) if " in " in line and (
        "passed" in line or "failed" in line or "error" in line)), proc.stdout.strip()[-200:])
    return proc.returncode, summary.strip("= ")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="run only the mutants whose name contains this")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    args = ap.parse_args(argv)
    mutants = [m for m in MUTANTS if not args.only or args.only in m.name]
    if args.list:
        for m in mutants:
            print(f"{m.name:45s} {m.module}  ->  {', '.join(m.tests)}")
        return 0
    caught = stale = 0
    with tempfile.TemporaryDirectory(prefix="hierface-mutants-") as tmp:
        repo = _copy_tree(Path(tmp))
        code, summary = _run_tests(repo, tuple(sorted({t for m in mutants for t in m.tests})))
        print(f"unmutated: {summary}")
        if code != 0:
            print("the tests fail without any mutant: fix them first")
            return 1
        print(f"{'mutant':45s} {'module':45s} {'result':8s} tests")
        for m in mutants:
            path = repo / m.module
            text = path.read_text()
            if text.count(m.old) != 1:
                stale += 1
                print(f"{m.name:45s} {m.module:45s} STALE    the snippet occurs {text.count(m.old)} times")
                continue
            path.write_text(text.replace(m.old, m.new))
            t0 = time.perf_counter()
            try:
                code, summary = _run_tests(repo, m.tests)
            finally:
                path.write_text(text)
            ok = code != 0
            caught += ok
            print(f"{m.name:45s} {m.module:45s} {'caught' if ok else 'MISSED':8s} {summary} "
                  f"({time.perf_counter() - t0:.0f} s)")
    print(f"{caught} of {len(mutants)} mutants caught, {stale} stale")
    return 0 if caught == len(mutants) and not stale else 1


if __name__ == "__main__":
    sys.exit(main())
