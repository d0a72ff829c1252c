"""Typed errors of the experience layer."""

from __future__ import annotations

from ..core.errors import AAStarError


class RoadmapError(AAStarError):
    """Base class of the roadmap's errors."""


class RoadmapStoreError(RoadmapError):
    """A roadmap store is unreadable, corrupt, or belongs to another robot or joint set."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)
        self.problem = problem
