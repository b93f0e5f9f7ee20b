"""The registry of settings (hierface_core/settings.py): each setting declared once, and the command line, the
model's summary and the checks all read that one declaration."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from hierface_core import cli
from hierface_core.errors import ConfigError
from hierface_core.settings import (
    KINDS,
    STAGES,
    Setting,
    add_options,
    describe_range,
    option_text,
    settings_of,
    value_at,
    with_values,
)
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, OVERRIDES, PAPER, TRAIN_SETTINGS, TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.animate import SynthOptions


def bad_value(s: Setting):
    """A value ``s`` refuses."""
    if s.kind == "whole":
        return int(s.high) + 1 if s.high is not None else int(s.low) - 1
    if s.kind == "number":
        return s.high * 2 + 1 if s.high is not None else s.low - 1
    return {"fraction": 1.5, "flag": "maybe", "choice": "nonsense"}[s.kind]


def test_every_setting_is_declared_whole():
    assert len(TRAIN_SETTINGS) >= 30
    flags = [s.flag for s in TRAIN_SETTINGS.values()] + [s.flag for s in settings_of(SynthOptions).values()]
    assert len(flags) == len(set(flags)), "two settings share a flag"
    for path, s in TRAIN_SETTINGS.items():
        assert s.kind in KINDS and s.stage in STAGES and s.help and s.label, path
        s.check(value_at(DEFAULT_TRAINING, path))             # hierface's defaults and the paper's are taken
        s.check(value_at(PAPER, path))
    assert set(OVERRIDES) == {"smoothing", "projection", "choice", "method", "speaker_norm", "silence", "temporal"}


def _train_error(capsys, monkeypatch, tmp_path, *argv) -> str:
    from hierface_core.workflows import training

    def started(*a, **k):
        raise AssertionError("the training started before the refusal")

    monkeypatch.setattr(training, "train_to_folder", started)
    video, lm = tmp_path / "v.mp4", tmp_path / "l.json"
    video.write_bytes(b"")
    lm.write_text("{}")
    code = cli.main(["train", str(video), "--landmarks", str(lm), "-o", str(tmp_path / "m"), *map(str, argv)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("hierface: error:")]
    assert code == 2 and len(lines) == 1, err
    return lines[0].removeprefix("hierface: error: ")


def test_every_setting_in_train_help_with_hierfaces_default(capsys):
    with pytest.raises(SystemExit):
        cli.main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    text = text[text.index(" options: "):]                 # the help, not the usage line
    for path, s in TRAIN_SETTINGS.items():
        default = s.text(value_at(DEFAULT_TRAINING, path))
        start = {"flag": f"{s.flag}, --no-", "choice": f"{s.flag} {{{','.join(s.choices)}}}"}.get(
            s.kind, f"{s.flag} {s.kind.upper()}")
        assert start in text, path
        flag_help = text[text.index(start):]
        assert f"default {default})" in flag_help[:800], (path, default)


def test_every_bad_value_gets_one_message_from_the_command_line_and_the_configuration(capsys, monkeypatch,
                                                                                      tmp_path):
    for path, s in TRAIN_SETTINGS.items():
        bad = bad_value(s)
        with pytest.raises(ConfigError) as refused:
            with_values(DEFAULT_TRAINING, {path: bad})
        message = str(refused.value)
        assert message.startswith(s.name + " must be "), message
        if s.kind == "flag":
            continue                                       # --gain takes no value on the command line
        assert _train_error(capsys, monkeypatch, tmp_path, s.flag, bad) == message
        if path.rpartition(".")[2] in OVERRIDES:
            with pytest.raises(ConfigError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
                SynthOptions(**{path.rpartition(".")[2]: bad})
    # a word that is not a number: the same check, the same words
    assert _train_error(capsys, monkeypatch, tmp_path, "--smoothing", "three") == \
        "smoothing (--smoothing) must be a whole number in 1..101 frames, got the string 'three'"


def test_every_setting_in_hierface_info(trained_sample, capsys):
    assert cli.main(["info", str(trained_sample)]) == 0
    text = capsys.readouterr().out
    config = TrainConfig.from_dict(HierfaceModel.read_info(trained_sample)["info"]["config"])
    assert config == dataclasses.replace(PAPER, hierarchy=config.hierarchy)      # --paper
    for path, s in TRAIN_SETTINGS.items():
        assert option_text(s, value_at(config, path)) in text, path


def test_options_parse_to_the_configuration_they_name():
    parser = argparse.ArgumentParser(exit_on_error=False)
    add_options(parser, TRAIN_SETTINGS, DEFAULT_TRAINING)
    args = parser.parse_args(["--k-min", "7", "--no-detail", "--choice", "soft", "--taper", "0.5", "--energy"])
    config = cli._train_config(args)
    assert (config.clusters.k_min, config.detail, config.clusters.choice, config.kernel.taper, config.mfcc.c0) == \
        (7, False, "soft", 0.5, True)
    assert config.kernel.context == DEFAULT_TRAINING.kernel.context           # the rest as hierface's defaults
    assert describe_range(TRAIN_SETTINGS["smoothing"]) == "1..101 frames"
