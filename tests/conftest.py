"""Shared fixtures: the shared data folder, thread limits, offscreen Qt; the test dependencies' check."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("LANG", "C.UTF-8")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


#: The test dependencies (pyproject's ``[project.optional-dependencies] dev``) the tests import:
#: module -> package to install. A missing one fails the session: it is never a silent skip.
DEV_DEPENDENCIES = {"pytestqt": "pytest-qt", "python_speech_features": "python_speech_features",
                    "hypothesis": "hypothesis", "skimage": "scikit-image"}
INSTALL_HINT = ("./hf test installs them (or: .venv/bin/python -m pip install -c constraints.txt -e '.[dev]', "
                "pyproject's [project.optional-dependencies] dev)")


def missing_dev_dependencies(config: pytest.Config) -> list[str]:
    """The test dependencies that cannot be imported (or, for pytest-qt, whose plugin is not loaded)."""
    missing = []
    for module, package in DEV_DEPENDENCIES.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(package)
    qt_plugin = any(getattr(p, "__name__", "") == "pytestqt.plugin" for p in config.pluginmanager.get_plugins())
    if "pytest-qt" not in missing and not qt_plugin:
        missing.append("pytest-qt (installed, but its plugin is not loaded: -p no:pytest-qt, or "
                       "PYTEST_DISABLE_PLUGIN_AUTOLOAD?)")
    return missing


def pytest_configure(config: pytest.Config) -> None:
    missing = missing_dev_dependencies(config)
    if missing:
        raise pytest.UsageError(f"missing test dependencies: {', '.join(missing)}. {INSTALL_HINT}")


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


@pytest.fixture(scope="session")
def sample_speaker(tmp_path_factory):
    """The embedded synthetic sample speaker (exact landmarks), generated once per test session."""
    from hierface_core.sample.speaker import make_sample_speaker

    return make_sample_speaker(tmp_path_factory.mktemp("sample"))


@pytest.fixture(scope="session")
def small_speaker(tmp_path_factory):
    """A third of the sample speaker's phrases at 128x128 (about 270 frames): for the tests of mechanics that
    train many models (cross-validation's folds, seeds and option sets), where the size of the data is not what
    is tested. About a tenth of the sample speaker's cost per model."""
    from hierface_core.sample.speaker import TRAINING_SENTENCES, make_sample_speaker

    return make_sample_speaker(tmp_path_factory.mktemp("small"), sentences=TRAINING_SENTENCES[:5], size=(128, 128))


@pytest.fixture(scope="session")
def sample_test_clip(tmp_path_factory):
    """A sentence the sample speaker's model is never trained on, with its exact landmarks."""
    from hierface_core.sample.speaker import TEST_SENTENCE, make_sample_clip

    return make_sample_clip(TEST_SENTENCE, tmp_path_factory.mktemp("clip"))


@pytest.fixture(scope="session")
def trained_sample(sample_speaker, tmp_path_factory):
    """A model trained (through the CLI) on the whole sample speaker with the paper's method and settings
    (``--paper``: the clusters the cluster views, timelines and most mechanics tests look at); returns its folder.
    hierface's defaults are trained by ``default_sample``."""
    from hierface_core import cli

    out = tmp_path_factory.mktemp("model") / "sample-model"
    code = cli.main(["train", str(sample_speaker.video_path), "--landmarks", str(sample_speaker.landmarks_path),
                     "-o", str(out), "--background-frames", "100", "--paper"])
    assert code == 0
    return out


@pytest.fixture(scope="session")
def default_sample(sample_speaker, tmp_path_factory):
    """A model trained (through the CLI, no options: hierface's defaults) on the whole sample speaker; its folder."""
    from hierface_core import cli

    out = tmp_path_factory.mktemp("model") / "default-model"
    code = cli.main(["train", str(sample_speaker.video_path), "--landmarks", str(sample_speaker.landmarks_path),
                     "-o", str(out), "--background-frames", "100"])
    assert code == 0
    return out


@pytest.fixture(scope="session")
def cv_report(small_speaker, tmp_path_factory):
    """A cross-validation through the CLI (2 folds, seed 0, three option sets: 6 models on the small speaker),
    shared by the tests of the command and the fuzz tests of the report reader: ``(folder, exit code, stdout,
    stderr)``."""
    import contextlib
    import io

    from hierface_core import cli

    out = tmp_path_factory.mktemp("cv") / "cv"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(["evaluate", "--cv", "2", str(small_speaker.video_path), "--landmarks",
                         str(small_speaker.landmarks_path), "--seeds", "0", "--no-render", "--smoothing", "3",
                         "--compare", "soft: --choice soft", "--compare", "rough: --smoothing 1", "-o", str(out)])
    return out, code, stdout.getvalue(), stderr.getvalue()

