"""Path constraints as a front end gives them (plain data), made into the robot layer's PathConstraints.

An orientation constraint's rotation is in the planning frame, or in robot link `frame` where that link is at the
start (the node has no TF), as pose goals are. Position constraints on the path are refused by the front ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot.constraints import (ConstrainedChecker, ConstraintError, PathConstraints, XYZ_EULER_ANGLES,
                                 joint_constraint, orientation_constraint)
from . import codes
from .codes import Refused


@dataclass(frozen=True)
class OrientationRequirement:
    """Link `link` within `tolerances` (x, y, z) [rad] of `rotation` (3x3), MoveIt's absolute axis tolerances.

    parameterization: 0 XYZ Euler angles, 1 rotation vector (moveit_msgs/OrientationConstraint's constants).
    """

    link: str
    rotation: np.ndarray
    tolerances: tuple[float, float, float]
    parameterization: int = XYZ_EULER_ANGLES
    frame: str | None = None
    label: str = "orientation constraint"


@dataclass(frozen=True)
class JointRequirement:
    """Joint `joint` within [position - below, position + above]."""

    joint: str
    position: float
    above: float
    below: float
    label: str = "joint constraint"


def path_constraints(robot, requirements, start: np.ndarray) -> PathConstraints | None:
    """Return the checked constraints (None for none); Refused naming the fault (INVALID_LINK_NAME for a link the
    robot lacks, INVALID_GOAL_CONSTRAINTS for bad tolerances, joints or rotations)."""
    if not requirements:
        return None
    orientations, joints = [], []
    for r in requirements:
        try:
            if isinstance(r, OrientationRequirement):
                if r.link not in robot.link_names():
                    raise Refused(codes.INVALID_LINK_NAME, f"{r.label}: {r.link!r} is not a link of robot "
                                                           f"{robot.name!r} ({', '.join(robot.link_names())})")
                rotation = np.asarray(r.rotation, dtype=float)
                if r.frame is not None:
                    if r.frame not in robot.link_names():
                        raise Refused(codes.INVALID_LINK_NAME, f"{r.label}: frame {r.frame!r} is not a link of "
                                                               f"robot {robot.name!r}")
                    rotation = robot.frame_placement(start, r.frame).rotation @ rotation
                orientations.append(orientation_constraint(robot, r.link, rotation, r.tolerances,
                                                           r.parameterization, r.label))
            elif isinstance(r, JointRequirement):
                joints.append(joint_constraint(robot, r.joint, r.position, r.above, r.below, r.label))
            else:
                raise Refused(codes.INVALID_GOAL_CONSTRAINTS, f"unknown path constraint {type(r).__name__}")
        except ConstraintError as exc:
            raise Refused(codes.INVALID_GOAL_CONSTRAINTS, str(exc)) from None
    return PathConstraints(robot, orientations, joints)


def constrained(checker, constraints: PathConstraints | None):
    """Return the checker with the constraints in its validity (the checker itself when there are none)."""
    return checker if not constraints else ConstrainedChecker(checker, constraints)
