"""The synthetic sample speaker: eSpeak speech, a face that articulates it, exact landmarks.

:func:`make_sample_speaker` writes a training corpus of one "speaker" (video with
audio, landmark JSON, wav) on a machine that has no data; :func:`make_sample_clip`
renders any text the same way, as ground truth for end-to-end tests.

How the mouth follows the speech:

1. eSpeak NG speaks each phrase and reports when each phoneme starts.
2. Each phoneme segment gets its viseme target (:data:`~.face.VISEME_TARGETS`;
   diphthongs two targets) and a dominance function per mouth parameter, flat
   over the middle of the segment with Gaussian tails (Cohen-Massaro style
   coarticulation, tails of :data:`COARTICULATION_S` seconds). The mouth is the
   dominance-weighted mean of the targets. Lip consonants (p b m, f v) and rounded
   sounds dominate their parameters strongly; tongue consonants take their lip
   shape from the neighbouring vowels.
3. p, b and m close the lips exactly: the opening is multiplied by a closure
   window that is 1 over each of their segments (at least :data:`MIN_CLOSURE_S`).
4. Blinks (about every 3.5 s) and a slow small head motion come from a seeded RNG.

Frame ``k`` shows the articulation at ``(k + 0.5) / fps`` s, the middle of the
40 ms of audio it stands for; a clip has ``floor(duration * fps)`` frames.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from hierface_core.errors import AudioError
from hierface_core.files.landmarks import LandmarkSequence, write_landmarks_json
from hierface_core.files.store import atomic_path
from hierface_core.files.video import VideoWriter
from hierface_core.sample import face as _face
from hierface_core.sample.espeak import synthesize
from hierface_core.speech.mfcc import PAPER_FPS

__all__ = [
    "COARTICULATION_S",
    "MIN_CLOSURE_S",
    "PROVENANCE",
    "SYNTHETIC_NOTICE",
    "SampleSpeaker",
    "SampleTrack",
    "TEST_SENTENCE",
    "TRAINING_SENTENCES",
    "articulate",
    "make_sample_clip",
    "make_sample_speaker",
    "mouth_trajectory",
    "render_track",
    "speak_phrases",
]

#: Phrases of the training corpus: the viseme-targeted words of Table 1 of Cosker et
#: al. 2004, as lists and in short sentences.
TRAINING_SENTENCES: tuple[str, ...] = (
    "we fit heavy mock bin",
    "spark pin moon wharf good",
    "farm up upon fur free",
    "pit believe youth thin then",
    "time dime nine leaf all form",
    "see zebra mat ship measure",
    "chip jam gentle let care",
    "keep go rank rang",
    "we fit a heavy mock pin in the bin",
    "the moon was good upon the farm",
    "keep the ship free of fur",
    "believe the youth can chip the jam",
    "all the zebra see is a thin leaf",
    "let me care for the gentle farm",
    "time to go, the dime is nine",
    "then they rang the spark in rank",
)

#: Words that are not in the training vocabulary.
TEST_SENTENCE = "the quick brown fox jumps over a lazy dog near the river bank"

PROVENANCE = "synthetic sample speaker, exact landmarks"

#: Gaussian tail (s.d., seconds) of each phoneme's dominance.
COARTICULATION_S = 0.045
#: Shortest lip closure of p, b, m (s); longer than a 25 fps frame.
MIN_CLOSURE_S = 0.06

_PAUSE = {"_", "_:", "_!", ""}
_BILABIAL = {"p", "b", "m"}
_LABIODENTAL = {"f", "v"}
_ROUNDED = {"w", "u:", "U", "O:", "O", "O@", "o@", "S", "Z", "tS", "dZ", "r", "r-", "oU", "3:", "U@", "OI"}
_LINGUAL = {"t", "d", "n", "n-", "l", "@L", "l/", "T", "D", "s", "z", "k", "g", "N", "j", "x", "?"}
# order of MouthParams fields: open, width, rounding, jaw, tuck, press, tongue
_N_PARAMS = 7


#: What the sample speaker is, said wherever it is shown.
SYNTHETIC_NOTICE = (
    "This is a synthetic sample speaker: a drawn face animated from eSpeak NG speech, "
    "not a recording of a person. Its landmarks are exact by construction."
)


@dataclass(frozen=True)
class SampleSpeaker:
    """Files written by :func:`make_sample_speaker` / :func:`make_sample_clip`.

    Attributes
    ----------
    video_path, landmarks_path, audio_path : Path
    n_frames : int
    phonemes : tuple of (float, str)
        Start time (s) and eSpeak mnemonic of every phoneme of the audio.
    """

    video_path: Path
    landmarks_path: Path
    audio_path: Path
    n_frames: int
    phonemes: tuple[tuple[float, str], ...]


@dataclass(frozen=True)
class SampleTrack:
    """Per-frame articulation and the exact landmarks it gives.

    Attributes
    ----------
    times : ndarray, shape (n_frames,)
        Time (s) each frame shows.
    mouth : ndarray, shape (n_frames, 7)
        :class:`~.face.MouthParams` fields per frame.
    blink : ndarray, shape (n_frames,)
    angle : ndarray, shape (n_frames,)
        Head rotation, degrees.
    shift : ndarray, shape (n_frames, 2)
        Head translation, pixels.
    shapes : ndarray, shape (n_frames, 82, 2)
        Landmarks, pixels.
    size : (int, int)
    """

    times: np.ndarray
    mouth: np.ndarray
    blink: np.ndarray
    angle: np.ndarray
    shift: np.ndarray
    shapes: np.ndarray
    size: tuple[int, int]

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])


# ------------------------------------------------------------------ speech


def _split_phrases(text: str) -> list[str]:
    parts = [p.strip() for p in re.split(r"[.,;:!?\n]+", text)]
    return [p for p in parts if p]


def speak_phrases(phrases: Sequence[str], *, pause_s: float = 0.4, lead_s: float = 0.4,
                  voice: str = "en", rate_wpm: int = 150
                  ) -> tuple[np.ndarray, int, list[tuple[float, str]]]:
    """Speak phrases one after another with silent pauses between them.

    Returns
    -------
    samples : ndarray, shape (n,), float32
    rate : int
    phonemes : list of (float, str)
        Phoneme starts (s) over the whole audio; each pause is a ``"_"`` phoneme.
    """
    if not phrases:
        raise AudioError("no text to speak; give at least one phrase")
    pieces: list[np.ndarray] = []
    phonemes: list[tuple[float, str]] = []
    rate = None
    t = 0.0
    for k, phrase in enumerate(phrases):
        samples, rate, ph = synthesize(phrase, voice=voice, rate_wpm=rate_wpm)
        gap = lead_s if k == 0 else pause_s
        n_gap = int(round(gap * rate))
        pieces.append(np.zeros(n_gap, np.float32))
        phonemes.append((t, "_"))
        t += n_gap / rate
        phonemes.extend((t + pt, name) for pt, name in ph)
        pieces.append(samples)
        t += samples.size / rate
    n_tail = int(round(lead_s * rate))
    pieces.append(np.zeros(n_tail, np.float32))
    phonemes.append((t, "_"))
    return np.concatenate(pieces), int(rate), phonemes


# ------------------------------------------------------------------ articulation


def _dominance_weights(base: str) -> tuple[np.ndarray, float]:
    """Per-parameter dominance strengths and the tail width of one phoneme."""
    a = np.ones(_N_PARAMS)
    sigma = COARTICULATION_S
    if base in _PAUSE:
        a[:] = 0.8
        sigma = COARTICULATION_S
    elif base in _BILABIAL:
        a[:] = [2.0, 1.0, 0.6, 1.0, 1.0, 4.0, 0.5]
    elif base in _LABIODENTAL:
        a[:] = [2.5, 1.0, 0.6, 1.0, 5.0, 1.0, 0.5]
    elif base == "h":
        a[:] = 0.2
    elif base in _LINGUAL:
        a[:] = [0.6, 0.6, 0.3, 0.6, 1.0, 1.0, 3.0]
        if base in ("s", "z"):
            a[1] = 1.5
            a[0] = 1.2
    else:  # vowels
        sigma = 0.055
    if base in _ROUNDED:
        a[1] = max(a[1], 2.0)
        a[2] = 3.0
    return a, sigma


def _segments(phonemes: Sequence[tuple[float, str]], duration: float):
    """(start, end, target (7,), dominance (7,), sigma, bilabial) per (sub)segment."""
    out = []
    ph = sorted(phonemes, key=lambda e: e[0])
    for i, (t0, name) in enumerate(ph):
        t1 = ph[i + 1][0] if i + 1 < len(ph) else duration
        if t1 <= t0:
            continue
        base = name.lstrip("',%=")
        a, sigma = _dominance_weights(base)
        if base in _face.DIPHTHONGS:
            first, second = _face.DIPHTHONGS[base]
            mid = t0 + 0.5 * (t1 - t0)
            out.append((t0, mid, _face.viseme_target(first).as_array(), a, sigma, False))
            out.append((mid, t1, _face.viseme_target(second).as_array(), a, sigma, False))
        elif base in _PAUSE and t1 - t0 > 0.12:
            # long silences: several rest targets so that the mouth settles
            edges = np.linspace(t0, t1, int(np.ceil((t1 - t0) / 0.08)) + 1)
            for e0, e1 in zip(edges[:-1], edges[1:]):
                out.append((e0, e1, _face.REST.as_array(), a, sigma, False))
        else:
            out.append((t0, t1, _face.viseme_target(base).as_array(), a, sigma, base in _BILABIAL))
    return out


def mouth_trajectory(phonemes: Sequence[tuple[float, str]], times: np.ndarray, duration: float
                     ) -> np.ndarray:
    """Mouth parameters at ``times`` (s) for timed phonemes, ``(n_times, 7)``.

    Coarticulated by dominance blending; p, b and m close the lips exactly.
    """
    times = np.asarray(times, dtype=np.float64)
    segs = _segments(phonemes, duration)
    if not segs:
        return np.tile(_face.REST.as_array(), (times.size, 1))
    start = np.array([s[0] for s in segs])
    end = np.array([s[1] for s in segs])
    target = np.array([s[2] for s in segs])          # (n_seg, 7)
    alpha = np.array([s[3] for s in segs])           # (n_seg, 7)
    sigma = np.array([s[4] for s in segs])           # (n_seg,)
    centre = 0.5 * (start + end)
    half_core = 0.35 * (end - start)
    dist = np.maximum(np.abs(times[:, None] - centre[None, :]) - half_core[None, :], 0.0)
    sig = sigma[None, :, None] * np.ones((1, 1, _N_PARAMS))
    sig[..., 2] *= 1.6   # lip rounding is anticipated further ahead
    dom = alpha[None, :, :] * np.exp(-0.5 * (dist[:, :, None] / sig) ** 2)   # (n_t, n_seg, 7)
    dom += 1e-9
    params = (dom * target[None, :, :]).sum(1) / dom.sum(1)
    # exact closure over p, b, m
    closure = np.zeros(times.size)
    taper = 0.03
    for s0, s1, *_rest, bilabial in segs:
        if not bilabial:
            continue
        # the lips stay shut at least MIN_CLOSURE_S, so that a frame always shows it
        c = 0.5 * (s0 + s1)
        lo = min(s0 + 0.012, c - 0.5 * MIN_CLOSURE_S)
        hi = max(s1 - 0.012, c + 0.5 * MIN_CLOSURE_S)
        d = np.maximum(np.maximum(lo - times, times - hi), 0.0)
        win = np.where(d <= 0, 1.0, np.where(d < taper, 0.5 * (1 + np.cos(np.pi * d / taper)), 0.0))
        closure = np.maximum(closure, win)
    params[:, 0] *= 1.0 - closure
    params[:, 5] = np.maximum(params[:, 5], 0.6 * closure)
    return params


def _blinks(times: np.ndarray, duration: float, rng: np.random.Generator) -> np.ndarray:
    b = np.zeros(times.size)
    t = rng.uniform(0.6, 2.0)
    close, hold, reopen = 0.08, 0.045, 0.14
    while t < duration:
        u = times - t
        phase = np.where(u < 0, 0.0,
                 np.where(u < close, np.sin(0.5 * np.pi * u / close) ** 2,
                 np.where(u < close + hold, 1.0,
                 np.where(u < close + hold + reopen,
                          np.cos(0.5 * np.pi * (u - close - hold) / reopen) ** 2, 0.0))))
        b = np.maximum(b, phase)
        t += 1.1 + rng.gamma(4.0, 0.6)
    return b


def _head_motion(times: np.ndarray, scale: float, rng: np.random.Generator):
    def wander(amplitude):
        f = rng.uniform(0.06, 0.35, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        w = rng.uniform(0.5, 1.0, 3)
        w /= w.sum()
        return amplitude * (w[None, :] * np.sin(2 * np.pi * f[None, :] * times[:, None] + ph[None, :])).sum(1)
    angle = wander(1.6)
    shift = np.stack([wander(0.045 * scale), wander(0.03 * scale)], 1)
    return angle, shift


def articulate(phonemes: Sequence[tuple[float, str]], duration: float, *, size=(256, 256),
               fps: float = PAPER_FPS, seed: int = 0, blinks: bool = True, head_motion: bool = True
               ) -> SampleTrack:
    """Frame-by-frame articulation and exact landmarks for timed phonemes.

    Parameters
    ----------
    phonemes : sequence of (float, str)
        Phoneme start times (s) and eSpeak mnemonics.
    duration : float
        Audio length, s; the track has ``floor(duration * fps)`` frames.
    size : (int, int)
        Image ``(width, height)``.
    fps : float
    seed : int
        Seeds blinks and head motion.
    blinks, head_motion : bool
        Switch off to get a still head with open eyes.

    Returns
    -------
    SampleTrack
    """
    size = (int(size[0]), int(size[1]))
    n = int(np.floor(duration * fps + 1e-9))
    times = (np.arange(n) + 0.5) / fps
    rng = np.random.default_rng(seed)
    mouth = mouth_trajectory(phonemes, times, duration)
    blink = _blinks(times, duration, rng) if blinks else np.zeros(n)
    lay = _face.face_layout(size)
    if head_motion:
        angle, shift = _head_motion(times, lay.scale, rng)
    else:
        angle, shift = np.zeros(n), np.zeros((n, 2))
    shapes = np.empty((n, 82, 2))
    for k in range(n):
        shapes[k] = _face.shape_from_params(_face.MouthParams.from_array(mouth[k]), size=size,
                                            blink=blink[k], angle=angle[k], shift=tuple(shift[k]))
    return SampleTrack(times, mouth, blink, angle, shift, shapes, size)


def render_track(track: SampleTrack, *, skin_tone=_face.SKIN_TONE,
                 caption: str | None = _face.CAPTION) -> Iterator[np.ndarray]:
    """Yield the frames of a track, ``(H, W, 3)`` uint8 BGR."""
    for k in range(track.n_frames):
        yield _face.render_face(track.shapes[k], track.size, skin_tone=skin_tone,
                                tongue=float(track.mouth[k, 6]), caption=caption)


# ------------------------------------------------------------------ files


def _write_wav(path: Path, samples: np.ndarray, rate: int) -> None:
    import soundfile as sf
    with atomic_path(path, suffix=".wav") as tmp:
        sf.write(str(tmp), np.clip(samples, -1, 1), rate, subtype="PCM_16", format="WAV")


def _make(phrases: Sequence[str], out_dir, name: str, *, size, fps, seed, voice, rate_wpm,
          pause_s) -> SampleSpeaker:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    samples, rate, phonemes = speak_phrases(phrases, pause_s=pause_s, voice=voice, rate_wpm=rate_wpm)
    duration = samples.size / rate
    track = articulate(phonemes, duration, size=size, fps=fps, seed=seed)
    video = out_dir / f"{name}.mp4"
    marks = out_dir / f"{name}.landmarks.json"
    wav = out_dir / f"{name}.wav"
    with VideoWriter(video, fps=fps, size=track.size, audio=(samples, rate)) as vw:
        for frame in render_track(track):
            vw.write(frame)
    seq = LandmarkSequence(track.shapes, ("confirmed",) * track.n_frames, image_size=track.size,
                           fps=float(fps), video=video.name, provenance=PROVENANCE)
    write_landmarks_json(marks, seq)
    _write_wav(wav, samples, rate)
    return SampleSpeaker(video, marks, wav, track.n_frames, tuple(phonemes))


def make_sample_speaker(out_dir: str | os.PathLike, *, sentences: Sequence[str] = TRAINING_SENTENCES,
                        size: tuple[int, int] = (256, 256), fps: float = PAPER_FPS, seed: int = 0,
                        voice: str = "en", rate_wpm: int = 150, pause_s: float = 0.4) -> SampleSpeaker:
    """Write the synthetic sample speaker's corpus into ``out_dir``.

    Writes ``sample.mp4`` (H.264 + AAC), ``sample.landmarks.json`` (exact landmarks,
    all confirmed) and ``sample.wav`` (22,050 Hz). The defaults give about 36 s of
    speech (about 900 frames) in a few seconds.

    Parameters
    ----------
    out_dir : path-like
    sentences : sequence of str
        Phrases, spoken with ``pause_s`` of silence between them.
    size : (int, int)
        Frame ``(width, height)``.
    fps : float
    seed : int
        Seeds blinks and head motion (speech is deterministic).
    voice, rate_wpm : str, int
        eSpeak voice and speaking rate.

    Returns
    -------
    SampleSpeaker
    """
    return _make(list(sentences), out_dir, "sample", size=size, fps=fps, seed=seed, voice=voice,
                 rate_wpm=rate_wpm, pause_s=pause_s)


def make_sample_clip(text: str, out_dir: str | os.PathLike, *, name: str = "clip",
                     size: tuple[int, int] = (256, 256), fps: float = PAPER_FPS, seed: int = 1,
                     voice: str = "en", rate_wpm: int = 150, pause_s: float = 0.4) -> SampleSpeaker:
    """Render any text as the sample speaker: ``NAME.mp4``, ``NAME.landmarks.json``, ``NAME.wav``.

    Phrases are split at punctuation. Ground truth for end-to-end tests (e.g. the
    r_open of a model's synthesis from ``NAME.wav`` against these landmarks).
    """
    phrases = _split_phrases(text)
    if not phrases:
        raise AudioError("no text to speak; give some words")
    return _make(phrases, out_dir, name, size=size, fps=fps, seed=seed, voice=voice,
                 rate_wpm=rate_wpm, pause_s=pause_s)
