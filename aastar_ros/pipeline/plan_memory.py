"""The answers of pose-goal plans asked before: the answered path and its timed trajectory kept per task, checked
again in the request's own world before each reuse.

A pose goal has several IK solutions, and a search with several goals is the plain search's alone (the roadmap
answers one goal at a time, robot/experience.py), so a pick-and-place cell that asks the same transfer and the same
way back cycle after cycle searched, shortcut and timed them afresh every time, for the same path. The memory keeps,
per task (the start, the goals the IK gave, the path constraints, the scaled limits and the trajectory options),
the path the pipeline answered (its shortcut path), the goal it reached and its timed trajectory. A task asked again
(the start equal on every joint, the same number of goals each within GOAL_TOLERANCE_RAD of a remembered one, in
order) is answered from it only after:

- every state of the path passes the request's state check (the current scene, the attached bodies, the path
  constraints as the search keeps them) and every segment its motion check, as the search accepted them;
- the trajectory's replay check (robot/trajectory.verify_trajectory: limits, rates, jerk, every replayed state
  against the request's checker) passes in this world; when it does not, the checked path is timed again.

Any failing state or motion check makes the task planned afresh (and remembered in place of the old answer).
Nothing remembered is ever returned unchecked. The memory is bounded (least recently used tasks go first) and safe
to share between concurrent requests (a lock around the table, the checks outside it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot.trajectory import JointLimits, Trajectory, TrajectoryOptions, jerk_limits, verify_trajectory
from .memory import LruTable, same_limits

#: Tasks kept by default.
CAPACITY = 64
#: A goal counts as the remembered one within this much on every joint [rad] (the IK memory's check of a
#: remembered solution may move it by a rounding error; the pipeline checks the path's end against the pose).
GOAL_TOLERANCE_RAD = 1e-6


@dataclass
class _Entry:
    key: tuple
    start: np.ndarray
    goals: np.ndarray               # (k, dof), in the request's order
    goal_index: int                 # the goal the path reaches
    path: np.ndarray                # (n, dof), the answered (shortcut) path, path[-1] == goals[goal_index]
    cost: float
    trajectory: Trajectory
    limits: JointLimits
    trajectory_options: TrajectoryOptions


@dataclass(frozen=True)
class PlanRecall:
    """A remembered answer checked again: the path, the goal it reaches (index into the request's goals), its cost
    and its trajectory (None: the replay check failed in this world, time the path again); checks: the state and
    motion checks made."""

    path: np.ndarray
    goal_index: int
    cost: float
    trajectory: Trajectory | None
    checks: int
    why: str = ""


class PlanMemory(LruTable):
    """Remembered pose-goal plans, bounded (LRU) and thread-safe."""

    def __init__(self, capacity: int = CAPACITY):
        super().__init__(capacity, "plan memory")
        self.hits = self.refused = self.misses = self.trajectory_hits = 0

    @staticmethod
    def _matches(entry: _Entry, key: tuple, start: np.ndarray, goals: np.ndarray, limits: JointLimits,
                 trajectory_options: TrajectoryOptions) -> bool:
        return (entry.key == key and entry.start.shape == start.shape and np.array_equal(entry.start, start)
                and entry.goals.shape == goals.shape
                and float(np.max(np.abs(entry.goals - goals))) <= GOAL_TOLERANCE_RAD
                and entry.trajectory_options == trajectory_options and same_limits(entry.limits, limits))

    def _find(self, key, start, goals, limits, trajectory_options) -> int | None:
        for token, entry in self._entries.items():
            if self._matches(entry, key, start, goals, limits, trajectory_options):
                return token
        return None

    def lookup(self, key: tuple, start, goals, limits: JointLimits,
               trajectory_options: TrajectoryOptions) -> _Entry | None:
        """Return the entry of the task (and mark it used), or None."""
        start, goals = np.asarray(start, dtype=float), np.atleast_2d(np.asarray(goals, dtype=float))
        with self._lock:
            token = self._find(key, start, goals, limits, trajectory_options)
            if token is None:
                return None
            return self._used(token)

    def remember(self, key: tuple, start, goals, goal_index: int, path, cost: float, trajectory: Trajectory,
                 limits: JointLimits, trajectory_options: TrajectoryOptions) -> None:
        """Keep the task's answer (replacing an older one of the same task); drop the oldest beyond the capacity."""
        path = np.array(path, dtype=float)
        goals = np.atleast_2d(np.array(goals, dtype=float))
        if self.capacity == 0 or len(path) < 2 or not 0 <= goal_index < len(goals):
            return
        start = np.array(start, dtype=float)
        entry = _Entry(key, start, goals, int(goal_index), path, float(cost), trajectory, limits, trajectory_options)
        with self._lock:
            old = self._find(key, start, goals, limits, trajectory_options)
            self._replace(old, entry)

    def recall(self, key: tuple, start, goals, checker, limits: JointLimits,
               trajectory_options: TrajectoryOptions) -> PlanRecall | None:
        """Return the remembered answer of the task checked again in this world, or None when there is none or a
        check fails (then plan afresh and `remember` the answer)."""
        entry = self.lookup(key, start, goals, limits, trajectory_options)
        if entry is None:
            with self._lock:
                self.misses += 1
            return None
        why = check_path(entry.path, checker)
        if why:
            with self._lock:
                self.refused += 1
            return None
        trajectory = entry.trajectory
        report = verify_trajectory(trajectory, limits, checker, trajectory_options,
                                   jerk=jerk_limits(limits, trajectory_options))
        if not report.ok:
            trajectory = None
        with self._lock:
            self.hits += 1
            if trajectory is not None:
                self.trajectory_hits += 1
        return PlanRecall(entry.path, entry.goal_index, entry.cost, trajectory, 2 * len(entry.path) - 1,
                          "" if report.ok else f"the remembered trajectory's replay check fails: {report.reason}")


def check_path(path: np.ndarray, checker) -> str:
    """Return why the remembered `path` would not be accepted now ("" when it would): a state that fails the
    request's state check, or a segment its motion check."""
    for k, q in enumerate(path):
        if not checker.is_state_valid(q):
            return f"remembered state {k} of {len(path)} is invalid in this world"
    for k in range(1, len(path)):
        if not checker.is_motion_valid(path[k - 1], path[k]):
            return f"remembered segment {k} of {len(path) - 1} fails the motion check in this world"
    return ""
