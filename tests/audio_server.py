"""A private PulseAudio server with a null sink, for the tests that play and record through real PortAudio.

:class:`PulseServer` starts ``pulseaudio`` (as a child process, never daemonized: it is stopped by its
pid) in a temporary ``XDG_RUNTIME_DIR`` with one null sink, ``nullsink``, whose monitor
(``nullsink.monitor``, the default source) records what is played: a loopback. It then points this
process at it (``XDG_RUNTIME_DIR``, ``PULSE_SERVER``, a client config without autospawn) and makes
PortAudio enumerate the devices again (sounddevice initialises PortAudio when imported, so a PortAudio
started before the server would not see it); PortAudio then lists ALSA's ``pulse`` and ``default``.

The null sink sleeps in 2 s blocks while no client asks for less latency: a new stream then waits up
to 2 s for its first callbacks (output stalled 0.8-1.9 s after its first three blocks, the first input
block came after 1.7 s) and its DAC/ADC times are off by as much. A ``parec`` recording the monitor
with 20 ms latency keeps the sink ticking in 20 ms steps (the server is ready once the sink has woken
from the 2 s block it was in and reports that latency); then both start within ~30 ms.

The fixture :func:`pulse_audio` (session-scoped) yields the runtime folder; it skips when pulseaudio
(or parec, pulseaudio-utils) is not installed, and fails instead under ``CI=true``. A test module makes
it visible by name: ``pulse_audio = audio_server.pulse_audio`` (``tests/`` is on sys.path); every
module holding it shares the one server.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

#: The null sink's rate (Hz): hierface's clips and the live microphone use 16 kHz, so nothing is resampled.
RATE = 16000
SINK = "nullsink"
#: Latency the monitor keeper asks for (ms).
KEEPER_LATENCY_MS = 20
START_TIMEOUT_S = 15.0
INSTALL_HINT = "./hf test installs pulseaudio (Debian: apt-get install pulseaudio pulseaudio-utils)"


class PulseUnavailable(RuntimeError):
    """pulseaudio (or a tool the server needs) is not installed, or the server did not start."""


class PulseServer:
    """A pulseaudio process with a null sink in its own runtime folder.

    Parameters
    ----------
    rate : int
        The null sink's sample rate, Hz.
    """

    ENV_KEYS = ("XDG_RUNTIME_DIR", "PULSE_SERVER", "PULSE_CLIENTCONFIG", "PULSE_COOKIE")

    def __init__(self, rate: int = RATE):
        self.rate = int(rate)
        self.dir: Path | None = None
        self.process: subprocess.Popen | None = None
        self.keeper: subprocess.Popen | None = None
        self._saved_env: dict[str, str | None] = {}

    @staticmethod
    def missing_tools() -> list[str]:
        return [t for t in ("pulseaudio", "pactl", "parec") if shutil.which(t) is None]

    @property
    def env(self) -> dict[str, str]:
        """The variables that point a client (libpulse, ALSA's pulse plugin) at this server."""
        assert self.dir is not None
        return {"XDG_RUNTIME_DIR": str(self.dir), "PULSE_SERVER": f"unix:{self.dir / 'pulse' / 'native'}",
                "PULSE_CLIENTCONFIG": str(self.dir / "client.conf"), "PULSE_COOKIE": str(self.dir / "cookie")}

    def start(self) -> "PulseServer":
        """Start the server and the monitor keeper, wait until the sink answers, point this process at it."""
        missing = self.missing_tools()
        if missing:
            raise PulseUnavailable(f"{', '.join(missing)} not installed")
        self.dir = Path(tempfile.mkdtemp(prefix="hierface-pulse-"))
        os.chmod(self.dir, 0o700)
        (self.dir / "client.conf").write_text("autospawn = no\n")
        env = dict(os.environ, **self.env, HOME=str(self.dir))   # its state files go here, not in ~/.config
        log = open(self.dir / "pulseaudio.log", "wb")
        cmd = ["pulseaudio", "-n", "--daemonize=no", "--exit-idle-time=-1", "--disallow-exit",
               "--log-target=stderr", "--log-level=error",
               "-L", "module-native-protocol-unix auth-anonymous=1",
               "-L", f"module-null-sink sink_name={SINK} rate={self.rate}",
               "-L", "module-always-sink"]
        try:
            self.process = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log)
        finally:
            log.close()
        atexit.register(self.stop)
        try:
            self._wait_ready(env)
            self.keeper = subprocess.Popen(
                ["parec", f"--latency-msec={KEEPER_LATENCY_MS}", "-d", f"{SINK}.monitor", "--raw",
                 f"--rate={self.rate}", "--channels=1", "--format=s16le"],
                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            self._wait_keeper(env)
        except BaseException:
            self.stop()
            raise
        self._point_here()
        return self

    def _wait_ready(self, env: dict[str, str]) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise PulseUnavailable(f"pulseaudio exited with {self.process.returncode}: {self.log_text()}")
            r = subprocess.run(["pactl", "list", "short", "sinks"], env=env, capture_output=True, text=True)
            if r.returncode == 0 and SINK in r.stdout:
                return
            time.sleep(0.05)
        raise PulseUnavailable(f"pulseaudio did not answer within {START_TIMEOUT_S:g} s: {self.log_text()}")

    def _wait_keeper(self, env: dict[str, str]) -> None:
        """Wait until the sink ticks at the keeper's latency.

        The keeper's request takes effect when the sink wakes from the 2 s block it was sleeping in;
        until then ``pactl`` shows the sink's latency near 2 s.
        """
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.keeper.poll() is not None:
                raise PulseUnavailable(f"parec exited with {self.keeper.returncode}")
            r = subprocess.run(["pactl", "list", "sinks"], env=env, capture_output=True, text=True)
            m = re.search(r"Latency: (\d+) usec, configured (\d+) usec", r.stdout)
            if m and int(m.group(2)) <= 2000 * KEEPER_LATENCY_MS and int(m.group(1)) <= 5000 * KEEPER_LATENCY_MS:
                return
            time.sleep(0.05)
        raise PulseUnavailable(f"the null sink did not come down to {KEEPER_LATENCY_MS} ms latency: {r.stdout[-500:]}")

    def log_text(self) -> str:
        with contextlib.suppress(OSError):
            return (self.dir / "pulseaudio.log").read_text(errors="replace").strip()[-2000:]
        return ""

    def _point_here(self) -> None:
        self._saved_env = {k: os.environ.get(k) for k in self.ENV_KEYS}
        os.environ.update(self.env)
        reinitialize_portaudio()

    def _restore_env(self) -> None:
        for k, v in self._saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        self._saved_env = {}

    def stop(self) -> None:
        """Stop the keeper and the server (by their pids), give this process its environment back, remove the folder."""
        for proc in (self.keeper, self.process):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5)
        self.keeper = self.process = None
        if self._saved_env:
            self._restore_env()
            with contextlib.suppress(Exception):
                reinitialize_portaudio()
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None


def reinitialize_portaudio() -> None:
    """Make PortAudio enumerate the devices again, with the environment as it is now (no stream may be open)."""
    if "sounddevice" not in sys.modules:
        return    # it initialises PortAudio when first imported, reading the environment then
    from app.audio.portaudio import SoundDeviceBackend

    SoundDeviceBackend().refresh()


#: The one server of the test session, shared by every module that holds the fixture, and its users.
_SHARED: dict = {"server": None, "users": 0}


def _unavailable(msg: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but {msg}", pytrace=False)
    pytest.skip(msg)


@pytest.fixture(scope="session")
def pulse_audio():
    """A PulseAudio null sink for this test session; yields its runtime folder (``XDG_RUNTIME_DIR``).

    pytest makes one instance of a session fixture per module that imports it; they share one server,
    stopped when the last of them is torn down.
    """
    missing = PulseServer.missing_tools()
    if missing:
        _unavailable(f"{', '.join(missing)} not installed: the real-device audio tests need them. {INSTALL_HINT}")
    if _SHARED["server"] is None:
        server = PulseServer()
        try:
            server.start()
        except PulseUnavailable as exc:
            _unavailable(f"the private PulseAudio server did not start: {exc}")
        _SHARED["server"] = server
    server = _SHARED["server"]
    _SHARED["users"] += 1
    try:
        yield server.dir
    finally:
        _SHARED["users"] -= 1
        if _SHARED["users"] == 0:
            _SHARED["server"] = None
            server.stop()
