"""ROS environment defaults for the whole suite.

Set before any test module imports rclpy: DDS discovery stays on this machine,
and logs and ROS_HOME (where the node keeps its matrix file) stay out of the
user's home. `make test` sets these too; this covers a bare `pytest` run.
"""

import os
import tempfile

import pytest

_RUN_DIR = tempfile.mkdtemp(prefix="aastar_test_ros_")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", os.path.join(_RUN_DIR, "log"))
os.environ.setdefault("ROS_HOME", os.path.join(_RUN_DIR, "home"))
# A domain per run, so two suites running at once never hear each other.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))


@pytest.fixture(scope="session", autouse=True)
def _ros_discovery_is_local():
    """Refuse to run any test with DDS discovery beyond localhost."""
    value = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    assert value == "LOCALHOST", (
        f"ROS_AUTOMATIC_DISCOVERY_RANGE is {value!r}; the suite must run with LOCALHOST "
        "so that DDS traffic never leaves this machine"
    )
