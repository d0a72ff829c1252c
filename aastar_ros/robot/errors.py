"""Errors of the robot layer; each message names the file, obstacle, task, joint or field at fault."""


class RobotError(ValueError):
    """A robot model (URDF/SRDF, joint selection, joint vector) is unusable."""


class SceneError(ValueError):
    """A scene file or obstacle is invalid."""


class TaskError(ValueError):
    """A task file or task is invalid."""
