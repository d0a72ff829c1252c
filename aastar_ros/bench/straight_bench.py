"""Round trip of a straight tool move through the real node: compute_cartesian_path (moveit_msgs) and
~/cartesian_path (aastar_interfaces), a 0.3 m line at max_step 5 mm, called in turns by a plain rclpy client.

The node runs as a child process with its bundled parameters in the free cell; every call gives the start state
(no joint state needed), the lines go down, sideways and up from one start in turns. With ``--lines repeat``
(the default) every call after the first four repeats a line (the node's straight-move memory answers it); with
``--lines new`` every call is a line never asked before (its end moved by NEW_SHIFT_M more per call across the
line, beyond the memory's 1 um tolerance; the two interfaces' calls of a turn ask two different lines). Prints the round trips' median and 90th percentile per interface and
the node's own time (planning_time of ~/cartesian_path). ``aastar straight-bench --calls 50 --lines new``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

START = (0.0, 0.3, 1.2, 0.0, 0.5, 0.0)
LINES = ((0.0, 0.0, -0.3), (0.0, 0.3, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.3))
TOOL = "load_point"
#: With --lines new, each call's line end moves this much more [m] across the line than the call before's.
NEW_SHIFT_M = 1e-5


def _pose(robot, offset):
    import pinocchio as pin
    from geometry_msgs.msg import Pose

    here = robot.frame_placement(np.array(START), TOOL)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in here.translation + np.asarray(offset))
    q = pin.Quaternion(here.rotation)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q.x, q.y, q.z, q.w
    return pose


def line_offset(k: int, lines: str, interface: int = 0) -> np.ndarray:
    """Return turn k's line (the end's offset [m] from the start's tool position) for interface 0 or 1: the
    same line for both (repeat) or a new one for each (new)."""
    offset = np.array(LINES[k % len(LINES)], dtype=float)
    if lines == "new":
        across = 0 if offset[0] == 0.0 else 1                 # an axis across the line
        offset[across] += NEW_SHIFT_M * (2 * k + interface + 1)
    return offset


def run_bench(calls: int, domain_id: int, log_dir: Path, out=print, lines: str = "repeat") -> dict:
    from aastar_interfaces.srv import CartesianPath
    from moveit_msgs.srv import GetCartesianPath

    from .. import paths
    from ..node.client import call, connect
    from ..node.conversions import joint_state
    from ..node.demo import NodeProcess
    from ..robot.model import RobotModel
    from .node_bench import NodeClient

    robot = RobotModel.manutec_r2()
    client = NodeClient(domain_id, log_dir)
    process = NodeProcess(["--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                           "-p", "scene_file:=free.yaml", "-p", "roadmap.enabled:=false",
                           "-p", f"matrix_file:={Path(log_dir) / 'matrix.json'}"],
                          domain_id, Path(log_dir) / "aastar_planner_straight.log")
    times = {"compute_cartesian_path": [], "~/cartesian_path": []}
    node_time, fractions = [], []
    try:
        moveit = client.node.create_client(GetCartesianPath, "/compute_cartesian_path")
        own = client.node.create_client(CartesianPath, "/aastar_planner/cartesian_path")
        for c, probe in ((moveit, GetCartesianPath.Request()), (own, CartesianPath.Request())):
            # An empty request is refused at once (no waypoints): a probe that changes nothing.
            connect(c, 120.0, lambda: None if process.alive() else f"the node exited:\n{process.tail()}",
                    probe=probe)
        names = [f"joint_{i}" for i in range(1, 7)]
        for k in range(calls + 2):                  # two calls first to warm up, not counted
            # The two interfaces' calls of one turn ask the same line (repeat) or two new ones (new).
            pose_a, pose_b = (_pose(robot, line_offset(k, lines, i)) for i in (0, 1))
            a = GetCartesianPath.Request(group_name="manipulator", link_name=TOOL, waypoints=[pose_a], max_step=0.005,
                                         avoid_collisions=True)
            a.header.frame_id = "base_link"
            a.start_state.joint_state = joint_state(names, list(START))
            b = CartesianPath.Request(start=joint_state(names, list(START)), waypoints=[pose_b], max_step=0.005)
            order = [("compute_cartesian_path", moveit, a), ("~/cartesian_path", own, b)]
            if k % 2:
                order.reverse()
            for label, c, request in order:
                t0 = time.perf_counter()
                response = call(c, request, 30.0)
                elapsed = time.perf_counter() - t0
                if k >= 2:
                    times[label].append(elapsed)
                    fractions.append(float(response.fraction))
                    if label == "~/cartesian_path":
                        node_time.append(float(response.planning_time))
    finally:
        process.stop()
        client.close()
    summary = {}
    out(f"lines: {lines} ({'every call a line never asked before' if lines == 'new' else '4 lines in turns'})")
    out(f"{'interface':24s} {'calls':>6s} {'median ms':>10s} {'p90 ms':>8s}")
    for label, values in times.items():
        values = sorted(values)
        median = statistics.median(values) * 1e3
        p90 = values[min(len(values) - 1, int(np.ceil(0.9 * len(values))) - 1)] * 1e3
        summary[label] = (median, p90)
        out(f"{label:24s} {len(values):>6d} {median:10.2f} {p90:8.2f}")
    out(f"node's own time (planning_time of ~/cartesian_path): median {statistics.median(node_time) * 1e3:.2f} ms; "
        f"fractions: min {min(fractions):.3f}")
    summary["node"] = statistics.median(node_time) * 1e3
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--calls", type=int, default=50, help="calls per interface (after two to warm up)")
    parser.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    parser.add_argument("--log-dir", default="runs/straight_bench")
    parser.add_argument("--lines", choices=("repeat", "new"), default="repeat",
                        help="repeat: 4 lines in turns (remembered after the first four calls); new: every call a "
                             "line never asked before")


def run(args: argparse.Namespace) -> int:
    run_bench(args.calls, args.domain_id, Path(args.log_dir), lines=args.lines)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="aastar straight-bench", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
