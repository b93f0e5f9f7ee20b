"""Models of every older format version are read through the migrations (hierface_core/files/model_file.py), and
give the same model as the current version.

The version-1 manifests are made here from a current model as hierface 0.1 wrote them, in the two shapes version 1
took: the last (every setting, the speaker normalisation as two fields, the configuration's frame rate) and the
first (before the method, the warps, the speaker mapping, the temporal model, detail, silence and c0 were settings,
and the kernel's first settings). Each field is named below; the arrays were the same in both versions.
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from hierface_core.errors import ModelFileError
from hierface_core.files.audio import load_audio
from hierface_core.files.model_file import MIGRATIONS, MODEL_FORMAT_VERSION
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.animate import synthesize_audio

#: What a model's manifest of each version-1 shape lacks, beside the two speaker-normalisation fields.
FIRST_V1_LACKS = ("method", "interpolation", "speaker_norm", "temporal", "has_background_video")
FIRST_V1_CONFIG_LACKS = ("method", "interpolation", "speaker_norm", "detail", "silence", "temporal")


def as_version_1(manifest: dict, *, first: bool, cmvn: bool = False) -> dict:
    """``manifest`` (version 2) as hierface 0.1 wrote it: the last version-1 shape, or with ``first`` the first."""
    m = json.loads(json.dumps(manifest))
    m["format_version"] = 1
    norm = m.pop("speaker_norm")
    m["speaker_normalisation"] = "cmvn" if cmvn else "none"
    m["speaker_norm"] = "on" if cmvn else norm
    config = m["info"]["config"]
    config["fps"] = m["fps"]
    config["mfcc"]["fps"] = m["fps"]
    config["speaker_normalisation"] = m["speaker_normalisation"]
    config["speaker_norm"] = m["speaker_norm"]
    if first:
        for key in FIRST_V1_LACKS:
            m.pop(key, None)
        del m["mfcc"]["c0"], config["mfcc"]["c0"]
        for key in FIRST_V1_CONFIG_LACKS:
            del config[key]
        for key in ("gain_mode", "whiten", "taper"):
            del config["kernel"][key]
    return m


def _with_manifest(model_dir, tmp_path, name, manifest):
    out = tmp_path / name
    shutil.copytree(model_dir, out)
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_every_version_has_a_migration():
    assert sorted(MIGRATIONS) == list(range(1, MODEL_FORMAT_VERSION))


@pytest.mark.parametrize("first", [False, True], ids=["last version 1", "first version 1"])
def test_a_version_1_model_reads_as_the_same_model(trained_sample, sample_test_clip, tmp_path, first):
    now = HierfaceModel.load(trained_sample)
    manifest = json.loads((trained_sample / "manifest.json").read_text())
    assert manifest["format_version"] == MODEL_FORMAT_VERSION == 2 and "speaker_normalisation" not in manifest
    old = HierfaceModel.load(_with_manifest(trained_sample, tmp_path, "v1", as_version_1(manifest, first=first)))
    for key in ("method", "interpolation", "speaker_norm", "temporal", "smoothing", "fps", "mfcc", "image_size"):
        assert getattr(old, key) == getattr(now, key), key
    config, current = TrainConfig.from_dict(old.info["config"]), TrainConfig.from_dict(now.info["config"])
    assert config == (dataclasses.replace(current, kernel=config.kernel) if first else current)
    if first:      # the first kernel models: whitened, untapered, the whole spread restored
        assert (config.kernel.whiten, config.kernel.taper, config.kernel.gain_mode) == (True, 0.0, "full")
    audio = load_audio(sample_test_clip.audio_path)
    a, b = synthesize_audio(now, audio), synthesize_audio(old, audio)
    for name in now.nodes:
        np.testing.assert_array_equal(a.params[name], b.params[name])


def test_a_version_1_cmvn_model_is_a_cmvn_model(trained_sample, tmp_path):
    manifest = json.loads((trained_sample / "manifest.json").read_text())
    old = HierfaceModel.load(_with_manifest(trained_sample, tmp_path, "cmvn",
                                            as_version_1(manifest, first=False, cmvn=True)))
    assert old.speaker_norm == "cmvn" and TrainConfig.from_dict(old.info["config"]).speaker_norm == "cmvn"


@pytest.mark.parametrize("damage, needle", [
    ({"speaker_normalisation": "loud"}, "a version-1 manifest that cannot be read (speaker_normalisation"),
    ({"speaker_normalisation": ["cmvn"]}, "a version-1 manifest that cannot be read"),
    ({"method": "magic"}, "unknown method 'magic'"),
])
def test_a_damaged_version_1_model_is_one_line(trained_sample, tmp_path, damage, needle):
    manifest = {**as_version_1(json.loads((trained_sample / "manifest.json").read_text()), first=False), **damage}
    with pytest.raises(ModelFileError, match=needle.replace("(", r"\(")) as refused:
        HierfaceModel.load(_with_manifest(trained_sample, tmp_path, "bad", manifest))
    assert "\n" not in str(refused.value)
