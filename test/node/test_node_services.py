"""Learning under concurrent requests, obstacles at runtime, latched markers, matrix reset, the remaining codes."""

from __future__ import annotations

import shutil
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import Pose
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from shape_msgs.msg import SolidPrimitive
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from aastar_interfaces.srv import PlanPath, SetObstacles
from aastar_ros import paths
from aastar_ros.core import load_matrix
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import Obstacle, Scene, load_scene
from aastar_ros.robot.tasks import load_tasks
from node_harness import EASY_GOAL, plan_request

R = PlanPath.Response


@pytest.fixture(scope="module")
def learner(ros, tmp_path_factory):
    matrix = tmp_path_factory.mktemp("learn") / "matrix.json"
    node = ros.start_planner(scene_file="free.yaml", matrix_file=str(matrix), timeout=5.0)
    return node, matrix


def _pose(x, y, z):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    return pose


def _box(size):
    return SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(size))


def test_concurrent_requests_are_all_answered_and_counted(ros, learner):
    node, matrix = learner
    before = node.store.learned.step
    clients = [ros.client(PlanPath, "/aastar_planner/plan") for _ in range(2)]
    goals = [EASY_GOAL, (0.4, 0.6, 1.1, 0.2, 0.7, 0.1), (-0.5, 0.4, 1.3, 0.0, 0.6, 0.3)]
    steps, errors = [], []

    def send(client):
        for goal in goals:
            response = ros.call(client, plan_request(goal=goal, learn=True))
            if response.error_code != R.SUCCESS:
                errors.append(response.message)
            steps.append(response.learning_step)

    threads = [threading.Thread(target=send, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    # Six updates, serialised: every step from before + 1 to before + 6 exactly once.
    assert sorted(steps) == list(range(before + 1, before + 7))
    saved = load_matrix(matrix)
    assert saved.step == before + 6 and len(saved.history) == before + 6


def test_learn_false_does_not_change_the_matrix(ros, learner):
    node, matrix = learner
    before = load_matrix(matrix).step
    response = ros.call(ros.client(PlanPath, "/aastar_planner/plan"), plan_request(learn=False))
    assert response.error_code == R.SUCCESS and response.learning_step == before
    assert load_matrix(matrix).step == before


def test_reset_matrix_keeps_a_backup(ros, learner):
    node, matrix = learner
    step = load_matrix(matrix).step
    assert step > 0
    response = ros.call(ros.client(Trigger, "/aastar_planner/reset_matrix"), Trigger.Request())
    assert response.success, response.message
    assert load_matrix(matrix).step == 0
    backups = sorted(matrix.parent.glob(matrix.name + ".backup-*"))
    assert backups and load_matrix(backups[-1]).step == step
    assert str(backups[-1]) in response.message
    answer = ros.call(ros.client(PlanPath, "/aastar_planner/plan"), plan_request(learn=True))
    assert answer.error_code == R.SUCCESS and answer.learning_step == 1


def test_set_obstacles_changes_the_answer_and_markers_follow(ros, learner):
    node, _ = learner
    plan = ros.client(PlanPath, "/aastar_planner/plan")
    set_obstacles = ros.client(SetObstacles, "/aastar_planner/set_obstacles")
    robot = node.robot
    tool = robot.frame_position(EASY_GOAL, "load_point")
    assert ros.call(plan, plan_request()).error_code == R.SUCCESS

    # A sphere around the tool at the goal, added to the floor.
    sphere = SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[0.08])
    answer = ros.call(set_obstacles, SetObstacles.Request(names=["probe"], primitives=[sphere],
                                                          poses=[_pose(*tool)], append=True))
    assert answer.success, answer.message
    response = ros.call(plan, plan_request())
    assert response.error_code == R.GOAL_IN_COLLISION, response.message
    assert "probe" in response.message

    # A late subscriber still gets the current markers (transient local).
    latched = []
    got = threading.Event()
    sub = ros.client_node.create_subscription(
        MarkerArray, "/aastar_planner/scene_markers", lambda m: (latched.append(m), got.set()),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        assert got.wait(5.0), "no latched markers for a late subscriber"
    finally:
        # Left to the harness's shutdown: destroying a subscription while the executor spins it
        # in other threads can wedge that executor (seen: every later call of the module timed out).
        ros.keep(sub)
    markers = latched[-1].markers
    assert markers[0].action == Marker.DELETEALL
    by_name = {m.text: m for m in markers[1:]}
    assert set(by_name) == {"floor", "probe"}
    assert by_name["probe"].type == Marker.SPHERE and by_name["probe"].scale.x == pytest.approx(0.16)
    assert by_name["probe"].pose.position.x == pytest.approx(tool[0])

    # Refused requests name the problem and change nothing.
    cone = SolidPrimitive(type=SolidPrimitive.CONE, dimensions=[0.1, 0.1])
    for request, words in [
        (SetObstacles.Request(names=["a", "b"], primitives=[_box((0.1, 0.1, 0.1))], poses=[_pose(1, 1, 1)]),
         ["one entry per obstacle"]),
        (SetObstacles.Request(names=["c"], primitives=[cone], poses=[_pose(1, 1, 1)]), ["'c'", "CONE"]),
        (SetObstacles.Request(names=["d"], primitives=[_box((0.1, -0.1, 0.1))], poses=[_pose(1, 1, 1)]),
         ["'d'", "> 0"]),
        (SetObstacles.Request(names=["probe"], primitives=[sphere], poses=[_pose(1, 1, 1)], append=True),
         ["'probe'", "already used"]),
    ]:
        answer = ros.call(set_obstacles, request)
        assert not answer.success
        for word in words:
            assert word in answer.message, (word, answer.message)
    assert node.world.scene.names == ("floor", "probe")

    # Replacing the obstacles (append false) removes the probe: the goal is free again.
    floor = SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[4.0, 4.0, 0.1])
    answer = ros.call(set_obstacles, SetObstacles.Request(names=["floor"], primitives=[floor],
                                                          poses=[_pose(0.0, 0.0, -0.05)], append=False))
    assert answer.success, answer.message
    assert ros.call(plan, plan_request()).error_code == R.SUCCESS


def test_long_plan_does_not_block_other_services(ros, tmp_path):
    """While a long plan runs, set_obstacles and a second, short plan are answered."""
    node = ros.start_planner("slow", scene_file="shelf.yaml", epsilon=1.0, resolution=0.1,
                             matrix_file=str(tmp_path / "m.json"))
    try:
        plan = ros.client(PlanPath, "/slow/aastar_planner/plan")
        set_obstacles = ros.client(SetObstacles, "/slow/aastar_planner/set_obstacles")
        done = threading.Event()
        # Exact A* (epsilon 1) on the fine lattice (0.1 rad) between shelf compartments: runs into its 2 s budget.
        hard = next(t for t in load_tasks(paths.config_dir() / "tasks" / "shelf.yaml").tasks
                    if t.name == "low_to_upper_front")
        future = plan.call_async(plan_request(start=hard.start, goal=hard.goal, timeout=2.0))
        future.add_done_callback(lambda _: done.set())
        # The plan services have an executor of their own (node/request_lane.py): requests to two services are not
        # taken in the order sent. The obstacles change only once the long plan runs in the shelf's world (it
        # takes its world a few milliseconds after it enters the pipeline, then searches for 2 s).
        deadline = time.monotonic() + 10.0
        while node.pipeline.in_flight < 1:
            assert time.monotonic() < deadline and not done.is_set(), "the long plan never started"
            time.sleep(0.005)
        time.sleep(0.3)
        floor = SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[4.0, 4.0, 0.1])
        answer = ros.call(set_obstacles, SetObstacles.Request(names=["floor"], primitives=[floor],
                                                              poses=[_pose(0.0, 0.0, -0.05)]), timeout=1.5)
        assert answer.success
        short = ros.call(plan, plan_request(goal=(0.1, 0.3, 1.2, 0.0, 0.5, 0.0)), timeout=1.5)
        assert short.error_code == R.SUCCESS, short.message
        assert not done.is_set(), "the long plan ended first; the test proves nothing"
        assert done.wait(30)
        assert future.result().error_code == R.TIMED_OUT, future.result().message
    finally:
        ros.stop_planner(node)


def test_no_path_for_matrix(ros, tmp_path):
    """Rows longer than every joint range: only the straight connection is tried, and it hits the box."""
    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    task = tasks.tasks[0]
    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, tasks.scene())
    assert checker.explain(task.start) is None and checker.explain(task.goal) is None
    assert not checker.is_motion_valid(np.array(task.start), np.array(task.goal))
    node = ros.start_planner("coarse", scene_file="table.yaml", resolution=6.0, matrix_file=str(tmp_path / "m.json"))
    try:
        response = ros.call(ros.client(PlanPath, "/coarse/aastar_planner/plan"),
                            plan_request(start=task.start, goal=task.goal))
        assert response.error_code == R.NO_PATH_FOR_MATRIX, response.message
        assert "resolution 6.0" in response.message
    finally:
        ros.stop_planner(node)


def test_planning_failed_when_no_trajectory_passes_the_check(ros, tmp_path):
    """Margin 0: a sphere the straight motion grazes between the motion check's samples, found by the replay check.

    The planner accepts the straight line (its samples miss the sphere); the trajectory's denser check finds the
    contact on the planned segment itself, which no blend changes, and without a margin nothing proves the
    segment free between samples: the plan is refused.
    """
    robot = RobotModel.manutec_r2()
    floor = Obstacle(name="floor", shape="box", params=(4.0, 4.0, 0.1), xyz=(0.0, 0.0, -0.05), rpy=(0.0, 0.0, 0.0))
    start, goal = np.array([-0.6, 0.3, 1.2, 0.0, 0.5, 0.0]), np.array([0.6, 0.3, 1.2, 0.0, 0.5, 0.0])
    samples = np.sort(CollisionChecker(robot, Scene((floor,)), resolution=0.05).interior_samples(start, goal), axis=0)
    between = (samples[len(samples) // 2] + samples[len(samples) // 2 + 1]) / 2
    tool = robot.frame_position(between, "load_point")

    def sphere(below: float) -> Scene:
        return Scene((floor, Obstacle(name="sphere", shape="sphere", params=(0.01,), rpy=(0.0, 0.0, 0.0),
                                      xyz=(float(tool[0]), float(tool[1]), float(tool[2] - below)))))

    def accepted(below: float) -> bool:
        return CollisionChecker(robot, sphere(below), resolution=0.05).is_motion_valid(start, goal)

    near, far = 0.0, 0.2   # the closest sphere the motion check still accepts, by bisection of its depth
    assert not accepted(near) and accepted(far)
    for _ in range(30):
        mid = (near + far) / 2
        near, far = (near, mid) if accepted(mid) else (mid, far)
    scene = sphere(far)
    assert not CollisionChecker(robot, scene).is_state_valid(between), "the sphere must touch between the samples"
    scene_file = tmp_path / "grazed.yaml"
    lines = ["obstacles:"]
    for o in scene.obstacles:
        shape = f"box: {{size: {list(o.params)!r}}}" if o.shape == "box" else f"sphere: {{radius: {o.params[0]!r}}}"
        lines += [f"  - name: {o.name}", f"    {shape}", f"    pose: {{xyz: {list(o.xyz)!r}}}"]
    scene_file.write_text("\n".join(lines) + "\n")
    assert load_scene(scene_file).obstacles == scene.obstacles   # every digit as checked here
    node = ros.start_planner("strict", scene_file=str(scene_file), margin=0.0, matrix_file=str(tmp_path / "m.json"),
                             **{"trajectory.verify_step": 0.001})
    try:
        response = ros.call(ros.client(PlanPath, "/strict/aastar_planner/plan"),
                            plan_request(start=tuple(start), goal=tuple(goal), learn=True))
        assert response.error_code == R.PLANNING_FAILED, response.message
        assert "collides with obstacle 'sphere'" in response.message
        assert "the planned path itself fails the check" in response.message
        assert len(response.trajectory.points) == 0
        assert response.learning_step == 0, "a refused plan must not be learned from"
    finally:
        ros.stop_planner(node)


def test_matrix_file_error_when_the_file_cannot_be_written(ros, tmp_path):
    folder = tmp_path / "gone"
    node = ros.start_planner("readonly", scene_file="free.yaml", matrix_file=str(folder / "m.json"))
    try:
        shutil.rmtree(folder)
        folder.write_text("a file where the matrix folder was\n")
        response = ros.call(ros.client(PlanPath, "/readonly/aastar_planner/plan"), plan_request(learn=True))
        assert response.error_code == R.MATRIX_FILE_ERROR, response.message
        assert str(folder / "m.json") in response.message
        assert len(response.trajectory.points) > 0   # the plan itself is good
    finally:
        ros.stop_planner(node)
