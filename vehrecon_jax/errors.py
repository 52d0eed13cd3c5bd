"""The one exception type for bad input: it always names the file (or key) and the problem."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad input data or configuration.

    The message always starts with the offending file (or config key) so that a batch run can log
    one line per failed frame that a person can act on.
    """

    def __init__(self, source: str | Path | None, problem: str):
        self.source = None if source is None else str(source)
        self.problem = problem
        super().__init__(problem if source is None else f"{source}: {problem}")
