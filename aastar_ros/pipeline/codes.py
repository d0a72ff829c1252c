"""Error codes of a plan's answer: MoveIt's MoveItErrorCodes numbers, and the node's own below -99.

Both front ends answer with these numbers (aastar_interfaces' PlanPath carries the same constants, the moveit_msgs
front end puts them into MoveItErrorCodes), so a code means one thing whichever interface a client uses.
"""

from __future__ import annotations

SUCCESS = 1
UNDEFINED = 0
FAILURE = 99999
PLANNING_FAILED = -1
INVALID_MOTION_PLAN = -2
MOTION_PLAN_INVALIDATED_BY_ENVIRONMENT_CHANGE = -3
CONTROL_FAILED = -4
UNABLE_TO_AQUIRE_SENSOR_DATA = -5          # MoveIt's spelling
TIMED_OUT = -6
PREEMPTED = -7
START_STATE_IN_COLLISION = -10
START_STATE_VIOLATES_PATH_CONSTRAINTS = -11
GOAL_IN_COLLISION = -12
GOAL_VIOLATES_PATH_CONSTRAINTS = -13
GOAL_CONSTRAINTS_VIOLATED = -14
INVALID_GROUP_NAME = -15
INVALID_GOAL_CONSTRAINTS = -16
INVALID_ROBOT_STATE = -17
INVALID_LINK_NAME = -18
INVALID_OBJECT_NAME = -19
FRAME_TRANSFORM_FAILURE = -21
COLLISION_CHECKING_UNAVAILABLE = -22
ROBOT_STATE_STALE = -23
SENSOR_INFO_STALE = -24
COMMUNICATION_FAILURE = -25
START_STATE_INVALID = -26
GOAL_STATE_INVALID = -27
UNRECOGNIZED_GOAL_TYPE = -28
CRASH = -29
ABORT = -30
NO_IK_SOLUTION = -31

# The node's own failures, which MoveIt has no code for.
INVALID_REQUEST = -100
NO_PATH_FOR_MATRIX = -101
MATRIX_FILE_ERROR = -102
ROADMAP_FILE_ERROR = -103

#: code -> name, for logs and messages.
NAMES = {value: name for name, value in globals().items() if name.isupper() and isinstance(value, int)}


def code_name(code: int) -> str:
    """Return the name of an error code ("SUCCESS"), or the number as text when it has none."""
    return NAMES.get(int(code), str(code))


class Refused(Exception):
    """A request answered with an error code and a message a person can act on (no exception escapes)."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code
