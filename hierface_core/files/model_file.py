"""The model folder's format: ``manifest.json`` and ``arrays.npz``, versioned, with one migration per version.

A model is a folder::

    MODEL/
      manifest.json   {"format": "hierface-model", "format_version": 2, ...}
      arrays.npz      every array, loaded with allow_pickle=False
      background.mp4  (optional) training frames for ``synth --background loop``

An older version is upgraded by one migration a version step (:data:`MIGRATIONS`) as it is read; a newer
version is refused with a message saying so. The manifest's fields and the arrays are
:class:`~hierface_core.speech_appearance.model.HierfaceModel`'s.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from hierface_core.errors import ModelFileError
from hierface_core.files.store import (
    TMP_PREFIX,
    atomic_dir,
    check_stored_members,
    json_format,
    parse_json_bounded,
    read_bytes_bounded,
    read_npy_header,
    recover_swapped_folder,
)

MODEL_FORMAT = "hierface-model"


MODEL_FORMAT_VERSION = 2


def _fill(record, defaults: dict) -> None:
    """Set each of ``defaults`` that ``record`` (a JSON object, or anything a damaged file holds) lacks."""
    if isinstance(record, dict):
        for key, value in defaults.items():
            record.setdefault(key, value)


def _v1_to_v2(manifest: dict) -> dict:
    """Version 1 (every model of hierface 0.1) to version 2.

    - The two speaker-normalisation fields become one: ``speaker_normalisation`` "cmvn" (per-utterance CMVN at
      training) is ``speaker_norm`` "cmvn"; "none" leaves ``speaker_norm`` (the mapping: "off", "on" or "auto").
    - Each setting that version 1 came to write, and that an earlier version-1 manifest lacks, takes the value
      those models were trained with: the paper's method and its warps, no mapping, no Viterbi, no detail, no
      silence, no c0, and the kernel settings of the first kernel models (whitened, untapered, the full gain).
    - The training configuration's ``fps`` goes: training follows the video's frame rate, which the manifest's
      own ``fps`` (and ``mfcc.fps``) keep.
    """
    m = dict(manifest)
    _fill(m, {"method": "paper", "interpolation": "linear", "speaker_norm": "off", "temporal": "none",
              "has_background_video": False, "wideband": None})
    _fill(m.get("mfcc"), {"c0": False})
    norm = m.pop("speaker_normalisation", "none")
    if norm not in ("none", "cmvn"):
        raise ValueError(f"speaker_normalisation must be none or cmvn, got {norm!r:.40}")
    if norm == "cmvn":
        m["speaker_norm"] = "cmvn"
    info = m.get("info")
    if isinstance(info, dict) and isinstance(info.get("config"), dict):
        m["info"] = {**info, "config": config_v1_to_v2(info["config"])}
    return m


def config_v1_to_v2(config: dict) -> dict:
    """A training configuration as a version-1 model or report recorded it, as version 2 records it (the same
    steps as :func:`_v1_to_v2`'s: the two speaker-normalisation fields made one, the settings early models lack
    at the values they were trained with, no frame rate)."""
    config = dict(config)
    config.pop("fps", None)
    _fill(config, {"method": "paper", "interpolation": "linear", "speaker_norm": "off", "temporal": "none",
                   "detail": False, "silence": False})
    if config.pop("speaker_normalisation", "none") == "cmvn":
        config["speaker_norm"] = "cmvn"
    for part in ("mfcc", "kernel"):
        if isinstance(config.get(part), dict):
            config[part] = dict(config[part])
    _fill(config.get("mfcc"), {"c0": False})
    if isinstance(config.get("mfcc"), dict):
        config["mfcc"].pop("fps", None)
    _fill(config.get("kernel"), {"gain_mode": "full", "whiten": True, "taper": 0.0})
    return config


#: ``MIGRATIONS[v]`` upgrades a manifest from version v to v + 1 (arrays are renamed through it).
MIGRATIONS: dict[int, Callable[[dict], dict]] = {1: _v1_to_v2}


#: Largest model manifest read (a manifest is a few hundred kB).
MAX_MANIFEST_BYTES = 64 * 1024 * 1024


#: The files a model folder holds; a folder holding anything else is not replaced.
MODEL_FILES = frozenset({"manifest.json", "arrays.npz", "background.mp4"})


def is_model_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder hierface wrote as a model (its manifest says so, it holds nothing else)."""
    path = Path(path)
    try:
        names = set(os.listdir(path))
    except OSError:
        return False
    names = {n for n in names if not n.startswith(TMP_PREFIX)}
    if "manifest.json" not in names or not names <= MODEL_FILES:
        return False
    return json_format(path / "manifest.json", MAX_MANIFEST_BYTES) == MODEL_FORMAT


def _json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def array_spec(arrays: dict[str, np.ndarray]) -> dict[str, dict]:
    """``{name: {"dtype": "<f4", "shape": [..]}}`` of every array, as the manifest records it."""
    return {k: {"dtype": np.asarray(v).dtype.str, "shape": list(np.asarray(v).shape)} for k, v in arrays.items()}


def save_model_files(target: str | os.PathLike, manifest: dict, arrays: dict[str, np.ndarray],
                     extra_files: dict[str, Path] | None = None) -> None:
    """Write a model folder atomically.

    Parameters
    ----------
    manifest : dict
        JSON-serialisable description; ``format``, ``format_version`` and ``arrays`` (the
        dtype and shape of every array, checked when the model is read) are added.
    arrays : dict of str to ndarray
        Saved uncompressed in ``arrays.npz`` (no object arrays).
    extra_files : dict of str to Path
        Further files copied into the folder under the given names.

    Raises
    ------
    OutputError
        ``target`` exists and is not a model folder hierface wrote (it is left as it is).
    """
    for k, v in arrays.items():
        if np.asarray(v).dtype == object:
            raise TypeError(f"array {k!r} has dtype object; models never hold pickled data")
    manifest = {"format": MODEL_FORMAT, "format_version": MODEL_FORMAT_VERSION, **manifest,
                "arrays": array_spec(arrays)}
    with atomic_dir(target, replaceable=is_model_folder) as tmp:
        with open(tmp / "arrays.npz", "wb") as fh:
            np.savez(fh, **arrays)
        for name, src in (extra_files or {}).items():
            shutil.copyfile(src, tmp / name)
        (tmp / "manifest.json").write_text(
            json.dumps(manifest, indent=1, default=_json_default), encoding="utf-8")


def read_manifest(path: str | os.PathLike) -> dict:
    """The manifest of a model folder alone (no array is read), migrated to the current version.

    Raises
    ------
    ModelFileError
        Missing, not a model, corrupt, or of a newer format version.
    """
    path = Path(path)
    if not path.exists():
        recover_swapped_folder(path)
    if not path.exists():
        raise ModelFileError(f"model not found: {path}")
    if not path.is_dir():
        raise ModelFileError(f"{path} is not a hierface model folder (expected manifest.json and arrays.npz inside)")
    mpath = path / "manifest.json"
    if not mpath.exists():
        raise ModelFileError(f"{path} has no manifest.json; it is not a hierface model")
    manifest = parse_json_bounded(read_bytes_bounded(mpath, MAX_MANIFEST_BYTES, ModelFileError, "model manifest"),
                                  mpath, ModelFileError, "model manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != MODEL_FORMAT:
        raise ModelFileError(f"{path} is not a hierface model (manifest format is not {MODEL_FORMAT!r})")
    version = manifest.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ModelFileError(f"{mpath} has no valid format_version (a whole number from 1)")
    if version > MODEL_FORMAT_VERSION:
        raise ModelFileError(
            f"{path} was written by a newer hierface (model format {version}; this one reads up to "
            f"{MODEL_FORMAT_VERSION}). Update hierface to open it"
        )
    while version < MODEL_FORMAT_VERSION:
        try:
            manifest = MIGRATIONS[version](manifest)
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise ModelFileError(f"{mpath}: a version-{version} manifest that cannot be read ({exc}); "
                                 "retrain the model") from None
        version += 1
        manifest["format_version"] = version
    return manifest


def _npz_headers(npz_path: Path) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """Dtype and shape of every member of a model's ``.npz``, read from the headers alone.

    The members are checked by :func:`check_stored_members`; each must be an ``.npy`` array of
    numbers or text whose header's shape accounts for exactly its size.

    Raises
    ------
    ValueError
        Naming the first bad member.
    """
    out: dict[str, tuple[np.dtype, tuple[int, ...]]] = {}
    with zipfile.ZipFile(npz_path) as zf:
        for fname, info in check_stored_members(zf, npz_path.stat().st_size).items():
            if not fname.endswith(".npy"):
                raise ValueError(f"member {fname} is not an array")
            name = fname[:-4]
            with zf.open(info) as fh:
                shape, _, dtype = read_npy_header(fh, name)
                header_len = fh.tell()
            if dtype.hasobject or dtype.kind not in "biufcU":
                raise ValueError(f"array {name} has dtype {dtype}; models hold numbers and text only")
            nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if header_len + nbytes != info.file_size:
                raise ValueError(f"array {name} declares {nbytes} bytes but holds {info.file_size - header_len}; "
                                 "the file is damaged")
            out[name] = (dtype, shape)
    return out


def load_model_files(path: str | os.PathLike) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a model folder; returns ``(manifest, arrays)`` migrated to the current version.

    Each array's dtype and shape is read from its header and checked against the
    manifest's record (``manifest["arrays"]``) before any data is read.

    Raises
    ------
    ModelFileError
        Missing, corrupt or truncated files, arrays that disagree with the manifest, or a
        newer format version.
    """
    path = Path(path)
    manifest = read_manifest(path)
    npz_path = path / "arrays.npz"
    if not npz_path.is_file():
        raise ModelFileError(f"{path} has no arrays.npz; the model is incomplete, retrain it")
    try:
        headers = _npz_headers(npz_path)
        spec = manifest.get("arrays")
        if spec is not None:
            if not isinstance(spec, dict):
                raise ModelFileError(f"{path / 'manifest.json'}: its 'arrays' record is damaged")
            if set(spec) != set(headers):
                missing = sorted(set(spec) - set(headers))[:3]
                extra = sorted(set(headers) - set(spec))[:3]
                raise ModelFileError(f"{npz_path} does not hold the arrays its manifest lists "
                                     f"(missing {missing}, unexpected {extra}); the model is damaged")
            for name, (dtype, shape) in headers.items():
                want = spec[name]
                if not isinstance(want, dict) or want.get("dtype") != dtype.str or want.get("shape") != list(shape):
                    raise ModelFileError(f"{npz_path}: array {name} is {dtype.str} {list(shape)}, its manifest "
                                         f"says {want}; the model is damaged")
        with np.load(npz_path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, zipfile.LargeZipFile) as exc:
        raise ModelFileError(f"{npz_path} is corrupt or truncated ({exc}); retrain the model") from None
    return manifest, arrays


def folder_size(path: str | os.PathLike) -> int:
    """Total bytes of the files below ``path``."""
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())
