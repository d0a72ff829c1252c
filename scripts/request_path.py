"""Where a ~/plan request's round trip goes outside the service callback: the echo floor beside planner nodes.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=<id> .venv/bin/python scripts/request_path.py \
        --requests 30 --joint-states [--tree DIR ...] [--echo-threads 8 --echo-services 22]

One client calls, interleaved request by request, the plain rclpy echo (aastar_ros/bench/echo_service.py) and one
planner node per source tree (--tree, default this one: e.g. a `git worktree` of an earlier commit beside this
one), each on the bundled free scene with a free straight line (one expansion; roadmap and learning off).
--joint-states adds a 100 Hz /joint_states publisher in a process of its own (a controller's rate).

Every node runs with timestamps around its request path (perf_counter is the machine's monotonic clock, the
same in every process): when its executor saw the request (the handler made), when a pool thread took it, the
callback's begin and end, the send of the response. Printed per variant: round-trip median and p90, the
callback's median, and the medians of each segment: client send -> executor saw it, saw -> taken by a thread,
taken -> callback began, callback, send_response, response sent -> client has it.
"""

from __future__ import annotations

import argparse
import ast
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def _node_child(tree: str, stamps_file: str) -> int:
    """Run the planner node from `tree`, timestamping its ~/plan requests into `stamps_file`."""
    sys.path.insert(0, tree)
    import rclpy.executors as executors
    from rclpy.service import Service

    from aastar_ros.node import aastar_frontend, planner_node

    current: dict[str, float] = {}

    def ours(name: str) -> bool:
        return name.endswith("/plan")

    make_handler = executors.Executor._make_handler

    def _make_handler(self, entity, node, take):
        if isinstance(entity, Service) and ours(entity.srv_name):
            current["seen"] = time.perf_counter()
        return make_handler(self, entity, node, take)

    take_service = executors.Executor._take_service

    def _take_service(self, srv):
        if ours(srv.srv_name):
            current["take"] = time.perf_counter()
        return take_service(self, srv)

    send_response = Service.send_response

    def _send_response(self, response, header):
        if not ours(self.srv_name):
            return send_response(self, response, header)
        current["ret"] = time.perf_counter()
        send_response(self, response, header)
        current["sent"] = time.perf_counter()
        with open(stamps_file, "a", encoding="utf-8") as f:
            f.write(repr(dict(current)) + "\n")
        return None

    serve = aastar_frontend.AastarFrontEnd._serve

    def _serve(self, *args, **kwargs):
        current["begin"] = time.perf_counter()
        try:
            return serve(self, *args, **kwargs)
        finally:
            current["end"] = time.perf_counter()

    executors.Executor._make_handler = _make_handler
    executors.Executor._take_service = _take_service
    Service.send_response = _send_response
    aastar_frontend.AastarFrontEnd._serve = _serve
    return planner_node.main()


def _joint_states_child() -> int:
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("request_path_joint_states")
    pub = node.create_publisher(JointState, "/joint_states", 10)
    names = [f"joint_{i}" for i in range(1, 7)]

    def tick_stamped():
        msg = JointState(name=names, position=[0.0] * 6)
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)

    node.create_timer(0.01, tick_stamped)
    try:
        rclpy.spin(node)
    except BaseException:  # noqa: BLE001 - stopped by SIGINT or the context's shutdown
        pass
    return 0


SEGMENTS = {
    "send->seen": lambda r, t0, t1: r["seen"] - t0,
    "seen->take": lambda r, t0, t1: r["take"] - r["seen"],
    "take->begin": lambda r, t0, t1: r["begin"] - r["take"],
    "callback": lambda r, t0, t1: r["end"] - r["begin"],
    "send_response": lambda r, t0, t1: r["sent"] - r["ret"],
    "sent->client": lambda r, t0, t1: t1 - r["sent"],
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=30)
    parser.add_argument("--tree", action="append", help="a source tree to start a node from (repeatable)")
    parser.add_argument("--joint-states", action="store_true", help="a 100 Hz /joint_states publisher")
    parser.add_argument("--echo-threads", type=int, default=0, help="a second echo: MultiThreadedExecutor of N")
    parser.add_argument("--echo-services", type=int, default=0, help="... with K idle services beside it")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    from aastar_interfaces.srv import PlanPath

    from aastar_ros import paths
    from aastar_ros.bench.node_bench import NodeClient
    from aastar_ros.node.client import JOINTS, call, connect
    from aastar_ros.node.conversions import joint_state
    from aastar_ros.node.demo import NodeProcess

    domain = int(os.environ.get("ROS_DOMAIN_ID") or 0)
    work = Path(tempfile.mkdtemp(prefix="request_path_"))
    client = NodeClient(domain, work)
    extra = subprocess.Popen([sys.executable, __file__, "--joint-states-child"]) if args.joint_states else None
    procs, clients, stamps = {}, {}, {}
    try:
        variants = [("echo", [])]
        if args.echo_threads or args.echo_services:
            variants.append((f"echo threads {args.echo_threads} + {args.echo_services} services",
                             ["--threads", str(args.echo_threads), "--services", str(args.echo_services)]))
        for tree in args.tree or [str(HERE)]:
            variants.append((f"node {tree}", tree))
        for i, (name, what) in enumerate(variants):
            if name.startswith("echo"):
                command = [sys.executable, "-m", "aastar_ros.bench.echo_service", *what]
                service = f"/aastar_echo_{i}/plan"
                ros_args = ["-r", f"__node:=aastar_echo_{i}", "-r", f"/aastar_echo/plan:={service}"]
            else:
                stamps[name] = work / f"stamps_{i}.txt"
                command = [sys.executable, __file__, "--node-child", what, str(stamps[name])]
                service = f"/aastar_planner_{i}/plan"
                ros_args = ["-r", f"__node:=aastar_planner_{i}",
                            "-p", f"scene_file:={paths.config_dir() / 'scenes' / 'free.yaml'}",
                            "-p", f"matrix_file:={work / f'matrix_{i}.json'}", "-p", "roadmap.enabled:=false"]
            procs[name] = NodeProcess(ros_args, domain, work / f"{i}.log", command=command)
            clients[name] = client.node.create_client(PlanPath, service)
            connect(clients[name], 120.0)
        start, goal = [0.0] * 6, [0.3, -0.2, 0.2, 0.1, 0.2, 0.1]

        def request():
            return PlanPath.Request(start=joint_state(JOINTS, start), goal=joint_state(JOINTS, goal), learn=False,
                                    timeout=1.0)

        for name in clients:          # warm-up, not measured
            for _ in range(3):
                call(clients[name], request(), 30.0)
        time.sleep(0.5)               # the warm-up's stamps are written after its answers have left
        for path in stamps.values():
            path.unlink(missing_ok=True)
        trips = {name: [] for name in clients}
        for _ in range(args.requests):
            for name in clients:
                t0 = time.perf_counter()
                call(clients[name], request(), 30.0)
                trips[name].append((t0, time.perf_counter()))
                time.sleep(0.02)
        time.sleep(0.2)
        print(f"{'variant':60s} | round trip median [ms] | p90 [ms] | " + " | ".join(f"{k} [ms]" for k in SEGMENTS))
        for name, pairs in trips.items():
            rts = sorted(t1 - t0 for t0, t1 in pairs)
            cells = [f"{statistics.median(rts) * 1e3:.2f}", f"{rts[int(0.9 * len(rts))] * 1e3:.2f}"]
            if name in stamps and stamps[name].exists():
                rows = [ast.literal_eval(line) for line in stamps[name].read_text().splitlines()][-len(pairs):]
                for fn in SEGMENTS.values():
                    cells.append(f"{statistics.median(fn(r, t0, t1) for r, (t0, t1) in zip(rows, pairs)) * 1e3:.2f}")
            else:
                cells += ["-"] * len(SEGMENTS)
            print(f"{name:60s} | " + " | ".join(cells))
    finally:
        for p in procs.values():
            p.stop()
        if extra is not None:
            extra.send_signal(2)
            extra.wait(10)
        client.close()
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--node-child":
        tree, stamps_file = sys.argv[2], sys.argv[3]
        del sys.argv[1:4]
        sys.exit(_node_child(tree, stamps_file))
    if len(sys.argv) > 1 and sys.argv[1] == "--joint-states-child":
        sys.exit(_joint_states_child())
    sys.exit(main())
