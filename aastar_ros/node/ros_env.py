"""ROS environment defaults set before rclpy.init(): DDS discovery on this machine, logs in the run folder."""

from __future__ import annotations

import os
from pathlib import Path


def domain_id_from_env() -> int:
    """Return $ROS_DOMAIN_ID, else a domain from this process id (10..99), so parallel runs do not share one."""
    return int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 90 + 10)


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
