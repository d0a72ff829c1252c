"""Planning time of the robot planner's unit matrix per starting epsilon and goal region, on the training sets.

The defaults of JointSpacePlanner (epsilon, connect_steps) are chosen with this sweep on
config/tasks/*_train.yaml, never on the evaluation sets the benchmark measures, with the benchmark's checker
(obstacle margin SAFE_MARGIN):

    .venv/bin/python scripts/planner_sweep.py --epsilons 3,4,5 --connect-steps inf
    .venv/bin/python scripts/planner_sweep.py --epsilons 4 --connect-steps 1,3,8,inf

Prints, per task set and setting, the summed planning time and each task's expansions and time; then the totals.
"""

from __future__ import annotations

import argparse
import itertools
import time

from aastar_ros.core import AAStarError
from aastar_ros.paths import config_dir
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.tasks import load_tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epsilons", default="4", help="comma-separated starting epsilons (default 4)")
    parser.add_argument("--connect-steps", default="inf", help="comma-separated goal regions in steps, inf = all")
    parser.add_argument("--suffix", default="_train", help="task-set file suffix (default _train)")
    parser.add_argument("--scenes", default="free,table,window,shelf")
    parser.add_argument("--max-expansions", type=int, default=40000)
    args = parser.parse_args()
    settings = list(itertools.product([float(e) for e in args.epsilons.split(",")],
                                      [float(c) for c in args.connect_steps.split(",")]))
    robot = RobotModel.manutec_r2()
    total = dict.fromkeys(settings, 0.0)
    for scene in args.scenes.split(","):
        path = config_dir() / "tasks" / f"{scene}{args.suffix}.yaml"
        checker = CollisionChecker(robot, load_tasks(path, robot).scene(), margin=SAFE_MARGIN)
        tasks = load_tasks(path, robot, checker).tasks
        for eps, steps in settings:
            options = PlannerOptions(epsilon=eps, connect_steps=steps, max_expansions=args.max_expansions)
            planner = JointSpacePlanner(robot, checker, options=options)
            cells, summed = [], 0.0
            for task in tasks:
                t0 = time.perf_counter()
                try:
                    result = planner.plan(task.start, task.goal)
                    cell = f"{result.expansions} exp {1e3 * (time.perf_counter() - t0):.0f} ms"
                except AAStarError as exc:
                    cell = f"failed ({type(exc).__name__})"
                summed += time.perf_counter() - t0
                cells.append(f"{task.name}: {cell}")
            total[(eps, steps)] += summed
            print(f"{path.name:18s} eps {eps:g} connect {steps:g}: {1e3 * summed:7.0f} ms | " + " | ".join(cells),
                  flush=True)
    print("total [ms]: " + ", ".join(f"eps {e:g} connect {c:g}: {1e3 * t:.0f}" for (e, c), t in total.items()))


if __name__ == "__main__":
    main()
