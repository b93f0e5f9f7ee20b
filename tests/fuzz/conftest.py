"""Hypothesis settings profiles of the fuzz tests, and a guard against readers that hang.

Profiles, chosen by the environment variable ``HIERFACE_FUZZ_PROFILE`` (default ``"default"``):

``default``
    50 examples per test (new ones every run: no database; bench/fuzz_readers.py runs 10,000), no deadline (a slow
    example is not a failure), the too-slow health check off. What ``pytest tests`` runs.
``bench``
    10,000 examples per test, otherwise as ``default``; ``bench/fuzz_readers.py`` runs it.

``HIERFACE_FUZZ_EXAMPLES=N`` (set) runs N examples per test instead, otherwise as ``default``: a campaign in
batches, each with its own statistics.

Neither keeps an example database (nothing is written into the repository); a failure
prints the falsifying example and a ``@reproduce_failure`` blob to replay it.

The ``example_timeout`` fixture gives ``example_timeout(seconds)``, a context manager
that fails the current example (``pytest.fail``, which Hypothesis shrinks like any
failure and which a reader's ``except Exception`` cannot swallow) when its block runs
longer than ``seconds``: a reader that blocks or loops fails instead of stalling the run.

The ``mutations`` fixture gives the strategies that damage a valid file (draw them with
``st.data()``): ``truncated(seed)`` and ``edited_bytes(seed)`` over its bytes,
``mutated_json(doc)`` over its parsed JSON document (a value anywhere replaced by one of
another type or range, a key deleted or added, a list entry removed or repeated; the
text may hold a 5000-digit number or 5000-deep nesting) and ``json_values()``.
"""

from __future__ import annotations

import copy
import json
import os
from types import SimpleNamespace

import pytest

from _timeouts import no_hang

try:
    from hypothesis import HealthCheck, settings
    from hypothesis import strategies as st
except ImportError:  # a test dependency: a failure with the fix, never a skip (tests/conftest.py checks the rest)
    raise pytest.UsageError("missing test dependency: hypothesis. ./hf test installs it (or: .venv/bin/python -m "
                            "pip install -c constraints.txt -e '.[dev]')") from None

settings.register_profile("default", max_examples=50, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow], database=None, print_blob=True)
settings.register_profile("bench", settings.get_profile("default"), max_examples=10_000)
if os.environ.get("HIERFACE_FUZZ_EXAMPLES"):   # a campaign of its own size (a time-boxed run in batches)
    settings.register_profile("examples", settings.get_profile("default"),
                              max_examples=int(os.environ["HIERFACE_FUZZ_EXAMPLES"]))
settings.load_profile("examples" if os.environ.get("HIERFACE_FUZZ_EXAMPLES")
                      else os.environ.get("HIERFACE_FUZZ_PROFILE", "default"))

#: Seconds one example may run before it fails as a hang.
EXAMPLE_TIMEOUT_S = 10.0


def _timeout(seconds: float = EXAMPLE_TIMEOUT_S):
    return no_hang(seconds, "one example")


@pytest.fixture(scope="session")
def example_timeout():
    """``example_timeout(seconds=10)``: a context manager that fails the example when it runs too long."""
    return _timeout


# ------------------------------------------------------------------------- mutation strategies

#: Placeholders ``mutated_json`` may put in a document; ``json_text`` turns them into text no
#: ``json.dumps`` can write: a 5000-digit number and nesting 5000 deep.
HUGE_NUMBER = "\x00hierface-fuzz-huge-number\x00"
DEEP_NESTING = "\x00hierface-fuzz-deep-nesting\x00"

_INTERESTING_TEXT = ["", "1", "25", "nan", "confirmed", "automatic", "empty", ".", "..", "/", "../x",
                     "/dev/zero", "a\x00b", "x" * 300, "face", "jaw", "lip_outer"]
_INTERESTING_INTS = [-(2**63), -(10**12), -1, 0, 1, 2, 3, 4, 5, 6, 81, 82, 100, 2**31, 2**63, 10**9, 360_001,
                     10**400, -(10**400)]
_INTERESTING_FLOATS = [float("nan"), float("inf"), float("-inf"), -0.0, 0.5, 1.0, 2.5, 25.0, -3.0, 1e308, 1e-308]


def json_values():
    """Replacement values of every JSON type, small and extreme."""
    scalars = st.one_of(
        st.none(), st.booleans(),
        st.sampled_from(_INTERESTING_TEXT), st.text(max_size=8),
        st.sampled_from(_INTERESTING_INTS), st.integers(-5, 100),
        st.sampled_from(_INTERESTING_FLOATS), st.floats(allow_nan=True, allow_infinity=True),
        st.just(HUGE_NUMBER), st.just(DEEP_NESTING),
    )
    return st.one_of(
        scalars,
        st.lists(scalars, max_size=4),
        st.lists(st.lists(st.integers(-1, 90) | st.floats(-1, 90), min_size=0, max_size=3), max_size=3),
        st.dictionaries(st.sampled_from(["frame", "points", "state", "x", "name", "groups", "rect", "0"]),
                        scalars, max_size=3),
    )


def json_text(doc) -> str:
    """``doc`` as JSON text, with the placeholders of :data:`HUGE_NUMBER` and :data:`DEEP_NESTING` expanded."""
    text = json.dumps(doc)
    return (text.replace(json.dumps(HUGE_NUMBER), "9" * 5000)
                .replace(json.dumps(DEEP_NESTING), "[" * 5000 + "]" * 5000))


def _pick(draw, doc):
    """``(container, key)`` somewhere in ``doc``, found by descending from the root (None: no container)."""
    node, picked = doc, None
    while isinstance(node, (dict, list)) and node:
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        key = draw(st.sampled_from(keys))
        picked = (node, key)
        node = node[key]
        if draw(st.integers(0, 3)) == 0:      # stop here one time in four
            break
    return picked


@st.composite
def mutated_json(draw, doc, max_edits: int = 3):
    """JSON text of a copy of ``doc`` with 1 to ``max_edits`` edits anywhere in it."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, max_edits))):
        picked = _pick(draw, doc)
        if picked is None:
            doc = draw(json_values())
            continue
        parent, key = picked
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "repeat", "add_key"]))
        if op == "replace":
            parent[key] = draw(json_values())
        elif op == "delete":
            del parent[key]
        elif op == "repeat":
            if isinstance(parent, list):
                parent.insert(key, copy.deepcopy(parent[key]))
            else:
                parent[key + "_"] = copy.deepcopy(parent[key])
        else:
            target = parent if isinstance(parent, dict) else (parent[key] if isinstance(parent[key], dict) else None)
            if target is not None:
                target[draw(st.sampled_from(["frame", "state", "extra", "n_frames", "fps", "rect"]))] = \
                    draw(json_values())
    return json_text(doc)


@st.composite
def truncated(draw, seed: bytes):
    """``seed`` cut at a random byte (never whole)."""
    return seed[:draw(st.integers(0, max(0, len(seed) - 1)))]


@st.composite
def edited_bytes(draw, seed: bytes, max_edits: int = 8):
    """``seed`` with 1 to ``max_edits`` bytes flipped, inserted, deleted or replaced."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, max_edits))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "replace"]))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "insert" or not data:
            data[pos:pos] = draw(st.sampled_from([b"{", b"}", b"[", b"]", b",", b'"', b"-", b"9" * 400, b"\xff",
                                                  b"\x00", b"e9", b"NaN"]) | st.binary(min_size=1, max_size=4))
        elif op == "flip":
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 16))]
        else:
            data[pos] = draw(st.integers(0, 255))
    return bytes(data)


@pytest.fixture(scope="session")
def mutations():
    """The mutation strategies of this module (see the module docstring)."""
    return SimpleNamespace(truncated=truncated, edited_bytes=edited_bytes, mutated_json=mutated_json,
                           json_values=json_values, json_text=json_text)
