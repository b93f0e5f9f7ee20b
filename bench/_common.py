"""Shared helpers of the benchmark scripts: data paths, thread limits, interleaved timing, the figures they return."""

from __future__ import annotations

import re
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data"


class Skipped(SystemExit):
    """A benchmark cannot run here: something it needs (the shared data, a tool, a display) is absent.

    A :class:`SystemExit`, so that a script run on its own stops with the message (exit status 1) as before;
    ``bench/run_all.py`` reports it as SKIPPED with the message and goes on.
    """


@dataclass(frozen=True)
class Row:
    """One headline figure of a benchmark, as ``measure(args)`` returns it (``bench/run_all.py`` tabulates them)."""

    bench: str          # script name without .py, e.g. "bench_warp"
    figure: str         # e.g. "warp 512 median ms", "ratio skimage / hierface"
    value: float
    unit: str           # "ms", "x", "frames/s", "MB", "frames", ...
    target: str = ""    # human text, e.g. ">= 50", "<= 1.5", "" if none
    met: bool | None = None   # None if no target

    @classmethod
    def of(cls, bench: str, figure: str, value: float, unit: str, target: str = "") -> "Row":
        """A row whose ``met`` is decided from ``target`` (see :func:`target_met`)."""
        value = float(value)
        return cls(bench, figure, value, unit, target, target_met(value, target))


_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_BOUND = re.compile(rf"^(>=|<=|==|=|>|<)\s*({_NUMBER})$")
_RANGE = re.compile(rf"^({_NUMBER})\s*(?:-|\.\.|to)\s*({_NUMBER})$")


def target_met(value: float, target: str) -> bool | None:
    """Whether ``value`` meets ``target``: ``">= 50"``, ``"<= 60"``, ``"> 0"``, ``"< 1"``, ``"== 0"`` or a range
    ``"0.8-1.2"`` (both ends included); None for an empty target. NaN meets nothing. Any other text is a
    ValueError (a target that cannot be checked is a mistake, not a figure without target)."""
    text = target.strip()
    if not text:
        return None
    value = float(value)
    m = _BOUND.match(text)
    if m:
        op, bound = m.group(1), float(m.group(2))
        return {">=": value >= bound, "<=": value <= bound, ">": value > bound, "<": value < bound,
                "==": value == bound, "=": value == bound}[op]
    m = _RANGE.match(text)
    if m:
        lo, hi = float(m.group(1)), float(m.group(2))
        if lo > hi:
            raise ValueError(f"target range {target!r}: its low end is above its high end")
        return lo <= value <= hi
    raise ValueError(f"cannot read the target {target!r} (expected '>= N', '<= N', '> N', '< N', '== N' or 'LO-HI')")


def require_data() -> Path:
    if not (DATA / "cnn2" / "cnn2_train.mp4").exists():
        raise Skipped(f"shared data not found at {DATA}; this benchmark needs the real recordings")
    return DATA


def interleaved(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, list[float]]:
    """Time each function ``repeats`` times, alternating between them (fair on a noisy machine)."""
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    return times


def median_ms(ts: list[float]) -> float:
    return 1e3 * statistics.median(ts)


def trained_model(folder: Path, data: Path) -> Path:
    """Train a model on the whole shared clip into ``folder / "model"`` (quietly) and return its path."""
    import subprocess

    path = Path(folder) / "model"
    subprocess.run([str(Path(sys.executable).with_name("hierface")), "train", str(data / "cnn2" / "cnn2_train.mp4"),
                    "--landmarks", str(data / "cnn2" / "cnn2_train.landmarks.json"), "-o", str(path)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return path


def sample_model(folder: Path) -> Path:
    """The sample speaker's model (trained quietly into ``folder``)."""
    import contextlib
    import os

    from hierface_core import cli
    from hierface_core.sample.speaker import make_sample_speaker

    sp = make_sample_speaker(folder / "sample")
    out = folder / "sample.model"
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
        if cli.main(["train", str(sp.video_path), "--landmarks", str(sp.landmarks_path), "-o", str(out)]):
            raise SystemExit("training the sample model failed")
    return out


def rss_mb() -> float:
    """This process's resident memory, MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def playback_on_pulse(tmp: Path, model, folder: Path):
    """A main window (offscreen) with the real audio backend, its Playback tab on ``model`` and on the PulseAudio
    server's ``pulse`` devices (start :class:`tests.audio_server.PulseServer` first); returns (app, window, tab)."""
    from PySide6.QtCore import QSettings, Qt
    from PySide6.QtWidgets import QApplication

    from app.audio.portaudio import SoundDeviceBackend
    from app.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    win = MainWindow(settings=QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat),
                     recovery_dir=tmp / "recovery", audio_backend=SoundDeviceBackend())
    win.confirm_discard = lambda: True
    win.show()
    pb = win.playback
    pb.set_model(model, folder)
    win.tabs.setCurrentWidget(pb)
    for combo in (pb.output_combo, pb.input_combo):
        i = combo.findText("pulse", flags=Qt.MatchFlag.MatchContains)
        if i >= 0:
            combo.setCurrentIndex(i)
    return app, win, pb


def close_window(win) -> None:
    win.close()
    win.pool.shutdown(10000)
    win.playback.shutdown()


def scheduler_stalls(seconds: float = 5.0, period: float = 0.002) -> dict:
    """The machine's own stalls: a bare loop sleeping ``period`` s for ``seconds`` s, and how late it woke.

    On a shared virtual machine the process is sometimes not run for tens of ms; a figure measured in the same
    minute (a frame skipped, a late display) is read against this one.
    """
    import numpy as np

    t = [time.perf_counter()]
    while t[-1] - t[0] < seconds:
        time.sleep(period)
        t.append(time.perf_counter())
    gaps = np.diff(t) - period
    return {"max_ms": 1000 * float(gaps.max()), "p99_ms": 1000 * float(np.percentile(gaps, 99)),
            "over_30ms": int((gaps > 0.03).sum()), "seconds": seconds}


def stall_text(s: dict) -> str:
    return (f"machine stalls (a bare {s['seconds']:.0f} s sleep loop in this run): woke up to {s['max_ms']:.0f} ms "
            "late, "
            f"{s['over_30ms']} times over 30 ms, p99 {s['p99_ms']:.1f} ms")


def shared_speech(rate: int = 16000, patterns: tuple[str, ...] = ("codec2_*.wav", "*.mpg"),
                  data: Path = DATA) -> list:
    """The real speech of ``data/speech`` (other speakers than the training clip's), one float32 array ``(n,)``
    per file at ``rate`` Hz, files in the order of ``patterns`` (each sorted); [] when the folder is absent."""
    import numpy as np

    from hierface_core.files.audio import load_audio
    from hierface_core.speech.resample import resample

    out = []
    for pattern in patterns:
        for p in sorted((data / "speech").glob(pattern)):
            a = load_audio(p)
            out.append(np.asarray(resample(a.samples, a.rate, rate) if a.rate != rate else a.samples, np.float32))
    return out
