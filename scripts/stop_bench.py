"""How fast the node stops: action cancel latency, SIGTERM/SIGINT exit times, feedback rate; printed as tables.

The node runs as a child process (the aastar_planner console script) on this machine's loopback
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). Figures:
  cancel:   an anytime plan in the shelf (low_to_upper_front, 30 s budget) is canceled once it searches; the time
            from sending the cancel request to receiving the canceled result, as a client sees it.
  stop:     the time from the signal to the process's exit, mid-search (SIGTERM and SIGINT), right after a burst
            of 18 learn requests from three clients, and idle.
  feedback: messages per second of the action's feedback during a 3 s anytime plan, and the gaps between them.

Usage: python scripts/stop_bench.py [--cancels 30] [--runs 10] [--domain-id N] [--work DIR]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from aastar_interfaces.action import PlanPath as PlanPathAction  # noqa: E402
from aastar_ros import paths  # noqa: E402
from aastar_ros.node.client import action_client, action_probe_goal, call, connect_action  # noqa: E402
from aastar_ros.bench.soak import Clients, NodeChild, load_mix, plan_request  # noqa: E402
from aastar_ros.robot.tasks import load_tasks  # noqa: E402

HARD = next(t for t in load_tasks(paths.config_dir() / "tasks" / "shelf.yaml").tasks if t.name == "low_to_upper_front")


def _goal(task, timeout: float, learn: bool = False):
    request = plan_request(task.start, task.goal, learn, timeout)
    return PlanPathAction.Goal(start=request.start, goal=request.goal, learn=learn, timeout=timeout)


class Goal:
    """One goal: its feedback times, whether it searches, its result."""

    def __init__(self, action, goal):
        self.feedback, self.searching, self.done, self.result = [], threading.Event(), threading.Event(), None
        self.handle = None
        accepted = threading.Event()

        def on_feedback(msg):
            self.feedback.append((time.monotonic(), msg.feedback))
            if msg.feedback.expansions > 0:
                self.searching.set()

        def on_result(future):
            self.result, self.finished = future.result(), time.monotonic()
            self.done.set()

        def on_accept(future):
            self.handle = future.result()
            accepted.set()
            self.handle.get_result_async().add_done_callback(on_result)

        action.send_goal_async(goal, feedback_callback=on_feedback).add_done_callback(on_accept)
        if not accepted.wait(10.0):
            raise RuntimeError("no goal response")


def _start(domain_id: int, work: Path, label: str, scene: str, extra=(), clients: int = 1):
    child = NodeChild(domain_id, work / f"{label}_{time.monotonic_ns()}.log", work / f"{label}.json", scene, 10.0,
                      extra=extra)
    pool = Clients(domain_id, clients)
    pool.connect(child)
    action = action_client(pool.nodes[0], PlanPathAction, "/aastar_planner/plan_path")
    connect_action(action, action_probe_goal(PlanPathAction), 30.0)
    return child, pool, action


def _exit_time(child: NodeChild, signum) -> float:
    sent = time.monotonic()
    child.proc.send_signal(signum)
    try:
        child.proc.wait(30.0)
    except Exception:  # noqa: BLE001
        child.kill()
        return float("inf")
    return time.monotonic() - sent


def measure_cancels(domain_id: int, work: Path, count: int) -> list[float]:
    child, pool, action = _start(domain_id, work, "cancel", "shelf.yaml", ("-p", "anytime:=true"))
    out = []
    try:
        for _ in range(count):
            goal = Goal(action, _goal(HARD, 30.0, learn=True))
            if not goal.searching.wait(20.0):
                raise RuntimeError("the plan never searched")
            sent = time.monotonic()
            goal.handle.cancel_goal_async()
            if not goal.done.wait(10.0):
                raise RuntimeError("no result after the cancel")
            out.append(goal.finished - sent)
    finally:
        pool.close()
        child.stop()
    return out


def measure_feedback(domain_id: int, work: Path, runs: int = 3) -> list[tuple[float, float, float]]:
    child, pool, action = _start(domain_id, work, "feedback", "shelf.yaml", ("-p", "anytime:=true"))
    out = []
    try:
        for _ in range(runs):
            goal = Goal(action, _goal(HARD, 3.0))
            goal.done.wait(30.0)
            times = [t for t, f in goal.feedback if f.phase == "search"]
            gaps = [b - a for a, b in zip(times, times[1:])]
            out.append(((len(times) - 1) / (times[-1] - times[0]), statistics.median(gaps),
                        sorted(gaps)[int(0.95 * (len(gaps) - 1))]))
    finally:
        pool.close()
        child.stop()
    return out


def measure_stops(domain_id: int, work: Path, runs: int) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {"SIGTERM mid-search": [], "SIGINT mid-search": [],
                                     "SIGTERM after 18 learn requests": [], "SIGTERM idle": []}
    mix, scene = load_mix("free.yaml", timeout_s=5.0, invalid_share=0.0, seed=5)
    tasks = mix.tasks + [(g, s) for s, g in mix.tasks]
    for run in range(runs):
        for signum, label in ((signal.SIGTERM, "SIGTERM mid-search"), (signal.SIGINT, "SIGINT mid-search")):
            child, pool, action = _start(domain_id, work, "mid", "shelf.yaml", ("-p", "anytime:=true"))
            try:
                goal = Goal(action, _goal(HARD, 30.0, learn=True))
                goal.searching.wait(20.0)
                times[label].append(_exit_time(child, signum))
            finally:
                pool.close()
        child, pool, _action = _start(domain_id, work, "burst", str(scene), clients=3)
        try:
            def learn(client, offset):
                for k in range(6):
                    start, goal = tasks[(offset + k) % len(tasks)]
                    call(client, plan_request(start, goal, True, 5.0), 30.0)
            threads = [threading.Thread(target=learn, args=(c, 6 * i)) for i, c in enumerate(pool.clients)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            times["SIGTERM after 18 learn requests"].append(_exit_time(child, signal.SIGTERM))
        finally:
            pool.close()
        child, pool, _action = _start(domain_id, work, "idle", "free.yaml")
        pool.close()
        times["SIGTERM idle"].append(_exit_time(child, signal.SIGTERM))
        print(f"run {run + 1}/{runs} done", file=sys.stderr)
    return times


def _row(label: str, values: list[float], scale: float = 1000.0) -> str:
    v = sorted(values)
    p95 = v[int(0.95 * (len(v) - 1))]
    return (f"| {label} | {len(v)} | {scale * v[0]:.0f} | {scale * statistics.median(v):.0f} | {scale * p95:.0f} | "
            f"{scale * v[-1]:.0f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cancels", type=int, default=30, help="cancels measured (default 30)")
    parser.add_argument("--runs", type=int, default=10, help="node starts per stop case (default 10)")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "77")))
    parser.add_argument("--work", type=Path, default=None, help="folder for logs and matrix files (default: temp)")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="aastar_stop_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_LOG_DIR", str(work / "ros_log"))

    cancels = measure_cancels(args.domain_id, work, args.cancels)
    feedback = measure_feedback(args.domain_id, work)
    stops = measure_stops(args.domain_id, work, args.runs)
    print("| measured | n | min [ms] | median [ms] | p95 [ms] | max [ms] |")
    print("| --- | --- | --- | --- | --- | --- |")
    print(_row("cancel request -> canceled result (mid-search)", cancels))
    for label, values in stops.items():
        print(_row(f"{label}: signal -> process exit", values))
    print()
    print("| feedback run | search-phase rate [Hz] | median gap [ms] | p95 gap [ms] |")
    print("| --- | --- | --- | --- |")
    for i, (rate, median, p95) in enumerate(feedback, 1):
        print(f"| {i} | {rate:.2f} | {1000 * median:.0f} | {1000 * p95:.0f} |")
    print(f"\nlogs: {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
