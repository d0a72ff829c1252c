"""The answers of straight tool moves asked before: joint paths (and their trajectories) kept per move, checked
again before each reuse.

A pick-and-place cell asks the same straight moves cycle after cycle (approach, lift, place, retreat); each one's
Newton steps, the thinning of its states into chords and the timing with its retries cost far more than checking
a known answer. The memory keeps, per move (the link, the step options, the jump thresholds, avoid_collisions and
the path constraints as asked), the start, the waypoints in the planning frame, the joint path the robot layer
found (robot/cartesian.py), its thinned corners and its timed trajectory with the limits and trajectory options it
was timed for. A move asked again (the start within START_TOLERANCE_RAD of a remembered one on every joint, each
waypoint within POSITION_TOLERANCE_M and ORIENTATION_TOLERANCE_RAD of its remembered pose) first checks the
remembered answer in the request's own world, as the robot layer accepts a new step:

- every state inside the joint limits, no joint moving more than the absolute jump thresholds, the midpoint of
  every step's joint segment within the options' deviation of the line, MoveIt's relative jump test;
- with avoid_collisions, every state and every segment through the request's checker (the current scene and the
  attached bodies, and the path constraints); without, the constraints alone;
- every chord of the thinned corners through the same motion check;
- a trajectory is reused only when the start is the remembered one exactly and the limits and trajectory options
  are equal, and only after its replay check (robot/trajectory.verify_trajectory) passes in this world; otherwise
  the checked corners are timed again.

Any check that fails makes the move computed afresh (and remembered in place of the old answer). A path that
stopped before its end (fraction < 1) is reused only in the world it was found in (an equal scene): in another, a
new computation might go further. Nothing remembered is ever returned unchecked. The memory is bounded (least
recently used moves go first) and safe to share between concurrent requests (a lock around the table, the checks
outside it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from ..robot.cartesian import CartesianOptions, CartesianPath, CartesianPlanner
from ..robot.trajectory import JointLimits, Trajectory, TrajectoryOptions, verify_trajectory
from .memory import LruTable, same_limits

#: Moves kept by default.
CAPACITY = 64
#: A start counts as the remembered one within this much on every joint [rad].
START_TOLERANCE_RAD = 1e-6
#: A waypoint counts as the remembered one within this distance [m] and rotation [rad].
POSITION_TOLERANCE_M = 1e-6
ORIENTATION_TOLERANCE_RAD = 1e-6


def _plain(value):
    """Return `value` as a hashable, comparable key (arrays as tuples of floats, dataclasses field by field)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, tuple(float(x) for x in value.ravel()))
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,) + tuple((f.name, _plain(getattr(value, f.name)))
                                               for f in dataclasses.fields(value))
    if isinstance(value, (list, tuple)):
        return tuple(_plain(v) for v in value)
    return value


def move_key(link: str, options: CartesianOptions, path_constraints: Sequence, frame: str | None) -> tuple:
    """Return the key of a move: everything but its start and waypoints that shapes its answer."""
    return (link, _plain(options), _plain(tuple(path_constraints)), frame)


@dataclass
class _Entry:
    start: np.ndarray
    waypoints: tuple[pin.SE3, ...]
    path: CartesianPath
    corners: np.ndarray
    scene: object                      # the scene (with attached bodies) the path was found in
    trajectory: Trajectory | None = None
    limits: JointLimits | None = None
    trajectory_options: TrajectoryOptions | None = None
    tool_deviation: float = 0.0


@dataclass(frozen=True)
class StraightRecall:
    """What the memory gave one request.

    how: "remembered" (the remembered path, checked again, is the answer), "refreshed" (a remembered path failed
    a check, or may be outdone in this world: computed afresh) or "solved" (nothing remembered). path / corners:
    the answer's joint path and thinned corners (None: thin the path again); trajectory: the remembered trajectory after its replay check
    passed (None: time the corners); tool_deviation: the remembered trajectory's measured deviation [m]; why: the
    check that refused the remembered answer ("" if none).
    """

    how: str
    path: CartesianPath | None = None
    corners: np.ndarray | None = None
    trajectory: Trajectory | None = None
    tool_deviation: float = 0.0
    why: str = ""


class CartesianMemory(LruTable):
    """Remembered straight-move answers, bounded (LRU) and thread-safe."""

    def __init__(self, capacity: int = CAPACITY):
        super().__init__(capacity, "Cartesian memory")
        self.hits = self.refreshes = self.misses = self.trajectory_hits = 0

    @staticmethod
    def _matches(entry: _Entry, start: np.ndarray, waypoints: Sequence[pin.SE3]) -> bool:
        if len(entry.waypoints) != len(waypoints) or entry.start.shape != start.shape:
            return False
        if float(np.max(np.abs(entry.start - start))) > START_TOLERANCE_RAD:
            return False
        for a, b in zip(entry.waypoints, waypoints):
            if float(np.linalg.norm(a.translation - b.translation)) > POSITION_TOLERANCE_M:
                return False
            if float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation))) > ORIENTATION_TOLERANCE_RAD:
                return False
        return True

    def _find(self, key: tuple, start: np.ndarray, waypoints) -> int | None:
        # The entries of this key whose start and first waypoint are near, all at once (a full memory of one
        # cell's moves shares the key and often the start); then each survivor tested in full, in table order.
        same = [(token, entry) for token, (entry_key, entry) in self._entries.items() if entry_key == key]
        if len(same) > 4 and len(waypoints):
            shapes_ok = [e.start.shape == start.shape and len(e.waypoints) == len(waypoints) for _, e in same]
            same = [te for te, ok in zip(same, shapes_ok) if ok]
            if not same:
                return None
            starts = np.array([e.start for _, e in same])
            ends = np.array([e.waypoints[0].translation for _, e in same])
            near = (np.max(np.abs(starts - start), axis=1) <= START_TOLERANCE_RAD) & \
                (np.linalg.norm(ends - waypoints[0].translation, axis=1) <= POSITION_TOLERANCE_M)
            same = [te for te, ok in zip(same, near) if ok]
        for token, entry in same:
            if self._matches(entry, start, waypoints):
                return token
        return None

    def lookup(self, key: tuple, start: np.ndarray, waypoints: Sequence[pin.SE3]) -> _Entry | None:
        """Return the entry of the move (and mark it used), or None."""
        start = np.asarray(start, dtype=float)
        with self._lock:
            token = self._find(key, start, waypoints)
            if token is None:
                return None
            return self._used(token)[1]

    def remember(self, key: tuple, start: np.ndarray, waypoints: Sequence[pin.SE3], path: CartesianPath,
                 corners: np.ndarray, scene, trajectory: Trajectory | None = None, limits: JointLimits | None = None,
                 trajectory_options: TrajectoryOptions | None = None, tool_deviation: float = 0.0) -> None:
        """Keep the move's answer (replacing an older one of the same move); drop the oldest beyond the capacity.
        Nothing is kept for a path without a step."""
        if self.capacity == 0 or len(path.states) < 2:
            return
        start = np.array(start, dtype=float)
        entry = _Entry(start, tuple(pin.SE3(w) for w in waypoints), path, np.array(corners, dtype=float), scene,
                       trajectory, limits, trajectory_options, tool_deviation)
        with self._lock:
            old = self._find(key, start, waypoints)
            self._replace(old, (key, entry))

    def recall(self, key: tuple, planner: CartesianPlanner, start: np.ndarray, waypoints: Sequence[pin.SE3],
               options: CartesianOptions, checker, scene, limits: JointLimits,
               trajectory_options: TrajectoryOptions) -> StraightRecall:
        """Return the remembered answer of the move checked again in this world ("remembered"), or how = "solved" /
        "refreshed" when the caller must compute it afresh (then `remember` its answer)."""
        start = np.asarray(start, dtype=float)
        entry = self.lookup(key, start, waypoints)
        if entry is None:
            with self._lock:
                self.misses += 1
            return StraightRecall("solved")
        why = ""
        if entry.path.fraction < 1.0 and not _same_scene(entry.scene, scene):
            why = "the remembered path stops early and the world changed (a new one may go further)"
        exact = bool(np.array_equal(entry.start, start))
        path = entry.path
        if not exact:   # the path from the start asked now (within the tolerance of the remembered one)
            states = path.states.copy()
            states[0] = start
            path = dataclasses.replace(path, states=states)
        # The thinned corners are the remembered ones only from the remembered start exactly (else thinned again).
        corners = entry.corners if exact else None
        why = why or check_path(planner, path, options, checker) or \
            (check_chords(planner, corners, options, checker) if corners is not None else "")
        if why:
            with self._lock:
                self.refreshes += 1
            return StraightRecall("refreshed", why=why)
        trajectory, deviation = None, 0.0
        if exact and entry.trajectory is not None and entry.trajectory_options == trajectory_options and \
                same_limits(entry.limits, limits):
            report = verify_trajectory(entry.trajectory, limits, checker, trajectory_options,
                                       jerk=_jerk(limits, trajectory_options))
            if report.ok:
                trajectory, deviation = entry.trajectory, entry.tool_deviation
        with self._lock:
            self.hits += 1
            if trajectory is not None:
                self.trajectory_hits += 1
        return StraightRecall("remembered", path, corners, trajectory, deviation)


def _same_scene(a, b) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except (ValueError, TypeError):   # fields that do not compare (arrays): not known to be the same
        return False


def _jerk(limits: JointLimits, options: TrajectoryOptions):
    from ..robot.trajectory import jerk_limits
    return jerk_limits(limits, options)


def _checks(checker, options: CartesianOptions):
    """Return the state and motion checks a new step passes (as CartesianPlanner.plan applies them)."""
    if checker is None:
        return None, None
    constraints = getattr(checker, "constraints", None)
    if options.avoid_collisions:
        return checker.is_state_valid, checker.is_motion_valid
    if constraints:
        return constraints.satisfied, lambda a, b: checker.constrained_motion(a, b)
    return None, None


def check_path(planner: CartesianPlanner, path: CartesianPath, options: CartesianOptions, checker) -> str:
    """Return why the remembered `path` would not be accepted now, step by step as the robot layer accepts a new
    one ("" when every step passes): the joint limits, the absolute jump thresholds, the midpoint deviation, the
    state and motion checks of `checker`, MoveIt's relative jump test."""
    robot = planner.robot
    states = path.states
    if len(states) < 2:
        return ""
    steps = len(states) - 1
    # The joint limits, the jumps and the midpoint deviation, all steps at once (the first failing one named).
    outside = np.flatnonzero(np.any((states[1:] < robot.lower) | (states[1:] > robot.upper), axis=1))
    if len(outside):
        k = int(outside[0]) + 1
        return f"remembered step {k} of {path.steps}: {robot.limit_violation(states[k])}"
    deltas = np.diff(states, axis=0)
    if options.revolute_jump_threshold > 0 or options.prismatic_jump_threshold > 0:
        for k, delta in enumerate(deltas, start=1):
            jump = planner._absolute_jump(delta, options)
            if jump:
                return f"remembered step {k} of {path.steps}: {jump}"
    ends = np.array([planner.placement(states[0]).translation] + [t.translation for t in path.targets[1:steps + 1]])
    expected = 0.5 * (ends[:-1] + ends[1:])
    off = np.linalg.norm(planner.positions(states[:-1] + 0.5 * deltas) - expected, axis=1)
    far = np.flatnonzero(off > options.deviation)
    if len(far):
        return f"remembered step {int(far[0]) + 1} of {path.steps}: joint jump (leaves the line at its midpoint)"
    state_ok, motion_ok = _checks(checker, options)
    if state_ok is not None:
        if options.avoid_collisions and not hasattr(checker, "search_constraints"):
            # A plain collision checker: its batch is its state check row by row. (A constrained checker's
            # state check keeps the tighter search constraints, its batch the tolerances: one by one there.)
            valid = np.asarray(checker.states_valid(states[1:]), dtype=bool)
        else:
            valid = np.array([state_ok(q) for q in states[1:]], dtype=bool)
        bad = np.flatnonzero(~valid)
        if len(bad):
            return f"remembered step {int(bad[0]) + 1} of {path.steps}: invalid state in this world"
        for k in range(1, len(states)):
            if not motion_ok(states[k - 1], states[k]):
                return f"remembered step {k} of {path.steps}: the segment fails the motion check in this world"
    if CartesianPlanner.relative_jump(states, options.jump_threshold) is not None:
        return "remembered path: MoveIt's relative jump test fails"
    return ""


def check_chords(planner: CartesianPlanner, corners: np.ndarray, options: CartesianOptions, checker) -> str:
    """Return why a chord of the remembered thinned corners fails the motion check now ("" when none does)."""
    state_ok, motion_ok = _checks(checker, options)
    if motion_ok is None:
        return ""
    for i in range(len(corners) - 1):
        if not motion_ok(corners[i], corners[i + 1]):
            return f"remembered chord {i + 1} of {len(corners) - 1} fails the motion check in this world"
    return ""
