"""Fixtures of the reliability tests: each module gets a ROS domain the node tests do not use."""

import pytest
import ros_domains

# Offsets from the run's domain: the node tests take 0..36 (by module name) and the packaging test 41.
_OFFSETS = {"test_fuzz_plan": 45, "test_crash_safety": 46, "test_concurrency": 47, "test_scene_swap": 48,
            "test_trajectory_validator": 49, "test_stop_signals": 50,
            "test_roadmap_crash": 51}


@pytest.fixture(scope="module")
def domain_id(request):
    """Return this module's ROS_DOMAIN_ID (10..99)."""
    name = request.module.__name__.rsplit(".", 1)[-1]
    return ros_domains.claim(name, _OFFSETS[name])


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("reliability")
