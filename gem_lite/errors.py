"""The kit's errors: one base class, so that the command line knows what to report and what is a bug.

Every error gem_lite raises on purpose derives from ``GemLiteError``, and its message names what
was wrong and what to do. ``gem-lite`` prints such an error as one line and exits with status 2;
any other exception is a bug in the kit and keeps its traceback. Each subclass also derives from
the built-in exception it refines, so ``except ValueError`` in a notebook keeps working.

| class | also a | raised when |
|---|---|---|
| InputError | ValueError | an argument, setting or phrase is invalid |
| DataError | ValueError | a file on disk is corrupt, of another format, or belongs elsewhere |
| MissingError | FileNotFoundError | a file or folder the kit needs does not exist |
| StateError | RuntimeError | the call is not possible now (closed environment, episode over) |
| WriteError | OSError | a file cannot be written (disk full, no permission) |
"""
from __future__ import annotations


class GemLiteError(Exception):
    """Base of every error the kit raises on purpose; the message says what to do."""


class InputError(GemLiteError, ValueError):
    """An argument, setting or phrase is invalid."""


class DataError(InputError):
    """A file on disk is corrupt, of another format, or belongs to another task or run."""


class MissingError(GemLiteError, FileNotFoundError):
    """A file or folder the kit needs does not exist."""


class StateError(GemLiteError, RuntimeError):
    """The call is not possible in the current state."""


class WriteError(GemLiteError, OSError):
    """A file could not be written."""


__all__ = ["DataError", "GemLiteError", "InputError", "MissingError", "StateError", "WriteError"]
