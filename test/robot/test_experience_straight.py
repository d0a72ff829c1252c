"""A free straight line through Experience.plan with the roadmap first: its motion is checked once (real Pinocchio/Coal
checks), and the answer is the search's, field for field."""

import numpy as np
import pytest

from aastar_ros.experience import RoadmapStore
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.experience import Experience, ExperienceOptions
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.tasks import load_tasks


@pytest.fixture(scope="module")
def free(tasks_dir):
    tasks = load_tasks(tasks_dir / "free.yaml")
    return tasks, tasks.scene()


def _fields(r):
    return (r.path.tobytes(), r.final_path.tobytes(), r.rows, r.cost, r.epsilon, r.expansions, r.state_checks,
            r.motion_checks, r.reference_points, r.termination, r.matrix, r.direction, r.goal_index,
            r.extra.get("expansions_by_direction"))


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_free_line_asked_with_the_roadmap_first_is_checked_once(r2, free, tmp_path, backend):
    tasks, scene = free
    checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN, backend=backend)
    task = next(t for t in tasks.tasks if checker.is_motion_valid(np.array(t.start), np.array(t.goal)))
    planner = JointSpacePlanner(r2, checker)
    store = RoadmapStore(tmp_path / "r.sqlite", r2.name, r2.joint_names, log=lambda *a: None)
    try:
        experience = Experience(store, ExperienceOptions(plain_first=0))   # the straight motion is checked first
        checker.reset_counters()
        result = experience.plan(planner, task.start, task.goal, timeout=10.0)
        assert checker.motion_checks == 1   # the search took the verdict of the check before the query
        assert result.extra["answered_by"] == "initial_matrix" and result.expansions == 1
        plain = planner.plan(task.start, task.goal, timeout=10.0)   # the search alone, as before
        assert _fields(result) == _fields(plain)
    finally:
        store.close()
