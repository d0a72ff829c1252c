"""Where a plan's time goes: Coal, and the rest (the search, the guide, the checker's own code).

Plans the task sets given (files, or folders written by `aastar tasks generate`; default the bundled measured
ones) with the robot planner's defaults and the unit matrix, the benchmark's checker (obstacle margin
SAFE_MARGIN), after one untimed warm-up plan per task (the scene's guide grid is built once, as the node does
when a scene is set). Each task is planned --repeat times; the medians per task are printed, then the sums per
task set:

    .venv/bin/python scripts/time_split.py
    .venv/bin/python scripts/time_split.py runs/report/tasks --backend native --repeat 3
    .venv/bin/python scripts/time_split.py config/tasks/shelf.yaml --backend python --repeat 5

Columns: the whole plan (shortcut included); inside Pinocchio/Coal (the checker's own clock around each
computeCollisions call, Python or compiled); outside Coal, per expansion. With --backend python the rest is split
further: the checker's Python around those calls (limit tests, motion sampling: the wall clock of is_state_valid /
is_motion_valid / is_segment_valid minus their Coal time), the workspace guide (forward kinematics of the tool
point, voxel lookup; its wavefront included when a plan builds it) and the search itself (lists, dicts, lattice
keys, heuristic); the timers add about a microsecond per call, which the search does not include. The compiled
backend has no Python inside a search to time: its rest is one column.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from aastar_ros.bench.run import bundled_task_files
from aastar_ros.core import AAStarError
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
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


def split_compiled(planner, task) -> dict:
    """Plan once with the compiled backend; return the seconds inside Coal and of the whole plan."""
    checker = planner.checker
    coal0 = checker.collision_time
    t0 = time.perf_counter()
    result = planner.plan(task.start, task.goal)
    total = time.perf_counter() - t0
    coal = checker.collision_time - coal0
    return {"total": total, "coal": coal, "rest": total - coal, "expansions": result.expansions}


def row(name: str, parts: dict, expansions: int, names) -> str:
    total = parts["total"]
    cells = [f"{1e3 * total:.1f}"] + [f"{1e3 * parts[p]:.1f} ({100 * parts[p] / total:.0f} %)" for p in names[1:]]
    outside = (total - parts["coal"]) / max(expansions, 1) * 1e6
    return f"| {name} | " + " | ".join(cells) + f" | {expansions} | {outside:.0f} |"


def task_files(paths) -> list[Path]:
    """Return the task-set files of the arguments (folders: their *.yaml, free-line sets left out)."""
    out = []
    for path in paths:
        if path.is_dir():
            folder = path / "tasks" if (path / "tasks").is_dir() else path
            out += sorted(p for p in folder.glob("*.yaml") if not p.stem.endswith("_free"))
        else:
            out.append(path)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task_sets", nargs="*", type=Path,
                        help="task-set files or workcell folders (default: the bundled measured sets)")
    parser.add_argument("--repeat", type=int, default=3, help="plans per task; medians are printed (default 3)")
    parser.add_argument("--backend", choices=("auto", "python", "native"), default="auto",
                        help="search and checks: compiled (native, auto when installed) or Python")
    args = parser.parse_args()
    robot = RobotModel.manutec_r2()
    compiled = CollisionChecker(robot, backend=args.backend).backend == "native"
    names = ("total", "coal", "rest") if compiled else PARTS
    heads = ["Coal [ms]", "outside Coal [ms]"] if compiled else \
        ["Coal [ms]", "checker's Python [ms]", "guide [ms]", "search [ms]"]
    print(f"backend: {'compiled' if compiled else 'Python'}")
    print("| task | total [ms] | " + " | ".join(heads) + " | expansions | µs outside Coal per expansion |")
    print("|---" * (len(heads) + 4) + "|")
    sums, per_task = {}, []
    for path in task_files(args.task_sets) or bundled_task_files():
        checker = CollisionChecker(robot, load_tasks(path, robot).scene(), margin=SAFE_MARGIN, backend=args.backend)
        planner = JointSpacePlanner(robot, checker, options=PlannerOptions(backend=args.backend))
        if not compiled:
            checks, guides = instrument(planner)
            once = lambda task: split(planner, checks, guides, task)  # noqa: E731
        else:
            once = lambda task: split_compiled(planner, task)  # noqa: E731
        scene_sum, scene_expansions = dict.fromkeys(names, 0.0), 0
        for task in load_tasks(path, robot, checker).tasks:
            try:
                once(task)   # warm-up: the guide grid and the lattice are built once
                runs = [once(task) for _ in range(args.repeat)]
            except AAStarError as exc:
                print(f"| {path.stem} {task.name} | {type(exc).__name__} | " + " | ".join("" for _ in heads) + " | | |")
                continue
            median = {p: statistics.median(r[p] for r in runs) for p in names}
            expansions = runs[0]["expansions"]
            print(row(f"{path.stem} {task.name}", median, expansions, names), flush=True)
            per_task.append((median["total"] - median["coal"]) / max(expansions, 1))
            for p in names:
                scene_sum[p] += median[p]
            scene_expansions += expansions
        sums[path.stem] = (scene_sum, scene_expansions)
    for name, (parts, expansions) in sums.items():
        print(row(f"**{name}** (sum)", parts, expansions, names))
    everything = {p: sum(parts[p] for parts, _ in sums.values()) for p in names}
    print(row("**all** (sum)", everything, sum(e for _, e in sums.values()), names))
    if per_task:
        print(f"median over tasks of µs outside Coal per expansion: {1e6 * statistics.median(per_task):.0f} "
              f"({len(per_task)} tasks)")


if __name__ == "__main__":
    main()
