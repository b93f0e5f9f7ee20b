"""Mutated hierarchy files (``--hierarchy FILE.json``, a project's or a model's tree) give a valid Hierarchy or a
one-line ConfigError, never another exception.

The seed is the ``full`` preset as :meth:`Hierarchy.to_dict` writes it (five nodes, three levels). The damage:
truncated or byte-edited files, and a value anywhere replaced by one of another type or range (null parents,
huge integers, NaN, long or path-like names), a key deleted or added.
"""

from __future__ import annotations

import json
import math

import pytest
from _reading import read_or_refuse
from hypothesis import given
from hypothesis import strategies as st

from hierface_core.errors import ConfigError, HierfaceError
from hierface_core.files.hierarchy import HIERARCHIES, NODE_NAME, Hierarchy, hierarchy_from_argument
from hierface_core.files.landmarks import N_POINTS


@pytest.fixture(scope="module")
def seed():
    return HIERARCHIES["full"].to_dict()


def _check_error(exc: HierfaceError) -> None:
    assert isinstance(exc, ConfigError), type(exc)
    msg = str(exc)
    assert msg and "\n" not in msg and len(msg) < 2000, f"not a short one-line message: {msg!r:.300}"


def _check_hierarchy(h) -> None:
    assert isinstance(h, Hierarchy) and 1 <= len(h.nodes) <= 32
    assert len(h.root.points) == N_POINTS and h.root.parent is None
    names = [n.name for n in h.nodes]
    assert len(set(names)) == len(names) and all(NODE_NAME.fullmatch(n) for n in names)
    for n in h.nodes:
        assert math.isfinite(n.margin) and math.isfinite(n.texture_scale)
        if n.parent is not None:
            assert set(n.points.tolist()) <= set(h[n.parent].points.tolist())
    h.leaves_up()                                 # every parent reachable
    assert Hierarchy.from_dict(json.loads(json.dumps(h.to_dict()))) == h


def _read(tmp_path_factory, data: bytes, example_timeout) -> None:
    path = tmp_path_factory.getbasetemp() / "fuzz-hierarchy.json"
    path.write_bytes(data)
    read_or_refuse(lambda: hierarchy_from_argument(path), _check_error, _check_hierarchy, example_timeout)


@given(data=st.data())
def test_truncated_or_byte_edited_hierarchy_file(data, seed, mutations, example_timeout, tmp_path_factory):
    text = json.dumps(seed, indent=1).encode()
    _read(tmp_path_factory, data.draw(mutations.truncated(text) | mutations.edited_bytes(text)), example_timeout)


@given(data=st.data())
def test_value_mutated_hierarchy_file(data, seed, mutations, example_timeout, tmp_path_factory):
    _read(tmp_path_factory, data.draw(mutations.mutated_json(seed)).encode("utf-8"), example_timeout)
