"""One exception hierarchy. The CLI turns every :class:`IaktError` into a one-line message.

``UsageError`` (and its subclasses, :class:`ResourceError` among them) exit with code 2; a
:class:`SimulationFault` exits with 1; :class:`Interrupted` (SIGINT, SIGTERM) with 130, as
:class:`InterruptedAtOnce` (a second signal, a KeyboardInterrupt).
"""

from __future__ import annotations

import errno


class IaktError(Exception):
    """Base class of every error this package raises on purpose."""

    exit_code = 1


class UsageError(IaktError):
    """Bad input from the user: option values, files, shapes. Exit code 2."""

    exit_code = 2


class InvalidChoiceError(UsageError):
    """A value outside a fixed set; the message lists the valid choices."""

    def __init__(self, what: str, value: object, choices: list[str] | tuple[str, ...]) -> None:
        super().__init__(f"unknown {what} {value!r}; valid choices: {', '.join(choices)}")


class ConfigError(UsageError):
    """A config field with a bad value; the message names the field."""


class InputFileError(UsageError):
    """An input file that is missing, unreadable, truncated or malformed; names the file."""


class EmptyLogError(InputFileError):
    """A log its run marked incomplete before it recorded a path (an interrupt between two
    demonstrations): a batch of logs leaves it out with a note, ``--strict`` refuses it."""


class ShapeError(UsageError):
    """An array with the wrong shape or non-finite values; names the array and its shape."""


class ModelFileError(UsageError):
    """A corrupted, incomplete or unknown-version model file."""


class SimulationFault(IaktError):
    """The simulation became invalid (NaN, unstable contact). Names demo and time."""


class RunFailed(IaktError):
    """A run that ended without doing its task (time cap, phase short of its end, contact lost).
    Its log is closed as incomplete with the reason. Exit code 1."""


class OutputPathError(UsageError):
    """An output path that cannot be written, is in use, or would mix with an earlier run."""


class ResourceError(UsageError):
    """The system refused a resource the command needed: no space left on the device, a disk
    quota or file-size limit, a name too long, memory (:func:`resource_error`). Exit code 2; the
    logs written so far are kept (an MCAP log as ``.incomplete.mcap``)."""


# the OSErrors that are the system's limits, not a fault of iakt's, and what each means
RESOURCE_ERRNOS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large for the file-size limit",
    errno.ENAMETOOLONG: "file name too long",
    errno.ENOMEM: "out of memory",
}


def resource_error(exc: BaseException) -> ResourceError | None:
    """``exc`` as a :class:`ResourceError` naming the limit (and the file, when the OSError names
    one), or None when it is no resource fault."""
    if isinstance(exc, MemoryError):
        return ResourceError("out of memory (MemoryError)")
    if isinstance(exc, OSError) and exc.errno in RESOURCE_ERRNOS:
        where = f": {exc.filename}" if exc.filename else ""
        return ResourceError(f"{RESOURCE_ERRNOS[exc.errno]} ({errno.errorcode[exc.errno]}){where}")
    return None


class Interrupted(IaktError):
    """SIGINT or SIGTERM: the run stopped at a tick boundary; its logs are closed and kept."""

    exit_code = 130
    MESSAGE = "interrupted; the logs written so far are kept"

    def __init__(self, signal_name: str = "", message: str = MESSAGE) -> None:
        super().__init__(message)
        self.signal_name = signal_name


class InterruptedAtOnce(KeyboardInterrupt):
    """A second SIGINT or SIGTERM while the first is pending ("press Ctrl-C twice"): raised
    wherever the program is, so, like Python's own KeyboardInterrupt, it is no :class:`Exception`:
    an ``except Exception`` that names a file's error (a reader's, a library's) lets it through.
    Exit code 130, as :class:`Interrupted`."""

    exit_code = 130

    def __init__(self, signal_name: str = "") -> None:
        super().__init__(Interrupted.MESSAGE)
        self.signal_name = signal_name
