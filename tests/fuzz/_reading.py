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


def suite_examples(n: int):
    """Settings for a test whose examples cost more than most (a widget drawn, plots encoded): ``n`` examples
    under the suite's profile ("default"), the profile's own count under any other (10,000 under "bench")."""
    import os

    from hypothesis import settings

    if os.environ.get("HIERFACE_FUZZ_PROFILE", "default") != "default" or os.environ.get("HIERFACE_FUZZ_EXAMPLES"):
        return settings(max_examples=settings.default.max_examples)
    return settings(max_examples=n)
