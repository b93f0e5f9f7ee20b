"""A process killed (SIGKILL) in the middle of saving always leaves the last good version loadable.

A child process saves one kind of file over and over, each save a new version, and says
"saved N" after each; the parent kills it at a random moment, then opens the file: it
must load, be whole (every part of it of one version), and be at least the last version
the child said it saved. Kills per kind: ``HIERFACE_KILLS`` (default 8; the benchmark
``bench/kill_while_saving.py`` runs hundreds).
"""

from __future__ import annotations

import os
import random
import selectors
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
KILLS = int(os.environ.get("HIERFACE_KILLS", "8"))

CHILD = {
    "model": """
        from hierface_core.files.model_file import save_model_files
        def save(v):
            save_model_files(target, {"v": v}, {"a": np.full(400_000, float(v)), "b": np.full((300, 300), v)})
    """,
    "project": """
        from hierface_core.files.project import new_project, save_project
        project = new_project(video)
        def save(v):
            p = project.with_frames({0: (np.full((82, 2), float(v)), "confirmed", None)}).with_settings(v=v)
            save_project(target, p)
    """,
    "recovery": """
        from hierface_core.files.project import new_project
        from hierface_core.files.recovery import write_recovery
        project = new_project(video)
        def save(v):
            p = project.with_frames({0: (np.full((82, 2), float(v)), "confirmed", None)}).with_settings(v=v)
            write_recovery(target, p)
    """,
}

PRELUDE = """
import sys, numpy as np
target, video = sys.argv[1], sys.argv[2]
"""

LOOP = """
v = 1
save(v)
print("ready", flush=True)
while True:
    v += 1
    print("begin", v, flush=True)
    save(v)
    print("saved", v, flush=True)
"""


def _load(kind: str, target: Path) -> tuple[int, int]:
    """``(version of the document, version of the data)`` of what is on disk."""
    if kind == "model":
        from hierface_core.files.model_file import load_model_files

        manifest, arrays = load_model_files(target)
        va, vb = int(arrays["a"][0]), int(arrays["b"][0, 0])
        assert (arrays["a"] == va).all() and (arrays["b"] == vb).all() and va == vb, "a half-written array"
        return int(manifest["v"]), va
    if kind == "project":
        from hierface_core.files.project import load_project

        p = load_project(target)
        return int(p.settings["v"]), int(p.landmarks.points[0, 0, 0])
    from hierface_core.files.recovery import read_recovery

    p, _ = read_recovery(target)
    return int(p.settings["v"]), int(p.landmarks.points[0, 0, 0])


@pytest.fixture(scope="module")
def image_video(tmp_path_factory):
    import cv2

    folder = tmp_path_factory.mktemp("frames")
    for i in range(3):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), np.full((64, 48, 3), 40 * i, np.uint8))
    return folder


@pytest.mark.parametrize("kind", ["model", "project", "recovery"])
def test_sigkill_while_saving_leaves_the_last_good_version(kind, tmp_path, image_video):
    rng = random.Random(6)
    script = PRELUDE + textwrap.dedent(CHILD[kind]) + LOOP
    name = {"model": "m", "project": "p.hfproj", "recovery": ".p.recovery.hfproj"}[kind]
    target = tmp_path / name
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    inside = 0
    for _ in range(KILLS):
        proc = subprocess.Popen([sys.executable, "-c", script, str(target), str(image_video)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out = _read_until(proc, b"ready", 60)
        deadline = time.monotonic() + rng.uniform(0.0, 0.4)
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if sel.select(max(0.0, deadline - time.monotonic())):
                out += os.read(proc.stdout.fileno(), 65536)
        proc.kill()
        rest, err = proc.communicate()
        out += rest
        assert proc.returncode == -9, err.decode(errors="replace")
        complete = out.decode().split("\n")[:-1]          # a line cut by the kill is not a report
        saved = [int(ln.split()[1]) for ln in complete if ln.startswith("saved ")]
        last = saved[-1] if saved else 1
        doc_v, data_v = _load(kind, target)
        assert data_v >= last, f"lost a save: on disk {data_v}, the child had saved {last}"
        if kind == "project":   # the sidecar is written first: it may be one version ahead of the document
            assert data_v in (doc_v, doc_v + 1)
        else:
            assert data_v == doc_v
        inside += bool(complete) and complete[-1].startswith("begin ")
    report = os.environ.get("HIERFACE_KILL_REPORT")
    if report:
        with open(report, "a") as fh:
            fh.write(f"{kind} {KILLS} {inside}\n")
    assert inside >= 1, "no kill landed inside a save: the test proved nothing"


def _read_until(proc, needle: bytes, timeout: float) -> bytes:
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    got = b""
    t = time.monotonic()
    while needle not in got:
        if time.monotonic() - t > timeout or proc.poll() is not None:
            raise AssertionError(f"child did not start: {got!r} {proc.stderr.read()!r}")
        if sel.select(0.2):
            got += os.read(proc.stdout.fileno(), 65536)
    return got
