"""Shared helpers of the benchmark scripts: data paths, thread limits, interleaved timing."""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data"


def require_data() -> Path:
    if not (DATA / "cnn2" / "cnn2_train.mp4").exists():
        raise SystemExit(f"shared data not found at {DATA}; this benchmark needs the real recordings")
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

    from app.audio.backend import SoundDeviceBackend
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
    return (f"machine stalls (a bare {s['seconds']:.0f} s sleep loop in this run): woke up to {s['max_ms']:.0f} ms late, "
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
