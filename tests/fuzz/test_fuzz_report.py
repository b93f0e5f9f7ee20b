"""Mutated report folders give a report every reader can use, or one ReportError; never another exception.

The seeds are real reports, written by ``hierface evaluate`` on the sample speaker: one of the
trained speaker's own clip (rendered: sharpness and seam figures, texture modes, speech
scatter), one of sound alone, and one cross-validation with three option sets. The damage: a value
anywhere replaced by one of another type or range (NaN, 10^400, a list for a number, a name with
a newline or markup), a key deleted or added, a list entry removed or repeated; truncated or
byte-edited files.

A report :func:`read_report` accepts must then be usable by everything that uses one: its
Markdown, its plots, the Save (a whole report folder written again, strict JSON) and, in the
second test, the Report view offscreen, which must show it (never "cannot be shown").
"""

from __future__ import annotations

import json
import shutil

import pytest
from _reading import read_or_refuse, suite_examples
from hypothesis import given
from hypothesis import strategies as st

from hierface_core import cli
from hierface_core.errors import HierfaceError, ReportError
from hierface_core.evaluation.plots import encode_png
from hierface_core.evaluation.report import read_report, report_plots
from hierface_core.evaluation.report_text import report_markdown


@pytest.fixture(scope="module")
def seeds(trained_sample, sample_test_clip, cv_report, tmp_path_factory):
    """kind -> the parsed report.json of a real report of that kind."""
    d = tmp_path_factory.mktemp("fuzz-report-seeds")
    clip = sample_test_clip
    runs = {
        "video": ["evaluate", trained_sample, clip.video_path, "--landmarks", clip.landmarks_path, "--frames", "0:40"],
        "audio": ["evaluate", trained_sample, clip.audio_path, "--no-render"],
    }
    out = {}
    for kind, argv in runs.items():
        assert cli.main([str(a) for a in argv] + ["-o", str(d / kind)]) == 0, kind
        out[kind] = json.loads((d / kind / "report.json").read_text())
    folder, code, _, err = cv_report
    assert code == 0, err
    out["cross-validation"] = json.loads((folder / "report.json").read_text())
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-report-work")


def _check_error(exc: HierfaceError) -> None:
    assert isinstance(exc, ReportError), type(exc)
    msg = str(exc)
    assert msg and "\n" not in msg and len(msg) < 2000, f"not a short one-line message: {msg!r:.300}"


def _check_usable(report) -> None:
    """Everything a report is used for, on the record read back: what a Save writes (write_report is these
    parts and the folder's write, which the Report view's test runs), drawn and encoded."""
    doc = report.data
    assert isinstance(report_markdown(doc), str)
    for image in report_plots(doc).values():
        encode_png(image)
    json.dumps(doc, allow_nan=False)


def _check_saved(doc, work) -> None:
    """The Report view's Save of ``doc``, run here (the view runs it on its worker), and the folder read back."""
    from app.training.report_jobs import save_report_job

    job = save_report_job(doc, None, None, work / "saved")
    try:
        while True:
            next(job)
    except StopIteration as done:
        saved = done.value
    assert read_report(saved).kind == doc["kind"]


def _folder(work, text: bytes):
    folder = work / "report"
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    (folder / "report.json").write_bytes(text)
    return folder


KINDS = st.sampled_from(["video", "audio", "cross-validation"])


@suite_examples(25)
@given(data=st.data(), kind=KINDS)
def test_value_mutated_report(data, kind, seeds, mutations, example_timeout, work):
    folder = _folder(work, data.draw(mutations.mutated_json(seeds[kind])).encode("utf-8"))
    read_or_refuse(lambda: read_report(folder), _check_error, _check_usable, example_timeout)


@given(data=st.data(), kind=KINDS)
def test_truncated_or_byte_edited_report(data, kind, seeds, mutations, example_timeout, work):
    text = json.dumps(seeds[kind], indent=1).encode()
    folder = _folder(work, data.draw(mutations.truncated(text) | mutations.edited_bytes(text)))
    read_or_refuse(lambda: read_report(folder), _check_error, _check_usable, example_timeout)


@pytest.fixture(scope="module")
def view(qapp):
    from app.training.report_view import ReportView

    v = ReportView()
    v.resize(1280, 720)
    v.show()
    yield v
    v.close()


@suite_examples(20)
@given(data=st.data(), kind=KINDS)
def test_the_report_view_shows_every_report_it_opens(data, kind, seeds, mutations, example_timeout, work, view):
    """The Report view's Open on a damaged report: one error, the report shown before kept; or it shows it whole.
    (Before, 19 of 810 accepted reports raised at open or at paint time, and Save failed on 256.)"""
    from PySide6.QtWidgets import QApplication

    folder = _folder(work, data.draw(mutations.mutated_json(seeds[kind])).encode("utf-8"))
    try:
        read_report(folder)
        accepted = True
    except ReportError:
        accepted = False
    errors = []
    view.error.connect(errors.append)
    try:
        with example_timeout():
            opened = view.open_report(folder)
            view.grab()                                  # paint it: a NaN reached int() at paint time
            QApplication.processEvents()
    finally:
        view.error.disconnect(errors.append)
    assert opened == accepted, errors          # a report the reader accepts is shown, never "cannot be shown"
    if opened:
        assert not errors and view.doc is not None
        _check_saved(view.doc, work)
    else:
        assert len(errors) == 1
        _check_error(errors[0])


def test_a_texture_mode_without_its_r_is_refused(seeds, work):
    """Found at 10,000 examples: texture_mode_r with fewer entries than the texture modes drawn raised IndexError
    in the plots (the Save's), though the report had been accepted."""
    doc = json.loads(json.dumps(seeds["video"]))
    node = next(iter(doc["series"]["texture_modes"]))
    doc["figures"]["texture_mode_r"][node] = doc["figures"]["texture_mode_r"][node][:-1]
    folder = _folder(work, json.dumps(doc).encode())
    with pytest.raises(ReportError, match=f"figures.texture_mode_r.{node} has"):
        read_report(folder)
