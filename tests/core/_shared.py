"""Helpers the core tests share (importable because pytest puts this folder on sys.path)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def shared_file(shared_data: Path, rel: str) -> Path:
    """``shared_data / rel``, or skip (fail under CI=true) when that recording is missing."""
    path = shared_data / rel
    if not path.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but the shared recording {path} is missing")
        pytest.skip(f"shared recording {path} not found")
    return path
