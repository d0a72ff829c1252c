"""``aastar roadmap-bench``: the roadmap of solved paths against RRTConnect and the plain search, and under SIGKILL.

Sections (each prints a Markdown table; times are medians of wall-clock planning times, measured side by side in
one run, interleaved, on one CollisionChecker per workcell with the node's margin, checker.SAFE_MARGIN):

- repeat: the workcell's tasks are solved once (their paths enter a fresh roadmap), then each is asked again with
  start and goal jittered by up to `--jitter` rad per joint: the roadmap planner (robot/experience.py, in turns
  with the plain search) against OMPL RRTConnect (solve time, no simplifier).
- new: `--solved` random tasks of the workcell are solved into a fresh roadmap, then `--new` other random tasks:
  the roadmap planner against the plain search (JointSpacePlanner) alone. The new tasks are not added.
- obstacle: the workcell's tasks are solved into a fresh roadmap, then a ball is put where it blocks the most
  stored paths (start and goal of every task stay valid), and the tasks are asked again: the roadmap planner
  against the plain search; every answer is re-checked densely in the new scene (contact, margin 0).
- kills: two planner nodes (real processes) share one roadmap file; clients stream plan requests to both, and one
  node is killed with SIGKILL again and again (half of the kills the moment the file's write-ahead log grows,
  that is inside a write), and restarted. After every kill the store must open unchanged (no quarantine) and
  hold every path acknowledged so far (the nodes run without a size cap, so that no path is evicted).

Workcells: the bundled ones (`--scenes`), or generated ones (`--seeds`, aastar_ros/bench/workcells.py): then
the workcell's generated tasks are the repeated ones, the new ones (after `--solved` random tasks of the same
workcell) and the ones the obstacle is put across.

Random tasks: start and goal uniform in the joint limits, both valid states, and the straight motion between them
invalid (a straight task is answered by the plain search's first expansion in both planners alike). They come
from `--seed`, or from the generated workcell's seed. The defaults of ExperienceOptions were chosen on random
tasks of seeds 1 and 2 in the bundled workcells and on tune-seed workcells (see docs/roadmap.md); the reported
runs use other seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import paths
from ..experience.roadmap import RoadmapOptions
from ..node.ros_env import domain_id_from_env
from .soak import _table

SCENES = ("table", "window", "shelf")


# -- set-up -------------------------------------------------------------------------------------------------------


def _ms(values) -> str:
    return f"{1000 * float(np.median(values)):.1f}" if len(values) else "-"


def _ratio(a, b) -> str:
    return f"{float(np.median(a)) / float(np.median(b)):.2f}" if len(a) and len(b) else "-"


def _sum_ratio(a, b) -> str:
    return f"{float(np.sum(a)) / float(np.sum(b)):.2f}" if len(a) and len(b) and np.sum(b) > 0 else "-"


def _hard(ours, theirs, limit: float = 0.1) -> str:
    """Return "n: ours / theirs [ms]" (medians) over the tasks the compared planner needs more than limit [s] for."""
    pairs = [(a, b) for a, b in zip(ours, theirs) if b > limit]
    if not pairs:
        return "0"
    a, b = zip(*pairs)
    return f"{len(pairs)}: {_ms(a)} / {_ms(b)}"


class Cell:
    """A workcell: its scene, tasks, the checker every planner shares, a contact checker for the re-check.

    name: a bundled task set (config/tasks/<name>.yaml), or the name of `task_file` (a generated workcell).
    seed: the generated workcell's seed (None: bundled), from which its random tasks are drawn too.
    """

    def __init__(self, name: str, robot, scene=None, task_file: Path | None = None, seed: int | None = None):
        from ..robot.checker import SAFE_MARGIN, CollisionChecker
        from ..robot.tasks import load_tasks

        self.name, self.robot, self.seed = name, robot, seed
        self.task_file = task_file if task_file is not None else paths.config_dir() / "tasks" / f"{name}.yaml"
        self.tasks = load_tasks(self.task_file)
        self.scene = scene if scene is not None else self.tasks.scene()
        self.checker = CollisionChecker(robot, self.scene, margin=SAFE_MARGIN)
        self.contact = CollisionChecker(robot, self.scene)

    def with_scene(self, scene) -> "Cell":
        return Cell(self.name, self.robot, scene, self.task_file, self.seed)

    def random_seed(self, seed: int, part: int) -> int:
        """Return the seed of the cell's random tasks of one section (from the workcell's seed if generated)."""
        return 1000 * (self.seed if self.seed is not None else seed) + part

    def planner(self):
        from ..robot.planner import JointSpacePlanner

        return JointSpacePlanner(self.robot, self.checker)

    def sound(self, path, start, goal) -> bool:
        """Return True if `path` runs from start to goal and passes the dense re-check and the motion checks."""
        from ..robot.verify import verify_path

        path = np.asarray(path)
        if not (np.array_equal(path[0], start) and np.array_equal(path[-1], goal)):
            return False
        if not verify_path(self.contact, path).ok:
            return False
        return all(self.checker.is_motion_valid(a, b) for a, b in zip(path[:-1], path[1:]))


def random_tasks(cell: Cell, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return `count` seeded random tasks of the cell (see the module's docstring)."""
    rng = np.random.default_rng(seed)
    robot, checker = cell.robot, cell.checker
    out = []
    while len(out) < count:
        start, goal = (rng.uniform(robot.lower, robot.upper) for _ in range(2))
        if checker.is_state_valid(start) and checker.is_state_valid(goal) and \
                not checker.is_motion_valid(start, goal):
            out.append((start, goal))
    return out


def jitter(cell: Cell, q, rng: np.random.Generator, amount: float) -> np.ndarray:
    """Return q moved by a uniform offset in [-amount, amount] per joint, a valid state (q itself if none is)."""
    q = np.asarray(q, dtype=float)
    for _ in range(200):
        out = np.clip(q + rng.uniform(-amount, amount, len(q)), cell.robot.lower, cell.robot.upper)
        if cell.checker.is_state_valid(out):
            return out
    return q.copy()


def fresh_experience(work: Path, robot, name: str, options=None):
    """A roadmap of its own for one section and workcell; options: ExperienceOptions (None: the defaults)."""
    from ..experience import RoadmapStore
    from ..robot.experience import Experience, ExperienceOptions

    store = RoadmapStore(work / f"{name}.sqlite", robot.name, robot.joint_names, log=lambda *a: None)
    return Experience(store, options if options is not None else ExperienceOptions())


def timed(fn):
    """Return (result or None, seconds, error name or None)."""
    t0 = time.perf_counter()
    try:
        out = fn()
        return out, time.perf_counter() - t0, None
    except Exception as exc:  # noqa: BLE001 - a benchmark counts failures, it does not stop at them
        return None, time.perf_counter() - t0, type(exc).__name__


def solve_into(experience, cell: Cell, tasks, timeout: float) -> list[np.ndarray]:
    """Plan each task with the roadmap planner and add the answer; return the paths added."""
    planner = cell.planner()
    paths_ = []
    for start, goal in tasks:
        result, _, _ = timed(lambda: experience.plan(planner, start, goal, timeout=timeout))
        if result is not None:
            experience.add(result)
            paths_.append(result.final_path)
    return paths_


def _against_plain(row: "Row", judge: Cell, experience, planner, tasks, timeout: float) -> None:
    """Plan each task with the roadmap planner and with the plain search, in alternating order; the answers are
    judged in `judge`'s scene."""
    for k, (s, g) in enumerate(tasks):
        for who in ((0, 1) if k % 2 == 0 else (1, 0)):
            if who == 0:
                answer, t, _ = timed(lambda: experience.plan(planner, s, g, timeout=timeout))
                row.count(answer)
            else:
                answer, t, _ = timed(lambda: planner.plan(s, g, timeout=timeout))
            (row.ours, row.theirs)[who].append(t)
            row.failed[who] += answer is None
            if answer is not None:
                row.colliding[who] += not judge.sound(answer.final_path, s, g)


@dataclass
class Row:
    """Times [s] of one comparison in one workcell."""

    name: str
    ours: list = field(default_factory=list)
    theirs: list = field(default_factory=list)
    by: dict = field(default_factory=dict)
    failed: list = field(default_factory=lambda: [0, 0])
    colliding: list = field(default_factory=lambda: [0, 0])
    extra: dict = field(default_factory=dict)

    def count(self, answer) -> None:
        key = answer.extra.get("answered_by", "?") if answer is not None else "none"
        self.by[key] = self.by.get(key, 0) + 1


def _answered(row: Row) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(row.by.items()))


# -- sections -----------------------------------------------------------------------------------------------------


def run_repeat(cells, work: Path, args) -> list[Row]:
    """Each workcell's tasks solved once, then asked again jittered: roadmap planner vs RRTConnect."""
    from .ompl_planners import OmplJointPlanner, OmplOptions

    rows = []
    for cell in cells:
        experience = fresh_experience(work, cell.robot, f"repeat_{cell.name}", args.experience_options)
        tasks = [(np.array(t.start), np.array(t.goal)) for t in cell.tasks]
        solve_into(experience, cell, tasks, args.timeout)
        rng = np.random.default_rng(args.seed)
        planner, ompl = cell.planner(), OmplJointPlanner(cell.checker)
        row = Row(cell.name)
        k = 0
        for _ in range(args.jitters):
            for start, goal in tasks:
                s, g = jitter(cell, start, rng, args.jitter), jitter(cell, goal, rng, args.jitter)
                order = ("ours", "theirs") if k % 2 == 0 else ("theirs", "ours")
                k += 1
                for who in order:
                    if who == "ours":
                        answer, t, err = timed(lambda: experience.plan(planner, s, g, timeout=args.timeout))
                        row.count(answer)
                        if answer is None:
                            row.failed[0] += 1
                        else:
                            row.ours.append(t)
                            row.colliding[0] += not cell.sound(answer.final_path, s, g)
                    else:
                        res = ompl.plan(s, g, OmplOptions(time_limit_s=args.timeout, simplify_time_s=0.0))
                        if res.success:
                            row.theirs.append(res.time)
                            row.colliding[1] += not cell.sound(res.path, s, g)
                        else:
                            row.failed[1] += 1
        rows.append(row)
        experience.store.close()
    return rows


def run_new(cells, work: Path, args) -> list[Row]:
    """`--solved` random tasks solved into a fresh roadmap, then `--new` others: roadmap planner vs plain search."""
    rows = []
    for cell in cells:
        experience = fresh_experience(work, cell.robot, f"new_{cell.name}", args.experience_options)
        solved = len(solve_into(experience, cell, random_tasks(cell, args.solved, cell.random_seed(args.seed, 1)),
                                args.timeout))
        snap = experience.store.snapshot()
        planner = cell.planner()   # the new tasks are not added: each has exactly the solved tasks behind it
        row = Row(cell.name, extra={"solved": solved, "nodes": snap.node_count, "edges": snap.edge_count})
        # A generated workcell's own tasks (proved solvable by RRTConnect) are its new tasks.
        new = [(np.array(t.start), np.array(t.goal)) for t in cell.tasks] if cell.seed is not None \
            else random_tasks(cell, args.new, cell.random_seed(args.seed, 2))
        _against_plain(row, cell, experience, planner, new, args.timeout)
        rows.append(row)
        experience.store.close()
    return rows


def blocking_ball(cell: Cell, paths_, tasks, radius: float = 0.08):
    """Return (scene with a ball that blocks the most stored paths, blocked count); every task end stays valid."""
    from ..robot.checker import CollisionChecker
    from ..robot.scene import Obstacle, Scene

    robot = cell.robot
    frame = robot.model.frames[len(robot.model.frames) - 1].name
    best, best_count = None, -1
    for path in paths_:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        if not len(seg) or seg.sum() == 0:
            continue
        ends = np.cumsum(seg)
        for frac in (0.3, 0.5, 0.7):
            at = frac * ends[-1]
            i = min(int(np.searchsorted(ends, at)), len(seg) - 1)
            q = path[i] + (path[i + 1] - path[i]) * (at - (ends[i] - seg[i])) / max(seg[i], 1e-12)
            ball = Obstacle("roadmap_bench_ball", "sphere", (radius,),
                            tuple(float(v) for v in robot.frame_position(q, frame)), (0.0, 0.0, 0.0))
            scene = Scene(cell.scene.obstacles + (ball,))
            try:
                check = CollisionChecker(robot, scene, margin=cell.checker.margin)
            except Exception:  # noqa: BLE001 - a ball in a fixed link is refused by the checker: skip it
                continue
            if not all(check.is_state_valid(s) and check.is_state_valid(g) for s, g in tasks):
                continue
            count = sum(not all(check.is_motion_valid(a, b) for a, b in zip(p[:-1], p[1:])) for p in paths_)
            if count > best_count:
                best, best_count = scene, count
    return best, best_count


def run_obstacle(cells, work: Path, args) -> list[Row]:
    """Tasks solved, a ball across the stored paths, the tasks again: roadmap planner vs plain search."""
    rows = []
    for cell in cells:
        experience = fresh_experience(work, cell.robot, f"obstacle_{cell.name}", args.experience_options)
        tasks = [(np.array(t.start), np.array(t.goal)) for t in cell.tasks]
        tasks += random_tasks(cell, max(0, args.obstacle_tasks - len(tasks)), cell.random_seed(args.seed, 3))
        stored = solve_into(experience, cell, tasks, args.timeout)
        scene, blocked = blocking_ball(cell, stored, tasks)
        row = Row(cell.name, extra={"blocked": blocked, "stored": len(stored)})
        if scene is not None:
            after = cell.with_scene(scene)
            _against_plain(row, after, experience, after.planner(), tasks, args.timeout)
        rows.append(row)
        experience.store.close()
    return rows


# -- kills ----------------------------------------------------------------------------------------------------------


#: The roadmap options of every store in the kill test, the nodes' and the checker's: no eviction, so that every
#: acknowledged path must stay in the store.
KILL_OPTIONS = RoadmapOptions(max_nodes=10_000_000)


@dataclass
class KillReport:
    kills: int = 0
    at_write: int = 0
    acked: int = 0
    corrupt: int = 0
    lost: int = 0
    problems: list = field(default_factory=list)
    seconds: float = 0.0
    nodes: int = 0
    paths_added: int = 0


def _store_problems(file: Path, robot, acked) -> tuple[int, int, list]:
    """Open the store as a node would (adding the paths a killed node journaled); return (corrupt 0/1, lost
    acknowledged paths, problems). A path still in the journal of the living node (answered, its store write a few
    milliseconds behind) counts as held."""
    from types import SimpleNamespace

    from ..experience import RoadmapStore
    from ..pipeline.roadmap_writer import JOURNAL_INFIX, RoadmapWriter, read_journal

    journaled = []     # read before the store: a path leaves a journal only once it is in the store
    for journal in file.parent.glob(f"{file.name}{JOURNAL_INFIX}*"):
        try:
            journaled += [np.asarray(e["path"], dtype=float)[[0, -1]] for e in read_journal(journal)[0]]
        except OSError:
            pass
    logged = []
    # The nodes' own cap (no eviction): a store opened with the default cap would evict while it replays a journal.
    store = RoadmapStore(file, robot.name, robot.joint_names, KILL_OPTIONS,
                         log=lambda level, msg: logged.append(msg))
    try:
        if store.quarantined:
            return 1, 0, [f"the store was moved aside: {'; '.join(logged)}"]
        RoadmapWriter(SimpleNamespace(store=store), file, lambda level, msg: logged.append(msg)).close()
        snap = store.snapshot()

        def journaled_path(s, g):
            return any(np.allclose(ends[0], s) and np.allclose(ends[1], g) for ends in journaled)
        lost = [p for p in acked if not snap.holds_path(p[0], p[1]) and not journaled_path(p[0], p[1])]
        return 0, len(lost), [f"{len(lost)} acknowledged paths missing"] if lost else []
    finally:
        store.close()


def run_kills(work: Path, robot, args, log=print) -> KillReport:
    """Two nodes on one roadmap file; SIGKILL one of them `args.kills` times (see the module's docstring)."""
    from ..node.client import call
    from .soak import Clients, NodeChild, plan_request

    cell = Cell("table", robot)
    file = work / "kill_roadmap.sqlite"
    wal = file.with_name(file.name + "-wal")
    scene = str(cell.tasks.scene_path)
    domain = args.domain_id if args.domain_id is not None else domain_id_from_env()
    tasks = random_tasks(cell, 40, 1000 * args.seed + 4) + [(np.array(t.start), np.array(t.goal))
                                                              for t in cell.tasks]
    report = KillReport()
    acked: list = []
    lock = threading.Lock()
    rng = random.Random(args.seed)
    t0 = time.monotonic()

    def start_node(name: str, k: int):
        # No eviction: every acknowledged path must stay in the store.
        return NodeChild(domain, work / f"kill_{name}_{k}.log", work / f"{name}_matrix.json", scene, args.timeout,
                         extra=("-r", f"__ns:=/{name}", "-p", f"roadmap.file:={file}",
                                "-p", f"roadmap.max_nodes:={KILL_OPTIONS.max_nodes}"))

    def stream(client, stop: threading.Event, seed: int):
        local = np.random.default_rng(seed)
        while not stop.is_set():
            s, g = tasks[int(local.integers(len(tasks)))]
            s, g = jitter(cell, s, local, 0.1), jitter(cell, g, local, 0.1)
            response = call(client, plan_request(s, g, False, args.timeout), args.timeout + 20.0, abort=stop)
            if response is None:
                return
            if response.error_code == 1:   # SUCCESS: the path was journaled before the answer was sent
                with lock:
                    acked.append((s, g))

    two = start_node("two", 0)
    pools = [Clients(domain, 1, "/two/aastar_planner/plan")]
    stop_two = threading.Event()
    one = None
    try:
        pools[0].connect(two)
        th_two = threading.Thread(target=stream, args=(pools[0].clients[0], stop_two, 2), daemon=True)
        th_two.start()
        pool_one = Clients(domain, 1, "/one/aastar_planner/plan")
        pools.append(pool_one)
        for k in range(args.kills):
            one = start_node("one", k)
            pool_one.connect(one)
            stop_one = threading.Event()
            th = threading.Thread(target=stream, args=(pool_one.clients[0], stop_one, 100 + k), daemon=True)
            th.start()
            aimed = rng.random() < 0.5
            if aimed:
                time.sleep(rng.uniform(0.2, 1.0))
                size = wal.stat().st_size if wal.exists() else 0
                mtime = wal.stat().st_mtime_ns if wal.exists() else 0
                end = time.monotonic() + 10.0
                while time.monotonic() < end:
                    if wal.exists() and (wal.stat().st_size != size or wal.stat().st_mtime_ns != mtime):
                        break
                    time.sleep(0.0002)
                report.at_write += 1
            else:
                time.sleep(rng.uniform(0.1, 2.0))
            one.kill()
            stop_one.set()
            th.join(args.timeout + 25.0)
            report.kills += 1
            with lock:
                snapshot = list(acked)
            corrupt, lost, problems = _store_problems(file, robot, snapshot)
            report.corrupt += corrupt
            report.lost = max(report.lost, lost)
            report.problems += [f"kill {k}: {p}" for p in problems]
            if not two.alive():
                report.problems.append(f"kill {k}: the other node died")
                break
            if (k + 1) % 10 == 0:
                log(f"  {k + 1} kills, {len(snapshot)} paths acknowledged")
        stop_two.set()
        th_two.join(args.timeout + 25.0)
    finally:
        for pool in pools:
            pool.close()
        if one is not None and one.alive():
            one.kill()
        code = two.stop()
    if code != 0:
        report.problems.append(f"the surviving node exited with code {code}")
    report.acked = len(acked)
    corrupt, lost, problems = _store_problems(file, robot, acked)
    report.corrupt += corrupt
    report.lost = max(report.lost, lost)
    report.problems += problems
    from ..experience import RoadmapStore

    store = RoadmapStore(file, robot.name, robot.joint_names, KILL_OPTIONS, log=lambda *a: None)
    snap = store.snapshot()
    report.nodes, report.paths_added = snap.node_count, snap.paths_added
    store.close()
    if list(work.glob("kill_roadmap.sqlite.corrupt-*")):
        report.problems.append("a node moved the store aside as corrupt")
    report.seconds = time.monotonic() - t0
    return report


# -- the command ----------------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sections", default="repeat,new,obstacle,kills",
                        help="comma-separated sections: repeat, new, obstacle, kills (default all)")
    parser.add_argument("--scenes", default=",".join(SCENES),
                        help=f"bundled workcells (default {','.join(SCENES)}); ignored with --seeds")
    parser.add_argument("--seeds", default=None,
                        help="generated workcells instead ('A-B' or 'A,B'; report seeds 9000-12999, see "
                             "aastar_ros/bench/seeds.py): their tasks are repeated, are the new tasks and get the "
                             "obstacle")
    parser.add_argument("--workcells", default=None,
                        help="folder of the generated workcells (reused when present; default <work dir>/workcells)")
    parser.add_argument("--seed", type=int, default=11, help="seed of the random tasks and jitters (default 11)")
    parser.add_argument("--timeout", type=float, default=10.0, help="planning budget per request [s] (default 10)")
    parser.add_argument("--jitters", type=int, default=3, help="jittered repeats of every task (default 3)")
    parser.add_argument("--jitter", type=float, default=0.1, help="largest jitter per joint [rad] (default 0.1)")
    parser.add_argument("--solved", type=int, default=50, help="tasks solved before the new ones (default 50)")
    parser.add_argument("--new", type=int, default=20, help="new tasks per workcell (default 20)")
    parser.add_argument("--obstacle-tasks", type=int, default=12,
                        help="tasks of the obstacle section per workcell: the bundled ones plus random (default 12)")
    parser.add_argument("--kills", type=int, default=50, help="SIGKILLs of the kills section (default 50)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the kills section (default: $ROS_DOMAIN_ID, else by pid)")
    parser.add_argument("--work-dir", default=None, help="folder of the stores and node logs (default: a temp dir)")
    parser.add_argument("--json", default=None, help="also write the measured rows to this JSON file")
    parser.add_argument("--experience", action="append", default=[], metavar="FIELD=VALUE",
                        help="an ExperienceOptions field of the roadmap planner (robot/experience.py), for sweeps on "
                             "tune seeds; repeatable (default: the node's defaults)")


def _experience_options(pairs):
    """Return ExperienceOptions with the FIELD=VALUE pairs applied (values of the field's type)."""
    from dataclasses import fields, replace

    from ..robot.experience import ExperienceOptions

    options = ExperienceOptions()
    types = {f.name: type(getattr(options, f.name)) for f in fields(options)}
    changes = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or name not in types:
            raise ValueError(f"{pair!r}: expected FIELD=VALUE with FIELD one of {', '.join(types)}")
        kind = types[name]
        changes[name] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
    return replace(options, **changes)


def run(args: argparse.Namespace) -> int:
    from ..robot.model import RobotModel
    from .ompl_planners import ompl_version, seed_ompl

    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    unknown = set(sections) - {"repeat", "new", "obstacle", "kills"}
    if unknown:
        print(f"aastar roadmap-bench: unknown sections {sorted(unknown)}", file=sys.stderr)
        return 2
    try:
        args.experience_options = _experience_options(args.experience)
    except (TypeError, ValueError) as exc:
        print(f"aastar roadmap-bench: --experience: {exc}", file=sys.stderr)
        return 2
    work = Path(args.work_dir) if args.work_dir else Path(tempfile.mkdtemp(prefix="aastar_roadmap_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    robot = RobotModel.manutec_r2()
    if args.seeds:
        from .seeds import SeedRangeError, parse_seeds, range_label
        from .workcells import GeneratorOptions, ensure_workcells

        try:
            seeds = parse_seeds(args.seeds)
        except SeedRangeError as exc:
            print(f"aastar roadmap-bench: {exc}", file=sys.stderr)
            return 2
        folder = Path(args.workcells) if args.workcells else work / "workcells"
        files = ensure_workcells(seeds, folder, GeneratorOptions(), log=lambda m: print(m, flush=True))
        cells = [Cell(f.stem, robot, task_file=f, seed=seed) for seed, f in zip(seeds, files)]
        print(f"aastar roadmap-bench: generated workcells {args.seeds} ({range_label(seeds)} seeds) in {folder}")
    else:
        cells = [Cell(name, robot) for name in args.scenes.split(",") if name]
    print(f"aastar roadmap-bench: {args.experience_options}, seed {args.seed}, timeout {args.timeout} s, workcells "
          f"{', '.join(c.name for c in cells)}, work folder {work}", flush=True)
    out: dict = {"seed": args.seed}
    failures = []
    if "repeat" in sections:
        seed_ompl(args.seed)
        rows = run_repeat(cells, work, args)
        print(f"\n### The same task asked again (jitter <= {args.jitter} rad per joint), against OMPL "
              f"{ompl_version()} RRTConnect\n")
        ours = [t for r in rows for t in r.ours]
        theirs = [t for r in rows for t in r.theirs]
        table = [(r.name, len(r.ours), _ms(r.ours), _ms(r.theirs), _ratio(r.ours, r.theirs), _answered(r),
                  f"{r.colliding[0]} / {r.colliding[1]}", f"{r.failed[0]} / {r.failed[1]}") for r in rows]
        table.append(("all", len(ours), _ms(ours), _ms(theirs), _ratio(ours, theirs), "", "", ""))
        print(_table(table, ("workcell", "requests", "roadmap planner [ms]", "RRTConnect [ms]", "ratio",
                             "answered by", "colliding (ours / RRTC)", "failed (ours / RRTC)")))
        out["repeat"] = [r.__dict__ for r in rows]
        failures += [f"repeat {r.name}: {r.colliding[0]} colliding answers" for r in rows if r.colliding[0]]
    if "new" in sections:
        rows = run_new(cells, work, args)
        print(f"\n### A new task with {args.solved} solved tasks behind it, against the plain search\n")
        if args.seeds:
            print("(the solved tasks are random tasks of the workcell; the new ones are its generated tasks)\n")
        ours = [t for r in rows for t in r.ours]
        theirs = [t for r in rows for t in r.theirs]
        table = [(r.name, f"{r.extra['solved']} ({r.extra['nodes']} nodes, {r.extra['edges']} edges)", len(r.ours),
                  _ms(r.ours), _ms(r.theirs), _ratio(r.ours, r.theirs), _sum_ratio(r.ours, r.theirs),
                  _hard(r.ours, r.theirs), _answered(r), f"{r.colliding[0]} / {r.colliding[1]}",
                  f"{r.failed[0]} / {r.failed[1]}") for r in rows]
        table.append(("all", "", len(ours), _ms(ours), _ms(theirs), _ratio(ours, theirs), _sum_ratio(ours, theirs),
                      _hard(ours, theirs), "", "", ""))
        print(_table(table, ("workcell", "solved (roadmap)", "new tasks", "roadmap planner [ms]",
                             "plain search [ms]", "ratio of medians", "ratio of sums",
                             "plain > 0.1 s: n: ours / plain [ms]", "answered by", "colliding (ours / plain)",
                             "failed (ours / plain)")))
        out["new"] = [r.__dict__ for r in rows]
        failures += [f"new {r.name}: {r.colliding[0]} colliding answers" for r in rows if r.colliding[0]]
    if "obstacle" in sections:
        rows = run_obstacle(cells, work, args)
        print("\n### An obstacle added across stored paths, against the plain search\n")
        ours = [t for r in rows for t in r.ours]
        theirs = [t for r in rows for t in r.theirs]
        table = [(r.name, f"{r.extra['blocked']} of {r.extra['stored']}", len(r.ours), _ms(r.ours), _ms(r.theirs),
                  _ratio(r.ours, r.theirs), _sum_ratio(r.ours, r.theirs), _answered(r),
                  f"{r.colliding[0]} / {r.colliding[1]}", f"{r.failed[0]} / {r.failed[1]}") for r in rows]
        table.append(("all", "", len(ours), _ms(ours), _ms(theirs), _ratio(ours, theirs), _sum_ratio(ours, theirs),
                      "", "", ""))
        print(_table(table, ("workcell", "stored paths blocked", "tasks", "roadmap planner [ms]",
                             "plain search [ms]", "ratio of medians", "ratio of sums", "answered by",
                             "colliding (ours / plain)", "failed (ours / plain)")))
        out["obstacle"] = [r.__dict__ for r in rows]
        failures += [f"obstacle {r.name}: {r.colliding[0]} colliding answers" for r in rows if r.colliding[0]]
    if "kills" in sections:
        from ..node.ros_env import local_ros_defaults

        local_ros_defaults(work / "ros_log")
        report = run_kills(work, robot, args, log=lambda m: print(m, flush=True))
        print("\n### SIGKILL during roadmap writes, two nodes on one store\n")
        print(_table([("SIGKILLs", report.kills), ("aimed at a write (the log grew)", report.at_write),
                      ("paths acknowledged", report.acked), ("paths in the store (added)", report.paths_added),
                      ("corrupt stores", report.corrupt), ("acknowledged paths lost", report.lost),
                      ("duration [s]", f"{report.seconds:.0f}")], ("figure", "value")))
        for p in report.problems[:20]:
            print(f"- {p}")
        out["kills"] = report.__dict__
        failures += report.problems
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=lambda o: o.tolist()
                                              if hasattr(o, "tolist") else str(o)) + "\n")
    for line in failures:
        print(f"FAILED: {line}", file=sys.stderr)
    print("aastar roadmap-bench: " + ("FAILED" if failures else "done"))
    return 1 if failures else 0
