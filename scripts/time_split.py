"""Where a plan's time goes: Coal, the checker's own Python, the workspace guide and the search loop.

Plans every bundled measured task (or the task sets given) with the robot planner's defaults and the unit
matrix, the benchmark's checker (obstacle margin SAFE_MARGIN), after one untimed warm-up plan per task. Each
task is planned --repeat times; the medians per task are printed, then the sums per task set:

    .venv/bin/python scripts/time_split.py
    .venv/bin/python scripts/time_split.py config/tasks/shelf.yaml --repeat 5

Columns: the whole plan (shortcut included); inside Pinocchio/Coal (the checker's own clock around each
computeCollisions call); the checker's Python around those calls (limit tests, motion sampling: the wall clock
of is_state_valid / is_motion_valid / is_segment_valid minus their Coal time); the workspace guide (forward
kinematics of the tool point, voxel lookup; its grid and wavefront included when a plan builds them); and the
rest, which is the search itself (lists, dicts, lattice keys, heuristic). The timers around the checker and the
guide add about a microsecond per call, which the rest does not include.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from aastar_ros.bench.run import bundled_task_files
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.tasks import load_tasks

PARTS = ("total", "coal", "checker", "guide", "search")


class Clock:
    """Wall-clock seconds spent inside wrapped callables; a call inside another one is not counted twice (the
    checker's segment check calls its state check)."""

    def __init__(self):
        self.seconds = 0.0
        self.depth = 0

    def wrap(self, fn):
        def timed(*args):
            self.depth += 1
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                self.depth -= 1
                if self.depth == 0:
                    self.seconds += time.perf_counter() - t0
        return timed


def instrument(planner: JointSpacePlanner) -> tuple[Clock, Clock]:
    """Time the planner's checker calls and its guides (instance attributes: nothing else sees the timers)."""
    checks, guides = Clock(), Clock()
    checker = planner.checker
    for name in ("is_state_valid", "is_motion_valid", "is_segment_valid"):
        setattr(checker, name, checks.wrap(getattr(checker, name)))
    make_guide = guides.wrap(planner.guide)   # its wavefront towards the goal is part of the guide's time

    def timed_guide(goal, opts=None):
        return guides.wrap(make_guide(goal, opts))

    planner.guide = timed_guide
    return checks, guides


def split(planner, checks: Clock, guides: Clock, task) -> dict:
    """Plan once; return the seconds of each part and the expansions."""
    checker = planner.checker
    coal0, checks0, guides0 = checker.collision_time, checks.seconds, guides.seconds
    t0 = time.perf_counter()
    result = planner.plan(task.start, task.goal)
    total = time.perf_counter() - t0
    coal = checker.collision_time - coal0
    in_checker = checks.seconds - checks0
    guide = guides.seconds - guides0
    return {"total": total, "coal": coal, "checker": in_checker - coal, "guide": guide,
            "search": total - in_checker - guide, "expansions": result.expansions}


def row(name: str, parts: dict, expansions: int) -> str:
    total = parts["total"]
    cells = [f"{1e3 * total:.1f}"] + [f"{1e3 * parts[p]:.1f} ({100 * parts[p] / total:.0f} %)" for p in PARTS[1:]]
    outside = (total - parts["coal"]) / max(expansions, 1) * 1e6
    return f"| {name} | " + " | ".join(cells) + f" | {expansions} | {outside:.0f} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task_sets", nargs="*", type=Path, help="task-set files (default: the bundled measured ones)")
    parser.add_argument("--repeat", type=int, default=3, help="plans per task; medians are printed (default 3)")
    args = parser.parse_args()
    robot = RobotModel.manutec_r2()
    print("| task | total [ms] | Coal [ms] | checker's Python [ms] | guide [ms] | search [ms] | expansions "
          "| µs outside Coal per expansion |")
    print("|---|---|---|---|---|---|---|---|")
    sums = {}
    for path in args.task_sets or bundled_task_files():
        checker = CollisionChecker(robot, load_tasks(path, robot).scene(), margin=SAFE_MARGIN)
        planner = JointSpacePlanner(robot, checker)
        checks, guides = instrument(planner)
        scene_sum, scene_expansions = dict.fromkeys(PARTS, 0.0), 0
        for task in load_tasks(path, robot, checker).tasks:
            split(planner, checks, guides, task)   # warm-up: the guide grid and the lattice are built once
            runs = [split(planner, checks, guides, task) for _ in range(args.repeat)]
            median = {p: statistics.median(r[p] for r in runs) for p in PARTS}
            expansions = runs[0]["expansions"]
            print(row(f"{path.stem} {task.name}", median, expansions), flush=True)
            for p in PARTS:
                scene_sum[p] += median[p]
            scene_expansions += expansions
        sums[path.stem] = (scene_sum, scene_expansions)
    for name, (parts, expansions) in sums.items():
        print(row(f"**{name}** (sum)", parts, expansions))
    everything = {p: sum(parts[p] for parts, _ in sums.values()) for p in PARTS}
    print(row("**all** (sum)", everything, sum(e for _, e in sums.values())))


if __name__ == "__main__":
    main()
