"""Path constraints: orientation constraints of a link and joint constraints that every state of a path keeps.

The meaning is MoveIt's (kinematic_constraints): an orientation constraint compares the link's rotation R with
the desired one Rd through diff = Rd^T R and bounds each of its three angles by an absolute tolerance, the angles
being either the XYZ Euler angles of diff (rotations about x, then the new y, then the new z) or the components
of its rotation vector (axis times angle); a joint constraint keeps a joint within [position - tolerance_below,
position + tolerance_above]. Both are checked with MoveIt's slack of one machine epsilon.

`ConstrainedChecker` puts the constraints into a collision checker's validity: a state is valid when it is
collision-free and keeps every constraint, a motion when its sampled states are (the samples of the motion check,
at the checker's resolution, plus a bound on the link's rotation between samples). The search, the shortcut, the
roadmap and the trajectory's replay check see the constraints through it, as they see obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from ..core.learning import LearnedMatrix
from ..core.matrix import AdaptiveMatrix
from .errors import RobotError
from .model import RobotModel

XYZ_EULER_ANGLES = 0
ROTATION_VECTOR = 1
PARAMETERIZATIONS = {XYZ_EULER_ANGLES: "XYZ Euler angles", ROTATION_VECTOR: "rotation vector"}

#: MoveIt's slack on every tolerance (std::numeric_limits<double>::epsilon()).
EPS = np.finfo(float).eps

#: Largest summed joint motion [rad] between two states a constrained motion is checked at: no link turns more
#: than that between them (a revolute joint turns every link beyond it by its own angle at most).
ROTATION_STEP = 0.02

#: How much faster than the link's rotation the three measured angles may change (the XYZ Euler angles' rates are
#: within 2.5 times the angular speed while the y angle stays below about 0.9 rad; the rotation vector's within
#: about 1.1 times). A state within a tolerance less SLOPE * step / 2 keeps the tolerance for step / 2 around it.
SLOPE = 2.5

#: A constrained search's joint step as a share of the tightest orientation tolerance it keeps (when below the
#: matrix's own step): chosen on the tune tasks of bench/constrained.py.
LATTICE_SHARE = 0.5

#: A move of one or two joints (+-1 each) is a tangent row of a constrained lattice when it turns the constrained
#: axes of the link by at most this share of its summed joint motion at a state of the task (first order): such a
#: move keeps the orientation (exactly, for two parallel joints turning against each other), so it takes the
#: matrix's own step rather than the lattice's small one. Chosen on the tune tasks of bench/constrained.py.
TANGENT_RATE = 0.05
#: How a constrained lattice's rows cost (ConstrainedChecker.search_matrix), chosen on the tune tasks.
TANGENT_COST = "l1"
#: With "l1" costs a tangent row costs this much more than the unit rows making the same move: the exact
#: heuristic's dual polytope is then the unit lattice's cube with no row tight at its vertices (at 1.0 every
#: vertex is degenerate and finding them took 5-8 times as long, 80 ms against 11-17 ms per new matrix).
TANGENT_L1_FACTOR = 1.01
#: Which rows a constrained search takes (ConstrainedChecker.search_matrix), chosen on the tune tasks.
SEARCH_ROWS = "portfolio"


class ConstraintError(ValueError):
    """A constraint that cannot be checked: its fault is named."""


def xyz_euler(rotation: np.ndarray) -> np.ndarray:
    """Return the XYZ Euler angles (a, b, c) of R = Rx(a) Ry(b) Rz(c), b in [-pi/2, pi/2]."""
    r = rotation
    b = math.asin(max(-1.0, min(1.0, float(r[0, 2]))))
    if abs(r[0, 2]) < 1.0 - 1e-12:
        a = math.atan2(-float(r[1, 2]), float(r[2, 2]))
        c = math.atan2(-float(r[0, 1]), float(r[0, 0]))
    else:   # gimbal lock: a and c turn about the same axis; put it all into a
        a = math.atan2(float(r[2, 1]), float(r[1, 1]))
        c = 0.0
    return np.array([a, b, c])


def axis_angles(diff: np.ndarray, parameterization: int) -> np.ndarray:
    """Return the three absolute angles [rad] an orientation constraint bounds, of diff = Rd^T R."""
    if parameterization == XYZ_EULER_ANGLES:
        return np.abs(xyz_euler(diff))
    return np.abs(pin.log3(diff))


@dataclass(frozen=True)
class OrientationConstraint:
    """Link `link`'s rotation within `tolerances` (x, y, z) [rad] of `rotation` (3x3, planning frame)."""

    link: str
    rotation: np.ndarray
    tolerances: tuple[float, float, float]
    parameterization: int = XYZ_EULER_ANGLES

    def key(self) -> tuple:
        return ("orientation", self.link, tuple(np.round(self.rotation, 12).ravel().tolist()),
                tuple(self.tolerances), self.parameterization)

    def describe(self) -> str:
        tol = ", ".join(f"{t:g}" for t in self.tolerances)
        return f"orientation of {self.link!r} within ({tol}) rad ({PARAMETERIZATIONS[self.parameterization]})"


@dataclass(frozen=True)
class JointConstraint:
    """Joint `joint` within [position - below, position + above] [rad or m]."""

    joint: str
    position: float
    above: float
    below: float

    def key(self) -> tuple:
        return ("joint", self.joint, self.position, self.above, self.below)

    def describe(self) -> str:
        return f"{self.joint} in [{self.position - self.below:.4f}, {self.position + self.above:.4f}]"


def orientation_constraint(robot: RobotModel, link: str, rotation, tolerances: Sequence[float],
                           parameterization: int = XYZ_EULER_ANGLES, what: str = "orientation constraint"
                           ) -> OrientationConstraint:
    """Return a checked orientation constraint; ConstraintError naming the fault (link, tolerances, rotation)."""
    if link not in robot.link_names():
        raise ConstraintError(f"{what}: {link!r} is not a link of robot {robot.name!r} "
                              f"(links: {', '.join(robot.link_names())})")
    tol = tuple(float(t) for t in tolerances)
    if len(tol) != 3 or not all(math.isfinite(t) and t > 0 for t in tol):
        raise ConstraintError(f"{what}: the axis tolerances must be three finite angles > 0 rad, got {tol}")
    if parameterization not in PARAMETERIZATIONS:
        raise ConstraintError(f"{what}: unknown parameterization {parameterization} (0: XYZ Euler angles, "
                              "1: rotation vector)")
    rotation = np.asarray(rotation, dtype=float)
    if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)) or \
            not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise ConstraintError(f"{what}: the orientation is not a rotation")
    return OrientationConstraint(link, rotation, tol, int(parameterization))


def joint_constraint(robot: RobotModel, joint: str, position: float, above: float, below: float,
                     what: str = "joint constraint") -> JointConstraint:
    """Return a checked joint constraint; ConstraintError naming the fault (joint, tolerances)."""
    if joint not in robot.joint_names:
        raise ConstraintError(f"{what}: {joint!r} is not a planned joint of robot {robot.name!r} "
                              f"({', '.join(robot.joint_names)})")
    values = (float(position), float(above), float(below))
    if not all(math.isfinite(v) for v in values):
        raise ConstraintError(f"{what} on {joint}: position and tolerances must be finite, got {values}")
    if not (values[1] > 0 and values[2] > 0):
        raise ConstraintError(f"{what} on {joint}: tolerance_above and tolerance_below must be > 0, got "
                              f"{values[1]} and {values[2]}")
    return JointConstraint(joint, *values)


class PathConstraints:
    """The constraints every state of a path keeps (orientation and joint constraints) for one robot.

    It owns Pinocchio data of its own: one instance per thread (`copy()`).
    """

    def __init__(self, robot: RobotModel, orientations: Sequence[OrientationConstraint] = (),
                 joints: Sequence[JointConstraint] = ()):
        self.robot = robot
        self.orientations = tuple(orientations)
        self.joints = tuple(joints)
        self._data = robot.model.createData()
        self._fids = [robot.model.getFrameId(c.link) for c in self.orientations]
        self._inv = [c.rotation.T.copy() for c in self.orientations]
        index = {n: i for i, n in enumerate(robot.joint_names)}
        self._lo = np.full(robot.dof, -np.inf)
        self._hi = np.full(robot.dof, np.inf)
        for c in self.joints:
            i = index[c.joint]
            self._lo[i] = max(self._lo[i], c.position - c.below - EPS)
            self._hi[i] = min(self._hi[i], c.position + c.above + EPS)
        self._has_joints = bool(self.joints)

    def __bool__(self) -> bool:
        return bool(self.orientations or self.joints)

    def copy(self) -> "PathConstraints":
        return PathConstraints(self.robot, self.orientations, self.joints)

    def inner(self, slack: float) -> "PathConstraints":
        """Return the constraints with every orientation tolerance below pi made `slack` [rad] smaller."""
        def less(t):
            return t if t >= math.pi else t - slack

        return PathConstraints(self.robot, [OrientationConstraint(c.link, c.rotation, tuple(less(t) for t in c.tolerances),
                                                                  c.parameterization) for c in self.orientations],
                               self.joints)

    def search_step(self) -> tuple[float, float]:
        """Return (step, slack) [rad]: the summed joint motion between the checked states of a motion, and the
        slack kept inside each orientation tolerance so that every state between them keeps the tolerance
        (SLOPE * step / 2); the step is at most ROTATION_STEP and small enough that the slack is at most half the
        smallest tolerance."""
        tight = [t for c in self.orientations for t in c.tolerances if t < math.pi]
        if not tight:
            return ROTATION_STEP, 0.0
        step = min(ROTATION_STEP, min(tight) / SLOPE)
        return step, SLOPE * step / 2

    def key(self) -> tuple:
        """What a validity answer under these constraints depends on (part of the roadmap's cache key)."""
        return tuple(sorted(c.key() for c in self.orientations + self.joints))

    def describe(self) -> str:
        return "; ".join(c.describe() for c in self.orientations + self.joints) or "none"

    def satisfied(self, q: np.ndarray) -> bool:
        """Return True if `q` keeps every constraint."""
        if self._has_joints and (np.any(q < self._lo) or np.any(q > self._hi)):
            return False
        if not self.orientations:
            return True
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, q)
        for c, fid, inv in zip(self.orientations, self._fids, self._inv):
            rotation = pin.updateFramePlacement(model, data, fid).rotation
            angles = axis_angles(inv @ rotation, c.parameterization)
            if angles[0] > c.tolerances[0] + EPS or angles[1] > c.tolerances[1] + EPS or \
                    angles[2] > c.tolerances[2] + EPS:
                return False
        return True

    def violation(self, q: Sequence[float]) -> str | None:
        """Return which constraint `q` violates and by how much, or None."""
        q = np.asarray(q, dtype=float)
        for c in self.joints:
            v = float(q[self.robot.joint_names.index(c.joint)])
            if v < c.position - c.below - EPS or v > c.position + c.above + EPS:
                return f"joint constraint: {c.joint} = {v:.4f} is outside [{c.position - c.below:.4f}, " \
                       f"{c.position + c.above:.4f}]"
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, q)
        for c, fid, inv in zip(self.orientations, self._fids, self._inv):
            rotation = pin.updateFramePlacement(model, data, fid).rotation
            angles = axis_angles(inv @ rotation, c.parameterization)
            over = [k for k in range(3) if angles[k] > c.tolerances[k] + EPS]
            if over:
                axes = ", ".join(f"{'xyz'[k]} {angles[k]:.4f} > {c.tolerances[k]:g}" for k in over)
                return f"orientation constraint of {c.link!r} ({PARAMETERIZATIONS[c.parameterization]}): {axes} rad"
        return None

    def angles(self, q: Sequence[float], k: int = 0) -> np.ndarray:
        """Return the three absolute angles [rad] of orientation constraint `k` at `q`."""
        c = self.orientations[k]
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        rotation = pin.updateFramePlacement(model, data, self._fids[k]).rotation
        return axis_angles(self._inv[k] @ rotation, c.parameterization)

    def satisfied_many(self, qs: np.ndarray) -> np.ndarray:
        """Return per row of `qs` (n, dof) whether it keeps every constraint (one batch: the angles in numpy)."""
        qs = np.asarray(qs, dtype=float).reshape(-1, self.robot.dof)
        ok = np.ones(len(qs), dtype=bool)
        if self._has_joints:
            ok &= np.all((qs >= self._lo) & (qs <= self._hi), axis=1)
        if not self.orientations or not ok.any():
            return ok
        rows = np.flatnonzero(ok)
        model, data = self.robot.model, self._data
        rotations = np.empty((len(self.orientations), len(rows), 3, 3))
        for n, i in enumerate(rows):
            pin.forwardKinematics(model, data, qs[i])
            for k, fid in enumerate(self._fids):
                rotations[k, n] = pin.updateFramePlacement(model, data, fid).rotation
        keep = np.ones(len(rows), dtype=bool)
        for k, (c, inv) in enumerate(zip(self.orientations, self._inv)):
            diff = np.einsum("ij,njk->nik", inv, rotations[k])
            if c.parameterization == XYZ_EULER_ANGLES:
                angles = np.abs(xyz_euler_many(diff))
            else:
                angles = np.abs(np.array([pin.log3(d) for d in diff]))
            keep &= np.all(angles <= np.asarray(c.tolerances) + EPS, axis=1)
        ok[rows] = keep
        return ok

    def first_violating(self, qs: np.ndarray) -> int:
        """Return the index of the first row of `qs` that violates a constraint, or -1."""
        bad = np.flatnonzero(~self.satisfied_many(qs))
        return int(bad[0]) if len(bad) else -1


def xyz_euler_many(rotations: np.ndarray) -> np.ndarray:
    """Return xyz_euler of each rotation (n, 3, 3), as (n, 3)."""
    r = rotations
    b = np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0))
    regular = np.abs(r[:, 0, 2]) < 1.0 - 1e-12
    a = np.where(regular, np.arctan2(-r[:, 1, 2], r[:, 2, 2]), np.arctan2(r[:, 2, 1], r[:, 1, 1]))
    c = np.where(regular, np.arctan2(-r[:, 0, 1], r[:, 0, 0]), 0.0)
    return np.stack([a, b, c], axis=1)


def rotation_samples(q0: np.ndarray, q1: np.ndarray, step: float = ROTATION_STEP) -> int:
    """Return how many equal steps keep the summed joint motion (a bound on any link's rotation) <= step."""
    return max(1, math.ceil(float(np.sum(np.abs(q1 - q0))) / step - 1e-9))


class ConstrainedChecker:
    """A collision checker whose validity includes path constraints (the same interface as CollisionChecker).

    is_state_valid: within the constraints and valid for the checker; is_motion_valid: every interior state at
    most ROTATION_STEP of summed joint motion apart keeps the constraints (so no link turns more than that between
    two checked states), then the checker's motion check. Everything else (levers, margins, explanations of
    collisions, the scene) is the wrapped checker's.

    backend: "auto" (the compiled twin, aastar_native._robot.Constrained, when the checker's checks are compiled,
    else this Python reference), "python" or "native". Both give the same answers
    (test/robot/test_constraints.py); with the compiled one the compiled search takes its validity capsule and
    runs without Python per check.
    """

    def __init__(self, checker, constraints: PathConstraints, backend: str = "auto"):
        if constraints.robot is not checker.robot:
            raise RobotError("the constraints were built for another robot model")
        if backend not in ("auto", "python", "native"):
            raise ValueError(f"backend must be 'auto', 'python' or 'native', got {backend!r}")
        self.checker = checker
        self.constraints = constraints
        self.rotation_step, self.slack = constraints.search_step()
        # The search's states and motions keep the tolerances less the slack; the trajectory's replay (states_valid)
        # and the explanations the tolerances themselves.
        self.search_constraints = constraints.inner(self.slack) if self.slack else constraints.copy()
        self.constraint_backend = backend
        self._compiled = None if backend == "python" else self._make_compiled()
        if backend == "native" and self._compiled is None:
            raise ValueError("backend 'native': the wrapped checker's checks are not compiled")

    def _make_compiled(self):
        make = getattr(self.checker, "compiled_checks", None)
        native = make() if callable(make) else None
        if native is None:
            return None
        try:
            from aastar_native import _robot
        except ImportError:
            return None
        if not hasattr(_robot, "Constrained"):
            return None
        c = self.search_constraints
        return _robot.Constrained(native, list(c._fids), [float(v) for inv in c._inv for v in inv.ravel()],
                                  [float(t) for o in c.orientations for t in o.tolerances],
                                  [int(o.parameterization) for o in c.orientations],
                                  [float(v) for v in c._lo], [float(v) for v in c._hi], float(self.rotation_step))

    @property
    def compiled(self) -> bool:
        return self._compiled is not None

    def __getattr__(self, name):
        # The public interface of the wrapped checker; never its internals: a distance query on its geometry
        # (robot/clearance.py) would let the trajectory step skip states or widen blends without the constraints.
        if name.startswith("_") or name == "checker":
            raise AttributeError(name)
        return getattr(self.checker, name)

    def constraints_key(self) -> tuple:
        return self.constraints.key()

    def validity_capsule(self):
        return None if self._compiled is None else self._compiled.validity_capsule()

    def copy(self) -> "ConstrainedChecker":
        return ConstrainedChecker(self.checker.copy(), self.constraints.copy(), self.constraint_backend)

    def with_scene(self, scene) -> "ConstrainedChecker":
        return ConstrainedChecker(self.checker.with_scene(scene), self.constraints.copy(), self.constraint_backend)

    def without_margin(self) -> "ConstrainedChecker":
        return ConstrainedChecker(self.checker.without_margin(), self.constraints.copy(), self.constraint_backend)

    # -- counters: the wrapped checker's, and those of the compiled twin (which checks on a copy of its own) ----

    def reset_counters(self) -> None:
        self.checker.reset_counters()
        if self._compiled is not None:
            self._compiled.state_checks = self._compiled.motion_checks = 0
            self._base0 = (self._compiled.base_state_checks, self._compiled.base_motion_checks)

    @property
    def state_checks(self) -> int:
        extra = 0 if self._compiled is None else self._compiled.base_state_checks - getattr(self, "_base0", (0, 0))[0]
        return self.checker.state_checks + extra

    @property
    def motion_checks(self) -> int:
        extra = 0 if self._compiled is None else self._compiled.base_motion_checks - getattr(self, "_base0", (0, 0))[1]
        return self.checker.motion_checks + extra

    @property
    def collision_time(self) -> float:
        return self.checker.collision_time + (0.0 if self._compiled is None else self._compiled.collision_time)

    # -- checks ------------------------------------------------------------------------------------------------

    def is_state_valid(self, q: np.ndarray) -> bool:
        if self._compiled is not None:
            return self._compiled.is_state_valid(q)
        return self.search_constraints.satisfied(q) and self.checker.is_state_valid(q)

    def _interior_ok(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """Return True if the interior states of q0 -> q1, at most rotation_step of summed joint motion apart,
        keep the constraints: the midpoint first (most refused motions fail there), then the rest in one batch."""
        n = rotation_samples(q0, q1, self.rotation_step)
        if n < 2:
            return True
        delta = q1 - q0
        middle = n // 2
        if not self.search_constraints.satisfied(q0 + (middle / n) * delta):
            return False
        if n < 3:
            return True
        rest = np.array([k for k in range(1, n) if k != middle], dtype=float) / n
        return bool(np.all(self.search_constraints.satisfied_many(q0 + rest[:, None] * delta)))

    def constrained_motion(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """Return True if the motion keeps the constraints (collisions not checked); q1 included."""
        return self.search_constraints.satisfied(q1) and self._interior_ok(q0, q1)

    def is_motion_valid(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        if self._compiled is not None:
            return self._compiled.is_motion_valid(q0, q1)
        return self._interior_ok(q0, q1) and self.checker.is_motion_valid(q0, q1)

    def is_segment_valid(self, q0: np.ndarray, q1: np.ndarray, step: float) -> bool:
        return self._interior_ok(q0, q1) and self.search_constraints.satisfied(q1) and \
            self.checker.is_segment_valid(q0, q1, step)

    def states_valid(self, qs: np.ndarray) -> np.ndarray:
        """Return per row whether it is valid and within the tolerances themselves (the trajectory's replay)."""
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof)
        valid = np.asarray(self.checker.states_valid(qs), dtype=bool).copy()
        rows = np.flatnonzero(valid)
        if len(rows):
            valid[rows] = self.constraints.satisfied_many(qs[rows])
        return valid

    def first_invalid(self, qs: np.ndarray) -> int:
        """Return the first row that is invalid or outside the tolerances, or -1."""
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof)
        bad = np.flatnonzero(~self.states_valid(qs))
        return int(bad[0]) if len(bad) else -1

    def explain(self, q) -> str | None:
        """Return why `q` is invalid: a collision, a tolerance, or the slack the search keeps inside one."""
        q = self.robot.as_vector(q)
        why = self.checker.explain(q) or self.constraints.violation(q)
        if why is None and self.slack:
            inner = self.search_constraints.violation(q)
            if inner:
                why = f"{inner} (the tolerances less the {self.slack:.3f} rad a plan keeps inside them, so that the " \
                      "trajectory keeps them between its checked states)"
        return why

    def lattice_step(self, joint_step: float) -> float:
        """Return the joint step [rad] of a search under these constraints: `joint_step`, or half the tightest
        orientation tolerance the search keeps when that is smaller (a step of the lattice moving one joint
        turns the link by up to the step: with half the tolerance, moves from an upright state and back stay
        within it, so that joints can take turns)."""
        tight = [t for c in self.search_constraints.orientations for t in c.tolerances if t < math.pi]
        return min(joint_step, min(tight) * LATTICE_SHARE) if tight else joint_step

    def tangent_moves(self, states, rate: float = TANGENT_RATE) -> np.ndarray:
        """Return the moves (rows of +-1, -1..1 per joint, one or two joints each) that keep the constrained axes
        at the states: at each of `states`, the angular rate of every tight axis (tolerance < pi) of every
        orientation constraint per unit of summed joint motion is at most `rate` (the constraint's Jacobian times
        the move). A move is kept when it is tangent at every one of the states, a pair only when one of its
        joints alone is not; a move and its negation come together."""
        dof = self.robot.dof
        candidates = [np.eye(dof)[i] for i in range(dof)]
        for i in range(dof):
            for j in range(i + 1, dof):
                for sign in (1.0, -1.0):
                    d = np.zeros(dof)
                    d[i], d[j] = 1.0, sign
                    candidates.append(d)
        candidates = np.array(candidates)
        keep = np.ones(len(candidates), dtype=bool)
        tight = [(c, [k for k in range(3) if c.tolerances[k] < math.pi]) for c in self.constraints.orientations]
        if not any(axes for _, axes in tight):
            return np.zeros((0, dof))
        model, data = self.robot.model, self.robot.model.createData()
        for q in states:
            q = np.asarray(q, dtype=float)
            for c, axes in tight:
                if not axes:
                    continue
                jac = pin.computeFrameJacobian(model, data, q, model.getFrameId(c.link), pin.ReferenceFrame.WORLD)
                rates = (c.rotation.T @ jac[3:, :dof])[axes]          # angular rates about the constraint's axes
                turn = np.abs(candidates @ rates.T).max(axis=1)
                keep &= turn <= rate * np.abs(candidates).sum(axis=1)
        # A pair of joints each tangent alone is no new move (the lattice combines them), and it makes the exact
        # heuristic's dual vertices degenerate (much slower to find).
        single = keep[:dof]
        for n, d in enumerate(candidates[dof:], start=dof):
            if np.all(single[np.flatnonzero(d)]):
                keep[n] = False
        moves = candidates[keep]
        return np.concatenate([moves, -moves]) + 0.0 if len(moves) else np.zeros((0, dof))

    def search_matrix(self, joint_step: float, states=(), cost: str = TANGENT_COST, rows: str = SEARCH_ROWS):
        """Return the matrix of a search under these constraints, or None for the caller's own.

        rows "unit": the unit rows at the lattice step alone; "tangent": those and the tangent moves (below);
        "portfolio": both matrices in turns (a LearnedMatrix whose initial matrix is the unit rows and whose
        current one the tangent rows: the search's portfolio runs them in turns, core.learning.portfolio_run; the
        first path answers). The unit rows are quick where small corrections suffice, the tangent rows where the
        tool has far to go upright.

        None when no tight orientation tolerance is below the matrix's step (`lattice_step` is `joint_step`); else
        the unit rows at the lattice step (which can correct any tilt) and, from the task's `states` (start and
        goals), the tangent moves (`tangent_moves`) at `joint_step` per joint. A row costs its length over the
        lattice step (the unit rows cost 1): cost "l1" its summed joint motion, a tangent row TANGENT_L1_FACTOR
        times that (the heuristic is the unit lattice's), "euclidean" its norm."""
        if cost not in ("l1", "euclidean"):
            raise ValueError(f"cost must be 'l1' or 'euclidean', got {cost!r}")
        if rows not in ("unit", "tangent", "portfolio"):
            raise ValueError(f"rows must be 'unit', 'tangent' or 'portfolio', got {rows!r}")
        step = self.lattice_step(joint_step)
        if step >= joint_step:
            return None
        dof = self.robot.dof
        unit = np.concatenate([np.diag([s * step for _ in range(dof)]) for s in (-1.0, 1.0)])
        unit = unit[np.argsort(np.tile(np.arange(dof), 2), kind="stable")]   # -s0, +s0, -s1, ... (A_0's order)
        tangent = self.tangent_moves(states) * joint_step if len(states) else np.zeros((0, dof))
        moves = np.concatenate([unit, tangent])
        costs = (np.abs(moves).sum(axis=1) if cost == "l1" else np.linalg.norm(moves, axis=1)) / step
        if cost == "l1":
            costs[len(unit):] *= TANGENT_L1_FACTOR
        names = list(self.robot.joint_names)
        units = AdaptiveMatrix(unit, np.ones(len(unit)), names=names)
        if rows == "unit" or not len(tangent):
            return units
        tangents = AdaptiveMatrix(moves, costs, names=names)
        return tangents if rows == "tangent" else LearnedMatrix(initial=units, matrix=tangents)

    def search_violation(self, q) -> str | None:
        """Return why `q` is outside the constraints the search keeps (explain's constraint part), or None."""
        q = self.robot.as_vector(q)
        why = self.constraints.violation(q)
        if why is None and self.slack:
            inner = self.search_constraints.violation(q)
            if inner:
                why = f"{inner} (the tolerances less the {self.slack:.3f} rad a plan keeps inside them, so that the " \
                      "trajectory keeps them between its checked states)"
        return why


class ConstraintsOnlyChecker(ConstrainedChecker):
    """Joint limits and path constraints without collisions: the validity of a move that ignores the scene
    (compute_cartesian_path with avoid_collisions false). Levers and sampling are the wrapped checker's."""

    def __init__(self, checker, constraints: PathConstraints | None = None):
        super().__init__(checker, constraints if constraints is not None else PathConstraints(checker.robot),
                         backend="python")
        self._lower, self._upper = checker.robot.lower, checker.robot.upper

    def copy(self) -> "ConstraintsOnlyChecker":
        return ConstraintsOnlyChecker(self.checker.copy(), self.constraints.copy())

    def with_scene(self, scene) -> "ConstraintsOnlyChecker":
        return ConstraintsOnlyChecker(self.checker.with_scene(scene), self.constraints.copy())

    def without_margin(self) -> "ConstraintsOnlyChecker":
        return self

    def _within(self, q: np.ndarray) -> bool:
        return bool(np.all(q >= self._lower) and np.all(q <= self._upper))

    def is_state_valid(self, q: np.ndarray) -> bool:
        return self._within(q) and self.search_constraints.satisfied(q)

    def is_motion_valid(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        return self._interior_ok(q0, q1)

    def is_segment_valid(self, q0: np.ndarray, q1: np.ndarray, step: float) -> bool:
        return self._interior_ok(q0, q1) and self.is_state_valid(q1)

    def states_valid(self, qs: np.ndarray) -> np.ndarray:
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof)
        within = np.all((qs >= self._lower) & (qs <= self._upper), axis=1)
        rows = np.flatnonzero(within)
        if len(rows):
            within[rows] = self.constraints.satisfied_many(qs[rows])
        return within

    def explain(self, q) -> str | None:
        q = self.robot.as_vector(q)
        return self.robot.limit_violation(q) or self.constraints.violation(q)
