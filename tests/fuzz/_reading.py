"""What every fuzzed reader must do with a damaged file: a result that keeps its promises, or one clear error."""

from __future__ import annotations

from collections.abc import Callable

from hypothesis import event, note

from hierface_core.errors import HierfaceError


def read_or_refuse(read: Callable[[], object], check_error: Callable[[HierfaceError], None],
                   check_result: Callable[[object], None], example_timeout) -> None:
    """Run ``read()`` within the example's time limit.

    A :class:`HierfaceError` is recorded (hypothesis' ``note`` and ``event``) and checked with
    ``check_error``; any other exception fails the example. A result is checked with ``check_result``.
    """
    with example_timeout():
        try:
            result = read()
        except HierfaceError as exc:
            note(f"error: {type(exc).__name__}: {exc}")
            event(f"refused: {type(exc).__name__}")
            check_error(exc)
            return
    event("read")
    check_result(result)
