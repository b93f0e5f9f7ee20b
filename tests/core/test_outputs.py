"""What a command may replace (docs/adr/0008): only an output of its own kind that a hierface command wrote and
nobody has edited since. A project, the landmarks saved with it, the editor's export and anything edited are the
user's work: never an output path.

Every kind of file and folder hierface makes (and a user's file of each kind) against every kind of output, then
each writer of the command line refusing the paths of a user's project for real.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import soundfile as sf

from hierface_core import cli
from hierface_core.errors import OutputError
from hierface_core.evaluation.plots import encode_png
from hierface_core.files.landmarks import write_landmarks_json
from hierface_core.files.outputs import EDITOR_EXPORT, OUTPUT_KINDS, WRITTEN_BY, check_outputs, existing_output
from hierface_core.files.project import new_project, project_landmarks_path, save_project
from hierface_core.files.pts import read_landmarks


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _tree(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def made(trained_sample, small_speaker, sample_test_clip, tmp_path_factory):
    """One of every kind of file and folder hierface makes, edited copies, and a user's file of each kind:
    name -> (path, the kind of output it is, or None where it is nobody's output to replace)."""
    d = tmp_path_factory.mktemp("made")
    code = cli.main(["synth", str(trained_sample), str(sample_test_clip.audio_path), "-o", str(d / "synth.mp4"),
                     "--landmarks-out", str(d / "synth.landmarks.json"), "--params-out", str(d / "synth.csv"),
                     "--frames", "0:5", "--size", "64"])
    assert code == 0
    code = cli.main(["evaluate", str(trained_sample), str(sample_test_clip.audio_path), "-o", str(d / "report")])
    assert code == 0
    model = shutil.copytree(trained_sample, d / "model")
    project = new_project(small_speaker.video_path).with_landmarks(read_landmarks(small_speaker.landmarks_path))
    save_project(d / "talk.hfproj", project)
    with sf.SoundFile(str(d / "take.wav"), "w", 16000, 1, "PCM_16") as f:      # as the Record dialog writes
        f.software = WRITTEN_BY
        f.write(np.zeros(1600, np.float32))
    write_landmarks_json(d / "export.landmarks.json", read_landmarks(small_speaker.landmarks_path),
                         output_of=EDITOR_EXPORT)                                           # as the editor exports
    write_landmarks_json(d / "old-export.landmarks.json", read_landmarks(small_speaker.landmarks_path))
    (d / "mode.png").write_bytes(encode_png(np.zeros((8, 8, 3), np.uint8)))              # as the Modes view exports
    (d / "users.png").write_bytes(cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    # edited since a command wrote them
    doc = json.loads((d / "synth.landmarks.json").read_text())
    doc["frames"][2]["points"][0][0] += 1.0
    (d / "edited.landmarks.json").write_text(json.dumps(doc, separators=(",", ":")))
    report_png = shutil.copytree(d / "report", d / "report-with-a-png")
    (report_png / "holiday.png").write_bytes(b"\x89PNG\r\n\x1a\n a user's picture")
    model_note = shutil.copytree(model, d / "model-with-a-note")
    (model_note / "notes.txt").write_text("my notes")
    (d / "users.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42 someone else's video")
    (d / "users.csv").write_text("a,b\n1,2\n")
    (d / "users.json").write_text('{"points": []}')
    (d / "users.wav").write_bytes((d / "take.wav").read_bytes().replace(WRITTEN_BY.encode(), b"x" * len(WRITTEN_BY)))
    (d / "users-folder").mkdir()
    (d / "users-folder" / "thesis.tex").write_text("years of work")
    return {
        "video": (d / "synth.mp4", "video"),
        "command landmarks": (d / "synth.landmarks.json", "landmarks"),
        "parameters": (d / "synth.csv", "params"),
        "recording": (d / "take.wav", "recording"),
        "model": (model, "model"),
        "report": (d / "report", "report"),
        "project": (d / "talk.hfproj", None),
        "project's landmarks": (project_landmarks_path(d / "talk.hfproj"), None),
        "editor's export": (d / "export.landmarks.json", "export"),
        "editor's export written before the seal": (d / "old-export.landmarks.json", None),
        "image": (d / "mode.png", "image"),
        "user's PNG": (d / "users.png", None),
        "plot inside a report": (d / "report" / sorted((d / "report").glob("*.png"))[0].name, None),
        "reference landmarks": (Path(small_speaker.landmarks_path), None),
        "edited landmarks": (d / "edited.landmarks.json", None),
        "report.json inside a report": (d / "report" / "report.json", None),
        "report with a user's PNG": (report_png, None),
        "model with a user's note": (model_note, None),
        "user's video": (d / "users.mp4", None),
        "user's CSV": (d / "users.csv", None),
        "user's JSON": (d / "users.json", None),
        "user's WAV": (d / "users.wav", None),
        "user's folder": (d / "users-folder", None),
    }


def test_every_output_kind_against_every_kind_of_file(made, tmp_path):
    """The cross product: only an unedited output of the same kind is replaced; an empty folder receives a model
    or a report."""
    refused, allowed = [], []
    for name, (path, its_kind) in made.items():
        assert existing_output(path)[0] == its_kind, (name, existing_output(path))
        for kind in OUTPUT_KINDS:
            before = _tree(path)
            try:
                check_outputs({"-o": (path, kind)}, {})
            except OutputError as exc:
                refused.append((name, kind))
                assert str(path) in str(exc) and "\n" not in str(exc)
            else:
                allowed.append((name, kind))
            assert _tree(path) == before
    assert sorted(allowed) == sorted((name, kind) for name, (_, kind) in made.items() if kind is not None)
    assert len(refused) == len(made) * len(OUTPUT_KINDS) - len(allowed)
    empty = tmp_path / "empty"
    empty.mkdir()
    for kind in OUTPUT_KINDS:
        if kind in ("model", "report"):
            check_outputs({"-o": (empty, kind)}, {})
        else:
            with pytest.raises(OutputError, match="is a folder"):
                check_outputs({"-o": (empty, kind)}, {})


def test_the_words_say_what_is_there(made):
    what = {name: existing_output(path)[1] for name, (path, _) in made.items()}
    assert what["project"] == "a hierface project, the user's work"
    assert "the user's work" in what["project's landmarks"] and "the user's work" in what["editor's export"]
    assert what["edited landmarks"] == "landmarks hierface synth wrote, edited since"
    assert what["command landmarks"] == "landmarks hierface synth wrote"


def test_no_command_writes_over_a_users_project_or_its_landmarks(made, trained_sample, sample_test_clip,
                                                                 small_speaker, tmp_path, capsys):
    """The probes that replaced a user's work: each writer of the command line aimed at a project, its
    landmarks, the editor's export and a report's own file is refused before any work, and leaves them as
    they were."""
    project, _ = made["project"]
    side, _ = made["project's landmarks"]
    export, _ = made["editor's export"]
    inside_report = made["report.json inside a report"][0]
    audio = sample_test_clip.audio_path
    model = trained_sample
    probes = [
        ("synth", model, audio, "-o", tmp_path / "o.mp4", "--landmarks-out", side),
        ("synth", model, audio, "-o", tmp_path / "o.mp4", "--landmarks-out", export),
        ("synth", model, audio, "-o", project),
        ("synth", model, audio, "-o", tmp_path / "o.mp4", "--params-out", project),
        ("synth", model, audio, "-o", inside_report),
        ("annotate", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path, "-o", project),
        ("annotate", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path, "-o", side),
        ("evaluate", model, audio, "-o", made["report with a user's PNG"][0]),
        ("train", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path, "-o",
         made["model with a user's note"][0]),
    ]
    before = {name: _tree(path) for name, (path, _) in made.items()}
    for argv in probes:
        code, _, err = _run(capsys, *argv)
        assert code == 2 and "hierface replaces only" in err, (argv, err)
    assert {name: _tree(path) for name, (path, _) in made.items()} == before
    assert not (tmp_path / "o.mp4").exists()


def test_a_command_replaces_its_own_unedited_output(made, trained_sample, sample_test_clip, tmp_path, capsys):
    """synth run again over its own video, landmarks and parameters replaces them (and they stay outputs)."""
    out = tmp_path / "again"
    out.mkdir()
    for name in ("synth.mp4", "synth.landmarks.json", "synth.csv"):
        shutil.copy(made["video"][0].with_name(name), out / name)
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out / "synth.mp4",
                        "--landmarks-out", out / "synth.landmarks.json", "--params-out", out / "synth.csv",
                        "--frames", "0:3", "--size", "64")
    assert code == 0, err
    assert read_landmarks(out / "synth.landmarks.json").n_frames == 3
    assert [existing_output(out / n)[0] for n in ("synth.mp4", "synth.landmarks.json", "synth.csv")] == \
        ["video", "landmarks", "params"]


class _Asked(BaseException):
    """Raised by the recording rule below: the writer asked, nothing more is needed (no work runs)."""


def test_every_writer_of_the_command_line_against_every_kind_of_file(made, trained_sample, sample_test_clip,
                                                                     small_speaker, tmp_path, monkeypatch):
    """The writer-by-file product: each writer of the command line asks the rule with its own kind (recorded here,
    the command stopped at the question), and the rule answers for that kind against every file hierface makes,
    edited and unedited. Only same-kind, unedited outputs are replaced; the GUI's writers are in
    tests/app (exports, Save report, Keep recording, Export video, Save model)."""
    from hierface_core.files import outputs as rule

    asked = []

    def recording(outputs, inputs):
        asked.append({name: kind for name, (_, kind) in outputs.items() if _ is not None})
        raise _Asked

    monkeypatch.setattr(rule, "check_outputs", recording)
    video, lm, audio = small_speaker.video_path, small_speaker.landmarks_path, sample_test_clip.audio_path
    x = tmp_path / "x"
    commands = {
        "train -o": ["train", video, "--landmarks", lm, "-o", x],
        "synth -o, --landmarks-out, --params-out": ["synth", trained_sample, audio, "-o", x, "--landmarks-out",
                                                    tmp_path / "y", "--params-out", tmp_path / "z"],
        "annotate -o": ["annotate", video, "--landmarks", lm, "-o", x],
        "evaluate -o": ["evaluate", trained_sample, audio, "-o", x],
        "evaluate --cv -o": ["evaluate", "--cv", "2", video, "--landmarks", lm, "-o", x],
    }
    kinds = {}
    for name, argv in commands.items():
        with pytest.raises(_Asked):
            cli.main([str(a) for a in argv])
        kinds[name] = asked.pop()
    assert kinds == {"train -o": {"-o": "model"},
                     "synth -o, --landmarks-out, --params-out": {"-o": "video", "--landmarks-out": "landmarks",
                                                                 "--params-out": "params"},
                     "annotate -o": {"-o": "landmarks"}, "evaluate -o": {"-o": "report"},
                     "evaluate --cv -o": {"-o": "report"}}
    monkeypatch.undo()
    product = {}
    for writer, outs in kinds.items():
        for option, kind in outs.items():
            for name, (path, its_kind) in made.items():
                try:
                    check_outputs({option: (path, kind)}, {})
                    product[(writer, option, name)] = "replaced"
                except OutputError:
                    product[(writer, option, name)] = "refused"
                assert product[(writer, option, name)] == ("replaced" if its_kind == kind else "refused")
    assert len(product) == 7 * len(made)
