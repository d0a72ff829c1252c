"""Joint-space planning with Adaptive AA* for a robot in a scene."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from ..core import (CONNECT, AdaptiveMatrix, InvalidGoalError, InvalidInputError, InvalidStartError,
                    LearnedMatrix, PlanCanceledError, PlanResult, Progress, SearchOptions, path_length,
                    portfolio_run, shortcut)
from ..core.learning import PORTFOLIO_SLICE
from ..core.rrt import RRTConnect
from ..core.run import BACKENDS, MONITOR_PERIOD
from .checker import CollisionChecker
from .guide import GuideOptions, WorkspaceGrid
from .model import RobotModel


@dataclass(frozen=True)
class PlannerOptions:
    """Options of JointSpacePlanner; the defaults were chosen on training task sets (docs/tuning.md).

    joint_step: step [rad] of the unit matrix rows (+- one step per joint).
    epsilon: starting heuristic inflation (f = g + epsilon * h).
    final_epsilon, epsilon_step, anytime: ARA*-style improvement after the first solution.
    timeout: wall-clock budget [s] per plan call (None = unlimited).
    max_expansions: expansion budget per plan call (None = unlimited).
    guide: order passes with epsilon > 1 by the workspace guide too (robot/guide.py); the bound of each
        answer is still proved with the admissible heuristic.
    guide_after: expansions before the guide is built and consulted (easy tasks never pay for it).
    guide_turns: pops from the guided list per pop from the admissible anchor list (SearchOptions.guide_turns).
    guide_options: voxel size [m], clearance [m] and lever [m/rad] of the guide.
    connect_steps: goal region of the search in steps of the matrix per dimension (SearchOptions.connect_steps):
        points within it try the goal by a straight checked motion; math.inf = every expanded point tries it.
    bidirectional: a search from the goal takes turns with the forward search (SearchOptions.bidirectional), with
        its own workspace guide towards the start; the first to find a path answers.
    bidirectional_slice: expansions per turn of the two searches.
    bidirectional_after: expansions the forward search makes alone before the search from the goal starts.
    shortcut: straighten the found path where the motion check allows (greedy shortcut between its own
        points, result.shortcut_path, core/shortcut.py); the time it takes is part of result.time.
    shortcut_rounds: corner-cutting rounds after the greedy pass of a single-pass plan (0 = none).
    anytime_shortcut_rounds: the same for an anytime plan, which has its reserve for them. Corner-cutting
        segments are checked at a quarter of the motion-check resolution (CollisionChecker.is_segment_valid,
        the dense re-check's sampling), since its points hug the obstacles.
    shortcut_reserve: share of the timeout an anytime search leaves for the shortcut of its last path (an
        anytime search otherwise uses the whole budget).
    backend: search backend, "auto" (the compiled one when installed), "python" or "native" (core.run).
    portfolio_slice: expansions per turn of a learned matrix and its initial matrix (core.learning.portfolio_run).
    sampler: a sampling member (core/rrt.py RRTConnect, on the same checks) takes turns with the search once it
        has made `sampler_after` expansions without a path: after each turn of `bidirectional_slice` expansions,
        `sampler_samples` samples per expansion of that turn; the first path answers (result.matrix "sampler",
        extra["answered_by"] "rrtconnect") and is shortcut like the search's. Turns counted in expansions and
        samples, not seconds: the same task gives the same answer on any machine. Single goals only.
    sampler_step: the sampler's longest edge [rad, Euclidean in joint space]; 0 = a fifth of the joint-limit
        box's diagonal (OMPL's default range).
        Off by default: on tune seeds 1000-1023 (docs/tuning.md) the Python member cut the worst task's ratio to
        RRTConnect in some runs but not the median or the 90th percentile beyond the machine's noise, and its
        paths were 2-4 % longer.
    """

    joint_step: float = 0.3
    epsilon: float = 6.0
    final_epsilon: float = 1.0
    epsilon_step: float = 0.5
    anytime: bool = False
    timeout: float | None = 30.0
    max_expansions: int | None = None
    guide: bool = True
    guide_after: int = 200
    guide_turns: int = 2
    guide_options: GuideOptions = GuideOptions()
    connect_steps: float = math.inf
    bidirectional: bool = True
    bidirectional_slice: int = 100
    bidirectional_after: int = 0
    shortcut: bool = True
    shortcut_rounds: int = 0
    anytime_shortcut_rounds: int = 2
    shortcut_reserve: float = 0.1
    backend: str = "auto"
    portfolio_slice: int = PORTFOLIO_SLICE
    sampler: bool = False
    sampler_after: int = 200
    sampler_samples: float = 2.0
    sampler_step: float = 0.0

    def search_options(self) -> SearchOptions:
        """Return the core search options (and check the planner's own fields)."""
        for name in ("shortcut_rounds", "anytime_shortcut_rounds"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise InvalidInputError(f"{name} must be an integer >= 0, got {value!r}")
        if not 0.0 <= self.shortcut_reserve < 1.0:
            raise InvalidInputError(f"shortcut_reserve must be in [0, 1), got {self.shortcut_reserve!r}")
        if self.backend not in BACKENDS:
            raise InvalidInputError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if not isinstance(self.portfolio_slice, int) or self.portfolio_slice < 1:
            raise InvalidInputError(f"portfolio_slice must be an integer >= 1, got {self.portfolio_slice!r}")
        return SearchOptions(epsilon=self.epsilon, final_epsilon=min(self.final_epsilon, self.epsilon),
                             epsilon_step=self.epsilon_step, anytime=self.anytime,
                             max_expansions=self.max_expansions, timeout=self.timeout,
                             guide_after=self.guide_after, connect_steps=self.connect_steps,
                             guide_turns=self.guide_turns, bidirectional=self.bidirectional,
                             bidirectional_slice=self.bidirectional_slice,
                             bidirectional_after=self.bidirectional_after)


class JointSpacePlanner:
    """Plan collision-free joint-space paths for `robot` with `checker`, using an adaptive (or learned) matrix."""

    def __init__(self, robot: RobotModel, checker: CollisionChecker,
                 matrix: AdaptiveMatrix | LearnedMatrix | None = None, options: PlannerOptions = PlannerOptions()):
        if checker.robot is not robot:
            raise ValueError("checker was built for a different robot model")
        self.robot = robot
        self.checker = checker
        self.options = options
        self.matrix = matrix if matrix is not None else self.unit_matrix(robot, options.joint_step)
        self._grid: WorkspaceGrid | None = None
        mat = self.matrix.matrix if isinstance(self.matrix, LearnedMatrix) else self.matrix
        if mat.k != robot.dof:
            raise ValueError(f"matrix has {mat.k} dimensions, robot {robot.name!r} has {robot.dof} joints")

    @staticmethod
    def unit_matrix(robot: RobotModel, joint_step: float) -> AdaptiveMatrix:
        """Return the 2*dof-row unit matrix: -step and +step for each joint."""
        return AdaptiveMatrix.unit([float(joint_step)] * robot.dof, names=list(robot.joint_names))

    def with_checker(self, checker: CollisionChecker) -> "JointSpacePlanner":
        """Return a planner with the same matrix and options and another checker (e.g. another scene)."""
        return JointSpacePlanner(self.robot, checker, self.matrix, self.options)

    def start(self, start, goal, monitor=None, straight: bool | None = None, ends_valid: bool = False,
              **overrides) -> "PlannerRun":
        """Return a plan in progress (see PlannerRun); arguments as for `plan`.

        straight: with one goal, the verdict of `checker.is_motion_valid(start, goal)` when the caller has checked
        it already (Experience.plan): the search takes it for its straight step to the goal instead of checking that
        motion again (the result is the same). None: unknown.
        ends_valid: the caller has found start and every goal valid states of this checker: they are not asked for
        an explanation again (the search's own check of its ends stays).

        Raises (at once) InvalidStartError / InvalidGoalError and malformed-input errors, as `plan` does.
        """
        began = time.monotonic()
        opts = replace(self.options, **overrides) if overrides else self.options
        start = self.robot.as_vector(start, "start")
        goals = self._goals(goal)
        why = None if ends_valid else self.checker.explain(start)
        if why:
            raise InvalidStartError(f"start is not a valid state: {why}")
        reasons = {i: None if ends_valid else self.checker.explain(q) for i, q in enumerate(goals)}
        valid = [i for i, why in reasons.items() if not why]
        if not valid:
            if len(goals) == 1:
                raise InvalidGoalError(f"goal is not a valid state: {reasons[0]}")
            raise InvalidGoalError("no goal is a valid state: " + "; ".join(f"goal {i}: {why}"
                                                                          for i, why in reasons.items()))
        guided = opts.guide and opts.epsilon > 1.0
        guide = _LazyGuide(self, goals[valid], opts) if guided else None
        reverse_guide = _LazyGuide(self, start, opts) if guided and opts.bidirectional else None
        search = opts.search_options()
        if opts.shortcut and opts.anytime and opts.timeout is not None:
            search = replace(search, timeout=opts.timeout * (1.0 - opts.shortcut_reserve))
        known = {0: bool(straight)} if straight is not None and len(goals) == 1 else None
        run = portfolio_run(self.matrix, start, goals[valid], self.checker.is_state_valid,
                            self.checker.is_motion_valid, search, guide, reverse_guide, monitor, opts.backend,
                            opts.portfolio_slice, known)
        invalid = {i: why for i, why in reasons.items() if why}
        out = PlannerRun(self, run, opts, began, monitor, valid, invalid)
        out.run_start, out.run_goal = start, goals[valid[0]]
        return out

    def plan(self, start, goal, monitor=None, **overrides) -> PlanResult:
        """Plan from start to goal (joint vectors in robot.joint_names order); overrides replace PlannerOptions fields.

        goal: one joint vector, or several as an (n, dof) array: the search ends at whichever it reaches first
        (result.goal_index); invalid goals among several are dropped (result.extra["invalid_goals"]: index ->
        reason). monitor: called with a core.Progress about every 20 ms; returning False stops the plan
        (PlanCanceledError).

        Raises InvalidStartError / InvalidGoalError with the reason (joint limit or colliding bodies), and the core's
        SearchExhaustedError / BudgetExceededError / PlanCanceledError.
        """
        return self.start(start, goal, monitor, **overrides).finish()

    def _goals(self, goal) -> np.ndarray:
        arr = np.asarray(goal, dtype=float)
        if arr.ndim == 2:
            if arr.shape[0] == 0:
                raise InvalidInputError("goal: no goals given")
            return np.array([self.robot.as_vector(q, f"goal {i}") for i, q in enumerate(arr)])
        return self.robot.as_vector(arr, "goal")[None, :]

    def guide(self, goal, opts: PlannerOptions | None = None):
        """Return the workspace guide towards `goal` (the scene's voxel grid is built once and kept)."""
        opts = opts or self.options
        if self._grid is None or self._grid.scene is not self.checker.scene or \
                self._grid.options != opts.guide_options:
            self._grid = WorkspaceGrid.for_scene(self.robot, self.checker.scene, opts.guide_options,
                                                 self.checker.backend)
        mat = self.matrix.matrix if isinstance(self.matrix, LearnedMatrix) else self.matrix
        # Cost per radian of the cheapest row: the rate that converts route metres into cost.
        rate = float(np.min(mat.costs / np.abs(mat.moves).sum(axis=1)))
        return self._grid.guide(goal, rate)


class PlannerRun:
    """A plan in progress: the search (advanced in slices, like core.PlanRun), then the shortcut of its path."""

    def __init__(self, planner: JointSpacePlanner, run, opts: PlannerOptions, began: float, monitor, valid, invalid):
        self.planner, self.run, self.opts, self.began, self.monitor = planner, run, opts, began, monitor
        self._valid, self._invalid = valid, invalid
        self._result = None
        self._sampler = None
        self.run_start, self.run_goal = None, None    # set by JointSpacePlanner.start (the sampler's ends)

    @property
    def done(self) -> bool:
        return self._result is not None or (self.run.done and not self.run.has_solution)

    @property
    def expansions(self) -> int:
        return self.run.expansions

    def progress(self) -> Progress:
        return self.run.progress()

    def advance(self, max_expansions: int | None = None) -> bool:
        """Run the search at most `max_expansions` more expansions; on its end, shortcut; return whether done."""
        if self.done:
            return True
        if self.opts.sampler and len(self._valid) == 1:
            return self._advance_in_turns(max_expansions)
        if not self.run.advance(max_expansions):
            return False
        if self.run.has_solution:
            self._result = self._finish(self.run.result())
        return True

    def result(self) -> PlanResult:
        if self._result is not None:
            return self._result
        return self.run.result()   # raises the search's error (or that it has not ended)

    def _advance_in_turns(self, max_expansions: int | None) -> bool:
        """The search in turns with the sampling member (PlannerOptions.sampler); return whether done."""
        opts, left = self.opts, max_expansions
        while True:
            if self.run.expansions < opts.sampler_after:
                step = opts.sampler_after - self.run.expansions
            else:
                step = max(1, opts.bidirectional_slice)
            if left is not None:
                if left <= 0:
                    return False
                step = min(step, left)
            before = self.run.expansions
            if self.run.advance(step):
                if self.run.has_solution:
                    self._result = self._finish(self.run.result())
                return True
            spent = self.run.expansions - before
            if left is not None:
                left -= spent
            if self.run.expansions < opts.sampler_after:
                continue
            if self._sampler is None:
                self._sampler = self._make_sampler()
            deadline = None if opts.timeout is None else \
                time.perf_counter() + (self.began + opts.timeout - time.monotonic())
            if self._sampler.run_samples(max(1, int(math.ceil(spent * opts.sampler_samples))), deadline):
                self._result = self._finish(self._sampled())
                return True

    def _make_sampler(self) -> RRTConnect:
        planner, opts = self.planner, self.opts
        lower, upper = planner.robot.lower, planner.robot.upper
        step = opts.sampler_step or 0.2 * float(np.linalg.norm(upper - lower))
        goal = self.run_goal
        return RRTConnect(self.run_start, goal, planner.checker.is_state_valid, planner.checker.is_motion_valid,
                          lower, upper, step, seed=0)

    def _sampled(self) -> PlanResult:
        """Return the sampler's path as a PlanResult (no matrix rows: nothing for the learning rule)."""
        sampler, path = self._sampler, self._sampler.path
        progress = self.run.progress()
        return PlanResult(path=path, rows=(CONNECT,) * (len(path) - 1), cost=path_length(path),
                          epsilon=math.inf, path_points=len(path), reference_points=0,
                          expansions=int(self.run.expansions), state_checks=sampler.states,
                          motion_checks=sampler.motions, time=progress.elapsed, termination="sampler",
                          matrix="sampler", direction="both",
                          extra={"answered_by": "rrtconnect", "sampler_samples": sampler.iterations,
                                 "sampler_time": sampler.time,
                                 "sampler_nodes": sum(t.n for t in sampler.trees)})

    def finish(self) -> PlanResult:
        self.advance(None)
        return self.result()

    def _finish(self, result: PlanResult) -> PlanResult:
        goal_index = self._valid[result.goal_index]
        extra = dict(result.extra)
        if self._invalid:
            extra["invalid_goals"] = dict(self._invalid)
        result = replace(result, goal_index=goal_index, extra=extra)
        opts, checker = self.opts, self.planner.checker
        if not opts.shortcut:
            return result
        t0 = time.perf_counter()
        end = None if opts.timeout is None else self.began + opts.timeout
        stopped = []
        polled = [time.perf_counter()]

        def stop() -> bool:
            if end is not None and time.monotonic() > end:
                return True
            if self.monitor is not None and time.perf_counter() - polled[0] >= MONITOR_PERIOD:
                polled[0] = time.perf_counter()
                if self.monitor(replace(self.run.progress(), phase="shortcut")) is False:
                    stopped.append(True)
            return bool(stopped)

        # A sampled path wanders: it gets the corner-cutting rounds of an anytime plan.
        rounds = opts.anytime_shortcut_rounds if opts.anytime or result.matrix == "sampler" else opts.shortcut_rounds
        fine = checker.resolution / 4
        path, checks = shortcut(result.path, checker.is_motion_valid, stop, rounds,
                                lambda a, b: checker.is_segment_valid(a, b, fine))
        spent = time.perf_counter() - t0
        if stopped:
            raise PlanCanceledError("canceled while shortcutting the path", result.stats(), partial=result)
        # A shortcut the deadline stopped depends on the machine's speed: such an answer is not reproducible.
        cut = end is not None and time.monotonic() > end
        return replace(result, shortcut_path=path, time=result.time + spent,
                       motion_checks=result.motion_checks + checks,
                       extra={**result.extra, "shortcut_time": spent, "shortcut_checks": checks,
                              "shortcut_cut": cut})


class _LazyGuide:
    """The workspace guide towards a goal, built on its first call (the search may never need it)."""

    def __init__(self, planner: JointSpacePlanner, goal, opts: PlannerOptions):
        self._args = (planner, goal, opts)
        self._guide = None
        self._native = None

    def _build(self):
        if self._guide is None:
            planner, goal, opts = self._args
            self._guide = planner.guide(goal, opts)
        return self._guide

    def __call__(self, configs: np.ndarray) -> np.ndarray:
        return self._build()(configs)

    def native_guide(self):
        """Return the compiled guide's capsule for the compiled search when the checks are compiled too, else None."""
        planner = self._args[0]
        if planner.checker.backend != "native":
            return None
        if self._native is None:
            self._native = self._build().compiled()
        return None if self._native is None else self._native.capsule()
