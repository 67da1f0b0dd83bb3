"""The one exception root for user errors (bad config, bad argument, bad input file).

The CLI turns an :class:`EhssError` into one line on stderr and its :attr:`~EhssError.exit_code`:
2 for what the user gave (a bad config, argument or input file), 1 for an :class:`IOFailure`
(the system failed a read or write: a full disk, an I/O error, a folder where a file goes).
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class EhssError(Exception):
    """A user-facing error: the message names what was wrong and what is allowed."""

    exit_code = 2


class IOFailure(EhssError):
    """A file could not be written (or read) for a reason of the system, not of the input: a
    full disk, an I/O error, a folder where the file goes. The message names the file."""

    exit_code = 1


class InputFileError(EhssError):
    """An input file that is missing, not a regular file, too big or not text; ``path`` and
    ``detail`` let a caller name it under its own key (``plant.flow_table: ...``)."""

    def __init__(self, path: str, detail: str) -> None:
        super().__init__(f"{path}: {detail}")
        self.path = path
        self.detail = detail


class ConfigError(EhssError):
    """A configuration value is missing, unknown, of the wrong type or physically impossible."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key
        self.detail = message


class DesignError(ConfigError):
    """The config is valid on its own but admits no overflow-free fixed-point design."""


class DeprecatedKeyWarning(FutureWarning):
    """A config key under its old name: still read, to be written under its new one.

    A FutureWarning (shown by default, once per message), since it is meant for the user who
    wrote the config, not for a developer; the CLI prints it as one ``ehss: warning:`` line."""


class BusLoadWarning(UserWarning):
    """The CAN message set fits its bus but takes more of it than ``can.max_bus_load``: other
    traffic on the bus may delay the frames. The CLI prints it as one ``ehss: warning:`` line."""
