"""Time a checked joint-space path within the joint limits and replay it as a controller does before it is sent.

The planner's path is a polyline whose every segment was checked. It is timed as it stands: straight lines at
the velocity and acceleration limits, joined at each corner by a parabolic blend (every joint at constant
acceleration) whose deviation from the polyline is bounded in metres of robot motion. The trajectory is then
made of pieces of constant joint acceleration only, and its points sit where the acceleration switches: a
joint_trajectory_controller given positions and velocities interpolates cubic Hermite between points, which
reproduces such pieces exactly, so the motion it commands is the one designed here, with no overshoot of the
limits. Before anything is sent the controller's interpolation is replayed from the points themselves and
checked densely (joint limits, velocity and acceleration bounds, collisions in one batch call). A corner whose
blend fails the check gets a smaller blend and, last, a stop. Background and figures: docs/trajectory.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np
import yaml

from ..core.shortcut import greedy_shortcut
from .clearance import borrowed, clearance_of

#: Shortest piece [s] between two trajectory points, about a controller's period. Times go out in whole
#: nanoseconds, and a cubic through two points h apart turns a time error of 0.5 ns at v rad/s into an
#: acceleration error of about 6 v 0.5 ns / h^2: 0.02 rad/s^2 at 1 ms and 5 rad/s, 45 rad/s^2 at 10 us.
MIN_PIECE_S = 1e-3

#: Unit [m] a corner's clearance is rounded down to before it widens the blend (corner_deviations).
CLEARANCE_QUANTUM = 1e-4

#: Interior path points closer than this [rad] to the previous point are dropped; a path shorter than this in
#: all is a move of two points at rest.
MIN_SEGMENT_RAD = 1e-4


class TrajectoryError(Exception):
    """The path cannot be turned into a trajectory that stays within limits and collision-free."""


class LimitsFileError(ValueError):
    """A joint limits file is unreadable or lacks a planned joint's limits."""


class StateChecker(Protocol):
    """What the trajectory step needs of a collision checker (robot.checker.CollisionChecker has it).

    levers: per joint, how far any robot point moves per unit of joint motion [m/rad].
    max_displacement: optional; largest robot-point travel [m] between checked states (None = joint step only).
    margin: obstacle margin [m]. is_motion_valid, without_margin, margin and max_displacement serve only the
    rare straight part that comes inside the margin between the planner's samples (time_parameterize).
    """

    levers: np.ndarray

    def states_valid(self, qs: np.ndarray) -> np.ndarray:
        """Return a bool per row of `qs` (n, dof)."""

    def is_motion_valid(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """Return True if the straight motion q0 -> q1 passes the planner's motion check."""

    def without_margin(self) -> "StateChecker":
        """Return a checker of the same scene that refuses contact only."""

    def explain(self, q) -> str | None:
        """Return why `q` is invalid, or None."""


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits in planned-joint order: position [rad], velocity [rad/s], acceleration [rad/s^2], and
    jerk [rad/s^3] where the limits file gives one (None: no jerk limit; scaled() leaves it as it is)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray | None = None

    def scaled(self, velocity_scaling: float, acceleration_scaling: float) -> "JointLimits":
        """Return the limits with velocity and acceleration multiplied by the scaling factors (0, 1]."""
        for name, value in (("velocity_scaling", velocity_scaling), ("acceleration_scaling", acceleration_scaling)):
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise ValueError(f"{name} must be in (0, 1], got {value}")
        return replace(self, velocity=self.velocity * velocity_scaling,
                       acceleration=self.acceleration * acceleration_scaling)


def load_joint_limits(path: str | Path, names: Sequence[str], lower, upper, urdf_velocity) -> JointLimits:
    """Combine URDF limits with a ROS joint_limits YAML file (the smaller velocity wins).

    Every planned joint needs an acceleration limit in the file: the URDF has none. A jerk limit (has_jerk_limits:
    true, max_jerk) is optional; given for one planned joint, it is needed for all (JointLimits.jerk).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise LimitsFileError(f"joint limits file not found: {path}") from None
    except (OSError, yaml.YAMLError) as exc:
        raise LimitsFileError(f"{path}: cannot be read as YAML: {exc}") from None
    table = data.get("joint_limits") if isinstance(data, dict) else None
    if not isinstance(table, dict):
        raise LimitsFileError(f"{path}: missing mapping 'joint_limits'")
    velocity = np.array(urdf_velocity, dtype=float).copy()
    acceleration = np.empty(len(names))
    for i, name in enumerate(names):
        entry = table.get(name)
        if not isinstance(entry, dict):
            raise LimitsFileError(f"{path}: joint_limits has no entry for planned joint {name!r}")
        if entry.get("has_velocity_limits") and "max_velocity" in entry:
            velocity[i] = min(velocity[i], float(entry["max_velocity"])) if velocity[i] > 0 \
                else float(entry["max_velocity"])
        if not entry.get("has_acceleration_limits") or "max_acceleration" not in entry:
            raise LimitsFileError(f"{path}: joint {name!r} has no max_acceleration (has_acceleration_limits: true)")
        acceleration[i] = float(entry["max_acceleration"])
    jerky = [name for name in names if table[name].get("has_jerk_limits") and "max_jerk" in table[name]]
    jerk = None
    if jerky:
        missing = [name for name in names if name not in jerky]
        if missing:
            raise LimitsFileError(f"{path}: joint {missing[0]!r} has no max_jerk (has_jerk_limits: true) while "
                                  f"{jerky[0]!r} has one: give a jerk limit for every planned joint or none")
        jerk = np.array([float(table[name]["max_jerk"]) for name in names])
        for name, value in zip(names, jerk):
            if not (math.isfinite(value) and value > 0):
                raise LimitsFileError(f"{path}: joint {name!r}: max_jerk {value} must be > 0")
    for i, name in enumerate(names):
        if not (math.isfinite(velocity[i]) and velocity[i] > 0):
            raise LimitsFileError(f"joint {name!r}: velocity limit {velocity[i]} rad/s must be > 0")
        if not (math.isfinite(acceleration[i]) and acceleration[i] > 0):
            raise LimitsFileError(f"{path}: joint {name!r}: max_acceleration {acceleration[i]} must be > 0")
    return JointLimits(tuple(names), np.asarray(lower, dtype=float), np.asarray(upper, dtype=float),
                       velocity, acceleration, jerk)


@dataclass(frozen=True)
class TrajectoryOptions:
    """Options of time parameterisation and verification.

    Attributes:
        max_deviation_m: bound [m] on how far any robot point of a blended corner strays from where it is on
            the checked path (through the checker's lever arms); 0 = stop at every corner. Default: the node's
            obstacle margin (docs/trajectory.md).
        verify_step_rad: largest joint step [rad, inf-norm] between states checked along the interpolated
            trajectory; must be finer than the planning resolution. The checker's max_displacement bounds the
            robot-point travel between them too.
        limit_tolerance: relative excess over a velocity or acceleration limit accepted by the check (the
            trajectory meets its limits exactly; this absorbs rounding, also of times to nanoseconds).
        blend_retries: smaller blends (a quarter of the deviation each) tried at a corner whose blend fails the
            check.
        stop_at_corners: after those, stop at such a corner (the motion then follows the checked path there).
        clearance_blends: widen a corner's blend beyond max_deviation_m as far as the clearance at the corner
            allows (a Coal distance query, robot/clearance.py: every robot point of the blend stays within the
            corner's clearance of where it is at the corner); False = max_deviation_m everywhere. Only where
            max_deviation_m > 0 and the checker answers distance queries.
        clearance_share: the share of that clearance a blend may use (0, 1].
        skip_far_checks: leave out replay states that a distance query at a nearby replayed state proves to keep
            every margin (clearance_of); the report is the same as with every state checked.
        smooth_rounds: rounds of corner cutting before the timing (smooth_path: each corner replaced by two
            points on its segments where the new segments pass the checker's motion check, then the greedy
            shortcut again when smooth_greedy); 0 = the path's own corners. A path that must be followed as
            given (a straight tool move) wants 0 here, and clearance_blends off.
        smooth_greedy: the greedy shortcut after each round of corner cutting (fewer points, more motion checks).
        time_shortcuts: random shortcuts in motion time tried before the corner cutting (time_shortcut: two points
            anywhere on the path joined straight where that is faster at the velocity limits and the new segment
            passes the motion check); 0 = none. Each try that would save time costs one motion check.
        time_shortcut_seed: seed of those shortcuts' random points: the same path gets the same trajectory.
        compiled: replay with the compiled twin of replay (aastar_native._trajectory) where it is built; the
            same states (test_trajectory_clearance); False = the Python reference.
        max_jerk: jerk limit [rad/s^3] of every joint, 0 = none (the limits file's max_jerk, if any, applies as
            well, the smaller one wins). With a jerk limit the motion stops at every corner and follows the
            checked polyline exactly, each segment a Ruckig jerk-limited rest-to-rest profile
            (jerk_limited_polyline); without, the blends above.
    """

    max_deviation_m: float = 0.011   # the node's obstacle margin, robot.checker.SAFE_MARGIN
    verify_step_rad: float = 0.0125
    limit_tolerance: float = 0.01
    blend_retries: int = 1
    stop_at_corners: bool = True
    clearance_blends: bool = True
    clearance_share: float = 1.0
    skip_far_checks: bool = True
    max_jerk: float = 0.0
    smooth_rounds: int = 0
    smooth_greedy: bool = False
    time_shortcuts: int = 0
    time_shortcut_seed: int = 0
    compiled: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.max_deviation_m) and self.max_deviation_m >= 0):
            raise ValueError(f"max_deviation_m must be a finite distance >= 0 m, got {self.max_deviation_m}")
        if not (math.isfinite(self.verify_step_rad) and self.verify_step_rad > 0):
            raise ValueError(f"verify_step_rad must be > 0 rad, got {self.verify_step_rad}")
        if not (0.0 <= self.limit_tolerance < 0.5):
            raise ValueError(f"limit_tolerance must be in [0, 0.5), got {self.limit_tolerance}")
        if not (isinstance(self.blend_retries, int) and self.blend_retries >= 0):
            raise ValueError(f"blend_retries must be an integer >= 0, got {self.blend_retries!r}")
        if not (math.isfinite(self.clearance_share) and 0.0 < self.clearance_share <= 1.0):
            raise ValueError(f"clearance_share must be in (0, 1], got {self.clearance_share}")
        if not (isinstance(self.smooth_rounds, int) and self.smooth_rounds >= 0):
            raise ValueError(f"smooth_rounds must be an integer >= 0, got {self.smooth_rounds!r}")
        if not (isinstance(self.time_shortcuts, int) and self.time_shortcuts >= 0):
            raise ValueError(f"time_shortcuts must be an integer >= 0, got {self.time_shortcuts!r}")
        if not (math.isfinite(self.max_jerk) and self.max_jerk >= 0):
            raise ValueError(f"max_jerk must be a finite jerk >= 0 rad/s^3 (0 = none), got {self.max_jerk}")


@dataclass(frozen=True)
class Trajectory:
    """A trajectory as sent: times [s] from 0, positions [rad], velocities [rad/s] (n, dof).

    attempts: trajectories built and checked until this one passed; checked_states: states checked in all;
    stops: corners where the motion comes to rest; margin_segments: planned segments on which the dense check
    found states inside the checker's margin between the planner's own samples, accepted because the motion
    check of the segment passes again (see time_parameterize); notes: why earlier attempts were refused.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    attempts: int = 1
    checked_states: int = 0
    stops: int = 0
    margin_segments: tuple = ()
    notes: tuple = field(default=(), compare=False)

    @property
    def duration(self) -> float:
        return float(self.times[-1])


# -- geometry ----------------------------------------------------------------------------------------------------


def corners(path: np.ndarray) -> np.ndarray:
    """Return the path without repeated points, interior points on the line of their neighbours, and interior
    points closer than MIN_SEGMENT_RAD to the previous one; the ends stay exactly as given."""
    return corners_and_exact(path)[0]


def corners_and_exact(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (corners(path), per segment of it: True when it lies on segments of `path`).

    A segment is exact unless a point closer than MIN_SEGMENT_RAD to its neighbour was dropped at one of its ends
    (the segment then leaves `path` by up to that much); points on the line of their neighbours keep it exact.
    """
    path = np.asarray(path, dtype=float)
    if len(path) <= 2:
        return path, np.ones(max(len(path) - 1, 0), dtype=bool)
    keep = [0]
    moved = [False]   # per kept point: a point next to it was dropped as too close
    for i in range(1, len(path) - 1):
        a = path[i] - path[keep[-1]]
        b = path[i + 1] - path[i]
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        if na < MIN_SEGMENT_RAD or nb == 0.0:
            if 0.0 < na < MIN_SEGMENT_RAD:
                moved[-1] = True
            continue
        if float(np.linalg.norm(a / na - b / nb)) < 1e-12:   # straight on
            continue
        keep.append(i)
        moved.append(False)
    while len(keep) > 1 and np.linalg.norm(path[-1] - path[keep[-1]]) < MIN_SEGMENT_RAD:
        keep.pop()   # the goal stays exact: drop the point just before it instead
        moved.pop()
        moved[-1] = True
    keep.append(len(path) - 1)
    moved.append(False)
    exact = ~(np.array(moved[:-1]) | np.array(moved[1:]))
    return path[keep], exact


def corner_deviation_factors(polyline: np.ndarray, levers: np.ndarray) -> np.ndarray:
    """Return per interior corner G [m/rad]: a blend reaching `a` rad along both segments deviates <= G * a m.

    A parabolic blend reaching `a` along both segments is the quadratic Bezier curve over (corner - a u_in,
    corner, corner + a u_out). Its point at parameter t is a t^2 (u_out - u_in) away from a point of the
    incoming segment (t <= 1/2; the outgoing one for t >= 1/2), and also a t^2 u_out from one of the incoming
    segment and a (1 - t)^2 u_in from one of the outgoing segment; a joint-space offset d moves any robot point
    by at most sum(levers * |d|). G is the smaller of the two bounds.
    """
    u = np.diff(polyline, axis=0)
    u /= np.linalg.norm(u, axis=1)[:, None]
    w_in = np.abs(u[:-1]) @ levers
    w_out = np.abs(u[1:]) @ levers
    turn = np.abs(u[1:] - u[:-1]) @ levers / 4.0
    sides = w_in * w_out / (np.sqrt(w_in) + np.sqrt(w_out)) ** 2
    return np.minimum(turn, sides)


def clearance_deviations(polyline: np.ndarray, levers: np.ndarray, clearance: np.ndarray, base: float,
                         share: float = 1.0) -> np.ndarray:
    """Return per interior corner the deviation bound [m] for blend_polyline: `base`, or wider where the
    corner's clearance [m] (clearance.Clearance, one per interior corner) allows.

    The blend reaching `a` along both segments is corner + a (t^2 u_out - (1 - t)^2 u_in) at parameter t, so
    no robot point of it is farther than a max(W_in, W_out) from where it is at the corner (W(x) =
    sum(levers * |x|)): a reach of share * clearance / max(W_in, W_out) keeps every margin the corner keeps.
    That reach is given as a deviation through corner_deviation_factors (blend_polyline's cap deviation / G).
    A corner with base 0 (a stop) stays one.
    """
    p = np.asarray(polyline, dtype=float)
    u = np.diff(p, axis=0)
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = np.maximum(np.abs(u[:-1]) @ levers, np.abs(u[1:]) @ levers)
    g = corner_deviation_factors(p, levers)
    c = np.clip(np.asarray(clearance, dtype=float), -1.0, 1e3)   # no pairs at all: a clearance of 1 km
    wide = np.where((c > 0) & (w > 0), g * share * c / np.where(w > 0, w, 1.0), 0.0)
    base = np.broadcast_to(np.asarray(base, dtype=float), wide.shape)
    return np.where(base > 0, np.maximum(base, wide), 0.0)


def corner_deviations(polyline: np.ndarray, checker: StateChecker, options: TrajectoryOptions) -> np.ndarray:
    """Return the deviation bound [m] per interior corner of `polyline` that time_parameterize starts from:
    options.max_deviation_m, widened by the corner's clearance (clearance_deviations) when options.clearance_blends
    and the checker answers distance queries (clearance.clearance_of)."""
    deviation = np.full(max(len(polyline) - 2, 0), options.max_deviation_m)
    clear = clearance_of(checker) if options.clearance_blends and options.max_deviation_m > 0 else None
    if clear is None or not len(deviation):
        return deviation
    # Whole tenths of a millimetre: Coal's distances vary in their last digits with the order of queries (its
    # GJK tolerance), and the same path must get the same trajectory.
    clearance = np.floor(np.asarray(clear(polyline[1:-1]), dtype=float) / CLEARANCE_QUANTUM) * CLEARANCE_QUANTUM
    return clearance_deviations(polyline, np.asarray(checker.levers, dtype=float), clearance,
                                options.max_deviation_m, options.clearance_share)


#: Fractions of a corner's two segments tried when it is cut (smooth_path), largest cut first.
SMOOTH_FRACTIONS = (0.5, 0.25, 0.125)


def smooth_path(path: np.ndarray, checker: StateChecker, rounds: int, greedy: bool = True) -> np.ndarray:
    """Return `path` (a checked polyline, the planner's shortcut path) with gentler corners: `rounds` rounds of
    corner cutting, each followed by the greedy shortcut (core.shortcut.greedy_shortcut) when `greedy`.

    A corner w between u (the last point kept, on the segment into w) and v (the next point) is replaced by
    p = w + f (u' - w) and r = w + f (v - w) (u' the point before w in the round's input) for the first f of
    SMOOTH_FRACTIONS whose new segment p -> r passes a motion check; u -> p and r -> v lie on segments already
    checked. The motion check: two distance queries when the clearances at its ends cover it
    (W(r - p) <= c(p) + c(r): every point of the segment is within c(p) of p or c(r) of r, through the lever
    arms), else the checker's is_motion_valid. The ends stay exactly as given; the replay check of the
    trajectory is the proof of the result either way.
    """
    if rounds <= 0 or len(path) <= 2 or not hasattr(checker, "is_motion_valid"):
        return path
    valid = _new_segment_check(checker)
    out = np.asarray(path, dtype=float)
    for _ in range(rounds):
        new = [out[0]]
        for i in range(1, len(out) - 1):
            w, before, v = out[i], out[i - 1], out[i + 1]
            for f in SMOOTH_FRACTIONS:
                p, r = w + f * (before - w), w + f * (v - w)
                if valid(p, r):
                    if not np.array_equal(p, new[-1]):
                        new.append(p)
                    new.append(r)
                    break
            else:
                new.append(w)
        new.append(out[-1])
        cut = np.array(new)
        if len(cut) == len(out) and np.array_equal(cut, out):
            break
        out = greedy_shortcut(cut, valid)[0] if greedy else cut
    out = out.copy()
    out[0], out[-1] = path[0], path[-1]
    return out


# -- timing ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Profile:
    """A timed polyline: the trajectory's points, and per interval between points the corner it blends
    (polyline index, or -1 on a straight part, which lies on the polyline itself) and the segment it lies on
    (a blend: the segment it leaves)."""

    trajectory: Trajectory
    interval_corner: np.ndarray
    interval_segment: np.ndarray
    corner_speed: np.ndarray   # [rad/s] along the path at each polyline point (0 at the ends and at stops)
    corner_reach: np.ndarray   # [rad] how far each blend reaches along both of its segments


def _line_phases(sa: float, sb: float, length: float, vmax: float, amax: float) -> list[tuple[float, float]]:
    """Return the (duration [s], acceleration [rad/s^2]) phases covering `length` from speed sa to sb.

    Time-optimal within vmax and amax (accelerate, cruise, decelerate), with no phase shorter than MIN_PIECE_S:
    a short one is removed by a slightly gentler neighbour. Requires |sb^2 - sa^2| <= 2 amax length.
    """
    peak = min(vmax, math.sqrt(max((2.0 * amax * length + sa * sa + sb * sb) / 2.0, 0.0)))
    t_up, t_down = (peak - sa) / amax, (peak - sb) / amax
    cruise = max(length - (peak * peak - sa * sa) / (2 * amax) - (peak * peak - sb * sb) / (2 * amax), 0.0)
    tiny = MIN_PIECE_S
    if t_up >= tiny and t_down >= tiny:
        if 0.0 < cruise / peak < tiny:
            # A cruise shorter than MIN_PIECE_S: reach the peak a little more gently instead.
            gentle = (2 * peak * peak - sa * sa - sb * sb) / (2.0 * length)
            return [((peak - sa) / gentle, gentle), ((peak - sb) / gentle, -gentle)]
        return [(t_up, amax)] + ([(cruise / peak, 0.0)] if cruise > 0 else []) + [(t_down, -amax)]
    # One ramp is negligible: cruise at the faster end's speed and ramp at the other end, or one gentle ramp.
    top, low = (sa, sb) if sa >= sb else (sb, sa)
    ramp = (top - low) / amax
    rest = length - (top * top - low * low) / (2 * amax)
    if ramp >= tiny and top > 0 and rest / top >= tiny:
        return [(rest / top, 0.0), (ramp, -amax)] if sa >= sb else [(ramp, amax), (rest / top, 0.0)]
    if sa + sb <= 0.0:
        return [(t_up, amax), (t_down, -amax)]
    return [(2.0 * length / (sa + sb), (sb * sb - sa * sa) / (2.0 * length))]


def _corner_speeds(caps: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Return the squared path speed [rad^2/s^2] at each polyline point: as high as `caps` allows, each straight
    part i able to change its squared speed by free[i] (0 at both ends of the path)."""
    x = np.concatenate([[0.0], caps, [0.0]])
    for i in range(len(free) - 1, 0, -1):       # able to slow down for the next corner
        x[i] = min(x[i], x[i + 1] + free[i])
    for i in range(len(free) - 1):              # able to speed up from the previous corner
        x[i + 1] = min(x[i + 1], x[i] + free[i])
    return x


def _segments(polyline: np.ndarray, limits: JointLimits):
    """Return (points, segment count m, segment lengths [rad], unit directions (m, dof), and per segment the path
    speed and acceleration at which its first joint reaches its limit); refuse a polyline that has none."""
    p = np.asarray(polyline, dtype=float)
    m = len(p) - 1
    d = np.diff(p, axis=0)
    lengths = np.linalg.norm(d, axis=1)
    if m < 1 or np.any(lengths <= 0):
        raise TrajectoryError("a polyline needs at least two points and no repeated neighbours")
    u = d / lengths[:, None]
    v_line = 1.0 / np.max(np.abs(u) / limits.velocity, axis=1)
    a_line = 1.0 / np.max(np.abs(u) / limits.acceleration, axis=1)
    return p, m, lengths, u, v_line, a_line


def blend_polyline(polyline: np.ndarray, limits: JointLimits, levers: np.ndarray, deviation_m) -> Profile:
    """Time `polyline` (m + 1, dof) with straight lines and parabolic blends deviating at most `deviation_m`.

    deviation_m: one bound [m] or one per interior corner (0 = stop there). The first point is exactly
    polyline[0] and the last exactly polyline[-1], both at rest. A blend at path speed s lasts
    T = max(s k, MIN_PIECE_S), k = max_j |u_out,j - u_in,j| / a_max,j, so no joint accelerates beyond its
    limit; it reaches s T / 2 along both segments, at most 0.45 of either and at most deviation / G
    (corner_deviation_factors).
    """
    p, m, lengths, u, v_line, a_line = _segments(polyline, limits)
    vel, acc = limits.velocity, limits.acceleration
    tiny = MIN_PIECE_S
    deviation = np.broadcast_to(np.asarray(deviation_m, dtype=float), (m - 1,))
    k = np.max(np.abs(u[1:] - u[:-1]) / acc, axis=1) if m > 1 else np.zeros(0)
    reach_cap = np.zeros(m + 1)                           # per polyline point [rad]
    if m > 1:
        g = corner_deviation_factors(p, np.asarray(levers, dtype=float))
        with np.errstate(divide="ignore"):
            bound = np.where(g > 0, deviation / np.where(g > 0, g, 1.0), np.inf)
        reach_cap[1:-1] = np.where(deviation > 0, np.minimum(0.45 * np.minimum(lengths[:-1], lengths[1:]), bound),
                                   0.0)
    straight = lengths - reach_cap[:-1] - reach_cap[1:]  # shortest each straight part can be [rad]
    inner = reach_cap[1:-1]
    caps = np.minimum.reduce([2.0 * inner / np.maximum(k, 1e-300),          # blend at the acceleration limit
                              (2.0 * inner / tiny) ** 2,                     # blend of MIN_PIECE_S
                              np.minimum(v_line[:-1], v_line[1:]) ** 2,
                              # the straight parts next to a corner last at least MIN_PIECE_S
                              (np.minimum(straight[:-1], straight[1:]) / tiny) ** 2]) if m > 1 else np.zeros(0)
    speed = np.sqrt(_corner_speeds(caps, 2.0 * a_line * straight))
    kk = np.concatenate([[0.0], k, [0.0]])
    blend_time = np.where(speed > 0, np.maximum(speed * kk, tiny), 0.0)
    reach = 0.5 * speed * blend_time                      # blend reach along each of its segments [rad]

    times, points, velocities, tags, segments = [0.0], [p[0]], [np.zeros(p.shape[1])], [], []
    t = 0.0
    for i in range(m):
        s, v = reach[i], speed[i]
        for duration, a in _line_phases(speed[i], speed[i + 1], lengths[i] - reach[i] - reach[i + 1], v_line[i],
                                        a_line[i]):
            s += v * duration + 0.5 * a * duration * duration
            v += a * duration
            t += duration
            times.append(t)
            points.append(p[i] + u[i] * min(s, lengths[i]))
            velocities.append(u[i] * max(v, 0.0))
            tags.append(-1)
            segments.append(i)
        # Pin the straight part's end to its geometry (rounding of the sums above).
        points[-1] = p[i] + u[i] * (lengths[i] - reach[i + 1])
        velocities[-1] = u[i] * speed[i + 1]
        if i + 1 < m and speed[i + 1] > 0:
            t += blend_time[i + 1]
            times.append(t)
            points.append(p[i + 1] + u[i + 1] * reach[i + 1])
            velocities.append(u[i + 1] * speed[i + 1])
            tags.append(i + 1)
            segments.append(i)
    positions = np.array(points)
    positions[0], positions[-1] = p[0], p[-1]
    vels = np.array(velocities)
    vels[0] = vels[-1] = 0.0
    stops = int(np.count_nonzero(speed[1:-1] == 0))
    return Profile(Trajectory(np.array(times), positions, vels, stops=stops), np.array(tags, dtype=int),
                   np.array(segments, dtype=int), speed, reach)


def jerk_limits(limits: JointLimits, options: TrajectoryOptions) -> np.ndarray | None:
    """Return the jerk limit [rad/s^3] per joint that applies (limits file and options.max_jerk), or None."""
    jerk = limits.jerk
    if options.max_jerk > 0:
        jerk = np.full(len(limits.names), options.max_jerk) if jerk is None else np.minimum(jerk, options.max_jerk)
    return jerk


def jerk_limited_polyline(polyline: np.ndarray, limits: JointLimits, jerk: np.ndarray) -> Profile:
    """Time `polyline` (m + 1, dof) with a stop at every corner, each segment a jerk-limited rest-to-rest motion.

    Ruckig computes the segment's time-optimal profile of the path parameter (one degree of freedom: the path
    speed, acceleration and jerk at which the first joint reaches its velocity, acceleration or jerk limit).
    Every joint moves along the segment in proportion, so the motion stays on the checked polyline. The profile is
    piecewise cubic (constant jerk) and the points sit at its switches, where a controller's cubic Hermite
    interpolation reproduces it exactly; a phase shorter than MIN_PIECE_S is merged into the next one (the
    replay check then bounds the jerk of the merged piece).
    """
    from ruckig import InputParameter, Result, Ruckig
    from ruckig import Trajectory as RuckigTrajectory

    p, m, lengths, u, v_line, a_line = _segments(polyline, limits)
    j_line = 1.0 / np.max(np.abs(u) / np.asarray(jerk, dtype=float), axis=1)
    otg = Ruckig(1)
    times, points, velocities, segments = [0.0], [p[0]], [np.zeros(p.shape[1])], []
    t = 0.0
    for i in range(m):
        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [float(lengths[i])], [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [float(v_line[i])], [float(a_line[i])], \
            [float(j_line[i])]
        out = RuckigTrajectory(1)
        result = otg.calculate(inp, out)
        if result not in (Result.Working, Result.Finished):
            raise TrajectoryError(f"segment {i}: Ruckig found no jerk-limited profile ({result})")
        prof = out.profiles[0][0]
        pending = 0.0
        for k, dt in enumerate(prof.t):
            pending += dt
            if pending <= 0.0 or (pending < MIN_PIECE_S and k < len(prof.t) - 1):
                continue
            t += pending
            pending = 0.0
            times.append(t)
            points.append(p[i] + u[i] * min(max(prof.p[k + 1], 0.0), lengths[i]))
            velocities.append(u[i] * max(prof.v[k + 1], 0.0))
            segments.append(i)
        points[-1], velocities[-1] = p[i + 1].copy(), np.zeros(p.shape[1])
    positions = np.array(points)
    positions[0], positions[-1] = p[0], p[-1]
    return Profile(Trajectory(np.array(times), positions, np.array(velocities), stops=m - 1),
                   np.full(len(segments), -1, dtype=int), np.array(segments, dtype=int), np.zeros(m + 1),
                   np.zeros(m + 1))


# -- interpolation as a controller does it -----------------------------------------------------------------------


def cubic_hermite_coefficients(p0, p1, m0, m1) -> tuple[np.ndarray, np.ndarray]:
    """Return (c2, c3) of the cubic p(s) = p0 + m0 s + c2 s^2 + c3 s^3, s in [0, 1], from p0 to p1 with slopes
    dp/ds m0 and m1 (a velocity [rad/s] times the interval [s]): what a joint_trajectory_controller given
    positions and velocities follows between two points."""
    p0, p1, m0, m1 = (np.asarray(x, dtype=float) for x in (p0, p1, m0, m1))
    return 3.0 * (p1 - p0) - 2.0 * m0 - m1, 2.0 * (p0 - p1) + m0 + m1


@dataclass(frozen=True)
class Replay:
    """Dense states of a controller's cubic Hermite interpolation between a trajectory's points.

    positions (n, dof) [rad] from the first point to the last; interval[i]: the interval between points that
    state i lies in (state 0, the first point, in interval 0), at fraction s[i] of it. Per interval (k, dof):
    velocity_peak [rad/s] and acceleration_peak [rad/s^2], the exact largest magnitudes of the cubic's
    derivatives.
    """

    positions: np.ndarray
    interval: np.ndarray
    s: np.ndarray
    velocity_peak: np.ndarray
    acceleration_peak: np.ndarray
    jerk: np.ndarray | None = None   # (k, dof) [rad/s^3] the cubic's (constant) jerk per interval


def replay(traj: Trajectory, max_step: float, levers: np.ndarray | None = None,
           max_displacement: float | None = None, cells: int = 8) -> Replay:
    """Replay the cubic Hermite interpolation of `traj` with consecutive states at most `max_step` apart
    [rad, per joint] and, with `levers` and `max_displacement`, no robot point moving more than that [m].

    The states are spread by distance travelled, not by time: each interval is cut into `cells`, the joint
    speeds bounded exactly on each cell, and the states placed at equal steps of the travel those bounds allow.
    """
    t, p, v = traj.times, traj.positions, traj.velocities
    h = np.diff(t)[:, None]
    p0, p1, m0, m1 = p[:-1], p[1:], v[:-1] * h, v[1:] * h
    # p(s) = p0 + m0 s + c2 s^2 + c3 s^3 for s in [0, 1] over each interval; dp/ds = m0 + 2 c2 s + 3 c3 s^2.
    c2, c3 = cubic_hermite_coefficients(p0, p1, m0, m1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_star = np.where(c3 != 0, -c2 / (3.0 * c3), -1.0)       # where |dp/ds| may peak inside (0, 1)
        at_star = m0 - c2 * c2 / (3.0 * c3)
    inside = (s_star > 0) & (s_star < 1)
    slope = np.maximum(np.maximum(np.abs(m0), np.abs(m1)), np.where(inside, np.abs(at_star), 0.0))
    velocity_peak = slope / h
    acceleration_peak = np.maximum(np.abs(2.0 * c2), np.abs(2.0 * c2 + 6.0 * c3)) / (h * h)
    # |dp/ds| on each cell, bounded by its ends and the peak if it falls in the cell: (k, cells, dof).
    edges = np.linspace(0.0, 1.0, cells + 1)
    e = edges[None, :, None]
    speed = np.abs(m0[:, None] + e * (2.0 * c2[:, None] + 3.0 * c3[:, None] * e))
    bound = np.maximum(speed[:, :-1], speed[:, 1:])
    cell = np.minimum(np.floor(np.clip(s_star, 0.0, 1.0) * cells).astype(int), cells - 1)
    peak_cell = np.zeros_like(bound, dtype=bool)
    np.put_along_axis(peak_cell, cell[:, None, :], inside[:, None, :], axis=1)
    bound = np.where(peak_cell, np.maximum(bound, np.abs(at_star)[:, None, :]), bound)
    # Steps allowed per cell by both criteria; the states go at equal shares of their running sum.
    steps = np.max(bound, axis=2) / max_step
    if levers is not None and max_displacement is not None:
        steps = np.maximum(steps, (bound @ np.asarray(levers, dtype=float)) / max_displacement)
    steps /= cells
    counts = np.maximum(1, np.ceil(steps.sum(axis=1) - 1e-9)).astype(int)
    cum = np.concatenate([[0.0], np.cumsum(steps.ravel())])
    grid = (np.arange(len(counts))[:, None] + edges[None, :-1]).ravel()
    grid = np.concatenate([grid, [float(len(counts))]])            # global parameter: interval + s
    interval = np.repeat(np.arange(len(counts)), counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    k = np.arange(len(interval)) - first[interval] + 1
    start = cum[np.arange(len(counts)) * cells]
    total = cum[(np.arange(len(counts)) + 1) * cells] - start
    where = np.interp(start[interval] + total[interval] * k / counts[interval], cum, grid)
    s = np.clip(where - interval, 0.0, 1.0)
    s[k == counts[interval]] = 1.0
    f = s[:, None]
    pos = p0[interval] + f * (m0[interval] + f * (c2[interval] + f * c3[interval]))
    pos[np.cumsum(counts) - 1] = p1                                       # interval ends exactly at the points
    return Replay(np.vstack([p[:1], pos]), np.concatenate([[0], interval]), np.concatenate([[0.0], s]),
                  velocity_peak, acceleration_peak, 6.0 * c3 / (h * h * h))


def _compiled_trajectory():
    global _NATIVE_TRAJECTORY
    if _NATIVE_TRAJECTORY is None:
        try:
            from aastar_native import _trajectory
        except ImportError:
            _NATIVE_TRAJECTORY = False
        else:
            _NATIVE_TRAJECTORY = _trajectory
    return _NATIVE_TRAJECTORY or None


_NATIVE_TRAJECTORY = None


def _compiled_blend(polyline: np.ndarray, limits: JointLimits, levers: np.ndarray, deviation_m) -> Profile:
    """blend_polyline() in compiled code (aastar_native._trajectory): the same Profile."""
    p = np.ascontiguousarray(polyline, dtype=float)
    m = len(p) - 1
    deviation = np.ascontiguousarray(np.broadcast_to(np.asarray(deviation_m, dtype=float), (max(m - 1, 0),)))
    try:
        times, positions, velocities, tags, segments, speed, reach = _compiled_trajectory().blend(
            p, np.ascontiguousarray(limits.velocity, dtype=float), np.ascontiguousarray(limits.acceleration, dtype=float),
            np.ascontiguousarray(levers, dtype=float), deviation, MIN_PIECE_S)
    except ValueError as exc:
        raise TrajectoryError(str(exc)) from None
    stops = int(np.count_nonzero(speed[1:-1] == 0))
    return Profile(Trajectory(times, positions, velocities, stops=stops), tags.astype(int), segments.astype(int),
                   speed, reach)


def _compiled_replay(traj: Trajectory, max_step: float, levers: np.ndarray | None = None,
                     max_displacement: float | None = None) -> Replay:
    """replay() in compiled code (aastar_native._trajectory), 8 cells per interval: the same Replay."""
    native = _compiled_trajectory()
    use = levers is not None and max_displacement is not None
    out = native.replay(np.ascontiguousarray(traj.times, dtype=float),
                        np.ascontiguousarray(traj.positions, dtype=float),
                        np.ascontiguousarray(traj.velocities, dtype=float), float(max_step),
                        np.ascontiguousarray(levers if use else np.zeros(0), dtype=float),
                        float(max_displacement) if use else -1.0)
    return Replay(*out)


def verified_replay(traj: Trajectory, checker: StateChecker, options: TrajectoryOptions = TrajectoryOptions()
                    ) -> Replay:
    """Return the replay verify_trajectory checks: at options.verify_step_rad with the checker's lever arms and
    largest displacement, compiled (options.compiled, aastar_native installed) or in Python (the same Replay)."""
    replayer = _compiled_replay if options.compiled and _compiled_trajectory() is not None else replay
    return replayer(traj, options.verify_step_rad, getattr(checker, "levers", None),
                    getattr(checker, "max_displacement", None))


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of verify_trajectory: ok, or the first problem found, and how many states were checked.

    checked_states: replayed states verified, by a state check or by a distance query near them;
    state_checks: of those, the ones given to the checker's states_valid (all with options.skip_far_checks off).
    On a collision, bad_states (k, dof) holds every invalid replayed state and bad_intervals the interval
    between points each lies in.
    """

    ok: bool
    checked_states: int
    reason: str | None = None
    kind: str | None = None   # "rate" (velocity/acceleration), "position", "collision" or "shape"
    bad_intervals: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    bad_states: np.ndarray | None = None
    state_checks: int = 0

    def __bool__(self) -> bool:
        return self.ok


def verify_trajectory(traj: Trajectory, limits: JointLimits, checker: StateChecker,
                      options: TrajectoryOptions = TrajectoryOptions(), jerk: np.ndarray | None = None,
                      known_intervals: np.ndarray | None = None) -> VerifyReport:
    """Check the controller's interpolation of `traj`: shape, position, velocity and acceleration limits (and
    `jerk` [rad/s^3] per joint when given), and every replayed state against `checker` in one states_valid call
    (states a distance query proves valid left out: options.skip_far_checks).

    known_intervals: bool per interval between points, True where the interpolation lies on a straight motion that
    passed `checker.is_motion_valid` (time_parameterize's checked_segments): its replayed states are left out of
    the state check too, unless outside the joint limits. None: every interval is checked.
    """
    names = limits.names
    if traj.positions.ndim != 2 or traj.positions.shape[1] != len(names) or \
            traj.velocities.shape != traj.positions.shape or traj.times.shape != traj.positions.shape[:1]:
        return VerifyReport(False, 0, f"positions and velocities must have shape (n, {len(names)}) with n times, "
                                      f"got {traj.positions.shape}, {traj.velocities.shape}, {traj.times.shape}",
                            "shape")
    if len(traj.times) < 2 or traj.times[0] != 0.0 or np.any(np.diff(traj.times) <= 0):
        return VerifyReport(False, 0, "times must start at 0 and strictly increase over at least two points", "shape")
    for label, arr in (("time", traj.times), ("position", traj.positions), ("velocity", traj.velocities)):
        if not np.all(np.isfinite(arr)):
            return VerifyReport(False, 0, f"a {label} is NaN or infinite", "shape")
    if np.any(traj.velocities[-1] != 0.0):
        return VerifyReport(False, 0, "the last point does not come to rest (velocity must be 0)", "shape")
    kind = "cubic interpolation"
    rep = verified_replay(traj, checker, options)
    pos = rep.positions
    outside = (pos < limits.lower - 1e-9) | (pos > limits.upper + 1e-9)
    if np.any(outside):
        i, j = (int(a[0]) for a in np.nonzero(outside))
        return VerifyReport(False, 0, f"{kind}: {names[j]} reaches {pos[i, j]:.4f} rad, outside its limits "
                                      f"[{limits.lower[j]:.3f}, {limits.upper[j]:.3f}] rad", "position")
    tol = 1.0 + options.limit_tolerance
    rates = [("velocity", rep.velocity_peak, limits.velocity, "rad/s"),
             ("acceleration", rep.acceleration_peak, limits.acceleration, "rad/s^2")]
    if jerk is not None:
        rates.append(("jerk", np.abs(rep.jerk), np.asarray(jerk, dtype=float), "rad/s^3"))
    for label, peak, limit, unit in rates:
        over = peak > limit * tol
        if np.any(over):
            k, j = (int(a[0]) for a in np.nonzero(over))
            return VerifyReport(False, 0, f"{kind}: {names[j]} {label} {peak[k, j]:.3f} {unit} exceeds its limit "
                                          f"{limit[j]:.3f} {unit} (between points {k} and {k + 1})", "rate")
    # States on a known straight motion: those of its intervals, the point closing it included (the first state is
    # the start, on the first interval's motion). States outside the joint limits are checked wherever they are.
    known = None if known_intervals is None else np.asarray(known_intervals, dtype=bool)[rep.interval]
    lower = getattr(getattr(checker, "robot", None), "lower", limits.lower)
    upper = getattr(getattr(checker, "robot", None), "upper", limits.upper)
    forced = np.any((pos < lower) | (pos > upper), axis=1)
    clear = clearance_of(checker) if options.skip_far_checks else None
    if clear is None:
        todo = None if known is None else np.flatnonzero(~known | forced)
    else:
        levers = np.asarray(checker.levers, dtype=float)
        travel = options.verify_step_rad * float(np.sum(levers))
        if getattr(checker, "max_displacement", None) is not None:
            travel = min(travel, float(checker.max_displacement))
        compiled = hasattr(clear, "states_to_check")   # the compiled twin of states_to_check
        picked = []
        for a, b in _runs(None if known is None else ~known, len(pos)):   # each run: consecutive replayed states
            chosen = clear.states_to_check(pos[a:b], travel, forced[a:b], NEAR_RUN) if compiled else \
                states_to_check(pos[a:b], clear, travel, forced[a:b])
            picked.append(np.asarray(chosen, dtype=np.int64) + a)
        if known is not None:
            picked.append(np.flatnonzero(known & forced))
        todo = picked[0] if len(picked) == 1 else np.unique(np.concatenate(picked))
    if todo is None:
        valid = np.asarray(checker.states_valid(pos), dtype=bool)
    else:
        valid = np.ones(len(pos), dtype=bool)
        if len(todo):
            valid[todo] = np.asarray(checker.states_valid(pos[todo]), dtype=bool)
    checks = len(pos) if todo is None else len(todo)
    if not np.all(valid):
        bad = np.flatnonzero(~valid)
        q, k = pos[bad[0]], int(rep.interval[bad[0]])
        return VerifyReport(False, len(pos), f"{kind} passes an invalid state between points {k} and {k + 1}: "
                                             f"{checker.explain(q) or 'state check failed'}", "collision",
                            rep.interval[bad], pos[bad], checks)
    return VerifyReport(True, len(pos), state_checks=checks)


#: States checked in a row, without a distance query, after a query found the robot near something.
NEAR_RUN = 8


def _runs(mask: np.ndarray | None, n: int) -> list[tuple[int, int]]:
    """Return the (start, end) index ranges of the True runs of `mask` (None: one run over all n)."""
    if mask is None:
        return [(0, n)] if n else []
    edges = np.flatnonzero(np.diff(np.concatenate([[False], mask, [False]]).astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def states_to_check(states: np.ndarray, clearance, travel: float, forced: np.ndarray | None = None) -> np.ndarray:
    """Return the indices (ascending) of the replayed `states` that a state check must see; the others keep
    every margin of the checker, proven by a distance query at a state near them.

    Consecutive states are at most `travel` [m] of robot-point motion apart along the interpolation (the
    replay's max_displacement, or its joint step through the lever arms). A query at state a with clearance
    c > 0 (clearance.Clearance) proves every state within floor(c / travel) states of a (either side), a
    included. After a query that proves nothing beyond its own state, the next NEAR_RUN states are checked
    without one. `forced` (bool per state): states checked in any case (outside the joint limits).
    """
    n = len(states)
    need = np.zeros(n, dtype=bool)
    p, guess = 0, 0
    while p < n:
        a = min(p + guess, n - 1)
        c = float(clearance(states[a:a + 1])[0]) - 1e-6
        k = int(c // travel) if c > 0 and math.isfinite(c) else (n if c == math.inf else -1)
        if k < 1:
            end = min(n, max(a, p) + NEAR_RUN)
            need[p:end] = True
            p, guess = end, 0
            continue
        if a - k > p:
            need[p:a - k] = True
        p, guess = a + k + 1, k
    if forced is not None:
        need |= forced
    return np.flatnonzero(need)


# -- the trajectory step -----------------------------------------------------------------------------------------


def _margin_only(checker: StateChecker, polyline: np.ndarray, segments: list[int], states: np.ndarray) -> bool:
    """Return True if `states`, invalid states on the straight `segments` of the planned path, are within the
    checker's margin but in contact with nothing, and the motion check of every such segment passes.

    The motion check samples a segment so that no robot point travels more than max_displacement between
    samples; with an obstacle margin above half of that, a segment whose samples are valid touches no obstacle
    anywhere (robot.checker.CollisionChecker). The states themselves are checked for contact, self-contact too.
    """
    margin = getattr(checker, "margin", None)
    step = getattr(checker, "max_displacement", None)
    if margin is None or step is None or not margin > step / 2 or not hasattr(checker, "without_margin"):
        return False
    if not all(checker.is_motion_valid(polyline[i], polyline[i + 1]) for i in segments):
        return False
    return bool(np.all(checker.without_margin().states_valid(states)))


def time_parameterize(path: np.ndarray, limits: JointLimits, checker: StateChecker,
                      options: TrajectoryOptions = TrajectoryOptions(), checked_segments: bool = False) -> Trajectory:
    """Return a verified trajectory along `path` (n, dof) from exactly path[0] to exactly path[-1].

    Every replayed state is checked with `checker` (limits, collisions with its margins) at the options' step.
    checked_segments: every segment of `path` passed `checker.is_motion_valid` (a planned path): the straight parts
    of the trajectory lie on those segments and are not checked again, only its blends (and any state outside the
    joint limits), when those checks prove the segments contact-free (motion_checks_prove_contact_free: a margin
    above half the checker's max_displacement, no path constraints, whose motion check samples the constraints at
    its own step only); else every replayed state is checked.
    A blend with an invalid state is made smaller, then replaced by a stop. A straight part lies on a segment
    of the planned path, which no blend can change: an invalid state there refuses the trajectory unless it is
    only inside the margin, touching nothing, on a segment whose motion check passes (_margin_only); the
    trajectory then notes those segments in margin_segments. Raise TrajectoryError naming every refused
    attempt's problem.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] != len(limits.names):
        raise TrajectoryError(f"path must have shape (n >= 1, {len(limits.names)}), got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise TrajectoryError("path holds a NaN or infinite joint value")
    checked = bool(checked_segments) and motion_checks_prove_contact_free(checker)
    with borrowed(checker):   # one instance of the distance queries for the whole step (clearance.borrowed)
        return _smoothed_or_planned(path, limits, checker, options, checked)


def _new_segment_check(checker: StateChecker) -> Callable[[np.ndarray, np.ndarray], bool]:
    """Return the motion check of a segment that smoothing adds (smooth_path, time_shortcut): two distance queries
    when the clearances c at its ends cover it (W(b - a) <= c(a) + c(b), W the lever arms: every point of it is
    within c(a) of a or c(b) of b), else the checker's is_motion_valid."""
    clear = clearance_of(checker)
    levers = np.asarray(checker.levers, dtype=float)

    def valid(a: np.ndarray, b: np.ndarray) -> bool:
        if clear is not None:
            ca, cb = clear(np.vstack([a, b]))
            if ca > 0 and cb > 0 and float(np.abs(b - a) @ levers) <= ca + cb - 2e-6:
                return True
        return bool(checker.is_motion_valid(a, b))

    return valid


def time_shortcut(path: np.ndarray, checker: StateChecker, velocity: np.ndarray, tries: int,
                  seed: int = 0) -> tuple[np.ndarray, int]:
    """Return (`path` shortened in motion time, motion checks made): `tries` random shortcuts.

    A path's time at the velocity limits is the sum over its segments of max_j |dq_j| / v_j (the slowest joint
    sets a straight segment's pace). Each try draws two points at random times along the path (a seeded
    generator: the same path gives the same result), on two different segments, and replaces the part between
    them by the straight segment joining them when that segment is faster and passes the motion check
    (_new_segment_check). Both points lie on segments of the path, so every segment of the result has passed a
    motion check. Unlike the planner's greedy shortcut, which keeps only its own points and shortens in radians,
    the points may lie anywhere on a segment and the measure is the time, so a slow joint's motion is spread
    over the fast joints' detours. A greedy shortcut over the result (core.shortcut.greedy_shortcut, the same
    check) then drops the points a checked chord can skip. The ends stay exactly as given.
    """
    out = np.asarray(path, dtype=float)
    if tries <= 0 or len(out) <= 2 or not hasattr(checker, "is_motion_valid"):
        return out, 0
    inverse = 1.0 / np.asarray(velocity, dtype=float)
    valid = _new_segment_check(checker)
    rng = np.random.default_rng(seed)
    checks = 0
    for _ in range(tries):
        if len(out) <= 2:
            break
        pace = np.max(np.abs(np.diff(out, axis=0)) * inverse, axis=1)
        at = np.concatenate([[0.0], np.cumsum(pace)])
        s1, s2 = np.sort(rng.uniform(0.0, at[-1], 2))
        i = min(int(np.searchsorted(at, s1, side="right")) - 1, len(out) - 2)
        j = min(int(np.searchsorted(at, s2, side="right")) - 1, len(out) - 2)
        if i >= j or pace[i] <= 0 or pace[j] <= 0:   # the same segment, or a repeated point
            continue
        p = out[i] + (s1 - at[i]) / pace[i] * (out[i + 1] - out[i])
        q = out[j] + (s2 - at[j]) / pace[j] * (out[j + 1] - out[j])
        # A point next to a corner is that corner (no segment shorter than corners() keeps).
        near_i = float(np.max(np.abs(p - out[i]))) <= MIN_SEGMENT_RAD
        near_j = float(np.max(np.abs(q - out[j + 1]))) <= MIN_SEGMENT_RAD
        p, s1 = (out[i], at[i]) if near_i else (p, s1)
        q, s2 = (out[j + 1], at[j + 1]) if near_j else (q, s2)
        if float(np.max(np.abs(q - p) * inverse)) >= (s2 - s1) - 1e-9:
            continue
        checks += 1
        if valid(p, q):
            middle = [x[None] for x, near in ((p, near_i), (q, near_j)) if not near]
            out = np.vstack([out[:i + 1], *middle, out[j + 1:]])
    if len(out) > 2:
        # Each kept chord adds up to two points; the greedy shortcut then drops those a checked chord can skip.
        out, spent = greedy_shortcut(out, valid)
        checks += spent
    out = out.copy()
    out[0], out[-1] = path[0], path[-1]
    return out, checks


def _smoothed_or_planned(path: np.ndarray, limits: JointLimits, checker: StateChecker,
                         options: TrajectoryOptions, checked: bool = False) -> Trajectory:
    # A smoothed path's new segments passed smooth_path's (or time_shortcut's) check; the rest lie on the path's own.
    if (options.smooth_rounds > 0 or options.time_shortcuts > 0) and len(path) > 2:
        smoothed = time_shortcut(path, checker, limits.velocity, options.time_shortcuts,
                                 options.time_shortcut_seed)[0]
        smoothed = smooth_path(smoothed, checker, options.smooth_rounds, options.smooth_greedy)
        if not (len(smoothed) == len(path) and np.array_equal(smoothed, path)):
            try:
                return _time_parameterize(smoothed, limits, checker, options, checked)
            except TrajectoryError as exc:   # the path as planned, whose segments the planner checked
                traj = _time_parameterize(path, limits, checker, options, checked)
                return replace(traj, notes=(f"smoothed path refused ({exc}); the planned path timed instead",)
                               + traj.notes)
    return _time_parameterize(path, limits, checker, options, checked)


def motion_checks_prove_contact_free(checker) -> bool:
    """Return True if a motion that passed `checker.is_motion_valid` touches nothing anywhere along it: its samples
    are at most max_displacement of robot-point travel apart, each at least the margin from everything, and the
    margin is above half of that; False also for a checker with path constraints (ConstrainedChecker), whose
    motion check tests the constraints at its samples only."""
    margin = getattr(checker, "margin", None)
    step = getattr(checker, "max_displacement", None)
    return margin is not None and step is not None and margin > step / 2 and \
        getattr(checker, "constraints_key", None) is None


def _known_intervals(profile: "Profile", exact: np.ndarray, checked: bool) -> np.ndarray | None:
    """Return per interval of the profile's trajectory whether it lies on a checked segment (None: none known)."""
    if not checked:
        return None
    return (profile.interval_corner < 0) & exact[profile.interval_segment]


def _time_parameterize(path: np.ndarray, limits: JointLimits, checker: StateChecker,
                       options: TrajectoryOptions, on_checked: bool = False) -> Trajectory:
    """time_parameterize of a validated path as it is (no smoothing); on_checked: its segments passed the motion
    check."""
    start, goal = path[0].copy(), path[-1].copy()
    polyline, exact = corners_and_exact(path)
    if float(np.sum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))) < MIN_SEGMENT_RAD:
        # Nothing to move: two points at rest (one would be no trajectory for a controller), far enough apart
        # in time that the cubic between them stays within the limits.
        step = np.abs(goal - start)
        duration = max(0.01, float(np.max(np.sqrt(6.0 * step / limits.acceleration))),
                       float(np.max(1.5 * step / limits.velocity)))
        zeros = np.zeros((2, path.shape[1]))
        return Trajectory(np.array([0.0, duration]), np.vstack([start, goal]), zeros)
    levers = np.asarray(checker.levers, dtype=float)
    jerk = jerk_limits(limits, options)
    if jerk is not None:
        return _jerk_limited(polyline, limits, checker, options, jerk, exact if on_checked else None)
    deviation = corner_deviations(polyline, checker, options)
    shrunk = np.zeros(len(deviation), dtype=int)
    problems, checked, attempt = [], 0, 0
    while True:
        attempt += 1
        timer = _compiled_blend if options.compiled and _compiled_trajectory() is not None else blend_polyline
        profile = timer(polyline, limits, levers, deviation)
        report = verify_trajectory(profile.trajectory, limits, checker, options,
                                   known_intervals=_known_intervals(profile, exact, on_checked))
        checked += report.checked_states
        if report.ok:
            return replace(profile.trajectory, attempts=attempt, checked_states=checked, notes=tuple(problems))
        problems.append(f"attempt {attempt} ({len(polyline) - 2} corners, {profile.trajectory.stops} at rest): "
                        f"{report.reason}")
        if report.kind != "collision":
            break
        corner_of = profile.interval_corner[report.bad_intervals]
        blends = sorted({int(c) for c in corner_of if c >= 0})
        if not blends:
            segments = sorted({int(i) for i in profile.interval_segment[report.bad_intervals]})
            if _margin_only(checker, polyline, segments, report.bad_states):
                return replace(profile.trajectory, attempts=attempt, checked_states=checked,
                               margin_segments=tuple(segments),
                               notes=tuple(problems[:-1]) + (f"accepted: {problems[-1]} (inside the margin only, "
                                                             f"on segments {segments} whose motion check passes)",))
            problems.append("the planned path itself fails the check there; no blend can help")
            break
        for c in blends:
            shrunk[c - 1] += 1
            if shrunk[c - 1] <= options.blend_retries:
                deviation[c - 1] /= 4.0
            elif options.stop_at_corners:
                deviation[c - 1] = 0.0
            else:
                raise TrajectoryError("no trajectory within limits and collision-free: " + "; ".join(problems))
    raise TrajectoryError("no trajectory within limits and collision-free: " + "; ".join(problems))


def _jerk_limited(polyline: np.ndarray, limits: JointLimits, checker: StateChecker, options: TrajectoryOptions,
                  jerk: np.ndarray, exact: np.ndarray | None = None) -> Trajectory:
    """time_parameterize with a jerk limit: jerk_limited_polyline, its replay checked like any other (jerk too);
    exact: per polyline segment, True when it lies on a checked segment (None: nothing known)."""
    profile = jerk_limited_polyline(polyline, limits, jerk)
    report = verify_trajectory(profile.trajectory, limits, checker, options, jerk=jerk,
                               known_intervals=_known_intervals(profile, exact, exact is not None))
    if report.ok:
        return replace(profile.trajectory, checked_states=report.checked_states)
    problem = f"jerk-limited, {len(polyline) - 2} corners at rest: {report.reason}"
    if report.kind == "collision":
        segments = sorted({int(i) for i in profile.interval_segment[report.bad_intervals]})
        if _margin_only(checker, polyline, segments, report.bad_states):
            return replace(profile.trajectory, checked_states=report.checked_states, margin_segments=tuple(segments),
                           notes=(f"accepted: {problem} (inside the margin only, on segments {segments} whose "
                                  f"motion check passes)",))
        problem += "; the planned path itself fails the check there"
    raise TrajectoryError("no jerk-limited trajectory within limits and collision-free: " + problem)
