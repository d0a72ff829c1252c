"""Shared fixtures of the robot-layer tests (real Pinocchio/Coal models, built once per session)."""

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
