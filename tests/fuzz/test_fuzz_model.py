"""Mutated model files give ModelFileError, or a model that synthesizes and renders without error.

Three kinds of damage to a real model folder (trained on the sample speaker):

- ``manifest.json``: a value anywhere in the document replaced by one of another type or
  range, or the bytes truncated or flipped;
- ``arrays.npz``: bytes truncated or flipped;
- one array replaced by one of another shape, dtype or with indices out of range, *with the
  manifest's record updated to match* (so the header check passes and only the consistency
  checks stand between the array and the synthesis).

A model that loads must then synthesize 3 frames and render them: a check the loader
lacks shows up as an exception there.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from hierface_core import cli
from hierface_core.errors import HierfaceError
from hierface_core.files.model_file import load_model_files
from hierface_core.speech_appearance.model import HierfaceModel

from _timeouts import no_hang

SETTINGS = settings(deadline=None, suppress_health_check=list(HealthCheck))
TIMEOUT_S = 20


@pytest.fixture(scope="module")
def small_model(sample_speaker, tmp_path_factory):
    out = tmp_path_factory.mktemp("fuzz-model") / "m"
    code = cli.main(["train", str(sample_speaker.video_path), "--landmarks", str(sample_speaker.landmarks_path),
                     "-o", str(out), "--frames", "0:200", "--partial", "--background-frames", "0", "--k-max", "10",
                     "--detail"])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """One folder for every example's copy (each example replaces the last: disk use stays one model)."""
    return tmp_path_factory.mktemp("fuzz-model-work")


@pytest.fixture(scope="module")
def model_arrays(small_model):
    manifest, arrays = load_model_files(small_model)
    return manifest, arrays


def _exercise(model_dir: Path) -> None:
    """Read the manifest alone and summarise it (``hierface info``, the Summary view); and if the model loads:
    its record is strict JSON (a report copies it), and it synthesizes and renders 3 frames."""
    from hierface_core.speech_appearance.summary import summary_rows
    from hierface_core.synthesis.predict import synthesize
    from hierface_core.synthesis.render import FrameRenderer

    with no_hang(TIMEOUT_S, "loading and rendering one damaged model"):
        try:
            manifest = HierfaceModel.read_info(model_dir)
        except HierfaceError:
            manifest = None
        if manifest is not None:
            summary_rows(manifest, 0)
        try:
            model = HierfaceModel.load(model_dir)
        except HierfaceError:
            return
        json.dumps(model.info, allow_nan=False)
        feats = np.random.default_rng(0).normal(size=(3, model.mfcc.n_features))
        result = synthesize(model, feats)
        FrameRenderer(model, output_size=(64, 64)).render(result.params)


def _fresh_copy(src: Path, tmp: Path) -> Path:
    dst = tmp / "m"
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


def _paths(doc, prefix=()):
    """Every (path to a value) in a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:4]):
            yield from _paths(v, prefix + (i,))


_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.sampled_from([0, -1, 10**9, 2**63]),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                    st.lists(st.integers(-3, 3), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(),
                                                                              max_size=2))


@SETTINGS
@given(data=st.data())
def test_mutated_manifest_values(small_model, work, data):
    model = _fresh_copy(small_model, work)
    doc = json.loads((model / "manifest.json").read_text())
    paths = [p for p in _paths(doc) if p and p[0] != "arrays"] + [("arrays",)]
    path = data.draw(st.sampled_from(paths))
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = data.draw(_VALUES)
    (model / "manifest.json").write_text(json.dumps(target if not path else doc, allow_nan=True))
    _exercise(model)


@SETTINGS
@given(where=st.floats(0, 1), kind=st.sampled_from(["truncate", "flip", "insert"]),
       file=st.sampled_from(["manifest.json", "arrays.npz"]), byte=st.integers(0, 255))
def test_damaged_bytes(small_model, work, where, kind, file, byte):
    model = _fresh_copy(small_model, work)
    path = model / file
    data = bytearray(path.read_bytes())
    i = int(where * (len(data) - 1))
    if kind == "truncate":
        data = data[:i]
    elif kind == "flip":
        data[i] ^= byte or 1
    else:
        data[i:i] = bytes([byte])
    path.write_bytes(bytes(data))
    _exercise(model)


def _replacement(data, x: np.ndarray) -> np.ndarray:
    how = data.draw(st.sampled_from(["shape", "ndim", "dtype", "range", "empty"]))
    if how == "shape" and x.ndim:
        shape = list(x.shape)
        d = data.draw(st.integers(0, x.ndim - 1))
        shape[d] = max(0, shape[d] + data.draw(st.sampled_from([-1, 1, 5])))
        return np.resize(x, shape) if x.size else np.zeros(shape, x.dtype)
    if how == "ndim":
        return x.reshape(-1) if x.ndim != 1 else x.reshape(1, -1)
    if how == "dtype":
        if x.dtype.kind == "U":
            return np.array(7)
        return x.astype(data.draw(st.sampled_from([np.float32, np.int32, np.uint8, np.bool_, np.complex64])))
    if how == "range" and x.size and x.dtype.kind in "iuf":
        y = x.copy()
        flat = y.reshape(-1)
        value = data.draw(st.sampled_from([-1, 10**6, 2**31 - 1]))
        if x.dtype.kind in "iu":
            info = np.iinfo(x.dtype)
            value = min(max(value, info.min), info.max)
        flat[data.draw(st.integers(0, flat.size - 1))] = value
        return y
    return np.zeros((0,) + x.shape[1:], x.dtype) if x.ndim else x


@SETTINGS
@given(data=st.data())
def test_replaced_arrays_with_a_matching_manifest(small_model, model_arrays, work, data):
    manifest, arrays = model_arrays
    model = _fresh_copy(small_model, work)
    name = data.draw(st.sampled_from(sorted(arrays)))
    new = _replacement(data, arrays[name])
    note(f"{name}: {arrays[name].dtype} {arrays[name].shape} -> {new.dtype} {new.shape}")
    changed = {**arrays, name: new}
    with open(model / "arrays.npz", "wb") as fh:
        np.savez(fh, **changed)
    m = dict(manifest)
    m["arrays"] = {**manifest["arrays"], name: {"dtype": new.dtype.str, "shape": list(new.shape)}}
    (model / "manifest.json").write_text(json.dumps(m))
    _exercise(model)


def test_the_undamaged_model_synthesizes(small_model, tmp_path):
    """The harness itself: the untouched copy loads and renders (so the tests above can fail)."""
    model = _fresh_copy(small_model, tmp_path)
    _exercise(model)
    HierfaceModel.load(model)
    assert zipfile.is_zipfile(model / "arrays.npz")
