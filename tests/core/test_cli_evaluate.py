"""``hierface evaluate`` through the real command line: the three kinds of report, cross-validation with
option sets, refusals before any work, and Ctrl-C leaving no half report."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hierface_core import cli
from hierface_core.files.store import TMP_PREFIX

REPO = Path(__file__).resolve().parents[2]


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("hierface: error:")]
    assert len(lines) == 1, err
    return lines[0]


def test_evaluate_a_clip_writes_the_report(trained_sample, sample_test_clip, tmp_path, capsys):
    out = tmp_path / "report"
    code, stdout, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.video_path, "--landmarks",
                             sample_test_clip.landmarks_path, "-o", out)
    assert code == 0, err
    doc = json.loads((out / "report.json").read_text())
    assert doc["kind"] == "video" and doc["written_by"].startswith("hierface")
    r = doc["methods"]["hierface"]["r_open"]
    assert f"r_open {r:.3f}" in stdout and "ridge" in stdout and f"wrote {out}" in stdout
    assert "render:" in err and "reference:" in err               # progress by stage on stderr
    assert "warning" not in err                                   # the speaker's own face: no word of another
    md = (out / "report.md").read_text()
    assert "| **hierface** |" in md and "seam step" in md
    for name in doc["plots"]:
        assert (out / name).stat().st_size > 1000
    # running again replaces its own report
    code, _, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.video_path, "--landmarks",
                        sample_test_clip.landmarks_path, "-o", out, "--no-render", "--frames", "5:40")
    assert code == 0, err
    doc = json.loads((out / "report.json").read_text())
    assert doc["input"]["frames"] == [5, 40] and "contact_sheet.png" not in os.listdir(out)


def test_another_persons_face_scored_as_the_speakers_own_is_warned_of(trained_sample, sample_test_clip, tmp_path,
                                                                       capsys):
    """Scoring another person's clip without --other-speaker printed lip errors across faces with no word."""
    from hierface_core.files.landmarks import write_landmarks_json
    from hierface_core.files.pts import read_landmarks

    seq = read_landmarks(sample_test_clip.landmarks_path)
    wide = seq.points.copy()
    wide[..., 0] = wide[..., 0].mean() + 1.3 * (wide[..., 0] - wide[..., 0].mean())   # a wider face
    other = tmp_path / "other.json"
    write_landmarks_json(other, dataclasses.replace(seq, points=wide))
    code, _, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.video_path, "--landmarks", other,
                        "--no-render", "--frames", "0:40", "-o", tmp_path / "r")
    assert code == 0, err
    warned = [line for line in err.splitlines() if line.startswith("warning: the clip's face does not fit")]
    assert len(warned) == 1 and "--other-speaker" in warned[0]
    assert any("--other-speaker" in n for n in json.loads((tmp_path / "r" / "report.json").read_text())["notes"])


def test_evaluate_sound_alone_and_another_speaker(trained_sample, sample_test_clip, tmp_path, capsys):
    code, stdout, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.audio_path, "-o",
                             tmp_path / "a", "--no-render")
    assert code == 0, err
    assert json.loads((tmp_path / "a" / "report.json").read_text())["kind"] == "audio"
    assert "opening amplitude against the training speaker's" in stdout and "speech distance" in stdout
    code, stdout, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.video_path, "--landmarks",
                             sample_test_clip.landmarks_path, "--other-speaker", "-o", tmp_path / "o", "--no-render")
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "report.json").read_text())
    assert doc["kind"] == "other-speaker" and "lip_error" not in doc["methods"]["hierface"]


def test_cross_validation_with_option_sets(cv_report):
    """``evaluate --cv 2 --seeds 0 --no-render --smoothing 3 --compare "soft: --choice soft" --compare
    "rough: --smoothing 1"`` (the session's cv_report)."""
    out, code, stdout, err = cv_report
    assert code == 0, err
    assert "Traceback" not in stdout + err
    doc = json.loads((out / "report.json").read_text())
    assert doc["option_sets"] == ["default", "soft", "rough"]
    assert doc["configs"]["default"]["smoothing"] == 3 and doc["configs"]["soft"]["smoothing"] == 3
    assert doc["configs"]["soft"]["clusters"]["choice"] == "soft" and doc["configs"]["rough"]["smoothing"] == 1
    assert doc["figures"]["models_trained"] == 6 and doc["seeds"] == [0]
    assert "cross-validation: 600/600" in err and "rough, seed 0" in err
    for row in ("default", "soft", "rough", "ridge", "nearest frame", "loudness"):
        assert row in stdout
    assert {"folds.png", "opening.png"} <= set(os.listdir(out))


def test_cross_validation_of_a_project(small_speaker, tmp_path, capsys):
    from hierface_core.files.project import new_project, save_project
    from hierface_core.files.pts import read_landmarks

    proj = tmp_path / "p.hfproj"
    project = new_project(small_speaker.video_path).with_landmarks(read_landmarks(small_speaker.landmarks_path))
    save_project(proj, project)
    code, _, err = _run(capsys, "evaluate", "--cv", "2", proj, "--seeds", "0", "--no-render", "-o", tmp_path / "r")
    assert code == 0, err
    code, _, err = _run(capsys, "evaluate", "--cv", "2", proj, "--landmarks", small_speaker.landmarks_path,
                        "--seeds", "0", "-o", tmp_path / "r2")
    assert code == 2 and "drop --landmarks" in _error(err)


@pytest.mark.parametrize("argv, says", [
    (["--cv", "2", "MODEL", "CLIP"], "one video or project"),
    (["MODEL", "CLIP", "--compare", "a: --choice soft"], "--compare and --seeds are for --cv"),
    (["MODEL", "CLIP", "--seeds", "0,1"], "--compare and --seeds are for --cv"),
    (["MODEL", "CLIP", "--variance", "0.9"], "training option"),
    (["MODEL"], "MODEL INPUT"),
    (["--cv", "2", "VIDEO", "--compare", "no colon here"], "NAME: OPTIONS"),
    (["--cv", "2", "VIDEO", "--compare", "x: --frobnicate 3"], "unknown option"),
    (["--cv", "2", "VIDEO", "--compare", "x: --choice maybe"], "--compare x"),
    (["--cv", "2", "VIDEO", "--compare", "default: --choice soft"], "twice"),
    # names are a namespace: a baseline's or the truth's name merged rows or replaced the curve the plots draw;
    # a name with an escape code reached the terminal and report.md; an ambiguous prefix printed a whole usage
    (["--cv", "2", "VIDEO", "--compare", "ridge: --choice soft"], "'ridge' is taken by a row or a curve"),
    (["--cv", "2", "VIDEO", "--compare", "person: --choice soft"], "'person' is taken"),
    (["--cv", "2", "VIDEO", "--compare", "a\x1b[31mb: --choice soft"], "'a\\x1b[31mb' is not a plain name"),
    (["--cv", "2", "VIDEO", "--compare", "x" * 81 + ": --choice soft"], "is not a plain name"),
    (["--cv", "2", "VIDEO", "--compare", "x: --k 5"], "--compare x: ambiguous option: --k could match"),
    (["--cv", "2", "VIDEO", "--other-speaker"], "not with --cv"),
    (["MODEL", "SOUND", "--other-speaker"], "need the clip's landmarks"),
])
def test_refusals_before_any_work(argv, says, trained_sample, sample_speaker, sample_test_clip, tmp_path, capsys,
                                  monkeypatch):
    from hierface_core import progress
    from hierface_core.evaluation import evaluate

    def work_started(*args, **kwargs):
        raise AssertionError("the evaluation's work started before the refusal")

    for name in ("cross_validate", "evaluate_audio", "evaluate_video"):
        monkeypatch.setattr(evaluate, name, work_started)
    monkeypatch.setattr(progress, "run", work_started)
    sub = {"MODEL": trained_sample, "CLIP": sample_test_clip.video_path, "VIDEO": sample_speaker.video_path,
           "SOUND": sample_test_clip.audio_path}
    argv = [str(sub.get(a, a)) for a in argv]
    if "--cv" in argv and "--landmarks" not in argv:
        argv += ["--landmarks", str(sample_speaker.landmarks_path)]
    code, _, err = _run(capsys, "evaluate", *argv, "-o", tmp_path / "r")
    assert code == 2 and says in _error(err)
    assert "\x1b" not in err and "usage:" not in err
    assert not (tmp_path / "r").exists()


def test_bad_seeds_are_a_usage_error(sample_speaker, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["evaluate", "--cv", "2", str(sample_speaker.video_path), "--seeds", "a,b", "-o", str(tmp_path)])
    assert e.value.code == 2 and "seeds" in capsys.readouterr().err


def test_never_writes_over_what_it_did_not_make(trained_sample, sample_test_clip, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    code, _, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.audio_path, "-o", mine)
    assert code == 2 and "not a hierface report" in _error(err)
    assert os.listdir(mine) == ["thesis.tex"]
    code, _, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.audio_path, "-o", trained_sample)
    assert code == 2 and "never writes over its inputs" in _error(err)
    afile = tmp_path / "notes.txt"
    afile.write_text("x")
    code, _, err = _run(capsys, "evaluate", trained_sample, sample_test_clip.audio_path, "-o", afile)
    assert code == 2 and "not a folder" in _error(err) and afile.read_text() == "x"


def test_ctrl_c_leaves_no_half_report(small_speaker, tmp_path):
    out = tmp_path / "cv"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "hierface_core.cli", "evaluate", "--cv", "5",
                             str(small_speaker.video_path), "--landmarks", str(small_speaker.landmarks_path),
                             "--seeds", "0,1,2", "-o", str(out)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            # as from a terminal: a test run started in the background ignores SIGINT (POSIX
                            # shells do that to background jobs), and the child would inherit it
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    got, t = b"", time.monotonic()
    # the first report of work done (the reports are thinned to one every few seconds: which fold it names
    # depends on the machine's speed): mid-run, with 15 models to go through
    while not re.search(rb"cross-validation: [1-9][0-9]*/[0-9]+", got):
        assert proc.poll() is None and time.monotonic() - t < 120, got.decode(errors="replace")
        if sel.select(0.2):
            got += os.read(proc.stderr.fileno(), 65536)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"nothing was written" in err and b"Traceback" not in err
    assert list(tmp_path.iterdir()) == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(TMP_PREFIX)]
