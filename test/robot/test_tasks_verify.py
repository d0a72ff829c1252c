"""Task files (bundled and malformed) and the independent dense path check."""

import numpy as np
import pytest
import yaml

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.errors import TaskError
from aastar_ros.robot.scene import Scene
from aastar_ros.robot.tasks import load_tasks, load_tasks_checked
from aastar_ros.robot.verify import verify_path

SCENES = ["free", "table", "window", "shelf"]


@pytest.mark.parametrize("name", SCENES + [f"{s}_train" for s in SCENES])
def test_bundled_task_sets_are_valid_and_blocked_by_obstacles(name, tasks_dir, r2):
    ts, checker = load_tasks_checked(tasks_dir / f"{name}.yaml", r2)
    assert 3 <= len(ts) <= 6
    if not name.startswith("free"):
        # The straight joint-space segment of every task runs into an obstacle: the planner must go around.
        for t in ts:
            q0, q1 = np.array(t.start), np.array(t.goal)
            reasons = [checker.explain(q) for q in checker.interior_samples(q0, q1, 0.01)]
            assert any(r and "obstacle" in r for r in reasons), t.name


def test_training_and_evaluation_tasks_differ(tasks_dir, r2):
    for s in SCENES:
        a, b = load_tasks(tasks_dir / f"{s}.yaml", r2), load_tasks(tasks_dir / f"{s}_train.yaml", r2)
        assert a.scene_path == b.scene_path
        assert not {(t.start, t.goal) for t in a} & {(t.start, t.goal) for t in b}


def _write(tmp_path, tasks, scene="free.yaml"):
    (tmp_path / "free.yaml").write_text("obstacles:\n  - name: floor\n    box: {size: [4, 4, 0.1]}\n"
                                        "    pose: {xyz: [0, 0, -0.05]}\n")
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump({"scene": scene, "tasks": tasks}))
    return path


@pytest.mark.parametrize("tasks, message", [
    ([{"name": "a", "start": [0] * 6, "goal": [1] * 6}, {"name": "a", "start": [0] * 6, "goal": [0.5] * 6}],
     "task 'a': field 'name' is not unique"),
    ([{"name": "a", "start": [0] * 5, "goal": [1] * 6}], "task 'a': start has 5 values, expected 6"),
    ([{"name": "a", "start": [0] * 6}], "task 'a': missing field 'goal'"),
    ([{"name": "a", "start": [0] * 6, "goal": [0, 0, 0, 0, 2.5, 0]}],
     "task 'a': goal: joint_5 = 2.500 rad is above its upper limit 1.920 rad"),
    ([{"name": "a", "start": [0, 0, 2.8, 0, 0, 0], "goal": [0] * 6}],
     "task 'a': start is not a valid state: link_1 collides with link_4"),
    ([{"name": "a", "start": [0] * 6, "goal": [0] * 6}], "task 'a': start and goal are the same"),
])
def test_bad_tasks_name_the_task_and_what_is_wrong(tmp_path, r2, tasks, message):
    with pytest.raises(TaskError, match=message):
        load_tasks_checked(_write(tmp_path, tasks), r2)


def test_missing_scene_file_is_reported(tmp_path, r2):
    with pytest.raises(TaskError, match="scene file not found"):
        load_tasks(_write(tmp_path, [{"name": "a", "start": [0] * 6, "goal": [1] * 6}], scene="nope.yaml"), r2)


def test_verify_path_finds_the_first_bad_point_and_says_why(r2):
    wall = Scene.from_dict({"obstacles": [{"name": "wall", "box": {"size": [0.01, 3, 3]},
                                           "pose": {"xyz": [1.0, 0, 1.5]}}]})
    c = CollisionChecker(r2, wall)
    front, back = [0, 0.2, 0, 0, 0, 0], [0, 1.2, 0, 0, 0, 0]
    good = verify_path(c, [front, [0, 0.2, 0, 0, 1.0, 0], [1.5, 0.2, 0, 0, 1.0, 0]])
    assert good.ok and good.samples > 3
    report = verify_path(c, [[0, 0.0, 0, 0, 0, 0], front, back])
    assert not report.ok and report.segment == 1
    assert "collides with obstacle 'wall'" in report.reason and report.reason.startswith("segment 1 at t = ")
    # Every earlier sample was valid: the reported point is the first bad one.
    assert c.explain(report.point) is not None
    bad_start = verify_path(c, [[0, 2.5, 0, 0, 0, 0], front])
    assert bad_start.segment == 0 and "joint_2 = 2.500 rad is above" in bad_start.reason
