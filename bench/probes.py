"""The probes of the annotation-safety review (outputs, hangs, damaged files), run on two checkouts side by side.

Builds, with this checkout's hierface, a sample-speaker project, model, report and damaged copies in a temporary
folder; then runs each probe through ``python -m hierface_core.cli`` (or a short Python snippet for a reader with
no command) with ``--before DIR`` and ``--after DIR`` as the code (``git worktree add DIR COMMIT``), each in a
fresh copy of the files, with a 60 s limit (a hang shows as TIMEOUT). Prints a Markdown table: the probe, what
each checkout did (exit code, the first error or warning line, whether the user's files were kept), and the test
that covers it.

    .venv/bin/python bench/probes.py --before /tmp/old --after .
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 60


def digest(path: Path) -> str | None:
    if not (path.exists() or path.is_symlink()):
        return None
    h = hashlib.sha256()
    if path.is_symlink():
        h.update(os.readlink(path).encode())
    for p in sorted(path.rglob("*")) if path.is_dir() else [path]:
        if p.is_file():
            h.update(str(p.relative_to(path) if path.is_dir() else p.name).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".hierface-tmp-*"))


@dataclass
class Probe:
    name: str
    argv: Callable[[Path], list]              # the command line (or ["python", CODE]) in the probe's folder
    keep: Callable[[Path], list[Path]] = lambda d: []   # the user's files that must stay as they are
    test: str = ""
    expect: str = ""                          # what a later line of stdout or stderr must hold (a warning)
    mode: str = field(default="cli")          # "cli" or "python"


def run(code: Path, probe: Probe, folder: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(code), "PYTHONDONTWRITEBYTECODE": "1", "QT_QPA_PLATFORM": "offscreen"}
    argv = [str(a) for a in probe.argv(folder)]      # (which may set the scene: a link, a mode)
    keep = probe.keep(folder)
    before = {p: digest(p) for p in keep}
    cmd = [sys.executable, "-c", argv[0]] if probe.mode == "python" else [sys.executable, "-m", "hierface_core.cli",
                                                                         *argv]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=folder)
    except subprocess.TimeoutExpired:
        return "TIMEOUT (hangs)"
    err = p.stderr
    if "Traceback" in err and probe.mode == "cli":
        text = "traceback: " + err.strip().splitlines()[-1]
    elif probe.mode == "python":
        text = (p.stdout.strip().splitlines() or [""])[-1]
        if "Traceback" in err:
            text = "raised " + err.strip().splitlines()[-1]
    else:
        lines = [ln for ln in err.splitlines() if ln.startswith(("hierface", "warning:", "usage:"))]
        errs = [ln for ln in lines if "error:" in ln]
        text = (errs or [ln for ln in lines if ln.startswith("warning:")] or lines or [""])[0]
        if probe.expect:
            text += "; " + ("said: " + probe.expect if probe.expect in err + p.stdout else "no word of it")
    changed = [p.name for p in keep if digest(p) != before[p]]
    left = leftovers(folder)
    state = (f"; REPLACED {', '.join(changed)}" if changed else "") + (f"; LEFT {left[0]}" if left else "")
    shown = text.replace("|", "/").replace("\n", " ") or ("(done, no message)" if p.returncode == 0 else "")
    if len(shown) > 150:
        shown = shown[:147] + "..."
    return f"{p.returncode if probe.mode == 'cli' else ''} {shown}{state}".strip()


def _copy(src: str, dst: str) -> None:
    """copy2, but a FIFO is made anew (opening one to copy it would wait for a writer)."""
    import stat

    if stat.S_ISFIFO(os.stat(src, follow_symlinks=False).st_mode):
        os.mkfifo(dst)
    else:
        shutil.copy2(src, dst)


def build(base: Path) -> dict:
    """The files every probe copies: project, model, report, clip, and their damaged copies."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hierface_core import cli
    from hierface_core.files.project import new_project, save_project
    from hierface_core.files.pts import read_landmarks
    from hierface_core.sample.speaker import TEST_SENTENCE, make_sample_clip, make_sample_speaker

    sp = make_sample_speaker(base / "sample")
    clip = make_sample_clip(TEST_SENTENCE, base / "clip")
    from hierface_core.sample.speaker import TRAINING_SENTENCES

    small = make_sample_speaker(base / "small", sentences=TRAINING_SENTENCES[:3], size=(128, 128))
    assert cli.main(["train", str(sp.video_path), "--landmarks", str(sp.landmarks_path), "-o", str(base / "model"),
                     "--frames", "0:200", "--background-frames", "200"]) == 0
    save_project(base / "talk.hfproj", new_project(sp.video_path).with_landmarks(read_landmarks(sp.landmarks_path)))
    assert cli.main(["evaluate", str(base / "model"), str(clip.video_path), "--landmarks", str(clip.landmarks_path),
                     "--no-render", "-o", str(base / "report")]) == 0
    shutil.copytree(base / "report", base / "report-png")
    (base / "report-png" / "holiday.png").write_bytes(b"\x89PNG\r\n\x1a\n a user's picture")
    shutil.copytree(base / "model", base / "model-ro")
    os.mkfifo(base / "fifo.mp4")

    def edited(name: str, edit) -> None:
        shutil.copytree(base / "model", base / name)
        doc = json.loads((base / name / "manifest.json").read_text())
        edit(doc)
        (base / name / "manifest.json").write_text(json.dumps(doc))

    edited("m-interp", lambda d: d.__setitem__("interpolation", []))
    edited("m-margin", lambda d: d["hierarchy"][1].__setitem__("margin", 10 ** 400))
    edited("m-config", lambda d: d["info"].__setitem__("config", 5))
    edited("m-frames", lambda d: d["info"].__setitem__("frames", "x"))
    edited("m-taper", lambda d: d["info"]["config"].setdefault("kernel", {}).__setitem__("taper", float("nan")))
    edited("m-fps", lambda d: d.__setitem__("fps", 1000))
    edited("m-mfccfps", lambda d: d["mfcc"].__setitem__("fps", 1000))
    edited("m-c0", lambda d: d["mfcc"].__setitem__("c0", not d["mfcc"].get("c0", False)))
    edited("m-nan-info", lambda d: d["info"].__setitem__("seconds", float("nan")))
    shutil.copytree(base / "model", base / "m-longbg")
    shutil.copy(sp.video_path, base / "m-longbg" / "background.mp4")     # 883 frames, 200 poses
    shutil.copytree(base / "model", base / "m-fifobg")
    (base / "m-fifobg" / "background.mp4").unlink()
    os.mkfifo(base / "m-fifobg" / "background.mp4")
    root = ["jaw", "brow_left", "brow_right", "eye_left", "eye_right", "nose", "lip_outer", "lip_inner"]
    (base / "h-null.json").write_text(json.dumps([
        {"name": "face", "groups": root, "parent": None, "margin": 0.1},
        {"name": "other", "groups": ["lip_outer"], "parent": None, "margin": 0.1}]))
    (base / "h-huge.json").write_text('[{"name": "face", "groups": ' + json.dumps(root) + ', '
                                      '"parent": null, "margin": 1' + "0" * 400 + "}]")
    (base / "h-path.json").write_text(json.dumps([
        {"name": "face", "groups": root, "parent": None, "margin": 0.1},
        {"name": "../x", "groups": ["lip_outer"], "parent": "face", "margin": 0.1}]))
    rep = json.loads((base / "report" / "report.json").read_text())
    rep["series"]["opening"]["hierface"][3] = float("nan")
    shutil.copytree(base / "report", base / "report-nan")
    (base / "report-nan" / "report.json").write_text(json.dumps(rep))
    rep = json.loads((base / "report" / "report.json").read_text())
    rep["series"]["opening"]["ridge"] = rep["series"]["opening"]["ridge"][:5]
    shutil.copytree(base / "report", base / "report-short")
    (base / "report-short" / "report.json").write_text(json.dumps(rep))
    wide = read_landmarks(clip.landmarks_path)
    pts = wide.points.copy()
    pts[..., 0] = np.nanmean(pts[..., 0]) + 1.3 * (pts[..., 0] - np.nanmean(pts[..., 0]))
    from dataclasses import replace

    from hierface_core.files.landmarks import write_landmarks_json

    write_landmarks_json(base / "wide.landmarks.json", replace(wide, points=pts))
    return {"video": sp.video_path.relative_to(base), "lm": sp.landmarks_path.relative_to(base),
            "clip": clip.video_path.relative_to(base), "clip_lm": clip.landmarks_path.relative_to(base),
            "wav": clip.audio_path.relative_to(base), "side": Path("talk.landmarks.json"),
            "small": small.video_path.relative_to(base), "small_lm": small.landmarks_path.relative_to(base),
            "long_wav": sp.audio_path.relative_to(base)}


def probes(f: dict) -> list[Probe]:
    v, lm, clip, clip_lm, wav, side = (f[k] for k in ("video", "lm", "clip", "clip_lm", "wav", "side"))
    proj = Path("talk.hfproj")
    synth = ["synth", "model", wav]
    show_report = ("from hierface_core.evaluation.report import read_report, report_plots\n"
                   "from hierface_core.evaluation.report_text import report_markdown\n"
                   "import json, sys\n"
                   "try:\n    d = read_report(sys.argv[1] if len(sys.argv) > 1 else '{}').data\n"
                   "except Exception as e:\n    print('refused:', type(e).__name__, str(e)[:110]); raise SystemExit\n"
                   "report_markdown(d); report_plots(d); json.dumps(d, allow_nan=False); print('read and used')\n")
    cv = ["evaluate", "--cv", "2", f["small"], "--landmarks", f["small_lm"], "--seeds", "0", "--no-render",
          "--k-max", "10", "--starts", "1", "-o", "cv"]
    t_out = "tests/core/test_outputs.py::test_no_command_writes_over_a_users_project_or_its_landmarks"
    return [
        Probe("synth --landmarks-out the project's landmarks", lambda d: [*synth, "-o", "o.mp4",
              "--landmarks-out", side], lambda d: [d / side], t_out),
        Probe("synth -o the project file", lambda d: [*synth, "-o", proj], lambda d: [d / proj], t_out),
        Probe("synth --params-out the project file", lambda d: [*synth, "-o", "o.mp4", "--params-out", proj],
              lambda d: [d / proj], t_out),
        Probe("annotate -o the project file", lambda d: ["annotate", v, "--landmarks", lm, "-o", proj],
              lambda d: [d / proj], t_out),
        Probe("synth -o report/report.json", lambda d: [*synth, "-o", "report/report.json"],
              lambda d: [d / "report"], t_out),
        Probe("evaluate -o a report folder holding a user's PNG", lambda d: ["evaluate", "model", clip,
              "--landmarks", clip_lm, "--no-render", "-o", "report-png"], lambda d: [d / "report-png"], t_out),
        Probe("train -o a read-only (0555) model folder", lambda d: (os.chmod(d / "model-ro", 0o555), [
              "train", v, "--landmarks", lm, "--frames", "0:100", "-o", "model-ro"])[1],
              lambda d: [d / "model-ro"], "tests/core/test_safety.py::test_a_link_or_a_write_protected_output_is_"
              "refused_before_any_work"),
        Probe("train -o a symlink to a model", lambda d: ((d / "link").symlink_to("model"), [
              "train", v, "--landmarks", lm, "--frames", "0:100", "-o", "link"])[1],
              lambda d: [d / "link", d / "model"], "test_safety.py (the same test)"),
        Probe("train on a FIFO as the video", lambda d: ["train", "fifo.mp4", "--landmarks", lm, "-o", "m"],
              test="tests/core/test_safety.py::test_a_fifo_as_the_video_or_the_background_is_refused_without_"
                   "opening_it"),
        Probe("synth --background loop, the model's background.mp4 a FIFO", lambda d: [
              "synth", "m-fifobg", wav, "-o", "o.mp4", "--background", "loop", "--frames", "0:3"],
              test="test_safety.py (the same test)"),
        Probe("--hierarchy with a second node whose parent is null", lambda d: [
              "train", v, "--landmarks", lm, "--hierarchy", "h-null.json", "-o", "m"],
              test="tests/core/appearance/test_hierarchy.py::test_a_damaged_hierarchy_file_is_one_config_error"),
        Probe("--hierarchy with a 401-digit margin", lambda d: [
              "train", v, "--landmarks", lm, "--hierarchy", "h-huge.json", "-o", "m"], test="the same test"),
        Probe("--hierarchy with a node named ../x", lambda d: [
              "train", v, "--landmarks", lm, "--frames", "0:60", "--hierarchy", "h-path.json", "-o", "m"],
              test="the same test"),
        Probe('manifest "interpolation": []', lambda d: ["synth", "m-interp", wav, "-o", "o.mp4", "--frames",
              "0:3"], test="tests/core/test_safety.py::test_a_named_setting_that_is_no_name_is_one_line"),
        Probe("manifest hierarchy[1].margin = 10^400: info", lambda d: ["info", "m-margin"],
              test="tests/fuzz/test_fuzz_model.py::test_mutated_manifest_values"),
        Probe('manifest info.config = 5: info', lambda d: ["info", "m-config"],
              test="tests/core/speech_appearance (test_info_sections_of_another_type_are_left_out)"),
        Probe('manifest info.frames = "x": info', lambda d: ["info", "m-frames"], test="the same test"),
        Probe("manifest info.config.kernel.taper = NaN: evaluate", lambda d: [
              "evaluate", "m-taper", clip, "--landmarks", clip_lm, "--no-render", "-o", "r"],
              test="tests/app/test_training_report.py::test_a_project_beside_a_damaged_report_and_an_edited_model_"
                   "record_opens; test_fuzz_model (the record is strict JSON)"),
        Probe('manifest "fps": 1000', lambda d: ["synth", "m-fps", wav, "-o", "o.mp4", "--frames", "0:3"],
              test="tests/core/speech_appearance (test_a_manifest_whose_fields_disagree_is_one_line)"),
        Probe('manifest "mfcc.fps": 1000', lambda d: ["synth", "m-mfccfps", wav, "-o", "o.mp4", "--frames", "0:3"],
              test="the same test"),
        Probe('manifest "mfcc.c0" flipped', lambda d: ["synth", "m-c0", wav, "-o", "o.mp4", "--frames", "0:3"],
              test="the same test"),
        Probe("background.mp4 of 883 frames, 200 poses, 36 s of sound", lambda d: [
              "synth", "m-longbg", f["long_wav"], "-o", "o.mp4", "--background", "loop", "--size", "64"],
              test="tests/core/test_safety.py::test_a_background_video_longer_than_the_poses_is_cut_to_them"),
        Probe("a report with NaN in a series: read and used", lambda d: [show_report.format("report-nan")],
              mode="python", test="tests/fuzz/test_fuzz_report.py (3 tests)"),
        Probe("a report whose ridge curve is short: read and used", lambda d: [show_report.format("report-short")],
              mode="python", test="the same tests"),
        Probe('--cv --compare "ridge: --choice soft"', lambda d: [*cv, "--compare", "ridge: --choice soft"],
              test="tests/core/test_cli_evaluate.py::test_refusals_before_any_work"),
        Probe('--cv --compare "person: --choice soft"', lambda d: [*cv, "--compare", "person: --choice soft"],
              test="the same test"),
        Probe("--cv --compare with an escape code in the name", lambda d: [*cv, "--compare",
              "a\x1b[31mred: --choice soft"], test="the same test"),
        Probe('--cv --compare "x: --k 5" (an ambiguous prefix)', lambda d: [*cv, "--compare", "x: --k 5"],
              test="the same test"),
        Probe("evaluate another face without --other-speaker", lambda d: [
              "evaluate", "model", clip, "--landmarks", "wide.landmarks.json", "--no-render", "-o", "r"],
              expect="--other-speaker", test="tests/core/test_cli_evaluate.py::test_another_persons_face_scored_as_"
              "the_speakers_own_is_warned_of"),
        Probe("info --json of a model whose record holds NaN", lambda d: [
              "import json, subprocess, sys\n"
              "out = subprocess.run([sys.executable, '-m', 'hierface_core.cli', 'info', '--json', 'm-nan-info'], "
              "capture_output=True, text=True).stdout\n"
              "try:\n    json.loads(out, parse_constant=lambda c: 1 / 0); print('strict JSON')\n"
              "except ZeroDivisionError:\n    print('prints NaN: not JSON')\n"], mode="python",
              test="tests/core/test_cli.py::test_info_json_is_strict_json_and_a_closed_pipe_ends_it_quietly"),
        Probe("hierface info | a reader that has gone", lambda d: [
              "import subprocess, sys\n"
              "p = subprocess.Popen([sys.executable, '-m', 'hierface_core.cli', 'info', 'model'], "
              "stdout=subprocess.PIPE, stderr=subprocess.PIPE)\n"
              "p.stdout.close(); err = p.stderr.read().decode(); p.wait()\n"
              "print(f'exit {p.returncode}', (err.strip().splitlines() or ['quiet'])[-1][:100])\n"],
              mode="python", test="the same test"),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, default=ROOT)
    ap.add_argument("-k", default="", help="only the probes whose name holds this text")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="hierface-probes-"))
    try:
        base = work / "base"
        base.mkdir()
        files = build(base)
        print(f"before: {args.before.resolve()}  after: {args.after.resolve()}\n")
        print("| probe | before | after | test |")
        print("|---|---|---|---|")
        for i, probe in enumerate(p for p in probes(files) if args.k in p.name):
            cells = []
            for code in (args.before, args.after):
                folder = work / f"p{i}"
                shutil.copytree(base, folder, symlinks=True, copy_function=_copy)
                try:
                    cells.append(run(code.resolve(), probe, folder))
                finally:
                    for p in [folder, *folder.rglob("*")]:
                        if p.is_dir() and not p.is_symlink():
                            os.chmod(p, 0o755)
                    shutil.rmtree(folder, ignore_errors=True)
            print(f"| {probe.name} | {cells[0]} | {cells[1]} | {probe.test} |", flush=True)
    finally:
        for p in work.rglob("*"):
            if p.is_dir() and not p.is_symlink():
                os.chmod(p, 0o755)
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
