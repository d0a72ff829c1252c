"""``aastar learn``: learning steps of the adaptive matrix over a task set, with the matrix file and a learning curve.

One step plans every task of the set with the current matrix (core.task_set_learning.plan_task_set, with fallback to
the initial matrix) and applies one LearnedMatrix.update with all results. The matrix file is written after every step,
so an interrupted run loses at most one step and a later run with the same --out continues the step count.

The best matrix is the one of the step with the fewest failed tasks (unsolved, or solved only by the fallback to
the initial matrix), then the smallest score of the rule's keep_best_by (ties: the earlier step). The core alone
would prefer a step that left tasks unsolved, since its score sums only the solved ones.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..core import AAStarError, LearnedMatrix, LearningRule, MatrixFileError, save_matrix
from .cli_plan import (CommandError, UsageError, add_robot_arguments, check_numbers, load_matrix_arg,
                       load_robot, make_checker, planner_options)
from .errors import RobotError, SceneError, TaskError

#: Rule fields settable on the command line: option name -> (field, type, help).
RULE_OPTIONS = {
    "increment": ("increment", float, "added to every weight of a rewarded row per step (> 0)"),
    "top-k": ("top_k", int, "rows rewarded per step, by their share of the paths' steps; 0 = every used row"),
    "min-share": ("min_share", float, "smallest share (0..1) of the paths' steps a row needs to be rewarded"),
    "decay": ("decay", float, "subtracted per step from the weights of rows no path used (>= 0)"),
    "prune-threshold": ("prune_threshold", float,
                        "a row whose smallest weight falls below this is replaced by a random row; 0 = never"),
    "max-weight": ("max_weight", float, "upper limit of any weight (>= 1); 0 = no limit"),
    "keep-best-by": ("keep_best_by", str, "score of the best matrix, summed over the tasks: path_points, "
                                          "expansions, cost or time"),
    "seed": ("seed", int, "seed of the random rows that replace pruned ones"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``aastar learn``."""
    from ..core.task_set_learning import DEFAULT_RULES, rule_label

    parser.description = (
        "Learn the adaptive matrix over a task set: each step plans every task with the current matrix and applies "
        "one learning update with all results. Writes the matrix file after every step (an existing --out file for "
        "the same joints is resumed, continuing its step count), keeps the best matrix and rolls back to it at the "
        "end, prints a table per step and writes a learning-curve PNG (expansions and #P_opt per step) next to the "
        "matrix file.")
    parser.epilog = "rule presets: " + "; ".join(f"{k} ({rule_label(v)})" for k, v in DEFAULT_RULES.items())
    main = parser.add_argument_group("learning run")
    main.add_argument("--tasks", type=Path, required=True, metavar="FILE",
                      help="task-set YAML (e.g. config/tasks/table_train.yaml); its scene is used")
    main.add_argument("--steps", type=int, default=10, metavar="N",
                      help="learning steps to run in this call (added to a resumed file's steps) (default: 10)")
    main.add_argument("--out", type=Path, metavar="FILE",
                      help="matrix file (JSON) to write after every step, resumed if it exists "
                           "(default: runs/learn/<task-set name>_matrix.json)")
    main.add_argument("--png", type=Path, metavar="FILE",
                      help="learning-curve image (default: <out without .json>_curve.png)")
    main.add_argument("--no-rollback", action="store_true",
                      help="leave the last learned matrix as the file's current matrix instead of the best one")
    main.add_argument("--no-progress", action="store_true", help="no progress bar")
    rule = parser.add_argument_group("learning rule (a resumed file keeps its own rule; options that differ "
                                     "from it are refused)")
    rule.add_argument("--rule", choices=sorted(DEFAULT_RULES), default=None,
                      help="preset the options below start from (default: all_inc2_cap10, the rule chosen by "
                           "the benchmark; 'paper' is the paper's +1 on the most used row)")
    for option, (name, kind, text) in RULE_OPTIONS.items():
        extra = {"choices": ("path_points", "expansions", "cost", "time")} if option == "keep-best-by" else {}
        metavar = None if extra else {int: "N", float: "X"}.get(kind)
        rule.add_argument(f"--{option}", dest=f"rule_{name}", type=kind, default=None, metavar=metavar, help=text,
                          **extra)
    rule.add_argument("--proportional", dest="rule_proportional", action="store_const", const=True, default=None,
                      help="scale the increment by the row's share of the paths' steps")
    add_robot_arguments(parser)


def rule_from_args(args) -> tuple[LearningRule, dict]:
    """Return the rule of the preset and options, and the fields the user set explicitly."""
    from ..core.task_set_learning import DEFAULT_RULES

    base = DEFAULT_RULES[args.rule or "all_inc2_cap10"]
    explicit = {}
    for name in [n for n, _, _ in RULE_OPTIONS.values()] + ["proportional"]:
        value = getattr(args, f"rule_{name}")
        if value is None:
            continue
        if name in ("top_k", "max_weight", "prune_threshold") and value == 0:
            value = None  # 0 on the command line means "no limit" / "every row" / "never"
        explicit[name] = value
    if args.rule is not None:
        explicit = {**{k: getattr(base, k) for k in ("increment", "top_k", "proportional", "decay", "max_weight",
                                                    "min_share")}, **explicit}
    try:
        return replace(base, **explicit), explicit
    except (AAStarError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _failed(entry: dict) -> int:
    """Return the failed tasks of a history entry: unsolved, or solved only by the fallback matrix."""
    if "failed" in entry:
        return int(entry["failed"])
    cli = entry.get("run", {})
    unsolved = int(cli.get("unsolved", 0))
    return unsolved + sum(1 for m in entry.get("matrix_used", []) if m != "adaptive")


def run(args: argparse.Namespace) -> int:
    """Run ``aastar learn``; return the exit code."""
    try:
        return _run(args)
    except UsageError as exc:
        print(f"aastar learn: error: {exc}", file=sys.stderr)
        return 2
    except (CommandError, RobotError, SceneError, TaskError, MatrixFileError) as exc:
        print(f"aastar learn: {exc}", file=sys.stderr)
        return 1


def _start_state(args, robot, rule, explicit, out: Path) -> LearnedMatrix:
    """Return the state to learn from: the resumed file, or a fresh unit matrix."""
    from .planner import JointSpacePlanner

    if out.exists():
        learned = load_matrix_arg(out, robot, args.resolution)
        differ = {k: (v, getattr(learned.rule, k)) for k, v in explicit.items() if getattr(learned.rule, k) != v}
        if differ:
            text = ", ".join(f"{k} = {v!r} (file: {f!r})" for k, (v, f) in differ.items())
            raise UsageError(f"{out} was learned with another rule: {text}; drop these options or choose another "
                             f"--out")
        return learned
    step = args.resolution if args.resolution is not None else planner_options(args).joint_step
    return LearnedMatrix.fresh(JointSpacePlanner.unit_matrix(robot, step), rule)


def _run(args) -> int:
    from tqdm import tqdm

    from ..core.task_set_learning import plan_task_set, rule_label
    from .planner import JointSpacePlanner
    from .tasks import load_tasks

    check_numbers(args)
    if args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    rule, explicit = rule_from_args(args)
    out = args.out if args.out is not None else Path("runs", "learn", f"{args.tasks.stem}_matrix.json")
    png = args.png if args.png is not None else out.with_name(f"{out.stem}_curve.png")

    robot = load_robot(args)
    plain = load_tasks(args.tasks, robot)
    checker = make_checker(args, robot, plain.scene())
    tasks = load_tasks(args.tasks, robot, checker).tasks
    learned = _start_state(args, robot, rule, explicit, out)
    opts = planner_options(args)
    resumed = learned.step

    print(f"aastar learn: {robot.name}, {len(tasks)} tasks of {args.tasks} in {plain.scene_path}")
    print(f"matrix file {out}: " + (f"resuming at step {resumed} (best so far: step {learned.best_step})"
                                    if resumed else "new, unit matrix "
                                    f"({JointSpacePlanner.unit_matrix(robot, opts.joint_step).m} rows of "
                                    f"{opts.joint_step:g} rad)"))
    print(f"rule: {rule_label(learned.rule)}, keep best by {learned.rule.keep_best_by}; "
          f"epsilon {opts.epsilon:g}, timeout {opts.timeout} s per plan, guide {'on' if opts.guide else 'off'}")

    header = ("step", "solved", "fallback", "expansions", "#P_opt", "#r_C", "cost", "time [s]", "rewarded",
              "max w")
    widths = [max(len(h), 10) for h in header]
    widths[0] = 5
    line = lambda cells: "  ".join(str(c).rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    print(line(header))
    status = 0
    t0 = time.perf_counter()
    with tqdm(total=args.steps * len(tasks), desc="learning", unit="plan", disable=args.no_progress,
              file=sys.stderr, leave=False) as bar:
        class _Counting:
            """Planner wrapper that advances the progress bar once per plan call."""

            def __init__(self, planner):
                self.planner = planner

            def plan(self, start, goal):
                try:
                    return self.planner.plan(start, goal)
                finally:
                    bar.update(1)

        planner_for = lambda state: _Counting(JointSpacePlanner(robot, checker, state, opts))  # noqa: E731
        for _ in range(args.steps):
            step = learned.step
            bar.set_postfix_str(f"step {step}")
            results, curve = plan_task_set(planner_for, tasks, learned)
            if not results:
                tqdm.write(f"step {step}: no task solved, nothing to learn from; stopping", file=sys.stdout)
                status = 1
                break
            fallbacks = sum(1 for r in results if r.matrix != "adaptive")
            learned = learned.update(results, failures=curve["tasks"] - curve["solved"])
            entry = {**learned.history[-1], "run": {
                "tasks_file": str(args.tasks), "task_count": curve["tasks"],
                "unsolved": curve["tasks"] - curve["solved"], "expansions_total": curve["expansions"],
                "time_s": curve["time"], "reference_points": [int(r.reference_points) for r in results]}}
            learned = replace(learned, history=learned.history[:-1] + (entry,))
            save_matrix(out, learned)
            tqdm.write(line((step, f"{curve['solved']}/{curve['tasks']}", fallbacks, curve["expansions"],
                             sum(r.path_points for r in results), sum(r.reference_points for r in results),
                             f"{sum(r.cost for r in results):.2f}", f"{curve['time']:.2f}",
                             ",".join(map(str, entry["rewarded"])) or "-",
                             f"{float(np.max(learned.matrix.weights)):.2f}")), file=sys.stdout)
            if fallbacks == len(results):
                tqdm.write(f"step {step}: every solved task fell back to the initial matrix; stopping",
                           file=sys.stdout)
                break
    elapsed = time.perf_counter() - t0
    if not args.no_rollback and learned.best is not None:
        learned = learned.rollback()
        save_matrix(out, learned)
        print(f"best matrix: step {learned.best_step} (failed tasks {learned.best_failed}, "
              f"{learned.rule.keep_best_by} {learned.best_score:g}); the file's current matrix is rolled back to it")
    else:
        print(f"last matrix kept (step {learned.step}); best was step {learned.best_step}")
    print(f"wrote {out} (step {learned.step}) in {elapsed:.1f} s of learning")
    write_curve(png, learned)
    print(f"wrote {png}")
    return status


def curve_points(learned: LearnedMatrix) -> dict:
    """Return per planned step: step, expansions (unsolved tasks included), #P_opt and failed tasks."""
    steps, expansions, points, failed = [], [], [], []
    for index, entry in enumerate(learned.history):
        run = entry.get("run", {})
        steps.append(index)
        expansions.append(int(run.get("expansions_total", sum(entry.get("expansions", [])))))
        points.append(int(sum(entry.get("path_points", []))))
        failed.append(_failed(entry))
    return {"step": steps, "expansions": expansions, "path_points": points, "failed": failed}


def write_curve(path: Path, learned: LearnedMatrix) -> None:
    """Write the learning curve (expansions and #P_opt per step, best step marked) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    data = curve_points(learned)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.2))
    for ax, key, label in ((top, "expansions", "expansions (sum over tasks)"),
                           (bottom, "path_points", "#P_opt (sum over solved tasks)")):
        ax.plot(data["step"], data[key], marker="o")
        bad = [i for i, f in enumerate(data["failed"]) if f]
        if bad:
            ax.plot([data["step"][i] for i in bad], [data[key][i] for i in bad], "x", color="red",
                    label="tasks failed or fell back")
        if learned.best_step < len(data["step"]):
            ax.axvline(learned.best_step, color="green", linestyle="--", label=f"best (step {learned.best_step})")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    bottom.set_xlabel("learning step (matrix used)")
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    top.set_title(f"learning curve, {learned.rule.keep_best_by} kept best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
