"""ROS environment defaults set before rclpy.init(): DDS discovery on this machine, logs in the run folder."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Callable


def domain_id_from_env() -> int:
    """Return $ROS_DOMAIN_ID, else a domain from this process id (10..99), so parallel runs do not share one."""
    return int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 90 + 10)


def log_line(logger, severity, message: str) -> None:
    """Log `message` at `severity` (rclpy.logging.LoggingSeverity) to the logger's outputs, as `logger.log` does.

    rclpy's logger looks up its caller's source line with `inspect` on every call (0.3-0.5 ms of Python under the
    GIL, measured in the node: 6 % of its busy time on back-to-back free-line requests); the node's own lines need
    neither that nor rclpy's once/throttle filters, so this hands the message to rcutils (console, /rosout, the log
    file) with the caller's function, file and line taken from its frame.
    """
    if not logger.is_enabled_for(severity):
        return
    frame = sys._getframe(1)
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        emit = _rclpy.rclpy_logging_rcutils_log
    except (ImportError, AttributeError):      # an rclpy without this binding: its own path
        logger.log(message, severity)
        return
    emit(severity, logger.name, message, frame.f_code.co_name, frame.f_code.co_filename, frame.f_lineno)


def local_ros_defaults(log_dir: str | os.PathLike | None = None) -> None:
    """Keep DDS discovery on localhost and ROS logs local unless the caller's environment says otherwise.

    ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST (set it to SUBNET to reach other machines);
    ROS_LOG_DIR defaults to `log_dir`, else ./runs/ros_log.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not os.environ.get("ROS_LOG_DIR"):
        folder = Path(log_dir) if log_dir is not None else Path.cwd() / "runs" / "ros_log"
        folder.mkdir(parents=True, exist_ok=True)
        os.environ["ROS_LOG_DIR"] = str(folder)


def spin_while(executor, going: Callable[[], bool]) -> None:
    """Spin `executor` while going() holds (checked at least every 0.1 s)."""
    import time

    while going():
        executor.spin_once(timeout_sec=0.1)
        # Let go of the GIL for a moment: a callback spin_once has just handed to a pool thread (a request)
        # starts now instead of after the executor has rebuilt its wait set, ~0.5 ms of Python with the
        # node's entities (docs/tuning.md, "A request's fixed cost").
        time.sleep(0)


def spin_until_signal(args, make_node: Callable[[], Any], threads: Callable[[Any], int],
                      start_errors: tuple[type[BaseException], ...], name: str,
                      on_signal: Callable[[Any], None] = lambda node: None) -> tuple[Any, Any, int]:
    """Start ROS, build the node and spin it until the first SIGINT or SIGTERM; return (node, executor, exit code).

    rclpy's own signal handlers are off: they would shut the context down under the callbacks still running.
    Ours end the spin loop (and call on_signal(node), e.g. to cancel what runs), so the caller shuts down in its
    own order. A signal during start-up abandons it (node None). An exception of start_errors while building the
    node is printed as "<name>: cannot start: ..." with exit code 1. threads(node): the executor's threads.
    """
    import signal
    import sys
    import threading

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    local_ros_defaults()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    state: dict[str, Any] = {"node": None}

    def handler(signum, frame):
        stop.set()
        if state["node"] is None:
            raise KeyboardInterrupt   # still starting up: abandon the start-up
        on_signal(state["node"])

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    code, executor = 0, None
    try:
        state["node"] = make_node()
        executor = MultiThreadedExecutor(num_threads=threads(state["node"]))
        executor.add_node(state["node"])
        spin_while(executor, lambda: not stop.is_set() and rclpy.ok())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except start_errors as exc:
        print(f"{name}: cannot start: {exc}", file=sys.stderr)
        code = 1
    return state["node"], executor, code
