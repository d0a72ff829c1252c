"""Shared fixtures of the robot-layer tests (real Pinocchio/Coal models, built once per session)."""

import math

import numpy as np
import pytest

from aastar_ros.robot.model import RobotModel, data_path


@pytest.fixture(scope="session")
def r2():
    return RobotModel.manutec_r2()


@pytest.fixture(scope="session")
def scenes_dir():
    return data_path("config", "scenes")


@pytest.fixture(scope="session")
def tasks_dir():
    return data_path("config", "tasks")


@pytest.fixture(scope="session")
def sphere_in_a_corner(r2):
    """(checker, path): a checked path of one corner in the free scene and a 2 cm sphere just inside the corner,
    which a blend with a 1 m bound cuts into (the trajectory step's blend fallbacks)."""
    from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
    from aastar_ros.robot.scene import Obstacle, Scene, load_scene

    scene = load_scene(data_path("config", "scenes") / "free.yaml")
    q0, corner, q1 = (np.array([-0.8, 0.3, 1.2, 0.0, 0.5, 0.0]), np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0]),
                      np.array([0.0, 0.9, 1.2, 0.0, 0.5, 0.0]))
    inside = r2.frame_position(corner + 0.08 * np.array([-1.0, 1.0, 0, 0, 0, 0]) / math.sqrt(2), "load_point")
    sphere = Obstacle(name="sphere", shape="sphere", params=(0.02,), xyz=tuple(float(v) for v in inside),
                      rpy=(0.0, 0.0, 0.0))
    return CollisionChecker(r2, Scene(scene.obstacles + (sphere,)), margin=SAFE_MARGIN), np.vstack([q0, corner, q1])
