"""The node as users start it: the aastar_planner console script with --params-file, in a child process.

Covers the learned matrix surviving a restart, a corrupt matrix file moved aside, two nodes sharing one file,
and a clean exit on SIGINT.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.core import load_matrix
from aastar_ros.node.client import connect
from node_harness import plan_request

R = PlanPath.Response
SCRIPT = Path(sys.executable).with_name("aastar_planner")


class Child:
    """One aastar_planner process on the harness's domain; its output goes to a file."""

    def __init__(self, ros, tmp_path: Path, matrix: Path, name: str = "aastar_planner", namespace: str = "",
                 extra: tuple[str, ...] = ()):
        assert SCRIPT.is_file(), f"{SCRIPT} missing: the console script is not installed"
        self.log = tmp_path / f"{namespace or 'root'}_{time.monotonic_ns()}.log"
        env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
        env["ROS_DOMAIN_ID"] = str(ros.domain_id)
        args = [str(SCRIPT), "--ros-args", "--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                "-p", "scene_file:=free.yaml", "-p", f"matrix_file:={matrix}"]
        if namespace:
            args += ["-r", f"__ns:=/{namespace}"]
        args += list(extra)
        self._out = open(self.log, "w")
        self.proc = subprocess.Popen(args, env=env, stdout=self._out, stderr=subprocess.STDOUT)
        self.prefix = f"/{namespace}" if namespace else ""
        self.ros = ros

    def plan_client(self):
        client = self.ros.client_node.create_client(PlanPath, f"{self.prefix}/aastar_planner/plan")
        try:
            connect(client, 30.0, lambda: None if self.proc.poll() is None else
                    f"node exited with {self.proc.returncode}")
        except (RuntimeError, TimeoutError) as exc:
            pytest.fail(f"{exc}:\n{self.output()}")
        return client

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.log.read_text(errors="replace")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                pytest.fail(f"node did not exit on SIGINT:\n{self.output()}")
        self._out.close()
        return self.proc.returncode


def test_learned_matrix_survives_a_restart(ros, tmp_path):
    matrix = tmp_path / "m.json"
    first = Child(ros, tmp_path, matrix)
    try:
        client = first.plan_client()
        steps = [ros.call(client, plan_request(learn=True)).learning_step for _ in range(2)]
    finally:
        assert first.stop() == 0, first.output()
    assert steps == [1, 2]
    assert load_matrix(matrix).step == 2

    second = Child(ros, tmp_path, matrix)
    try:
        client = second.plan_client()
        response = ros.call(client, plan_request(learn=True))
    finally:
        assert second.stop() == 0, second.output()
    assert response.error_code == R.SUCCESS, response.message
    assert response.learning_step == 3, "learning must continue from the saved step"
    assert "at learning step 2" in second.output()
    assert load_matrix(matrix).step == 3


def test_corrupt_matrix_file_is_moved_aside_and_reported(ros, tmp_path):
    matrix = tmp_path / "m.json"
    matrix.write_text('{"format": "aastar_ros/learned-matrix", "version": 1, "names": [')   # cut off mid-write
    child = Child(ros, tmp_path, matrix)
    try:
        response = ros.call(child.plan_client(), plan_request(learn=True))
    finally:
        assert child.stop() == 0, child.output()
    moved = list(tmp_path.glob("m.json.corrupt-*"))
    assert len(moved) == 1, list(tmp_path.iterdir())
    assert moved[0].read_text().endswith('"names": [')   # kept as it was
    out = child.output()
    assert "ERROR" in out and "not valid JSON" in out and str(moved[0]) in out
    assert response.error_code == R.SUCCESS and response.learning_step == 1   # started from the initial matrix
    assert load_matrix(matrix).step == 1


def test_mismatched_matrix_file_is_moved_aside(ros, tmp_path):
    matrix = tmp_path / "m.json"
    data_file = tmp_path / "other.json"
    from aastar_ros.core import AdaptiveMatrix, LearnedMatrix, save_matrix

    save_matrix(data_file, LearnedMatrix.fresh(AdaptiveMatrix.unit([0.1] * 3, names=["a", "b", "c"])))
    data_file.rename(matrix)
    child = Child(ros, tmp_path, matrix)
    try:
        child.plan_client()
    finally:
        assert child.stop() == 0, child.output()
    assert list(tmp_path.glob("m.json.corrupt-*"))
    assert "belongs to dimensions ['a', 'b', 'c']" in child.output()


def test_two_nodes_sharing_a_file_lose_no_update(ros, tmp_path):
    matrix = tmp_path / "shared.json"
    first = Child(ros, tmp_path, matrix, namespace="one")
    second = None
    try:
        c1 = first.plan_client()
        second = Child(ros, tmp_path, matrix, namespace="two")
        c2 = second.plan_client()
        steps = []
        for client in (c1, c2, c1, c2):
            try:
                response = ros.call(client, plan_request(learn=True))
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- node one:\n{first.output()}\n--- node two:\n{second.output()}") \
                    from None
            assert response.error_code == R.SUCCESS, response.message
            steps.append(response.learning_step)
    finally:
        codes = [first.stop()] + ([second.stop()] if second else [])
    assert steps == [1, 2, 3, 4], "each node must re-read the other's update before its own"
    assert load_matrix(matrix).step == 4
    assert "shared with another running process" in second.output()
    assert "shared with another" not in first.output()
    assert codes == [0, 0]


def test_a_urdf_that_cannot_be_planned_for_stops_start_up_with_a_message(ros, tmp_path):
    """The console script exits 1 and says which element of the robot is at fault."""
    from aastar_ros.robot.model import MANUTEC_URDF

    urdf = tmp_path / "broken.urdf"
    urdf.write_text(MANUTEC_URDF.read_text().replace('<joint name="joint_4" type="revolute">',
                                                     '<joint name="joint_4" type="continuous">'))
    child = Child(ros, tmp_path, tmp_path / "m.json", extra=("-p", f"urdf_file:={urdf}",
                                                             "-p", "robot_description_timeout:=0.0"))
    try:
        code = child.proc.wait(60)
    finally:
        if child.proc.poll() is None:
            child.proc.kill()
    out = child.output()
    assert code == 1, out
    assert f"aastar_planner: cannot start: {urdf}: joint 'joint_4' on the arm's chain is continuous" in out, out


def test_the_plan_services_and_joint_states_keep_the_planner_node_s_names_and_remaps_on_their_own_lane(ros, tmp_path):
    # ~/plan is served by the node's request lane (aastar_ros/node/request_lane.py), a second node in the process:
    # under the planner node's name, with the planner node's remap rules applied.
    child = Child(ros, tmp_path, tmp_path / "m.json", namespace="cell_7",
                  extra=("-r", "/cell_7/aastar_planner/plan_to_pose:=/cell_7/pose_goals"))
    try:
        client = child.plan_client()            # /cell_7/aastar_planner/plan
        response = ros.call(client, plan_request())
        assert response.error_code == R.SUCCESS, response.message
        node = ros.client_node
        deadline = time.monotonic() + 10.0
        served = {}
        while time.monotonic() < deadline:
            try:
                served = dict(node.get_service_names_and_types_by_node("aastar_planner_requests", "/cell_7"))
            except Exception:  # noqa: BLE001 - the node not discovered yet
                served = {}
            if "/cell_7/pose_goals" in served:
                break
            time.sleep(0.1)
        assert served.get("/cell_7/aastar_planner/plan") == ["aastar_interfaces/srv/PlanPath"], served
        assert served.get("/cell_7/pose_goals") == ["aastar_interfaces/srv/PlanToPose"], served
        assert node.count_services("/cell_7/aastar_planner/plan_to_pose") == 0     # remapped away
        planner = dict(node.get_service_names_and_types_by_node("aastar_planner", "/cell_7"))
        assert "/cell_7/aastar_planner/set_obstacles" in planner and "/cell_7/aastar_planner/plan" not in planner
        # The joint states too: the lane's subscription, in the node's namespace.
        topics = dict(node.get_subscriber_names_and_types_by_node("aastar_planner_requests", "/cell_7"))
        assert topics.get("/cell_7/joint_states") == ["sensor_msgs/msg/JointState"], topics
    finally:
        assert child.stop() == 0, child.output()
