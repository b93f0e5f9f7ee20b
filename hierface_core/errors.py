"""Typed errors a user can cause.

Every error carries a message that says what was wrong and what to do. The CLI
prints ``str(error)`` and exits non-zero; the GUI shows it in a dialog.
"""


class HierfaceError(Exception):
    """Base of every error hierface raises for bad input or bad files."""

    exit_code = 2


class InputFileError(HierfaceError):
    """A file the user named is missing, unreadable or of the wrong kind."""


class VideoError(InputFileError):
    """A video could not be decoded, or its frame rate or size is unusable."""


class AudioError(InputFileError):
    """Audio is missing, undecodable, too short or at an unsupported rate."""


class LandmarkError(InputFileError):
    """A landmark file does not fit the template or the video (counts, NaN, bounds)."""


class ModelFileError(HierfaceError):
    """A model or project file is corrupt, truncated, or of a newer format version."""


class TrainingError(HierfaceError):
    """The corpus cannot support the requested model (too few frames, degenerate data)."""


class Cancelled(HierfaceError):
    """Long work was stopped by the user (Ctrl-C or the GUI's cancel button)."""

    exit_code = 130
