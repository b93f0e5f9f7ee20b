"""Speech and phoneme timings from eSpeak NG (the ``espeakng-loader`` wheel), via ctypes.

eSpeak runs in retrieval mode: a callback receives 16-bit samples at 22,050 Hz and
a list of events; ``espeakEVENT_PHONEME`` events give each phoneme's start (ms)
and its eSpeak mnemonic (``'I``, ``A@``, ``tS``, ... with stress marks).

The library keeps one global state, so it is initialised once per process and
every call is serialised by a lock. The voice is loaded from a small voice file
with ``flutter 0``: eSpeak's pitch flutter runs on a counter that is never reset,
which otherwise makes the same text come out a few samples different on every
call. With it off, the same text gives the same samples every time.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from hierface_core.errors import AudioError

__all__ = ["RATE", "synthesize", "strip_stress"]

#: eSpeak NG's output sample rate, Hz.
RATE = 22050

_EVENT_LIST_TERMINATED = 0
_EVENT_PHONEME = 7
_AUDIO_OUTPUT_RETRIEVAL = 1
_INITIALIZE_PHONEME_EVENTS = 0x0001
_CHARS_UTF8 = 1
_POS_CHARACTER = 1
_PARAM_RATE = 1


class _EventId(ctypes.Union):
    # speak_lib.h: union { int number; const char *name; char string[8]; } id;
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    # speak_lib.h espeak_EVENT (API revision 12); 40 bytes on LP64.
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),   # ms from the start of this message's audio
        ("sample", ctypes.c_int),           # internal
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))

_lock = threading.RLock()
_lib = None
_callback_ref = None          # keeps the ctypes callback alive
_chunks: list[np.ndarray] = []
_events: list[tuple[int, str]] = []
_voice_loaded: tuple[str, int] | None = None


def _on_synth(wav, n_samples, events):
    if wav and n_samples > 0:
        _chunks.append(np.ctypeslib.as_array(wav, shape=(n_samples,)).copy())
    if events:
        i = 0
        while True:
            ev = events[i]
            if ev.type == _EVENT_LIST_TERMINATED:
                break
            if ev.type == _EVENT_PHONEME:
                name = bytes(ev.id.string).split(b"\0", 1)[0].decode("utf-8", "replace")
                _events.append((int(ev.audio_position), name))
            i += 1
    return 0


def _library():
    global _lib, _callback_ref
    if _lib is not None:
        return _lib
    try:
        import espeakng_loader
        lib = ctypes.CDLL(espeakng_loader.get_library_path())
        data = espeakng_loader.get_data_path()
    except (ImportError, OSError) as exc:
        raise AudioError(
            f"eSpeak NG is not available ({exc}); reinstall hierface's dependencies "
            "(pip install espeakng-loader)"
        ) from None
    lib.espeak_Initialize.restype = ctypes.c_int
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.espeak_SetSynthCallback.restype = None
    lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
    lib.espeak_SetVoiceByFile.restype = ctypes.c_int
    lib.espeak_SetVoiceByFile.argtypes = [ctypes.c_char_p]
    lib.espeak_SetParameter.restype = ctypes.c_int
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_Synth.restype = ctypes.c_int
    lib.espeak_Synth.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
    lib.espeak_Synchronize.restype = ctypes.c_int
    lib.espeak_Synchronize.argtypes = []
    rate = lib.espeak_Initialize(_AUDIO_OUTPUT_RETRIEVAL, 0, os.fsencode(data),
                                 _INITIALIZE_PHONEME_EVENTS)
    if rate != RATE:
        raise AudioError(f"eSpeak NG failed to start (returned {rate}); its data folder {data} may be damaged")
    _callback_ref = _CALLBACK(_on_synth)
    lib.espeak_SetSynthCallback(_callback_ref)
    _lib = lib
    return lib


def _set_voice(lib, voice: str, rate_wpm: int) -> None:
    global _voice_loaded
    if _voice_loaded == (voice, rate_wpm):
        return
    if not voice or any(c in voice for c in "\n\r/\\"):
        raise AudioError(f"invalid eSpeak voice name {voice!r}; use a language code such as 'en'")
    with tempfile.TemporaryDirectory(prefix="hierface-espeak-") as tmp:
        vfile = Path(tmp) / "hierface"
        vfile.write_text(f"name hierface\nlanguage {voice} 2\nflutter 0\n", encoding="utf-8")
        err = lib.espeak_SetVoiceByFile(os.fsencode(str(vfile)))
    if err != 0:
        _voice_loaded = None
        raise AudioError(f"eSpeak NG has no voice {voice!r} (error {err}); use a language code such as 'en'")
    lib.espeak_SetParameter(_PARAM_RATE, int(rate_wpm), 0)
    _voice_loaded = (voice, rate_wpm)


def strip_stress(phoneme: str) -> str:
    """An eSpeak mnemonic without its stress marks (``"'A@"`` -> ``"A@"``)."""
    return phoneme.lstrip("',%=")


def synthesize(text: str, *, voice: str = "en", rate_wpm: int = 150
               ) -> tuple[np.ndarray, int, list[tuple[float, str]]]:
    """Speak ``text`` with eSpeak NG.

    Parameters
    ----------
    text : str
        What to say (UTF-8, no SSML).
    voice : str
        eSpeak language code (``"en"``, ``"en-us"``, ``"de"``, ...).
    rate_wpm : int
        Speaking rate, words per minute (80-450).

    Returns
    -------
    samples : ndarray, shape (n,), float32
        Mono speech in [-1, 1].
    rate : int
        22050.
    phonemes : list of (float, str)
        Start time (s, from the first sample) and eSpeak mnemonic of each phoneme,
        in time order; ``"_"`` and ``"_:"`` are pauses.

    Raises
    ------
    AudioError
        If eSpeak cannot be loaded, the voice is unknown or nothing was spoken.
    """
    if not 80 <= int(rate_wpm) <= 450:
        raise AudioError(f"rate_wpm must be 80-450 words per minute, got {rate_wpm}")
    data = text.encode("utf-8")
    with _lock:
        lib = _library()
        _set_voice(lib, voice, int(rate_wpm))
        _chunks.clear()
        _events.clear()
        err = lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        lib.espeak_Synchronize()
        if err != 0:
            raise AudioError(f"eSpeak NG could not speak the text (error {err})")
        pcm = np.concatenate(_chunks) if _chunks else np.zeros(0, np.int16)
        events = list(_events)
        _chunks.clear()
        _events.clear()
    if pcm.size == 0:
        raise AudioError(f"eSpeak NG produced no sound for {text!r}; give it some words to say")
    samples = (pcm.astype(np.float32) / 32768.0)
    duration = pcm.size / RATE
    phonemes = sorted(((min(ms / 1000.0, duration), name) for ms, name in events), key=lambda e: e[0])
    return samples, RATE, phonemes
