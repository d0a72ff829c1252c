"""The experience layer sits between the core and the robot layer: no ROS, no Pinocchio or Coal, no robot layer,
and no psycopg until a PostgreSQL store is opened."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_experience_imports_neither_ros_nor_the_robot_layer():
    code = ("import sys, aastar_ros.experience\n"
            "from aastar_ros.experience import Roadmap\n"
            "Roadmap(2, {1: [0.0, 0.0], 2: [1.0, 0.0]}).nearest([0.0, 0.1], 1)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "{'rclpy', 'pinocchio', 'coal', 'hppfcl', 'rosidl_runtime_py', 'aastar_interfaces', 'psycopg'} "
            "or m.startswith('aastar_ros.robot') or m.startswith('aastar_ros.node'))\n"
            "print(len([m for m in sys.modules if m.startswith('aastar_ros.experience')]), bad)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.split(maxsplit=1)
    assert int(out[0]) >= 5   # the experience modules really were imported
    assert out[1].strip() == "[]"
