"""The one error type the command line reports without a traceback.

Every error a user can cause by what they typed or by a file they gave (a bad rig
file, a missing device, a log that is not a log) is a :class:`PuppetError` whose
message is one line naming the file, field or device and what to do about it.
"""

from __future__ import annotations


class PuppetError(Exception):
    """A user-facing error: ``str(err)`` is one line, no traceback is shown."""


class FileFormatError(PuppetError, ValueError):
    """A data file (rig, character, take, device log, config) is malformed.

    The message names the file and, where known, the line or field
    (e.g. ``walk.json: keys[3].rotations.l_knee: determinant 0.31, not a rotation``).
    """

    def __init__(self, path, problem: str, field: str | None = None, line: int | None = None):
        where = str(path)
        if line is not None:
            where += f":{line}"
        if field:
            where += f": {field}"
        super().__init__(f"{where}: {problem}")
        self.path = path
        self.field = field
        self.line = line
        self.problem = problem


class DeviceError(PuppetError):
    """A device cannot be opened or used (missing, not permitted, no answer)."""
