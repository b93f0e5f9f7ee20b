"""The synthetic sample speaker: eSpeak phonemes, exact landmarks, rendering, files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import soundfile as sf

from hierface_core.errors import AudioError
from hierface_core.files.landmarks import (
    EYE_LEFT,
    EYE_RIGHT,
    GROUPS,
    interocular_distance,
    mouth_opening,
    read_landmarks_json,
)
from hierface_core.files.video import iter_frames, probe_video
from hierface_core.sample import face as F
from hierface_core.sample.espeak import RATE, strip_stress, synthesize
from hierface_core.sample.speaker import (
    PROVENANCE,
    SYNTHETIC_NOTICE,
    TEST_SENTENCE,
    TRAINING_SENTENCES,
    articulate,
    make_sample_clip,
    mouth_trajectory,
    render_track,
    speak_phrases,
)

SIZE = (256, 256)


@pytest.fixture(scope="module")
def phrase():
    """A short utterance with lip closures and wide-open vowels, and its track."""
    samples, rate, phonemes = speak_phrases(["mock bin spark farm", "pin moon"])
    duration = samples.size / rate
    track = articulate(phonemes, duration, size=SIZE, seed=3)
    return samples, rate, phonemes, duration, track


def _segments(phonemes, duration, names):
    out = []
    for i, (t0, name) in enumerate(phonemes):
        t1 = phonemes[i + 1][0] if i + 1 < len(phonemes) else duration
        if strip_stress(name) in names and t1 > t0:
            out.append((t0, t1))
    return out


# ------------------------------------------------------------------ eSpeak

def test_phoneme_events_in_time_order():
    samples, rate, phonemes = synthesize("we fit heavy mock bin")
    assert rate == RATE == 22050
    assert samples.dtype == np.float32 and samples.ndim == 1
    assert 0.5 < samples.size / rate < 5.0
    assert np.abs(samples).max() <= 1.0 and np.abs(samples).max() > 0.05
    times = [t for t, _ in phonemes]
    assert times == sorted(times)
    assert 0.0 <= times[0] and times[-1] <= samples.size / rate
    names = [strip_stress(p) for _, p in phonemes]
    for expected in ("w", "f", "v", "m", "b", "n"):
        assert expected in names
    assert names.index("w") < names.index("f") < names.index("m") < names.index("b")


def test_synthesis_is_repeatable_in_one_process():
    a = synthesize("keep go rank rang")
    synthesize("something else in between")
    b = synthesize("keep go rank rang")
    np.testing.assert_array_equal(a[0], b[0])
    assert a[2] == b[2]


def test_synthesis_errors():
    with pytest.raises(AudioError):
        synthesize("hello", rate_wpm=20)
    with pytest.raises(AudioError):
        synthesize("hello", voice="no/such")


def test_training_corpus_length():
    samples, rate, phonemes = speak_phrases(TRAINING_SENTENCES)
    duration = samples.size / rate
    assert 30.0 <= duration <= 40.0
    assert {"p", "b", "m", "f", "v", "u:", "A@", "S", "T", "i:"} <= {strip_stress(p) for _, p in phonemes}


# ------------------------------------------------------------------ face model

def test_neutral_face_proportions_and_order():
    s = F.neutral_shape(SIZE)
    assert s.shape == (82, 2)
    assert interocular_distance(s) == pytest.approx(0.19 * 256)
    jaw = s[GROUPS["jaw"].indices]
    assert jaw[0, 0] < jaw[8, 0] < jaw[16, 0] and jaw[8, 1] == jaw[:, 1].max()
    assert s[EYE_LEFT].mean(0)[0] < s[EYE_RIGHT].mean(0)[0]
    assert s[GROUPS["brow_left"].indices].mean(0)[1] < s[EYE_LEFT].mean(0)[1]
    assert s[56, 1] < s[76, 1] < s[8, 1]          # nose tip above the mouth above the chin
    assert s[62, 0] < s[68, 0] and s[74, 0] < s[78, 0]
    # symmetric about the face's vertical axis
    mid = s[53:57, 0].mean()
    np.testing.assert_allclose(s[0, 0] - mid, -(s[16, 0] - mid), atol=1e-9)
    assert mouth_opening(s) == pytest.approx(0.0, abs=1e-9)


def test_shape_parameters():
    iod = 0.19 * 256
    wide = F.shape_from_params(F.VISEME_TARGETS["A@"], size=SIZE)
    assert mouth_opening(wide) == pytest.approx(0.42 * iod)
    assert wide[8, 1] > F.neutral_shape(SIZE)[8, 1] + 0.2 * iod     # the jaw drops
    rounded = F.shape_from_params(F.VISEME_TARGETS["u:"], size=SIZE)
    spread = F.shape_from_params(F.VISEME_TARGETS["i:"], size=SIZE)
    assert rounded[68, 0] - rounded[62, 0] < spread[68, 0] - spread[62, 0]
    closed = F.shape_from_params(F.VISEME_TARGETS["p"], size=SIZE)
    assert mouth_opening(closed) == pytest.approx(0.0, abs=1e-9)
    shut = F.shape_from_params(size=SIZE, blink=1.0)
    for up, low in ((39, 43), (47, 51)):
        assert shut[up, 1] == pytest.approx(shut[low, 1])
    # head pose is recovered exactly from the rigid points
    posed = F.shape_from_params(F.VISEME_TARGETS["E"], size=SIZE, angle=2.5, shift=(3.0, -1.5), blink=0.4)
    np.testing.assert_allclose(F.head_pose(posed), F.face_layout(SIZE).matrix(2.5, (3.0, -1.5)), atol=1e-9)


def test_viseme_table_covers_table_1_postures():
    t = F.viseme_target
    assert t("p").open == t("b").open == t("m").open == 0.0          # lips shut
    assert t("f").tuck > 0.5 and t("v").tuck > 0.5                   # lip to teeth
    assert t("'u:").rounding > 0.8 and t("w").rounding > 0.8         # puckered, narrow
    assert t("'A@").open == max(v.open for v in F.VISEME_TARGETS.values())   # widely open
    assert t("S").rounding > 0.5 and t("dZ").rounding > 0.5           # protrusion
    assert t("i:").width > 0.2                                        # tightened narrow
    assert t("T").tongue > 0.5 and t("l").tongue > 0.5                # front tongue, tip to gum
    assert t("_") == F.REST
    assert 0.0 < t("'Q#9").open < 0.3                                 # unknown: a fallback


# ------------------------------------------------------------------ articulation

def test_landmarks_inside_image(phrase):
    *_, track = phrase
    assert track.shapes.shape == (track.n_frames, 82, 2)
    assert np.isfinite(track.shapes).all()
    assert (track.shapes >= 0).all() and (track.shapes[..., 0] < SIZE[0]).all()
    assert (track.shapes[..., 1] < SIZE[1]).all()


def test_lips_shut_on_bilabials_and_open_on_aa(phrase):
    samples, rate, phonemes, duration, track = phrase
    iod = 0.19 * 256
    opening = mouth_opening(track.shapes) / iod
    bilabials = _segments(phonemes, duration, {"p", "b", "m"})
    assert len(bilabials) >= 5
    for t0, t1 in bilabials:
        k = int(np.argmin(np.abs(track.times - 0.5 * (t0 + t1))))
        assert opening[k] < 0.02, (t0, t1, opening[k])
    open_vowels = _segments(phonemes, duration, {"A@", "A:"})
    assert len(open_vowels) == 2
    for t0, t1 in open_vowels:
        inside = (track.times >= t0) & (track.times < t1)
        assert opening[inside].max() > 0.25


def test_opening_follows_speech_energy():
    samples, rate, phonemes = speak_phrases(TRAINING_SENTENCES[:8])
    track = articulate(phonemes, samples.size / rate, size=SIZE)
    hop = rate / 25.0
    energy = np.array([np.log(np.sqrt(np.mean(samples[int(k * hop):int((k + 1) * hop)] ** 2)) + 1e-4)
                       for k in range(track.n_frames)])
    r = np.corrcoef(mouth_opening(track.shapes), energy)[0, 1]
    assert r > 0.45


def test_closure_is_exact_inside_bilabials():
    phonemes = [(0.0, "_"), (0.2, "'A@"), (0.4, "m"), (0.5, "'A@"), (0.7, "_")]
    times = np.linspace(0.0, 1.0, 201)
    params = mouth_trajectory(phonemes, times, 1.0)
    inside = (times > 0.415) & (times < 0.485)
    assert np.all(params[inside, 0] == 0.0)
    assert params[(times > 0.27) & (times < 0.32), 0].min() > 0.33


def test_deterministic_for_a_seed(phrase):
    samples, rate, phonemes, duration, track = phrase
    again = articulate(phonemes, duration, size=SIZE, seed=3)
    np.testing.assert_array_equal(track.shapes, again.shapes)
    other = articulate(phonemes, duration, size=SIZE, seed=4)
    assert not np.allclose(track.shapes, other.shapes)
    np.testing.assert_array_equal(track.mouth, other.mouth)      # speech alone drives the mouth
    a = next(render_track(track))
    b = next(render_track(again))
    np.testing.assert_array_equal(a, b)


def test_blinks_happen(phrase):
    *_, track = phrase
    assert track.blink.max() == pytest.approx(1.0)
    eye_open = np.abs(track.shapes[:, 39, 1] - track.shapes[:, 43, 1])
    assert eye_open.min() < 1e-6 < eye_open.max()


# ------------------------------------------------------------------ rendering

def _dark_mouth_pixels(img, shape):
    x0, y0 = np.floor(shape[62:74].min(0)).astype(int)
    x1, y1 = np.ceil(shape[62:74].max(0)).astype(int)
    grey = img[y0:y1 + 1, x0:x1 + 1].astype(np.float64) @ [0.114, 0.587, 0.299]
    return int((grey < 50).sum())


def test_dark_mouth_interior_grows_with_opening():
    counts = []
    for o in (0.0, 0.1, 0.2, 0.3, 0.4):
        shape = F.shape_from_params(F.MouthParams(open=o), size=SIZE)
        counts.append(_dark_mouth_pixels(F.render_face(shape, SIZE), shape))
    assert counts[0] < 10
    assert all(b > a for a, b in zip(counts, counts[1:])), counts


def test_render_is_a_plausible_image():
    shape = F.shape_from_params(F.VISEME_TARGETS["E"], size=SIZE, angle=1.0, shift=(2.0, 1.0))
    img = F.render_face(shape, SIZE)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    grey = img.astype(np.float64) @ [0.114, 0.587, 0.299]
    face = grey[100:170, 100:156]
    assert face.std() > 8                      # shaded, not flat
    np.testing.assert_array_equal(img, F.render_face(shape, SIZE))
    # lips are red, brows darker than skin
    lx, ly = np.round(shape[71] + (0, -2)).astype(int)
    b, g, r = img[ly, lx].astype(int)
    assert r > g + 30 and r > b + 30
    bx, by = np.round(shape[19] * 0.5 + shape[24] * 0.5).astype(int)
    assert grey[by, bx] < grey[int(shape[55, 1]), int(shape[55, 0]) + 12] - 40


def test_caption_marks_frames_outside_the_face():
    shape = F.neutral_shape(SIZE)
    with_caption = F.render_face(shape, SIZE)
    without = F.render_face(shape, SIZE, caption=None)
    ys, xs = np.nonzero(np.any(with_caption != without, axis=2))
    assert ys.size > 50
    face_x0, face_y0 = shape.min(0)
    face_x1, face_y1 = shape.max(0)
    assert ys.min() > face_y1 or xs.max() < face_x0        # the caption box misses the face
    assert "synthetic" in F.CAPTION and "synthetic" in SYNTHETIC_NOTICE.lower()


# ------------------------------------------------------------------ files

def test_make_sample_clip_files(tmp_path):
    out = make_sample_clip("mock bin, farm", tmp_path, name="t")
    assert out.video_path == tmp_path / "t.mp4"
    samples, rate = sf.read(str(out.audio_path), dtype="float32")
    duration = samples.size / rate
    assert rate == 22050
    assert out.n_frames == math.floor(duration * 25)
    info = probe_video(out.video_path)
    assert info.n_frames == out.n_frames and info.has_audio and info.size == SIZE
    seq = read_landmarks_json(out.landmarks_path)
    assert seq.n_frames == out.n_frames
    assert set(seq.states) == {"confirmed"}
    assert seq.provenance == PROVENANCE and seq.video == "t.mp4" and seq.image_size == SIZE
    seq.validate_for_video(info.n_frames, info.size)
    doc = json.loads(out.landmarks_path.read_text())
    assert doc["fps"] == 25
    # the video shows what the landmarks say: the mouth is dark where they open it
    opening = mouth_opening(seq.points)
    k_open, k_shut = int(np.argmax(opening)), int(np.argmin(opening[5:])) + 5
    frames = list(iter_frames(out.video_path))
    assert _dark_mouth_pixels(frames[k_open], seq.points[k_open]) > \
        _dark_mouth_pixels(frames[k_shut], seq.points[k_shut]) + 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.landmarks.json", "t.mp4", "t.wav"]


def test_test_sentence_is_new_vocabulary():
    train_words = {w.strip(",") for s in TRAINING_SENTENCES for w in s.split()}
    new = [w for w in TEST_SENTENCE.split() if w not in train_words]
    assert len(new) >= 8
