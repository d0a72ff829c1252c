"""A trajectory followed in time as ros2_control's joint_trajectory_controller follows it (no ROS needed).

Between two points the controller interpolates linearly when a point lacks velocities, cubic Hermite with
positions and velocities (robot/trajectory.py's cubic, the one the planner's trajectories are designed for) and
quintic with accelerations too. A trajectory whose first point lies after its start begins from the state the
robot is in (the controller inserts it at the start); after the last point it holds that point. The goal checks
are the controller's: every controller joint named once, every point as long as the joint list, times strictly
increasing, finite numbers, at rest at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .trajectory import cubic_hermite_coefficients

#: Largest last-point velocity [rad/s] taken as rest (the controller compares with float epsilon).
REST_VELOCITY = float(np.finfo(np.float32).eps)


class GoalError(ValueError):
    """A trajectory the controller refuses; `kind` is "joints" (names) or "goal" (anything else)."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Sample:
    """The commanded state at one time: positions [rad], velocities [rad/s], accelerations [rad/s^2]."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


@dataclass(frozen=True)
class ControllerTrajectory:
    """Points in the controller's joint order, times [s] from the trajectory's start (strictly increasing).

    velocities and accelerations are (n, dof) arrays or None when the trajectory has none; a trajectory with
    accelerations but no velocities is followed linearly (the controller has no interpolation for it).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Return the time [s] of the last point."""
        return float(self.times[-1])

    def starting_from(self, q: Sequence[float], v: Sequence[float] | None = None,
                      a: Sequence[float] | None = None, offset: float = 0.0) -> "ControllerTrajectory":
        """Return the trajectory shifted by `offset` [s] and, if its first point then lies after 0, preceded by
        the current state (q, v, a) at time 0, as the controller does when it takes a new trajectory.

        v and a (default zero) are used only when the points carry velocities (accelerations).
        """
        times = self.times + float(offset)
        if times[0] <= 0.0:
            return ControllerTrajectory(times, self.positions, self.velocities, self.accelerations)
        dof = self.positions.shape[1]

        def prepend(rows: np.ndarray | None, first) -> np.ndarray | None:
            if rows is None:
                return None
            head = np.zeros(dof) if first is None else np.asarray(first, dtype=float)
            return np.vstack([head, rows])

        return ControllerTrajectory(np.concatenate([[0.0], times]), prepend(self.positions, q),
                                    prepend(self.velocities, v), prepend(self.accelerations, a))

    def sample(self, t: float) -> Sample:
        """Return the commanded state at time t [s]: the first point before it, the last point after the end."""
        times, p = self.times, self.positions
        if t <= times[0] or len(times) == 1:
            return self._point(0 if t <= times[0] else len(times) - 1)
        if t >= times[-1]:
            return self._point(len(times) - 1)
        k = int(np.searchsorted(times, t, side="right")) - 1
        h, tau = float(times[k + 1] - times[k]), float(t - times[k])
        p0, p1 = p[k], p[k + 1]
        vel, acc = self.velocities, self.accelerations
        if vel is None:
            rate = (p1 - p0) / h
            return Sample(p0 + rate * tau, rate, np.zeros_like(p0))
        if acc is None:
            c2, c3 = cubic_hermite_coefficients(p0, p1, vel[k] * h, vel[k + 1] * h)
            s = tau / h
            return Sample(p0 + s * (vel[k] * h + s * (c2 + s * c3)),
                          (vel[k] * h + s * (2.0 * c2 + 3.0 * s * c3)) / h,
                          (2.0 * c2 + 6.0 * s * c3) / (h * h))
        return _quintic(p0, vel[k], acc[k], p1, vel[k + 1], acc[k + 1], h, tau)

    def _point(self, i: int) -> Sample:
        dof = self.positions.shape[1]
        v = self.velocities[i] if self.velocities is not None else np.zeros(dof)
        a = self.accelerations[i] if self.accelerations is not None and self.velocities is not None \
            else np.zeros(dof)
        return Sample(self.positions[i].copy(), np.array(v, dtype=float), np.array(a, dtype=float))


def _quintic(p0, v0, a0, p1, v1, a1, h: float, tau: float) -> Sample:
    """Return the quintic from (p0, v0, a0) to (p1, v1, a1) over h [s], at tau [s] after its start."""
    d = p1 - p0
    c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (2.0 * h ** 3)
    c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / (2.0 * h ** 4)
    c5 = (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h ** 5)
    c2 = 0.5 * a0
    t = tau
    return Sample(p0 + t * (v0 + t * (c2 + t * (c3 + t * (c4 + t * c5)))),
                  v0 + t * (2.0 * c2 + t * (3.0 * c3 + t * (4.0 * c4 + t * 5.0 * c5))),
                  2.0 * c2 + t * (6.0 * c3 + t * (12.0 * c4 + t * 20.0 * c5)))


def check_goal(controller_joints: Sequence[str], joint_names: Sequence[str], times: Sequence[float],
               positions: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]],
               accelerations: Sequence[Sequence[float]], efforts: Sequence[Sequence[float]] = ()) \
        -> ControllerTrajectory:
    """Return the goal's points as a ControllerTrajectory in `controller_joints` order, or raise GoalError
    naming the fault as the controller checks it.

    times [s] from the trajectory's start, one per point; positions, velocities, accelerations and efforts: one
    sequence per point in `joint_names` order, velocities and accelerations each empty or of the joint count
    (the same choice at every point: the controller interpolates a trajectory one way), efforts empty.
    """
    known = tuple(controller_joints)
    names = list(joint_names)
    if not names:
        raise GoalError("joints", "the trajectory names no joints")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise GoalError("joints", f"joint{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                                  f"{'are' if len(unknown) > 1 else 'is'} not a joint of the controller "
                                  f"({', '.join(known)})")
    doubled = sorted({n for n in names if names.count(n) > 1}, key=names.index)
    if doubled:
        raise GoalError("joints", f"joint {doubled[0]!r} is named twice in the trajectory")
    missing = [n for n in known if n not in names]
    if missing:
        raise GoalError("joints", f"the trajectory lacks the controller joint{'s' if len(missing) > 1 else ''} "
                                  f"{', '.join(missing)} (partial goals are not allowed)")
    n = len(times)
    if n == 0:
        raise GoalError("goal", "the trajectory has no points")
    fields = {"positions": positions, "velocities": velocities, "accelerations": accelerations}
    for label, rows in fields.items():
        if len(rows) != n:
            raise GoalError("goal", f"{len(rows)} rows of {label} for {n} points")
    dof = len(names)
    for i in range(n):
        for label, rows in fields.items():
            size = len(rows[i])
            if size != dof and not (size == 0 and label != "positions"):
                raise GoalError("goal", f"point {i} has {size} {label} for {dof} joints")
        if efforts and len(efforts[i]):
            raise GoalError("goal", f"point {i} has efforts; this controller commands positions only")
    for label in ("velocities", "accelerations"):
        sizes = {len(row) for row in fields[label]}
        if len(sizes) > 1:
            raise GoalError("goal", f"some points have {label} and some have none")
    t = np.asarray(times, dtype=float)
    if not np.all(np.isfinite(t)):
        raise GoalError("goal", f"point {int(np.flatnonzero(~np.isfinite(t))[0])} has a non-finite time")
    if t[0] < 0:
        raise GoalError("goal", f"point 0 has the negative time {t[0]:g} s")
    for i in range(1, n):
        if not t[i] > t[i - 1]:
            raise GoalError("goal", f"times are not strictly increasing: point {i - 1} at {t[i - 1]:g} s, "
                                    f"point {i} at {t[i]:g} s")
    order = [names.index(j) for j in known]
    arrays = {}
    for label, rows in fields.items():
        if label != "positions" and len(rows[0]) == 0:
            arrays[label] = None
            continue
        a = np.asarray([list(r) for r in rows], dtype=float)[:, order]
        bad = np.argwhere(~np.isfinite(a))
        if len(bad):
            i, j = (int(x) for x in bad[0])
            raise GoalError("goal", f"point {i}: {label[:-1]} of {known[j]} is {a[i, j]}, not a finite number")
        arrays[label] = a
    if arrays["velocities"] is not None:
        moving = np.flatnonzero(np.abs(arrays["velocities"][-1]) > REST_VELOCITY)
        if len(moving):
            j = int(moving[0])
            raise GoalError("goal", f"the last point does not come to rest: velocity of {known[j]} is "
                                    f"{arrays['velocities'][-1, j]:g} rad/s")
    return ControllerTrajectory(t, arrays["positions"], arrays["velocities"], arrays["accelerations"])


def goal_reached(q: Sequence[float], goal: Sequence[float], tolerance: float = 1e-9) -> bool:
    """Return True if every joint of q is within `tolerance` [rad] of the goal."""
    return bool(np.all(np.abs(np.asarray(q, dtype=float) - np.asarray(goal, dtype=float)) <= tolerance)) \
        and all(math.isfinite(x) for x in q)
