"""Inverse kinematics of a tool frame: damped least squares with Pinocchio from several seeds.

Each seed (the current state, the start, solutions found before, random configurations) is pulled towards the
target by damped least-squares steps on the frame Jacobian, clamped into the joint limits at every step. A
converged configuration is kept when it is within the tolerances, inside the joint limits and valid (the caller's
check: collision-free), and when it differs from every solution kept so far; the search then gets all of them as
goals.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import pinocchio as pin

from .errors import RobotError
from .model import RobotModel


@dataclass(frozen=True)
class IKOptions:
    """Options of solve_ik.

    position_tolerance: largest distance [m] of the frame origin from the target position.
    orientation_tolerance: largest rotation angle [rad] between the frame and the target orientation (pi or more:
        any orientation).
    random_seeds: random configurations tried after the given seeds.
    max_iterations: damped least-squares steps per seed.
    damping: damping factor lambda of (J J^T + lambda^2 I) [m or rad].
    max_step: largest joint change per step [rad, inf-norm].
    distinct: two solutions closer than this [rad, inf-norm] count as one.
    max_solutions: stop after this many distinct valid solutions.
    timeout: wall-clock budget [s] of one solve.
    enough_after: once a solution is found, no more are sought after this many seconds of the solve [s]
        (inf = up to max_solutions or the timeout): a budget shared with a search leaves the search its part.
    """

    position_tolerance: float = 1e-3
    orientation_tolerance: float = 1e-2
    random_seeds: int = 24
    max_iterations: int = 100
    damping: float = 1e-2
    max_step: float = 0.3
    distinct: float = 0.1
    max_solutions: int = 8
    timeout: float = 1.0
    enough_after: float = math.inf

    def __post_init__(self):
        if not (isinstance(self.enough_after, (int, float)) and self.enough_after > 0):
            raise ValueError(f"IK option enough_after must be a number > 0 (inf = none), got {self.enough_after!r}")
        for name in ("position_tolerance", "orientation_tolerance", "damping", "max_step", "distinct", "timeout"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"IK option {name} must be a finite number > 0, got {value!r}")
        for name in ("random_seeds", "max_iterations", "max_solutions"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "random_seeds" else 1):
                raise ValueError(f"IK option {name} must be an integer >= {0 if name == 'random_seeds' else 1}, "
                                 f"got {value!r}")


@dataclass(frozen=True)
class IKSolution:
    """A configuration [rad] and the frame's error there: distance [m], rotation angle [rad]; the seed's label."""

    q: np.ndarray
    position_error: float
    orientation_error: float
    seed: str


@dataclass(frozen=True)
class IKResult:
    """Distinct valid solutions, and what became of the rest.

    closest: the attempt with the smallest residual, within tolerance or not (None when no seed ran). Every step is
        clamped into the joint limits, so a pose reachable only beyond them shows here as a residual.
    converged: attempts that ended within the tolerances; invalid: those the validity check refused, with the
        first reason it gave.
    """

    solutions: tuple[IKSolution, ...]
    closest: IKSolution | None
    attempts: int
    converged: int
    invalid: int
    invalid_reason: str | None
    time: float

    def describe_failure(self, options: IKOptions) -> str:
        """Return why no solution was kept, with the closest residual."""
        if self.closest is None:
            return "no IK attempt ran (no time left)"
        c = self.closest
        closest = (f"closest residual {c.position_error:.4f} m / {c.orientation_error:.4f} rad "
                   f"(tolerances {options.position_tolerance:g} m / {options.orientation_tolerance:g} rad, "
                   f"seed {c.seed})")
        if self.converged and self.invalid == self.converged:
            return (f"{self.converged} of {self.attempts} attempts reached the pose, but every one is invalid "
                    f"({self.invalid_reason}); {closest}")
        return f"no configuration within the joint limits reaches the pose in {self.attempts} attempts; {closest}"


def pose_error(current: pin.SE3, target: pin.SE3) -> tuple[float, float]:
    """Return the distance [m] and rotation angle [rad] between two poses."""
    distance = float(np.linalg.norm(target.translation - current.translation))
    angle = float(np.linalg.norm(pin.log3(current.rotation.T @ target.rotation)))
    return distance, angle


def _towards(error: np.ndarray, tolerance: float) -> np.ndarray:
    """Return the part of `error` that lies outside half the tolerance (zero inside it)."""
    norm = float(np.linalg.norm(error))
    if norm <= tolerance / 2:
        return np.zeros_like(error)
    return error * (1.0 - tolerance / 2 / norm)


class IKSolver:
    """Damped least-squares IK of one frame of `robot` (Pinocchio model and data allocated once per solver)."""

    def __init__(self, robot: RobotModel, frame: str):
        if not robot.model.existFrame(frame):
            raise RobotError(f"robot {robot.name!r} has no link {frame!r} (links: {', '.join(robot.link_names())})")
        self.robot = robot
        self.frame = frame
        self._model = robot.model
        self._data = robot.model.createData()
        self._fid = robot.model.getFrameId(frame)

    def placement(self, q: np.ndarray) -> pin.SE3:
        """Return the frame's pose at q."""
        pin.framesForwardKinematics(self._model, self._data, q)
        return pin.SE3(self._data.oMf[self._fid])

    def descend(self, q0: np.ndarray, target: pin.SE3, options: IKOptions) -> tuple[np.ndarray, float, float]:
        """Run damped least-squares steps from q0; return the configuration and its (distance, angle) error."""
        model, data, fid = self._model, self._data, self._fid
        lower, upper = self.robot.lower, self.robot.upper
        any_orientation = options.orientation_tolerance >= math.pi
        q = np.clip(np.asarray(q0, dtype=float), lower, upper)
        lam2 = options.damping ** 2
        history: list[float] = []
        with np.errstate(all="ignore"):   # a target beyond float range overflows; its residual reports it
            return self._descend(q, target, options, any_orientation, lam2, history)

    def _descend(self, q, target, options, any_orientation, lam2, history):
        model, data, fid = self._model, self._data, self._fid
        lower, upper = self.robot.lower, self.robot.upper
        for _ in range(options.max_iterations):
            pin.framesForwardKinematics(model, data, q)
            current = data.oMf[fid]
            distance, angle = pose_error(current, target)
            if distance <= options.position_tolerance and (any_orientation or angle <= options.orientation_tolerance):
                return q, distance, angle
            # A seed stuck in a local minimum (often against a joint limit) stops early: no 1 % gain in 10 steps.
            history.append(distance + (0.0 if any_orientation else 0.1 * angle))
            if len(history) > 10 and history[-1] > 0.99 * history[-11]:
                break
            # Errors in the frame's own axes, as the LOCAL Jacobian maps joint rates to them.
            rotation = current.rotation
            e_pos = _towards(rotation.T @ (target.translation - current.translation), options.position_tolerance)
            jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
            if any_orientation:
                error, jac = e_pos, jac[:3]
            else:
                e_rot = _towards(pin.log3(rotation.T @ target.rotation), options.orientation_tolerance)
                error = np.concatenate([e_pos, e_rot])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(len(error)), error)
            biggest = float(np.max(np.abs(dq)))
            if biggest > options.max_step:
                dq *= options.max_step / biggest
            stepped = np.clip(q + dq, lower, upper)
            if not np.all(np.isfinite(stepped)):
                break    # a target far beyond float range: no step is defined, the residual says so
            q = stepped
        distance, angle = pose_error(self.placement(q), target)
        return q, distance, angle

    def solve(self, target: pin.SE3, seeds: Iterable[tuple[str, Sequence[float]]], options: IKOptions = IKOptions(),
              explain: Callable[[np.ndarray], str | None] = lambda q: None, rng: np.random.Generator | None = None,
              stop: Callable[[], bool] = lambda: False) -> IKResult:
        """Return the distinct valid solutions from the given seeds, then options.random_seeds random ones.

        explain(q) returns why a configuration is refused (a collision) or None. stop() ends the solve early (a
        cancel). Solutions are in the order found; the seeds' labels say where each came from.
        """
        started = time.monotonic()
        rng = rng if rng is not None else np.random.default_rng(0)
        lower, upper = self.robot.lower, self.robot.upper
        any_orientation = options.orientation_tolerance >= math.pi

        def all_seeds():
            yield from seeds
            for k in range(options.random_seeds):
                yield f"random #{k + 1}", rng.uniform(lower, upper)

        solutions: list[IKSolution] = []
        closest: IKSolution | None = None
        attempts = converged = invalid = 0
        invalid_reason = None
        for label, seed in all_seeds():
            spent = time.monotonic() - started
            if stop() or spent > options.timeout or len(solutions) >= options.max_solutions or \
                    (solutions and spent > options.enough_after):
                break
            seed = np.asarray(seed, dtype=float)
            if seed.shape != (self.robot.dof,) or not np.all(np.isfinite(seed)):
                continue
            attempts += 1
            q, distance, angle = self.descend(seed, target, options)
            attempt = IKSolution(q, distance, angle, label)
            score = distance + (0.0 if any_orientation else angle * 0.1)
            if closest is None or score < closest.position_error + (
                    0.0 if any_orientation else closest.orientation_error * 0.1):
                closest = attempt
            within = distance <= options.position_tolerance and (any_orientation or angle <= options.orientation_tolerance)
            if not within:    # (NaN errors of an overflowing target are never within)
                continue
            converged += 1
            if any(float(np.max(np.abs(q - s.q))) < options.distinct for s in solutions):
                continue
            why = explain(q)
            if why is not None:
                invalid += 1
                invalid_reason = invalid_reason or why
                continue
            solutions.append(attempt)
        return IKResult(tuple(solutions), closest, attempts, converged, invalid, invalid_reason,
                        time.monotonic() - started)
