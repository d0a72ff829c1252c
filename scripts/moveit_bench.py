#!/usr/bin/env python3
"""The move_group front end's figures, in one run, interleaved, printed as Markdown tables.

(a) plan_kinematic_path round trip vs ~/plan round trip on the same tasks (generated workcells of report seeds,
    aastar_ros/bench/seeds.py), one node process per workcell started as move_group; per task the two front ends
    alternate which goes first; paired per task: median ratio (target <= 1.2x). Roadmap and learning are off in
    these nodes, so that every repetition plans from scratch and the two front ends do the same work.
(b) execute through the mock controller (a second child process, `aastar mock-controller`): time from sending
    the ExecuteTrajectory goal to the first /joint_states message whose position differs from the start (target
    <= 20 ms median; /joint_states comes at 100 Hz, so this includes up to 10 ms of publishing period), and the
    part up to the controller's "goal of N points" log line (its ROS log time stamp, same machine clock).
(c) the node's RSS (VmRSS of /proc/<pid>/status) while N requests alternate between the two front ends (valid
    plans on the table cell's tasks, roadmap and learning as configured by default); target: at most 30 MiB above
    the RSS after the first 500 requests.

Usage: .venv/bin/python scripts/moveit_bench.py [--requests 10000] [--seeds 9000-9003] [--domain-id 91]
Prints the tables to stdout; progress goes to stderr. Asserts nothing: the targets are printed beside the figures.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"     # before rclpy is imported, and for every child

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aastar_ros import paths  # noqa: E402
from aastar_ros.bench.seeds import REPORT_SEEDS, format_seeds, parse_seeds  # noqa: E402
from aastar_ros.bench.soak import Clients, NodeChild, plan_request, rss_kib  # noqa: E402
from aastar_ros.node.client import action_client, call, connect  # noqa: E402
from aastar_ros.robot.tasks import load_tasks  # noqa: E402

JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
SUCCESS = 1


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def stats_row(label: str, values, unit_scale: float = 1e3, digits: int = 1) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return f"| {label} | 0 | - | - | - |"
    a = np.asarray(values) * unit_scale
    return (f"| {label} | {len(a)} | {np.median(a):.{digits}f} | {np.percentile(a, 95):.{digits}f} | "
            f"{a.max():.{digits}f} |")


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True).stdout.strip()
        return out + (" (with uncommitted changes in the tree)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# -- requests --------------------------------------------------------------------------------------------------------


def motion_plan(start, goal, timeout_s: float):
    """A GetMotionPlan request of a joint goal from an explicit start (or the current state when start is None)."""
    from moveit_msgs.msg import Constraints, JointConstraint
    from moveit_msgs.srv import GetMotionPlan

    request = GetMotionPlan.Request()
    m = request.motion_plan_request
    m.group_name = "manipulator"
    m.allowed_planning_time = float(timeout_s)
    if start is not None:
        m.start_state.joint_state.name = list(JOINTS)
        m.start_state.joint_state.position = [float(v) for v in start]
    m.goal_constraints = [Constraints(joint_constraints=[
        JointConstraint(joint_name=n, position=float(v), tolerance_above=1e-3, tolerance_below=1e-3, weight=1.0)
        for n, v in zip(JOINTS, goal)])]
    return request


def _plan_probe():
    from moveit_msgs.srv import GetMotionPlan

    request = GetMotionPlan.Request()
    request.motion_plan_request.allowed_planning_time = math.nan
    return request


class Session:
    """One node as move_group (a child process) and a client node with ~/plan and plan_kinematic_path clients."""

    def __init__(self, domain_id: int, work: Path, name: str, scene: str, extra=(), timeout_s: float = 10.0):
        from moveit_msgs.srv import GetMotionPlan

        self.child = NodeChild(domain_id, work / f"{name}.log", work / f"{name}_matrix.json", scene, timeout_s,
                               extra=("-r", "__node:=move_group", *extra))
        self.clients = Clients(domain_id, 1, service="/move_group/plan")
        self.node = self.clients.nodes[0]
        self.plan = self.clients.clients[0]
        self.moveit = self.node.create_client(GetMotionPlan, "/plan_kinematic_path")
        try:
            self.clients.connect(self.child)
            connect(self.moveit, 60.0, lambda: None if self.child.alive() else self.child.output()[-2000:],
                    probe=_plan_probe())
        except Exception:
            self.close()
            raise

    def timed_plan(self, start, goal, timeout_s: float):
        """Return (seconds, code) of a ~/plan round trip."""
        request = plan_request(start, goal, False, timeout_s)
        t0 = time.perf_counter()
        response = call(self.plan, request, timeout_s + 30.0)
        dt = time.perf_counter() - t0
        return dt, (None if response is None else response.error_code)

    def timed_moveit(self, start, goal, timeout_s: float):
        """Return (seconds, code) of a plan_kinematic_path round trip."""
        request = motion_plan(start, goal, timeout_s)
        t0 = time.perf_counter()
        response = call(self.moveit, request, timeout_s + 30.0)
        dt = time.perf_counter() - t0
        return dt, (None if response is None else response.motion_plan_response.error_code.val)

    def close(self) -> int:
        self.clients.close()
        return self.child.stop()


# -- (a) round trips -------------------------------------------------------------------------------------------------


def bench_round_trips(task_files, tasks_per_cell: int, repetitions: int, domain_id: int, work: Path):
    rows = []         # (workcell, task, [plan s], [moveit s], codes)
    off = ("-p", "roadmap.enabled:=false", "-p", "learning.enabled:=false")
    for path in task_files:
        task_set = load_tasks(path)
        name = path.stem
        log(f"(a) {name}: starting the node")
        session = Session(domain_id, work, f"a_{name}", str(task_set.scene_path), off)
        try:
            for k, task in enumerate(task_set.tasks[:tasks_per_cell]):
                plan_times, moveit_times, seen = [], [], set()
                for rep in range(repetitions):
                    order = ("plan", "moveit") if (k + rep) % 2 == 0 else ("moveit", "plan")
                    for front in order:
                        if front == "plan":
                            dt, code = session.timed_plan(task.start, task.goal, 10.0)
                            plan_times.append(dt)
                        else:
                            dt, code = session.timed_moveit(task.start, task.goal, 10.0)
                            moveit_times.append(dt)
                        seen.add((front, code))
                rows.append((name, task.name, plan_times, moveit_times, seen))
                log(f"    {task.name}: ~/plan {statistics.median(plan_times) * 1e3:.0f} ms, plan_kinematic_path "
                    f"{statistics.median(moveit_times) * 1e3:.0f} ms, codes {sorted(seen, key=str)}")
        finally:
            session.close()
    return rows


# -- (b) execution latency -------------------------------------------------------------------------------------------


class JointStates:
    """/joint_states as they come: (arrival perf_counter, positions by joint)."""

    def __init__(self, node):
        from sensor_msgs.msg import JointState

        self.lock = threading.Lock()
        self.latest = None
        self.watch = None          # (start positions, event, [arrival]) while waiting for motion
        node.create_subscription(JointState, "/joint_states", self._on, 100)

    def _on(self, msg) -> None:
        now = time.perf_counter()
        try:
            q = np.array([msg.position[list(msg.name).index(j)] for j in JOINTS])
        except ValueError:
            return
        with self.lock:
            self.latest = q
            watch = self.watch
        if watch is not None and not watch[1].is_set() and np.max(np.abs(q - watch[0])) > 1e-9:
            watch[2].append(now)
            watch[1].set()

    def current(self):
        with self.lock:
            return None if self.latest is None else self.latest.copy()


def _ros_log_times(text: str, pattern: str) -> list[float]:
    """Return the ROS log time stamps [s, epoch] of the lines containing `pattern`."""
    out = []
    for line in text.splitlines():
        if pattern in line:
            match = re.search(r"\[(\d+\.\d+)\]", line)
            if match:
                out.append(float(match.group(1)))
    return out


def bench_execution(session: Session, controller: NodeChild | subprocess.Popen, controller_log: Path,
                    goals, executions: int):
    from moveit_msgs.action import ExecuteTrajectory

    states = JointStates(session.node)
    execute = action_client(session.node, ExecuteTrajectory, "/execute_trajectory")
    if not execute.wait_for_server(timeout_sec=30.0):
        raise RuntimeError("no execute_trajectory server")
    end = time.monotonic() + 30.0
    while states.current() is None:
        if time.monotonic() > end:
            raise RuntimeError("no /joint_states from the mock controller")
        time.sleep(0.05)
    # The node must have the controller's /joint_states too (its discovery may lag the client's): wait until a
    # plan from the current state is answered with something other than ROBOT_STATE_STALE.
    end = time.monotonic() + 30.0
    while True:
        response = call(session.moveit, motion_plan(None, goals[0], 10.0), 40.0)
        if response is not None and response.motion_plan_response.error_code.val != -23:
            break
        if time.monotonic() > end:
            raise RuntimeError("the node never received /joint_states from the mock controller")
        time.sleep(0.2)
    motion, results, sent_wall, failures = [], [], [], []
    for k in range(executions):
        goal_q = goals[k % len(goals)]
        start = states.current()
        # Plan from where the robot stands (the current state), then execute that plan.
        response = call(session.moveit, motion_plan(None, goal_q, 10.0), 40.0)
        if response is None or response.motion_plan_response.error_code.val != SUCCESS:
            failures.append(f"plan {k}: {None if response is None else response.motion_plan_response.error_code}")
            continue
        trajectory = response.motion_plan_response.trajectory
        start = states.current()
        event, arrival = threading.Event(), []
        with states.lock:
            states.watch = (start, event, arrival)
        goal = ExecuteTrajectory.Goal(trajectory=trajectory)
        done = threading.Event()
        box = {}

        def on_result(future, box=box, done=done):
            box["result"] = future.result().result
            done.set()

        def on_goal(future, box=box, done=done):
            handle = future.result()
            if not handle.accepted:
                box["result"] = None
                done.set()
                return
            handle.get_result_async().add_done_callback(on_result)

        sent_wall.append(time.time())
        t0 = time.perf_counter()
        execute.send_goal_async(goal).add_done_callback(on_goal)
        moved = event.wait(10.0)
        motion.append(arrival[0] - t0 if moved else None)
        duration = trajectory.joint_trajectory.points[-1].time_from_start
        finished = done.wait(duration.sec + duration.nanosec * 1e-9 + 15.0)
        with states.lock:
            states.watch = None
        result = box.get("result")
        ok = finished and result is not None and result.error_code.val == SUCCESS
        results.append(ok)
        if not ok:
            failures.append(f"execution {k}: {None if result is None else result.error_code}")
        time.sleep(0.2)      # the controller settles; the next plan starts from the arm's final state
    # The controller's "goal of N points" lines: when it got each goal (its ROS log clock, same machine).
    received = _ros_log_times(controller_log.read_text(errors="replace"), "goal of ")
    node_side = []
    for t_sent in sent_wall:
        later = [t for t in received if t >= t_sent - 0.001]
        node_side.append(min(later) - t_sent if later else None)
    return motion, node_side, results, failures


# -- (c) RSS ---------------------------------------------------------------------------------------------------------


def bench_rss(session: Session, tasks, requests: int):
    pid = session.child.pid
    samples = [(0, rss_kib(pid))]
    marks = sorted({500, requests} | set(range(1000, requests + 1, 1000)))
    codes: dict[tuple[str, int | None], int] = {}
    times = {"plan": [], "moveit": []}
    t_start = time.monotonic()
    for i in range(1, requests + 1):
        task = tasks[(i // 2) % len(tasks)]
        start, goal = (task.start, task.goal) if (i // (2 * len(tasks))) % 2 == 0 else (task.goal, task.start)
        if i % 2:
            dt, code = session.timed_plan(start, goal, 10.0)
            front = "plan"
        else:
            dt, code = session.timed_moveit(start, goal, 10.0)
            front = "moveit"
        times[front].append(dt)
        codes[(front, code)] = codes.get((front, code), 0) + 1
        if code is None:
            raise RuntimeError(f"request {i} ({front}) got no answer; node alive: {session.child.alive()}")
        if i in marks:
            samples.append((i, rss_kib(pid)))
            log(f"(c) {i} requests, RSS {samples[-1][1] / 1024:.1f} MiB, {time.monotonic() - t_start:.0f} s")
    return samples, codes, times


# -- main ------------------------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--requests", type=int, default=10_000, help="requests of the RSS phase (default 10000)")
    parser.add_argument("--seeds", default="9000-9003", help="report seeds of the workcells (default 9000-9003)")
    parser.add_argument("--tasks-per-cell", type=int, default=6)
    parser.add_argument("--repetitions", type=int, default=2, help="round trips per task and front end (default 2)")
    parser.add_argument("--executions", type=int, default=20, help="executions through the mock controller")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "91") or 91))
    parser.add_argument("--work", type=Path, default=None, help="folder of logs and workcells (default: a temp dir)")
    parser.add_argument("--bundled", action="store_true", help="use config/tasks/*.yaml instead of generating")
    args = parser.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    work = args.work or Path(tempfile.mkdtemp(prefix="moveit_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()

    if args.bundled:
        from aastar_ros.bench.run import bundled_task_files

        task_files, source = bundled_task_files(), "bundled config/tasks/*.yaml"
    else:
        from aastar_ros.bench.workcells import GeneratorOptions, ensure_workcells

        seeds = parse_seeds(args.seeds)
        outside = [s for s in seeds if s not in REPORT_SEEDS]
        if outside:
            parser.error(f"seeds {outside} are not report seeds ({REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1})")
        task_files = ensure_workcells(seeds, work / "workcells", GeneratorOptions(), jobs=1, log=log)
        source = f"generated workcells, report seeds {format_seeds(seeds)} (aastar tasks generate)"

    rows = bench_round_trips(task_files, args.tasks_per_cell, args.repetitions, args.domain_id, work)

    # (b) and (c): one node as move_group on the table cell, and the mock controller.
    table = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    script = Path(sys.executable).with_name("aastar")
    controller_cmd = ([str(script)] if script.is_file() else [sys.executable, "-m", "aastar_ros.cli"]) + \
        ["mock-controller"]
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    controller_log = work / "mock_controller.log"
    log("(b) starting the node and the mock controller")
    with open(controller_log, "w") as handle:
        controller = subprocess.Popen(controller_cmd, env=env, stdout=handle, stderr=subprocess.STDOUT)
    session = None
    try:
        session = Session(args.domain_id, work, "bc_node", "table.yaml")
        home = [0.0] * 6
        goals = [tuple(table.tasks[0].goal), tuple(table.tasks[0].start), tuple(table.tasks[4].goal), tuple(home)]
        motion, node_side, exec_ok, failures = bench_execution(session, controller, controller_log, goals,
                                                               args.executions)
        rss_before = rss_kib(session.child.pid)
        log(f"(c) {args.requests} requests alternating ~/plan and plan_kinematic_path")
        samples, codes, times = bench_rss(session, table.tasks, args.requests)
    finally:
        exit_code = session.close() if session is not None else None
        controller.send_signal(2)
        try:
            controller.wait(15.0)
        except subprocess.TimeoutExpired:
            controller.kill()

    # -- tables --
    print(f"# move_group front end benchmark\n")
    print(f"Commit {commit()}; ROS_DOMAIN_ID {args.domain_id}; tasks: {source}, first {args.tasks_per_cell} tasks "
          f"of each; {args.repetitions} round trips per task and front end, alternating which goes first; "
          f"wall time {time.monotonic() - started:.0f} s.\n")
    print("## (a) Round trip: plan_kinematic_path vs ~/plan (one node per workcell, roadmap and learning off)\n")
    print("| workcell | task | ~/plan median [ms] | plan_kinematic_path median [ms] | ratio | codes |")
    print("| --- | --- | --- | --- | --- | --- |")
    ratios, all_plan, all_moveit = [], [], []
    for cell, task, p, m, seen in rows:
        ratio = statistics.median(m) / statistics.median(p)
        ratios.append(ratio)
        all_plan += p
        all_moveit += m
        code_text = ", ".join(sorted({f"{f}:{c}" for f, c in seen}))
        print(f"| {cell} | {task} | {statistics.median(p) * 1e3:.1f} | {statistics.median(m) * 1e3:.1f} | "
              f"{ratio:.2f}x | {code_text} |")
    print()
    print("| measure | n | median | p95 | max |")
    print("| --- | --- | --- | --- | --- |")
    print(stats_row("~/plan round trip [ms]", all_plan))
    print(stats_row("plan_kinematic_path round trip [ms]", all_moveit))
    print(stats_row("paired ratio per task (plan_kinematic_path / ~/plan) [x]", ratios, 1.0, 3))
    print(f"\nMedian paired ratio {statistics.median(ratios):.3f}x (target <= 1.2x).\n")

    print("## (b) Execute through the mock controller (`aastar mock-controller`)\n")
    print("| measure | n | median | p95 | max |")
    print("| --- | --- | --- | --- | --- |")
    print(stats_row("goal sent -> first /joint_states away from the start [ms]", motion))
    print(stats_row("goal sent -> controller's 'goal of N points' log line [ms]", node_side))
    ok = sum(1 for x in exec_ok if x)
    print(f"\n{ok} of {len(exec_ok)} executions succeeded (target: median of the first row <= 20 ms; /joint_states "
          f"at 100 Hz adds up to 10 ms).{' Failures: ' + '; '.join(failures) if failures else ''}\n")

    print(f"## (c) Node RSS, {args.requests} requests alternating ~/plan and plan_kinematic_path (table cell)\n")
    ref = dict(samples).get(500)
    print("| requests | VmRSS [MiB] | above the RSS after 500 [MiB] |")
    print("| --- | --- | --- |")
    print(f"| before (after the executions) | {rss_before / 1024:.1f} | - |")
    for i, kib in samples:
        above = "-" if ref is None or kib is None or i < 500 else f"{(kib - ref) / 1024:+.1f}"
        print(f"| {i} | {kib / 1024:.1f} | {above} |")
    print()
    print("| measure | n | median | p95 | max |")
    print("| --- | --- | --- | --- | --- |")
    print(stats_row("~/plan round trip [ms]", times["plan"]))
    print(stats_row("plan_kinematic_path round trip [ms]", times["moveit"]))
    code_text = ", ".join(f"{f} {c}: {n}" for (f, c), n in sorted(codes.items(), key=str))
    final = samples[-1][1]
    if ref is not None and final is not None:
        print(f"\nRSS after {samples[-1][0]} requests is {(final - ref) / 1024:+.1f} MiB from the RSS after 500 "
              f"(target <= +30 MiB). Codes: {code_text}. Node exit code {exit_code}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
