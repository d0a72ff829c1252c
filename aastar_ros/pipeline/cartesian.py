"""One straight tool move (compute_cartesian_path) from its start to its timed trajectory, for every front end.

The request's waypoints are poses of a link; the robot layer (robot/cartesian.py) finds the longest valid prefix
of the interpolated path and its fraction; here the start is found (given, or the current joint state), the
constraints and the world applied, the prefix timed and checked as every plan's trajectory is, and the tool's
deviation from the line measured over the dense replay. The answer carries the fraction: a path that stops early
is a SUCCESS with a fraction below 1 (MoveIt's meaning); bad input is refused with a code naming the fault.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import pinocchio as pin

from ..robot.cartesian import CartesianError, CartesianOptions, CartesianPlanner
from ..robot.constraints import ConstraintsOnlyChecker
from ..robot.scene import Scene
from ..robot.trajectory import TrajectoryError, time_parameterize, verified_replay
from . import codes
from .cartesian_memory import CartesianMemory, move_key
from .codes import Refused
from .constraints import constrained, path_constraints
from .requests import PlanOutcome

#: Blend deviation [m] of a straight move's trajectory (robot-point bound through the lever arms): the corners of
#: the dense joint path are blended within this much of it, so the tool stays within it of the checked steps.
STRAIGHT_BLEND_M = 0.0005


@dataclass(frozen=True)
class CartesianRequest:
    """A straight tool move: `link` through `waypoints` (poses, in the planning frame or in robot link `frame`
    where it is at the start), from `start` (None: the current state, with `start_patch` on it).

    max_step [m], jump thresholds, avoid_collisions: as moveit_msgs/GetCartesianPath. path_constraints:
    pipeline.constraints requirements. velocity_scaling, acceleration_scaling: (0, 1], 0 = the node's defaults.
    scene_change: `change(scene) -> scene` for this request only (a start state's attached objects); may raise
    ValueError to refuse.
    """

    waypoints: tuple[pin.SE3, ...]
    link: str = ""
    frame: str | None = None
    max_step: float = 0.005
    jump_threshold: float = 0.0
    revolute_jump_threshold: float = 0.0
    prismatic_jump_threshold: float = 0.0
    avoid_collisions: bool = True
    path_constraints: tuple = ()
    start: np.ndarray | None = None
    start_patch: tuple[tuple[int, float], ...] = ()
    velocity_scaling: float = 0.0
    acceleration_scaling: float = 0.0
    scene_change: Callable[[Scene], Scene] | None = None


@dataclass
class CartesianOutcome(PlanOutcome):
    """A plan's outcome with the straight move's own figures.

    fraction: share of the interpolated steps in the answer (MoveIt's fraction); steps: the steps of the whole
    path; stop_reason: why it stops before the end ("" when complete); tool_deviation [m]: farthest the link gets
    from the line over the trajectory's dense replay; deviation_bound [m]: the bound the answer keeps.
    """

    fraction: float = 0.0
    steps: int = 0
    stop_reason: str = ""
    tool_deviation: float = 0.0
    deviation_bound: float = 0.0
    states: np.ndarray | None = field(default=None, repr=False)


def serve_cartesian(pipeline, build, job=None) -> CartesianOutcome:
    """Serve the CartesianRequest `build()` returns (which may raise Refused) on `pipeline`; never raise.

    Served as every plan is (`Pipeline.run_request`: counted in flight, refusals and failures answered with their
    code). job: accepted as `Pipeline.serve` takes it; a straight move is not stopped part-way.
    """
    return pipeline.run_request(build, lambda request, out, _started: _serve(pipeline, request, out),
                                outcome=CartesianOutcome, what="Cartesian path")


def _serve(pipeline, request: CartesianRequest, out: CartesianOutcome) -> None:
    robot = pipeline.robot
    timings = out.timings
    mark = time.perf_counter()
    link = request.link or pipeline.tool_frame
    if link not in pipeline.links:
        raise Refused(codes.INVALID_LINK_NAME, f"link {link!r} is not a link of robot {robot.name!r} "
                                               f"(links: {', '.join(pipeline.links)})")
    if not request.waypoints:
        raise Refused(codes.INVALID_REQUEST, "the waypoint list is empty: give at least one pose of the link")
    try:
        options = CartesianOptions(max_step=request.max_step, jump_threshold=request.jump_threshold,
                                   revolute_jump_threshold=request.revolute_jump_threshold,
                                   prismatic_jump_threshold=request.prismatic_jump_threshold,
                                   avoid_collisions=request.avoid_collisions)
    except CartesianError as exc:
        raise Refused(codes.INVALID_REQUEST, str(exc)) from None
    limits = pipeline.limits(request.velocity_scaling, request.acceleration_scaling)
    start = pipeline.start_of(request, out)
    world, checker = pipeline.world.checker()
    if request.scene_change is not None:
        try:
            checker = world.checker.with_scene(request.scene_change(world.scene))
        except ValueError as exc:
            raise Refused(codes.INVALID_REQUEST, f"the request's scene change: {exc}") from None
    scene = checker.scene   # the world the answer is found in (obstacles and attached bodies), for the memory
    constraints = path_constraints(robot, request.path_constraints, start)
    if request.avoid_collisions:
        why = checker.explain(start)
        if why:
            raise Refused(codes.START_STATE_IN_COLLISION, f"start is not a valid state: {why}")
        checker = constrained(checker, constraints)
    else:
        checker = ConstraintsOnlyChecker(checker, constraints)
    if constraints:
        why = checker.search_violation(start)
        if why:
            raise Refused(codes.START_STATE_VIOLATES_PATH_CONSTRAINTS, f"start violates the path constraints: {why}")
    if request.frame is not None and request.frame not in pipeline.links:
        raise Refused(codes.FRAME_TRANSFORM_FAILURE, f"frame {request.frame!r} is neither the planning frame nor a "
                                                     f"link of robot {robot.name!r}")
    frame = pin.SE3.Identity() if request.frame is None else robot.frame_placement(start, request.frame)
    waypoints = [frame * w for w in request.waypoints]
    timings["start"] = time.perf_counter() - mark

    mark = time.perf_counter()
    planner = _planner(robot, link)
    # Narrow blends of a fixed width, and the path's own corners (no corner cutting, no time shortcuts, whatever
    # the node's trajectory parameters say for planned paths): the motion stays on the line.
    trajectory_options = replace(pipeline.options.trajectory, max_deviation_m=STRAIGHT_BLEND_M,
                                 clearance_blends=False, smooth_rounds=0, time_shortcuts=0)
    # A move asked before: its remembered answer, checked again in this world (pipeline/cartesian_memory.py).
    memory = _memory(pipeline)
    key = move_key(link, options, request.path_constraints, None)
    recall = memory.recall(key, planner, start, waypoints, options, checker, scene, limits, trajectory_options)
    if recall.how == "remembered":
        path = recall.path
    else:
        try:
            path = planner.plan(start, waypoints, options, checker)
        except CartesianError as exc:
            raise Refused(codes.INVALID_REQUEST, str(exc)) from None
    timings["cartesian"] = time.perf_counter() - mark
    out.fraction, out.steps, out.stop_reason = path.fraction, path.steps, path.reason
    out.states = path.states
    out.path_points = len(path.states)

    mark = time.perf_counter()
    corners = recall.corners
    if corners is None:
        corners = planner.thin(path, options, checker if request.avoid_collisions or constraints else None)
    traj = recall.trajectory   # a remembered trajectory has passed its replay check in this world
    if traj is None:
        try:
            traj = time_parameterize(corners, limits, checker, trajectory_options)
        except TrajectoryError as exc:
            raise Refused(codes.PLANNING_FAILED, f"Cartesian path of fraction {path.fraction:.3f} found but its "
                                                 f"trajectory is refused: {exc}") from None
        # The tool's deviation from the line, measured where the replay check looks (and the bound it must keep:
        # each step's joint segment within `deviation` of the line, the blends within STRAIGHT_BLEND_M of the
        # steps, the steps within the IK tolerance of their poses).
        dense = verified_replay(traj, checker, trajectory_options).positions
        out.tool_deviation = planner.deviation(dense, path.line)
    else:
        out.tool_deviation = recall.tool_deviation
    out.deviation_bound = options.deviation + STRAIGHT_BLEND_M + options.position_tolerance
    timings["trajectory"] = time.perf_counter() - mark
    if out.tool_deviation > out.deviation_bound:
        raise Refused(codes.PLANNING_FAILED, f"the trajectory leaves the line by {out.tool_deviation:.4f} m, more "
                                             f"than its bound {out.deviation_bound:.4f} m")
    if recall.how != "remembered" or recall.trajectory is None:
        memory.remember(key, start, waypoints, path, corners, scene, traj, limits, trajectory_options,
                        out.tool_deviation)
    out.trajectory = traj
    out.code = codes.SUCCESS
    out.message = (f"Cartesian path of {link!r}: fraction {path.fraction:.4f} ({len(path.states) - 1} of "
                   f"{path.steps} steps at {options.max_step:g} m), trajectory {traj.duration:.3f} s, tool within "
                   f"{out.tool_deviation * 1e3:.3f} mm of the line (bound {out.deviation_bound * 1e3:.3f} mm)")
    if path.reason:
        out.message += f"; stops at {path.reason}"
    if recall.how == "remembered":
        out.message += "; the path remembered from the same move asked before, checked again in this world" + \
            (" with its trajectory" if recall.trajectory is not None else "")


_PLANNERS = threading.local()
#: Planners kept per thread (robot and link) before the thread's table is emptied.
_PLANNERS_KEPT = 16


def _planner(robot, link: str) -> CartesianPlanner:
    """Return this thread's CartesianPlanner of `link` on `robot` (its Pinocchio data is the thread's own), made
    on first use rather than per request (a planner's set-up, the robot's links and a Pinocchio data, is about a
    tenth of a 0.3 m line's steps)."""
    table = getattr(_PLANNERS, "table", None)
    if table is None:
        table = _PLANNERS.table = {}
    planner = table.get((id(robot), link))
    if planner is None or planner.robot is not robot:
        if len(table) >= _PLANNERS_KEPT:
            table.clear()
        planner = table[(id(robot), link)] = CartesianPlanner(robot, link)
    return planner


_MEMORY_LOCK = threading.Lock()


def _memory(pipeline) -> CartesianMemory:
    """Return the pipeline's straight-move memory (made on first use)."""
    memory = getattr(pipeline, "straight_answers", None)
    if memory is None:
        with _MEMORY_LOCK:
            memory = getattr(pipeline, "straight_answers", None)
            if memory is None:
                memory = pipeline.straight_answers = CartesianMemory()
    return memory
