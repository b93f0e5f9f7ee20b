"""What a command or an export may replace: only what hierface wrote, as it wrote it (docs/adr/0008).

Every output has a kind (:data:`OUTPUT_KINDS`); :func:`existing_output` says what kind of thing a path already
is, and :func:`check_outputs` refuses an output that is an input, the user's work, or another kind of file,
before any work starts.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

from hierface_core.errors import HierfaceError, OutputError
from hierface_core.files.model_file import is_model_folder
from hierface_core.files.store import MAX_JSON_BYTES, TMP_PREFIX, read_bytes_bounded

#: The mark hierface leaves in every file it writes that has room for one (mp4 metadata, JSON field).
WRITTEN_BY = "written by hierface"


#: ``format`` of a project file (see :mod:`hierface_core.files.project`).
PROJECT_FORMAT = "hierface-project"


#: ``format`` of a report folder's report.json (see :mod:`hierface_core.evaluation.report`).
REPORT_FORMAT = "hierface-report"


#: The files a report folder may hold besides its PNG plots.
REPORT_FILES = frozenset({"report.json", "report.md"})


def is_report_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder hierface wrote as an evaluation report (report.json says so; it holds only
    report.json, report.md and the PNG plots report.json lists)."""
    path = Path(path)
    try:
        names = {n for n in os.listdir(path) if not n.startswith(TMP_PREFIX)}
    except OSError:
        return False
    if "report.json" not in names or any((path / n).is_dir() for n in names):
        return False
    try:
        doc = json.loads(read_bytes_bounded(path / "report.json", MAX_JSON_BYTES).decode("utf-8"))
    except (HierfaceError, ValueError, RecursionError):
        return False
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT:
        return False
    plots = doc.get("plots")
    plots = set(plots) if isinstance(plots, list) and all(isinstance(p, str) for p in plots) else set()
    # a PNG the report does not list is somebody else's: a rewrite would delete it
    return names <= REPORT_FILES | plots


#: The outputs hierface's commands and exports write, by kind: what each is called in a refusal.
OUTPUT_KINDS = {"video": "a video", "landmarks": "a landmark file", "params": "a parameter file",
                "recording": "a recording", "model": "a model folder", "report": "a report folder",
                "export": "landmarks exported from the editor", "image": "an image"}


#: The writer named in the landmarks the editor exports (sealed as ``"hierface editor export"``): an export
#: is the user's annotation, so only another export from the editor replaces it, never a command's output.
EDITOR_EXPORT = "editor export"


#: The first bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


#: The field of a JSON output that names the command that wrote it (``"hierface synth"``), and the one that holds
#: the SHA-256 of the rest of the document: together they say the file is still what the command wrote.
OUTPUT_OF = "output_of"


CONTENT_SHA256 = "content_sha256"


def _digest(doc: dict) -> str:
    body = {k: v for k, v in doc.items() if k != CONTENT_SHA256}
    return hashlib.sha256(json.dumps(body, separators=(",", ":")).encode("utf-8")).hexdigest()


def sealed_json(doc: dict, command: str) -> str:
    """``doc`` as compact JSON, marked as the output of hierface's ``command`` and sealed with the SHA-256 of its
    content: :func:`existing_output` then knows it for an output nobody has edited since."""
    doc = {**doc, OUTPUT_OF: f"hierface {command}"}
    doc[CONTENT_SHA256] = _digest(doc)
    return json.dumps(doc, separators=(",", ":"))


def _is_sealed(doc: dict) -> bool:
    return isinstance(doc.get(OUTPUT_OF), str) and doc.get(CONTENT_SHA256) == _digest(doc)


def existing_output(path: str | os.PathLike) -> tuple[str | None, str]:
    """What is at ``path``, as the rule on outputs sees it: ``(kind, what)``.

    ``kind`` is a key of :data:`OUTPUT_KINDS` when ``path`` is an output of that kind that a hierface command wrote
    and nobody has edited since (which a command of that kind may replace), else None; ``what`` says what it is, in
    words for a refusal. A project and the landmarks saved with it are the user's work: never an output.
    Landmark JSON is an output only when sealed (:func:`sealed_json`); a video, a parameter file and a recording
    when they carry hierface's mark.
    """
    path = Path(path)
    if path.is_dir():
        if is_model_folder(path):
            return "model", "a model folder hierface wrote"
        if is_report_folder(path):
            return "report", "a report folder hierface wrote"
        return None, "a folder that is not a hierface model or report"
    if is_report_folder(path.parent):
        return None, f"a file of the report folder {path.parent}"
    try:
        with open(path, "rb") as fh:
            head = fh.read(4 << 20)
    except OSError:
        return None, "a file hierface cannot read"
    if head.startswith(PNG_SIGNATURE):
        if WRITTEN_BY.encode() in head[:4096]:      # the tEXt chunk right after the header
            return "image", "an image hierface wrote"
        return None, "an image that was not written by hierface"
    if path.suffix.lower() == ".csv":
        if head.startswith(b"frame,time_s,"):
            return "params", "a parameter file hierface wrote"
        return None, "a file that was not written by hierface"
    if head.lstrip()[:1] == b"{":
        try:
            whole = head if len(head) < 4 << 20 else read_bytes_bounded(path, MAX_JSON_BYTES)
            doc = json.loads(whole.decode("utf-8"))
        except (HierfaceError, ValueError, RecursionError):
            return None, "a file that was not written by hierface"
        if not isinstance(doc, dict) or not str(doc.get("written_by", "")).startswith("hierface"):
            return None, "a file that was not written by hierface"
        if doc.get("format") == PROJECT_FORMAT:
            return None, "a hierface project, the user's work"
        if "scheme" in doc and "frames" in doc:
            if _is_sealed(doc):
                if doc[OUTPUT_OF] == f"hierface {EDITOR_EXPORT}":
                    return "export", "landmarks exported from the editor, the user's work"
                return "landmarks", f"landmarks {doc[OUTPUT_OF]} wrote"
            if doc.get(OUTPUT_OF) == f"hierface {EDITOR_EXPORT}":
                return None, "landmarks exported from the editor, edited since"
            if OUTPUT_OF in doc:
                return None, f"landmarks {doc[OUTPUT_OF]} wrote, edited since"
            return None, "landmarks saved with a project or by the editor, the user's work"
        return None, "a hierface file of another kind"
    if WRITTEN_BY.encode() in head:
        if head[:4] == b"RIFF":
            return "recording", "a recording hierface made"
        return "video", "a video hierface wrote"
    return None, "a file that was not written by hierface"


def is_hierface_file(path: Path) -> bool:
    """Whether the file at ``path`` carries hierface's mark in its first 4 MB (see :data:`WRITTEN_BY`)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4 << 20)
    except OSError:
        return False
    if path.suffix.lower() == ".csv":
        return head.startswith(b"frame,time_s,")
    return WRITTEN_BY.encode() in head or b'"written_by":"hierface' in head or b'"written_by": "hierface' in head


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _inside(child: Path, parent: Path) -> bool:
    child, parent = Path(os.path.realpath(child)), Path(os.path.realpath(parent))
    return child == parent or parent in child.parents


def check_outputs(outputs: dict[str, tuple[str | os.PathLike | None, str]],
                  inputs: dict[str, str | os.PathLike | None]) -> None:
    """Refuse outputs that would destroy what the user has; call before any work (docs/adr/0008).

    Parameters
    ----------
    outputs : dict of str to (path or None, kind)
        What each output is called in messages (``"-o"``, ``"--landmarks-out"``), its path, and the kind of output
        it is (a key of :data:`OUTPUT_KINDS`).
    inputs : dict of str to path or None
        The same for the inputs (a model folder, an audio file, ...).

    Raises
    ------
    OutputError
        An output is an input, lies inside one (or holds one), two outputs are the same path, an output is a
        folder where a file goes, or something is at an output path that is not an output of the same kind a
        hierface command wrote and nobody edited since (see :func:`existing_output`). An empty folder may
        receive a model or a report.
    """
    outs = {k: (Path(v), kind) for k, (v, kind) in outputs.items() if v is not None}
    for name, (_, kind) in outs.items():
        if kind not in OUTPUT_KINDS:
            raise ValueError(f"unknown kind of output {kind!r} for {name}")
    ins = {k: Path(v) for k, v in inputs.items() if v is not None}
    seen: dict[str, str] = {}
    for name, (out, kind) in outs.items():
        folder = kind in ("model", "report")
        real = os.path.realpath(out)
        if real in seen:
            raise OutputError(f"{name} and {seen[real]} are the same file {out}; give them different names")
        seen[real] = name
        for iname, inp in ins.items():
            if _same(out, inp) or os.path.realpath(out) == os.path.realpath(inp):
                raise OutputError(f"{name} {out} is the {iname}; hierface never writes over its inputs. "
                                  "Give another output name")
            if inp.is_dir() and _inside(out, inp):
                raise OutputError(f"{name} {out} lies inside the {iname} {inp}; give an output outside it")
            if folder and _inside(inp, out):
                raise OutputError(f"the {iname} {inp} lies inside {name} {out}, which would be replaced; "
                                  "give another output folder")
        parent = Path(os.path.abspath(out)).parent
        if parent.is_dir() and not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{name} {out}: hierface cannot write in {parent} (read-only or not yours); "
                              "choose an output in a folder you can write to")
        if out.is_symlink():
            raise OutputError(f"{name} {out} is a symbolic link (to {os.readlink(out)}); hierface would replace the "
                              "link, not what it names. Give the path itself, or another name")
        if not out.exists():
            continue
        if not out.lstat().st_mode & stat.S_IWUSR:
            raise OutputError(f"{name} {out} is read-only; hierface does not replace what is write-protected "
                              f"(make it writable, chmod u+w, or choose another name)")
        if folder:
            if not out.is_dir():
                raise OutputError(f"{name} {out} exists and is not a folder; choose another name for the {kind}")
            if not any(True for _ in out.iterdir()):
                continue                                  # an empty folder receives it
        elif out.is_dir():
            raise OutputError(f"{name} {out} is a folder; give a file name for the output")
        elif not out.is_file():
            raise OutputError(f"{name} {out} is not a regular file (a device or pipe); give another output name")
        there, what = existing_output(out)
        if folder and there is None:
            what = f"a folder that is not a hierface {kind}"
        if there != kind:
            example = f" (e.g. {out / kind})" if folder else ""
            raise OutputError(f"{name} {out} is {what}; hierface replaces only {OUTPUT_KINDS[kind]} it wrote, "
                              f"unedited. Move it away or choose another name{example}")
