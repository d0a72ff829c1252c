"""Straight tool moves: a link's Cartesian path through waypoints, with MoveIt's meaning of compute_cartesian_path.

From the start, the link's pose is interpolated towards each waypoint in turn (position on the straight line,
orientation by slerp) in steps of at most `max_step` [m] (and `max_rotation_step` [rad]). Each step's joint
solution continues from the previous one: Newton steps on the link's Jacobian from the previous solution (plus
the previous step's joint motion as the guess), so the path stays on one branch of the inverse kinematics.
A step is kept only if

- it converges within the step tolerances and inside the joint limits;
- the joint-space segment from the previous solution keeps the link near the line: at its midpoint the link is
  within `deviation` [m] of the midpoint's pose (a jump to another branch of the IK passes far from it);
- no joint moves more than the absolute jump thresholds (revolute [rad], prismatic [m]; 0 = not tested);
- with avoid_collisions, the segment passes the checker's motion check and its end the state check;
- the path constraints hold on the segment (a ConstrainedChecker's checks; without avoid_collisions only the
  constraints are checked).

The first step that fails ends the path; MoveIt's relative jump test then cuts the path before the first step
whose joint distance (sum over the joints) exceeds `jump_threshold` times the mean step. The answer is the longest
valid prefix and its fraction of the steps: a joint jump is never returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin

from .model import RobotModel

#: Fewest steps MoveIt's relative jump test needs (with fewer it is not applied, as in MoveIt).
MIN_STEPS_FOR_JUMP_TEST = 10


class CartesianError(ValueError):
    """A Cartesian path request that cannot be served: the fault is named."""


@dataclass(frozen=True)
class CartesianOptions:
    """Options of a Cartesian path.

    max_step [m]: largest translation of the link between two steps (> 0). max_rotation_step [rad]: largest
    rotation between two steps. jump_threshold: MoveIt's relative test (0 = off). revolute_jump_threshold [rad],
    prismatic_jump_threshold [m]: MoveIt's absolute tests per joint (0 = off). avoid_collisions: check every
    segment against the scene. deviation [m]: farthest the link may be from the interpolated pose at the midpoint
    of a step's joint segment. position_tolerance [m], orientation_tolerance [rad]: a step's IK tolerances.
    """

    max_step: float = 0.005
    max_rotation_step: float = 0.05
    jump_threshold: float = 0.0
    revolute_jump_threshold: float = 0.0
    prismatic_jump_threshold: float = 0.0
    avoid_collisions: bool = True
    deviation: float = 0.001
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    iterations: int = 10

    def __post_init__(self):
        for name in ("max_step", "max_rotation_step", "deviation", "position_tolerance", "orientation_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise CartesianError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("jump_threshold", "revolute_jump_threshold", "prismatic_jump_threshold"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise CartesianError(f"{name} must be a finite number >= 0 (0 = not tested), got {value!r}")


@dataclass
class CartesianPath:
    """The longest valid prefix: joint states (m + 1, dof) from the start, the fraction m / steps of the path,
    the link's poses the states reach (targets), and why the path stops where it stops ("" when complete)."""

    states: np.ndarray
    fraction: float
    steps: int
    targets: list = field(default_factory=list)
    reason: str = ""
    line: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # the link's positions: start, waypoints

    def line_at(self, index: int) -> np.ndarray:
        """Return the link's position on the line at state `index` (the start, or that step's target)."""
        return self.line[0] if index == 0 else self.targets[index].translation


def interpolate(a: pin.SE3, b: pin.SE3, t: float) -> pin.SE3:
    """Return the pose at t in [0, 1] from a to b: position on the line, orientation by slerp."""
    rotation = a.rotation @ pin.exp3(t * pin.log3(a.rotation.T @ b.rotation))
    return pin.SE3(rotation, a.translation + t * (b.translation - a.translation))


def segment_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Return per point (n, 3) its distance [m] to the polyline `line` (k, 3)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:]):
        d = b - a
        length2 = float(d @ d)
        t = np.zeros(len(points)) if length2 == 0 else np.clip((points - a) @ d / length2, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * d), axis=1))
    return best


#: Backends of CartesianPlanner: "auto" (the compiled loops of aastar_native when installed, else Python),
#: "python" (the reference) or "native".
BACKENDS = ("auto", "python", "native")


class CartesianPlanner:
    """Cartesian paths of link `link` of `robot` (Pinocchio data of its own: one per thread).

    backend: "auto", "python" or "native" (BACKENDS). With the compiled loops (native/src/cartesian.cpp) the
    steps' Newton solutions, the link's positions and the thinning's chord test run in C++ on the same model, with
    the same Pinocchio calls; the answers agree with the Python reference's to rounding (the 6 x 6 solve is
    Eigen's, not LAPACK's; test/robot/test_cartesian.py compares the two).
    """

    def __init__(self, robot: RobotModel, link: str, backend: str = "auto"):
        if not robot.model.existFrame(link) or link not in robot.link_names():
            raise CartesianError(f"link {link!r} is not a link of robot {robot.name!r} "
                                 f"(links: {', '.join(robot.link_names())})")
        if backend not in BACKENDS:
            raise CartesianError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.robot = robot
        self.link = link
        self._model = robot.model
        self._data = robot.model.createData()
        self._fid = robot.model.getFrameId(link)
        self._revolute = np.array([not self._prismatic(j) for j in range(robot.dof)])
        self._square = robot.dof == 6
        self._native = self._compiled(backend)
        self.backend = "native" if self._native is not None else "python"

    def _compiled(self, backend: str):
        """Return the compiled loops on this planner's model and link (aastar_native._cartesian), or None."""
        if backend == "python":
            return None
        if self._model.nq != self._model.nv:     # q + dq as in the reference: one coordinate per joint velocity
            if backend == "native":
                raise CartesianError("backend 'native': the compiled loops need nq == nv (no continuous or free "
                                     f"joints), robot {self.robot.name!r} has nq {self._model.nq}, nv {self._model.nv}")
            return None
        try:
            from aastar_native import _cartesian
        except ImportError as exc:
            if backend == "native":
                raise CartesianError(f"backend 'native': the compiled loops are not installed ({exc})") from exc
            return None
        from .checker import _model_text

        return _cartesian.Cartesian(_model_text(self._model), int(self._fid))

    def _prismatic(self, index: int) -> bool:
        model = self._model
        for j in range(1, model.njoints):
            if model.joints[j].idx_q == index:
                return model.joints[j].shortname().startswith("JointModelP")
        return False

    def placement(self, q: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(self._model, self._data, q)
        return pin.SE3(self._data.oMf[self._fid])

    def position(self, q: np.ndarray) -> np.ndarray:
        """Return the link's position [m] at q."""
        pin.forwardKinematics(self._model, self._data, q)
        return pin.updateFramePlacement(self._model, self._data, self._fid).translation

    def positions(self, qs: np.ndarray) -> np.ndarray:
        """Return the link's positions [m] at each row of `qs`."""
        if self._native is not None:
            return self._native.positions(np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof))
        model, data, fid = self._model, self._data, self._fid
        out = np.empty((len(qs), 3))
        for i, q in enumerate(qs):
            pin.forwardKinematics(model, data, q)
            out[i] = pin.updateFramePlacement(model, data, fid).translation
        return out

    def _step(self, q: np.ndarray, guess: np.ndarray, target: pin.SE3, options: CartesianOptions):
        """Return the joint solution of `target` by Newton steps from q + guess, or None if it does not converge."""
        model, data, fid = self._model, self._data, self._fid
        ptol2, otol2 = options.position_tolerance ** 2, options.orientation_tolerance ** 2
        forward, frame, log6 = pin.forwardKinematics, pin.updateFramePlacement, pin.log6
        x = q + guess
        for k in range(options.iterations + 1):
            forward(model, data, x)
            error = log6(frame(model, data, fid).actInv(target)).vector
            lin, ang = error[:3], error[3:]
            if lin.dot(lin) <= ptol2 and ang.dot(ang) <= otol2:
                return x
            if k == options.iterations:
                return None
            pin.computeJointJacobians(model, data, x)
            jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
            try:
                if not self._square:
                    raise np.linalg.LinAlgError
                dq = np.linalg.solve(jac, error)
            except np.linalg.LinAlgError:   # a singular or non-square Jacobian: damped least squares
                dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-8 * np.eye(6), error)
            x = x + dq
            if not np.isfinite(x).all():
                return None
        return None

    def solve(self, start: np.ndarray, targets: Sequence[pin.SE3], options: CartesianOptions) -> np.ndarray:
        """Return the joint solutions of the steps in turn, each continuing the previous (the start first), up to
        the first step whose Newton steps do not converge: (m + 1, dof), m <= len(targets)."""
        if self._native is not None:
            rotations = np.array([t.rotation for t in targets], dtype=float).reshape(-1, 9)
            translations = np.array([t.translation for t in targets], dtype=float).reshape(-1, 3)
            return self._native.solve(np.ascontiguousarray(start, dtype=float), rotations, translations,
                                      options.position_tolerance ** 2, options.orientation_tolerance ** 2,
                                      options.iterations)
        out = np.empty((len(targets) + 1, self.robot.dof))
        out[0] = q_prev = start
        guess = np.zeros(self.robot.dof)
        step = self._step
        m = 0
        for target in targets:
            q = step(q_prev, guess, target, options)
            if q is None:
                break
            m += 1
            out[m] = q
            guess = q - q_prev
            q_prev = q
        return out[:m + 1]

    def targets(self, start_pose: pin.SE3, waypoints: Sequence[pin.SE3], options: CartesianOptions) -> list:
        """Return the interpolated poses after the start, through every waypoint."""
        out, previous = [], start_pose
        for w in waypoints:
            distance = float(np.linalg.norm(w.translation - previous.translation))
            angle = float(np.linalg.norm(pin.log3(previous.rotation.T @ w.rotation)))
            n = max(1, math.ceil(distance / options.max_step - 1e-9), math.ceil(angle / options.max_rotation_step - 1e-9))
            turn = pin.log3(previous.rotation.T @ w.rotation)
            move = w.translation - previous.translation
            rotation, translation, exp3, se3 = previous.rotation, previous.translation, pin.exp3, pin.SE3
            out += [se3(rotation @ exp3(k / n * turn), translation + k / n * move) for k in range(1, n)] + [w]
            previous = w
        return out

    def plan(self, start: np.ndarray, waypoints: Sequence[pin.SE3], options: CartesianOptions, checker=None
             ) -> CartesianPath:
        """Return the longest valid prefix of the Cartesian path from `start` through `waypoints`.

        checker: the validity (a CollisionChecker, or a ConstrainedChecker for path constraints); with
        avoid_collisions false, only its constraints are checked (None: no check at all).

        The steps' joint solutions are found first (each continues the previous one and does not depend on the
        checks), then each check runs over all of them at once: the joint limits, the absolute jumps and the
        midpoints' deviation as arrays, the states through the checker's batch check, the segments' motion
        checks up to the first step any earlier check refuses. The answer, its reason included, is the one of
        `plan_step_by_step` (the reference, step after step; test/robot/test_cartesian.py compares the two).
        """
        start, start_pose, line, targets, checker, constraints = self._prepare(start, waypoints, options, checker)
        steps = len(targets)
        state_ok, motion_ok = self._checks(checker, constraints, options)
        states = self.solve(start, targets, options)
        m = len(states) - 1                       # steps solved
        stop, reason = steps + 1, ""              # the first refused step (1-based) and why
        if m < steps:
            stop, reason = m + 1, "no joint solution continues from the previous step (a singularity or the " \
                                  "workspace's edge)"
        deltas = np.diff(states, axis=0)
        solved = states[1:]
        outside = np.flatnonzero(np.any((solved < self.robot.lower) | (solved > self.robot.upper), axis=1))
        if len(outside) and outside[0] + 1 < stop:
            k = int(outside[0]) + 1
            stop, reason = k, self.robot.limit_violation(states[k])
        if options.revolute_jump_threshold > 0 or options.prismatic_jump_threshold > 0:
            thresholds = np.where(self._revolute, options.revolute_jump_threshold, options.prismatic_jump_threshold)
            over = np.flatnonzero(np.any((thresholds > 0) & (np.abs(deltas[:stop - 1]) > thresholds), axis=1))
            if len(over):
                k = int(over[0]) + 1
                stop, reason = k, self._absolute_jump(deltas[k - 1], options)
        ends = np.empty((stop, 3))                # the line's points at the start and at each step to check
        ends[0] = start_pose.translation
        for k in range(1, stop):
            ends[k] = targets[k - 1].translation
        if stop > 1:
            middles = self.positions(states[:stop - 1] + 0.5 * deltas[:stop - 1])
            offs = np.linalg.norm(middles - 0.5 * (ends[:-1] + ends[1:]), axis=1)
            far = np.flatnonzero(offs > options.deviation)
            if len(far):
                k = int(far[0]) + 1
                off = float(offs[k - 1])
                stop, reason = k, (f"joint jump (the joint-space step leaves the line by {off:.4f} m at its "
                                   f"midpoint, more than {options.deviation:g} m)")
        if state_ok is not None and stop > 1:
            candidates = states[1:stop]
            if options.avoid_collisions and not hasattr(checker, "search_constraints"):
                # A plain collision checker: its batch is its state check row by row. (A constrained checker's
                # state check keeps the tighter search constraints, its batch the tolerances: one by one there.)
                valid = np.asarray(checker.states_valid(candidates), dtype=bool)
                bad = np.flatnonzero(~valid)
                first_bad = int(bad[0]) + 1 if len(bad) else stop
            else:
                first_bad = next((k for k in range(1, stop) if not state_ok(states[k])), stop)
            for k in range(1, first_bad):
                if not motion_ok(states[k - 1], states[k]):
                    stop, reason = k, f"the segment from the previous step fails the motion check " \
                                      f"({'collision or path constraint' if constraints else 'collision'})"
                    break
            else:
                if first_bad < stop:
                    q = states[first_bad]
                    why = checker.explain(q) if options.avoid_collisions else constraints.violation(q)
                    stop, reason = first_bad, f"invalid state: {why or 'the state check fails'}"
        if reason:
            reason = f"step {stop} of {steps}: {reason}"
        return self._finish(states[:stop], [start_pose] + list(targets[:stop - 1]), reason, steps, line, options)

    def plan_step_by_step(self, start: np.ndarray, waypoints: Sequence[pin.SE3], options: CartesianOptions,
                          checker=None) -> CartesianPath:
        """Return what `plan` returns, each step solved and checked in turn before the next (the reference)."""
        start, start_pose, line, targets, checker, constraints = self._prepare(start, waypoints, options, checker)
        steps = len(targets)
        state_ok, motion_ok = self._checks(checker, constraints, options)
        lower, upper = self.robot.lower, self.robot.upper
        states = [start]
        reached = [start_pose]
        reason = ""
        guess = np.zeros(self.robot.dof)
        previous_target = start_pose
        absolute = options.revolute_jump_threshold > 0 or options.prismatic_jump_threshold > 0
        for k, target in enumerate(targets):
            where = f"step {k + 1} of {steps}"
            q_prev = states[-1]
            q = self._step(q_prev, guess, target, options)
            if q is None:
                reason = f"{where}: no joint solution continues from the previous step (a singularity or the " \
                         "workspace's edge)"
                break
            if np.any(q < lower) or np.any(q > upper):
                reason = f"{where}: {self.robot.limit_violation(q)}"
                break
            delta = q - q_prev
            jump = self._absolute_jump(delta, options) if absolute else ""
            if jump:
                reason = f"{where}: {jump}"
                break
            middle = self.position(q_prev + 0.5 * delta)
            off = float(np.linalg.norm(middle - 0.5 * (previous_target.translation + target.translation)))
            if off > options.deviation:
                reason = (f"{where}: joint jump (the joint-space step leaves the line by {off:.4f} m at its midpoint, "
                          f"more than {options.deviation:g} m)")
                break
            if state_ok is not None:
                if not state_ok(q):
                    why = checker.explain(q) if options.avoid_collisions else constraints.violation(q)
                    reason = f"{where}: invalid state: {why or 'the state check fails'}"
                    break
                if not motion_ok(q_prev, q):
                    reason = f"{where}: the segment from the previous step fails the motion check " \
                             f"({'collision or path constraint' if constraints else 'collision'})"
                    break
            states.append(q)
            reached.append(target)
            guess = delta
            previous_target = target
        return self._finish(np.array(states), reached, reason, steps, line, options)

    def _prepare(self, start, waypoints, options, checker):
        if not waypoints:
            raise CartesianError("the waypoint list is empty: give at least one pose of the link")
        for k, w in enumerate(waypoints):
            if not (np.all(np.isfinite(w.translation)) and np.all(np.isfinite(w.rotation))):
                raise CartesianError(f"waypoint #{k + 1} is not finite")
        start = self.robot.as_vector(start, "start")
        start_pose = self.placement(start)
        line = np.array([start_pose.translation] + [w.translation for w in waypoints])
        targets = self.targets(start_pose, waypoints, options)
        return start, start_pose, line, targets, checker, getattr(checker, "constraints", None)

    @staticmethod
    def _finish(states: np.ndarray, reached: list, reason: str, steps: int, line: np.ndarray,
                options: CartesianOptions) -> CartesianPath:
        """Apply MoveIt's relative jump test to the valid prefix `states` and return the answer."""
        cut = CartesianPlanner.relative_jump(states, options.jump_threshold)
        if cut is not None:
            reason = (f"step {cut + 1} of {steps}: joint jump (its joint distance is more than jump_threshold "
                      f"{options.jump_threshold:g} times the mean step)")
            states = states[:cut + 1]
            reached = reached[:cut + 1]
        return CartesianPath(states, (len(states) - 1) / steps, steps, list(reached), reason, line)

    def thin(self, path: CartesianPath, options: CartesianOptions, checker=None) -> np.ndarray:
        """Return the path's states without those a joint-space chord can replace: between two kept states the
        straight joint segment keeps the link within options.deviation of the line (checked at every dropped
        step's share of the chord and halfway between) and passes the checker's motion check (collisions and
        constraints as in plan). Chords never span a waypoint. Fewer, longer segments: a trajectory with fewer
        corners to blend, on the same line."""
        states = path.states
        if len(states) <= 2:
            return states
        ends = self._waypoint_steps(path)
        state_ok, motion_ok = self._checks(checker, getattr(checker, "constraints", None), options)
        keep = [0]
        segment_start = 0
        for end in ends:
            end = min(end, len(states) - 1)
            if end <= segment_start:
                continue
            a, b = path.line_at(segment_start), path.line_at(end)
            i = segment_start
            while i < end:
                good, step = i + 1, 1          # the farthest state known to be joinable, the probe's stride
                bad = None
                while good < end:
                    probe = min(end, i + 2 * step)
                    if self._chord_ok(states, i, probe, a, b, options, motion_ok):
                        good, step = probe, 2 * step
                    else:
                        bad = probe
                        break
                while bad is not None and bad - good > 1:
                    mid = (good + bad) // 2
                    if self._chord_ok(states, i, mid, a, b, options, motion_ok):
                        good = mid
                    else:
                        bad = mid
                keep.append(good)
                i = good
            segment_start = end
        return states[keep]

    def _waypoint_steps(self, path: CartesianPath) -> list[int]:
        """Return the state index at each waypoint (the end of each straight segment), in order."""
        out, k = [], 0
        last = len(path.targets) - 1
        reached = np.array([t.translation for t in path.targets]).reshape(-1, 3)
        for w in path.line[1:]:
            # The first target from k on within 1e-12 m of the waypoint (the last target if none is).
            at = np.flatnonzero(np.linalg.norm(reached[k:last] - w, axis=1) <= 1e-12)
            k = k + int(at[0]) if len(at) else max(k, last)
            out.append(k)
        out.append(len(path.states) - 1)
        return sorted(set(out))

    def _chord_ok(self, states, i, j, a, b, options, motion_ok) -> bool:
        if j - i < 2:
            return True
        q0, d = states[i], states[j] - states[i]
        axis = b - a
        length2 = float(axis @ axis)

        def far(points):   # any point farther than options.deviation from the segment a-b
            if length2 == 0:
                gap = points - a
            else:
                t = np.minimum(np.maximum((points - a) @ axis / length2, 0.0), 1.0)
                gap = points - (a + t[:, None] * axis)
            return math.sqrt(float(np.add.reduce(gap * gap, axis=1).max())) > options.deviation

        # The midpoint (the chord's farthest point from the line, as a rule) and every dropped step's share.
        fractions = np.empty(j - i)
        fractions[0] = 0.5
        fractions[1:] = np.arange(1, j - i) / (j - i)
        if self._native is not None:
            if self._native.chord_far(q0, d, fractions, np.ascontiguousarray(a, dtype=float),
                                      np.ascontiguousarray(b, dtype=float), options.deviation):
                return False
        elif far(self.positions(q0 + fractions[:, None] * d)):
            return False
        return motion_ok is None or motion_ok(states[i], states[j])

    def _checks(self, checker, constraints, options: CartesianOptions):
        if checker is None:
            return None, None
        if options.avoid_collisions:
            return checker.is_state_valid, checker.is_motion_valid
        if constraints:
            return constraints.satisfied, lambda a, b: checker.constrained_motion(a, b)
        return None, None

    def _absolute_jump(self, delta: np.ndarray, options: CartesianOptions) -> str:
        for j, d in enumerate(np.abs(delta)):
            revolute = bool(self._revolute[j])
            threshold = options.revolute_jump_threshold if revolute else options.prismatic_jump_threshold
            if threshold > 0 and d > threshold:
                unit = "rad" if revolute else "m"
                which = "revolute" if revolute else "prismatic"
                return (f"joint jump: {self.robot.joint_names[j]} moves {d:.4f} {unit}, more than the {which} "
                        f"jump threshold {threshold:g} {unit}")
        return ""

    @staticmethod
    def relative_jump(states: np.ndarray, jump_threshold: float) -> int | None:
        """Return the index of the last state before MoveIt's relative jump test fails, or None."""
        if jump_threshold <= 0 or len(states) - 1 < MIN_STEPS_FOR_JUMP_TEST:
            return None
        distances = np.sum(np.abs(np.diff(states, axis=0)), axis=1)
        limit = jump_threshold * float(np.mean(distances))
        over = np.flatnonzero(distances > limit)
        return int(over[0]) if len(over) else None

    def deviation(self, qs: np.ndarray, line: np.ndarray) -> float:
        """Return the farthest distance [m] of the link from the polyline `line` over the states `qs`."""
        if len(qs) == 0:
            return 0.0
        return float(np.max(segment_distance(self.positions(qs), line)))
