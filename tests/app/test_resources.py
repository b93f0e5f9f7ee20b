"""The application's resources (resources/): the landmark template, the icon, the desktop entry."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import tomllib

from app import resources as R
from app.editor.workspace import template_points
from hierface_core.files.landmarks import GROUPS, N_POINTS

REPO = Path(__file__).resolve().parents[2]


def _centroid(points, group):
    g = GROUPS[group]
    return points[g.start:g.start + g.count].mean(0)


def test_the_template_is_an_upright_frontal_face_in_the_scheme_order():
    """Left eye left of the right one, brows above eyes above the nose tip above the mouth above the chin."""
    p = R.template()
    assert p.shape == (N_POINTS, 2) and np.isfinite(p).all()
    assert _centroid(p, "eye_left")[0] < _centroid(p, "eye_right")[0]
    ys = [_centroid(p, g)[1] for g in ("brow_left", "eye_left", "lip_outer")]
    assert ys == sorted(ys)
    chin = p[GROUPS["jaw"].start + GROUPS["jaw"].count // 2]
    assert chin[1] > _centroid(p, "lip_outer")[1]
    # the inner lip lies inside the outer lip's bounding box
    outer = p[62:74]
    inner = p[74:82]
    assert (inner.min(0) >= outer.min(0)).all() and (inner.max(0) <= outer.max(0)).all()
    # units: inter-ocular distance 1
    assert np.linalg.norm(_centroid(p, "eye_left") - _centroid(p, "eye_right")) == pytest.approx(1.0, abs=0.01)


def test_the_editor_places_the_template_file(tmp_path, monkeypatch):
    """template_points reads resources/template.json: a changed file changes the placed template."""
    folder = tmp_path / "resources"
    shutil.copytree(R.RESOURCES, folder)
    doc = json.loads((folder / "template.json").read_text())
    doc["points"][70] = [doc["points"][70][0], doc["points"][70][1] + 0.5]  # drop one lip point
    (folder / "template.json").write_text(json.dumps(doc))
    before = template_points((0, 0, 400, 300))
    monkeypatch.setattr(R, "RESOURCES", folder)
    R.template.cache_clear()
    try:
        after = template_points((0, 0, 400, 300))
    finally:
        R.template.cache_clear()
    moved = np.flatnonzero(np.abs(after - before).max(1) > 1e-6)
    assert 70 in moved
    # placed upright, centred, TEMPLATE_HEIGHT of the view tall
    assert np.allclose(0.5 * (before.min(0) + before.max(0)), (200, 150))


@pytest.mark.parametrize("damage, message", [
    (lambda d: d.update(points=d["points"][:81]), "82 finite"),
    (lambda d: d["points"][3].__setitem__(0, float("nan")), "82 finite"),
    (lambda d: d["groups"].update(jaw=[0, 16]), "groups"),
    (lambda d: d.update(scheme="ibug68"), "scheme"),
    (lambda d: d.update(version=2), "version 1"),
])
def test_a_damaged_template_is_a_clear_error(tmp_path, damage, message):
    doc = json.loads((R.RESOURCES / "template.json").read_text())
    damage(doc)
    path = tmp_path / "template.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(R.ResourceError, match=message):
        R.read_template(path)


def test_a_missing_resource_names_itself(tmp_path, monkeypatch):
    monkeypatch.setattr(R, "RESOURCES", tmp_path)
    with pytest.raises(R.ResourceError, match="template.json is missing"):
        R.resource_path("template.json")


def test_the_icon_loads_and_the_desktop_entry_starts_the_gui(qapp):
    from PySide6.QtGui import QIcon

    icon = QIcon(str(R.icon_path()))
    assert not icon.isNull()
    assert not icon.pixmap(64, 64).toImage().isNull()
    entry = (R.RESOURCES / "hierface.desktop").read_text().splitlines()
    fields = dict(line.split("=", 1) for line in entry if "=" in line)
    assert fields["Type"] == "Application" and fields["Icon"] == "hierface"
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["gui-scripts"]
    assert fields["Exec"].split()[0] in scripts
