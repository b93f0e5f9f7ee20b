"""Fixtures of the synthesis tests: the model trained on the sample speaker, loaded once per module."""

from __future__ import annotations

import pytest

from hierface_core.speech_appearance.model import HierfaceModel


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)
