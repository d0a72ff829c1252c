"""Job: the feedback rate holds while the roadmap's turns alternate with the search; a node phase is sent at once."""

import threading
from dataclasses import dataclass

from aastar_interfaces.action import PlanPath

from aastar_ros.node.jobs import Job


@dataclass
class Progress:
    expansions: int
    phase: str
    bound: float = float("inf")
    direction: str = "forward"
    matrix: str = "initial"


class RecordingGoal:
    """Stands in for rclpy's ServerGoalHandle: keeps what the job publishes."""

    is_cancel_requested = False

    def __init__(self):
        self.sent = []

    def publish_feedback(self, msg):
        self.sent.append(msg)


def test_roadmap_turns_do_not_raise_the_feedback_rate_but_node_phases_are_sent_at_once():
    now = [0.0]
    goal = RecordingGoal()
    job = Job(threading.Event(), goal, PlanPath.Feedback, rate_hz=5.0, clock=lambda: now[0])
    # One second of turns every 10 ms: search, roadmap, search, ...
    for k in range(100):
        now[0] = k * 0.01
        job.monitor(Progress(expansions=10 * k, phase="roadmap" if k % 2 else None))
    assert 5 <= len(goal.sent) <= 6, [m.phase for m in goal.sent]
    assert {m.phase for m in goal.sent} <= {"search", "roadmap"}
    gaps = [b.elapsed - a.elapsed for a, b in zip(goal.sent, goal.sent[1:])]
    assert min(gaps) >= 0.2 - 1e-9
    before = len(goal.sent)
    now[0] = 1.001
    job.set_phase("timing")              # a phase of the node's own: sent at once
    assert len(goal.sent) == before + 1 and goal.sent[-1].phase == "timing"
    assert goal.sent[-1].expansions == 990
