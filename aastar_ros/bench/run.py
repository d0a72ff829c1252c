"""``aastar bench``: Adaptive AA* against OMPL RRTConnect (and BFS, exact A*, an optimising OMPL planner) on the
same checker, scenes and tasks; optionally through the real node.

Task sets: the bundled ones (config/tasks/*.yaml without *_train), files or folders given, or the workcells of
generated seeds (``--generated --seeds A-B``, written by aastar_ros/bench/workcells.py). Every planner runs on
every task, interleaved (the order rotates per task and repetition), each plan call on the one CollisionChecker
of the scene with fresh counters. With ``--node`` the planner node runs as a child process per task set and is
called through ~/plan like any program would (bench/node_bench.py).

Learned matrices (the "trained" and "same" rows) come from learning rules compared on training tasks, never
the measured ones; that phase runs only when a learned planner is measured.

Every measurement is appended to a record file as it ends (bench/records.py); the tables (bench.json, the
Markdown page, the plots) are built from those records, at the end of a run, when its time budget ends, when it
is interrupted, or later with ``--from-records``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..core import (AAStarError, AdaptiveMatrix, BudgetExceededError, SearchExhaustedError, SearchOptions,
                    breadth_first_search, plan)
from ..robot.checker import SAFE_MARGIN
from .learn import BENCH_RULES, DEFAULT_RULES, LearningRun, learn, rule_label

#: Planner keys in table order, with their labels.
PLANNERS = {
    "bfs": "BFS, unit matrix",
    "astar": "A*, unit matrix, exact (eps 1)",
    "aastar_unit": "AA* before learning (unit matrix)",
    "aastar_unit_noguide": "AA* before learning (unit matrix), workspace guide off",
    "aastar_unit_sampler": "AA* before learning (unit matrix), with the sampling member (RRTConnect in turns)",
    "aastar_trained": "AA* learned on training tasks",
    "aastar_trained_anytime": "AA* learned on training tasks, anytime to budget",
    "aastar_same": "AA* learned on the measured tasks (paper setting)",
    "rrtconnect": "OMPL RRTConnect",
    "ompl_optimal": "OMPL asymptotically optimal",
    "node": "aastar_planner node: whole request (round trip, trajectory included), learning and roadmap off",
    "node_free": "aastar_planner node: request whose straight line is free (round trip)",
}
#: Planners that need the learning phase.
LEARNED = ("aastar_trained", "aastar_trained_anytime", "aastar_same")
#: Planners measured by default on generated workcells: the robot planner's defaults against RRTConnect.
GENERATED_DEFAULT = ("aastar_unit", "rrtconnect")


@dataclass(frozen=True)
class BenchOptions:
    """Settings of one benchmark run (times in seconds, angles in radians).

    repetitions: measured runs of every planner on every task (interleaved).
    seed: seed of OMPL (one per process) and of the generated training tasks.
    budget_s: time budget of a first-solution plan call (AA*, A*, BFS, RRTConnect, a node request).
    anytime_budget_s: budget of the anytime AA* call and of the optimising OMPL planner.
    bfs_max_expansions, astar_max_expansions: expansion budgets of BFS and exact A*.
    learning_steps: updates per learning run; learn_budget_s: budget of each plan call while learning.
    train_per_task, train_jitter_rad: generated training tasks: per measured task, this many copies of its start
        and goal moved by a uniform offset in [-jitter, +jitter] per joint (used when no <name>_train.yaml exists).
    train_augment: jittered copies added per task of a <name>_train.yaml (the bundled window and shelf training
        sets have 3 tasks each).
    rules: names of learning rules (learn.DEFAULT_RULES) compared on the training tasks; the best is used
        (default learn.BENCH_RULES; the defaults take about 10 min on 2 cores).
    ompl_optimal: OMPL optimising planner (ompl_planners.PLANNERS key).
    simplify_time_s: budget of OMPL's path simplifier (also applied to AA* paths for a like-for-like column).
    joint_step_rad, epsilon: AA* unit-matrix step and starting epsilon (defaults of the robot planner).
    margin_m: obstacle margin of the one checker every planner uses (default: the node's, checker.SAFE_MARGIN, under
        which a motion whose samples are valid is contact-free). The dense re-check of every path looks for contact
        (margin 0) at a quarter of the resolution.
    save_paths: keep every raw and simplified path [rad] in the records ("path", "simplified").
    time_budget_s: wall-clock budget of the whole run [s]: no plan starts after it (None: no budget).
    fixed_cost: with the node, also measure the fixed-cost rows per task set (bench/fixed_cost.py: an rclpy echo
        service, a free line, a new and a repeated task with the roadmap on, the node's phase times).
    """

    repetitions: int = 3
    seed: int = 1
    budget_s: float = 30.0
    anytime_budget_s: float = 2.0
    bfs_max_expansions: int = 2000
    astar_max_expansions: int = 10000
    learning_steps: int = 6
    learn_budget_s: float = 5.0
    train_per_task: int = 2
    train_jitter_rad: float = 0.15
    train_augment: int = 3
    rules: tuple = BENCH_RULES
    ompl_optimal: str = "bitstar"
    simplify_time_s: float = 0.5
    joint_step_rad: float | None = None
    epsilon: float | None = None
    margin_m: float = SAFE_MARGIN
    save_paths: bool = False
    time_budget_s: float | None = None
    fixed_cost: bool = True


QUICK = dict(repetitions=1, budget_s=2.0, anytime_budget_s=0.5, bfs_max_expansions=300, astar_max_expansions=1500,
             learning_steps=2, learn_budget_s=2.0, train_per_task=1, rules=("paper", "all_inc2_cap10"),
             simplify_time_s=0.2)


def bundled_task_files() -> list[Path]:
    """Return the bundled measured task sets (config/tasks/*.yaml without *_train.yaml)."""
    from ..paths import config_dir

    folder = config_dir() / "tasks"
    return sorted(p for p in folder.glob("*.yaml") if not p.stem.endswith("_train"))


def planner_backend(planner) -> str:
    """Return which search and which checks `planner` (a JointSpacePlanner) runs, e.g. "search native, checks native".

    "native" is the compiled extension (aastar_native), "python" the reference. The planner's search backend
    ("auto" by default) is resolved the way the core resolves it for every plan; the checks are its checker's.
    """
    from ..core.run import search_backend
    from ..core.search import Search

    search = "python" if search_backend(getattr(planner.options, "backend", "python")) is Search else "native"
    return f"search {search}, checks {getattr(planner.checker, 'backend', 'python')}"


# -- machine and versions ------------------------------------------------------------------------------------------

def machine_info() -> dict:
    """Return the CPU model, core count, OS, Python and the load average of this machine."""
    import platform

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load = None
    return {"cpu": cpu, "nproc": os.cpu_count(), "os": platform.platform(), "python": platform.python_version(),
            "load_average": load}


def versions() -> dict:
    """Return the versions of the packages the benchmark depends on, and the git commit."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist in ("numpy", "scipy", "pin", "coal", "ompl", "matplotlib"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    try:
        import subprocess

        root = Path(__file__).resolve().parents[2]
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                                timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "aastar_ros"], cwd=root, capture_output=True,
                               text=True, timeout=5).stdout.strip()
        out["aastar_ros"] = (commit + ("+local changes" if dirty else "")) or None
    except (OSError, subprocess.SubprocessError):
        out["aastar_ros"] = None
    return out


# -- tasks ---------------------------------------------------------------------------------------------------------

def _jittered(tasks, copies: int, jitter: float, checker, rng: np.random.Generator, tag: str) -> list:
    """Return `copies` copies of every task with start and goal moved by U(-jitter, jitter) per joint (valid only)."""
    from ..robot.tasks import Task

    robot = checker.robot
    out = []
    for task in tasks:
        for copy in range(copies):
            pair = []
            for q in (task.start, task.goal):
                for _ in range(200):
                    cand = np.clip(np.asarray(q) + rng.uniform(-jitter, jitter, robot.dof), robot.lower, robot.upper)
                    if checker.explain(cand) is None:
                        pair.append(tuple(float(v) for v in np.round(cand, 4)))
                        break
            if len(pair) == 2:
                out.append(Task(f"{task.name}~{tag}{copy}", pair[0], pair[1]))
    return out


def training_tasks(task_file: Path, tasks, checker, options: BenchOptions, rng: np.random.Generator):
    """Return (training tasks, description): <stem>_train.yaml beside the file, else jittered copies.

    With options.train_augment > 0, that many jittered copies of every task of the training file are added
    (copies of training tasks only, never of the measured ones).
    """
    from ..robot.tasks import load_tasks

    sibling = task_file.with_name(task_file.stem + "_train.yaml")
    jit = options.train_jitter_rad
    if sibling.is_file():
        ts = list(load_tasks(sibling, checker.robot, checker).tasks)
        source = f"file {sibling.name}"
        if options.train_augment > 0:
            ts += _jittered(ts, options.train_augment, jit, checker, rng, "aug")
            source += (f" ({len(ts)} tasks with {options.train_augment} copies per task, start and goal moved "
                       f"by U(-{jit:g}, {jit:g}) rad per joint)")
        checker.reset_counters()
        return ts, source
    out = _jittered(tasks, options.train_per_task, jit, checker, rng, "train")
    checker.reset_counters()
    return out, (f"generated: {options.train_per_task} per measured task, start and goal moved by "
                 f"U(-{jit:g}, {jit:g}) rad per joint, valid states only")


# -- one plan call per planner ------------------------------------------------------------------------------------

def _path_hash(path) -> str | None:
    if path is None:
        return None
    return hashlib.sha1(np.ascontiguousarray(np.asarray(path, dtype=float)).tobytes()).hexdigest()[:16]


def _length(path) -> float | None:
    from ..core import path_length

    return None if path is None else path_length(path)


class SceneBench:
    """Everything of one task set: checker, planners, learned matrices."""

    def __init__(self, task_file: Path, robot, options: BenchOptions, rng):
        from ..robot.checker import CollisionChecker
        from ..robot.planner import JointSpacePlanner, PlannerOptions
        from ..robot.tasks import load_tasks
        from .ompl_planners import OmplJointPlanner
        from .workcells import free_task_file

        self.file = Path(task_file)
        self.options = options
        self.robot = robot
        plain = load_tasks(self.file, robot)
        self.checker = CollisionChecker(robot, plain.scene(), margin=options.margin_m)
        # Margin 0: the dense re-check looks for contact; with the Python checks, whatever the planners run on.
        self.contact = CollisionChecker(robot, plain.scene(), backend="python")
        self.taskset = load_tasks(self.file, robot, self.checker)
        self.tasks = list(self.taskset.tasks)
        self.scene = self.taskset.scene_path.stem
        self.name = self.file.stem
        self.kind, self.seed = self.taskset.kind, self.taskset.seed
        free = free_task_file(self.file)
        self.free_tasks = list(load_tasks(free, robot, self.checker).tasks) if free is not None else []
        base = PlannerOptions()
        self.planner_options = replace(
            base, joint_step=options.joint_step_rad if options.joint_step_rad is not None else base.joint_step,
            epsilon=options.epsilon if options.epsilon is not None else base.epsilon)
        self.unit = JointSpacePlanner.unit_matrix(robot, self.planner_options.joint_step)
        self._planner_cls = JointSpacePlanner
        self.ompl = OmplJointPlanner(self.checker)
        self._rng = rng
        self._train = None
        self.matrices: dict[str, AdaptiveMatrix] = {"aastar_unit": self.unit}
        self.learning: dict[str, LearningRun] = {}
        self.backend = planner_backend(self.planner(self.unit))

    @property
    def train(self) -> list:
        """Return the training tasks (made on first use, from the generator given at construction)."""
        if self._train is None:
            self._train = training_tasks(self.file, self.tasks, self.checker, self.options, self._rng)
        return self._train[0]

    @property
    def train_source(self) -> str:
        """Return where the training tasks come from."""
        self.train
        return self._train[1]

    def warm_up(self) -> None:
        """Build the scene's workspace grid untimed (the node builds it when its scene is set)."""
        if self.planner_options.guide and self.tasks:
            self.planner(self.unit).guide(self.tasks[0].goal)
            self.checker.reset_counters()

    def base_record(self, key: str, task) -> dict:
        """Return the record of planner `key` on `task` before it is measured (every field, none filled)."""
        return {"planner": key, "task_set": self.name, "scene": self.scene, "type": self.kind, "seed": self.seed,
                "task": task.name, "success": False, "time": None, "first_time": None, "expansions": None,
                "state_checks": None, "motion_checks": None, "collision_time": None, "path_length": None,
                "path_points": None, "epsilon": None, "cost": None, "simplified_length": None,
                "simplify_time": None, "path_valid": None, "simplified_valid": None, "termination": None,
                "matrix_used": None, "error": None, "path_sha": None, "lattice_length": None,
                "shortcut_time": None, "shortcut_cut": None, "direction": None, "backend": None}

    def planner(self, matrix, **overrides):
        """Return the robot layer's JointSpacePlanner with `matrix` on this scene's checker."""
        opts = replace(self.planner_options, **overrides)
        return self._planner_cls(self.robot, self.checker, matrix, opts)

    def learner(self, learned):
        return self.planner(learned, timeout=self.options.learn_budget_s, anytime=False)

    # -- measured calls --------------------------------------------------------------------------------------------
    def run(self, key: str, task) -> dict:
        """Plan `task` with planner `key`; return its record (never raises for a planner failure)."""
        opts, checker = self.options, self.checker
        rec = self.base_record(key, task)
        if key.startswith("aastar"):
            rec["backend"] = self.backend
        checker.reset_counters()
        t0 = time.perf_counter()
        path = simplified = None
        try:
            if key in ("rrtconnect", "ompl_optimal"):
                from .ompl_planners import OmplOptions

                name = "rrtconnect" if key == "rrtconnect" else opts.ompl_optimal
                limit = opts.budget_s if key == "rrtconnect" else opts.anytime_budget_s
                res = self.ompl.plan(task.start, task.goal, OmplOptions(planner=name, time_limit_s=limit,
                                                                        simplify_time_s=opts.simplify_time_s))
                rec.update(success=res.success, time=res.time, first_time=res.time if key == "rrtconnect" else None,
                           expansions=res.vertices, state_checks=res.state_checks, motion_checks=res.motion_checks,
                           collision_time=res.collision_time,
                           termination=res.status, matrix_used=res.planner)
                if res.success:
                    path = res.path
                    simplified = res.simplified
                    rec.update(simplify_time=res.simplify_time, simplified_length=_length(res.simplified),
                               simplified_valid=bool(self._verify(res.simplified)))
                else:
                    rec["error"] = f"no exact solution within {limit:g} s ({res.status})"
            else:
                result = self._search(key, task)
                elapsed = time.perf_counter() - t0
                path = result.final_path
                # Single pass: the answer (shortcut included) is the first solution. Anytime: the first search
                # solution's time; its path is the final one.
                first = result.solutions[0][0] if key == "aastar_trained_anytime" and result.solutions else result.time
                rec.update(success=True, time=result.time if key != "aastar_trained_anytime" else elapsed,
                           first_time=first, expansions=result.expansions, state_checks=checker.state_checks,
                           motion_checks=checker.motion_checks, collision_time=checker.collision_time,
                           epsilon=None if math.isnan(result.epsilon) else result.epsilon, cost=result.cost,
                           termination=result.termination, matrix_used=result.matrix,
                           path_points=int(result.path_points), lattice_length=_length(result.path),
                           shortcut_time=result.extra.get("shortcut_time"),
                           shortcut_cut=result.extra.get("shortcut_cut"), direction=result.direction)
        except (BudgetExceededError, SearchExhaustedError) as exc:
            rec.update(time=time.perf_counter() - t0, expansions=int(exc.stats.get("expansions", 0)),
                       state_checks=checker.state_checks, motion_checks=checker.motion_checks,
                       collision_time=checker.collision_time, error=f"{type(exc).__name__}: {exc}",
                       termination=getattr(exc, "reason", "exhausted"))
        if path is not None:
            if rec["path_points"] is None:
                rec["path_points"] = int(len(path))
            rec.update(path_length=_length(path), path_sha=_path_hash(path),
                       path_valid=bool(self._verify(path)))
            if key not in ("rrtconnect", "ompl_optimal") and opts.simplify_time_s > 0:
                simplified, spent = self.ompl.simplify(path, opts.simplify_time_s)
                rec.update(simplified_length=_length(simplified), simplify_time=spent,
                           simplified_valid=bool(self._verify(simplified)))
        if opts.save_paths:
            rec["path"] = None if path is None else np.asarray(path).tolist()
            rec["simplified"] = None if simplified is None else np.asarray(simplified).tolist()
        return rec

    def _verify(self, path):
        from ..robot.verify import verify_path

        return verify_path(self.contact, path, step=self.checker.resolution / 4)

    def _search(self, key: str, task):
        opts, checker = self.options, self.checker
        if key == "bfs":
            return breadth_first_search(self.unit, task.start, task.goal, checker.is_state_valid,
                                        checker.is_motion_valid, max_expansions=opts.bfs_max_expansions,
                                        timeout=opts.budget_s)
        if key == "astar":
            return plan(self.unit, task.start, task.goal, checker.is_state_valid, checker.is_motion_valid,
                        SearchOptions(epsilon=1.0, max_expansions=opts.astar_max_expansions, timeout=opts.budget_s))
        if key == "aastar_trained_anytime":
            return self.planner(self.matrices["aastar_trained"], anytime=True,
                                timeout=opts.anytime_budget_s).plan(task.start, task.goal)
        if key == "aastar_unit_sampler":
            return self.planner(self.unit, anytime=False, timeout=opts.budget_s, sampler=True).plan(task.start,
                                                                                                   task.goal)
        if key == "aastar_unit_noguide":
            return self.planner(self.unit, anytime=False, timeout=opts.budget_s, guide=False).plan(task.start,
                                                                                                   task.goal)
        return self.planner(self.matrices[key], anytime=False, timeout=opts.budget_s).plan(task.start, task.goal)


# -- statistics ----------------------------------------------------------------------------------------------------

def _median(values):
    values = [float(v) for v in values if v is not None and np.isfinite(float(v))]
    return float(np.median(values)) if values else None


def _p95(values):
    values = [v for v in values if v is not None]
    return float(np.percentile(values, 95)) if values else None


def summarise(records: list[dict], planners=PLANNERS) -> list[dict]:
    """Return one summary row per (task set or "all", planner): success rate, medians and 95th percentiles.

    Times, counts and lengths are over the successful runs; the success rate over all runs.
    """
    rows = []
    groups = sorted({r["task_set"] for r in records})
    for group in groups + ["all"]:
        for key in planners:
            recs = [r for r in records if r["planner"] == key and (group == "all" or r["task_set"] == group)]
            if not recs:
                continue
            ok = [r for r in recs if r["success"]]
            coll = sum(r["collision_time"] or 0.0 for r in ok)
            spent = sum(r["time"] or 0.0 for r in ok) if any(r["collision_time"] is not None for r in ok) else 0.0
            rows.append({
                "group": group, "planner": key, "runs": len(recs), "solved": len(ok),
                "success_rate": len(ok) / len(recs),
                "time_median": _median([r["time"] for r in ok]), "time_p95": _p95([r["time"] for r in ok]),
                "first_time_median": _median([r["first_time"] for r in ok]),
                "expansions_median": _median([r["expansions"] for r in ok]),
                "checks_median": _median([r["state_checks"] for r in ok]),
                "length_median": _median([r["path_length"] for r in ok]),
                "simplified_median": _median([r["simplified_length"] for r in ok]),
                "points_median": _median([r["path_points"] for r in ok]),
                "epsilon_median": _median([r["epsilon"] for r in ok]),
                "collision_share": coll / spent if spent > 0 else None,
                "raw_invalid": sum(r["path_valid"] is False for r in ok),
                "simplified_invalid": sum(r["simplified_valid"] is False for r in ok),
            })
    return rows


def _per_task(records, key, field_name, reducer=_median):
    out = {}
    for r in records:
        if r["planner"] == key and r["success"] and r[field_name] is not None:
            out.setdefault((r["task_set"], r["task"]), []).append(r[field_name])
    return {k: reducer(v) for k, v in out.items()}


def targets(records: list[dict]) -> list[dict]:
    """Evaluate issue 5's targets on the records; each row: target, measured, goal, met."""
    rows = []
    rrt_time = _median([r["time"] for r in records if r["planner"] == "rrtconnect" and r["success"]])
    aa_time = _median([r["first_time"] for r in records if r["planner"] == "aastar_trained" and r["success"]])
    if rrt_time and aa_time:
        rows.append({"target": "median first-solution time, AA* trained vs RRTConnect",
                     "measured": f"{aa_time * 1e3:.1f} ms vs {rrt_time * 1e3:.1f} ms ({aa_time / rrt_time:.2f}x)",
                     "goal": "<= 1.0x", "met": aa_time <= rrt_time})
    aa_len = _per_task(records, "aastar_trained", "path_length")
    rrt_raw = _per_task(records, "rrtconnect", "path_length")
    common = [k for k in aa_len if k in rrt_raw]
    if common:
        ratio = float(np.median([aa_len[k] / rrt_raw[k] for k in common]))
        lattice = _per_task(records, "aastar_trained", "lattice_length")
        both = [k for k in common if k in lattice]
        note = (f" (lattice path before the shortcut: {np.median([lattice[k] / rrt_raw[k] for k in both]):.2f})"
                if both else "")
        rows.append({"target": "first path length, AA* trained / RRTConnect raw (median over tasks)",
                     "measured": f"{ratio:.2f}{note}", "goal": "<= 0.70", "met": ratio <= 0.70})
    any_len = _per_task(records, "aastar_trained_anytime", "path_length")
    rrt_simp = _per_task(records, "rrtconnect", "simplified_length")
    common = [k for k in any_len if k in rrt_simp]
    if common:
        ratio = float(np.median([any_len[k] / rrt_simp[k] for k in common]))
        worst = float(np.max([any_len[k] / rrt_simp[k] for k in common]))
        rows.append({"target": "anytime path length / RRTConnect simplified (median, worst task)",
                     "measured": f"{ratio:.2f}, {worst:.2f}", "goal": "<= 1.00", "met": worst <= 1.0})
    rrt_ok = {(r["task_set"], r["task"], r["rep"]) for r in records if r["planner"] == "rrtconnect" and r["success"]}
    aa_ok = {(r["task_set"], r["task"], r["rep"]) for r in records if r["planner"] == "aastar_trained" and r["success"]}
    if rrt_ok and any(r["planner"] == "aastar_trained" for r in records):
        missed = len(rrt_ok - aa_ok)
        rows.append({"target": "AA* trained success where RRTConnect succeeds",
                     "measured": f"{len(rrt_ok) - missed}/{len(rrt_ok)}", "goal": "100 %", "met": missed == 0})
    for scene in sorted({r["scene"] for r in records}):
        if scene not in ("table", "window"):
            continue
        sel = [r for r in records if r["scene"] == scene]
        unit_x = _median([r["expansions"] for r in sel if r["planner"] == "aastar_unit" and r["success"]])
        tr_x = _median([r["expansions"] for r in sel if r["planner"] == "aastar_trained" and r["success"]])
        unit_t = _median([r["time"] for r in sel if r["planner"] == "aastar_unit" and r["success"]])
        tr_t = _median([r["time"] for r in sel if r["planner"] == "aastar_trained" and r["success"]])
        if unit_x and tr_x:
            rows.append({"target": f"{scene}: median expansions unit / trained",
                         "measured": f"{unit_x / tr_x:.2f}x", "goal": ">= 10x", "met": unit_x / tr_x >= 10})
        if unit_t and tr_t:
            rows.append({"target": f"{scene}: median time unit / trained",
                         "measured": f"{unit_t / tr_t:.2f}x", "goal": ">= 5x", "met": unit_t / tr_t >= 5})
    ok = [r for r in records if r["planner"] == "aastar_trained" and r["success"]]
    spent = sum(r["time"] for r in ok)
    if spent > 0:
        outside = 1.0 - sum(r["collision_time"] for r in ok) / spent
        per_plan = _median([1.0 - r["collision_time"] / r["time"] for r in ok if r["time"]])
        rows.append({"target": "AA* trained: share of plan time outside Pinocchio/Coal collision calls",
                     "measured": f"{outside * 100:.0f} % of the summed time (median plan: {per_plan * 100:.0f} %)",
                     "goal": "< 50 %", "met": outside < 0.5})
    # A run that met its time budget (a timeout, or a shortcut the deadline stopped) depends on the machine's
    # speed, not on the request: its (planner, task) pair is left out and counted.
    shas, timed = {}, set()
    for r in records:
        if r["planner"].startswith("aastar") and r["planner"] != "aastar_trained_anytime":
            pair = (r["planner"], r["task_set"], r["task"])
            if not r["success"] or r.get("shortcut_cut"):
                timed.add(pair)
            else:
                shas.setdefault(pair, set()).add(r["path_sha"])
    for pair in timed:
        shas.pop(pair, None)
    if shas:
        varying = sum(len(v) > 1 for v in shas.values())
        left = f"; {len(timed)} left out: a run ended at its time budget" if timed else ""
        rows.append({"target": "AA* paths identical across repetitions (single-pass rows)",
                     "measured": f"{len(shas) - varying}/{len(shas)} (planner, task) pairs{left}",
                     "goal": "all", "met": varying == 0})
    return rows


#: Issue 3's limits on the median time to the first solution after learning, per scene [s].
FIRST_SOLUTION_LIMITS_S = {"free": 0.5, "table": 0.5, "window": 2.0, "shelf": 2.0}


def targets_issue3(records: list[dict], budget_s: float) -> list[dict]:
    """Evaluate issue 3's targets on the records (per scene, AA* learned on the training tasks)."""
    rows = []
    scenes = sorted({r["scene"] for r in records})
    for key, label in (("aastar_trained", "trained"), ("aastar_same", "learned on the measured tasks")):
        for scene in scenes:
            sel = [r for r in records if r["scene"] == scene]
            unit_x = _median([r["expansions"] for r in sel if r["planner"] == "aastar_unit" and r["success"]])
            tr_x = _median([r["expansions"] for r in sel if r["planner"] == key and r["success"]])
            if unit_x and tr_x:
                rows.append({"target": f"{scene}: median expansions unit / {label}",
                             "measured": f"{unit_x / tr_x:.2f}x ({unit_x:.0f} / {tr_x:.0f})", "goal": ">= 5x",
                             "met": unit_x / tr_x >= 5})
    trained = [r for r in records if r["planner"] == "aastar_trained"]
    if trained:
        solved = sum(r["success"] for r in trained)
        invalid = sum(r["success"] and r["path_valid"] is False for r in trained)
        rows.append({"target": f"AA* trained: bundled tasks solved within the {budget_s:g} s budget (all runs)",
                     "measured": f"{solved}/{len(trained)}", "goal": "all, budget 30 s",
                     "met": solved == len(trained) and budget_s <= 30})
        rows.append({"target": "AA* trained: paths failing the dense re-check", "measured": str(invalid),
                     "goal": "0", "met": invalid == 0})
    for scene in scenes:
        limit = FIRST_SOLUTION_LIMITS_S.get(scene)
        sel = [r for r in trained if r["scene"] == scene and r["success"]]
        first = _median([r["first_time"] for r in sel])
        if limit is not None and first is not None:
            rows.append({"target": f"{scene}: median time to first solution, AA* trained",
                         "measured": f"{first * 1e3:.0f} ms", "goal": f"< {limit:g} s", "met": first < limit})
    for scene in scenes:
        sel = [r for r in records if r["planner"] == "aastar_trained_anytime" and r["scene"] == scene
               and r["success"]]
        eps = _median([r["epsilon"] for r in sel])
        if eps is not None:
            rows.append({"target": f"{scene}: median eps at the end of the anytime budget", "measured": f"{eps:.2f}",
                         "goal": "report", "met": None})
    return rows


# -- driver --------------------------------------------------------------------------------------------------------

def choose_rule(scenes: list[SceneBench], runs: dict) -> str:
    """Return the rule whose best matrices fail the fewest training tasks, then cost fewest expansions.

    Expansions are compared as the geometric mean over task sets of (best / step 0), so one scene's large
    counts do not drown the others.
    """
    def score(name):
        unsolved, logs = 0, []
        for sb in scenes:
            run = runs[name][sb.name]
            best, first = run.best_entry(), run.curve[0]
            unsolved += best.get("failed", best["tasks"] - best["solved"])
            logs.append(math.log(max(best["expansions"], 1) / max(first["expansions"], 1)))
        return (unsolved, float(np.mean(logs)))
    return min(runs, key=lambda n: (score(n), list(runs).index(n)))


class _Stop(Exception):
    """The run's time budget ended: no further plan starts."""


def node_record(sb: SceneBench, session, key: str, task, options: BenchOptions) -> dict:
    """Send `task` to the node of `session`; return its record (round trip as "time", never raises for a failure)."""
    from aastar_interfaces.srv import PlanPath

    from .node_bench import code_name, replay_check

    rec = sb.base_record(key, task)
    rec.update(roundtrip=None, node_planning_time=None, error_code=None, validity_checks=None,
               trajectory_points=None, trajectory_valid=None, trajectory_duration=None)
    response, roundtrip = session.request(task.start, task.goal, options.budget_s)
    rec.update(time=roundtrip, roundtrip=roundtrip)
    if response is None:
        rec["error"] = f"no answer within {options.budget_s + 30.0:g} s"
        return rec
    rec.update(node_planning_time=float(response.planning_time), error_code=code_name(response.error_code),
               expansions=int(response.expansions), path_points=int(response.path_points),
               validity_checks=int(response.validity_checks), cost=float(response.path_cost),
               epsilon=float(response.epsilon), matrix_used=response.matrix_used,
               answered_by=response.answered_by)
    if response.error_code != PlanPath.Response.SUCCESS:
        rec["error"] = response.message
        return rec
    points = response.trajectory.points
    ok, why, length = replay_check(response.trajectory, task, sb.contact, sb.checker.resolution / 4)
    last = points[-1].time_from_start
    rec.update(success=True, trajectory_points=len(points), trajectory_valid=ok, path_valid=ok, path_length=length,
               trajectory_duration=last.sec + last.nanosec * 1e-9, error=None if ok else f"replay re-check: {why}")
    return rec


def run_bench(task_files, options: BenchOptions, out_dir: Path, command: str, planners=tuple(PLANNERS),
              progress: bool = True, log=print, records_path: Path | None = None, markdown_path: Path | None = None,
              domain_id: int | None = None) -> dict:
    """Run the benchmark; append records as they end; write bench.json, the Markdown page and the plots.

    Return the report dict (build_report of the records). A KeyboardInterrupt stops the run (the plan in progress
    is lost) and an error stops it too (a node that does not start): the tables of every finished plan are still
    written, and report["stopped"] says why ("interrupted", "failed: ...").
    """
    from tqdm import tqdm

    from ..robot.model import RobotModel
    from .ompl_planners import ompl_version, seed_ompl
    from .records import RecordLog
    from .seeds import format_seeds, range_label

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.time()
    seed_ompl(options.seed)
    rng = np.random.default_rng(options.seed)
    robot = RobotModel.manutec_r2()
    scenes = [SceneBench(Path(f), robot, options, rng) for f in task_files]
    learned = any(k in planners for k in LEARNED)
    with_node = "node" in planners
    keys = [k for k in PLANNERS if k in planners and k != "node_free"]
    if learned:
        for sb in scenes:
            if not sb.train:
                raise SystemExit(f"{sb.file}: no valid training task could be generated")
    records_path = Path(records_path) if records_path is not None else out_dir / "records.jsonl"
    book = RecordLog(records_path)
    if book.moved is not None:
        log(f"aastar bench: the earlier record file {records_path} was moved to {book.moved}")
    seeds = [sb.seed for sb in scenes]
    book.write("run", format=1, command=command,
               started=time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)), machine=machine_info(),
               versions={**versions(), "ompl_wheel": ompl_version()},
               backend=scenes[0].backend if scenes else None,
               options={**asdict(options), "rules": list(options.rules)},
               planner_options=asdict(scenes[0].planner_options) if scenes else {},
               checker={"resolution_rad": scenes[0].checker.resolution, "margin_m": scenes[0].checker.margin,
                        "recheck_margin_m": scenes[0].contact.margin} if scenes else {},
               seeds={"ompl": options.seed, "training_tasks": options.seed,
                      "workcells": format_seeds([s for s in seeds if s is not None]) or None,
                      "range": range_label(seeds)},
               planners={k: PLANNERS[k] for k in keys + (["node_free"] if with_node else [])},
               records_file=str(records_path),
               rules={name: {"label": rule_label(DEFAULT_RULES[name]), **DEFAULT_RULES[name].to_dict()}
                      for name in options.rules} if learned else {})
    for sb in scenes:
        book.write("task_set", name=sb.name, file=str(sb.file), scene=sb.scene, type=sb.kind, seed=sb.seed,
                   tasks=[t.name for t in sb.tasks], free_tasks=[t.name for t in sb.free_tasks])

    def check_budget():
        if _SIGNALLED:
            # A signal whose KeyboardInterrupt a planner's callback swallowed (a checker called from OMPL) still ends
            # the run before the next plan.
            raise KeyboardInterrupt
        if options.time_budget_s is not None and time.time() - started >= options.time_budget_s:
            raise _Stop()

    stopped, client, session, echo = "done", None, None, None
    try:
        if learned:
            _learning_phase(scenes, options, book, progress, check_budget)
        if any(k.startswith("aastar") for k in keys):
            for sb in scenes:
                sb.warm_up()
        if with_node:
            from ..node.ros_env import domain_id_from_env
            from .node_bench import NodeClient

            client = NodeClient(domain_id if domain_id is not None else domain_id_from_env(), out_dir / "ros_log")
        total = options.repetitions * sum(len(sb.tasks) * len(keys) + (len(sb.free_tasks) if with_node else 0)
                                          for sb in scenes)
        # With the node, one task set after the other (a node process per set); else repetition after repetition.
        order = ([(rep, sb) for sb in scenes for rep in range(options.repetitions)] if with_node
                 else [(rep, sb) for rep in range(options.repetitions) for sb in scenes])
        with tqdm(total=total, desc="planning", unit="plan", disable=not progress, file=sys.stderr) as bar:
            for rep, sb in order:
                if with_node and (session is None or session[0] is not sb):
                    if session is not None:
                        session[1].close()
                        session = None
                    check_budget()
                    session = (sb, _open_session(client, sb, out_dir, options))
                for t_index, task in enumerate(sb.tasks):
                    shift = (rep + t_index) % len(keys)
                    for key in keys[shift:] + keys[:shift]:
                        check_budget()
                        rec = node_record(sb, session[1], key, task, options) if key == "node" else sb.run(key, task)
                        book.write("plan", rep=rep, ended_s=time.time() - started, **rec)
                        bar.update(1)
                if with_node:
                    for task in sb.free_tasks:
                        check_budget()
                        rec = node_record(sb, session[1], "node_free", task, options)
                        book.write("plan", rep=rep, ended_s=time.time() - started, **rec)
                        bar.update(1)
                if with_node and options.fixed_cost and rep == 0:
                    from .fixed_cost import Echo, measure_task_set

                    session[1].close()    # one planner node at a time
                    session = None
                    if echo is None:
                        echo = Echo(client, out_dir / "ros_log" / "aastar_echo.log")
                    measure_task_set(sb, client, echo, out_dir, options.budget_s,
                                     lambda **rec: book.write("fixed", ended_s=time.time() - started, **rec),
                                     check_budget)
    except _Stop:
        stopped = "time budget"
        log(f"aastar bench: time budget of {options.time_budget_s:g} s reached; no further plan was started")
    except KeyboardInterrupt:
        stopped = "interrupted"
        log("aastar bench: interrupted; the tables hold every finished plan")
    except Exception as exc:  # noqa: BLE001 - keep what was measured, then say why the run ended
        import traceback

        stopped = f"failed: {type(exc).__name__}: {exc}"
        log(f"aastar bench: the run stopped on an error; the tables hold every finished plan\n"
            f"{traceback.format_exc()}")
    finally:
        if session is not None:
            session[1].close()
        if echo is not None:
            echo.close()
        if client is not None:
            client.close()
        book.write("end", wall_time_s=time.time() - started, stopped=stopped,
                   plans=sum(1 for line in book.lines if line["kind"] == "plan"),
                   load_average=machine_info()["load_average"])
        book.close()
    report = build_report(book.lines)
    write_outputs(report, out_dir, markdown_path)
    return report


def _open_session(client, sb: SceneBench, out_dir: Path, options: BenchOptions):
    """Start the node on the scene of `sb` and send it one untimed request (its first pays for lazy imports)."""
    from .node_bench import NodeSession

    session = NodeSession(client, sb.taskset.scene_path, out_dir / "node" / f"{sb.name}_matrix.json", sb.name)
    warm = sb.free_tasks[0] if sb.free_tasks else sb.tasks[0]
    session.request(warm.start, warm.goal, options.budget_s)
    return session


def _learning_phase(scenes, options: BenchOptions, book, progress: bool, check_budget) -> None:
    """Compare the learning rules on the training tasks, choose one, learn it on the measured tasks too."""
    from tqdm import tqdm

    for sb in scenes:
        book.write("training", task_set=sb.name, source=sb.train_source, tasks=[asdict(t) for t in sb.train])
    rules = {name: DEFAULT_RULES[name] for name in options.rules}
    steps = options.learning_steps
    total_learn = (len(rules) + 1) * len(scenes) * (steps + 1)
    runs: dict = {name: {} for name in rules}
    with tqdm(total=total_learn, desc="learning", unit="step", disable=not progress, file=sys.stderr) as bar:
        for name, rule in rules.items():
            for sb in scenes:
                check_budget()
                rule_k = replace(rule, keep_best_by="expansions")
                run = runs[name][sb.name] = learn(sb.learner, sb.unit, sb.train, rule_k, steps, bar)
                book.write("learning", task_set=sb.name, which="rule", rule=name, run=_run_dict(run),
                           weights=run.best.weights.tolist())
        chosen = choose_rule(scenes, runs)
        book.write("chosen_rule", rule=chosen)
        for sb in scenes:
            sb.learning["trained"] = runs[chosen][sb.name]
            sb.matrices["aastar_trained"] = runs[chosen][sb.name].best
        for sb in scenes:
            check_budget()
            rule_k = replace(rules[chosen], keep_best_by="expansions")
            sb.learning["same"] = learn(sb.learner, sb.unit, sb.tasks, rule_k, steps, bar)
            sb.matrices["aastar_same"] = sb.learning["same"].best
            book.write("learning", task_set=sb.name, which="same", rule=chosen, run=_run_dict(sb.learning["same"]),
                       weights=sb.matrices["aastar_same"].weights.tolist())


def build_report(lines: list[dict], torn: int = 0) -> dict:
    """Return the report (options, records, summaries, targets) of the lines of a record file."""
    from .compare import per_type, targets_issue13
    from .fixed_cost import summarise as fixed_summary
    from .fixed_cost import targets_issue22

    head = {k: v for k, v in lines[0].items() if k != "kind"}
    sets = {line["name"]: {k: v for k, v in line.items() if k not in ("kind", "name")}
            for line in lines if line["kind"] == "task_set"}
    records = [{k: v for k, v in line.items() if k != "kind"} for line in lines if line["kind"] == "plan"]
    chosen = next((line["rule"] for line in reversed(lines) if line["kind"] == "chosen_rule"), None)
    learning: dict = {}
    for line in lines:
        if line["kind"] == "training":
            learning.setdefault(line["task_set"], {"rules": {}, "rule_weights": {}}).update(
                training_source=line["source"], training_tasks=line["tasks"])
        elif line["kind"] == "learning":
            info = learning.setdefault(line["task_set"], {"rules": {}, "rule_weights": {}})
            if line["which"] == "rule":
                info["rules"][line["rule"]] = line["run"]
                info["rule_weights"][line["rule"]] = line["weights"]
            else:
                info["same"] = line["run"]
                info["same_weights"] = line["weights"]
    for info in learning.values():
        if chosen in info["rule_weights"]:
            info["trained_weights"] = info["rule_weights"][chosen]
    end = next((line for line in reversed(lines) if line["kind"] == "end"), None)
    fixed = [{k: v for k, v in line.items() if k != "kind"} for line in lines if line["kind"] == "fixed"]
    planners = head.get("planners", {})
    budget = head["options"]["budget_s"]
    return {
        **head,
        "task_sets": sets,
        "learning": learning,
        "chosen_rule": chosen,
        "records": records,
        "stopped": end["stopped"] if end else "killed (the record file has no end line)",
        "wall_time_s": end["wall_time_s"] if end else max((r.get("ended_s") or 0.0 for r in records), default=0.0),
        "torn_lines": torn,
        "summary": summarise(records, planners),
        "targets": targets(records),
        "targets_issue3": targets_issue3(records, budget) if chosen else [],
        "per_type": per_type(records),
        "targets_issue13": targets_issue13(records, success_budget_s=min(30.0, budget)),
        "fixed_cost": fixed_summary(fixed),
        "targets_issue22": targets_issue22(records, fixed, success_budget_s=min(30.0, budget)),
    }


def write_outputs(report: dict, out_dir: Path, markdown_path: Path | None = None, plots: bool = True) -> Path:
    """Write bench.json and the plots into out_dir and the Markdown page (default out_dir/bench.md); return its path."""
    from .plots import write_plots
    from .report import markdown

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    from .records import json_default

    (out_dir / "bench.json").write_text(json.dumps(report, indent=1, default=json_default))
    report["plots"] = write_plots(report, out_dir) if plots and report["records"] else []
    page = Path(markdown_path) if markdown_path is not None else out_dir / "bench.md"
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(markdown(report))
    return page


def _run_dict(run: LearningRun) -> dict:
    return {"rule": rule_label(run.rule), "best_step": run.best_step, "curve": list(run.curve),
            "learning_time_s": run.learning_time}


# -- command line --------------------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``aastar bench``."""
    from .seeds import REPORT_PAGE_SEEDS, REPORT_SEEDS, TUNE_SEEDS

    d = BenchOptions()
    parser.add_argument("task_files", nargs="*", type=Path,
                        help="task-set files (scene: + tasks:) or folders written by 'aastar tasks generate'; "
                             "default: the bundled config/tasks/*.yaml")
    parser.add_argument("--out", type=Path, default=Path("bench_out"), help="output folder (default: bench_out)")
    gen = parser.add_argument_group("generated workcells")
    gen.add_argument("--generated", action="store_true",
                     help=f"measure generated workcells (aastar tasks generate): those of --seeds, default "
                          f"{REPORT_PAGE_SEEDS} (report seeds {REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1}; tune "
                          f"seeds {TUNE_SEEDS.start}-{TUNE_SEEDS.stop - 1})")
    gen.add_argument("--seeds", help="workcell seeds, 'A-B' or 'A,B,...' (implies --generated)")
    gen.add_argument("--workcells", type=Path,
                     help="folder the generated workcells are written to and reused from (default: OUT/workcells)")
    gen.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                     help="workcells generated at a time (default 2)")
    run_group = parser.add_argument_group("what is measured")
    run_group.add_argument("--planners", help=f"comma-separated subset of: {', '.join(k for k in PLANNERS if k != 'node_free')} "
                                              f"(default: all in-process planners on the bundled sets, "
                                              f"{','.join(GENERATED_DEFAULT)} on generated workcells)")
    run_group.add_argument("--node", action="store_true",
                           help="also measure the planner node through its ~/plan service (the 'node' planner: a "
                                "child process per task set; requests whose straight line is free from the "
                                "*_free.yaml files)")
    run_group.add_argument("--domain-id", type=int,
                           help="ROS_DOMAIN_ID of the node and its client (default: $ROS_DOMAIN_ID, else by pid)")
    run_group.add_argument("--no-fixed-cost", action="store_true",
                           help="with --node, leave out the fixed-cost rows (per task set: an rclpy echo service, a "
                                "free line, a new and a repeated task with the roadmap on, the node's phase times)")
    run_group.add_argument("--time-budget", type=float, metavar="S",
                           help="start no plan after S seconds of the run; the tables hold what was measured")
    out = parser.add_argument_group("records and pages")
    out.add_argument("--records", type=Path,
                     help="record file, one JSON line per plan as it ends (default: OUT/records.jsonl; an "
                          "existing file is moved aside to records.jsonl.N)")
    out.add_argument("--markdown", type=Path,
                     help="Markdown page to write (default: OUT/bench.md; the project's page is docs/benchmarks.md)")
    out.add_argument("--from-records", type=Path, metavar="FILE",
                     help="measure nothing: rebuild the tables and the page from a record file")
    parser.add_argument("--quick", action="store_true", help="CI-sized run: 1 repetition, short budgets, 2 rules")
    parser.add_argument("--repetitions", type=int, help=f"repetitions per planner and task (default {d.repetitions})")
    parser.add_argument("--seed", type=int, help=f"seed of OMPL and of the training tasks (default {d.seed})")
    parser.add_argument("--budget", type=float, help=f"first-solution budget per plan [s] (default {d.budget_s})")
    parser.add_argument("--anytime-budget", type=float,
                        help=f"budget of anytime AA* and the optimising OMPL planner [s] (default {d.anytime_budget_s})")
    parser.add_argument("--learning-steps", type=int, help=f"learning steps (default {d.learning_steps})")
    parser.add_argument("--learn-budget", type=float, help=f"budget per plan while learning [s] (default {d.learn_budget_s})")
    parser.add_argument("--simplify-time", type=float,
                        help=f"budget of OMPL's path simplifier per path [s] (default {d.simplify_time_s})")
    parser.add_argument("--train-augment", type=int,
                        help=f"jittered copies added per training-file task (default {d.train_augment})")
    parser.add_argument("--bfs-expansions", type=int, help=f"BFS expansion budget (default {d.bfs_max_expansions})")
    parser.add_argument("--astar-expansions", type=int,
                        help=f"exact A* expansion budget (default {d.astar_max_expansions})")
    parser.add_argument("--epsilon", type=float,
                        help="starting epsilon of every AA* planner (default: the robot planner's, PlannerOptions)")
    parser.add_argument("--joint-step", type=float,
                        help="unit-matrix step [rad] of every AA* planner (default: the robot planner's)")
    parser.add_argument("--margin", type=float,
                        help=f"obstacle margin of the checker [m] (default {d.margin_m}, the node's)")
    parser.add_argument("--rules", help=f"comma-separated learning rules to compare (known: {', '.join(DEFAULT_RULES)})")
    parser.add_argument("--ompl-optimal", help=f"optimising OMPL planner (default {d.ompl_optimal})")
    parser.add_argument("--save-paths", action="store_true", help="store every path in the records")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def options_from_args(args) -> BenchOptions:
    """Build BenchOptions from parsed arguments (--quick first, explicit options override it)."""
    options = BenchOptions(**QUICK) if args.quick else BenchOptions()
    overrides = {"repetitions": args.repetitions, "seed": args.seed, "budget_s": args.budget,
                 "anytime_budget_s": args.anytime_budget, "learning_steps": args.learning_steps,
                 "ompl_optimal": args.ompl_optimal, "learn_budget_s": args.learn_budget,
                 "bfs_max_expansions": args.bfs_expansions, "astar_max_expansions": args.astar_expansions,
                 "save_paths": True if args.save_paths else None,
                 "train_augment": args.train_augment, "simplify_time_s": args.simplify_time,
                 "epsilon": args.epsilon, "joint_step_rad": args.joint_step,
                 "margin_m": args.margin, "time_budget_s": args.time_budget,
                 "fixed_cost": not getattr(args, "no_fixed_cost", False)}
    if args.rules:
        names = tuple(n.strip() for n in args.rules.split(",") if n.strip())
        unknown = [n for n in names if n not in DEFAULT_RULES]
        if unknown:
            raise SystemExit(f"aastar bench: unknown rule {unknown[0]!r}; known: {', '.join(DEFAULT_RULES)}")
        overrides["rules"] = names
    return replace(options, **{k: v for k, v in overrides.items() if v is not None})


class UsageError(Exception):
    """The command line is inconsistent (exit code 2)."""


def resolve_task_files(args, log=print) -> list[Path]:
    """Return the measured task files: of --generated/--seeds (generated or reused), folders, files, or bundled."""
    from .seeds import REPORT_PAGE_SEEDS, SeedRangeError, parse_seeds
    from .workcells import GeneratorOptions, ensure_workcells, task_files

    files: list[Path] = []
    if args.generated or args.seeds:
        try:
            seeds = parse_seeds(args.seeds or REPORT_PAGE_SEEDS)
        except SeedRangeError as exc:
            raise UsageError(str(exc)) from None
        folder = args.workcells if args.workcells is not None else Path(args.out) / "workcells"
        files += ensure_workcells(seeds, folder, GeneratorOptions(), jobs=args.jobs, log=log)
    for item in args.task_files:
        item = Path(item)
        if item.is_dir():
            found = task_files(item)
            if not found:
                raise UsageError(f"no task files in folder {item} (expected tasks/*.yaml or *.yaml)")
            files += found
        elif item.is_file():
            files.append(item)
        else:
            raise UsageError(f"task file not found: {item}")
    if not files and not (args.generated or args.seeds):
        files = bundled_task_files()
        if not files:
            raise UsageError("no task files given and none bundled in config/tasks/")
    return files


def choose_planners(args, files) -> tuple:
    """Return the planner keys of the command line (see --planners and --node)."""
    from ..robot.tasks import load_tasks

    if args.planners:
        planners = tuple(p.strip() for p in args.planners.split(",") if p.strip())
        unknown = [p for p in planners if p not in PLANNERS or p == "node_free"]
        if unknown:
            raise UsageError(f"unknown planner {unknown[0]!r}; known: "
                             f"{', '.join(k for k in PLANNERS if k != 'node_free')}")
    elif all(load_tasks(f).workcell for f in files):
        planners = GENERATED_DEFAULT
    else:
        planners = tuple(k for k in PLANNERS if not k.startswith("node"))
    if "aastar_trained_anytime" in planners and "aastar_trained" not in planners:
        planners = planners + ("aastar_trained",)
    if args.node and "node" not in planners:
        planners = planners + ("node",)
    return planners


def _status(line: str) -> None:
    """Print a status line on stderr (stdout carries the page)."""
    print(line, file=sys.stderr, flush=True)


def _command_line() -> str:
    argv = sys.argv[1:]
    if argv and argv[0] == "bench":
        argv = argv[1:]
    return " ".join(["aastar bench", *argv]).strip()


# Signals received during the run (SIGINT, SIGTERM): each raises KeyboardInterrupt where it lands, and the run
# checks this list before every plan, in case that exception was caught in a callback.
_SIGNALLED: list[int] = []


def run(args: argparse.Namespace) -> int:
    """Run ``aastar bench``; exit code 0 (done or time budget), 1 (planning error), 2 (usage), 130 (interrupted)."""
    if args.from_records is not None:
        return _from_records(args)
    try:
        options = options_from_args(args)
        files = resolve_task_files(args, log=_status)
        planners = choose_planners(args, files)
    except UsageError as exc:
        print(f"aastar bench: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a workcell that cannot be generated, a bad task file
        print(f"aastar bench: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1

    def terminate(signum, frame):
        _SIGNALLED.append(signum)
        raise KeyboardInterrupt

    _SIGNALLED.clear()
    previous = {sig: signal.signal(sig, terminate) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        report = run_bench(files, options, args.out, _command_line(), planners, progress=not args.no_progress,
                           log=_status, records_path=args.records, markdown_path=args.markdown,
                           domain_id=args.domain_id)
    except AAStarError as exc:
        print(f"aastar bench: {exc}", file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    page = Path(args.markdown) if args.markdown is not None else Path(args.out) / "bench.md"
    print(page.read_text())
    print(f"wrote {report['records_file']}, {Path(args.out) / 'bench.json'}, {page} and {len(report['plots'])} plots")
    if report["stopped"].startswith("failed"):
        return 1
    return 130 if report["stopped"] == "interrupted" else 0


def _from_records(args) -> int:
    from .records import read_records

    try:
        lines, torn = read_records(args.from_records)
    except (OSError, ValueError) as exc:
        print(f"aastar bench: {exc}", file=sys.stderr)
        return 2
    report = build_report(lines, torn)
    page = args.markdown if args.markdown is not None else Path(args.from_records).with_name("bench.md")
    Path(page).parent.mkdir(parents=True, exist_ok=True)
    from .report import markdown

    Path(page).write_text(markdown(report))
    print(Path(page).read_text())
    print(f"rebuilt {page} from {args.from_records} ({len(report['records'])} plan records"
          + (f", {torn} torn lines left out" if torn else "") + ")")
    return 0
