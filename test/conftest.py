"""ROS environment defaults for the whole suite.

Set before any test module imports rclpy: DDS discovery stays on this machine,
and logs and ROS_HOME (where the node keeps its matrix file) stay out of the
user's home. `make test` sets these too; this covers a bare `pytest` run.
"""

import os
import tempfile

import pytest

import ros_domains

_RUN_DIR = tempfile.mkdtemp(prefix="aastar_test_ros_")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", os.path.join(_RUN_DIR, "log"))
os.environ.setdefault("ROS_HOME", os.path.join(_RUN_DIR, "home"))
# A domain per run, so two suites running at once never hear each other: held for the run (test/ros_domains.py),
# the next free one if another run holds it.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
ros_domains.claim_run_domain()


@pytest.fixture(scope="module", autouse=True)
def _module_ros_domains():
    """Release the domains a module claimed once its fixtures (and the nodes they started) are gone."""
    yield
    ros_domains.release_modules()


@pytest.fixture(scope="session", autouse=True)
def _ros_discovery_is_local():
    """Refuse to run any test with DDS discovery beyond localhost."""
    value = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    assert value == "LOCALHOST", (
        f"ROS_AUTOMATIC_DISCOVERY_RANGE is {value!r}; the suite must run with LOCALHOST "
        "so that DDS traffic never leaves this machine"
    )
