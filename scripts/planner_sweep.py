"""Planning time of the robot planner's unit matrix per epsilon, goal region and guide turns, on the training sets.

The defaults of JointSpacePlanner (epsilon, connect_steps, guide_turns, the guide's options, the bidirectional
turn) are chosen with this sweep on
config/tasks/*_train.yaml, never on the evaluation sets the benchmark measures, with the benchmark's checker
(obstacle margin SAFE_MARGIN):

    .venv/bin/python scripts/planner_sweep.py --epsilons 3,4,5 --connect-steps inf
    .venv/bin/python scripts/planner_sweep.py --epsilons 4 --connect-steps 1,3,8,inf
    .venv/bin/python scripts/planner_sweep.py --epsilons 5 --guide-turns 1,2,4,9
    .venv/bin/python scripts/planner_sweep.py --augmented --epsilons 5 --guide-turns 1,2,4
    .venv/bin/python scripts/planner_sweep.py --augmented --epsilons 5 --guide-turns 2 --levers 0.2,0.4,0.8
    .venv/bin/python scripts/planner_sweep.py --augmented --epsilons 3 --guide-turns 2 --levers 0.2 --slices 0,100 \
        --afters 0,500,1000,2000
    .venv/bin/python scripts/planner_sweep.py --augmented --epsilons 3 --guide-turns 2 --levers 0.2 --slices 100 \
        --afters 1000 --long-rows 1,3,5,3+5 --scenes table,window,shelf

--augmented plans the benchmark's training sets instead of the files alone: each file's tasks plus 3 jittered
copies of each (aastar bench's defaults, seed 1), the sets the benchmark learns on.

Generated workcells (the way every default is to be re-chosen, issue 13): --seeds A-B plans the workcells of
tune seeds (aastar_ros/bench/seeds.py TUNE_SEEDS; report seeds are refused, so no default is ever chosen on the
workcells the published figures come from), generated into --workcells (or reused from it); --workcells DIR
alone plans a folder written by ``aastar tasks generate`` (its seeds must be tune seeds too). OMPL RRTConnect
plans each task right after each setting (interleaved, same checker), and the totals add, per setting, the
median and 90th percentile of the time ratio AA* / RRTConnect per workcell type:

    .venv/bin/python -m aastar_ros.cli tasks generate --seed 1000 --count 24 --out runs/tune
    .venv/bin/python scripts/planner_sweep.py --workcells runs/tune --epsilons 2,3,5 --guide-turns 2 --levers 0.2
    .venv/bin/python scripts/planner_sweep.py --seeds 1000-1023 --workcells runs/tune --afters 0,200,1000
    .venv/bin/python scripts/planner_sweep.py --workcells runs/tune --joint-steps 0.1,0.15 --guides on,off

--long-rows plans with fixed matrices of the unit rows plus copies of them scaled by each factor ("1" = the unit
matrix alone, "3+5" = the 12 unit rows, 12 rows 3x as long and 12 rows 5x as long, costs scaled alike): what
longer rows give before any learning chooses among them.

Prints, per task set and setting, the summed planning time and expansions and each task's expansions and time;
then the totals.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from aastar_ros.core import AAStarError, AdaptiveMatrix
from aastar_ros.paths import config_dir
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.guide import GuideOptions
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.tasks import load_tasks


def generated_files(args) -> list[Path]:
    """Return the task files of --seeds / --workcells; exit with a message for any seed that is not a tune seed."""
    from aastar_ros.bench.seeds import SeedRangeError, parse_seeds, require_tune_seeds
    from aastar_ros.bench.workcells import ensure_workcells, task_files

    try:
        if args.seeds:
            seeds = parse_seeds(args.seeds)
            require_tune_seeds(seeds, "tuning")
            return ensure_workcells(seeds, Path(args.workcells or "runs/workcells_tune"), jobs=args.jobs)
        files = task_files(Path(args.workcells))
        if not files:
            raise SeedRangeError(f"no task files in {args.workcells}")
        seeds = []
        for path in files:
            taskset = load_tasks(path)
            if taskset.seed is None:
                raise SeedRangeError(f"{path} is not a generated workcell (no workcell seed): tune on generated "
                                     f"workcells of tune seeds")
            seeds.append(taskset.seed)
        require_tune_seeds(seeds, "tuning")
        return files
    except SeedRangeError as exc:
        sys.exit(f"planner_sweep.py: {exc}")


def task_sets(robot, args):
    """Yield (label, file, checker, tasks) per task set: generated workcells, the training files, or the
    benchmark's training sets."""
    if args.seeds or args.workcells:
        for path in generated_files(args):
            taskset = load_tasks(path, robot)
            checker = CollisionChecker(robot, taskset.scene(), margin=SAFE_MARGIN)
            yield taskset.kind, path, checker, load_tasks(path, robot, checker).tasks
        return
    scenes = args.scenes.split(",")
    if args.augmented:
        from aastar_ros.bench.run import BenchOptions, SceneBench, bundled_task_files

        rng = np.random.default_rng(BenchOptions().seed)   # consumed in the benchmark's order of the files
        for measured in bundled_task_files():
            bench = SceneBench(measured, robot, BenchOptions(), rng)
            if bench.scene in scenes:
                yield bench.scene, measured.with_name(measured.stem + "_train.yaml"), bench.checker, bench.train
        return
    for scene in scenes:
        path = config_dir() / "tasks" / f"{scene}{args.suffix}.yaml"
        checker = CollisionChecker(robot, load_tasks(path, robot).scene(), margin=SAFE_MARGIN)
        yield scene, path, checker, load_tasks(path, robot, checker).tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epsilons", default="4", help="comma-separated starting epsilons (default 4)")
    parser.add_argument("--connect-steps", default="inf", help="comma-separated goal regions in steps, inf = all")
    parser.add_argument("--guide-turns", default="1", help="comma-separated guided pops per anchor pop (default 1)")
    parser.add_argument("--levers", default="0.4", help="comma-separated guide levers [m/rad] (GuideOptions.lever)")
    parser.add_argument("--clearances", default="0.05",
                        help="comma-separated guide clearances [m] (GuideOptions.clearance)")
    parser.add_argument("--voxels", default="0.08", help="comma-separated guide voxel edges [m] (GuideOptions.voxel)")
    parser.add_argument("--slices", default="100",
                        help="comma-separated bidirectional turns [expansions] (0 = forward search only)")
    parser.add_argument("--afters", default="0",
                        help="comma-separated forward expansions before the search from the goal starts")
    parser.add_argument("--long-rows", default="1",
                        help="comma-separated row-length sets: '+'-joined factors of copies of the unit rows "
                             "(1 = the unit matrix alone)")
    parser.add_argument("--joint-steps", default=str(PlannerOptions().joint_step),
                        help="comma-separated unit-matrix steps [rad] (the resolution; default the planner's)")
    parser.add_argument("--guides", default="on", help="workspace guide: 'on', 'off' or 'on,off' (default on)")
    parser.add_argument("--suffix", default="_train", help="task-set file suffix (default _train)")
    parser.add_argument("--scenes", default="free,table,window,shelf")
    parser.add_argument("--max-expansions", type=int, default=40000)
    parser.add_argument("--augmented", action="store_true",
                        help="the benchmark's training sets: the files plus their jittered copies (seed 1)")
    parser.add_argument("--seeds", help="generated workcells of these tune seeds ('A-B'); report seeds are refused")
    parser.add_argument("--workcells", help="folder of generated workcells (written with --seeds, or read alone)")
    parser.add_argument("--jobs", type=int, default=2, help="workcells generated at a time (default 2)")
    parser.add_argument("--no-rrtconnect", action="store_true",
                        help="with generated workcells: do not time RRTConnect beside each setting")
    parser.add_argument("--rrtconnect-budget", type=float, default=30.0, help="RRTConnect's budget [s] (default 30)")
    args = parser.parse_args()
    generated = bool(args.seeds or args.workcells)
    ompl = None
    if generated and not args.no_rrtconnect:
        from aastar_ros.bench.ompl_planners import OmplOptions, seed_ompl

        seed_ompl(1)
        ompl = OmplOptions("rrtconnect", time_limit_s=args.rrtconnect_budget, simplify_time_s=0.0)
    ratios = {}   # (setting, workcell type) -> AA* time / RRTConnect time per task
    check_ratios = {}   # the same for state checks (Coal calls): the machine's speed does not enter them
    def numbers(text, kind=float):
        return [kind(v) for v in text.split(",")]

    settings = list(itertools.product(numbers(args.epsilons), numbers(args.connect_steps),
                                      numbers(args.guide_turns, int), numbers(args.levers),
                                      numbers(args.clearances), numbers(args.voxels),
                                      numbers(args.slices, int), numbers(args.afters, int),
                                      args.long_rows.split(","), numbers(args.joint_steps),
                                      [g.strip() == "on" for g in args.guides.split(",")]))
    robot = RobotModel.manutec_r2()
    total = dict.fromkeys(settings, 0.0)
    total_expansions = dict.fromkeys(settings, 0)
    for scene, path, checker, tasks in task_sets(robot, args):
        # Untimed warm-up: the scene's guide grid and the unit matrix's lattice are built once and kept, which
        # would otherwise be charged to the first setting.
        warm = JointSpacePlanner(robot, checker)
        warm.guide(tasks[0].goal)
        warm.plan(tasks[0].start, tasks[0].goal)
        rrt_planner = None
        if ompl is not None:
            from aastar_ros.bench.ompl_planners import OmplJointPlanner

            rrt_planner = OmplJointPlanner(checker)
        for setting in settings:
            eps, steps, turns, lever, clearance, voxel, turn, after, rows, step, guide = setting
            options = PlannerOptions(epsilon=eps, connect_steps=steps, guide_turns=turns, joint_step=step, guide=guide,
                                     guide_options=GuideOptions(voxel=voxel, clearance=clearance, lever=lever),
                                     bidirectional=turn > 0, bidirectional_slice=max(turn, 1),
                                     bidirectional_after=after,
                                     max_expansions=args.max_expansions)
            planner = JointSpacePlanner(robot, checker, long_rows(robot, rows, step), options=options)
            cells, summed, expansions = [], 0.0, 0
            for task in tasks:
                checker.reset_counters()
                t0 = time.perf_counter()
                solved = None
                try:
                    result = planner.plan(task.start, task.goal)
                    cell = f"{result.expansions} exp {1e3 * (time.perf_counter() - t0):.0f} ms"
                    expansions += result.expansions
                    solved = result.time
                except AAStarError as exc:
                    cell = f"failed ({type(exc).__name__})"
                summed += time.perf_counter() - t0
                checks = checker.state_checks
                if rrt_planner is not None:
                    rrt = rrt_planner.plan(np.array(task.start), np.array(task.goal), ompl)
                    if rrt.success:
                        cell += f", RRTConnect {1e3 * rrt.time:.0f} ms"
                        ratios.setdefault((setting, scene), []).append(
                            None if solved is None else solved / rrt.time)
                        check_ratios.setdefault((setting, scene), []).append(
                            None if solved is None else checks / max(1, rrt.state_checks))
                cells.append(f"{task.name}: {cell}")
            total[setting] += summed
            total_expansions[setting] += expansions
            print(f"{path.name:18s} {label(setting)}: {1e3 * summed:7.0f} ms, {expansions} exp solved | "
                  + " | ".join(cells), flush=True)
    print("total [ms, expansions of the solved tasks]: "
          + ", ".join(f"{label(setting)}: {1e3 * v:.0f}, {total_expansions[setting]}" for setting, v in total.items()))
    for table, what in ((ratios, "planning time / RRTConnect solve time"),
                        (check_ratios, "state checks / RRTConnect's state checks")):
        if not table:
            continue
        print(f"AA* {what} per task, median and 90th percentile per workcell type "
              "(a task AA* did not solve counts as infinitely slow):")
        kinds = sorted({kind for _, kind in table})
        for setting in settings:
            parts = []
            for kind in kinds + ["all"]:
                values = [np.inf if v is None else v for (s, k), vs in table.items()
                          if s == setting and (kind == "all" or k == kind) for v in vs]
                if values:
                    parts.append(f"{kind} {np.median(values):.2f}x / {np.percentile(values, 90):.2f}x")
            print(f"  {label(setting)}: " + ", ".join(parts))


def long_rows(robot, factors: str, step: float | None = None) -> AdaptiveMatrix:
    """Return the unit matrix's rows (of `step` [rad], default the planner's) scaled by each '+'-joined factor,
    stacked ("1": the unit matrix)."""
    unit = JointSpacePlanner.unit_matrix(robot, PlannerOptions().joint_step if step is None else step)
    scales = [float(f) for f in factors.split("+")]
    if scales == [1.0]:
        return unit
    if 1.0 not in scales:
        scales = [1.0] + scales
    return AdaptiveMatrix(np.vstack([unit.base_moves * f for f in scales]),
                          np.concatenate([unit.base_costs * f for f in scales]), names=unit.names)


def label(setting) -> str:
    """Return a short name of a sweep setting."""
    eps, steps, turns, lever, clearance, voxel, turn, after, rows, step, guide = setting
    return (f"eps {eps:g} connect {steps:g} turns {turns} lever {lever:g} clearance {clearance:g} voxel {voxel:g} "
            f"slice {turn} after {after}" + ("" if rows == "1" else f" rows 1+{rows}")
            + ("" if step == PlannerOptions().joint_step else f" step {step:g}") + ("" if guide else " guide off"))


if __name__ == "__main__":
    main()
