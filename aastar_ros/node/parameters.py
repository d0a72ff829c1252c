"""The node's parameters: names, defaults and descriptions, and the options they make (checked, naming the parameter).

The same defaults are in config/aastar_planner.yaml and docs/ros_interface.md; tests keep the three equal.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import ParameterType

from ..robot.checker import SAFE_MARGIN
from ..robot.guide import GuideOptions
from ..robot.ik import IKOptions
from ..robot.planner import PlannerOptions
from ..robot.trajectory import TrajectoryOptions


class ConfigError(ValueError):
    """A parameter value is unusable; the message names the parameter."""


#: The robot planner's defaults, which the planning parameters' defaults are.
_DEFAULTS = PlannerOptions()
_TRAJECTORY_DEFAULTS = TrajectoryOptions()

# name: (default, description). The same defaults are in config/aastar_planner.yaml; a test keeps them equal.
PARAMETERS = {
    "robot_description": ("", "The robot's URDF as text, as launch files pass it; empty = the latched "
                              "robot_description topic (robot_state_publisher), else urdf_file."),
    "robot_description_semantic": ("", "The SRDF as text; empty = the latched robot_description_semantic topic, "
                                       "else srdf_file."),
    "robot_description_timeout": (0.5, "Seconds start-up waits for a publisher of the robot_description topics "
                                       "when the parameters are empty (a publisher seen gets 10 s more to deliver); "
                                       "0 = do not look at the topics."),
    "urdf_file": ("", "Robot URDF used when neither robot_description nor its topic gives one; empty = the bundled "
                      "manutec r2 (urdf/manutec_r2.urdf)."),
    "srdf_file": ("", "SRDF (disabled self-collision pairs) used when neither robot_description_semantic nor its "
                      "topic gives one; empty = the SRDF next to the URDF file, or the bundled one for the bundled "
                      "robot; 'none' = no SRDF."),
    "scene_file": ("table.yaml", "Obstacle scene (YAML); a bare name is looked up in config/scenes/."),
    "joint_limits_file": ("", "ROS joint_limits YAML with velocity and acceleration limits; "
                              "empty = config/joint_limits.yaml."),
    "matrix_file": ("", "Learned matrix file; empty = $ROS_HOME/aastar_ros/<robot>_matrix.json "
                        "($ROS_HOME defaults to ~/.ros)."),
    "frame_id": ("base_link", "Frame of the trajectory header and of the markers: the robot's root (planning) frame."),
    "joint_state_max_age": (1.0, "Oldest joint state [s] a request without a start plans from; an older one, or "
                                 "none, gives ROBOT_STATE_STALE."),
    "joint_state_wait": (1.0, "Longest wait [s] of a request without a start for a joint state newer than "
                              "joint_state_max_age when there is none yet (move_group's wait for a current state); "
                              "0 = refuse at once."),
    "tool_frame": ("", "Link that pose goals place and ~/planned_path draws; empty = the URDF's last link."),
    "ik.position_tolerance": (0.001, "Default position tolerance [m] of pose goals (a request's 0)."),
    "ik.orientation_tolerance": (0.01, "Default orientation tolerance [rad] of pose goals (a request's 0)."),
    "ik.random_seeds": (24, "Random seeds of the inverse kinematics after the current state, the start and the "
                            "solutions found before."),
    "ik.max_solutions": (8, "Most distinct IK solutions handed to the search as goals."),
    "ik.distinct": (0.1, "IK solutions closer than this [rad, inf-norm] count as one."),
    "ik.timeout": (1.0, "Budget [s] of the inverse kinematics of one request (within the request's timeout)."),
    "max_concurrent_goals": (2, "Action goals (plan_path and plan_to_pose together) planned at once; a goal beyond "
                                "it is rejected and the log says why."),
    "feedback_rate": (5.0, "Action feedback messages per second while a goal plans [Hz]."),
    "markers.robot_poses": (4, "Robot poses drawn on ~/planned_path along each plan (start and goal included)."),
    "resolution": (_DEFAULTS.joint_step, "Step of the initial unit matrix rows [rad]."),
    "motion_check_step": (0.05, "Largest joint step [rad, inf-norm] between collision checks along a motion."),
    "margin": (SAFE_MARGIN, "Safety distance [m] kept between the robot and obstacles; above half the checker's "
                            "2 cm displacement bound per motion sample, every checked motion is collision-free in "
                            "between."),
    "epsilon": (_DEFAULTS.epsilon, "Starting heuristic inflation f = g + epsilon * h (>= 1)."),
    "final_epsilon": (1.0, "Anytime target inflation (>= 1, <= epsilon)."),
    "anytime": (False, "Keep improving after the first solution until final_epsilon or the timeout."),
    "timeout": (10.0, "Default planning budget [s] when a request gives timeout 0."),
    "max_timeout": (60.0, "Largest planning budget [s] a request may ask for; longer ones are refused, so a few "
                          "requests cannot hold every executor thread for hours."),
    "max_expansions": (0, "Expansion budget per plan; 0 = unlimited."),
    "guide": (True, "Also order the search by the workspace guide (tool-point route around the obstacles); "
                    "the bound of each answer is still proved with the admissible heuristic."),
    "guide_after": (200, "Expansions before the workspace guide is consulted (easy tasks never pay for it)."),
    "guide_turns": (2, "Pops from the guided list per pop from the admissible anchor list (>= 1; 1 = strict "
                       "alternation)."),
    "guide_lever": (GuideOptions().lever, "Tool travel [m] the guide assumes per radian of joint motion (> 0): a "
                                          "metre of the tool's route weighs as much as 1 / guide_lever rad; "
                                          "smaller values let the guide lead more."),
    "goal_connect_steps": (0.0, "Goal region in steps of the matrix per joint: points within it try a straight "
                                "checked motion to the goal; 0 = every expanded point tries it."),
    "bidirectional": (True, "Also search from the goal (rows reversed), in turns with the forward search; the first "
                            "to find a path answers."),
    "bidirectional_slice": (100, "Expansions per turn of the two searches (>= 1)."),
    "bidirectional_after": (_DEFAULTS.bidirectional_after, "Expansions the search from the start makes alone before the search from the goal "
                                  "starts (>= 0): tasks it solves within them cost nothing extra."),
    "shortcut": (True, "Straighten the found path between its own points where the motion check allows, before "
                       "timing it (deterministic; path_points and path_cost stay the search's)."),
    "roadmap.enabled": (True, "Answer from the roadmap of solved paths, in turns with the search, and add every "
                              "answered path to it."),
    "roadmap.file": ("", "Roadmap store (SQLite); empty = beside the matrix file, <robot>_roadmap.sqlite."),
    "experience_url": ("", "Roadmap store on PostgreSQL (postgresql://user@host:port/db); empty = the SQLite "
                           "file of roadmap.file. Password from PGPASSWORD or ~/.pgpass, never logged."),
    "experience.db_timeout": (0.0, "Longest wait [s] of a plan for the fleet store (experience_url) to commit its "
                                   "path and learning step; after it (0: at once), the path is in the spool "
                                   "(fsync'ed) and written behind the answer."),
    "experience.poll_interval": (0.2, "Interval [s] between two looks at the fleet store for the other nodes' paths "
                                      "and learning steps."),
    "experience.spool": ("", "File of the fleet store's queued paths (kept across restarts); empty = beside the "
                             "matrix file, <name>_roadmap_spool.jsonl. Beside it: <spool stem>.matrix.jsonl (queued "
                             "learning steps) and <spool stem>.copy.npz (the roadmap copy a start without the server "
                             "loads)."),
    "roadmap.max_nodes": (5000, "Size cap of the roadmap [nodes]; above it the least used nodes are evicted."),
    "roadmap.merge_radius": (0.05, "Points of a path closer than this to a roadmap node become that node "
                                   "[rad, largest joint difference]."),
    "learning.enabled": (True, "Apply a learning step after plans requested with learn = true."),
    "learning.increment": (2.0, "Added to each weight of a rewarded row per learning step."),
    "learning.top_k": (0, "Rows rewarded per learning step (by contribution to the path); 0 = every used row."),
    "learning.min_share": (0.0, "Smallest share of the path's steps a row needs to be rewarded (0..1)."),
    "learning.max_weight": (10.0, "Upper limit of any weight; 0 = no limit."),
    "velocity_scaling": (0.5, "Factor (0, 1] on the joint velocity limits used for timing."),
    "acceleration_scaling": (0.5, "Factor (0, 1] on the joint acceleration limits used for timing."),
    "trajectory.max_deviation": (_TRAJECTORY_DEFAULTS.max_deviation_m,
                                 "Largest distance [m] any robot point of a blended corner strays from the checked "
                                 "path (bounded through the checker's lever arms); 0 = stop at every corner."),
    "trajectory.verify_step": (_TRAJECTORY_DEFAULTS.verify_step_rad,
                               "Largest joint step [rad, inf-norm] between states checked along the interpolated "
                               "trajectory (finer than motion_check_step); no robot point moves more than the "
                               "checker's max_displacement (2 cm) between them either."),
    "trajectory.limit_tolerance": (_TRAJECTORY_DEFAULTS.limit_tolerance,
                                   "Relative velocity/acceleration excess accepted by the check (rounding only: the "
                                   "trajectory meets its limits exactly)."),
    "trajectory.blend_retries": (_TRAJECTORY_DEFAULTS.blend_retries,
                                 "Smaller blends (a quarter of the deviation each) tried at a corner whose blend "
                                 "fails the check."),
    "trajectory.stop_at_corners": (_TRAJECTORY_DEFAULTS.stop_at_corners,
                                   "After those, stop at such a corner (the motion then follows the checked path "
                                   "there); false = refuse the trajectory."),
    "trajectory.clearance_blends": (_TRAJECTORY_DEFAULTS.clearance_blends,
                                    "Widen a corner's blend beyond max_deviation as far as a distance query at the "
                                    "corner proves clear of every obstacle margin; false = max_deviation everywhere."),
    "trajectory.skip_far_checks": (_TRAJECTORY_DEFAULTS.skip_far_checks,
                                   "Leave out of the dense check the states a distance query at a nearby state proves "
                                   "to keep every margin (the verdict is the same)."),
    "trajectory.smooth_rounds": (_TRAJECTORY_DEFAULTS.smooth_rounds,
                                 "Rounds of corner cutting before the timing (each cut segment passes the motion "
                                 "check); 0 = the planned path's own corners."),
    "trajectory.time_shortcuts": (_TRAJECTORY_DEFAULTS.time_shortcuts,
                                  "Random shortcuts in motion time tried before the corner cutting (each new segment "
                                  "passes the motion check; a try that would save time costs one check); 0 = none."),
    "trajectory.max_jerk": (_TRAJECTORY_DEFAULTS.max_jerk,
                            "Jerk limit [rad/s^3] of every joint, 0 = none (the joint limits file's max_jerk applies "
                            "too): a jerk-limited (Ruckig) motion along the checked path, stopping at every corner."),
    "moveit.enabled": (True, "Serve move_group's interfaces (plan_kinematic_path, move_action, execute_trajectory, "
                             "compute_ik, ..., relative to the node's namespace); false for a cell that runs MoveIt's "
                             "own move_group beside this node."),
    "moveit.planner_id": ("AAStar", "The planner_id this node answers to in MoveIt requests (empty ones too); "
                                    "requests naming another planner are refused."),
    "controller_action": ("/joint_trajectory_controller/follow_joint_trajectory",
                          "control_msgs/FollowJointTrajectory action that executes trajectories (ros2_control's "
                          "joint_trajectory_controller name)."),
    "trajectory_execution.allowed_start_tolerance": (0.01, "Largest difference [rad] between the robot's current "
                                                           "state and a trajectory's first point for execution "
                                                           "(MoveIt's default); 0 = not checked."),
    "trajectory_execution.allowed_execution_duration_scaling": (1.2, "Execution may take this factor times the "
                                                                     "trajectory's duration, plus the margin below, "
                                                                     "before it is canceled (MoveIt's default)."),
    "trajectory_execution.allowed_goal_duration_margin": (0.5, "Margin [s] added to the scaled duration "
                                                               "before an execution is canceled and answered "
                                                               "TIMED_OUT (MoveIt's default)."),
}

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}




def check(p: dict) -> None:
    """Refuse parameter values the options' own checks do not cover, naming the parameter."""
    if p["trajectory.verify_step"] >= p["motion_check_step"]:
        raise ConfigError(f"trajectory.verify_step ({p['trajectory.verify_step']} rad) must be finer than "
                          f"motion_check_step ({p['motion_check_step']} rad)")
    if not p["goal_connect_steps"] >= 0:
        raise ConfigError(f"goal_connect_steps must be >= 0 (0 = every point), got {p['goal_connect_steps']}")
    if not (p["guide_lever"] > 0 and math.isfinite(p["guide_lever"])):
        raise ConfigError(f"guide_lever must be a finite length > 0 m/rad, got {p['guide_lever']}")
    if p["bidirectional_slice"] < 1:
        raise ConfigError(f"bidirectional_slice must be >= 1 expansion, got {p['bidirectional_slice']}")
    if p["bidirectional_after"] < 0:
        raise ConfigError(f"bidirectional_after must be >= 0 expansions, got {p['bidirectional_after']}")
    if not (p["timeout"] > 0 and math.isfinite(p["timeout"])):
        raise ConfigError(f"timeout must be > 0 s, got {p['timeout']}")
    if not (p["joint_state_max_age"] > 0):
        raise ConfigError(f"joint_state_max_age must be > 0 s, got {p['joint_state_max_age']}")
    if not (p["joint_state_wait"] >= 0 and math.isfinite(p["joint_state_wait"])):
        raise ConfigError(f"joint_state_wait must be a finite wait >= 0 s, got {p['joint_state_wait']}")
    if p["max_concurrent_goals"] < 1:
        raise ConfigError(f"max_concurrent_goals must be >= 1, got {p['max_concurrent_goals']}")
    if not (p["feedback_rate"] > 0 and math.isfinite(p["feedback_rate"])):
        raise ConfigError(f"feedback_rate must be a finite rate > 0 Hz, got {p['feedback_rate']}")
    for name in ("trajectory_execution.allowed_start_tolerance", "trajectory_execution.allowed_goal_duration_margin"):
        if not (p[name] >= 0 and math.isfinite(p[name])):
            raise ConfigError(f"{name} must be a finite number >= 0, got {p[name]}")
    name = "trajectory_execution.allowed_execution_duration_scaling"
    if not (p[name] >= 1 and math.isfinite(p[name])):
        raise ConfigError(f"{name} must be a finite factor >= 1, got {p[name]}")


def trajectory_options(p: dict) -> TrajectoryOptions:
    try:
        return TrajectoryOptions(max_deviation_m=p["trajectory.max_deviation"],
                                 verify_step_rad=p["trajectory.verify_step"],
                                 limit_tolerance=p["trajectory.limit_tolerance"],
                                 blend_retries=p["trajectory.blend_retries"],
                                 stop_at_corners=p["trajectory.stop_at_corners"],
                                 clearance_blends=p["trajectory.clearance_blends"],
                                 skip_far_checks=p["trajectory.skip_far_checks"],
                                 smooth_rounds=p["trajectory.smooth_rounds"],
                                 time_shortcuts=p["trajectory.time_shortcuts"],
                                 max_jerk=float(p["trajectory.max_jerk"]))
    except ValueError as exc:
        raise ConfigError(f"trajectory parameters: {exc}") from None


def ik_options(p: dict) -> IKOptions:
    try:
        return IKOptions(position_tolerance=p["ik.position_tolerance"],
                         orientation_tolerance=p["ik.orientation_tolerance"],
                         random_seeds=p["ik.random_seeds"], max_solutions=p["ik.max_solutions"],
                         distinct=p["ik.distinct"], timeout=p["ik.timeout"])
    except ValueError as exc:
        raise ConfigError(f"ik parameters: {exc}") from None


def planner_options(p: dict) -> PlannerOptions:
    options = PlannerOptions(
        joint_step=p["resolution"], epsilon=p["epsilon"], final_epsilon=p["final_epsilon"],
        anytime=p["anytime"], timeout=p["timeout"],
        max_expansions=p["max_expansions"] if p["max_expansions"] > 0 else None,
        guide=p["guide"], guide_after=max(0, p["guide_after"]), guide_turns=p["guide_turns"],
        guide_options=GuideOptions(lever=p["guide_lever"]), shortcut=p["shortcut"],
        connect_steps=p["goal_connect_steps"] if p["goal_connect_steps"] > 0 else math.inf,
        bidirectional=p["bidirectional"], bidirectional_slice=p["bidirectional_slice"],
        bidirectional_after=p["bidirectional_after"])
    options.search_options()   # validates epsilon and friends now, naming the field
    return options
