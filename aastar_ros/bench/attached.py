"""``aastar attached-bench``: what a part in the gripper costs a plan: the same tasks with and without it.

Every task of the generated workcells (``--seeds``, aastar_ros/bench/workcells.py) is planned twice by the
node's planner (JointSpacePlanner with the initial matrix, checker margin SAFE_MARGIN, compiled checks when
installed): with an empty gripper and with a part attached to the tool (a box of ``--part`` size along the tool's z
axis, touch link link_6). The two runs of a task follow each other, their order alternating from task to task, each
run ``--repeats`` times (the fastest counts). Tasks whose start or goal is invalid with the part are left out
(counted). Every answer with the part is checked again densely with the part (contact, margin 0).

The table: per workcell and over all, the tasks, the medians of the planning times, the median of the per-task
ratios (part / empty), the median ratio of the state checks a plan makes, and the Coal time of one state check with
and without the part.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_SEEDS = "9000-9007"   # one generated workcell of each type
DEFAULT_PART = "0.06,0.06,0.15"
#: The tool holds the part this far out along its z axis [m] (link_6's box ends 25 mm past the tool frame).
GRIP_GAP = 0.04


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", default=DEFAULT_SEEDS,
                        help=f"generated workcells (default {DEFAULT_SEEDS}, report seeds)")
    parser.add_argument("--workcells", default=None, help="folder of generated workcells (made when missing)")
    parser.add_argument("--part", default=DEFAULT_PART, help=f"part box size x,y,z [m] (default {DEFAULT_PART})")
    parser.add_argument("--repeats", type=int, default=2, help="runs per task and gripper, fastest kept (default 2)")
    parser.add_argument("--timeout", type=float, default=10.0, help="planning budget per run [s] (default 10)")


@dataclass
class Pair:
    task: str
    empty: float | None = None      # s, fastest planning time (None: failed)
    part: float | None = None
    empty_check: float = 0.0        # s per state check (collision time / state checks)
    part_check: float = 0.0
    empty_checks: int = 0           # state checks of the fastest run
    part_checks: int = 0
    sound: bool = True              # the part's answer passes the dense re-check with the part


@dataclass
class CellRows:
    name: str
    pairs: list[Pair] = field(default_factory=list)
    skipped: int = 0


def part_scene(scene, size):
    from ..robot.scene import AttachedBody, Obstacle, Scene

    part = Obstacle("part", "box", tuple(size), (0.0, 0.0, GRIP_GAP + size[2] / 2), (0.0, 0.0, 0.0))
    return Scene(scene.obstacles, scene.source, (AttachedBody("part", "load_point", (part,), ("link_6",)),))


def _timed(planner, start, goal, timeout: float):
    checker = planner.checker
    checker.reset_counters()
    began = time.perf_counter()
    try:
        result = planner.plan(start, goal, timeout=timeout)
    except Exception:  # noqa: BLE001 - a failed plan counts as a failure of this gripper, measured alike
        return None, None, 0.0, 0
    spent = time.perf_counter() - began
    per_check = checker.collision_time / checker.state_checks if checker.state_checks else 0.0
    return spent, result, per_check, checker.state_checks


def run_cell(robot, task_file: Path, size, repeats: int, timeout: float, log=print) -> CellRows:
    from ..robot.checker import SAFE_MARGIN, CollisionChecker
    from ..robot.planner import JointSpacePlanner
    from ..robot.tasks import load_tasks
    from ..robot.verify import verify_path

    tasks = load_tasks(task_file)
    scene = tasks.scene()
    carried = part_scene(scene, size)
    empty_checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN)
    part_checker = CollisionChecker(robot, carried, margin=SAFE_MARGIN)
    contact = CollisionChecker(robot, carried)
    planners = {"empty": JointSpacePlanner(robot, empty_checker), "part": JointSpacePlanner(robot, part_checker)}
    rows = CellRows(task_file.stem)
    for k, task in enumerate(tasks):
        start, goal = np.asarray(task.start, dtype=float), np.asarray(task.goal, dtype=float)
        if not (part_checker.is_state_valid(start) and part_checker.is_state_valid(goal)):
            rows.skipped += 1
            continue
        pair = Pair(task.name)
        order = ("empty", "part") if k % 2 == 0 else ("part", "empty")
        best = {"empty": None, "part": None}
        checks = {"empty": 0.0, "part": 0.0}
        counts = {"empty": 0, "part": 0}
        last = {}
        for _ in range(max(1, repeats)):
            for which in order:
                spent, result, per_check, count = _timed(planners[which], start, goal, timeout)
                if spent is not None and (best[which] is None or spent < best[which]):
                    best[which], checks[which], counts[which] = spent, per_check, count
                if result is not None:
                    last[which] = result
        pair.empty, pair.part = best["empty"], best["part"]
        pair.empty_check, pair.part_check = checks["empty"], checks["part"]
        pair.empty_checks, pair.part_checks = counts["empty"], counts["part"]
        if "part" in last:
            pair.sound = verify_path(contact, last["part"].final_path).ok
        rows.pairs.append(pair)
    log(f"  {rows.name}: {len(rows.pairs)} tasks, {rows.skipped} left out (start or goal invalid with the part)")
    return rows


def _median(values) -> float:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def summary_row(name: str, pairs: list[Pair], skipped: int) -> tuple:
    both = [p for p in pairs if p.empty is not None and p.part is not None]
    ratios = [p.part / p.empty for p in both if p.empty > 0]
    return (name, len(pairs), skipped, f"{sum(p.empty is not None for p in pairs)}/{sum(p.part is not None for p in pairs)}",
            f"{1e3 * _median([p.empty for p in both]):.1f}", f"{1e3 * _median([p.part for p in both]):.1f}",
            f"{_median(ratios):.2f}",
            f"{_median([p.part_checks / p.empty_checks for p in both if p.empty_checks]):.2f}",
            f"{1e6 * _median([p.empty_check for p in both]):.1f}",
            f"{1e6 * _median([p.part_check for p in both]):.1f}", sum(not p.sound for p in pairs))


HEADER = ("workcell", "tasks", "left out", "solved empty/part", "median empty [ms]", "median part [ms]",
          "median ratio part/empty", "median ratio of state checks", "check empty [us]", "check part [us]", "part answers failing re-check")


def run(args: argparse.Namespace) -> int:
    from ..robot.checker import CollisionChecker
    from ..robot.model import RobotModel
    from .seeds import SeedRangeError, parse_seeds, range_label
    from .soak import _table
    from .workcells import GeneratorOptions, ensure_workcells

    try:
        seeds = parse_seeds(args.seeds)
        size = tuple(float(v) for v in args.part.split(","))
        if len(size) != 3 or not all(v > 0 for v in size):
            raise ValueError(f"--part needs three sizes > 0 m, got {args.part!r}")
    except (SeedRangeError, ValueError) as exc:
        print(f"aastar attached-bench: {exc}", file=sys.stderr)
        return 2
    folder = Path(args.workcells) if args.workcells else Path(tempfile.mkdtemp(prefix="aastar_attached_")) / "cells"
    files = ensure_workcells(seeds, folder, GeneratorOptions(), log=lambda m: print(m, flush=True))
    robot = RobotModel.manutec_r2()
    print(f"aastar attached-bench: workcells {args.seeds} ({range_label(seeds)} seeds) in {folder}, part {size} m on "
          f"load_point, {args.repeats} runs per task and gripper (fastest kept), interleaved, checks "
          f"{CollisionChecker(robot).backend}", flush=True)
    cells = [run_cell(robot, f, size, args.repeats, args.timeout) for f in files]
    rows = [summary_row(c.name, c.pairs, c.skipped) for c in cells]
    rows.append(summary_row("all", [p for c in cells for p in c.pairs], sum(c.skipped for c in cells)))
    print(_table(rows, HEADER))
    unsound = sum(not p.sound for c in cells for p in c.pairs)
    return 0 if unsound == 0 else 1
