"""The floor of a service round trip: a plain rclpy PlanPath service that answers at once, in a process of its own.

`python -m aastar_ros.bench.echo_service` serves /aastar_echo/plan (aastar_interfaces/PlanPath) from a
SingleThreadedExecutor and answers every request with SUCCESS and the request's start as trajectory_start,
planning nothing. `--threads N` spins it with a MultiThreadedExecutor of N threads instead (the planner node's
kind of executor), `--services K` adds K idle services of the same type beside it (the wait set of a node with many
entities): both only to see what the executor itself costs. The fixed-cost section of `aastar bench --node` (bench/fixed_cost.py) calls it interleaved with
the planner node: what the planner's round trip costs beyond this is the planner's own.
"""

from __future__ import annotations

import signal
import sys

SERVICE = "/aastar_echo/plan"


def main(argv=None) -> int:
    import argparse

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.utilities import remove_ros_args

    from aastar_interfaces.srv import PlanPath

    signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = argv if argv is not None else sys.argv
    parser = argparse.ArgumentParser(prog="echo_service")
    parser.add_argument("--threads", type=int, default=0, help="a MultiThreadedExecutor of N threads (0: single)")
    parser.add_argument("--services", type=int, default=0, help="K more idle services in the node")
    options = parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = rclpy.create_node("aastar_echo")

    def answer(request, response):
        response.error_code = PlanPath.Response.SUCCESS
        response.trajectory_start = request.start
        response.message = "echo"
        return response

    node.create_service(PlanPath, SERVICE, answer)
    for k in range(options.services):
        node.create_service(PlanPath, f"~/idle_{k}", answer)
    executor = MultiThreadedExecutor(num_threads=options.threads) if options.threads > 0 else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
