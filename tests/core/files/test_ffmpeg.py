"""hierface_core.files.ffmpeg: one place that finds ffmpeg, starts it tied to its parent, and summarises its output."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from hierface_core.errors import AudioError, HierfaceError, VideoError
from hierface_core.files import audio, ffmpeg, video

LINUX = sys.platform.startswith("linux")

X264_BAD_PRESET = """\
x264 [error]: invalid preset 'no-such-preset'
[libx264 @ 0x5591b59a3f40] Error setting preset/tune no-such-preset/(null).
[vost#0:0/libx264 @ 0x5591b59a33c0] [enc:libx264 @ 0x5591b59a3e00] Error while opening encoder - maybe incorrect \
parameters such as bit_rate, rate, width or height.
[vf#0:0 @ 0x5591b59a5400] Error sending frames to consumers: Invalid argument
[vf#0:0 @ 0x5591b59a5400] Task finished with error code: -22 (Invalid argument)
Conversion failed!
"""

MISSING_INPUT = """\
[in#0 @ 0x5603dbaabd00] Error opening input: No such file or directory
Error opening input file /tmp/nothing.mp4.
Error opening input files: No such file or directory
"""


# ----------------------------------------------------------------------------- summarise and read_log


@pytest.mark.parametrize("text, line", [
    (X264_BAD_PRESET, "invalid preset 'no-such-preset'"),
    (MISSING_INPUT, "Error opening input: No such file or directory"),
    ("Error opening output files: Invalid argument\nConversion failed!\n",
     "Error opening output files: Invalid argument"),
    ("[mp3float @ 0x55] Header missing\n    Last message repeated 140 times\n", "Header missing"),
    ("", "no message"),
    ("\n  \n", "no message"),
])
def test_summarise_gives_the_cause_in_one_line_and_keeps_the_rest(text, line):
    one, details = ffmpeg.summarise(text)
    assert one == line
    assert "\n" not in one
    assert details == text.strip()


def test_summarise_shortens_a_long_line():
    one, details = ffmpeg.summarise("[x @ 0x1] " + "word " * 200)
    assert len(one) <= ffmpeg.MAX_LINE_CHARS and one.endswith("...")
    assert len(details) > 900


def test_read_log_is_bounded_and_keeps_both_ends():
    with tempfile.TemporaryFile() as fh:
        fh.write(b"FIRST LINE\n" + b"x" * (4 << 20) + b"\nLAST LINE\n")
        text = ffmpeg.read_log(fh, limit=64 * 1024)
    assert len(text) < 64 * 1024 + 200
    assert text.startswith("FIRST LINE") and text.rstrip().endswith("LAST LINE")
    assert "bytes of ffmpeg output left out" in text


def test_read_log_of_a_closed_file_is_empty():
    fh = tempfile.TemporaryFile()
    fh.close()
    assert ffmpeg.read_log(fh) == ""


# ----------------------------------------------------------------------------- finding and running


def test_ffmpeg_exe_raises_the_callers_error(monkeypatch):
    import imageio_ffmpeg

    def missing():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    for error in (HierfaceError, AudioError, VideoError):
        with pytest.raises(error, match="ffmpeg is not available .*pip install imageio-ffmpeg"):
            ffmpeg.ffmpeg_exe(error)


def test_audio_and_video_start_ffmpeg_only_through_this_module(tmp_path, monkeypatch):
    """One module; every ffmpeg hierface starts goes through popen (and so dies with its parent)."""
    started = []
    real_popen = ffmpeg.popen

    def spy(cmd, **kw):
        started.append(Path(cmd[0]).name)
        return real_popen(cmd, **kw)

    ffmpeg.ffmpeg_exe()          # imageio-ffmpeg checks its binary once with a plain "ffmpeg -version"
    monkeypatch.setattr(ffmpeg, "popen", spy)
    monkeypatch.setattr(subprocess, "Popen", _refuse_direct_popen(subprocess.Popen))
    wav = tmp_path / "tone.wav"
    sf.write(wav, np.zeros(8000, np.float32), 16000)
    mp4 = tmp_path / "clip.mp4"
    with video.VideoWriter(mp4, fps=25, size=(32, 32), audio_file=(wav, 0.0, 0.2)) as vw:
        for _ in range(5):
            vw.write(np.zeros((32, 32, 3), np.uint8))
    assert audio.load_audio(mp4).rate == 16000            # an mp4: decoded by ffmpeg
    mkv = tmp_path / "clip.mkv"
    mkv.write_bytes(mp4.read_bytes())
    assert video.probe_video(mkv).n_frames == 5           # no index: ffmpeg lists its packets
    assert len(started) == 3, started


def _refuse_direct_popen(real):
    class Guard(real):
        def __init__(self, args, *a, **kw):
            if LINUX and "ffmpeg" in os.path.basename(str(args[0])) and kw.get("preexec_fn") is None:
                raise AssertionError(f"ffmpeg started without the parent-death hook: {args[0]}")
            super().__init__(args, *a, **kw)
    return Guard


def test_run_kills_the_process_when_the_timeout_passes():
    t = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        ffmpeg.run([sys.executable, "-c", "import time; print(flush=True); time.sleep(60)"], timeout=0.5,
                   stdout=subprocess.PIPE)
    assert time.monotonic() - t < 30      # killed at the timeout, long before the 60 s sleep ends


def test_run_collects_output_and_exit_code():
    done = ffmpeg.run([sys.executable, "-c", "import sys; print('out'); print('err', file=sys.stderr); sys.exit(3)"],
                      stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert (done.returncode, done.stdout.strip(), done.stderr.strip()) == (3, b"out", b"err")


def test_popen_refuses_a_preexec_fn():
    with pytest.raises(TypeError):
        ffmpeg.popen([sys.executable, "-c", "pass"], preexec_fn=os.setpgrp)


def test_popen_runs_no_python_code_between_fork_and_exec(tmp_path):
    """With a ``preexec_fn`` CPython runs Python code around the fork (the hook and every at-fork
    handler, logging's among them); a Ctrl-C or SIGTERM landing there, 2-6 ms after a command's
    temporary appeared, was reported as "Exception ignored" and the command went on to replace
    its output with exit 0. Now the child is started by C code alone, in its own process group
    (a Ctrl-C at the terminal reaches hierface, which stops its ffmpeg itself)."""
    code = ("import os, sys\nfrom hierface_core.files import ffmpeg\n"
            "forks = []\nos.register_at_fork(before=lambda: forks.append('before'),\n"
            "                   after_in_parent=lambda: forks.append('parent'))\n"
            "p = ffmpeg.popen([sys.executable, '-c', 'import os; print(os.getpgrp(), os.getpid())'],\n"
            "                 stdout=-1, text=True)\n"
            "out = p.communicate()[0].split()\n"
            "print(forks, out[0] == out[1], p.returncode)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(Path(ffmpeg.__file__).parents[2])}, timeout=60)
    assert done.stdout.split("\n")[0] == "[] True 0", done.stdout + done.stderr


@pytest.mark.skipif(not LINUX, reason="setpriv is util-linux's")
def test_a_stop_while_the_child_starts_takes_the_child_with_it(monkeypatch):
    """Found by bench/signal_sweep.py: 2 synth runs in 51 left a temporary when the stop landed after ffmpeg had
    started but before its writer held it: nobody stopped that ffmpeg, which opened the output's temporary after
    the clean-up had removed it. popen now stops its child when a stop ends it before the child is handed back."""
    started = []

    def interrupted(pid, wrapper, timeout_s=5.0):
        started.append(pid)
        raise KeyboardInterrupt

    monkeypatch.setattr(ffmpeg, "_wait_for_exec", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ffmpeg.popen([sys.executable, "-c", "import time; time.sleep(60)"])
    assert started and not _alive(started[0])


# ----------------------------------------------------------------------------- dying with the parent


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for a reaper is dead)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _kill_child_and_time_grandchild(code: str, cwd: Path) -> float:
    """Run ``code`` (which prints a grandchild's pid, then sleeps), SIGKILL it, return how long the grandchild lives
    on."""
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, cwd=cwd)
    grandchild = None
    try:
        line = child.stdout.readline()
        assert line.strip().isdigit(), line + child.stderr.read()
        grandchild = int(line)
        assert _alive(grandchild)
        child.kill()
        child.wait()
        t = time.monotonic()
        while _alive(grandchild) and time.monotonic() - t < 5:
            time.sleep(0.02)
        return time.monotonic() - t
    finally:
        child.kill()
        child.wait()
        if grandchild is not None and _alive(grandchild):
            os.kill(grandchild, signal.SIGKILL)


@pytest.mark.skipif(not LINUX, reason="PR_SET_PDEATHSIG is Linux's")
def test_popen_child_dies_with_its_parent(tmp_path):
    code = ("import sys, time\nfrom hierface_core.files import ffmpeg\n"
            "p = ffmpeg.popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
            "print(p.pid, flush=True)\ntime.sleep(60)\n")
    assert _kill_child_and_time_grandchild(code, tmp_path) < 1.0


@pytest.mark.skipif(not LINUX, reason="PR_SET_PDEATHSIG is Linux's")
def test_video_writers_ffmpeg_dies_with_a_killed_hierface(tmp_path):
    """A SIGKILLed hierface left ffmpeg encoding its backlog (7 s here for 40 frames at 640x360
    "veryslow"; tens of seconds for real videos). Now ffmpeg gets SIGKILL from the kernel with its parent."""
    code = f"""
import numpy as np
import time
from hierface_core.files.video import VideoWriter
rng = np.random.default_rng(0)
frames = [rng.integers(0, 256, (360, 640, 3), dtype=np.uint8) for _ in range(4)]
vw = VideoWriter({str(tmp_path / 'out.mp4')!r}, fps=25, size=(640, 360), preset="veryslow").__enter__()
for i in range(40):
    vw.write(frames[i % 4])
print(vw._proc.pid, flush=True)
time.sleep(60)
"""
    lived = _kill_child_and_time_grandchild(code, tmp_path)
    assert lived < 1.0, f"ffmpeg lived {lived:.1f} s after its parent was killed"
