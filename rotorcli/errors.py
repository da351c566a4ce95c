"""Errors that the command line turns into exit codes.

``InputError`` (exit 2): the user's input is wrong (a YAML field, a value out of range, a
corrupted or mismatched HDF5 file). ``CheckFailed`` (exit 1): the computation ran but its
result failed its check (unstable, not converged).
"""

from __future__ import annotations


class RotorError(Exception):
    """Base class of the errors the CLI reports without a traceback."""

    exit_code = 2


class InputError(RotorError):
    """Bad input: names the file, the field or dataset, the value and what is allowed."""

    exit_code = 2

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        where = []
        if file:
            where.append(str(file))
        if field:
            where.append(field)
        prefix = ": ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class CheckFailed(RotorError):
    """The computation ran but the result failed its check."""

    exit_code = 1


class OutputError(InputError):
    """An output that cannot be written (exit 2): a path the stage refuses before computing
    (a folder, one of its inputs, an unwritable or missing folder, a name too long), or a
    write that failed (disk full, I/O error). The previous file is left as it was."""

    exit_code = 2
