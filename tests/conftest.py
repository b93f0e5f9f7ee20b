"""Shared fixtures: the shared data folder, thread limits, offscreen Qt."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("LANG", "C.UTF-8")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data_path() -> Path:
    """The read-only shared recordings, or skip (fail under CI=true) when absent."""
    if (SHARED_DATA / "README.md").exists():
        return SHARED_DATA
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but the shared data folder {SHARED_DATA} is missing")
    pytest.skip(f"shared data not found at {SHARED_DATA} (a fresh clone has no ../shared); skipping")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return shared_data_path()


@pytest.fixture(autouse=True, scope="session")
def _limit_threads():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield
