"""Every bad input of the robustness review through the real command line: what each gets now, and how fast.

Builds a small sample-speaker model and damaged copies of the shared clip in a temporary
folder, runs ``python -m hierface_core.cli ...`` on each case in a child process (60 s
timeout: a hang shows as TIMEOUT), and prints a Markdown table: case, exit code, the
first error or warning line, seconds, and whether the user's files were left as they were.

    .venv/bin/python bench/bad_inputs.py            (needs ../shared/data for the cnn2 cases)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data"



def run(argv, timeout=60):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "hierface_core.cli", *map(str, argv)], capture_output=True,
                           text=True, timeout=timeout, env=env, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return "TIMEOUT", "hung", time.perf_counter() - t
    dt = time.perf_counter() - t
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith(("hierface:", "warning:", "usage:"))
             or "error:" in ln]
    pick = [ln for ln in lines if "error" in ln] or [ln for ln in lines if ln.startswith("warning:")] or lines
    text = pick[0] if pick else (p.stdout.strip().splitlines() or [""])[0]
    if "Traceback" in p.stderr:
        text = "TRACEBACK: " + p.stderr.strip().splitlines()[-1]
    return p.returncode, text, dt


def digest(path: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")) if path.is_dir() else [path]:
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def landmark_doc(n=3):
    pts = (np.random.default_rng(0).uniform(20, 200, (82, 2))).round(2).tolist()
    return {"version": 1, "n_frames": n, "fps": 25, "image_size": [256, 256],
            "frames": [{"frame": i, "points": pts} for i in range(n)]}


def main() -> int:
    from hierface_core.sample.speaker import TEST_SENTENCE, make_sample_clip, make_sample_speaker

    tmp = Path(tempfile.mkdtemp(prefix="hierface-bad-"))
    rows = []

    def case(name, argv, keep: Path | None = None, timeout=60):
        before = digest(keep) if keep is not None and keep.exists() else None
        code, text, dt = run(argv, timeout)
        kept = "" if keep is None else ("kept" if keep.exists() and digest(keep) == before else "CHANGED")
        rows.append((name, code, text.replace("|", "/")[:230], f"{dt:.1f}", kept))
        print(f"{name}: {code} {dt:.1f}s {kept} {text[:150]}", file=sys.stderr)

    sp = make_sample_speaker(tmp / "sample")
    clip = make_sample_clip(TEST_SENTENCE, tmp / "clip")
    model = tmp / "model"
    code, text, _ = run(["train", sp.video_path, "--landmarks", sp.landmarks_path, "-o", model, "--frames", "0:400",
                         "--background-frames", "0"])
    assert code == 0, text
    wav = tmp / "in.wav"
    shutil.copy(clip.audio_path, wav)

    # -- destroyed files, hangs
    thesis = tmp / "thesis"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("three years")
    case("train -o a folder that is not a model", ["train", sp.video_path, "--landmarks", sp.landmarks_path,
                                                   "-o", thesis], keep=thesis)
    case("synth MODEL IN.wav -o IN.wav", ["synth", model, wav, "-o", wav], keep=wav)
    other = tmp / "holiday.mp4"
    other.write_bytes(b"\0\0\0\x18ftypmp42 not hierface's")
    case("synth -o an mp4 hierface did not write", ["synth", model, wav, "-o", other], keep=other)
    bogus = tmp / "bogus.mp3"
    bogus.write_bytes(b"RIFF" + struct.pack("<I", 1 << 20) + b"WAVEfmt " + struct.pack("<IHHIIHH", 16, 2, 1, 8000,
                                                                                        4000, 1, 4)
                      + b"data" + struct.pack("<I", 1 << 20) + os.urandom(1 << 20))
    case("synth on a bogus-format WAV named .mp3", ["synth", model, bogus, "-o", tmp / "b.mp4"])
    bogus_wav = tmp / "bogus.wav"
    shutil.copy(bogus, bogus_wav)
    case("synth on a .wav libsndfile rejects", ["synth", model, bogus_wav, "-o", tmp / "b.mp4"])
    case("train --smoothing 1000000000", ["train", sp.video_path, "--landmarks", sp.landmarks_path, "-o",
                                          tmp / "m2", "--smoothing", "1000000000"])
    huge = tmp / "huge-smoothing"
    shutil.copytree(model, huge)
    m = json.loads((huge / "manifest.json").read_text())
    m["smoothing"] = 1_000_000_000
    (huge / "manifest.json").write_text(json.dumps(m))
    case("synth with a model whose smoothing is 1e9", ["synth", huge, wav, "-o", tmp / "h.mp4"])
    bomb = tmp / "bomb"
    shutil.copytree(model, bomb)
    with zipfile.ZipFile(bomb / "arrays.npz", "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("chroma.npy", "w", force_zip64=True) as fh:
            fh.write(b"\x93NUMPY\x01\x00v\x00" + b"{'descr': '|i1', 'fortran_order': False, 'shape': (3000000000,), }"
                     .ljust(117) + b"\n")
            for _ in range(3 * 1024 // 16):
                fh.write(bytes(1 << 24))
    case(f"info on a tampered {(bomb / 'arrays.npz').stat().st_size / 1e6:.0f} MB arrays.npz (zip bomb)",
         ["info", bomb])
    case("synth with that model", ["synth", bomb, wav, "-o", tmp / "z.mp4"])
    for what, target in (("/dev/zero", "/dev/zero"), ("a FIFO", None)):
        proj = tmp / f"p-{what.strip('/').replace('/', '-')}.hfproj"
        if target is None:
            fifo = tmp / "fifo.json"
            os.mkfifo(fifo)
            target = str(fifo)
        doc = {"format": "hierface-project", "format_version": 1, "video": str(sp.video_path),
               "n_frames": sp.n_frames, "fps": 25.0, "image_size": [256, 256], "landmarks": target}
        proj.write_text(json.dumps(doc))
        case(f"train a project whose landmarks are {what}", ["train", proj, "-o", tmp / "m3"])

    # -- arrays of a model
    from hierface_core.files.model_file import load_model_files

    for label, name, fn in (("wrong shape (manifest updated)", "node.face.train_scale", lambda x: x[:-1]),
                            ("out-of-range index", "node.mouth.app.frame.triangles",
                             lambda x: np.where(np.arange(x.size).reshape(x.shape) == 0, 10_000, x))):
        bad = tmp / f"bad-{name}"
        shutil.copytree(model, bad)
        manifest, arrays = load_model_files(bad)
        arrays[name] = fn(arrays[name])
        np.savez(bad / "arrays.npz", **arrays)
        manifest["arrays"][name] = {"dtype": arrays[name].dtype.str, "shape": list(arrays[name].shape)}
        (bad / "manifest.json").write_text(json.dumps(manifest))
        case(f"synth with a model array of {label}", ["synth", bad, wav, "-o", tmp / "x.mp4"])
    edited = tmp / "edited"
    shutil.copytree(model, edited)
    m = json.loads((edited / "manifest.json").read_text())
    m["info"]["speech"] = "edited"
    del m["info"]["nodes"]["face"]["k"]
    (edited / "manifest.json").write_text(json.dumps(m))
    case("info on a manifest whose info was edited", ["info", edited])
    m["hierarchy"][1]["groups"] = ["no_such_group"]
    (edited / "manifest.json").write_text(json.dumps(m))
    case("synth with a bad hierarchy in the model", ["synth", edited, wav, "-o", tmp / "x.mp4"])

    # -- truncated and damaged inputs
    trunc = tmp / "trunc.wav"
    data = Path(clip.audio_path).read_bytes()
    trunc.write_bytes(data[: len(data) // 8])
    case("synth on a truncated WAV", ["synth", model, trunc, "-o", tmp / "t.mp4"])
    nan = tmp / "nan.wav"
    import soundfile as sf

    x = np.random.default_rng(0).normal(0, 0.1, 16000 * 2).astype(np.float32)
    x[20000] = np.nan
    sf.write(str(nan), x, 16000, subtype="FLOAT")
    case("synth on a float WAV holding NaN", ["synth", model, nan, "-o", tmp / "n.mp4"])
    x[20000] = np.inf
    sf.write(str(nan), x, 16000, subtype="FLOAT")
    case("synth on a float WAV holding inf", ["synth", model, nan, "-o", tmp / "n.mp4"])
    if (DATA / "cnn2" / "cnn2_train.mp4").exists():
        from hierface_core.files.ffmpeg import ffmpeg_exe

        mkv = tmp / "cnn2.mkv"
        subprocess.run([ffmpeg_exe(), "-v", "error", "-i", str(DATA / "cnn2" / "cnn2_train.mp4"), "-c", "copy",
                        str(mkv)], check=True)
        raw = bytearray(mkv.read_bytes())
        mid = len(raw) // 2
        raw[mid:mid + 4096] = os.urandom(4096)
        mkv.write_bytes(bytes(raw))
        case("train on a video with a corrupt middle (mkv)", ["train", mkv, "--landmarks",
                                                              DATA / "cnn2" / "cnn2_train.landmarks.json",
                                                              "-o", tmp / "m4"], timeout=300)
        doc = json.loads((DATA / "cnn2" / "cnn2_train.landmarks.json").read_text())
        for fr in doc["frames"][100:]:
            fr["points"] = None
        part = tmp / "part.json"
        part.write_text(json.dumps(doc))
        case("train with landmarks on 100 of 750 frames", ["train", DATA / "cnn2" / "cnn2_train.mp4",
                                                          "--landmarks", part, "-o", tmp / "m5"])

    # -- outputs
    case("synth -o an existing folder", ["synth", model, wav, "-o", tmp])
    case("synth -o /proc/x.mp4", ["synth", model, wav, "-o", "/proc/x.mp4"])
    ro = tmp / "ro"
    ro.mkdir()
    case("synth -o in a folder that is a file", ["synth", model, wav, "-o", wav / "x.mp4"])

    # -- landmark JSON
    base = landmark_doc()
    v256 = tmp / "v256.mp4"
    shutil.copy(sp.video_path, v256)

    def lm(name, text):
        p = tmp / f"lm-{len(rows)}.json"
        p.write_text(text)
        case(f"landmarks: {name}", ["train", sp.video_path, "--landmarks", p, "-o", tmp / "m6"])

    def edit(fn):
        d = json.loads(json.dumps(base))
        fn(d)
        return json.dumps(d)

    lm("a 5000-digit number", json.dumps(base).replace('"fps": 25', '"fps": ' + "9" * 5000))
    lm("nesting 5000 deep", '{"frames": ' + "[" * 5000 + "]" * 5000 + "}")
    lm("n_frames of the wrong type", edit(lambda d: d.update(n_frames="750")))
    lm("n_frames 1e9", edit(lambda d: d.update(n_frames=10**9)))
    lm("a frame index of the wrong type", edit(lambda d: d["frames"][1].update(frame="1")))
    lm("image_size of the wrong type", edit(lambda d: d.update(image_size="256x256")))
    lm("fps of the wrong type", edit(lambda d: d.update(fps="25")))
    lm("a null frame entry", edit(lambda d: d["frames"].__setitem__(1, None)))
    lm("frame -1", edit(lambda d: d["frames"][0].update(frame=-1)))
    lm("duplicate frame indices", edit(lambda d: d["frames"][1].update(frame=0)))
    lm("fps -3", edit(lambda d: d.update(fps=-3)))
    lm("fps NaN", json.dumps(base).replace('"fps": 25', '"fps": NaN'))
    lm("image_size [-5, 0]", edit(lambda d: d.update(image_size=[-5, 0])))
    lm("3 coordinates per point", edit(lambda d: d["frames"][0].update(points=[[1, 2, 3]] * 82)))
    lm('version "1" (a string)', edit(lambda d: d.update(version="1")))

    # -- projects
    from hierface_core.files.landmarks import write_landmarks_json
    from hierface_core.files.project import load_project, new_project, save_project
    from hierface_core.files.pts import read_landmarks

    proj = tmp / "proj" / "sample.hfproj"
    proj.parent.mkdir()
    p = new_project(sp.video_path).with_landmarks(read_landmarks(sp.landmarks_path))
    save_project(proj, p)
    d = json.loads(proj.read_text())
    d["view"] = {"frame": "x"}
    crafted = proj.with_name("crafted.hfproj")
    crafted.write_text(json.dumps(d))
    try:
        load_project(crafted)
        rows.append(("open a project with view.frame \"x\" (the GUI's open)", 0, "opened", "", ""))
    except Exception as exc:  # noqa: BLE001
        rows.append(("open a project with view.frame \"x\" (the GUI's open)", type(exc).__name__, str(exc)[:200],
                     "", ""))
    other_lm = proj.with_name("other.landmarks.json")
    seq = read_landmarks(sp.landmarks_path)
    import dataclasses

    half = seq.points.copy()
    half[300:] = np.nan
    write_landmarks_json(other_lm, dataclasses.replace(seq, points=half, states=tuple(
        "confirmed" if i < 300 else "empty" for i in range(seq.n_frames))))
    d = json.loads(proj.read_text())
    d["landmarks"] = other_lm.name
    proj.write_text(json.dumps(d))
    case("train PROJECT whose \"landmarks\" names another file (300 frames)", ["train", proj, "-o", tmp / "m7",
                                                                                "--partial", "--k-max", "10",
                                                                                "--background-frames", "0"])

    # -- options
    for opt in (["--k-step", "0"], ["--starts", "0"], ["--variance", "1.5"]):
        case(f"train {' '.join(opt)}", ["train", sp.video_path, "--landmarks", sp.landmarks_path, "-o", tmp / "m8",
                                        *opt])
    for opt in (["--size", "0"], ["--smoothing", "-1"], ["--frames", "-1:5"]):
        case(f"synth {' '.join(opt)}", ["synth", model, wav, "-o", tmp / "o.mp4", *opt])

    print("| input | exit | what the user reads | s | their files |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(str(v) for v in r) + " |")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
