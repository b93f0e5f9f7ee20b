"""Tests of hierface_core.evaluation.evaluate and report: the runs behind ``hierface evaluate`` on the sample speaker.

The figures themselves have known-answer tests in test_metrics.py; here: that the runs pair the right frames,
never let a fold's model see the frames it is scored on, and write a report folder safely.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from hierface_core.errors import ConfigError, ModelFileError, OutputError
from hierface_core.evaluation import metrics
from hierface_core.evaluation.evaluate import (
    Baselines,
    cross_validate,
    evaluate_audio,
    evaluate_video,
    training_reference,
)
from hierface_core.evaluation.report import read_report, write_report
from hierface_core.evaluation.report_text import report_markdown
from hierface_core.evaluation.targets import TARGETS
from hierface_core.files.outputs import is_report_folder
from hierface_core.files.pts import read_landmarks
from hierface_core.files.store import TMP_PREFIX
from hierface_core.progress import run
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.animate import SynthOptions
from hierface_core.workflows.training import train


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


@pytest.fixture(scope="module")
def clip_report(model, sample_test_clip):
    return run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path))


def test_model_keeps_its_training_data(model, sample_speaker):
    ref = training_reference(model)
    seq = read_landmarks(sample_speaker.landmarks_path)
    assert ref.shapes.shape == (model.n_train, 82, 2) and ref.mfcc.shape == (model.n_train, 12)
    np.testing.assert_allclose(ref.shapes, seq.points[model.train_frames], atol=1e-3)   # stored as float32
    with pytest.raises(ModelFileError, match="train it again"):
        training_reference(dataclasses.replace(model, train_mfcc=None))
    # METRICS.md's 12 MFCCs over the training recording's whole band, not the model's speech band
    assert ref.analysis == model.wideband and ref.analysis.band[1] > 2 * model.mfcc.band[1]
    np.testing.assert_array_equal(ref.mfcc, model.train_wideband)
    old = training_reference(dataclasses.replace(model, train_wideband=None, wideband=None))   # read from format 1
    assert old.analysis == model.mfcc and old.mfcc.shape == (model.n_train, 12)


def test_a_clip_below_the_baselines_band_says_so(model, sample_test_clip, tmp_path):
    """The baselines are fitted on the training recording's whole band: a clip recorded at a rate that cannot
    carry it gets no nearest-frame or ridge figure, and a note says why (it is not refused)."""
    from hierface_core.files.ffmpeg import ffmpeg_exe
    from hierface_core.files.ffmpeg import run as ffmpeg_run

    low = tmp_path / "low.mp4"
    ffmpeg_run([ffmpeg_exe(), "-loglevel", "error", "-i", str(sample_test_clip.video_path), "-c:v", "copy",
                "-ar", "8000", "-c:a", "aac", str(low)])
    d = run(evaluate_video(model, low, sample_test_clip.landmarks_path, render=False, trajectories=False)).data
    assert d["methods"]["ridge"]["r_open"] is None and d["methods"]["hierface"]["r_open"] is not None
    assert any("cannot carry" in n for n in d["notes"])


def test_clip_report_figures(clip_report, sample_test_clip, model):
    d = clip_report.data
    assert d["kind"] == "video" and d["input"]["frames"] == [0, sample_test_clip.n_frames]
    assert set(d["methods"]) == {"hierface", "mean shape", "nearest frame", "ridge", "loudness"}
    h = d["methods"]["hierface"]
    for k in ("r_open", "lip_error", "point_error", "lip_point_error", "opening_amplitude"):
        assert np.isfinite(h[k]), k
    # the sample speaker's mouth follows its voice: the model tracks it far better than chance
    assert h["r_open"] > 0.5
    assert d["methods"]["mean shape"]["r_open"] is None                   # a constant opening has no r
    f = d["figures"]
    assert 0 < f["mouth_sharpness"] < 3 and set(f["seam_step"]) == {"face", "mouth"}
    assert all(0.5 < s["step"] < 3 for s in f["seam_step"].values())
    # the person's own clip: the inner mouth against their frames, on the open ones (METRICS.md)
    assert f["inner_mouth_frames"] > 0 and 0.3 < f["inner_mouth_brightness_p10"] <= f["inner_mouth_brightness"] < 2
    assert set(f["within_2sd"]) == {"face", "mouth"} and all(0 <= v <= 1 for v in f["within_2sd"].values())
    assert isinstance(f["av_offset"], int) and -5 <= f["av_offset"] <= 5
    lags = d["series"]["av_correlation"]["lags"]
    assert f["av_peak_r"] == max(d["series"]["av_correlation"]["hierface"])
    assert d["series"]["av_correlation"]["hierface"][lags.index(f["av_offset"])] == f["av_peak_r"]
    assert len(f["texture_mode_r"]["mouth"]) == 3
    assert clip_report.images["contact_sheet"].ndim == 3
    # series are per frame of the clip, JSON-ready
    assert len(d["series"]["opening"]["hierface"]) == sample_test_clip.n_frames
    json.dumps(d, allow_nan=False)


def test_r_open_in_the_report_is_the_metric_on_the_same_frames(model, sample_test_clip, clip_report):
    """The report pairs synthesized frame t with video frame start + t (a shifted pairing would lower r)."""
    from hierface_core.files.audio import load_audio
    from hierface_core.synthesis.animate import synthesize_features
    from hierface_core.synthesis.parent_approximation import merged_shapes

    seq = read_landmarks(sample_test_clip.landmarks_path)
    audio = load_audio(sample_test_clip.video_path)
    raw = model.mfcc.features(audio, n_frames=seq.n_frames)
    rms = float(np.sqrt(np.mean(np.square(audio.samples, dtype=np.float64))))
    Q = merged_shapes(model, synthesize_features(model, raw, rms).params)
    want = metrics.r_open(Q, seq.points)
    assert clip_report.data["methods"]["hierface"]["r_open"] == pytest.approx(want, abs=1e-9)
    assert metrics.r_open(Q[1:], seq.points[:-1]) < want


def test_a_range_is_the_same_frames_of_the_whole(model, sample_test_clip):
    n = sample_test_clip.n_frames
    part = run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path,
                              frames=(10, n - 5), render=False))
    d = part.data
    assert d["input"]["frames"] == [10, n - 5] and len(d["series"]["opening"]["person"]) == n - 15
    whole = read_landmarks(sample_test_clip.landmarks_path)
    person = metrics.opening(whole.points[10: n - 5]) / metrics.iod(whole.points[10: n - 5])
    np.testing.assert_allclose(d["series"]["opening"]["person"], person)
    from hierface_core.files.audio import load_audio
    from hierface_core.speech.mfcc import frame_log_energy

    audio = load_audio(sample_test_clip.video_path)
    energy = frame_log_energy(audio.samples, audio.rate, n_frames=n)
    np.testing.assert_allclose(d["series"]["energy"], energy[10: n - 5])
    assert "mouth_sharpness" not in d["figures"]                  # render=False: no rendered figures


def test_a_range_synthesizes_from_its_own_frames_energies(model, sample_test_clip, monkeypatch):
    """The silence weights of a range come from that range's sound (not from the clip's first frames)."""
    import hierface_core.evaluation.evaluate as ev
    from hierface_core.files.audio import load_audio
    from hierface_core.speech.mfcc import frame_log_energy

    seen = {}
    real = ev.synthesize_features

    def spy(model_, feats, rms, options, energy=None):
        seen["feats"], seen["energy"] = feats, energy
        return real(model_, feats, rms, options, energy=energy)

    monkeypatch.setattr(ev, "synthesize_features", spy)
    n = sample_test_clip.n_frames
    run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path, frames=(10, n - 5),
                       render=False))
    audio = load_audio(sample_test_clip.video_path)
    want = frame_log_energy(audio.samples, audio.rate, n_frames=n)[10: n - 5]
    assert len(seen["feats"]) == n - 15
    np.testing.assert_allclose(seen["energy"], want)


def test_other_speaker_and_sound_alone(model, sample_test_clip):
    other = run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path,
                               speaker="other", render=False))
    d = other.data
    assert d["kind"] == "other-speaker"
    assert "lip_error" not in d["methods"]["hierface"] and "mean shape" not in d["methods"]
    assert "nearest frame (cmvn)" in d["methods"] and d["notes"]
    audio = run(evaluate_audio(model, sample_test_clip.audio_path))
    a = audio.data
    assert a["kind"] == "audio" and a["methods"] == {}
    f = a["figures"]
    assert np.isfinite(f["opening_amplitude_vs_training"]) and f["speech_distance"] > 0
    assert "mouth_sharpness" in f and "background video" in f["reference"]
    assert "inner_mouth_brightness" not in f                # sound alone: no frames of the person to compare


def test_bad_options(model, sample_test_clip):
    with pytest.raises(ConfigError, match="size"):
        run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path,
                           options=SynthOptions(size=128)))
    with pytest.raises(ConfigError, match="speaker"):
        run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path, speaker="them"))
    with pytest.raises(ConfigError, match="outside"):
        run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path, frames=(0, 10_000)))


# ----------------------------------------------------------------------------- cross-validation

def test_cross_validation_never_trains_on_the_fold_it_scores(small_speaker):
    """A spy on training: every model's training frames, and the baselines' (the model's stored frames), lie
    outside the fold that model is scored on; and every fold is scored."""
    seen = []

    def spy(inp, cfg):
        model = yield from train(inp, cfg)
        seen.append((np.flatnonzero(inp.landmarks.present), model.train_frames.copy(), cfg.seed))
        return model

    scored = []
    import hierface_core.evaluation.evaluate as E

    real = E.evaluate_video

    def score_spy(model, video, landmarks, *, frames=None, **kw):
        scored.append((frames, model.train_frames.copy(), training_reference(model).frames.copy()))
        return (yield from real(model, video, landmarks, frames=frames, **kw))

    E.evaluate_video = score_spy
    try:
        rep = run(cross_validate(small_speaker.video_path, small_speaker.landmarks_path, n_folds=3, seeds=[0, 1],
                                 render=False, trainer=spy))
    finally:
        E.evaluate_video = real
    n = small_speaker.n_frames
    folds = metrics.blocked_folds(n, 3)
    assert len(seen) == len(scored) == 6
    for (present, trained, seed), (frames, model_frames, ref_frames), job in zip(seen, scored, range(6)):
        train_idx, test_idx = folds[job // 2]
        assert frames == (int(test_idx[0]), int(test_idx[-1]) + 1)
        assert not np.intersect1d(present, test_idx).size, "a fold's model was given landmarks of its own fold"
        assert not np.intersect1d(trained, test_idx).size
        assert not np.intersect1d(ref_frames, test_idx).size, "the baselines were fitted on the scored fold"
        assert np.array_equal(trained, train_idx)            # and every other frame is used
        assert seed == [0, 1][job % 2]
    d = rep.data
    assert d["folds"] == [[int(t[0]), int(t[-1]) + 1] for _, t in folds]
    r = d["table"]["default"]["r_open"]
    assert len(r["per_fold"]) == 3 and len(r["per_seed"]) == 3 and all(len(s) == 2 for s in r["per_seed"])
    assert r["per_fold"] == pytest.approx([np.mean(s) for s in r["per_seed"]])
    assert r["worst"] == min(r["per_fold"]) and r["mean"] == pytest.approx(np.mean(r["per_fold"]))
    assert set(d["baselines"]) == {"ridge", "nearest frame", "mean shape", "loudness"}
    # held-out predictions cover every frame once
    assert all(v is not None for v in d["series"]["opening"]["default"])


def test_cross_validation_would_catch_a_leak(small_speaker):
    """The same run with a trainer that ignores the mask (trains on every frame) is seen by the spy check:
    its models hold the fold's frames. (Guards the guard: the check above can fail.)"""
    from hierface_core.speech_appearance.train import TrainingInput

    whole = read_landmarks(small_speaker.landmarks_path)
    leaked = []

    def leaky(inp, cfg):
        model = yield from train(TrainingInput(inp.video, whole), cfg)
        leaked.append(model.train_frames)
        return model

    run(cross_validate(small_speaker.video_path, small_speaker.landmarks_path, n_folds=2, seeds=[0],
                       render=False, trainer=leaky))
    test_idx = metrics.blocked_folds(small_speaker.n_frames, 2)[0][1]
    assert np.intersect1d(leaked[0], test_idx).size == len(test_idx)


def test_compare_option_sets_in_one_table(small_speaker):
    configs = {"default": TrainConfig(), "no smoothing": TrainConfig(smoothing=1)}
    reports = []
    rep = run(cross_validate(small_speaker.video_path, small_speaker.landmarks_path, n_folds=2, seeds=[0],
                             configs=configs, render=False), reports.append)
    # one overall stage whose count only grows (the time estimate is read from it) and ends at its total
    done = [p.done for p in reports if p.stage == "cross-validation"]
    assert {p.stage for p in reports} == {"cross-validation"}
    assert done == sorted(done) and done[-1] == reports[-1].total == 4 * 100
    assert any("fold 2/2, no smoothing, seed 0, training" in p.message for p in reports)
    d = rep.data
    assert d["option_sets"] == ["default", "no smoothing"]
    assert d["configs"]["no smoothing"]["smoothing"] == 1
    a, b = d["table"]["default"]["jitter"]["mean"], d["table"]["no smoothing"]["jitter"]["mean"]
    assert a is not None and b is not None
    md = report_markdown(d)
    assert "**no smoothing**" in md and "ridge (baseline)" in md
    assert "- no smoothing trained with --smoothing 1\n" in md and "- default trained with the paper's settings" in md


# ----------------------------------------------------------------------------- the report folder

def test_report_folder_round_trip_and_replacement(clip_report, tmp_path):
    out = tmp_path / "report"
    write_report(clip_report, out)
    names = set(os.listdir(out))
    assert {"report.json", "report.md", "opening.png", "trajectories.png", "av_offset.png", "speech.png",
            "contact_sheet.png"} <= names
    assert is_report_folder(out)
    doc = json.loads((out / "report.json").read_text())
    assert doc["format"] == "hierface-report" and doc["version"] == 2 and doc["kind"] == "video"
    back = read_report(out)
    assert back.kind == "video" and back.written_by == doc["written_by"] and back.plots == tuple(doc["plots"])
    assert back.methods["hierface"]["r_open"] == pytest.approx(clip_report.methods["hierface"]["r_open"])
    assert back.to_json() == doc                                   # read and written through one record
    md = (out / "report.md").read_text()
    assert "![opening](opening.png)" in md and "**hierface**" in md
    import cv2

    img = cv2.imread(str(out / "opening.png"))
    assert img is not None and img.shape[0] > 100
    # its own report is replaced; nothing is left beside it
    write_report(clip_report, out)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(TMP_PREFIX)]


def test_report_never_replaces_what_it_did_not_write(clip_report, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match="not a hierface report"):
        write_report(clip_report, mine)
    assert (mine / "notes.txt").read_text() == "keep me" and os.listdir(mine) == ["notes.txt"]
    # a report folder someone added a file to is no longer hierface's alone
    out = tmp_path / "r"
    write_report(clip_report, out)
    (out / "my-notes.md").write_text("mine")
    with pytest.raises(OutputError):
        write_report(clip_report, out)
    assert (out / "my-notes.md").exists()
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        write_report(clip_report, afile)


def test_interrupted_write_leaves_no_half_report(clip_report, tmp_path, monkeypatch):
    import hierface_core.evaluation.report as R

    def boom(data):
        raise KeyboardInterrupt

    monkeypatch.setattr(R, "report_markdown", boom)
    out = tmp_path / "report"
    with pytest.raises(KeyboardInterrupt):
        write_report(clip_report, out)
    assert os.listdir(tmp_path) == []
    # over an earlier report: the earlier one stays whole
    monkeypatch.undo()
    write_report(clip_report, out)
    before = {p: (out / p).read_bytes() for p in os.listdir(out)}
    monkeypatch.setattr(R, "report_markdown", boom)
    with pytest.raises(KeyboardInterrupt):
        write_report(dataclasses.replace(clip_report, notes=("changed",)), out)
    assert {p: (out / p).read_bytes() for p in os.listdir(out)} == before
    assert sorted(os.listdir(tmp_path)) == ["report"]


def test_read_report_refuses_other_files(tmp_path):
    from hierface_core.errors import InputFileError, ReportError

    with pytest.raises(InputFileError, match="report.json missing"):
        read_report(tmp_path)
    (tmp_path / "report.json").write_text('{"format": "something"}')
    with pytest.raises(ReportError, match="not a hierface report"):
        read_report(tmp_path)
    (tmp_path / "report.json").write_text('{"format": "hierface-report", "version": 99, "kind": "video"}')
    with pytest.raises(ReportError, match="update hierface"):
        read_report(tmp_path)
    (tmp_path / "report.json").write_text('{"format": "hierface-report", "ver')
    with pytest.raises(ReportError):
        read_report(tmp_path)


def test_targets():
    r, amp, off = TARGETS["r_open"], TARGETS["opening_amplitude"], TARGETS["av_offset"]
    assert r.met(0.7) and not r.met(0.6) and r.text == ">= 0.65"
    assert amp.met(1.0) and not amp.met(1.3) and amp.text == "0.8-1.2"
    assert off.met(-1) and not off.met(2) and off.text == "-1..1"
    assert r.met(None) is None and r.met(float("nan")) is None and r.phrase(None) == "target >= 0.65: n/a"


def test_a_report_of_version_1_reads_as_version_2_and_an_unknown_field_is_refused(clip_report, tmp_path):
    """Version 1 (hierface 0.1) recorded the speaker normalisation in two fields: read, it is one."""
    from hierface_core.errors import ReportError

    out = write_report(clip_report, tmp_path / "r")
    doc = json.loads((out / "report.json").read_text())
    old = json.loads(json.dumps(doc))
    old["version"] = 1
    old["model"]["config"].pop("speaker_norm")
    old["model"]["config"].update(speaker_normalisation="cmvn", speaker_norm="on", fps=25.0)
    (out / "report.json").write_text(json.dumps(old))
    back = read_report(out)
    assert back.model["config"]["speaker_norm"] == "cmvn" and "speaker_normalisation" not in back.model["config"]
    (out / "report.json").write_text(json.dumps({**doc, "verdict": "great"}))
    with pytest.raises(ReportError, match="a field this hierface does not know \\('verdict'\\)"):
        read_report(out)


def test_baselines_fit_on_the_training_frames_only(model):
    ref = training_reference(model)
    b = Baselines(ref)
    # the nearest frame of a training frame's own MFCCs is that frame (where no other frame has the same
    # MFCCs: the sample speaker's silences repeat)
    _, first, counts = np.unique(ref.mfcc, axis=0, return_index=True, return_counts=True)
    unique = np.sort(first[counts == 1])[:20]
    assert len(unique) == 20
    pred = b.predict(ref.mfcc[unique])
    np.testing.assert_allclose(pred["nearest frame"], ref.shapes[unique])
    np.testing.assert_allclose(pred["mean shape"][0], ref.shapes.mean(0))


def test_a_video_whose_sound_is_late_shows_it_as_the_persons_av_offset(model, sample_test_clip, tmp_path):
    """Known answer end to end: the clip with its sound delayed by 3 frames (120 ms). The person's own mouth then
    leads the sound by 3 frames (offset -3 against the original's), while the synthesized mouth, driven by the
    sound, stays in sync with it."""
    import soundfile as sf

    from hierface_core.files.ffmpeg import ffmpeg_exe
    from hierface_core.files.ffmpeg import run as ffmpeg_run

    samples, rate = sf.read(str(sample_test_clip.audio_path), dtype="float32")
    k = 3
    delayed = np.concatenate([np.zeros((int(round(k * rate / 25)),) + samples.shape[1:], np.float32), samples])
    wav = tmp_path / "late.wav"
    sf.write(str(wav), delayed[: len(samples)], rate)
    late = tmp_path / "late.mp4"
    ffmpeg_run([ffmpeg_exe(), "-loglevel", "error", "-i", str(sample_test_clip.video_path), "-i", str(wav),
                "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-b:a", "192k", str(late)])
    kw = dict(render=False, trajectories=False)
    orig = run(evaluate_video(model, sample_test_clip.video_path, sample_test_clip.landmarks_path, **kw)).data
    shifted = run(evaluate_video(model, late, sample_test_clip.landmarks_path, **kw)).data
    assert shifted["figures"]["av_offset_person"] == orig["figures"]["av_offset_person"] - k
    assert abs(shifted["figures"]["av_offset"] - orig["figures"]["av_offset"]) <= 1
    # and the person's r_open against the synthesized mouth falls: they are no longer in step
    assert shifted["methods"]["hierface"]["r_open"] < orig["methods"]["hierface"]["r_open"]


def test_the_shared_appearance_stage_gives_the_models_train_gives(small_speaker, monkeypatch):
    """By default a fold's appearance stage is built once per appearance setting and shared by its seeds and
    cluster options: the table is the one a full training per job gives."""
    import hierface_core.evaluation.evaluate as E
    from hierface_core.speech_appearance.clusters import ClusterConfig
    from hierface_core.speech_appearance.train import train_appearance, train_clusters

    configs = {"default": TrainConfig(), "soft": TrainConfig(clusters=ClusterConfig(choice="soft"), smoothing=3),
               "v90": TrainConfig(variance_kept=0.9)}
    kw = dict(n_folds=2, seeds=[0, 1], configs=configs, render=False)
    built = []

    def counting(inp, cfg):
        stage = yield from train_appearance(inp, cfg)
        built.append(stage)
        return stage

    monkeypatch.setattr(E, "train_appearance", counting)
    shared = run(cross_validate(small_speaker.video_path, small_speaker.landmarks_path, **kw)).data
    assert len(built) == 2 * 2            # per fold: one for default and soft, one for v90
    full = run(cross_validate(small_speaker.video_path, small_speaker.landmarks_path, trainer=train, **kw)).data
    assert shared["table"] == full["table"]
    assert shared["series"] == full["series"]
    with pytest.raises(ValueError, match="other settings"):
        run(train_clusters(built[0], TrainConfig(variance_kept=0.9)))


def test_a_reports_settings_line_gives_the_options_beyond_the_paper():
    from hierface_core.evaluation.report_text import settings_line
    from hierface_core.files.hierarchy import HIERARCHIES
    from hierface_core.speech_appearance.config import DEFAULT_TRAINING, PAPER

    assert settings_line(PAPER.to_dict()) == "the paper's settings (--paper)"
    assert settings_line(DEFAULT_TRAINING.to_dict()) == (
        "--energy --smoothing 3 --method kernel --gain --interpolation cubic --speaker-norm auto --detail")
    other = settings_line(dataclasses.replace(PAPER, silence=True, temporal="viterbi",
                                              hierarchy=HIERARCHIES["full"]).to_dict())
    assert other == "--silence --temporal viterbi --hierarchy full"
    assert "--hierarchy ?" in settings_line({**PAPER.to_dict(), "hierarchy": [{"name": ""}]})
    assert settings_line({}) == "settings not recorded"
