"""One exception family for problems a user can act on.

The CLI prints these as a single line (no traceback) and exits non-zero; everything else is a bug.
"""

from __future__ import annotations


class VgtrajError(Exception):
    """A problem with the user's input or environment, phrased so they can fix it."""


class InputError(VgtrajError):
    """A file or record that cannot be read: names the file, the record and the problem."""

    def __init__(self, path, problem: str, record: int | str | None = None):
        self.path = str(path)
        self.record = record
        self.problem = problem
        where = self.path if record is None else f"{self.path} [record {record}]"
        super().__init__(f"{where}: {problem}")
