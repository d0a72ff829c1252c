"""One plan request from its start to its timed trajectory, for every front end (ROS-free).

A front end turns its messages into a PlanRequest and calls `Pipeline.serve`; everything a plan does lives here:
the budget, the start (given or the current joint state), pose goals through IK, the search (with the roadmap
of solved paths in turns), the trajectory and its replay check, the roadmap write, the learning step, the code
and the message. Front ends only convert messages; the pipeline never raises, it answers with a code.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace
from typing import Callable, Protocol

import numpy as np

from ..core import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidInputError, InvalidStartError,
                    PlanCanceledError, SearchExhaustedError)
from ..robot.errors import RobotError
from ..robot.experience import Experience, matrix_answer, scene_key
from ..robot.ik import IKOptions, IKSolver, pose_error
from ..robot.model import RobotModel
from ..robot.planner import JointSpacePlanner, PlannerOptions
from ..robot.trajectory import (JointLimits, TrajectoryError, TrajectoryOptions, motion_checks_prove_contact_free,
                                time_parameterize)
from . import codes
from .codes import Refused
from .constraints import constrained, path_constraints
from .ik_memory import IKMemory
from .plan_memory import PlanMemory
from .matrix_store import MatrixStore, MatrixStoreClosed
from .requests import PlanOutcome, PlanRequest, PoseTarget
from .world import WorldModel

#: IK solutions kept per tool frame as seeds of later pose goals.
IK_MEMORY = 16
#: Share of a request's remaining budget in which a pose goal with one IK solution looks for more (IKOptions
#: enough_after); a first choice, not swept.
IK_SHARE = 0.25


class JobLike(Protocol):
    """What the pipeline needs of a request in flight (node/jobs.py's Job): stop checks, progress, phases."""

    def stop_reason(self) -> str | None: ...
    def should_stop(self) -> bool: ...
    def monitor(self, progress) -> bool: ...
    def set_phase(self, phase: str) -> None: ...


class Unstoppable:
    """A job nobody cancels (in-process callers, the command line)."""

    def stop_reason(self) -> str | None:
        return None

    def should_stop(self) -> bool:
        return False

    def monitor(self, progress) -> bool:
        return True

    def set_phase(self, phase: str) -> None:
        pass


@dataclass(frozen=True)
class CurrentState:
    """The robot's current joint positions [rad, robot order] and the stamp of the message they came in."""

    q: np.ndarray
    stamp: object = None


@dataclass(frozen=True)
class PipelineOptions:
    """Everything a plan is configured by, apart from the robot, the world and the stores.

    limits: the robot's joint limits, unscaled; velocity_scaling, acceleration_scaling: the defaults (0, 1] of a
    request that gives 0. max_timeout [s]: the largest budget a request may ask for. joint_state_max_age [s]: the
    oldest current state a request without a start plans from; joint_state_wait [s]: how long such a request waits
    for one when there is none that young. planning_frame: the robot's root frame's name
    (poses given in it, or in "" or the root link, need no transform).
    """

    planner: PlannerOptions
    trajectory: TrajectoryOptions
    ik: IKOptions
    limits: JointLimits
    velocity_scaling: float = 0.5
    acceleration_scaling: float = 0.5
    max_timeout: float = 60.0
    joint_state_max_age: float = 1.0
    joint_state_wait: float = 0.0
    learning_enabled: bool = True
    planning_frame: str = "base_link"
    tool_frame: str = ""


class Pipeline:
    """Plan requests for one robot in one world, with one learned matrix and one roadmap (both optional to use).

    current_state(max_age_s, wait_s=0) returns the CurrentState, waiting up to wait_s for one no older than max_age_s,
    or raises Refused(ROBOT_STATE_STALE) with the reason.
    log(level, text) reports what the answer does not carry (a failed roadmap write).
    roadmap_writer: a RoadmapWriter (pipeline/roadmap_writer.py) of `experience`: the answer waits only for its
    journal line and the path is added to the store after the answer; None = added before the answer.
    """

    def __init__(self, robot: RobotModel, options: PipelineOptions, world: WorldModel, store: MatrixStore,
                 experience: Experience | None, current_state: Callable[..., CurrentState],
                 log: Callable[[str, str], None] = lambda level, text: None, roadmap_writer=None):
        self.robot = robot
        self.names = robot.joint_names
        self.options = options
        self.world = world
        self.store = store
        self.experience = experience
        self.current_state = current_state
        self.log = log
        self.roadmap_writer = roadmap_writer
        self.links = tuple(robot.link_names())
        self.tool_frame = options.tool_frame or robot.tip_link
        self._limits = {}
        self.limits(0.0, 0.0)     # validates the default scaling now
        self._ik_memory: dict[str, list] = {}
        self._ik_lock = threading.Lock()
        self.ik_answers = IKMemory()   # the answers of pose goals asked before, checked again at each reuse
        self.plan_answers = PlanMemory()   # the answered paths of pose-goal tasks, checked again at each reuse
        self._in_flight = 0
        self._idle = threading.Condition()

    # -- bookkeeping -------------------------------------------------------------------------------------------------

    def limits(self, velocity_scaling: float, acceleration_scaling: float) -> JointLimits:
        """Return the joint limits scaled by a request's factors (0 = the defaults); Refused if out of (0, 1]."""
        v = velocity_scaling or self.options.velocity_scaling
        a = acceleration_scaling or self.options.acceleration_scaling
        key = (float(v), float(a))
        if key not in self._limits:
            try:
                self._limits[key] = self.options.limits.scaled(*key)
            except ValueError as exc:
                raise Refused(codes.INVALID_REQUEST, f"scaling factors: {exc} (0 = the node's default)") from None
        return self._limits[key]

    @property
    def in_flight(self) -> int:
        return self._in_flight

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until no plan is in flight; return False when some still run after `timeout_s`."""
        end = time.monotonic() + timeout_s
        with self._idle:
            while self._in_flight:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._idle.wait(left)
        return True

    def budget(self, timeout: float) -> float:
        """Return a request's planning budget [s]: its timeout, or the default for 0; Refused when unusable."""
        timeout = float(timeout)
        default = self.options.planner.timeout
        if not math.isfinite(timeout) or timeout < 0:
            raise Refused(codes.INVALID_REQUEST, f"timeout must be 0 (the node's default, {default} s) or a finite "
                                                 f"number of seconds > 0, got {timeout}")
        if timeout > self.options.max_timeout:
            raise Refused(codes.INVALID_REQUEST,
                          f"timeout {timeout} s is above the node's max_timeout {self.options.max_timeout} s")
        return timeout if timeout > 0 else default

    def roadmap_size(self) -> tuple[int, int]:
        if self.experience is None:
            return 0, 0
        snapshot = self.experience.store.cached
        return snapshot.node_count, snapshot.edge_count

    # -- one request -------------------------------------------------------------------------------------------------

    def serve(self, build: Callable[[], PlanRequest], job: JobLike | None = None) -> PlanOutcome:
        """Plan the request `build()` returns (a front end's conversion, which may raise Refused); never raise."""
        job = job or Unstoppable()
        outcome = self.run_request(build, lambda request, out, started: self._plan(job, request, out, started))
        outcome.learning_step = max(outcome.learning_step, 0)
        return outcome

    def run_request(self, build: Callable[[], object], body: Callable[[object, PlanOutcome, float], None],
                    outcome: Callable[[], PlanOutcome] = PlanOutcome, what: str = "plan") -> PlanOutcome:
        """Serve one request of any kind as every request is served; never raise.

        The request counts as in flight (`wait_idle` waits for it: the node, at shutdown) from before `build()`
        (the front end's conversion, timed as "convert") until `body(request, out, started)` has filled the
        outcome `out` (a new `outcome()`; `started`: the request's perf_counter start). A Refused is answered with
        its code and message, anything else with PLANNING_FAILED and logged as "<what> failed unexpectedly"; the
        outcome's planning_time is the whole of it.
        """
        started = time.perf_counter()
        out = outcome()
        with self._idle:
            self._in_flight += 1
        try:
            request = build()
            out.timings["convert"] = time.perf_counter() - started
            body(request, out, started)
        except Refused as refused:
            self._refuse(out, refused.code, str(refused))
        except Exception as exc:  # noqa: BLE001 - the answer carries every failure as a code
            import traceback
            self.log("error", f"{what} failed unexpectedly: {traceback.format_exc()}")
            self._refuse(out, codes.PLANNING_FAILED, f"internal error: {type(exc).__name__}: {exc}")
        finally:
            with self._idle:
                self._in_flight -= 1
                self._idle.notify_all()
        out.planning_time = time.perf_counter() - started
        return out

    def _refuse(self, outcome: PlanOutcome, code: int, message: str) -> None:
        outcome.code, outcome.message = code, message
        outcome.trajectory = None
        outcome.learning_step = self.store.learned.step
        outcome.roadmap_nodes, outcome.roadmap_edges = self.roadmap_size()

    def start_of(self, request: PlanRequest, outcome: PlanOutcome) -> np.ndarray:
        """Return the start [rad]: the request's, or the current joint state (with the request's patch on it)."""
        if request.start is None:
            current = self.current_state(self.options.joint_state_max_age, self.options.joint_state_wait)
            start = np.array(current.q, dtype=float)
            for index, value in request.start_patch:
                start[index] = value
            outcome.start_stamp = current.stamp
            source = "joint_states" if not request.start_patch else "joint_states with the request's joints"
        else:
            start, source = np.asarray(request.start, dtype=float), "request"
        outcome.start, outcome.start_source = start, source
        why = self.robot.limit_violation(start)
        if why:
            raise Refused(codes.START_STATE_INVALID, f"start ({source}) is outside the joint limits: {why}")
        return start

    def _plan(self, job: JobLike, request: PlanRequest, out: PlanOutcome, started: float) -> None:
        timings = out.timings
        deadline = started + self.budget(request.timeout)
        limits = self.limits(request.velocity_scaling, request.acceleration_scaling)
        if not request.joint_goals and not request.pose_goals:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, "the request has no goal")
        mark = time.perf_counter()
        start = self.start_of(request, out)
        world, checker = self.world.checker()   # one consistent world for the whole request
        if request.scene_change is not None:
            try:
                checker = world.checker.with_scene(request.scene_change(world.scene))
            except ValueError as exc:
                raise Refused(codes.INVALID_REQUEST, f"the request's scene change: {exc}") from None
        for k, goal in enumerate(request.joint_goals):
            why = self.robot.limit_violation(goal)
            if why:
                which = f"goal #{k + 1}" if len(request.joint_goals) + len(request.pose_goals) > 1 else "goal"
                raise Refused(codes.GOAL_STATE_INVALID, f"{which} is outside the joint limits: {why}")
        checker = self._constrained(request, start, checker)
        timings["start"] = time.perf_counter() - mark
        goals = [np.asarray(g, dtype=float) for g in request.joint_goals]
        targets: list[PoseTarget | None] = [None] * len(goals)
        placements: list = [None] * len(goals)
        if request.pose_goals:
            why = checker.explain(start)
            if why:   # before the inverse kinematics, which would take its time for nothing
                raise Refused(codes.START_STATE_IN_COLLISION, f"start is not a valid state: {why}")
            job.set_phase("ik")
            mark = time.perf_counter()
            failures = []
            for target in request.pose_goals:
                # A pose in a robot link's frame is taken where that link is at the start (the node has no TF).
                placement = target.placement if target.frame is None else \
                    self.robot.frame_placement(start, target.frame) * target.placement
                solutions, why = self._solve_ik(job, placement, target, start, checker, deadline,
                                               request.path_constraints)
                if why:
                    failures.append(why)
                for s in solutions:
                    goals.append(s.q)
                    targets.append(target)
                    placements.append(placement)
            timings["ik"] = time.perf_counter() - mark
            if len(goals) == len(request.joint_goals):
                raise Refused(codes.NO_IK_SOLUTION, "; ".join(failures))
            out.ik_solutions = len(goals) - len(request.joint_goals)
        reason = job.stop_reason()
        if reason:
            raise Refused(codes.PREEMPTED, f"canceled before the search: {reason}; nothing learned")
        if request.pose_goals and not request.learn and \
                self._recalled(request, out, start, goals, targets, placements, checker, limits):
            return

        learned = self.store.learned
        planner = JointSpacePlanner(self.robot, checker, self._lattice(checker, learned, (start, *goals)),
                                    self.options.planner)
        job.set_phase("search")
        mark = time.perf_counter()
        goal_array = goals[0] if len(goals) == 1 else np.array(goals)
        writer = self.roadmap_writer
        if writer is not None and writer.pending() and \
                writer.near_pending(start, goals, self.experience.options.familiar_radius):
            # A path answered just before, journaled but not yet in the store, passes near this task's ends: the
            # task is answered from it, as it would have been with the write before the answer.
            wait = time.perf_counter()
            writer.drain(max(0.0, min(0.5, deadline - time.perf_counter())))
            timings["roadmap_wait"] = time.perf_counter() - wait
        try:
            budget = max(1e-9, deadline - time.perf_counter())
            if self.experience is not None:
                result = self.experience.plan(planner, start, goal_array, job.monitor, timeout=budget)
            else:
                result = planner.plan(start, goal_array, monitor=job.monitor, timeout=budget)
        except PlanCanceledError as exc:
            out.fill_stats(exc.stats)
            raise Refused(codes.PREEMPTED, f"canceled after {exc.stats.get('expansions', 0)} expansions: "
                                           f"{job.stop_reason() or 'stopped'}; nothing learned") from None
        except InvalidStartError as exc:
            raise Refused(codes.START_STATE_IN_COLLISION, str(exc)) from None
        except InvalidGoalError as exc:
            raise Refused(codes.GOAL_IN_COLLISION, str(exc)) from None
        except BudgetExceededError as exc:
            out.fill_stats(exc.stats)
            raise Refused(codes.TIMED_OUT, f"no path found within the budget ({exc})") from None
        except SearchExhaustedError as exc:
            out.fill_stats(exc.stats)
            raise Refused(codes.NO_PATH_FOR_MATRIX, f"no path exists for this matrix and resolution "
                                                    f"{self.options.planner.joint_step} rad ({exc})") from None
        except (InvalidInputError, RobotError) as exc:
            raise Refused(codes.INVALID_REQUEST, str(exc)) from None
        except AAStarError as exc:
            raise Refused(codes.PLANNING_FAILED, f"{type(exc).__name__}: {exc}") from None
        searched = time.perf_counter() - mark - timings.get("roadmap_wait", 0.0)
        # The shortcut runs inside the plan call (the planner's or the roadmap answer's): its time is split out.
        cut = float(result.extra.get("shortcut_time") or 0.0)
        timings["roadmap_query" if result.extra.get("answered_by") == "roadmap" else "search"] = searched - cut
        timings["shortcut"] = cut

        out.expansions = int(result.expansions)
        out.reference_points = int(result.reference_points)
        out.path_points = int(result.path_points)
        out.path_cost = float(result.cost)
        out.epsilon = float(result.epsilon)
        out.matrix_used = result.matrix
        out.validity_checks = int(result.state_checks + result.motion_checks)
        index = int(result.goal_index) if len(goals) > 1 else 0
        out.goal_index, out.goal = index, goals[index]
        target = targets[index]
        if target is not None:
            out.pose_goal = target
            out.position_error, out.orientation_error = pose_error(
                self.robot.frame_placement(out.goal, target.tool), placements[index])

        job.set_phase("timing")
        mark = time.perf_counter()
        try:
            # Every segment of the answered path passed this checker's motion check (the search's, the shortcut's,
            # the roadmap's for this scene key): the trajectory's straight parts on them are not checked again.
            traj = time_parameterize(result.final_path, limits, checker, self.options.trajectory,
                                     checked_segments=True)
        except TrajectoryError as exc:
            raise Refused(codes.PLANNING_FAILED, f"path found but refused: {exc}") from None
        timings["trajectory"] = time.perf_counter() - mark
        reason = job.stop_reason()
        if reason:
            raise Refused(codes.PREEMPTED, f"canceled while timing the trajectory: {reason}; nothing learned")
        out.trajectory = traj
        if request.pose_goals and not request.learn:
            self.plan_answers.remember(self._task_key(request), start, goals, index, result.final_path, result.cost,
                                       traj, limits, self.options.trajectory)

        step = learned.step
        code, message = codes.SUCCESS, f"planned {result.path_points} points, trajectory {traj.duration:.3f} s"
        if target is not None:
            message += (f", tool frame {target.tool!r} within {out.position_error:.4f} m / "
                        f"{out.orientation_error:.4f} rad of the pose ({out.ik_solutions} IK solution"
                        f"{'s' if out.ik_solutions > 1 else ''} searched for)")
        by = result.extra.get("answered_by") or matrix_answer(learned, result)
        out.answered_by = by
        if self.experience is not None:
            mark = time.perf_counter()
            code, message = self._add_to_roadmap(result, out, code, message, checker)
            timings["roadmap_write"] = time.perf_counter() - mark
            degraded = getattr(self.experience.store, "degraded", None)   # the fleet store (experience/fleet.py)
            if degraded:
                message += (f"; roadmap store degraded ({degraded.splitlines()[0]}): planned from the copy in "
                            "memory, the path queued until the server answers")
        if by == "roadmap":
            message += ", answered by the roadmap"
            if request.learn:
                message += " (no search, so no learning step)"
        elif by == "rrtconnect":
            message += ", answered by the planner's sampling member"
            if request.learn:
                message += " (a sampled path uses no matrix rows: no learning step)"
        elif request.learn and planner.matrix is not learned:
            message += " (a constrained plan searches a finer unit lattice: no learning step)"
        elif request.learn and self.options.learning_enabled:
            mark = time.perf_counter()
            try:
                step = self.store.update(result).step
                message += f", learning step {step} saved to {self.store.path}"
            except MatrixStoreClosed:
                raise Refused(codes.PREEMPTED, "the node is shutting down; nothing learned") from None
            except OSError as exc:
                step = self.store.learned.step
                code = codes.MATRIX_FILE_ERROR
                message += f", but the learned matrix could not be saved to {self.store.path}: {exc}"
            timings["learning"] = time.perf_counter() - mark
        elif request.learn:
            message += " (learning is disabled: learning.enabled is false)"
        out.learning_step = step
        out.code, out.message = code, message

    def _lattice(self, checker, learned, states=()):
        """Return the matrix a plan searches with: the learned one, or for orientation constraints tighter than
        its rows allow, the unit rows at a step set by the tightest tolerance the search keeps and the moves that
        keep the constrained axes at the task's `states` (start and goals) at the matrix's step
        (robot/constraints.py ConstrainedChecker.search_matrix)."""
        matrix_of = getattr(checker, "search_matrix", None)
        if matrix_of is None:
            return learned
        matrix = matrix_of(self.options.planner.joint_step, states)
        return learned if matrix is None else matrix

    def _constrained(self, request: PlanRequest, start: np.ndarray, checker):
        """Return the checker with the request's path constraints in its validity; Refused when the start or a
        joint goal violates them (MoveIt's START_STATE_ / GOAL_VIOLATES_PATH_CONSTRAINTS)."""
        constraints = path_constraints(self.robot, request.path_constraints, start)
        if not constraints:
            return checker
        checker = constrained(checker, constraints)
        why = checker.search_violation(start)
        if why:
            raise Refused(codes.START_STATE_VIOLATES_PATH_CONSTRAINTS, f"start violates the path constraints: {why}")
        for k, goal in enumerate(request.joint_goals):
            why = checker.search_violation(goal)
            if why:
                which = f"goal #{k + 1}" if len(request.joint_goals) > 1 else "goal"
                raise Refused(codes.GOAL_VIOLATES_PATH_CONSTRAINTS, f"{which} violates the path constraints: {why}")
        return checker

    @staticmethod
    def _task_key(request: PlanRequest) -> tuple:
        return (repr(tuple(request.path_constraints)),)

    def _recalled(self, request: PlanRequest, out: PlanOutcome, start, goals, targets, placements, checker,
                  limits: JointLimits) -> bool:
        """Answer a pose-goal task asked before from the plan memory (pipeline/plan_memory.py) and return True: the
        remembered path checked again in this request's world (every state and segment, its end within the pose's
        tolerances), its trajectory replay-checked (or the path timed again); False = plan it (nothing filled)."""
        mark = time.perf_counter()
        recall = self.plan_answers.recall(self._task_key(request), start, goals, checker, limits,
                                          self.options.trajectory)
        out.timings["plan_memory"] = time.perf_counter() - mark
        if recall is None:
            return False
        index, path = recall.goal_index, recall.path
        target = targets[index]
        position_error, orientation_error = pose_error(self.robot.frame_placement(path[-1], target.tool),
                                                       placements[index])
        options = self.ik_options(target)
        if position_error > options.position_tolerance or (
                options.orientation_tolerance < math.pi and orientation_error > options.orientation_tolerance):
            return False
        traj = recall.trajectory
        if traj is None:
            mark = time.perf_counter()
            try:
                traj = time_parameterize(path, limits, checker, self.options.trajectory,
                                         checked_segments=True)   # the recall checked every segment again
            except TrajectoryError:
                return False
            out.timings["trajectory"] = time.perf_counter() - mark
        out.path_points, out.path_cost, out.validity_checks = len(path), recall.cost, recall.checks
        out.goal_index, out.goal, out.pose_goal = index, path[-1], target
        out.position_error, out.orientation_error = position_error, orientation_error
        out.trajectory, out.answered_by = traj, "plan_memory"
        out.learning_step = self.store.learned.step
        out.roadmap_nodes, out.roadmap_edges = self.roadmap_size()
        out.code = codes.SUCCESS
        out.message = (f"planned {len(path)} points, trajectory {traj.duration:.3f} s, tool frame {target.tool!r} "
                       f"within {position_error:.4f} m / {orientation_error:.4f} rad of the pose "
                       f"({out.ik_solutions} IK solution{'s' if out.ik_solutions > 1 else ''} searched for), "
                       "answered from the plan memory (the path of this task asked before, checked again in this "
                       f"world{'' if recall.trajectory is not None else ', timed again'}; no search)")
        return True

    def _add_to_roadmap(self, result, out: PlanOutcome, code: int, message: str, checker=None) -> tuple[int, str]:
        """Add the answered path to the roadmap (journaled, after the answer with a writer); fill the roadmap's size.
        checker: the request's, whose motion checks the path passed (its stored edges are then known valid in that
        scene, Experience.note_valid)."""
        # (noted only where the checker's motion checks prove its motions free of obstacles)
        scene = scene_key(checker) if checker is not None and motion_checks_prove_contact_free(checker) else None
        if self.roadmap_writer is not None:
            try:
                self.roadmap_writer.submit(result, scene)
            except OSError as exc:
                self.log("error", f"roadmap journal write failed: {type(exc).__name__}: {exc}")
                out.roadmap_nodes, out.roadmap_edges = self.roadmap_size()
                return codes.ROADMAP_FILE_ERROR, (message + ", but the path could not be journaled for the roadmap "
                                                  f"{self.experience.store.path}: {exc}")
            out.roadmap_nodes, out.roadmap_edges = self.roadmap_size()
            return code, message + (f", roadmap {out.roadmap_nodes} nodes, {out.roadmap_edges} edges before this "
                                    "path (journaled, added after the answer)")
        try:
            added = self.experience.add(result, checker)
            out.roadmap_nodes, out.roadmap_edges = added.nodes, added.edges
            message += f", roadmap {added.nodes} nodes, {added.edges} edges"
        except Exception as exc:  # noqa: BLE001 - sqlite3 and OS errors: the path itself is fine and is sent
            self.log("error", f"roadmap write failed: {type(exc).__name__}: {exc}")
            out.roadmap_nodes, out.roadmap_edges = self.roadmap_size()
            code = codes.ROADMAP_FILE_ERROR
            message += f", but the path could not be added to the roadmap {self.experience.store.path}: {exc}"
        return code, message

    # -- inverse kinematics ------------------------------------------------------------------------------------------

    def ik_options(self, target: PoseTarget) -> IKOptions:
        tolerances = {}
        if target.position_tolerance is not None:
            tolerances["position_tolerance"] = target.position_tolerance
        if target.orientation_tolerance is not None:
            tolerances["orientation_tolerance"] = target.orientation_tolerance
        return replace(self.options.ik, **tolerances)

    def _solve_ik(self, job: JobLike, placement, target: PoseTarget, start, checker, deadline: float,
                  path_constraints=()):
        """Return (the distinct valid IK solutions of the pose, why there are none or "").

        A pose asked before is answered from the IK memory (pipeline/ik_memory.py): its remembered solutions checked
        again in this request's world (limits, collisions with the scene and attached bodies, path constraints, the
        pose error), or a full solve when they are not the answer a full solve could give now."""
        options = self.ik_options(target)
        seeds = []
        try:
            seeds.append(("current state", self.current_state(self.options.joint_state_max_age).q))
        except Refused:
            pass
        seeds.append(("start", start))
        with self._ik_lock:
            seeds += [(f"stored solution #{k + 1}", q) for k, q in enumerate(self._ik_memory.get(target.tool, []))]
        remaining = deadline - time.perf_counter()
        # Once the pose has a solution, more are sought for IK_SHARE of what is left of the request's budget: the
        # search gets the rest (pymoveit2 asks with 0.5 s by default).
        options = replace(options, timeout=max(1e-3, min(options.timeout, remaining)),
                          enough_after=max(1e-3, IK_SHARE * remaining))
        world = (checker.scene, repr(tuple(path_constraints)))   # what decides validity besides the robot
        recall = self.ik_answers.solve(IKSolver(self.robot, target.tool), placement, seeds, options,
                                       explain=checker.explain, scene=world,
                                       rng_factory=lambda: np.random.default_rng(0), stop=job.should_stop)
        found = recall.result
        reason = job.stop_reason()
        if reason:
            raise Refused(codes.PREEMPTED, f"canceled during inverse kinematics: {reason}; nothing learned")
        if not found.solutions:
            return [], f"no IK solution for tool frame {target.tool!r}: {found.describe_failure(options)}"
        with self._ik_lock:
            memory = self._ik_memory.setdefault(target.tool, [])
            for s in found.solutions:
                if not any(float(np.max(np.abs(s.q - q))) < options.distinct for q in memory):
                    memory.append(s.q)
            del memory[:-IK_MEMORY]
        return found.solutions, ""

    def solve_ik(self, target: PoseTarget, seed: np.ndarray | None, avoid_collisions: bool, timeout: float,
                 job: JobLike | None = None):
        """Return one IK solution [rad] of `target` (MoveIt's compute_ik), nearest the seed; Refused if none.

        seed [rad]: where the search starts (None: the current state, else home); avoid_collisions: refuse
        solutions in collision (else only the joint limits count).
        """
        job = job or Unstoppable()
        if target.tool not in self.links:
            raise Refused(codes.INVALID_LINK_NAME, f"link {target.tool!r} is not a link of robot "
                                                    f"{self.robot.name!r} (links: {', '.join(self.links)})")
        if seed is None:
            try:
                seed = self.current_state(self.options.joint_state_max_age).q
            except Refused:
                seed = np.clip(np.zeros(len(self.names)), self.robot.lower, self.robot.upper)
        _, checker = self.world.checker()
        placement = target.placement if target.frame is None else \
            self.robot.frame_placement(seed, target.frame) * target.placement
        options = replace(self.ik_options(target), max_solutions=1,
                          timeout=max(1e-3, timeout if timeout > 0 else self.options.ik.timeout))
        explain = checker.explain if avoid_collisions else self.robot.limit_violation
        found = IKSolver(self.robot, target.tool).solve(placement, [("seed", seed)], options, explain=explain,
                                                         rng=np.random.default_rng(0), stop=job.should_stop)
        if not found.solutions:
            raise Refused(codes.NO_IK_SOLUTION, f"no IK solution for link {target.tool!r}: "
                                                f"{found.describe_failure(options)}")
        return found.solutions[0].q
