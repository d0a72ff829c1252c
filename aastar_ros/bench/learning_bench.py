"""``aastar learning-bench``: does learning make the next request faster, and never much slower?

Per workcell (a folder written by ``aastar tasks generate``), a fresh learned matrix learns from every answered
plan, as the node does with ``learn: true``: the workcell's tasks are sent in ``--rounds`` rounds. Then every
task is planned three ways with the final matrix, interleaved: the learned matrix alone, the initial matrix alone,
and both as the portfolio the node runs (``core.learning.portfolio_run``). Printed, per workcell type and over
all: median expansions and planning time per round; the portfolio's expansions against the better of the two
matrices alone (the target: never above about 2x); and which matrix answered.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..core import AAStarError, LearnedMatrix, LearningRule
from ..robot.checker import SAFE_MARGIN, CollisionChecker
from ..robot.guide import WorkspaceGrid
from ..robot.model import RobotModel
from ..robot.planner import JointSpacePlanner, PlannerOptions
from ..robot.tasks import load_tasks
from .workcells import task_files

#: The node's learning rule (its learning.* parameter defaults).
NODE_RULE = LearningRule(increment=2.0, top_k=None, max_weight=10.0)



def _plan(planner: JointSpacePlanner, task):
    """Return (record, result or None) of one plan."""
    t0 = time.perf_counter()
    try:
        result = planner.plan(task.start, task.goal)
    except AAStarError as exc:
        return {"ok": False, "time": time.perf_counter() - t0, "expansions": int(exc.stats.get("expansions", 0)),
                "error": type(exc).__name__}, None
    record = {"ok": True, "time": time.perf_counter() - t0, "expansions": result.expansions,
              "matrix": result.matrix}
    portfolio = result.extra.get("portfolio")
    if portfolio:
        record["portfolio"] = portfolio
    return record, result


def run_workcell(path: Path, robot: RobotModel, options: PlannerOptions, rule: LearningRule, rounds: int,
                 out) -> list[dict]:
    """Learn over one workcell's tasks for `rounds` rounds, then plan each task alone and as a portfolio."""
    taskset = load_tasks(path, robot)
    scene = taskset.scene()
    checker = CollisionChecker(robot, scene, margin=SAFE_MARGIN)
    WorkspaceGrid.for_scene(robot, scene, options.guide_options, checker.backend)  # as the node at scene set-up
    kind = taskset.kind
    initial = JointSpacePlanner.unit_matrix(robot, options.joint_step)
    learned = LearnedMatrix.fresh(initial, rule)
    records = []
    for round_ in range(1, rounds + 1):
        for task in taskset:
            record, result = _plan(JointSpacePlanner(robot, checker, learned, options), task)
            if result is not None:
                learned = learned.update(result)
            records.append({"workcell": path.stem, "type": kind, "task": task.name, "phase": f"round {round_}",
                            "step": learned.step, **record})
            out.write(json.dumps(records[-1]) + "\n")
            out.flush()
    alone = {"learned": LearnedMatrix(initial=learned.matrix, matrix=learned.matrix, rule=rule),
             "initial": LearnedMatrix.fresh(initial, rule), "portfolio": learned}
    for task in taskset:
        for name, matrix in alone.items():
            record, _ = _plan(JointSpacePlanner(robot, checker, matrix, options), task)
            records.append({"workcell": path.stem, "type": kind, "task": task.name, "phase": name, **record})
            out.write(json.dumps(records[-1]) + "\n")
            out.flush()
    return records


def _median(values):
    return statistics.median(values) if values else float("nan")


def tables(records: list[dict], rounds: int, slice_expansions: int) -> str:
    """Return the Markdown tables of a run's records."""
    types = sorted({r["type"] for r in records}) + ["all"]
    lines = ["| workcell type | tasks | median expansions, round 1 -> " + f"{rounds}"
             + " | median planning time [s], round 1 -> " + f"{rounds} | solved, round 1 / {rounds} |",
             "|---|---|---|---|---|"]
    for kind in types:
        sel = [r for r in records if kind in ("all", r["type"])]
        first = [r for r in sel if r["phase"] == "round 1"]
        last = [r for r in sel if r["phase"] == f"round {rounds}"]
        lines.append(f"| {kind} | {len(first)} | {_median([r['expansions'] for r in first]):.0f} -> "
                     f"{_median([r['expansions'] for r in last]):.0f} | {_median([r['time'] for r in first]):.3f} -> "
                     f"{_median([r['time'] for r in last]):.3f} | {sum(r['ok'] for r in first)} / "
                     f"{sum(r['ok'] for r in last)} |")
    lines += ["", "After the rounds, each task with the final matrix: the portfolio against the better matrix alone "
              f"(expansions; slice {slice_expansions}).", "",
              "| workcell type | tasks | portfolio / better alone: median | max | tasks above 2x | answered by the "
              "learned matrix | learned alone / initial alone: median |", "|---|---|---|---|---|---|---|"]
    for kind in types:
        per_task = {}
        for r in records:
            if kind in ("all", r["type"]) and r["phase"] in ("learned", "initial", "portfolio"):
                per_task.setdefault((r["workcell"], r["task"]), {})[r["phase"]] = r
        ratios, versus, learned_first = [], [], 0
        for runs in per_task.values():
            solved = [runs[k]["expansions"] for k in ("learned", "initial") if runs[k]["ok"]]
            if not solved or not runs["portfolio"]["ok"]:
                continue
            ratios.append(runs["portfolio"]["expansions"] / max(1, min(solved)))
            learned_first += runs["portfolio"].get("matrix") == "adaptive"
            if runs["learned"]["ok"] and runs["initial"]["ok"]:
                versus.append(max(1, runs["learned"]["expansions"]) / max(1, runs["initial"]["expansions"]))
        lines.append(f"| {kind} | {len(ratios)} | {_median(ratios):.2f} | {max(ratios, default=float('nan')):.2f} | "
                     f"{sum(x > 2 for x in ratios)} | {learned_first} | {_median(versus):.2f} |")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("workcells", type=Path, help="a folder written by `aastar tasks generate` (or of task sets)")
    parser.add_argument("--rounds", type=int, default=3, help="learning rounds over each workcell's tasks (3)")
    parser.add_argument("--timeout", type=float, default=10.0, help="planning budget per request [s] (10)")
    parser.add_argument("--slice", type=int, default=None,
                        help="portfolio turn in expansions (default: the planner's)")
    parser.add_argument("--records", type=Path, default=Path("learning_bench.jsonl"),
                        help="JSON lines, one per plan, written as each plan ends")
    parser.add_argument("--from-records", action="store_true", help="only print the tables of --records")


def run(args: argparse.Namespace) -> int:
    options = PlannerOptions(timeout=args.timeout)
    if args.slice is not None:
        options = replace(options, portfolio_slice=args.slice)
    if not args.from_records:
        robot = RobotModel.manutec_r2()
        files = task_files(args.workcells)
        if not files:
            print(f"aastar learning-bench: no task sets in {args.workcells}", file=sys.stderr)
            return 2
        with open(args.records, "w") as out:
            for path in files:
                run_workcell(path, robot, options, NODE_RULE, args.rounds, out)
                print(f"{path.stem}: done", file=sys.stderr, flush=True)
    records = [json.loads(line) for line in open(args.records)]
    print(tables(records, args.rounds, options.portfolio_slice))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="aastar learning-bench", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
