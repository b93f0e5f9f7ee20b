"""``no_hang``: fail a block that runs too long instead of stalling the suite (a reader that blocks or loops).

Importable from every test folder: pytest puts ``tests/`` (the folder of the top conftest) on sys.path.
"""

from __future__ import annotations

import contextlib
import signal

import pytest


@contextlib.contextmanager
def no_hang(seconds: float = 10.0, what: str = "reading"):
    """Fail the test (``pytest.fail``) when the block takes longer than ``seconds`` (main thread, SIGALRM)."""
    def expired(signum, frame):
        pytest.fail(f"{what} took more than {seconds:g} s: it blocks or loops", pytrace=False)

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
