"""The ~/plan_path action over DDS: feedback while it searches, cancel mid-search (PREEMPTED, nothing learned, the
matrix file unchanged), goals beyond max_concurrent_goals rejected. (Its result against the service's answer:
test_node_plan.)"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from aastar_ros.node.client import action_client

from aastar_interfaces.action import PlanPath as PlanPathAction
from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.node.conversions import joint_state
from aastar_ros.robot.tasks import load_tasks
from node_harness import JOINTS, ActionCall, LogWatch, plan_request, wait_for

R = PlanPath.Response
SHELF = {t.name: t for t in load_tasks(paths.config_dir() / "tasks" / "shelf.yaml").tasks}
HARD = SHELF["low_to_upper_front"]     # anytime search towards epsilon 1: runs into any budget given here
QUICK = next(t for t in load_tasks(paths.config_dir() / "tasks" / "shelf_train.yaml").tasks if t.name == "train_c")


def _goal(start, goal, learn=False, timeout=5.0):
    return PlanPathAction.Goal(start=joint_state(JOINTS, start), goal=joint_state(JOINTS, goal), learn=learn,
                               timeout=float(timeout))


@pytest.fixture(scope="module")
def shelf(ros, tmp_path_factory):
    """An anytime node in the shelf on the fine lattice (0.1 rad): every plan improves its bound until epsilon 1 or
    the budget."""
    matrix = tmp_path_factory.mktemp("action") / "matrix.json"
    logs = LogWatch(ros, "aastar_planner")
    node = ros.start_planner(namespace="act", scene_file="shelf.yaml", anytime=True, max_concurrent_goals=2, resolution=0.1,
                             feedback_rate=5.0, matrix_file=str(matrix))
    action = action_client(ros.client_node, PlanPathAction, "/act/aastar_planner/plan_path")
    assert action.wait_for_server(timeout_sec=10.0)
    ros.keep(action)
    return node, action, ros.client(PlanPath, "/act/aastar_planner/plan"), matrix, logs


def test_feedback_arrives_a_few_times_a_second_with_the_search_state(ros, shelf):
    node, action, _service, _matrix, _logs = shelf
    call = ActionCall(action, _goal(HARD.start, HARD.goal, timeout=2.0))
    status, result = call.result(30.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.message
    feedback = [f for _t, f in call.feedback]
    times = [t for t, _f in call.feedback]
    phases = [f.phase for f in feedback]
    assert phases[0] == "search" and "timing" in phases, phases
    assert phases.index("timing") > max(i for i, p in enumerate(phases) if p == "search")
    searching = [(t, f) for t, f in call.feedback if f.phase == "search"]
    assert len(searching) >= 5, f"{len(searching)} search feedback messages in 2 s at 5 Hz"
    elapsed = [f.elapsed for f in feedback]
    assert elapsed == sorted(elapsed) and elapsed[-1] < 10.0
    expansions = [f.expansions for _t, f in searching]
    assert expansions == sorted(expansions) and expansions[-1] > 0
    bounds = [f.bound for _t, f in searching]
    assert math.isinf(bounds[0]) or bounds[0] >= 1.0
    finite = [b for b in bounds if math.isfinite(b)]
    assert finite and finite == sorted(finite, reverse=True), f"the proved bound only improves: {bounds}"
    assert result.epsilon <= finite[-1] + 1e-9
    assert all(f.direction in ("forward", "reverse") and f.matrix in ("adaptive", "initial") for f in feedback)
    gaps = np.diff([t for t, f in searching])
    rate = (len(searching) - 1) / (searching[-1][0] - searching[0][0])
    print(f"\nfeedback: {len(feedback)} messages, search phase at {rate:.1f} Hz, median gap "
          f"{1000 * statistics.median(gaps):.0f} ms")
    assert 2.0 <= rate <= 8.0, f"feedback at {rate:.1f} Hz"


def test_cancel_mid_search_answers_preempted_and_learns_nothing(ros, shelf):
    node, action, service, matrix, _logs = shelf
    # A learned step first, so there is a file to keep unchanged.
    first = ros.call(service, plan_request(learn=True, timeout=1.0, start=QUICK.start,
                                           goal=QUICK.goal))
    assert first.error_code == R.SUCCESS and first.learning_step >= 1, first.message
    before, step = matrix.read_bytes(), node.store.learned.step
    latencies = []
    for _ in range(3):
        call = ActionCall(action, _goal(HARD.start, HARD.goal, learn=True, timeout=30.0))
        assert call.accepted
        assert wait_for(lambda: any(f.expansions > 0 for _t, f in call.feedback), timeout=10.0), "never searched"
        sent = call.cancel()
        status, result = call.result(10.0)
        latencies.append(call.finished - sent)
        assert status == GoalStatus.STATUS_CANCELED, (status, result.message)
        assert result.error_code == R.PREEMPTED and "nothing learned" in result.message, result.message
        assert result.expansions > 0 and len(result.trajectory.points) == 0
        assert result.learning_step == step
    assert matrix.read_bytes() == before, "a canceled plan must leave the matrix file as it was"
    assert node.store.learned.step == step
    print(f"\ncancel -> canceled result: {', '.join(f'{1000 * s:.0f} ms' for s in latencies)}")
    # The budget was 30 s: a cancel that did not stop the search would wait for it.
    assert max(latencies) < 2.0, latencies
    # The node goes on planning.
    after = ros.call(service, plan_request(timeout=1.0, start=QUICK.start, goal=QUICK.goal))
    assert after.error_code == R.SUCCESS, after.message


def test_goals_beyond_max_concurrent_goals_are_rejected_with_the_reason_logged(ros, shelf):
    node, action, _service, _matrix, logs = shelf
    running = [ActionCall(action, _goal(HARD.start, HARD.goal, timeout=30.0)) for _ in range(2)]
    try:
        assert all(c.accepted for c in running)
        assert wait_for(lambda: all(c.feedback for c in running), timeout=10.0), "both goals are served at once"
        extra = ActionCall(action, _goal(HARD.start, HARD.goal, timeout=30.0))
        assert not extra.accepted
        assert wait_for(lambda: logs.matching("plan_path: goal rejected: 2 goals are planning already "
                                              "(max_concurrent_goals 2)"), timeout=5.0)
    finally:
        for c in running:
            if c.accepted:
                c.cancel()
    for c in running:
        status, _result = c.result(10.0)
        assert status == GoalStatus.STATUS_CANCELED
    # Slots are free again.
    again = ActionCall(action, _goal(QUICK.start, QUICK.goal, timeout=1.0))
    assert again.accepted and again.result()[0] == GoalStatus.STATUS_SUCCEEDED
