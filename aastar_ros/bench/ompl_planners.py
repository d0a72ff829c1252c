"""OMPL planners (the ``ompl`` wheel) in the joint space of a robot, on the project's collision checker.

The space is the box of the joint limits (one window per joint, never +-2 pi copies). Motions are checked by
the project's checker (CollisionChecker.is_motion_valid: joint-space resolution and the Cartesian displacement
bound per sample), through a MotionValidator, so OMPL and AA* sample every segment by the same rule. The
space's longest valid segment (used by OMPL for other purposes, e.g. the simplifier's interpolation) is set to
the checker's resolution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

#: Planner names accepted by OmplOptions.planner, mapped to ompl.geometric class names.
PLANNERS = {
    "rrtconnect": "RRTConnect",
    "rrtstar": "RRTstar",
    "informedrrtstar": "InformedRRTstar",
    "bitstar": "BITstar",
    "aorrtc": "AORRTC",
    "prmstar": "PRMstar",
}
#: Planners that optimise path length until their time limit ends.
OPTIMISING = {"rrtstar", "informedrrtstar", "bitstar", "aorrtc", "prmstar"}

_seeded: int | None = None


def ompl_version() -> str:
    """Return the installed ompl wheel's version."""
    from importlib.metadata import version

    return version("ompl")


def seed_ompl(seed: int) -> None:
    """Seed OMPL's random number generators; call before the first planner of the process.

    OMPL derives every generator's seed from one process-wide seed that can be set only before the first
    generator exists, so a whole run (the same sequence of planners) reproduces, not a single plan call.
    """
    global _seeded
    from ompl import util as ou

    if _seeded is not None:
        if _seeded != int(seed):
            raise RuntimeError(f"OMPL was already seeded with {_seeded} in this process; it cannot be re-seeded "
                               f"with {seed} (OMPL allows one seed per process)")
        return
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(int(seed))
    if ou.RNG.getSeed() != int(seed):
        raise RuntimeError(f"OMPL did not take the seed {seed}: a generator existed already (seed {ou.RNG.getSeed()})")
    _seeded = int(seed)


@dataclass(frozen=True)
class OmplOptions:
    """Options of one OMPL plan call.

    planner: key of PLANNERS (case-insensitive).
    time_limit_s: planning budget [s]; optimising planners use all of it.
    simplify_time_s: budget [s] of the path simplifier (shortcutting, smoothing), timed separately.
    range_rad: planner step length [rad, L2] (None: OMPL's default, 20 % of the space's extent).
    max_state_checks: also stop after this many state checks of the checker (None: the time limit alone). With a
        time limit that never ends first, the outcome depends on OMPL's seed alone, not on the machine's speed
        (the workcell generator's proofs).
    """

    planner: str = "rrtconnect"
    time_limit_s: float = 5.0
    simplify_time_s: float = 1.0
    range_rad: float | None = None
    max_state_checks: int | None = None

    def __post_init__(self):
        if self.planner.lower() not in PLANNERS:
            raise ValueError(f"unknown OMPL planner {self.planner!r}; known: {', '.join(sorted(PLANNERS))}")
        if not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be > 0 s, got {self.time_limit_s}")
        if not self.simplify_time_s >= 0:
            raise ValueError(f"simplify_time_s must be >= 0 s, got {self.simplify_time_s}")
        if self.range_rad is not None and not self.range_rad > 0:
            raise ValueError(f"range_rad must be > 0 rad or None, got {self.range_rad}")
        if self.max_state_checks is not None and not self.max_state_checks >= 1:
            raise ValueError(f"max_state_checks must be >= 1 or None, got {self.max_state_checks}")


@dataclass(frozen=True)
class OmplResult:
    """Outcome of one OMPL plan call; paths are (n, dof) joint arrays [rad]."""

    planner: str
    success: bool                  # an exact solution was found within the budget
    time: float                    # s, planner setup and solve
    path: np.ndarray | None        # raw path
    simplified: np.ndarray | None  # after PathSimplifier
    simplify_time: float           # s
    state_checks: int              # checker.is_state_valid calls during solve
    motion_checks: int             # motion checks (checker.is_motion_valid) during solve
    collision_time: float          # s inside Pinocchio/Coal collision calls during solve
    vertices: int                  # states in the planner's graph(s) (sampled and kept)
    status: str


class OmplJointPlanner:
    """Plan with OMPL geometric planners in the joint box of `checker.robot`, validity from `checker`."""

    def __init__(self, checker):
        import ompl  # noqa: F401 - fail early with a clear ImportError

        self.checker = checker
        self.dof = checker.robot.dof
        self.lower = np.asarray(checker.robot.lower, dtype=float)
        self.upper = np.asarray(checker.robot.upper, dtype=float)
        self._validators: list = []

    def _space(self):
        from ompl import base as ob

        space = ob.RealVectorStateSpace(self.dof)
        bounds = ob.RealVectorBounds(self.dof)
        for j in range(self.dof):
            bounds.setLow(j, float(self.lower[j]))
            bounds.setHigh(j, float(self.upper[j]))
        space.setBounds(bounds)
        space.setLongestValidSegmentFraction(self.checker.resolution / space.getMaximumExtent())
        return space

    def _state(self, space, q):
        s = space.allocState()
        for j in range(self.dof):
            s[j] = float(q[j])
        return s

    def _array(self, path) -> np.ndarray:
        dof = self.dof
        return np.array([[path.getState(i)[j] for j in range(dof)] for i in range(path.getStateCount())])

    def _motion_validator(self, si):
        """Return a MotionValidator for `si` that checks segments with the checker (kept alive on self)."""
        from ompl import base as ob

        checker, dof = self.checker, self.dof

        class CheckerMotionValidator(ob.MotionValidator):
            def checkMotion(self, s1, s2, *last_valid):
                # OMPL's contract: s1 is valid, s2 is not known to be.
                q1 = np.array([s1[j] for j in range(dof)])
                q2 = np.array([s2[j] for j in range(dof)])
                return checker.is_state_valid(q2) and checker.is_motion_valid(q1, q2)

        validator = CheckerMotionValidator(si)
        self._validators.append(validator)
        del self._validators[:-4]  # the bindings hold no Python reference; keep the recent ones alive
        return validator

    def _setup(self):
        from ompl import geometric as og

        checker, dof = self.checker, self.dof
        space = self._space()
        ss = og.SimpleSetup(space)

        def valid(state) -> bool:
            return checker.is_state_valid(np.array([state[j] for j in range(dof)]))

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setMotionValidator(self._motion_validator(si))
        return space, ss

    def simplify(self, path, time_s: float) -> tuple[np.ndarray, float]:
        """Return `path` (n, dof) after OMPL's PathSimplifier with a budget of time_s [s], and the time it took."""
        from ompl import geometric as og

        from ompl import base as ob

        checker, dof = self.checker, self.dof
        path = np.asarray(path, dtype=float)
        space = self._space()
        # A bare SpaceInformation: SimpleSetup.setup() without start and goal states crashes the bindings.
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda state: checker.is_state_valid(np.array([state[j] for j in range(dof)])))
        si.setMotionValidator(self._motion_validator(si))
        si.setup()
        geometric = og.PathGeometric(si)
        for q in path:
            geometric.append(self._state(space, q))
        t0 = time.perf_counter()
        og.PathSimplifier(si).simplify(geometric, float(time_s))
        elapsed = time.perf_counter() - t0
        out = self._array(geometric)
        out[0], out[-1] = path[0], path[-1]
        return out, elapsed

    def plan(self, start, goal, options: OmplOptions = OmplOptions()) -> OmplResult:
        """Plan from start to goal [rad]; never raises for "no path", it reports success False."""
        from ompl import base as ob
        from ompl import geometric as og

        checker = self.checker
        key = options.planner.lower()
        space, ss = self._setup()
        si = ss.getSpaceInformation()
        ss.setStartAndGoalStates(self._state(space, start), self._state(space, goal))
        if key in OPTIMISING:
            ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        planner = getattr(og, PLANNERS[key])(si)
        if options.range_rad is not None and hasattr(planner, "setRange"):
            planner.setRange(float(options.range_rad))
        ss.setPlanner(planner)
        checks0, motions0, collision0 = checker.state_checks, checker.motion_checks, checker.collision_time
        t0 = time.perf_counter()
        if options.max_state_checks is None:
            status = ss.solve(float(options.time_limit_s))
        else:
            cap = checks0 + int(options.max_state_checks)
            status = ss.solve(ob.plannerOrTerminationCondition(
                ob.timedPlannerTerminationCondition(float(options.time_limit_s)),
                ob.PlannerTerminationCondition(lambda: checker.state_checks >= cap)))
        elapsed = time.perf_counter() - t0
        state_checks = checker.state_checks - checks0
        collision_time = checker.collision_time - collision0
        motion_checks = checker.motion_checks - motions0
        data = ob.PlannerData(si)
        ss.getPlannerData(data)
        vertices = int(data.numVertices())
        success = bool(ss.haveExactSolutionPath())
        raw = simplified = None
        simplify_time = 0.0
        if success:
            path = ss.getSolutionPath()
            raw = self._array(path)
            t1 = time.perf_counter()
            if options.simplify_time_s > 0:
                og.PathSimplifier(si).simplify(path, float(options.simplify_time_s))
            simplify_time = time.perf_counter() - t1
            simplified = self._array(path)
            # OMPL returns the given start and goal; pin them exactly against float round trips.
            for p in (raw, simplified):
                p[0], p[-1] = start, goal
        return OmplResult(planner=PLANNERS[key], success=success, time=elapsed, path=raw, simplified=simplified,
                          simplify_time=simplify_time, state_checks=state_checks, motion_checks=motion_checks,
                          collision_time=collision_time, vertices=vertices, status=str(status))
