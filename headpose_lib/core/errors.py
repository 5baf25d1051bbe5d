"""One error type for bad input: its message is one line that names the file and the problem."""

from __future__ import annotations

import os


class HeadposeError(Exception):
    """Bad input: the message is one line that names the file and the problem."""

    def __init__(self, path: str | os.PathLike | None, problem: str):
        self.path = None if path is None else str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)
