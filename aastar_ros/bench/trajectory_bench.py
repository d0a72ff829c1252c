"""``aastar trajbench``: the trajectory step per request, the current one beside the former toppra one.

Task sets: files, folders or seeds of generated workcells (aastar tasks generate), the bundled sets, and
seeded random tasks in the bundled scenes. Every task is planned once by the robot planner at the node's defaults. Then each path's trajectory step is
timed with every implementation in turn, interleaved (the order alternates per repetition), on the planning
checker as the node runs it. Every trajectory is re-checked apart from the step: its controller interpolation
replayed at half the node's step against a checker without margin (contact) and the limits (with the current
step's tolerance), ends exact, at rest at the end.
One table per task set (generated workcells: per workcell type): step time median / p95 / max, first-attempt
share, points, duration, re-check failures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

#: The node's defaults (planner_node.PARAMETERS; test_trajectory_bench keeps them equal).
NODE_TIMEOUT_S = 10.0
NODE_MOTION_CHECK_STEP = 0.05
NODE_VELOCITY_SCALING = 0.5
NODE_ACCELERATION_SCALING = 0.5


@dataclass(frozen=True)
class Implementation:
    """One trajectory step: a label and a callable (path, limits, checker) -> Trajectory (the current step's also
    takes checked_segments=, for a path whose segments did not pass the checker's motion check here)."""

    label: str
    step: object


#: A variant key that is not a TrajectoryOptions field: time_parameterize's checked_segments (default 1, as the
#: node times its planned paths; 0 checks the straight parts of the trajectory again).
CHECKED_SEGMENTS = "checked_segments"


def parse_variants(text: str) -> list[dict]:
    """Return TrajectoryOptions overrides from 'key=value,key=value;key=value' (';' between variants); the key
    checked_segments (0 or 1) goes to time_parameterize itself."""
    import dataclasses

    from ..robot.trajectory import TrajectoryOptions

    fields = {f.name: f.type for f in dataclasses.fields(TrajectoryOptions)}
    out = []
    for part in text.split(";"):
        over = {}
        for item in filter(None, (x.strip() for x in part.split(","))):
            key, _, value = item.partition("=")
            key = key.strip()
            if key == CHECKED_SEGMENTS:
                over[key] = value.strip().lower() in ("1", "true", "yes")
                continue
            if key not in fields:
                raise ValueError(f"unknown trajectory option {key!r} (one of {', '.join(fields)}, "
                                 f"{CHECKED_SEGMENTS})")
            default = getattr(TrajectoryOptions(), key)
            over[key] = value.strip().lower() in ("1", "true", "yes") if isinstance(default, bool) \
                else type(default)(value)
        out.append(over)
    return out


def implementations(deviations=(None,), old: bool = True, variants=({},)) -> list[Implementation]:
    """Return the steps to compare: the current one per max deviation [m] (None = its default) and per variant
    (TrajectoryOptions overrides), and toppra's."""
    from ..robot.trajectory import TrajectoryOptions, time_parameterize

    out = []
    for d in deviations:
        for given in variants:
            over = {k: v for k, v in given.items() if k != CHECKED_SEGMENTS}
            checked = bool(given.get(CHECKED_SEGMENTS, True))   # the planned paths' segments passed the checker
            opts = replace(TrajectoryOptions(), **over) if d is None else \
                replace(TrajectoryOptions(), max_deviation_m=d, **over)
            label = f"blends {opts.max_deviation_m * 1000:g} mm" + \
                "".join(f" {k}={v}" for k, v in given.items())
            # checked_segments given to the step (a path not planned here) overrides the variant's.
            out.append(Implementation(label, lambda path, limits, checker, o=opts, c=checked, checked_segments=None:
                                      time_parameterize(path, limits, checker, o, checked_segments=c if
                                                        checked_segments is None else checked_segments)))
    if old:
        from .toppra_baseline import time_parameterize as toppra_step

        out.append(Implementation("toppra (former)", lambda path, limits, checker:
                                  toppra_step(path, limits, checker.is_state_valid, checker.explain)))
    return out


def random_tasks(robot, checker, count: int, rng: np.random.Generator, name: str):
    """Return `count` tasks with start and goal valid for `checker` whose straight motion is not."""
    from ..robot.tasks import Task

    tasks = []
    for _ in range(2000 * max(count, 1)):
        if len(tasks) == count:
            break
        start, goal = rng.uniform(robot.lower, robot.upper, (2, robot.dof))
        if checker.is_state_valid(start) and checker.is_state_valid(goal) \
                and not checker.is_motion_valid(start, goal):
            tasks.append(Task(f"{name}_{len(tasks)}", tuple(float(v) for v in start), tuple(float(v) for v in goal)))
    return tasks


def recheck(traj, start, goal, limits, oracle) -> str | None:
    """Return the problem of a sent trajectory found apart from the step (None = fine)."""
    from ..robot.trajectory import TrajectoryOptions, verify_trajectory

    if not np.array_equal(traj.positions[0], start) or not np.array_equal(traj.positions[-1], goal):
        return "the ends are not exactly the start and the goal"
    report = verify_trajectory(traj, limits, oracle, TrajectoryOptions(verify_step_rad=TrajectoryOptions()
                                                                      .verify_step_rad / 2))
    return None if report.ok else f"{report.kind}: {report.reason}"


def run_bench(sets, impls, repetitions: int, timeout: float, log=print) -> list[dict]:
    """Plan every task of `sets` [(name, scene, tasks)] and time each implementation on each path."""
    from .. import paths
    from ..core import AAStarError
    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.model import RobotModel
    from ..robot.planner import JointSpacePlanner, PlannerOptions
    from ..robot.trajectory import TrajectoryError, load_joint_limits

    robot = RobotModel.manutec_r2()
    limits = load_joint_limits(paths.config_dir() / "joint_limits.yaml", robot.joint_names, robot.lower,
                               robot.upper, robot.velocity).scaled(NODE_VELOCITY_SCALING, NODE_ACCELERATION_SCALING)
    records = []
    warmed = False
    for name, scene, tasks in sets:
        checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=NODE_MOTION_CHECK_STEP)
        oracle = CollisionChecker(robot, scene)
        planner = JointSpacePlanner(robot, checker, options=PlannerOptions(timeout=timeout))
        for task in tasks:
            try:
                path = planner.plan(task.start, task.goal).final_path
            except AAStarError as exc:
                log(f"  {name}/{task.name}: not planned ({type(exc).__name__}), left out")
                continue
            if not warmed:   # imports and first-call costs stay out of the figures
                for impl in impls:
                    try:
                        impl.step(path, limits, checker)
                    except TrajectoryError:
                        pass
                warmed = True
            for rep in range(repetitions):
                order = impls if rep % 2 == 0 else impls[::-1]
                for impl in order:
                    rec = {"set": name, "task": task.name, "impl": impl.label, "rep": rep, "corners": len(path) - 2}
                    t0 = time.perf_counter()
                    try:
                        traj = impl.step(path, limits, checker)
                    except TrajectoryError as exc:
                        rec.update(time=time.perf_counter() - t0, refused=str(exc))
                    else:
                        rec.update(time=time.perf_counter() - t0, attempts=traj.attempts, points=len(traj.times),
                                   duration=traj.duration, margin_only=bool(getattr(traj, "margin_segments", ())),
                                   recheck=recheck(traj, path[0], path[-1], limits, oracle) if rep == 0 else None)
                    records.append(rec)
        log(f"  {name}: {len(tasks)} tasks")
    return records


def _fmt(value, digits=1):
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def workcell_group(name: str) -> str:
    """Return the workcell type of a generated task set ("shelf_9004" -> "shelf workcells"), else the name."""
    kind, _, seed = name.rpartition("_")
    return f"{kind} workcells" if kind and seed.isdigit() else name


def table(records: list[dict], impls: list[str], group=lambda name: name) -> str:
    """Return one markdown table per group of task sets (and one over all), rows per implementation."""
    out = []
    names = list(dict.fromkeys(group(r["set"]) for r in records))
    for name in names + (["all"] if len(names) > 1 else []):
        recs = [r for r in records if name == "all" or group(r["set"]) == name]
        tasks = {(r["set"], r["task"]) for r in recs}
        corners = [r["corners"] for r in recs if r["rep"] == 0 and r["impl"] == impls[0]]
        out.append(f"\n{name}: {len(tasks)} paths, corners per path median {_fmt(float(np.median(corners)), 0)}, "
                   f"max {max(corners)}\n")
        out.append("| step | requests | time median [ms] | p95 [ms] | max [ms] | first attempt | attempts max | "
                   "points median | duration median [s] | re-check failures: contact, limits | refused | inside margin only |")
        out.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for label in impls:
            mine = [r for r in recs if r["impl"] == label]
            times = np.array([r["time"] for r in mine]) * 1e3
            ok = [r for r in mine if "refused" not in r]
            first = [r for r in mine if r["rep"] == 0]
            passed_first = sum(1 for r in first if r.get("attempts") == 1)
            checked = [r for r in first if "refused" not in r]
            contact = sum(1 for r in checked if (r["recheck"] or "").startswith("collision"))
            other = sum(1 for r in checked if r["recheck"] is not None) - contact
            out.append(f"| {label} | {len(first)} | {_fmt(float(np.median(times)))} | "
                       f"{_fmt(float(np.percentile(times, 95)))} | {_fmt(float(times.max()))} | "
                       f"{passed_first}/{len(first)} | {max((r['attempts'] for r in ok), default=0)} | "
                       f"{_fmt(float(np.median([r['points'] for r in ok])) if ok else None, 0)} | "
                       f"{_fmt(float(np.median([r['duration'] for r in first if 'duration' in r])) if ok else None, 2)}"
                       f" | {contact}, {other} | {len(first) - len(checked)} | "
                       f"{sum(1 for r in checked if r.get('margin_only'))} |")
        if len(impls) > 1:
            base = impls[-1]
            by_key = {}
            for r in recs:
                by_key.setdefault((r["set"], r["task"], r["rep"]), {})[r["impl"]] = r["time"]
            out.append("")
            for label in impls[:-1]:
                ratios = [v[label] / v[base] for v in by_key.values() if label in v and base in v]
                out.append(f"{label} / {base}, time per request (median of paired ratios): "
                           f"{_fmt(float(np.median(ratios)), 3)}  ")
    return "\n".join(out)


def task_sets(files, random_count: int, seed: int):
    """Return [(name, scene, tasks)]: the task files, then `random_count` random tasks per bundled scene."""
    from .. import paths
    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.model import RobotModel
    from ..robot.scene import load_scene
    from ..robot.tasks import load_tasks

    sets = []
    for f in files:
        ts = load_tasks(f)
        sets.append((Path(f).stem, ts.scene(), list(ts.tasks)))
    if random_count > 0:
        robot = RobotModel.manutec_r2()
        rng = np.random.default_rng(seed)
        for scene_file in sorted((paths.config_dir() / "scenes").glob("*.yaml")):
            scene = load_scene(scene_file)
            checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=NODE_MOTION_CHECK_STEP)
            tasks = random_tasks(robot, checker, random_count, rng, scene_file.stem)
            sets.append((f"random {scene_file.stem} (seed {seed})", scene, tasks))
    return sets


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``aastar trajbench``."""
    from .seeds import REPORT_PAGE_SEEDS, REPORT_SEEDS, TUNE_SEEDS

    parser.add_argument("task_files", nargs="*", type=Path,
                        help="task-set files or folders written by 'aastar tasks generate'; default: the bundled "
                             "evaluation sets (config/tasks/*.yaml without *_train), unless --seeds is given")
    parser.add_argument("--training", action="store_true", help="the bundled training sets (*_train.yaml) instead")
    parser.add_argument("--seeds", metavar="A-B",
                        help=f"generated workcells of these seeds ('A-B' or 'A,B,...'), generated or reused in "
                             f"--workcells: tune seeds {TUNE_SEEDS.start}-{TUNE_SEEDS.stop - 1}, report seeds "
                             f"{REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1} (the benchmark page's: {REPORT_PAGE_SEEDS})")
    parser.add_argument("--workcells", type=Path, default=Path("workcells"),
                        help="folder of the generated workcells (default: workcells)")
    parser.add_argument("--random", type=int, default=0, metavar="N",
                        help="also N random tasks per bundled scene whose straight line is blocked (default 0)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random tasks (default 1)")
    parser.add_argument("--repetitions", type=int, default=3, help="timed runs per path and step (default 3)")
    parser.add_argument("--max-deviation", default="",
                        help="comma-separated blend bounds [m] to compare (default: the current default only)")
    parser.add_argument("--variants", default="",
                        help="trajectory options to compare, e.g. 'clearance_blends=0,skip_far_checks=0;' "
                             "(';' between variants, an empty one = the defaults)")
    parser.add_argument("--no-old", action="store_true", help="leave out the former toppra step")
    parser.add_argument("--cycle", action="store_true",
                        help="the cycle-time table instead (bench/cycle_bench.py): durations against RRTConnect x5 + "
                             "OMPL's simplifier + toppra's time-optimal spline, per workcell kind, one run")
    parser.add_argument("--time-costs", action="store_true",
                        help="with --cycle: also plan with moves costed in time (robot/time_costs.py)")
    parser.add_argument("--on-anchor-path", action="store_true",
                        help="with --cycle: each step also times the anchor's own simplified path (rows '... on the "
                             "anchor's path'): the path's share of a ratio apart from the timing's")
    parser.add_argument("--timeout", type=float, default=NODE_TIMEOUT_S,
                        help=f"planning budget per task [s] (default {NODE_TIMEOUT_S}, the node's)")
    parser.add_argument("--json", type=Path, help="also write every record to this file (JSON)")


def run(args: argparse.Namespace) -> int:
    """Run ``aastar trajbench``."""
    from .. import paths

    from .seeds import SeedRangeError, parse_seeds
    from .workcells import GeneratorOptions, ensure_workcells, task_files

    files = []
    for item in args.task_files:
        if Path(item).is_dir():
            files += task_files(Path(item))
        elif Path(item).is_file():
            files.append(Path(item))
        else:
            print(f"aastar trajbench: task file not found: {item}", file=sys.stderr)
            return 2
    if args.seeds:
        try:
            seeds = parse_seeds(args.seeds)
        except SeedRangeError as exc:
            print(f"aastar trajbench: {exc}", file=sys.stderr)
            return 2
        files += ensure_workcells(seeds, args.workcells, GeneratorOptions(), log=lambda m: print(m, flush=True))
    if not files and not args.seeds:
        folder = paths.config_dir() / "tasks"
        files = sorted(p for p in folder.glob("*.yaml") if p.stem.endswith("_train") == args.training)
    if args.repetitions < 1:
        print("aastar trajbench: --repetitions must be >= 1", file=sys.stderr)
        return 2
    try:
        deviations = [float(v) for v in args.max_deviation.split(",") if v.strip()] or [None]
    except ValueError:
        print(f"aastar trajbench: --max-deviation takes metres separated by commas, got {args.max_deviation!r}",
              file=sys.stderr)
        return 2
    try:
        variants = parse_variants(args.variants) if args.variants else [{}]
    except ValueError as exc:
        print(f"aastar trajbench: --variants: {exc}", file=sys.stderr)
        return 2
    impls = implementations(deviations, old=not args.no_old, variants=variants)
    print(f"aastar trajbench: {len(files)} task files, {args.random} random tasks per scene (seed {args.seed}), "
          f"{args.repetitions} repetitions, steps: {', '.join(i.label for i in impls)}", flush=True)
    if args.cycle:
        from .cycle_bench import ON_ANCHOR_PATH, cycle_table, run_cycle

        impls = [i for i in impls if not i.label.startswith("toppra")]
        costs = ("radians", "time") if args.time_costs else ("radians",)
        records = run_cycle(task_sets(files, args.random, args.seed), impls, args.timeout,
                            log=lambda m: print(m, flush=True), seed=args.seed, costs=costs,
                            on_anchor_path=args.on_anchor_path)
        if not records:
            print("aastar trajbench: no task was planned", file=sys.stderr)
            return 1
        labels = [i.label + suffix for suffix in ("", " time costs")[:len(costs)] for i in impls]
        if args.on_anchor_path:
            labels += [i.label + ON_ANCHOR_PATH for i in impls]
        print(cycle_table(records, labels, workcell_group))
        if args.json:
            args.json.write_text(json.dumps(records, indent=1))
        return 0
    records = run_bench(task_sets(files, args.random, args.seed), impls, args.repetitions, args.timeout,
                        log=lambda m: print(m, flush=True))
    if not records:
        print("aastar trajbench: no task was planned", file=sys.stderr)
        return 1
    print(table(records, [i.label for i in impls], workcell_group))
    if args.json:
        args.json.write_text(json.dumps(records, indent=1))
    return 0
