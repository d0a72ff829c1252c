"""The planning core stays free of ROS and of the robot layer."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_core_imports_neither_ros_nor_pinocchio_nor_coal():
    code = ("import sys, aastar_ros.core\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "{'rclpy', 'pinocchio', 'coal', 'hppfcl', 'rosidl_runtime_py', 'aastar_interfaces'} "
            "or m.startswith('aastar_ros.robot') or m.startswith('aastar_ros.node'))\n"
            "print(len([m for m in sys.modules if m.startswith('aastar_ros.core')]), bad)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.split(maxsplit=1)
    assert int(out[0]) >= 7  # the core modules really were imported
    assert out[1].strip() == "[]"


def test_the_modules_that_must_stay_out_exist_here():
    """Guard the guard: rclpy, pinocchio and coal are importable, so their absence above means something."""
    code = "import rclpy, pinocchio, coal; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr
