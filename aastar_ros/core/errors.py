"""Typed errors of the planning core: one class per failure kind."""

from __future__ import annotations


class AAStarError(Exception):
    """Base class of every error the planning core raises."""


class MatrixError(AAStarError, ValueError):
    """An expansion or adaptive matrix has a bad shape or bad values."""


class InvalidInputError(AAStarError, ValueError):
    """A start, goal or option is malformed (wrong length, NaN, out of range)."""


class InvalidStartError(AAStarError):
    """The start configuration fails the state validity check."""


class InvalidGoalError(AAStarError):
    """The goal configuration fails the state validity check."""


class SearchExhaustedError(AAStarError):
    """Every reachable reference point was expanded: no path exists for this matrix."""

    def __init__(self, message: str, stats: dict | None = None):
        super().__init__(message)
        self.stats = dict(stats or {})


class BudgetExceededError(AAStarError):
    """The expansion or time budget ran out before a first solution was found."""

    def __init__(self, message: str, stats: dict | None = None, reason: str = "budget"):
        super().__init__(message)
        self.stats = dict(stats or {})
        self.reason = reason  # "timeout" or "max_expansions"


class PlanCanceledError(AAStarError):
    """The caller's monitor asked the plan to stop (a cancel or a shutdown) before it ended.

    `partial` holds the best PlanResult found before the stop (anytime plans), or None.
    """

    def __init__(self, message: str, stats: dict | None = None, partial=None):
        super().__init__(message)
        self.stats = dict(stats or {})
        self.partial = partial


class MatrixFileError(AAStarError):
    """A learned-matrix file is unreadable, corrupt, or belongs to other dimensions."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem
