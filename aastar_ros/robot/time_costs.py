"""Costs in time, not radians: the robot planner's unit matrix with each move costing the time its joint needs.

The expansion matrix allows any positive costs (core/matrix.py), and the search's heuristic is the exact lower bound
of the cheapest fractional combination of rows for whatever costs it is given (core/lattice.py), so it stays
admissible and consistent. A row of the unit matrix moves one joint by the step; the time it needs at the velocity
limit is step / v_j. Scaled so that the fastest joint's move costs the step itself (the radian cost), the slower
joints' moves cost more: the optimal path is then the one whose moves take the least time at the limits, and the
search's epsilon and the learning increments keep their meaning for the fastest joint. The paper's experiment and
the default planner keep the radian costs (robot.planner.JointSpacePlanner.unit_matrix).
"""

from __future__ import annotations

import numpy as np

from ..core import AdaptiveMatrix


def time_costs(joint_step: float, velocity) -> np.ndarray:
    """Return per joint the cost of one move of `joint_step` [rad]: joint_step * max(v) / v_j (> 0)."""
    v = np.asarray(velocity, dtype=float)
    if v.ndim != 1 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"velocity limits must be finite and > 0 per joint, got {v.tolist()}")
    if not (np.isfinite(joint_step) and joint_step > 0):
        raise ValueError(f"joint_step must be > 0 rad, got {joint_step}")
    return float(joint_step) * float(v.max()) / v


def time_cost_matrix(robot, joint_step: float, velocity=None) -> AdaptiveMatrix:
    """Return the 2*dof-row unit matrix of `robot` (as JointSpacePlanner.unit_matrix) with time costs.

    velocity: per joint [rad/s] (default the robot's URDF limits; the joint limits file's, scaled or not, give the
    same costs up to one factor when the scaling is the same for every joint).
    """
    v = robot.velocity if velocity is None else velocity
    return AdaptiveMatrix.unit([float(joint_step)] * robot.dof, cost=time_costs(joint_step, v),
                               names=list(robot.joint_names))
