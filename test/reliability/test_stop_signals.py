"""SIGTERM and SIGINT stop the node (a child process) within a second, mid-search and after a burst of learning.

What ros2 launch, systemd and container runtimes send. Mid-search: the plan in flight is answered PREEMPTED, nothing
is learned from it and the matrix file stays byte for byte as it was. After (and during) a burst of learn requests:
the matrix file loads, agrees with its own history and holds every acknowledged step. Many runs, with the
figures: scripts/stop_bench.py (docs/ros_interface.md#stopping).
"""

from __future__ import annotations

import signal
import threading
import time

import pytest
from action_msgs.msg import GoalStatus

from aastar_interfaces.action import PlanPath as PlanPathAction
from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.core import load_matrix
from aastar_ros.node.client import action_client, action_probe_goal, call, connect_action
from aastar_ros.bench.soak import Clients, NodeChild, load_mix, matrix_problems, plan_request
from aastar_ros.robot.tasks import load_tasks

R = PlanPath.Response
STOP_LIMIT_S = 1.0
SHELF = {t.name: t for t in load_tasks(paths.config_dir() / "tasks" / "shelf.yaml").tasks}
QUICK = next(t for t in load_tasks(paths.config_dir() / "tasks" / "shelf_train.yaml").tasks if t.name == "train_c")
HARD = SHELF["low_to_upper_front"]


def _stop(child: NodeChild, signum) -> float:
    """Send `signum`; return the seconds until the process has exited (it is killed after 15 s)."""
    sent = time.monotonic()
    child.proc.send_signal(signum)
    try:
        child.proc.wait(15.0)
    except Exception:  # noqa: BLE001 - the hang this test exists for: kill it and report
        child.kill()
        pytest.fail(f"the node was still running 15 s after {signal.Signals(signum).name}:\n{child.output()[-3000:]}")
    return time.monotonic() - sent


def _goal(task, learn: bool, timeout: float):
    request = plan_request(task.start, task.goal, learn, timeout)
    return PlanPathAction.Goal(start=request.start, goal=request.goal, learn=learn, timeout=timeout)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_a_signal_mid_search_cancels_the_plan_and_stops_the_node(domain_id, work, signum):
    matrix = work / f"mid_{signum}.json"
    child = NodeChild(domain_id, work / f"mid_{signum}_{time.monotonic_ns()}.log", matrix, "shelf.yaml", 10.0,
                      extra=("-p", "anytime:=true"))
    clients = Clients(domain_id, 1)
    try:
        clients.connect(child)
        # A learned step first, so that there is a file to keep unchanged.
        first = call(clients.clients[0], plan_request(QUICK.start, QUICK.goal, True, 1.0), 30.0)
        assert first is not None and first.error_code == R.SUCCESS, first and first.message
        before = matrix.read_bytes()
        action = action_client(clients.nodes[0], PlanPathAction, "/aastar_planner/plan_path")
        connect_action(action, action_probe_goal(PlanPathAction), 30.0)
        searching, finished, got = threading.Event(), threading.Event(), {}
        future = action.send_goal_async(_goal(HARD, True, 30.0),
                                        feedback_callback=lambda m: m.feedback.expansions > 0 and searching.set())

        def on_accept(f):
            f.result().get_result_async().add_done_callback(lambda r: (got.update(r=r.result()), finished.set()))
        future.add_done_callback(on_accept)
        assert searching.wait(20.0), "the plan never started searching"
        stopped = _stop(child, signum)
        assert finished.wait(2.0), "the plan in flight got no result before the node left"
    finally:
        clients.close()
        if child.alive():
            child.kill()
    out = child.output()
    print(f"\n{signal.Signals(signum).name} mid-search: node exited {stopped:.3f} s after the signal")
    assert child.proc.returncode == 0, out[-3000:]
    assert stopped <= STOP_LIMIT_S, f"{stopped:.2f} s to stop"
    result = got["r"]
    assert result.status == GoalStatus.STATUS_ABORTED and result.result.error_code == R.PREEMPTED
    assert "shutting down" in result.result.message and "nothing learned" in result.result.message
    assert matrix.read_bytes() == before, "a plan canceled by the shutdown must leave the matrix file as it was"
    assert "Traceback" not in out and "was still running" not in out, out[-3000:]


@pytest.mark.parametrize("during", [False, True], ids=["after", "during"])
def test_a_signal_after_or_during_a_burst_of_learning_leaves_every_step(domain_id, work, during):
    """18 learn requests from three clients at once (the report: all answered, still running 20 s after SIGTERM)."""
    mix, scene = load_mix("free.yaml", timeout_s=5.0, invalid_share=0.0, seed=5)
    matrix = work / f"burst_{during}_{time.monotonic_ns()}.json"
    child = NodeChild(domain_id, work / f"burst_{time.monotonic_ns()}.log", matrix, str(scene), 5.0)
    clients = Clients(domain_id, 3)
    acks, answers, lock = [], [0], threading.Lock()
    tasks = mix.tasks + [(g, s) for s, g in mix.tasks]

    def learn(client, offset):
        for k in range(6):
            start, goal = tasks[(offset + k) % len(tasks)]
            response = call(client, plan_request(start, goal, True, 5.0), 30.0)
            if response is None:
                return   # the node left while this one was in flight
            with lock:
                answers[0] += 1
                if response.error_code == R.SUCCESS:
                    acks.append(int(response.learning_step))

    try:
        clients.connect(child)
        threads = [threading.Thread(target=learn, args=(c, 6 * i)) for i, c in enumerate(clients.clients)]
        for t in threads:
            t.start()
        if during:
            deadline = time.monotonic() + 60
            while answers[0] < 7 and time.monotonic() < deadline:
                time.sleep(0.01)
        else:
            for t in threads:
                t.join(120)
            assert answers[0] == 18
        stopped = _stop(child, signal.SIGTERM)
        for t in threads:
            t.join(40)
    finally:
        clients.close()
        if child.alive():
            child.kill()
    out = child.output()
    print(f"\nSIGTERM {'during' if during else 'after'} a burst of 18 learn requests ({answers[0]} answered): "
          f"exited {stopped:.3f} s after the signal")
    assert child.proc.returncode == 0, out[-3000:]
    assert stopped <= STOP_LIMIT_S, f"{stopped:.2f} s to stop"
    learned, problems = matrix_problems(matrix)
    assert problems == [], problems
    assert sorted(acks) == list(range(1, len(acks) + 1)), f"every acknowledged step exactly once: {sorted(acks)}"
    # A step being saved when the signal came is finished (its answer may not have left); none is half written.
    assert len(acks) <= learned.step <= len(acks) + 3
    if not during:
        assert learned.step == len(acks)
    assert load_matrix(matrix).step == learned.step
    assert "Traceback" not in out, out[-3000:]
