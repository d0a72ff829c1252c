"""The benchmark through the real node: aastar_planner as a child process, ~/plan called by a plain rclpy client.

What a program calling the service sees: the round trip of a PlanPath request (search, shortcut, trajectory,
messages both ways), with learning and the roadmap off, so every request of a task set starts from the node's initial
matrix and no answer comes from an earlier one (the roadmap has a benchmark of its own, ``aastar roadmap-bench``).
The node runs with its bundled parameter file (config/aastar_planner.yaml) and the task set's scene; its
trajectory is replayed as a joint trajectory controller interpolates it (cubic Hermite between points) and
checked densely for contact.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


class NodeClient:
    """One rclpy context and client node for the whole run; DDS discovery stays on this machine."""

    def __init__(self, domain_id: int, log_dir: Path):
        from ..node.client import spinning_node
        from ..node.ros_env import local_ros_defaults

        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        local_ros_defaults(log_dir)          # before rclpy.init: logs in the run folder
        # The node and its client are both on this machine: discovery never needs to go further.
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["ROS_DOMAIN_ID"] = str(int(domain_id))
        self.domain_id = int(domain_id)
        self.log_dir = log_dir
        self._context = spinning_node("aastar_bench_client", self.domain_id)
        self.node = self._context.__enter__()

    def close(self) -> None:
        self._context.__exit__(None, None, None)


class NodeSession:
    """The planner node on one scene, started as a child process, and a connected ~/plan client."""

    def __init__(self, client: NodeClient, scene_path: Path, matrix_file: Path, tag: str,
                 roadmap_file: Path | None = None):
        """roadmap_file: None = the roadmap off; else the node's roadmap there (a file of this run, emptied)."""
        from aastar_interfaces.srv import PlanPath

        from .. import paths
        from ..node.client import connect
        from ..node.demo import NodeProcess

        self._client_node = client.node
        matrix_file = Path(matrix_file)
        matrix_file.parent.mkdir(parents=True, exist_ok=True)
        if matrix_file.exists():
            matrix_file.unlink()   # a file of this run only: every session starts from the initial matrix
        ros_args = ["--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                    "-p", f"scene_file:={Path(scene_path).resolve()}", "-p", f"matrix_file:={matrix_file}",
                    "-p", "roadmap.enabled:=false"]
        if roadmap_file is not None:
            roadmap_file = Path(roadmap_file)
            for stale in roadmap_file.parent.glob(roadmap_file.name + "*"):
                stale.unlink()    # the database and its -wal / -shm files: every session starts empty
            ros_args[-1] = "roadmap.enabled:=true"
            ros_args += ["-p", f"roadmap.file:={roadmap_file}"]
        self.process = NodeProcess(ros_args, client.domain_id, client.log_dir / f"aastar_planner_{tag}.log")
        self.client = client.node.create_client(PlanPath, "/aastar_planner/plan")
        started = time.perf_counter()
        try:
            connect(self.client, 120.0, lambda: None if self.process.alive()
                    else f"the node exited (code {self.process.proc.returncode}):\n{self.process.tail()}")
        except BaseException:
            self.close()
            raise
        self.connect_time = time.perf_counter() - started

    def request(self, start, goal, timeout_s: float):
        """Send one plan request (learning off); return (response or None, round trip [s])."""
        from aastar_interfaces.srv import PlanPath

        from ..node.client import JOINTS, call
        from ..node.conversions import joint_state

        request = PlanPath.Request(start=joint_state(JOINTS, list(start)), goal=joint_state(JOINTS, list(goal)),
                                   learn=False, timeout=float(timeout_s))
        t0 = time.perf_counter()
        response = call(self.client, request, timeout_s + 30.0)
        return response, time.perf_counter() - t0

    def close(self) -> int:
        """Stop the node (SIGINT, a clean shutdown); return its exit code."""
        try:
            self._client_node.destroy_client(self.client)
        except Exception:  # noqa: BLE001 - the client may never have been made
            pass
        return self.process.stop()


def code_name(code: int) -> str:
    """Return the PlanPath.Response constant name of an error code."""
    from ..node.demo import code_names

    return code_names().get(int(code), str(code))


def replay_check(trajectory, task, contact_checker, step: float) -> tuple[bool, str | None, float | None]:
    """Replay a JointTrajectory as a controller interpolates it; return (ok, reason, length of its polyline [rad]).

    The trajectory must start exactly at the task's start and end exactly at its goal.
    """
    from ..core import path_length
    from ..node.conversions import trajectory_arrays
    from ..robot.trajectory import Trajectory, replay

    times, positions, velocities = trajectory_arrays(trajectory)
    if len(times) < 2:
        return False, f"{len(times)} trajectory points", None
    length = float(path_length(positions))
    if not (np.array_equal(positions[0], task.start) and np.array_equal(positions[-1], task.goal)):
        return False, "the trajectory does not start at the start and end at the goal", length
    dense = replay(Trajectory(times, positions, velocities), step).positions
    i = contact_checker.first_invalid(dense)
    if i >= 0:
        return False, f"replayed state {i} of {len(dense)}: {contact_checker.explain(dense[i])}", length
    return True, None, length
