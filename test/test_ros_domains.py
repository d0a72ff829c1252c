"""The suite's ROS domains (test/ros_domains.py): two claimants never get one domain at the same time, and a
domain where nodes already run is passed over."""

import os
import subprocess
import sys
import time

import pytest

import ros_domains


def _free_preferred(offset: int) -> int:
    base = int(os.environ["ROS_DOMAIN_ID"])
    return (base + offset) % ros_domains.COUNT + ros_domains.FIRST


def test_two_keys_with_one_preferred_domain_get_two_domains_and_release_frees_them():
    first = ros_domains.claim("test_ros_domains_a", 60)
    second = ros_domains.claim("test_ros_domains_b", 60)
    assert first != second
    assert ros_domains.claim("test_ros_domains_a", 60) == first       # a key keeps its domain
    ros_domains.release_modules()
    assert ros_domains.claim("test_ros_domains_c", 60) == first       # released: free again
    ros_domains.release_modules()


def test_a_domain_another_process_holds_is_skipped():
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; sys.path.insert(0, sys.argv[1]); import ros_domains; "
         "ros_domains.PROBE_S = 0; print(ros_domains.claim('holder', int(sys.argv[2])), flush=True); "
         "time.sleep(60)", os.path.dirname(__file__), "61"],
        stdout=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        held = int(holder.stdout.readline())
        assert ros_domains.claim("test_ros_domains_d", 61) != held
    finally:
        holder.kill()
        holder.wait()
        ros_domains.release_modules()


def test_a_domain_with_a_node_on_it_is_skipped():
    import rclpy

    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    preferred = _free_preferred(62)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=preferred)
    node = rclpy.create_node("someone_else", context=context)
    saved = ros_domains.PROBE_S
    ros_domains.PROBE_S = 3.0
    try:
        time.sleep(0.2)
        with pytest.warns(UserWarning, match="someone_else"):
            assert ros_domains.claim("test_ros_domains_e", 62) != preferred
    finally:
        ros_domains.PROBE_S = saved
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        ros_domains.release_modules()
