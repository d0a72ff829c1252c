"""The answers of pose goals asked before: IK solutions kept per goal and checked again before each reuse.

A pick-and-place cell asks the same tool poses cycle after cycle; its inverse kinematics (two given seeds and the
random ones, each up to a hundred damped least-squares steps) costs far more than the search to the goals. The
memory keeps, per goal (the tool frame, the IK options but the timeout, and the pose in the base frame), the
distinct valid solutions the last full solve found. A goal asked again (the same tool and options, the pose within
a tenth of the request's tolerances of a remembered one) first checks those solutions in the request's own world:
each is descended towards the pose asked now (zero steps when it is already within the tolerances), clamped into the
joint limits and given to the request's validity check (collisions with the current scene and the attached bodies,
path constraints). Nothing remembered is ever returned unchecked.

The checked solutions are the answer, with no random seeds, only when a full solve now could not give more:
every remembered one is still valid, and either the world is the one the solve ran in (equal scene) or that solve
refused no converged attempt (no collision to clear) and was not cut short by its timeout. Otherwise a full solve
runs with the checked solutions as its first seeds, and its answer replaces the entry. The memory is bounded
(least recently used entries go first) and safe to share between concurrent requests (a lock around the table,
the solves outside it).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from ..robot.ik import IKOptions, IKResult, IKSolver, pose_error

#: Entries (goals) kept by default.
CAPACITY = 64
#: A pose counts as the remembered one within this fraction of the request's tolerances.
MATCH_FRACTION = 0.1


def _options_key(options: IKOptions) -> tuple:
    """Return the options that shape a solve's answer (all but its time budgets, which vary per request)."""
    return tuple(getattr(options, f.name) for f in dataclasses.fields(options)
                 if f.name not in ("timeout", "enough_after"))


@dataclass
class _Entry:
    placement: pin.SE3
    solutions: tuple[np.ndarray, ...]
    scene: object            # the scene the full solve ran in
    refused: int             # converged attempts the validity check refused in that solve
    complete: bool           # every seed of that solve ran (no timeout, no stop) or it reached max_solutions


@dataclass(frozen=True)
class Recall:
    """What the memory gave one request: its IK result, and how it was reached.

    how: "remembered" (the remembered solutions, all checked again, are the answer), "refreshed" (a full solve
    after a check; some remembered solution was no longer valid or the world may allow more) or "solved" (nothing
    remembered for the pose). checked / still_valid: remembered solutions checked in this world / passing.
    """

    result: IKResult
    how: str
    checked: int = 0
    still_valid: int = 0


class IKMemory:
    """Remembered IK answers per pose goal, bounded (LRU) and thread-safe."""

    def __init__(self, capacity: int = CAPACITY):
        if not isinstance(capacity, int) or capacity < 0:
            raise ValueError(f"IK memory capacity must be an integer >= 0, got {capacity!r}")
        self.capacity = capacity
        self._entries: OrderedDict[tuple, list[_Entry]] = OrderedDict()
        self._count = 0
        self._lock = threading.Lock()
        self.hits = self.refreshes = self.misses = 0

    def __len__(self) -> int:
        with self._lock:
            return self._count

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self._count = 0

    def _find(self, key: tuple, placement: pin.SE3, options: IKOptions) -> _Entry | None:
        any_orientation = options.orientation_tolerance >= math.pi
        for entry in self._entries.get(key, ()):
            distance, angle = pose_error(entry.placement, placement)
            if distance <= MATCH_FRACTION * options.position_tolerance and (
                    any_orientation or angle <= MATCH_FRACTION * options.orientation_tolerance):
                return entry
        return None

    def lookup(self, tool: str, placement: pin.SE3, options: IKOptions) -> _Entry | None:
        """Return the entry of the goal (and mark it used), or None."""
        key = (tool, _options_key(options))
        with self._lock:
            entry = self._find(key, placement, options)
            if entry is not None:
                self._entries.move_to_end(key)
            return entry

    def remember(self, tool: str, placement: pin.SE3, options: IKOptions, result: IKResult, scene,
                 complete: bool) -> None:
        """Keep the solutions of a full solve as the goal's entry (replacing an older one); drop the oldest beyond
        the capacity. Nothing is kept for a solve without solutions."""
        if self.capacity == 0 or not result.solutions:
            return
        key = (tool, _options_key(options))
        entry = _Entry(pin.SE3(placement), tuple(np.array(s.q, dtype=float) for s in result.solutions), scene,
                       result.invalid, complete)
        with self._lock:
            entries = self._entries.setdefault(key, [])
            old = self._find(key, placement, options)
            if old is not None:
                entries.remove(old)
                self._count -= 1
            entries.append(entry)
            self._count += 1
            self._entries.move_to_end(key)
            while self._count > self.capacity:
                oldest_key = next(iter(self._entries))
                oldest = self._entries[oldest_key]
                oldest.pop(0)
                self._count -= 1
                if not oldest:
                    del self._entries[oldest_key]

    def solve(self, solver: IKSolver, placement: pin.SE3, seeds: Sequence[tuple[str, Sequence[float]]],
              options: IKOptions, explain: Callable[[np.ndarray], str | None], scene,
              rng_factory: Callable[[], np.random.Generator], stop: Callable[[], bool] = lambda: False,
              clock: Callable[[], float] | None = None) -> Recall:
        """Return the IK answer of the goal: the remembered solutions checked again when they are the answer a full
        solve could give, else a full solve (seeded first with the remembered solutions still valid) remembered."""
        entry = self.lookup(solver.frame, placement, options)
        checked = still = 0
        first: list[tuple[str, np.ndarray]] = []
        if entry is not None:
            remembered = [(f"remembered solution #{k + 1}", q) for k, q in enumerate(entry.solutions)]
            check = solver.solve(placement, remembered, dataclasses.replace(options, random_seeds=0),
                                 explain=explain, stop=stop)
            checked, still = len(remembered), len(check.solutions)
            same_world = entry.scene is scene or entry.scene == scene
            if still == checked and (same_world or (entry.refused == 0 and entry.complete)):
                with self._lock:
                    self.hits += 1
                return Recall(check, "remembered", checked, still)
            first = [(f"remembered solution #{k + 1}", s.q) for k, s in enumerate(check.solutions)]
            # The check's time comes out of the solve's budget (the request's deadline holds).
            options = dataclasses.replace(options, timeout=max(1e-3, options.timeout - check.time))
        result = solver.solve(placement, list(first) + list(seeds), options, explain=explain, rng=rng_factory(),
                              stop=stop)
        complete = not stop() and (len(result.solutions) >= options.max_solutions or
                                   result.attempts >= len(first) + _valid_seeds(seeds, solver) + options.random_seeds)
        self.remember(solver.frame, placement, options, result, scene, complete)
        with self._lock:
            if entry is None:
                self.misses += 1
            else:
                self.refreshes += 1
        return Recall(result, "solved" if entry is None else "refreshed", checked, still)


def _valid_seeds(seeds, solver: IKSolver) -> int:
    """Return how many of the given seeds a solve runs (the right length, finite)."""
    count = 0
    for _, seed in seeds:
        seed = np.asarray(seed, dtype=float)
        if seed.shape == (solver.robot.dof,) and np.all(np.isfinite(seed)):
            count += 1
    return count
