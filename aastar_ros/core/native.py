"""The compiled backend of the search: `aastar_native`, built by the set-up beside this package.

`NativeSearch` has the methods and attributes of `search.Search` and gives the same answers: the compiled
module transcribes the reference operation for operation (see native/src/search.cpp). The checks it calls are
the callables given, or, when both are bound methods of an object with a `validity_capsule()` (the robot layer's
compiled checker), that object's compiled checks directly, with no Python per check. A guide is called the
same way: an object with a `native_guide()` that returns a capsule is evaluated without Python.

`available()` says whether the module is installed; `run.search_backend` picks it for backend "auto" when it is.
"""

from __future__ import annotations

import math

import numpy as np

from .search import Clock, _Counters

_module = None
_error: str | None = None


def _load():
    global _module, _error
    if _module is None and _error is None:
        try:
            from aastar_native import _search

            _module = _search
        except ImportError as exc:
            _error = f"{type(exc).__name__}: {exc}"
    return _module


def available() -> bool:
    """Return whether the compiled search imports."""
    return _load() is not None


def import_error() -> str | None:
    """Return why the compiled search does not import (None when it does)."""
    _load()
    return _error


def validity_capsule(is_state_valid, is_motion_valid):
    """Return (capsule, owner) of compiled checks behind the two callables, or (None, None)."""
    owner = getattr(is_state_valid, "__self__", None)
    if owner is None or getattr(is_motion_valid, "__self__", None) is not owner:
        return None, None
    if getattr(is_state_valid, "__name__", "") != "is_state_valid" or \
            getattr(is_motion_valid, "__name__", "") != "is_motion_valid":
        return None, None
    make = getattr(owner, "validity_capsule", None)
    capsule = make() if callable(make) else None
    return (capsule, owner) if capsule is not None else (None, None)


class _NativeCounters:
    """The counters of a compiled search, read as `search._Counters` are."""

    __slots__ = ("_s",)

    def __init__(self, native):
        self._s = native

    @property
    def expansions(self) -> int:
        return self._s.expansions

    @property
    def state_checks(self) -> int:
        return self._s.state_checks

    @property
    def motion_checks(self) -> int:
        return self._s.motion_checks

    @property
    def generated(self) -> int:
        return self._s.generated

    def as_dict(self):
        return _Counters.as_dict(self)


class NativeSearch:
    """One direction of one plan, compiled (arguments as `search.Search`)."""

    def __init__(self, lattice, start: np.ndarray, goals: np.ndarray, is_state_valid, is_motion_valid, options,
                 clock: Clock | None = None, guide=None, reverse: bool = False):
        module = _load()
        if module is None:
            raise ImportError(f"the compiled search is not installed: {_error}")
        self.lattice, self.options, self.guide, self.reverse = lattice, options, guide, reverse
        self.start = np.ascontiguousarray(start, dtype=float)
        self.goals = np.ascontiguousarray(np.atleast_2d(goals), dtype=float)
        self.clock = clock if clock is not None else Clock()
        quantum = options.quantum
        offs = np.ascontiguousarray([(goal - self.start) / quantum for goal in self.goals], dtype=float)
        keys = []
        for i, off in enumerate(offs):
            key = np.rint(off)
            if np.all(np.abs(key - off) < 1e-6):
                keys.append((i, [int(v) for v in key]))
        steps = float(options.connect_steps)
        capsule, self._owner = validity_capsule(is_state_valid, is_motion_valid)
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        self._s = module.Search(
            np.ascontiguousarray(lattice.steps, dtype=np.int64), f64(lattice.costs), f64(lattice.duals_q),
            f64(lattice.duals), f64(lattice.dual_steps), bool(lattice.exact), lattice, float(quantum), self.start,
            self.goals, offs, keys, math.isinf(steps), f64(lattice.reach_lo * steps), f64(lattice.reach_hi * steps),
            int(options.guide_after), int(options.guide_turns), bool(reverse), capsule,
            None if capsule is not None else is_state_valid, None if capsule is not None else is_motion_valid,
            guide, self.clock)
        self.count = _NativeCounters(self._s)

    # -- the interface of search.Search -------------------------------------------------------------
    @property
    def solved(self) -> bool:
        return self._s.solved

    @property
    def goal_index(self) -> int:
        return self._s.goal_index

    @property
    def goal_g(self) -> float:
        return self._s.goal_g

    @property
    def pause_at(self):
        value = self._s.pause_at
        return None if value < 0 else value

    @pause_at.setter
    def pause_at(self, value):
        self._s.pause_at = -1 if value is None else int(value)

    @property
    def limit_at(self):
        value = self._s.limit_at
        return None if value < 0 else value

    @limit_at.setter
    def limit_at(self, value):
        self._s.limit_at = -1 if value is None else max(0, int(value))

    def begin(self, eps: float) -> None:
        self._s.begin(float(eps))

    def improve(self, eps: float):
        return self._s.improve(float(eps))

    def reopen(self, eps: float) -> None:
        self._s.reopen(float(eps))

    def know_connect(self, goal: int, ok: bool) -> None:
        self._s.know_connect(int(goal), bool(ok))

    def frontier_bound(self) -> float:
        return self._s.frontier_bound()

    def extract(self):
        path, rows = self._s.extract()
        return np.array(path), tuple(int(r) for r in rows)

    def path_cost(self, path: np.ndarray, rows: tuple) -> float:
        from .search import Search

        return Search.path_cost(self, path, rows)
