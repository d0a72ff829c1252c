"""``aastar trajbench --cycle``: trajectory durations against the usual MoveIt pipeline's, per workcell kind.

The anchor, built in the project: RRTConnect on the same compiled checks (OMPL, bench/ompl_planners.py) five times
per task, OMPL's PathSimplifier on each path, the shortest simplified path (joint-space length), then a
time-optimal parameterisation within the same limits (toppra on a spline through its waypoints,
bench/toppra_baseline.py, limits as given: no headroom). As MoveIt's pipeline does, the anchor's spline is not
re-checked, so the anchor is optimistic; every trajectory of the project's step is re-checked (trajectory_bench
.recheck). Per task the ratio duration / anchor duration; per kind its median and the worst task.
"""

from __future__ import annotations

import time

import numpy as np

#: RRTConnect runs per task; the shortest simplified path is the anchor's.
ANCHOR_RUNS = 5


def anchor_duration(planner, start, goal, limits, runs: int = ANCHOR_RUNS, time_limit_s: float = 5.0):
    """Return (duration [s] of toppra's time-optimal spline through the shortest of `runs` simplified
    RRTConnect paths, its length [rad], solved runs, that simplified path), or (None, None, 0, None) when no run
    solved the task."""
    from .ompl_planners import OmplOptions
    from .toppra_baseline import _toppra_trajectory, corners

    best = None
    solved = 0
    for _ in range(runs):
        res = planner.plan(start, goal, OmplOptions(planner="rrtconnect", time_limit_s=time_limit_s,
                                                    simplify_time_s=1.0))
        if not res.success:
            continue
        solved += 1
        length = float(np.sum(np.linalg.norm(np.diff(res.simplified, axis=0), axis=1)))
        if best is None or length < best[0]:
            best = (length, res.simplified)
    if best is None:
        return None, None, 0, None
    waypoints = corners(best[1])
    if len(waypoints) < 2:
        return 0.0, best[0], solved, best[1]
    timed, times = _toppra_trajectory(waypoints, limits, 1.0)
    if timed is None:
        return None, best[0], solved, best[1]
    return float(timed.duration), best[0], solved, best[1]


#: Label suffix of a step's records on the anchor's own path (run_cycle's on_anchor_path).
ON_ANCHOR_PATH = " on the anchor's path"


def run_cycle(sets, impls, timeout: float, log=print, seed: int = 1, costs=("radians",),
              on_anchor_path: bool = False) -> list[dict]:
    """Plan every task of `sets` [(name, scene, tasks)] with the robot planner (the node's defaults), time its
    path with each implementation and re-check it, then compute the anchor; tasks interleaved, one run.

    costs: the planner's move costs compared, "radians" (the unit matrix, the default) and/or "time"
    (robot/time_costs.py); each is planned, and labels get " time costs" for the latter.
    on_anchor_path: each implementation also times the anchor's own simplified path (label + ON_ANCHOR_PATH,
    every replayed state checked: OMPL's smoothing made some of its segments), which tells the path's share of a
    ratio from the timing's."""
    from .. import paths
    from ..core import AAStarError
    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.model import RobotModel
    from ..robot.planner import JointSpacePlanner, PlannerOptions
    from ..robot.trajectory import TrajectoryError, load_joint_limits
    from .ompl_planners import OmplJointPlanner, seed_ompl
    from .trajectory_bench import (NODE_ACCELERATION_SCALING, NODE_MOTION_CHECK_STEP, NODE_VELOCITY_SCALING,
                                   recheck)

    try:
        seed_ompl(seed)
    except RuntimeError as exc:   # a generator existed already: the runs are still RRTConnect's, unseeded
        log(f"  OMPL seed not set: {exc}")
    robot = RobotModel.manutec_r2()
    limits = load_joint_limits(paths.config_dir() / "joint_limits.yaml", robot.joint_names, robot.lower,
                               robot.upper, robot.velocity).scaled(NODE_VELOCITY_SCALING, NODE_ACCELERATION_SCALING)
    records = []
    for name, scene, tasks in sets:
        checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=NODE_MOTION_CHECK_STEP)
        oracle = CollisionChecker(robot, scene)
        from ..robot.time_costs import time_cost_matrix

        planners = {kind: JointSpacePlanner(robot, checker, None if kind == "radians" else
                                            time_cost_matrix(robot, PlannerOptions().joint_step, limits.velocity),
                                            options=PlannerOptions(timeout=timeout)) for kind in costs}
        ompl = OmplJointPlanner(checker)
        for task in tasks:
            found = {}
            for kind, planner in planners.items():
                try:
                    found[kind] = planner.plan(task.start, task.goal).final_path
                except AAStarError as exc:
                    log(f"  {name}/{task.name}: not planned with {kind} costs ({type(exc).__name__}), left out")
            if len(found) < len(planners):
                continue
            t0 = time.perf_counter()
            duration, length, solved, anchor_path = anchor_duration(ompl, np.asarray(task.start),
                                                                    np.asarray(task.goal), limits)
            anchor = {"set": name, "task": task.name, "impl": "anchor", "duration": duration, "length": length,
                      "solved": solved, "time": time.perf_counter() - t0}
            records.append(anchor)
            runs = [(impl.label + ("" if kind == "radians" else " time costs"), path, impl, True)
                    for kind, path in found.items() for impl in impls]
            if on_anchor_path and anchor_path is not None:
                runs += [(impl.label + ON_ANCHOR_PATH, anchor_path, impl, False) for impl in impls]
            for label, path, impl, planned in runs:
                rec = {"set": name, "task": task.name, "impl": label,
                       "length": float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))}
                t0 = time.perf_counter()
                try:
                    traj = impl.step(path, limits, checker) if planned else impl.step(path, limits, checker,
                                                                                      checked_segments=False)
                except TrajectoryError as exc:
                    rec.update(time=time.perf_counter() - t0, refused=str(exc))
                else:
                    rec.update(time=time.perf_counter() - t0, duration=traj.duration, attempts=traj.attempts,
                               recheck=recheck(traj, path[0], path[-1], limits, oracle))
                records.append(rec)
        log(f"  {name}: {len(tasks)} tasks")
    return records


def cycle_table(records: list[dict], impls: list[str], group=lambda name: name) -> str:
    """Return the cycle-time table: per kind and step, trajectory duration / anchor duration (median, worst task),
    duration medians, re-check failures and refusals."""
    anchors = {(r["set"], r["task"]): r for r in records if r["impl"] == "anchor"}
    kinds = list(dict.fromkeys(group(r["set"]) for r in records))
    out = ["| workcells | step | tasks | anchor duration median [s] | duration median [s] | duration / anchor, "
           "median | worst task | re-check failures | refused |", "|---|---|---|---|---|---|---|---|---|"]
    for kind in kinds + (["all"] if len(kinds) > 1 else []):
        for label in impls:
            mine = [r for r in records if r["impl"] == label and (kind == "all" or group(r["set"]) == kind)]
            paired = [(r, anchors.get((r["set"], r["task"]))) for r in mine]
            paired = [(r, a) for r, a in paired if a is not None and a["duration"] and "duration" in r]
            ratios = np.array([r["duration"] / a["duration"] for r, a in paired])
            fails = sum(1 for r in mine if r.get("recheck"))
            refused = sum(1 for r in mine if "refused" in r)
            if not len(ratios):
                continue
            out.append(f"| {kind} | {label} | {len(paired)} | "
                       f"{np.median([a['duration'] for _, a in paired]):.2f} | "
                       f"{np.median([r['duration'] for r, _ in paired]):.2f} | {np.median(ratios):.3f} | "
                       f"{ratios.max():.3f} | {fails} | {refused} |")
    missing = sum(1 for a in anchors.values() if not a["duration"])
    if missing:
        out.append(f"\n{missing} tasks without an anchor (no RRTConnect run solved them, or toppra failed): left out")
    return "\n".join(out)
