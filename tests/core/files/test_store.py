import json
import os

import numpy as np
import pytest

from hierface_core.errors import ModelFileError
from hierface_core.files.model_file import MODEL_FORMAT_VERSION, load_model_files, save_model_files
from hierface_core.files.store import TMP_PREFIX, atomic_path, atomic_write_text


def _leftovers(folder, name):
    return [p.name for p in folder.iterdir() if p.name.startswith(name) or p.name.startswith(TMP_PREFIX)]


def test_atomic_write_replaces_whole_or_leaves_untouched(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "first")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert target.read_text() == "first"
    assert _leftovers(tmp_path, "out.txt") == ["out.txt"]
    atomic_write_text(target, "second")
    assert target.read_text() == "second"


def test_atomic_path_cleans_up_on_keyboard_interrupt(tmp_path):
    target = tmp_path / "video.mp4"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"x" * 100)
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_model_files_roundtrip_without_pickle(tmp_path):
    arrays = {"a": np.arange(6.0).reshape(2, 3), "b": np.array("text"), "c": np.int64(3)}
    save_model_files(tmp_path / "m", {"hello": 1}, arrays)
    manifest, loaded = load_model_files(tmp_path / "m")
    assert manifest["format_version"] == MODEL_FORMAT_VERSION and manifest["hello"] == 1
    np.testing.assert_array_equal(loaded["a"], arrays["a"])
    assert str(loaded["b"]) == "text"
    with pytest.raises(TypeError):
        save_model_files(tmp_path / "m2", {}, {"bad": np.array([object()], dtype=object)})
    assert not (tmp_path / "m2").exists()


def test_replacing_a_model_folder_is_atomic(tmp_path):
    save_model_files(tmp_path / "m", {"v": 1}, {"a": np.zeros(2)})
    save_model_files(tmp_path / "m", {"v": 2}, {"a": np.ones(2)})
    manifest, arrays = load_model_files(tmp_path / "m")
    assert manifest["v"] == 2 and arrays["a"].sum() == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


@pytest.mark.parametrize("damage", ["newer", "truncated", "no_manifest", "bad_json", "not_a_model", "missing"])
def test_bad_model_files_raise_typed_errors(tmp_path, damage):
    path = tmp_path / "m"
    save_model_files(path, {}, {"a": np.arange(1000.0)})
    if damage == "newer":
        m = json.loads((path / "manifest.json").read_text())
        m["format_version"] = MODEL_FORMAT_VERSION + 1
        (path / "manifest.json").write_text(json.dumps(m))
        match = "newer hierface"
    elif damage == "truncated":
        data = (path / "arrays.npz").read_bytes()
        (path / "arrays.npz").write_bytes(data[: len(data) // 2])
        match = "corrupt or truncated"
    elif damage == "no_manifest":
        os.remove(path / "manifest.json")
        match = "no manifest"
    elif damage == "bad_json":
        (path / "manifest.json").write_text("{not json")
        match = "not a readable model manifest"
    elif damage == "not_a_model":
        (path / "manifest.json").write_text(json.dumps({"format": "something-else"}))
        match = "not a hierface model"
    else:
        path = tmp_path / "nothing"
        match = "not found"
    with pytest.raises(ModelFileError, match=match):
        load_model_files(path)
