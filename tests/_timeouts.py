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


@contextlib.contextmanager
def fifo_opened_after(fifo, seconds: float):
    """After ``seconds``, keep opening ``fifo`` for writing (and closing it) until the block ends.

    A reader blocked in opening a FIFO cannot be stopped by :func:`no_hang` (the open blocks in C,
    inside OpenCV or the kernel): this writer lets it go on, at end of file, so that code that opens
    a FIFO fails its test instead of stalling the suite. Code that refuses the FIFO never sees it.
    """
    import os
    import threading
    import time

    done = threading.Event()

    def writer():
        if done.wait(seconds):
            return
        while not done.is_set():
            try:   # non-blocking: succeeds only while a reader has the FIFO open or is opening it
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
            time.sleep(0.05)

    thread = threading.Thread(target=writer, daemon=True, name="fifo-writer")
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
