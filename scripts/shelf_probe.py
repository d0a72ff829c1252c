"""Random compartment-to-compartment tasks on the bundled shelf: AA* settings against OMPL RRTConnect.

A probe beyond the bundled task sets: seeded random valid configurations whose tool point lies inside the low or
the high compartment, paired low -> high, high -> low and within one compartment; every planner gets the same
tasks and the benchmark's checker (margin SAFE_MARGIN). Prints one Markdown row per planner: expansions (or
OMPL vertices) and planning time per task, tasks solved, summed and median time.

    .venv/bin/python scripts/shelf_probe.py --settings 3:0.2,5:0.4,3:0.4,5:0.2 --tasks 12
    .venv/bin/python scripts/shelf_probe.py --settings 3:0.2:0,3:0.2:100:0,3:0.2:100:500,3:0.2:100:1000

--settings lists epsilon:guide_lever[:slice[:after]] settings of the AA* unit matrix (JointSpacePlanner defaults
otherwise); slice is the bidirectional turn in expansions (0 = the forward search alone), after the forward
search's expansions before the search from the goal starts.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from aastar_ros.core import AAStarError
from aastar_ros.paths import config_dir
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.guide import GuideOptions
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import load_scene

# Compartments of config/scenes/shelf.yaml, tool point inside with 4 cm to spare [m]: x, |y|, z ranges.
COMPARTMENTS = {"low": ((0.8, 1.2), 0.42, (0.46, 0.80)), "high": ((0.8, 1.2), 0.42, (0.90, 1.24))}


def compartment(robot, q) -> str | None:
    """Return the compartment the tool point of `q` lies in, or None."""
    x, y, z = robot.frame_position(q, "load_point")
    for name, ((x0, x1), half_y, (z0, z1)) in COMPARTMENTS.items():
        if x0 < x < x1 and abs(y) < half_y and z0 < z < z1:
            return name
    return None


def random_tasks(robot, checker, count: int, seed: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Return `count` (name, start, goal) tasks: every other one low -> high, then high -> low, every fourth
    within one compartment."""
    rng = np.random.default_rng(seed)
    pool: dict[str, list] = {name: [] for name in COMPARTMENTS}
    while min(len(v) for v in pool.values()) < count:
        q = rng.uniform(robot.lower, robot.upper)
        where = compartment(robot, q)
        if where and len(pool[where]) < count and checker.is_state_valid(q):
            pool[where].append(q)
    tasks = []
    for i in range(count):
        a, b = ("low", "high") if i % 2 == 0 else ("high", "low")
        if i % 4 == 3:
            a = b = "low" if i % 8 == 3 else "high"
        tasks.append((f"{a}_{b}_{i}", pool[a][i], pool[b][(i + 5) % count]))
    return tasks


def row(label: str, cells: list[tuple[bool, int, float]]) -> str:
    """Return a Markdown row: per task 'count, ms' (or 'fail, ms'), then solved, summed and median time."""
    times = [t for _, _, t in cells]
    text = [f"{n if ok else 'fail'}, {1e3 * t:.0f}" for ok, n, t in cells]
    solved = sum(ok for ok, _, _ in cells)
    return (f"| {label} | " + " | ".join(text) + f" | {solved}/{len(cells)} | {sum(times):.1f} | "
            f"{1e3 * statistics.median(times):.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", default="3:0.2:0,3:0.2:100:1000",
                        help="comma-separated epsilon:guide_lever[:bidirectional slice (0 = forward only)[:after]]")
    parser.add_argument("--tasks", type=int, default=12, help="random tasks (default 12)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the random tasks (default 2026)")
    parser.add_argument("--max-expansions", type=int, default=40000, help="AA* expansion budget (default 40000)")
    parser.add_argument("--rrt-budget", type=float, default=30.0, help="RRTConnect budget [s] (default 30)")
    args = parser.parse_args()

    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, load_scene(config_dir() / "scenes" / "shelf.yaml"), margin=SAFE_MARGIN)
    tasks = random_tasks(robot, checker, args.tasks, args.seed)
    print("| planner | " + " | ".join(name for name, _, _ in tasks) + " | solved | summed [s] | median [ms] |")
    print("|---" * (len(tasks) + 4) + "|")
    for setting in args.settings.split(","):
        fields = setting.split(":")
        eps, lever = float(fields[0]), float(fields[1])
        turn = int(fields[2]) if len(fields) > 2 else PlannerOptions().bidirectional_slice
        after = int(fields[3]) if len(fields) > 3 else PlannerOptions().bidirectional_after
        planner = JointSpacePlanner(robot, checker, options=PlannerOptions(
            epsilon=eps, guide_options=GuideOptions(lever=lever), max_expansions=args.max_expansions,
            bidirectional=turn > 0, bidirectional_slice=max(turn, 1), bidirectional_after=after))
        cells = []
        for _, start, goal in tasks:
            t0 = time.perf_counter()
            try:
                cells.append((True, planner.plan(start, goal).expansions, time.perf_counter() - t0))
            except AAStarError:
                cells.append((False, 0, time.perf_counter() - t0))
        way = f"both directions, turns of {turn} after {after}" if turn > 0 else "forward only"
        print(row(f"AA* unit, ε {eps:g}, lever {lever:g}, {way}", cells), flush=True)

    from aastar_ros.bench.ompl_planners import OmplJointPlanner, OmplOptions, seed_ompl

    seed_ompl(1)
    ompl = OmplJointPlanner(checker)
    cells = []
    for _, start, goal in tasks:
        t0 = time.perf_counter()
        result = ompl.plan(start, goal, OmplOptions(planner="rrtconnect", time_limit_s=args.rrt_budget,
                                                   simplify_time_s=0.0))
        cells.append((result.success, result.vertices, time.perf_counter() - t0))
    print(row("OMPL RRTConnect", cells), flush=True)


if __name__ == "__main__":
    main()
