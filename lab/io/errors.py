"""The one error type that every motion loader raises for bad input."""

from __future__ import annotations

import os


class MotionFormatError(ValueError):
    """A motion file is missing, unreadable or malformed.

    The message always names the file and the problem, e.g.
    ``walk.npz: key 'poses' has shape (10, 7); expected (T, 156) or (T, 165)``.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
