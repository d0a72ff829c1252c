"""The trajectory step as it was before robot/trajectory.py: toppra along a spline through the corners.

Kept only so that ``aastar trajbench`` measures it side by side with the current step in one run. A cubic
spline through the path's corners is timed by toppra, sampled at toppra's grid times (about 101 points),
replayed as a controller interpolates it (cubic Hermite) and checked state by state; when the spline leaves
the checked path the check refuses it and denser splines follow, then straight lines with a stop at each
corner. Not used by the node.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..robot.trajectory import JointLimits, Trajectory, TrajectoryError

# toppra logs every parametrisation at INFO level; keep that out of the output.
logging.getLogger("toppra").setLevel(logging.WARNING)


@dataclass(frozen=True)
class ToppraOptions:
    """Options of the toppra step (the node's former trajectory.* parameters).

    Attributes:
        min_period_s: smallest time between trajectory points [s] (points sit at toppra's grid times).
        verify_step_rad: largest joint step [rad, inf-norm] between states checked along the interpolated
            trajectory; must be finer than the planning resolution.
        limit_tolerance: relative excess over a velocity or acceleration limit accepted by the check
            (interpolation between toppra's grid points is not exact).
        headroom: factor (< 1) applied to the limits handed to toppra, so the interpolated trajectory
            stays within the full limits.
        max_attempts: smooth geometric paths tried (a spline through the corners, through every point, then
            through ever denser polylines).
        rate_retries: retries of one geometric path with less headroom after a velocity or acceleration excess.
        stop_at_corners: last resort: straight lines between corners, at rest at each corner.
    """

    min_period_s: float = 0.0
    verify_step_rad: float = 0.0125
    limit_tolerance: float = 0.02
    headroom: float = 0.95
    max_attempts: int = 4
    rate_retries: int = 2
    stop_at_corners: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.min_period_s) and self.min_period_s >= 0):
            raise ValueError(f"min_period_s must be >= 0 s, got {self.min_period_s}")
        if not (math.isfinite(self.verify_step_rad) and self.verify_step_rad > 0):
            raise ValueError(f"verify_step_rad must be > 0 rad, got {self.verify_step_rad}")
        if not (0.0 <= self.limit_tolerance < 0.5):
            raise ValueError(f"limit_tolerance must be in [0, 0.5), got {self.limit_tolerance}")
        if not (0.1 <= self.headroom <= 1.0):
            raise ValueError(f"headroom must be in [0.1, 1], got {self.headroom}")
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")
        if self.rate_retries < 0:
            raise ValueError(f"rate_retries must be >= 0, got {self.rate_retries}")


# -- geometric paths ---------------------------------------------------------------------------------------------


def corners(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Return the path without the interior points that lie on the straight line of their neighbours."""
    path = np.asarray(path, dtype=float)
    if len(path) <= 2:
        return path
    keep = [0]
    for i in range(1, len(path) - 1):
        a, b = path[i] - path[keep[-1]], path[i + 1] - path[i]
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if na < tol or nb < tol:
            continue
        if abs(float(a @ b) / (na * nb) - 1.0) > tol:
            keep.append(i)
    keep.append(len(path) - 1)
    return path[keep]


def densify(path: np.ndarray, spacing: float) -> np.ndarray:
    """Insert points on each segment so that no two neighbours are more than `spacing` apart [rad, inf-norm]."""
    path = np.asarray(path, dtype=float)
    out = [path[:1]]
    for q0, q1 in zip(path[:-1], path[1:]):
        n = max(1, math.ceil(float(np.max(np.abs(q1 - q0))) / spacing - 1e-9))
        out.append(q0 + np.outer(np.arange(1, n + 1) / n, q1 - q0))
    result = np.vstack(out)
    result[-1] = path[-1]
    return result


def geometric_candidates(path: np.ndarray, max_attempts: int) -> list[np.ndarray]:
    """Return the waypoint sets tried in turn: corners, every point, then ever denser polylines."""
    path = np.asarray(path, dtype=float)
    candidates = [corners(path)]
    if len(path) > len(candidates[0]):
        candidates.append(path)
    spacing = max(float(np.max(np.abs(np.diff(path, axis=0)))) if len(path) > 1 else 0.1, 1e-3)
    while len(candidates) < max_attempts:
        spacing /= 2.0
        candidates.append(densify(path, spacing))
    return candidates[:max_attempts]


# -- timing ------------------------------------------------------------------------------------------------------


def _toppra_trajectory(waypoints: np.ndarray, limits: JointLimits, headroom: float, min_grid: int = 100):
    import toppra
    import toppra.algorithm
    import toppra.constraint

    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    ss = np.concatenate([[0.0], np.cumsum(steps)])
    ss /= ss[-1]
    if len(waypoints) == 2:
        # A straight line: a linear path keeps it exactly straight.
        geometric = toppra.SplineInterpolator(ss, waypoints, bc_type="natural")
    else:
        geometric = toppra.SplineInterpolator(ss, waypoints)
    constraints = [toppra.constraint.JointVelocityConstraint(limits.velocity * headroom),
                   toppra.constraint.JointAccelerationConstraint(limits.acceleration * headroom)]
    n_grid = int(min(1000, max(min_grid, 10 * len(waypoints))))
    gridpoints = np.linspace(0.0, 1.0, n_grid + 1)
    # Constant path acceleration between grid points: the trajectory is smooth inside each grid interval,
    # so points placed at the grid times are joined almost exactly by a controller's cubic interpolation
    # (an acceleration switch inside an interval would make the cubic overshoot it by up to 50 %).
    algorithm = toppra.algorithm.TOPPRA(constraints, geometric, gridpoints=gridpoints,
                                        parametrizer="ParametrizeConstAccel")
    timed = algorithm.compute_trajectory(0.0, 0.0)
    if timed is None:
        return None, None
    sd = np.asarray(algorithm.problem_data.sd_vec, dtype=float)
    grid = np.asarray(algorithm.problem_data.gridpoints, dtype=float)
    # Grid times of a constant-acceleration segment: dt = 2 ds / (sd_i + sd_i+1).
    times = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(grid) / np.maximum(sd[:-1] + sd[1:], 1e-12))])
    return timed, times


def sample(timed, times: np.ndarray, start: np.ndarray, goal: np.ndarray, min_period: float) -> Trajectory:
    """Sample a toppra trajectory at its grid times (at least `min_period` s apart); pin the ends.

    The first point is exactly `start` and the last exactly `goal`, both at rest.
    """
    times = np.asarray(times, dtype=float)
    duration = float(timed.duration)
    keep, last = [0.0], 0.0
    for t in times[1:-1]:
        if t - last >= min_period and duration - t >= min_period:
            keep.append(float(t))
            last = float(t)
    keep.append(duration)
    times = np.array(keep)
    positions = np.array(timed(times), dtype=float)
    velocities = np.array(timed(times, 1), dtype=float)
    positions[0], positions[-1] = start, goal
    velocities[0] = velocities[-1] = 0.0
    return Trajectory(times, positions, velocities)


# -- interpolation as a controller does it -----------------------------------------------------------------------


def interpolate(traj: Trajectory, max_step: float):
    """Return dense (positions, velocities, accelerations) of a controller's cubic Hermite interpolation.

    Sampled so that consecutive positions differ by at most about `max_step` [rad, inf-norm].
    """
    t, p, v = traj.times, traj.positions, traj.velocities
    dt = np.diff(t)
    # Samples per segment from a bound on the motion inside it (chord plus the velocity terms).
    reach = np.max(np.abs(np.diff(p, axis=0)) + 0.25 * dt[:, None] * (np.abs(v[:-1]) + np.abs(v[1:])), axis=1)
    counts = np.maximum(2, np.ceil(2.0 * reach / max_step).astype(int))
    ps, vs, accs = [p[:1]], [v[:1]], []
    for i, (h, m) in enumerate(zip(dt, counts)):
        s = (np.arange(0, m + 1) / m)[:, None]
        p0, p1, v0, v1 = p[i], p[i + 1], v[i] * h, v[i + 1] * h   # velocities scaled to the unit interval
        pos = ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * v0
               + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * v1)
        vel = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * v0
               + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * v1) / h
        acc = ((12 * s - 6) * p0 + (6 * s - 4) * v0 + (-12 * s + 6) * p1 + (6 * s - 2) * v1) / h**2
        ps.append(pos[1:])
        vs.append(vel[1:])
        accs.append(acc)   # both ends: the acceleration jumps at points
    return np.vstack(ps), np.vstack(vs), np.vstack(accs)


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of verify_trajectory: ok, or the first problem found, and how many states were checked."""

    ok: bool
    checked_states: int
    reason: str | None = None
    kind: str | None = None   # "rate" (velocity/acceleration), "position", "collision" or "shape"

    def __bool__(self) -> bool:
        return self.ok


def verify_trajectory(traj: Trajectory, limits: JointLimits, is_state_valid: Callable[[np.ndarray], bool],
                      explain: Callable[[np.ndarray], str | None], options: ToppraOptions) -> VerifyReport:
    """Check the interpolated trajectory: limits of position, velocity and acceleration, and collisions."""
    names = limits.names
    n = traj.positions.shape[0]
    if traj.positions.ndim != 2 or traj.positions.shape[1] != len(names):
        return VerifyReport(False, 0, f"positions must have shape (n, {len(names)}), got {traj.positions.shape}")
    if n < 2 or traj.times[0] != 0.0 or np.any(np.diff(traj.times) <= 0):
        return VerifyReport(False, 0, "times must start at 0 and strictly increase over at least two points")
    for label, arr in (("position", traj.positions), ("velocity", traj.velocities)):
        if not np.all(np.isfinite(arr)):
            return VerifyReport(False, 0, f"a {label} is NaN or infinite")
    if np.any(traj.velocities[-1] != 0.0):
        return VerifyReport(False, 0, "the last point does not come to rest (velocity must be 0)")
    tol = 1.0 + options.limit_tolerance
    checked = 0
    kind = "cubic interpolation"
    pos, vel, acc = interpolate(traj, options.verify_step_rad)
    # Geometry first: when the path leaves free space, less speed will not help.
    for j, name in enumerate(names):
        lo, hi = limits.lower[j], limits.upper[j]
        bad = np.flatnonzero((pos[:, j] < lo - 1e-9) | (pos[:, j] > hi + 1e-9))
        if bad.size:
            value = pos[bad[0], j]
            return VerifyReport(False, checked, f"{kind}: {name} reaches {value:.4f} rad, "
                                                f"outside its limits [{lo:.3f}, {hi:.3f}] rad", "position")
    for q in pos:
        checked += 1
        if not is_state_valid(q):
            return VerifyReport(False, checked, f"{kind} passes an invalid state: "
                                                f"{explain(q) or 'state check failed'}", "collision")
    for j, name in enumerate(names):
        peak = float(np.max(np.abs(vel[:, j])))
        if peak > limits.velocity[j] * tol:
            return VerifyReport(False, checked, f"{kind}: {name} velocity {peak:.3f} rad/s "
                                                f"exceeds its limit {limits.velocity[j]:.3f} rad/s", "rate")
        peak = float(np.max(np.abs(acc[:, j])))
        if peak > limits.acceleration[j] * tol:
            return VerifyReport(False, checked, f"{kind}: {name} acceleration {peak:.3f} "
                                                f"rad/s^2 exceeds its limit {limits.acceleration[j]:.3f} rad/s^2", "rate")
    return VerifyReport(True, checked)


def _timed_spline(waypoints, limits, headroom, start, goal, options):
    timed, times = _toppra_trajectory(waypoints, limits, headroom)
    if timed is None:
        return None
    return sample(timed, times, start, goal, options.min_period_s)


def _timed_polyline(polyline, limits, headroom, start, goal, options):
    """Time each straight segment rest to rest and join them."""
    times, positions, velocities = [np.zeros(1)], [polyline[:1]], [np.zeros((1, polyline.shape[1]))]
    offset = 0.0
    for q0, q1 in zip(polyline[:-1], polyline[1:]):
        # A straight rest-to-rest segment is simple: a coarser grid keeps the point count down.
        timed, grid = _toppra_trajectory(np.vstack([q0, q1]), limits, headroom, min_grid=40)
        if timed is None:
            return None
        part = sample(timed, grid, q0, q1, options.min_period_s)
        times.append(part.times[1:] + offset)
        positions.append(part.positions[1:])
        velocities.append(part.velocities[1:])
        offset += part.duration
    traj = Trajectory(np.concatenate(times), np.vstack(positions), np.vstack(velocities))
    traj.positions[0], traj.positions[-1] = start, goal
    return traj


def _attempt(build, limits, is_state_valid, explain, options, label):
    """Build and verify one geometric path; after a velocity or acceleration excess retry with less headroom.

    toppra enforces the limits at its grid points only, so the interpolated motion can exceed them a little.
    Return (trajectory or None, last report, problems).
    """
    headroom, problems, report = options.headroom, [], None
    for _ in range(1 + options.rate_retries):
        tag = f"{label}, headroom {headroom:.2f}"
        try:
            traj = build(headroom)
        except Exception as exc:  # noqa: BLE001 - toppra raises assorted errors on degenerate input
            problems.append(f"{tag}: toppra failed: {exc}")
            return None, report, problems
        if traj is None:
            problems.append(f"{tag}: toppra found no parameterisation")
            return None, report, problems
        report = verify_trajectory(traj, limits, is_state_valid, explain, options)
        if report.ok:
            return traj, report, problems
        problems.append(f"{tag}: {report.reason}")
        if report.kind != "rate":
            break
        headroom *= 0.85
    return None, report, problems


def time_parameterize(path: np.ndarray, limits: JointLimits, is_state_valid: Callable[[np.ndarray], bool],
                      explain: Callable[[np.ndarray], str | None],
                      options: ToppraOptions = ToppraOptions()) -> Trajectory:
    """Return a verified trajectory along `path` (n, dof) from exactly path[0] to exactly path[-1].

    Raise TrajectoryError with the last problem found when no attempt passes the check.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] != len(limits.names):
        raise TrajectoryError(f"path must have shape (n >= 1, {len(limits.names)}), got {path.shape}")
    start, goal = path[0].copy(), path[-1].copy()
    if len(path) == 1 or np.array_equal(start, goal):
        # Nothing to move: a single point at rest would not be a valid trajectory for a controller.
        zeros = np.zeros((2, path.shape[1]))
        return Trajectory(np.array([0.0, max(options.min_period_s, 0.01)]), np.vstack([start, goal]), zeros)
    problems, checked = [], 0
    # Smooth attempts first: a spline through corners, every point, then denser polylines.
    for waypoints in geometric_candidates(path, options.max_attempts):
        traj, report, tried = _attempt(lambda h, w=waypoints: _timed_spline(w, limits, h, start, goal, options),
                                       limits, is_state_valid, explain, options, f"spline through {len(waypoints)} "
                                       "waypoints")
        checked += report.checked_states if report else 0
        problems += tried
        if traj is not None:
            return replace(traj, attempts=len(problems) + 1, checked_states=checked, notes=tuple(problems))
    # Last resort: straight lines between the corners, at rest at every corner. A straight rest-to-rest motion
    # interpolates exactly on its line, so this follows the checked path itself.
    if options.stop_at_corners:
        polyline = corners(path)
        traj, report, tried = _attempt(lambda h: _timed_polyline(polyline, limits, h, start, goal, options),
                                       limits, is_state_valid, explain, options,
                                       f"rest at each of {len(polyline) - 2} corners")
        checked += report.checked_states if report else 0
        problems += tried
        if traj is not None:
            return replace(traj, attempts=len(problems) + 1, checked_states=checked, notes=tuple(problems))
    raise TrajectoryError("no trajectory within limits and collision-free: " + "; ".join(problems))
