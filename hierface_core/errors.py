"""Typed errors a user can cause, and the warning a user should see.

Every error carries a message that says what was wrong and what to do, in one line.
Longer material (ffmpeg's own output, say) goes in ``details``: the CLI prints it only
with ``--verbose``. The CLI prints ``str(error)`` and exits non-zero; the GUI shows it in
a dialog.
"""


class HierfaceError(Exception):
    """Base of every error hierface raises for bad input or bad files.

    Parameters
    ----------
    message : str
        One line: what was wrong and what to do.
    details : str, optional
        Supporting text (a tool's output), shown on request.
    """

    exit_code = 2

    def __init__(self, message: str = "", details: str | None = None):
        super().__init__(message)
        self.details = details


class InputFileError(HierfaceError):
    """A file the user named is missing, unreadable or of the wrong kind."""


class VideoError(InputFileError):
    """A video could not be decoded, or its frame rate or size is unusable."""


class AudioError(InputFileError):
    """Audio is missing, undecodable, too short or at an unsupported rate."""


class LandmarkError(InputFileError):
    """A landmark file does not fit the template or the video (counts, NaN, bounds)."""


class ReportError(InputFileError):
    """An evaluation report folder is not a hierface report, is damaged, or of a newer version."""


class ModelFileError(HierfaceError):
    """A model or project file is corrupt, truncated, or of a newer format version."""


class OutputError(HierfaceError):
    """An output path is refused: it is an input, or holds something hierface did not write, or is unwritable."""


class ConfigError(HierfaceError, ValueError):
    """An option or setting is out of its range or of the wrong type (a ValueError too: a bad value)."""


class TrainingError(HierfaceError):
    """The corpus cannot support the requested model (too few frames, degenerate data)."""


class Cancelled(HierfaceError):
    """Long work was stopped by the user (Ctrl-C or the GUI's cancel button)."""

    exit_code = 130


class InputWarning(UserWarning):
    """An input was accepted but is not what it claims (a truncated file, a shortened video).

    Issued with :func:`warnings.warn`; the CLI prints each as one ``warning:`` line and the
    GUI shows it beside the result.
    """
