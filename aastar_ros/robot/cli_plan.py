"""``aastar plan``: plan one joint-space task for the manutec r2 (or another URDF robot) and print its statistics.

Exit codes: 0 a path was found and passed the dense re-check; 1 the task cannot be planned (invalid start or goal,
no path, budget exceeded, unreadable scene/task/matrix file, failed re-check); 2 usage error.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..core import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidStartError, LearnedMatrix,
                    MatrixFileError, SearchExhaustedError, load_matrix, path_length)
from .errors import RobotError, SceneError, TaskError

DEFAULTS_NOTE = "(default: %(default)s)"


class UsageError(Exception):
    """The command line is inconsistent (exit code 2)."""


class CommandError(Exception):
    """The task cannot be planned as given (exit code 1)."""


# -- shared with cli_learn -------------------------------------------------------------------------------------------

def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the robot, checker and planner options shared by ``aastar plan`` and ``aastar learn``."""
    from .checker import SAFE_MARGIN
    from .planner import PlannerOptions

    d = PlannerOptions()
    robot = parser.add_argument_group("robot and collision checking")
    robot.add_argument("--urdf", type=Path, metavar="FILE",
                       help="robot URDF; the planned joints are the serial chain from the base "
                            "(default: the bundled manutec r2)")
    robot.add_argument("--srdf", metavar="FILE",
                       help="SRDF with the disabled self-collision pairs; 'none' = no SRDF "
                            "(default: the bundled one with the bundled URDF, none with --urdf)")
    robot.add_argument("--package-dir", type=Path, action="append", default=[], metavar="DIR",
                       help="folder that package:// URLs of the URDF resolve against (repeatable)")
    robot.add_argument("--margin", type=float, default=SAFE_MARGIN, metavar="M",
                       help="safety distance [m] kept between the robot and obstacles; the default, the node's, is "
                            "above half the 2 cm displacement bound per motion sample, so checked motions are "
                            "contact-free in between " + DEFAULTS_NOTE)
    robot.add_argument("--check-step", type=float, default=0.05, metavar="RAD",
                       help="largest joint step [rad, inf-norm] between collision checks along a motion "
                            + DEFAULTS_NOTE)
    search = parser.add_argument_group("search")
    search.add_argument("--resolution", type=float, default=None, metavar="RAD",
                        help=f"joint step [rad] of the unit matrix rows, +- one step per joint "
                             f"(default: {d.joint_step}; with --matrix the file's own rows are used)")
    search.add_argument("--epsilon", type=float, default=d.epsilon, metavar="EPS",
                        help="starting heuristic inflation, f = g + EPS * h, >= 1 " + DEFAULTS_NOTE)
    search.add_argument("--final-epsilon", type=float, default=d.final_epsilon, metavar="EPS",
                        help="with --anytime: inflation to reach before stopping, >= 1 " + DEFAULTS_NOTE)
    search.add_argument("--epsilon-step", type=float, default=d.epsilon_step, metavar="EPS",
                        help="with --anytime: decrement of the inflation per pass " + DEFAULTS_NOTE)
    search.add_argument("--timeout", type=float, default=d.timeout, metavar="S",
                        help="wall-clock budget [s] per plan " + DEFAULTS_NOTE)
    search.add_argument("--max-expansions", type=int, default=None, metavar="N",
                        help="expansion budget per plan (default: unlimited)")
    search.add_argument("--no-guide", action="store_true",
                        help="order the search by the joint-space heuristic alone, without the workspace guide "
                             "(the tool point's route around obstacles)")
    search.add_argument("--guide-turns", type=int, default=d.guide_turns, metavar="N",
                        help="pops from the guided list per pop from the admissible anchor list " + DEFAULTS_NOTE)
    search.add_argument("--guide-lever", type=float, default=d.guide_options.lever, metavar="M_PER_RAD",
                        help="tool travel [m] the guide assumes per radian of joint motion, > 0 " + DEFAULTS_NOTE)
    search.add_argument("--goal-connect-steps", type=float, default=d.connect_steps, metavar="STEPS",
                        help="goal region in steps of the matrix per joint: points within it try a straight motion "
                             "to the goal; inf = every expanded point " + DEFAULTS_NOTE)
    search.add_argument("--forward-only", action="store_true",
                        help="search from the start alone, without the search from the goal that takes turns with it")
    search.add_argument("--bidirectional-slice", type=int, default=d.bidirectional_slice, metavar="N",
                        help="expansions per turn of the searches from the start and from the goal " + DEFAULTS_NOTE)
    search.add_argument("--bidirectional-after", type=int, default=d.bidirectional_after, metavar="N",
                        help="expansions of the search from the start alone before the search from the goal starts "
                             + DEFAULTS_NOTE)
    search.add_argument("--no-shortcut", action="store_true",
                        help="return the lattice path as found, without straightening it between its own points")


def load_robot(args):
    """Return the RobotModel selected by --urdf/--srdf/--package-dir."""
    from .model import MANUTEC_SRDF, MANUTEC_URDF, RobotModel

    if args.urdf is None:
        if args.srdf is None:
            return RobotModel.from_urdf(MANUTEC_URDF, MANUTEC_SRDF)
        return RobotModel.from_urdf(MANUTEC_URDF, None if args.srdf == "none" else Path(args.srdf))
    srdf = None if args.srdf in (None, "none") else Path(args.srdf)
    return RobotModel.from_urdf(args.urdf, srdf, package_dirs=args.package_dir)


def check_numbers(args) -> None:
    """Refuse out-of-range numeric options, naming the option (UsageError)."""
    def need(ok, option, value, what):
        if not ok:
            raise UsageError(f"{option} must be {what}, got {value}")
    need(math.isfinite(args.margin) and args.margin >= 0, "--margin", args.margin, "a distance >= 0 m")
    need(math.isfinite(args.check_step) and args.check_step > 0, "--check-step", args.check_step, "> 0 rad")
    if args.resolution is not None:
        need(math.isfinite(args.resolution) and args.resolution > 0, "--resolution", args.resolution, "> 0 rad")
    need(math.isfinite(args.epsilon) and args.epsilon >= 1, "--epsilon", args.epsilon, ">= 1")
    need(args.guide_turns >= 1, "--guide-turns", args.guide_turns, "an integer >= 1")
    need(math.isfinite(args.guide_lever) and args.guide_lever > 0, "--guide-lever", args.guide_lever, "> 0 m/rad")
    need(args.bidirectional_slice >= 1, "--bidirectional-slice", args.bidirectional_slice, "an integer >= 1")
    need(args.bidirectional_after >= 0, "--bidirectional-after", args.bidirectional_after, "an integer >= 0")
    need(args.goal_connect_steps > 0, "--goal-connect-steps", args.goal_connect_steps, "> 0 steps (inf = every point)")
    need(math.isfinite(args.final_epsilon) and args.final_epsilon >= 1, "--final-epsilon", args.final_epsilon,
         ">= 1")
    need(math.isfinite(args.epsilon_step) and args.epsilon_step > 0, "--epsilon-step", args.epsilon_step, "> 0")
    if args.timeout is not None:
        need(args.timeout > 0, "--timeout", args.timeout, "> 0 s")
    if args.max_expansions is not None:
        need(args.max_expansions > 0, "--max-expansions", args.max_expansions, "> 0")


def make_checker(args, robot, scene):
    """Return the CollisionChecker of the command-line options."""
    from .checker import CollisionChecker

    return CollisionChecker(robot, scene, margin=args.margin, resolution=args.check_step)


def planner_options(args, anytime: bool = False):
    """Return the PlannerOptions of the command-line options."""
    from .planner import PlannerOptions

    d = PlannerOptions()
    return PlannerOptions(joint_step=args.resolution if args.resolution is not None else d.joint_step,
                          epsilon=args.epsilon, final_epsilon=args.final_epsilon, epsilon_step=args.epsilon_step,
                          anytime=anytime, timeout=args.timeout, max_expansions=args.max_expansions,
                          guide=not args.no_guide, shortcut=not args.no_shortcut,
                          guide_turns=args.guide_turns, connect_steps=args.goal_connect_steps,
                          bidirectional=not args.forward_only, bidirectional_slice=args.bidirectional_slice,
                          bidirectional_after=args.bidirectional_after,
                          guide_options=replace(d.guide_options, lever=args.guide_lever))


def matrix_step(learned: LearnedMatrix) -> float | None:
    """Return the joint step [rad] of a unit initial matrix, or None if its rows are not +- one step per joint."""
    moves = np.abs(learned.initial.base_moves)
    steps = moves.max(axis=1)
    if np.allclose(moves.sum(axis=1), steps) and np.allclose(steps, steps[0]):
        return float(steps[0])
    return None


def format_table(rows, header=None) -> str:
    """Return rows of cells as an aligned plain-text table."""
    rows = [[str(c) for c in r] for r in rows]
    if header:
        rows = [list(header)] + rows
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
             for r in rows]
    if header:
        lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _fmt_eps(value) -> str:
    return "none" if value is None or not math.isfinite(value) else f"{value:.3f}"


# -- aastar plan -----------------------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``aastar plan``."""
    parser.description = (
        "Plan one collision-free joint-space path with Adaptive AA* (robot.planner.JointSpacePlanner), print the "
        "result and its statistics, and re-check the path densely for limits and collisions. Give either --scene "
        "with --start and --goal, or --tasks with --task. Joint vectors are in the robot's joint order "
        "(joint_1 ... joint_6 for the manutec r2), in rad. Exit code 0: path found and re-checked; 1: the task "
        "cannot be planned (the message names the joint and limit or the colliding bodies); 2: usage error.")
    task = parser.add_argument_group("task")
    task.add_argument("--scene", metavar="FILE",
                      help="scene YAML with the obstacles (a bare name is looked up in config/scenes/, "
                           "e.g. table.yaml)")
    task.add_argument("--start", type=float, nargs="+", metavar="RAD", help="start joint vector [rad]")
    task.add_argument("--goal", type=float, nargs="+", metavar="RAD", help="goal joint vector [rad]")
    task.add_argument("--tasks", type=Path, metavar="FILE",
                      help="task-set YAML (config/tasks/*.yaml); its scene is used unless --scene is given")
    task.add_argument("--task", metavar="NAME", help="name of the task in --tasks")
    add_robot_arguments(parser)
    search = [g for g in parser._action_groups if g.title == "search"][0]
    search.add_argument("--matrix", type=Path, metavar="FILE",
                        help="learned matrix file (written by aastar learn or the node); its current matrix is "
                             "used, with fallback to its initial matrix if the search is exhausted "
                             "(default: the unit matrix)")
    search.add_argument("--anytime", action="store_true",
                        help="keep lowering the inflation after the first solution, reusing the search, until "
                             "--final-epsilon or --timeout")
    out = parser.add_argument_group("output")
    out.add_argument("--verify-step", type=float, default=None, metavar="RAD",
                     help="joint step [rad, inf-norm] of the dense re-check of the path "
                          "(default: a quarter of --check-step)")
    out.add_argument("--json", type=Path, metavar="OUT",
                     help="also write the result (statistics, path, re-check) to this JSON file")


def resolve_scene(name: str) -> Path:
    """Return the scene path for a file name or a bare bundled scene name."""
    from .model import data_path

    path = Path(name)
    if path.is_file():
        return path
    bundled = data_path("config", "scenes", name)
    if path.parent == Path(".") and bundled.is_file():
        return bundled
    raise SceneError(f"scene file not found: {path}" + ("" if path.parent != Path(".") else
                                                       f" (nor {bundled})"))


def _task_from_args(args, robot):
    """Return (scene path, task name, start, goal) from the command line."""
    from .tasks import load_tasks

    if args.tasks is not None:
        if args.start is not None or args.goal is not None:
            raise UsageError("give either --tasks/--task or --start/--goal, not both")
        taskset = load_tasks(args.tasks, robot)
        if args.task is None:
            raise UsageError(f"--tasks needs --task NAME (tasks in {args.tasks}: {', '.join(taskset.names())})")
        found = [t for t in taskset.tasks if t.name == args.task]
        if not found:
            raise TaskError(f"{args.tasks}: no task named {args.task!r} (has {', '.join(taskset.names())})")
        scene = resolve_scene(args.scene) if args.scene else taskset.scene_path
        return scene, args.task, np.array(found[0].start), np.array(found[0].goal)
    if args.task is not None:
        raise UsageError("--task needs --tasks FILE")
    if args.scene is None or args.start is None or args.goal is None:
        raise UsageError("give --scene FILE --start Q... --goal Q... (or --tasks FILE --task NAME)")
    for what in ("start", "goal"):
        values = getattr(args, what)
        if len(values) != robot.dof:
            raise UsageError(f"--{what} needs {robot.dof} values ({', '.join(robot.joint_names)}) [rad], "
                             f"got {len(values)}")
    return resolve_scene(args.scene), None, np.array(args.start), np.array(args.goal)


def load_matrix_arg(path, robot, resolution):
    """Load --matrix for `robot`; refuse a file of other joints (MatrixFileError) or a conflicting --resolution."""
    learned = load_matrix(path, names=robot.joint_names)
    step = matrix_step(learned)
    if resolution is not None and step is not None and not math.isclose(step, resolution, rel_tol=1e-9):
        raise UsageError(f"--resolution {resolution} rad differs from the joint step {step} rad of the initial "
                         f"matrix in {path}; drop --resolution or use another matrix file")
    return learned


def _stats_rows(result, matrix_label, checker, elapsed) -> list:
    return [
        ("success", "yes"),
        ("planning time", f"{result.time:.3f} s"),
        ("first solution", f"{result.solutions[0][0]:.3f} s" if result.solutions else "-"),
        ("solutions", len(result.solutions)),
        ("expansions", result.expansions),
        ("found by", "the search from the start" if result.direction == "forward" else "the search from the goal"),
        ("reference points #r_C", result.reference_points),
        ("path points #P_opt", result.path_points),
        ("path length", f"{path_length(result.path):.3f} rad"),
        ("shortcut path", "off" if result.shortcut_path is None else
         f"{path_length(result.shortcut_path):.3f} rad, {len(result.shortcut_path)} points"),
        ("shortcut", "-" if result.shortcut_path is None else
         f"{result.extra.get('shortcut_checks', 0)} checks, {1000 * result.extra.get('shortcut_time', 0):.1f} ms"),
        ("cost", f"{result.cost:.4f}"),
        ("epsilon proved", _fmt_eps(result.epsilon)),
        ("matrix used", matrix_label),
        ("state checks", result.state_checks),
        ("motion checks", result.motion_checks),
        ("collision time", f"{checker.collision_time:.3f} s"),
        ("termination", result.termination),
        ("total time", f"{elapsed:.3f} s"),
    ]


def run(args: argparse.Namespace) -> int:
    """Run ``aastar plan``; return the exit code."""
    try:
        return _run(args)
    except UsageError as exc:
        print(f"aastar plan: error: {exc}", file=sys.stderr)
        return 2
    except (CommandError, RobotError, SceneError, TaskError, MatrixFileError, InvalidStartError,
            InvalidGoalError) as exc:
        print(f"aastar plan: {exc}", file=sys.stderr)
        return 1


def _run(args) -> int:
    from .planner import JointSpacePlanner
    from .scene import load_scene
    from .verify import verify_path

    check_numbers(args)
    if args.verify_step is not None and not (math.isfinite(args.verify_step) and args.verify_step > 0):
        raise UsageError(f"--verify-step must be > 0 rad, got {args.verify_step}")
    t_total = time.perf_counter()
    robot = load_robot(args)
    scene_path, task_name, start, goal = _task_from_args(args, robot)
    checker = make_checker(args, robot, load_scene(scene_path))
    opts = planner_options(args, anytime=args.anytime)
    if args.matrix is not None:
        matrix = load_matrix_arg(args.matrix, robot, args.resolution)
    else:
        matrix = None
    planner = JointSpacePlanner(robot, checker, matrix, opts)
    learned = matrix if isinstance(matrix, LearnedMatrix) else None

    print(f"aastar plan: {robot.name} ({robot.dof} joints) in {scene_path}"
          + (f", task {task_name!r}" if task_name else ""))
    print(format_table([("start [rad]", " ".join(f"{v:.3f}" for v in start)),
                        ("goal [rad]", " ".join(f"{v:.3f}" for v in goal))]))
    record = {"robot": robot.name, "joints": list(robot.joint_names), "scene": str(scene_path), "task": task_name,
              "start": start.tolist(), "goal": goal.tolist(),
              "matrix_file": None if args.matrix is None else str(args.matrix),
              "matrix_step": None if learned is None else learned.step,
              "options": {"joint_step_rad": opts.joint_step, "epsilon": opts.epsilon,
                          "final_epsilon": opts.final_epsilon, "anytime": opts.anytime, "timeout_s": opts.timeout,
                          "max_expansions": opts.max_expansions, "guide": opts.guide,
                          "check_step_rad": checker.resolution, "margin_m": checker.margin}}
    try:
        result = planner.plan(start, goal)
    except (SearchExhaustedError, BudgetExceededError) as exc:
        kind = "exhausted" if isinstance(exc, SearchExhaustedError) else getattr(exc, "reason", "budget")
        stats = dict(exc.stats)
        print(format_table([("success", "no"), ("termination", kind),
                            *((k.replace("_", " "), v) for k, v in stats.items())]))
        record.update(success=False, termination=kind, error=str(exc), stats=stats)
        _write_json(args.json, record)
        raise CommandError(f"no path found: {exc}") from None
    except AAStarError as exc:
        raise CommandError(str(exc)) from None

    if learned is None:
        label = f"unit ({opts.joint_step:g} rad)"
    else:
        same = learned.best is not None and learned.matrix == learned.best
        label = (f"{args.matrix}: {learned.step} steps learned, current matrix"
                 + (f" = best of step {learned.best_step}" if same else "")
                 + (", fell back to the initial matrix" if result.matrix != "adaptive" else ""))
    print(format_table(_stats_rows(result, label, checker, time.perf_counter() - t_total)))
    report = verify_path(checker, result.final_path, args.verify_step)
    step = args.verify_step if args.verify_step is not None else checker.resolution / 4
    record.update(success=True, stats=result.stats(), solutions=[list(s) for s in result.solutions],
                  path=result.final_path.tolist(), lattice_path=result.path.tolist(), rows=list(result.rows),
                  verify={"ok": report.ok, "samples": report.samples, "step_rad": step, "reason": report.reason})
    _write_json(args.json, record)
    if not report.ok:
        raise CommandError(f"dense re-check at {step:g} rad FAILED after {report.samples} states: {report.reason}")
    print(f"dense re-check: path is within the limits and collision-free at all {report.samples} states "
          f"sampled every {step:g} rad")
    if args.json:
        print(f"wrote {args.json}")
    return 0


def _write_json(path, record) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(plain(record), indent=1, allow_nan=False) + "\n")


def plain(value):
    """Return `value` as strict JSON data (numpy to Python, non-finite floats to None)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
