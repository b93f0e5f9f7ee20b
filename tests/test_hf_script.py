"""``./hf``, the set-up script: it waits for a package manager that holds apt's lock instead of failing, and
fails at once, with apt's own message, on any other apt error. apt-get, dpkg-query and id are stand-ins on PATH
(the real ones would install packages), so this runs on any machine; the functions come from sourcing ``hf``."""

from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="./hf is a bash script")


def _stand_ins(bin_dir: Path, *, update_fails: int, failure: str) -> Path:
    """apt-get whose first ``update_fails`` calls fail with ``failure``; a log of every call."""
    log = bin_dir / "calls.log"
    scripts = {
        "dpkg-query": "exit 1\n",                       # nothing is installed
        "id": 'if [ "$1" = -u ]; then echo 0; else exec /usr/bin/id "$@"; fi\n',
        "apt-get": textwrap.dedent(f"""\
            echo "$*" >> {log}
            n=$(grep -c . {log})
            if [ "$n" -le {update_fails} ]; then echo "{failure}" >&2; exit 100; fi
            exit 0
            """),
    }
    for name, body in scripts.items():
        path = bin_dir / name
        path.write_text("#!/usr/bin/env bash\n" + body)
        path.chmod(0o755)
    return log


def _ensure_debs(tmp_path: Path, *, update_fails: int, failure: str, wait: int = 600, poll: int = 0):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = _stand_ins(bin_dir, update_fails=update_fails, failure=failure)
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "APT_LOCK_POLL": str(poll),
           "APT_LOCK_WAIT": str(wait)}
    proc = subprocess.run(["bash", "-c", f"source {REPO / 'hf'} && ensure_debs some-package"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=60)
    calls = log.read_text().splitlines() if log.exists() else []
    return proc, calls


LOCKED = "E: Could not get lock /var/lib/apt/lists/lock. It is held by process 4242 (apt-get)"


def test_a_held_lists_lock_is_waited_for(tmp_path):
    proc, calls = _ensure_debs(tmp_path, update_fails=3, failure=LOCKED)
    assert proc.returncode == 0, proc.stderr
    assert len(calls) == 5 and all(c.split()[-2:] == ["update", "-qq"] for c in calls[:4])
    assert "install" in calls[4] and calls[4].endswith("some-package")
    assert "waiting for it" in proc.stderr and proc.stderr.count("waiting") == 1   # said once, not per try


def test_a_lock_held_past_the_wait_fails_with_apts_message(tmp_path):
    proc, calls = _ensure_debs(tmp_path, update_fails=1000, failure=LOCKED, wait=2, poll=1)
    assert proc.returncode == 100
    assert LOCKED in proc.stderr
    assert len(calls) == 3 and all("install" not in c for c in calls)   # tried at 0, 1 and 2 s


def test_any_other_apt_error_fails_at_once(tmp_path):
    failure = "E: Unable to locate package some-package"
    proc, calls = _ensure_debs(tmp_path, update_fails=1, failure=failure)
    assert proc.returncode == 100 and failure in proc.stderr
    assert len(calls) == 1 and "waiting" not in proc.stderr


def test_the_help_names_every_command():
    out = subprocess.run([str(REPO / "hf"), "help"], capture_output=True, text=True, timeout=30).stdout
    for command in ("demo", "app", "test", "run", "lock", "help"):
        assert f"./hf {command}" in out
