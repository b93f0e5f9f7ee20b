"""The application's resources: the landmark template, the icon and the desktop entry.

They live in ``resources/`` at the top of the repository, beside this package, as files a
person can read and edit (not compiled into a Qt resource bundle):

    resources/template.json       the 82-point template the editor places on a frame
    resources/icons/hierface.svg  the application icon (hierface-256.png: the same, rendered)
    resources/hierface.desktop    the desktop entry (Linux menus)
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from hierface_core.errors import HierfaceError
from hierface_core.files.landmarks import GROUPS, N_POINTS, SCHEME_NAME

#: The application's name (window titles, dialogs) and QSettings' organisation and application.
APP_NAME = "hierface"
ORGANISATION = "hierface"

#: The folder of the application's resources.
RESOURCES = Path(__file__).resolve().parent.parent / "resources"

TEMPLATE_FORMAT = "hierface-template"
TEMPLATE_VERSION = 1


class ResourceError(HierfaceError):
    """A resource of the application is missing or damaged (the installation is incomplete)."""


def resource_path(name: str) -> Path:
    """``resources/NAME``; :class:`ResourceError` when it is not there."""
    path = RESOURCES / name
    if not path.is_file():
        raise ResourceError(f"hierface's resource {path} is missing; reinstall hierface or restore the file "
                            "from the repository")
    return path


def read_template(path: str | Path) -> np.ndarray:
    """The template's 82 points ``(82, 2)`` float64 from a template file (face units, y down).

    Raises
    ------
    ResourceError
        Not a hierface template of this version, of another landmark scheme or group layout,
        or points that are not 82 finite pairs.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResourceError(f"cannot read the landmark template {path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != TEMPLATE_FORMAT or doc.get("version") != TEMPLATE_VERSION:
        raise ResourceError(f"{path} is not a version {TEMPLATE_VERSION} hierface landmark template")
    if doc.get("scheme") != SCHEME_NAME:
        raise ResourceError(f"{path} is a template of the scheme {doc.get('scheme')!r}, not {SCHEME_NAME}")
    want = {name: [g.start, g.count] for name, g in GROUPS.items()}
    if doc.get("groups") != want:
        raise ResourceError(f"{path}: its groups are not the {SCHEME_NAME} groups hierface uses")
    try:
        points = np.asarray(doc.get("points"), dtype=np.float64)
    except (TypeError, ValueError):
        points = np.zeros(0)
    if points.shape != (N_POINTS, 2) or not np.isfinite(points).all():
        raise ResourceError(f"{path}: the template must hold {N_POINTS} finite (x, y) points")
    return points


@functools.lru_cache(maxsize=1)
def template() -> np.ndarray:
    """The editor's landmark template ``(82, 2)`` (read-only), from ``resources/template.json``."""
    points = read_template(resource_path("template.json"))
    points.setflags(write=False)
    return points


def icon_path() -> Path:
    """The application icon (SVG)."""
    return resource_path("icons/hierface.svg")
