"""The aastar_planner node: Adaptive AA* joint-space planning for the manutec r2 as ROS 2 services and actions.

A thin adapter: messages are turned into numpy at the edge, the robot layer plans, the trajectory module
times the path, and the result goes back into messages. Every failure becomes an error code and a message.
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import signal
import sqlite3
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from aastar_interfaces.action import PlanPath as PlanPathAction
from aastar_interfaces.action import PlanToPose as PlanToPoseAction
from aastar_interfaces.srv import PlanPath, PlanToPose, SetObstacles

from .. import paths
from ..core import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidInputError, InvalidStartError,
                    LearningRule, PlanCanceledError, SearchExhaustedError)
from ..experience import RoadmapOptions, RoadmapStore, RoadmapStoreError, roadmap_file_beside
from ..robot.checker import SAFE_MARGIN, CollisionChecker
from ..robot.errors import RobotError, SceneError
from ..robot.experience import Experience, matrix_answer
from ..robot.guide import GuideOptions, WorkspaceGrid
from ..robot.ik import IKOptions, IKSolver, pose_error
from ..robot.model import RobotModel
from ..robot.planner import JointSpacePlanner, PlannerOptions
from ..robot.scene import Scene, load_scene
from ..robot.trajectory import TrajectoryError, TrajectoryOptions, load_joint_limits, time_parameterize
from . import conversions, roadmap_markers, robot_source
from .jobs import Job
from .joint_states import JointStateCache, StaleStateError
from .markers import path_markers
from .matrix_store import MatrixStore, MatrixStoreClosed, default_matrix_file

NODE_NAME = "aastar_planner"
R = PlanPath.Response
#: IK solutions kept per tool frame as seeds of later pose goals.
IK_MEMORY = 16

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
}

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def names_code(code: int) -> str:
    """Return the PlanPath.Response constant name of an error code."""
    for name in dir(R):
        if name.isupper() and getattr(R, name) == code:
            return name
    return str(code)


class ConfigError(ValueError):
    """A parameter value is unusable; the message names the parameter."""


class _Refused(Exception):
    """A request is answered with an error code before any planning; carries the code and the message."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class World:
    """A scene and the checker built for it; swapped as a whole, so a plan always sees one consistent world."""

    scene: Scene
    checker: CollisionChecker
    version: int = 0


def _resolve(value: str, folder: Path, what: str) -> Path:
    path = Path(os.path.expanduser(value))
    if path.is_file():
        return path.resolve()
    if not path.is_absolute() and (folder / path).is_file():
        return (folder / path).resolve()
    raise ConfigError(f"{what} {value!r} not found (also looked in {folder})")


class AfterAnswer:
    """A thread for what a plan's answer need not wait for: its log line and its ~/planned_path markers.

    Building the markers (a MarkerArray of the robot's shapes at several poses) and rclpy's logger (which looks up
    its caller's source line) cost about 8 ms per plan, half of a free-line request's round trip; here they run
    after the answer has left. Every log line is written in order; of several plans waiting, only the newest
    plan's markers are built (each replaces the last on the latched topic anyway), and only once the topic has a
    subscriber: one that comes later gets the last plan's markers within LISTEN_PERIOD.
    """

    LISTEN_PERIOD = 0.5   # s

    def __init__(self, log, publish_path, listened):
        self._log, self._publish_path, self._listened = log, publish_path, listened
        self._lock = threading.Condition()
        self._lines: list[str] = []
        self._path = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="aastar-after-answer", daemon=True)
        self._thread.start()

    def submit(self, line: str, path) -> None:
        with self._lock:
            if self._closed:
                return
            self._lines.append(line)
            self._path = path
            self._lock.notify()

    def close(self, timeout_s: float = 1.0) -> None:
        """Write what is waiting, then stop the thread."""
        with self._lock:
            self._closed = True
            self._lock.notify()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        waiting = None      # the newest plan's markers, kept while nobody subscribes to them
        while True:
            with self._lock:
                if not (self._lines or self._path is not None or self._closed):
                    # While markers wait for a subscriber, look for one every LISTEN_PERIOD.
                    self._lock.wait(self.LISTEN_PERIOD if waiting is not None else None)
                lines, closed = self._lines, self._closed
                if self._path is not None:
                    waiting = self._path
                self._lines, self._path = [], None
            try:
                for line in lines:
                    self._log(line)
                if waiting is not None and self._listened():
                    self._publish_path(*waiting)
                    waiting = None
            except Exception:  # noqa: BLE001 - markers and logs are best effort; the answer has gone already
                waiting = None
            if closed:
                return


class PlannerNode(Node):
    """Serve ~/plan, ~/plan_to_pose, ~/set_obstacles, ~/reset_matrix and ~/reset_roadmap, the actions ~/plan_path and
    ~/plan_to_pose; subscribe to joint_states; publish ~/trajectory, ~/scene_markers and ~/planned_path."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, description) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, type=_TYPES[type(default)], read_only=True))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.params = p
        # Set by request_stop() (SIGINT, SIGTERM, destroy_node): every plan in flight stops at its next check.
        self.stopping = threading.Event()

        self.robot, self.robot_source = self._load_robot(p)
        self.names = self.robot.joint_names
        limits_file = _resolve(p["joint_limits_file"], paths.config_dir(), "joint_limits_file") \
            if p["joint_limits_file"] else paths.config_dir() / "joint_limits.yaml"
        self.limits = load_joint_limits(limits_file, self.names, self.robot.lower, self.robot.upper,
                                        self.robot.velocity).scaled(p["velocity_scaling"], p["acceleration_scaling"])
        if p["trajectory.verify_step"] >= p["motion_check_step"]:
            raise ConfigError(f"trajectory.verify_step ({p['trajectory.verify_step']} rad) must be finer than "
                              f"motion_check_step ({p['motion_check_step']} rad)")
        try:
            self.trajectory_options = TrajectoryOptions(max_deviation_m=p["trajectory.max_deviation"],
                                                        verify_step_rad=p["trajectory.verify_step"],
                                                        limit_tolerance=p["trajectory.limit_tolerance"],
                                                        blend_retries=p["trajectory.blend_retries"],
                                                        stop_at_corners=p["trajectory.stop_at_corners"])
        except ValueError as exc:
            raise ConfigError(f"trajectory parameters: {exc}") from None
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
        if p["max_concurrent_goals"] < 1:
            raise ConfigError(f"max_concurrent_goals must be >= 1, got {p['max_concurrent_goals']}")
        if not (p["feedback_rate"] > 0 and math.isfinite(p["feedback_rate"])):
            raise ConfigError(f"feedback_rate must be a finite rate > 0 Hz, got {p['feedback_rate']}")
        self._links = self.robot.link_names()
        self.tool_frame = p["tool_frame"] or self.robot.tip_link
        if self.tool_frame not in self._links:
            raise ConfigError(f"tool_frame {self.tool_frame!r} is not a link of robot {self.robot.name!r} "
                              f"(links: {', '.join(self._links)})")
        try:
            self.ik_options = IKOptions(position_tolerance=p["ik.position_tolerance"],
                                        orientation_tolerance=p["ik.orientation_tolerance"],
                                        random_seeds=p["ik.random_seeds"], max_solutions=p["ik.max_solutions"],
                                        distinct=p["ik.distinct"], timeout=p["ik.timeout"])
        except ValueError as exc:
            raise ConfigError(f"ik parameters: {exc}") from None
        self.planner_options = PlannerOptions(
            joint_step=p["resolution"], epsilon=p["epsilon"], final_epsilon=p["final_epsilon"],
            anytime=p["anytime"], timeout=p["timeout"],
            max_expansions=p["max_expansions"] if p["max_expansions"] > 0 else None,
            guide=p["guide"], guide_after=max(0, p["guide_after"]), guide_turns=p["guide_turns"],
            guide_options=GuideOptions(lever=p["guide_lever"]), shortcut=p["shortcut"],
            connect_steps=p["goal_connect_steps"] if p["goal_connect_steps"] > 0 else math.inf,
            bidirectional=p["bidirectional"], bidirectional_slice=p["bidirectional_slice"],
            bidirectional_after=p["bidirectional_after"])
        self.planner_options.search_options()   # validates epsilon and friends now, naming the field

        scene_path = _resolve(p["scene_file"], paths.config_dir() / "scenes", "scene_file")
        scene = load_scene(scene_path)
        checker = CollisionChecker(self.robot, scene, margin=p["margin"], resolution=p["motion_check_step"])
        self._world = World(scene, checker)
        self._world_lock = threading.Lock()
        self._mesh_dir = Path(tempfile.mkdtemp(prefix="aastar_meshes_"))
        self._warm_guide(scene)

        rule = LearningRule(increment=p["learning.increment"],
                            top_k=p["learning.top_k"] if p["learning.top_k"] > 0 else None,
                            min_share=p["learning.min_share"],
                            max_weight=p["learning.max_weight"] if p["learning.max_weight"] > 0 else None)
        self.matrix_file = Path(os.path.expanduser(p["matrix_file"])) if p["matrix_file"] \
            else default_matrix_file(self.robot.name)
        initial = JointSpacePlanner.unit_matrix(self.robot, p["resolution"])
        self.store = MatrixStore(self.matrix_file, initial, rule, log=self._log)
        self.experience = self._open_roadmap(p)

        # Plans in flight (services and actions), so that a shutdown can wait until they have answered.
        self._in_flight = 0
        self._idle = threading.Condition()
        self._goals = 0
        self._goal_lock = threading.Lock()
        self._ik_memory: dict[str, list] = {}     # tool frame -> recent IK solutions (seeds of later requests)
        self._ik_lock = threading.Lock()
        #: Threads the executor needs: every goal plans in one, services and admin calls keep a few more.
        self.executor_threads = p["max_concurrent_goals"] + 4

        # Plans run side by side; obstacle and matrix changes get their own group so a long plan never blocks them.
        self._plan_group = ReentrantCallbackGroup()
        self._admin_group = MutuallyExclusiveCallbackGroup()
        self._state_group = MutuallyExclusiveCallbackGroup()
        self.joint_states = JointStateCache(self.names, self.get_clock().now, functools.partial(self._log, "warn"))
        self.create_subscription(JointState, "joint_states", self.joint_states.on_message, qos_profile_sensor_data,
                                 callback_group=self._state_group)
        self.trajectory_pub = self.create_publisher(
            JointTrajectory, "~/trajectory",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.marker_pub = self.create_publisher(MarkerArray, "~/scene_markers", latched)
        self.path_marker_pub = self.create_publisher(MarkerArray, "~/planned_path", latched)
        self._after_answer = AfterAnswer(lambda line: self.get_logger().info(line), self._publish_path,
                                         lambda: self.path_marker_pub.get_subscription_count() > 0)
        self.create_service(PlanPath, "~/plan", self._on_plan, callback_group=self._plan_group)
        self.create_service(PlanToPose, "~/plan_to_pose", self._on_plan_to_pose, callback_group=self._plan_group)
        self.create_service(SetObstacles, "~/set_obstacles", self._on_set_obstacles,
                            callback_group=self._admin_group)
        self.create_service(Trigger, "~/reset_matrix", self._on_reset_matrix, callback_group=self._admin_group)
        if self.experience is not None:
            self.roadmap_pub = self.create_publisher(MarkerArray, "~/roadmap_markers", latched)
            self._roadmap_shown = None
            self.create_service(Trigger, "~/reset_roadmap", self._on_reset_roadmap, callback_group=self._admin_group)
            self._publish_roadmap()
            self.create_timer(1.0, self._publish_roadmap, callback_group=self._admin_group)
        self._action_servers = [
            ActionServer(self, PlanPathAction, "~/plan_path", self._execute_plan_path,
                         goal_callback=lambda goal: self._on_goal("plan_path"), cancel_callback=self._on_cancel,
                         callback_group=self._plan_group),
            ActionServer(self, PlanToPoseAction, "~/plan_to_pose", self._execute_plan_to_pose,
                         goal_callback=lambda goal: self._on_goal("plan_to_pose"), cancel_callback=self._on_cancel,
                         callback_group=self._plan_group),
        ]
        self._publish_markers()
        self.get_logger().info(
            f"ready: robot {self.robot.name} ({', '.join(self.names)}; tool frame {self.tool_frame}), "
            f"{self.robot_source}, scene {scene_path} ({len(scene.obstacles)} obstacles), matrix {self.matrix_file} "
            f"at learning step {self.store.learned.step}")

    def _load_robot(self, p: dict) -> tuple[RobotModel, str]:
        """Build the robot from robot_description (parameter, topic), urdf_file or the bundled r2; log the source."""
        topics = []
        if not p["robot_description"]:
            topics.append(robot_source.URDF_TOPIC)
        if not p["robot_description_semantic"]:
            topics.append(robot_source.SRDF_TOPIC)
        received = robot_source.latched_strings(self, topics, p["robot_description_timeout"])
        urdf, srdf = robot_source.choose(p["robot_description"], p["robot_description_semantic"], received,
                                         p["urdf_file"], p["srdf_file"])
        robot = robot_source.load_robot(urdf, srdf)
        source = f"URDF from {urdf.source}, SRDF from {srdf.source}"
        self.get_logger().info(f"robot {robot.name!r}: {source}")
        return robot, source

    def _log(self, level: str, message: str) -> None:
        # rclpy refuses one call site logging at different severities: one call per level.
        logger = self.get_logger()
        if level == "error":
            logger.error(message)
        elif level == "warn":
            logger.warning(message)
        else:
            logger.info(message)

    # -- stopping ----------------------------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Make every plan in flight stop at its next check (within the search's monitor period) and refuse new ones.

        Safe to call from a signal handler: it only sets an event.
        """
        self.stopping.set()

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until no plan is in flight; return False when some still run after `timeout_s`."""
        end = time.monotonic() + timeout_s
        with self._idle:
            while self._in_flight:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._idle.wait(left)
        return True

    def destroy_node(self):
        self.request_stop()
        self.wait_idle(1.0)
        self._after_answer.close()
        for server in self._action_servers:
            server.destroy()
        self.store.close()
        if self.experience is not None:
            self.experience.store.close()
        shutil.rmtree(self._mesh_dir, ignore_errors=True)
        return super().destroy_node()

    @property
    def world(self) -> World:
        return self._world

    # -- services and actions ----------------------------------------------------------------------------------------

    def _on_plan(self, request: PlanPath.Request, response: PlanPath.Response) -> PlanPath.Response:
        return self._serve(Job(self.stopping), request, response, pose=False)

    def _on_plan_to_pose(self, request: PlanToPose.Request, response: PlanToPose.Response) -> PlanToPose.Response:
        return self._serve(Job(self.stopping), request, response, pose=True)

    def _on_goal(self, action: str) -> GoalResponse:
        limit = self.params["max_concurrent_goals"]
        with self._goal_lock:
            if self.stopping.is_set():
                reason = "the node is shutting down"
            elif self._goals >= limit:
                reason = (f"{self._goals} goal{'s are' if self._goals > 1 else ' is'} planning already "
                          f"(max_concurrent_goals {limit})")
            else:
                self._goals += 1
                return GoalResponse.ACCEPT
        # The action protocol carries no reason for a rejection: the log says it.
        self.get_logger().warning(f"{action}: goal rejected: {reason}")
        return GoalResponse.REJECT

    def _on_cancel(self, goal_handle) -> CancelResponse:
        return CancelResponse.ACCEPT

    def _execute_plan_path(self, goal_handle):
        return self._execute(goal_handle, PlanPathAction, pose=False)

    def _execute_plan_to_pose(self, goal_handle):
        return self._execute(goal_handle, PlanToPoseAction, pose=True)

    def _execute(self, goal_handle, action_type, pose: bool):
        result = action_type.Result()
        try:
            job = Job(self.stopping, goal_handle, action_type.Feedback, self.params["feedback_rate"])
            self._serve(job, goal_handle.request, result, pose)
        finally:
            with self._goal_lock:
                self._goals -= 1
        if result.error_code == R.PREEMPTED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.error_code == R.SUCCESS:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    # -- one plan, for all four entry points --------------------------------------------------------------------------

    def _serve(self, job: Job, request, response, pose: bool):
        """Plan one request into `response` (a service response or an action result); never raise."""
        started = time.perf_counter()
        with self._idle:
            self._in_flight += 1
        try:
            self._plan(job, request, response, pose, started)
        except _Refused as refused:
            self._fail(response, refused.code, str(refused))
        except Exception as exc:  # noqa: BLE001 - the service edge: never let an exception escape
            self.get_logger().error(f"plan failed unexpectedly: {traceback.format_exc()}")
            response.error_code = R.PLANNING_FAILED
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        finally:
            with self._idle:
                self._in_flight -= 1
                self._idle.notify_all()
        response.planning_time = time.perf_counter() - started
        response.learning_step = max(response.learning_step, 0)
        return response

    def _fill_roadmap_size(self, response) -> None:
        snapshot = self.experience.store.cached
        response.roadmap_nodes, response.roadmap_edges = snapshot.node_count, snapshot.edge_count

    def _fail(self, response, code: int, message: str):
        response.error_code = code
        response.message = message
        response.learning_step = self.store.learned.step
        if self.experience is not None:
            self._fill_roadmap_size(response)
        return response

    def _budget(self, request) -> float:
        timeout = float(request.timeout)
        if not math.isfinite(timeout) or timeout < 0:
            raise _Refused(R.INVALID_REQUEST,
                           f"timeout must be 0 (the node's default, {self.planner_options.timeout} s) or a finite "
                           f"number of seconds > 0, got {timeout}")
        if timeout > self.params["max_timeout"]:
            raise _Refused(R.INVALID_REQUEST,
                           f"timeout {timeout} s is above the node's max_timeout {self.params['max_timeout']} s")
        return timeout if timeout > 0 else self.planner_options.timeout

    def _start_of(self, state, response):
        """Return the start [rad]: the request's, or the latest joint state when it names no joint."""
        if len(state.name) == 0:
            if len(state.position):
                raise _Refused(R.INVALID_ROBOT_STATE, f"start: {len(state.position)} positions but no joint names "
                                                      "(no names at all plans from the current joint state)")
            try:
                current = self.joint_states.current(self.params["joint_state_max_age"])
            except StaleStateError as exc:
                raise _Refused(R.ROBOT_STATE_STALE, str(exc)) from None
            start, source = current.q, "joint_states"
            response.trajectory_start = conversions.joint_state(self.names, start)
            response.trajectory_start.header.stamp = current.stamp_msg
        else:
            try:
                start = conversions.joint_vector(state, self.names, "start")
            except conversions.ConversionError as exc:
                raise _Refused(R.INVALID_ROBOT_STATE, str(exc)) from None
            source = "request"
            response.trajectory_start = conversions.joint_state(self.names, start)
        response.start_source = source
        why = self.robot.limit_violation(start)
        if why:
            raise _Refused(R.START_STATE_INVALID, f"start ({source}) is outside the joint limits: {why}")
        return start

    def _plan(self, job: Job, request, response, pose: bool, started: float) -> None:
        timeout = self._budget(request)
        deadline = started + timeout
        if not pose:
            # The request's own fields first: a malformed request is refused before the robot's state is looked at.
            try:
                goal = conversions.joint_vector(request.goal, self.names, "goal")
            except conversions.ConversionError as exc:
                raise _Refused(R.INVALID_ROBOT_STATE, str(exc)) from None
        else:
            target, frame, tool, tolerances = self._pose_goal(request)
        start = self._start_of(request.start, response)
        world = self.world   # one consistent scene for the whole request
        # Each request gets its own checker: Pinocchio/Coal data are not shared between threads.
        checker = world.checker.with_scene(world.scene)
        if not pose:
            why = self.robot.limit_violation(goal)
            if why:
                raise _Refused(R.GOAL_STATE_INVALID, f"goal is outside the joint limits: {why}")
            goals = goal
        else:
            why = checker.explain(start)
            if why:   # before the inverse kinematics, which would take its time for nothing
                raise _Refused(R.START_STATE_IN_COLLISION, f"start is not a valid state: {why}")
            job.set_phase("ik")
            # A pose in a robot link's frame is taken where that link is at the start (this node has no TF).
            placement = target if frame is None else self.robot.frame_placement(start, frame) * target
            solutions = self._solve_ik(job, placement, tool, tolerances, start, checker, deadline)
            goals = np.array([s.q for s in solutions])
        reason = job.stop_reason()
        if reason:
            raise _Refused(R.PREEMPTED, f"canceled before the search: {reason}; nothing learned")

        learned = self.store.learned
        planner = JointSpacePlanner(self.robot, checker, learned, self.planner_options)
        job.set_phase("search")
        searched_from = time.perf_counter()
        try:
            budget = max(1e-9, deadline - time.perf_counter())
            if self.experience is not None:
                result = self.experience.plan(planner, start, goals, job.monitor, timeout=budget)
            else:
                result = planner.plan(start, goals, monitor=job.monitor, timeout=budget)
        except PlanCanceledError as exc:
            self._fill_stats(response, exc.stats)
            raise _Refused(R.PREEMPTED, f"canceled after {exc.stats.get('expansions', 0)} expansions: "
                                        f"{job.stop_reason() or 'stopped'}; nothing learned") from None
        except InvalidStartError as exc:
            raise _Refused(R.START_STATE_IN_COLLISION, str(exc)) from None
        except InvalidGoalError as exc:
            raise _Refused(R.GOAL_IN_COLLISION, str(exc)) from None
        except BudgetExceededError as exc:
            self._fill_stats(response, exc.stats)
            raise _Refused(R.TIMED_OUT, f"no path found within the budget ({exc})") from None
        except SearchExhaustedError as exc:
            self._fill_stats(response, exc.stats)
            raise _Refused(R.NO_PATH_FOR_MATRIX, f"no path exists for this matrix and resolution "
                                                 f"{self.planner_options.joint_step} rad ({exc})") from None
        except (InvalidInputError, RobotError) as exc:
            raise _Refused(R.INVALID_REQUEST, str(exc)) from None
        except AAStarError as exc:
            raise _Refused(R.PLANNING_FAILED, f"{type(exc).__name__}: {exc}") from None

        response.expansions = int(result.expansions)
        response.reference_points = int(result.reference_points)
        response.path_points = int(result.path_points)
        response.path_cost = float(result.cost)
        response.epsilon = float(result.epsilon)
        response.matrix_used = result.matrix
        response.validity_checks = int(result.state_checks + result.motion_checks)
        if pose:
            reached = goals[result.goal_index]     # the search ends at the solution it reaches first
            response.goal = conversions.joint_state(self.names, reached)
            response.ik_solutions = len(goals)
            response.position_error, response.orientation_error = pose_error(
                self.robot.frame_placement(reached, tool), placement)

        searched = time.perf_counter()
        job.set_phase("timing")
        try:
            traj = time_parameterize(result.final_path, self.limits, checker, self.trajectory_options)
        except TrajectoryError as exc:
            raise _Refused(R.PLANNING_FAILED, f"path found but refused: {exc}") from None
        reason = job.stop_reason()
        if reason:
            raise _Refused(R.PREEMPTED, f"canceled while timing the trajectory: {reason}; nothing learned")
        response.trajectory = conversions.trajectory_msg(
            self.names, traj.times, traj.positions, traj.velocities, self.get_clock().now().to_msg(),
            self.params["frame_id"])

        step = learned.step
        code, message = R.SUCCESS, f"planned {result.path_points} points, trajectory {traj.duration:.3f} s"
        if pose:
            message += (f", tool frame {tool!r} within {response.position_error:.4f} m / "
                        f"{response.orientation_error:.4f} rad of the pose ({len(goals)} IK solution"
                        f"{'s' if len(goals) > 1 else ''} searched for)")
        by = result.extra.get("answered_by") or matrix_answer(learned, result)
        response.answered_by = by
        if self.experience is not None:
            code, message = self._add_to_roadmap(result, response, code, message)
        if by == "roadmap":
            message += ", answered by the roadmap"
            if request.learn:
                message += " (no search, so no learning step)"
        elif request.learn and self.params["learning.enabled"]:
            try:
                step = self.store.update(result).step
                message += f", learning step {step} saved to {self.matrix_file}"
            except MatrixStoreClosed:
                raise _Refused(R.PREEMPTED, "the node is shutting down; nothing learned") from None
            except OSError as exc:
                step = self.store.learned.step
                code = R.MATRIX_FILE_ERROR
                message += f", but the learned matrix could not be saved to {self.matrix_file}: {exc}"
        elif request.learn:
            message += " (learning is disabled: learning.enabled is false)"
        response.learning_step = step
        response.error_code = code
        response.message = message
        self.trajectory_pub.publish(response.trajectory)
        self._after_answer.submit(
            f"plan: {names_code(code)}, search {searched - searched_from:.3f} s ({result.expansions} expansions, "
            f"{result.path_points} points), trajectory {time.perf_counter() - searched:.3f} s "
            f"(attempt {traj.attempts}, {len(traj.times)} points, {traj.duration:.2f} s long), step {step}",
            (traj.positions, response.trajectory.header.stamp))

    @staticmethod
    def _fill_stats(response, stats: dict) -> None:
        response.expansions = int(stats.get("expansions", 0))
        response.reference_points = int(stats.get("reference_points", 0))
        response.validity_checks = int(stats.get("state_checks", 0) + stats.get("motion_checks", 0))

    # -- pose goals --------------------------------------------------------------------------------------------------

    def _pose_goal(self, request):
        """Return (target pose, the robot link it is given in or None for the planning frame, tool frame,
        IKOptions) of a PlanToPose request."""
        tool = request.tool_frame or self.tool_frame
        if tool not in self._links:
            raise _Refused(R.INVALID_LINK_NAME, f"tool_frame {tool!r} is not a link of robot {self.robot.name!r} "
                                                f"(links: {', '.join(self._links)})")
        try:
            target = conversions.pose_to_se3(request.pose.pose)
        except conversions.ConversionError as exc:
            raise _Refused(R.INVALID_GOAL_CONSTRAINTS, f"pose: {exc}") from None
        tolerances = {}
        for name in ("position_tolerance", "orientation_tolerance"):
            value = float(getattr(request, name))
            if not math.isfinite(value) or value < 0:
                raise _Refused(R.INVALID_GOAL_CONSTRAINTS, f"{name} must be 0 (the node's ik.{name}) or a finite "
                                                           f"tolerance > 0, got {value}")
            if value > 0:
                tolerances[name] = value
        frame = request.pose.header.frame_id.lstrip("/")
        links = self._links
        if frame in ("", self.params["frame_id"], links[0]):
            frame = None
        elif frame not in links:
            raise _Refused(R.FRAME_TRANSFORM_FAILURE,
                           f"pose frame {request.pose.header.frame_id!r} is neither the planning frame "
                           f"{self.params['frame_id']!r} nor a link of robot {self.robot.name!r} "
                           f"({', '.join(links)}); the node resolves no other frames (it has no TF)")
        return target, frame, tool, replace(self.ik_options, **tolerances)

    def _solve_ik(self, job: Job, placement, tool: str, options: IKOptions, start, checker, deadline: float):
        """Return the distinct valid IK solutions of the pose, or refuse with NO_IK_SOLUTION and the residual."""
        seeds = []
        try:
            seeds.append(("current state", self.joint_states.current(self.params["joint_state_max_age"]).q))
        except StaleStateError:
            pass
        seeds.append(("start", start))
        with self._ik_lock:
            seeds += [(f"stored solution #{k + 1}", q) for k, q in enumerate(self._ik_memory.get(tool, []))]
        options = replace(options, timeout=max(1e-3, min(options.timeout, deadline - time.perf_counter())))
        solver = IKSolver(self.robot, tool)
        found = solver.solve(placement, seeds, options, explain=checker.explain, rng=np.random.default_rng(0),
                             stop=job.should_stop)
        reason = job.stop_reason()
        if reason:
            raise _Refused(R.PREEMPTED, f"canceled during inverse kinematics: {reason}; nothing learned")
        if not found.solutions:
            raise _Refused(R.NO_IK_SOLUTION, f"no IK solution for tool frame {tool!r}: "
                                             f"{found.describe_failure(options)}")
        with self._ik_lock:
            memory = self._ik_memory.setdefault(tool, [])
            for s in found.solutions:
                if not any(float(np.max(np.abs(s.q - q))) < options.distinct for q in memory):
                    memory.append(s.q)
            del memory[:-IK_MEMORY]
        return found.solutions

    # -- ~/set_obstacles ---------------------------------------------------------------------------------------------

    def _on_set_obstacles(self, request: SetObstacles.Request, response: SetObstacles.Response):
        try:
            with self._world_lock:
                current = self.world
                scene = conversions.scene_from_request(request.names, request.primitives, request.poses,
                                                       current.scene if request.append else None,
                                                       request.mesh_names, request.meshes, request.mesh_poses,
                                                       self._mesh_dir)
                checker = current.checker.with_scene(scene)
                self._world = World(scene, checker, current.version + 1)
            self._publish_markers()
            self._warm_guide(scene)
            added = len(request.names) + len(request.mesh_names)
            response.success = True
            response.message = (f"{len(scene.obstacles)} obstacles now "
                                f"({'added' if request.append else 'replaced with'} {added})")
            self.get_logger().info(response.message)
        except (conversions.ConversionError, SceneError, ValueError) as exc:
            response.success = False
            response.message = str(exc)
        except Exception as exc:  # noqa: BLE001 - the service edge
            self.get_logger().error(f"set_obstacles failed unexpectedly: {traceback.format_exc()}")
            response.success = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        return response

    def _warm_guide(self, scene) -> None:
        """Build the scene's workspace grid in the background, so no plan request waits for it (~1 s)."""
        if not self.planner_options.guide:
            return
        def build():
            try:
                WorkspaceGrid.for_scene(self.robot, scene, self.planner_options.guide_options)
            except Exception:  # noqa: BLE001 - only a warm-up: a plan builds the grid itself (and reports) if needed
                pass

        threading.Thread(target=build, name="aastar-guide-grid", daemon=True).start()

    def _publish_markers(self) -> None:
        self.marker_pub.publish(conversions.scene_markers(self.world.scene, self.params["frame_id"],
                                                          self.get_clock().now().to_msg()))

    def _publish_path(self, positions, stamp) -> None:
        """Publish a plan's markers, stamped as its trajectory (a viewer can tell which plan they show)."""
        self.path_marker_pub.publish(path_markers(self.robot, positions, self.tool_frame, self.params["frame_id"],
                                                  stamp, self.params["markers.robot_poses"]))

    # -- the roadmap -------------------------------------------------------------------------------------------------

    def _open_roadmap(self, p) -> Experience | None:
        """Open the roadmap store (beside the matrix file unless roadmap.file names one), or None when disabled."""
        if not p["roadmap.enabled"]:
            return None
        if p["roadmap.max_nodes"] < 2:
            raise ConfigError(f"roadmap.max_nodes must be >= 2 nodes, got {p['roadmap.max_nodes']}")
        if not (p["roadmap.merge_radius"] > 0 and math.isfinite(p["roadmap.merge_radius"])):
            raise ConfigError(f"roadmap.merge_radius must be a finite angle > 0 rad, got {p['roadmap.merge_radius']}")
        self.roadmap_file = Path(os.path.expanduser(p["roadmap.file"])) if p["roadmap.file"] \
            else roadmap_file_beside(self.matrix_file)
        options = RoadmapOptions(merge_radius=p["roadmap.merge_radius"], max_nodes=p["roadmap.max_nodes"])
        try:
            store = RoadmapStore(self.roadmap_file, self.robot.name, self.names, options, log=self._log)
        except (RoadmapStoreError, sqlite3.Error) as exc:
            raise ConfigError(f"roadmap.file: cannot open {self.roadmap_file}: {exc}") from exc
        return Experience(store)

    def _add_to_roadmap(self, result, response, code: int, message: str) -> tuple[int, str]:
        """Add the answered path to the roadmap before the answer leaves; fill the roadmap's size."""
        try:
            added = self.experience.add(result)
            response.roadmap_nodes, response.roadmap_edges = added.nodes, added.edges
            message += f", roadmap {added.nodes} nodes, {added.edges} edges"
        except Exception as exc:  # noqa: BLE001 - sqlite3 and OS errors: the path itself is fine and is sent
            self.get_logger().error(f"roadmap write failed: {type(exc).__name__}: {exc}")
            self._fill_roadmap_size(response)
            code = R.ROADMAP_FILE_ERROR
            message += f", but the path could not be added to the roadmap {self.roadmap_file}: {exc}"
        return code, message

    def _publish_roadmap(self) -> None:
        """Publish the roadmap's markers when it changed (here or in another process sharing the file)."""
        try:
            snapshot = self.experience.snapshot()
            shown = (snapshot.generation, snapshot.tick, snapshot.node_count, snapshot.edge_count)
            if shown == self._roadmap_shown:
                return
            _, points, segments = self.experience.tool_points(self.robot, snapshot, self.tool_frame)
            self.roadmap_pub.publish(roadmap_markers.roadmap_markers(
                points, segments, self.params["frame_id"], self.get_clock().now().to_msg()))
            self._roadmap_shown = shown
        except Exception as exc:  # noqa: BLE001 - a timer callback: an escaping exception would stop the executor
            self.get_logger().error(f"roadmap markers failed: {type(exc).__name__}: {exc}")

    def _on_reset_roadmap(self, request: Trigger.Request, response: Trigger.Response):
        try:
            backup = self.experience.reset()
            response.success = True
            response.message = (f"roadmap {self.roadmap_file} emptied"
                                + (f"; the old content is kept as {backup}" if backup else ""))
            self.get_logger().info(response.message)
            self._publish_roadmap()
        except Exception as exc:  # noqa: BLE001 - the service edge
            self.get_logger().error(f"reset_roadmap failed: {traceback.format_exc()}")
            response.success = False
            response.message = f"cannot reset the roadmap {self.roadmap_file}: {type(exc).__name__}: {exc}"
        return response

    # -- ~/reset_matrix ----------------------------------------------------------------------------------------------

    def _on_reset_matrix(self, request: Trigger.Request, response: Trigger.Response):
        try:
            backup = self.store.reset()
            response.success = True
            response.message = (f"matrix reset to the initial matrix and saved to {self.matrix_file}"
                                + (f"; the old file is kept as {backup}" if backup else ""))
            self.get_logger().info(response.message)
        except OSError as exc:
            response.success = False
            response.message = f"cannot reset the matrix file {self.matrix_file}: {exc}"
        except Exception as exc:  # noqa: BLE001 - the service edge: an escaping exception would stop the executor
            self.get_logger().error(f"reset_matrix failed unexpectedly: {traceback.format_exc()}")
            response.success = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        return response


def main(args=None) -> int:
    """Run the node until SIGINT or SIGTERM; stop within a second, also while plans run."""
    from .ros_env import local_ros_defaults

    local_ros_defaults()
    # Our own handlers for both signals (rclpy's would shut the context down under the running plans): the first
    # signal cancels every plan in flight and ends the spin loop, which then shuts down in order.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    state = {"node": None}

    def on_signal(signum, frame):
        stop.set()
        if state["node"] is None:
            raise KeyboardInterrupt   # still starting up: abandon the start-up
        state["node"].request_stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    code = 0
    executor = None
    try:
        state["node"] = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=state["node"].executor_threads)
        executor.add_node(state["node"])
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, RobotError, SceneError, ValueError, OSError) as exc:
        print(f"{NODE_NAME}: cannot start: {exc}", file=sys.stderr)
        code = 1
    return _shut_down(state["node"], executor, code)


def _shut_down(node: PlannerNode | None, executor, code: int) -> int:
    """Cancel what runs, let it answer, close the matrix file, shut ROS down and leave the process.

    Leaves with os._exit: the interpreter's own teardown (freeing Pinocchio and Coal objects, joining the executor's
    threads) took 0.5-0.9 s and does nothing for the node, and a plan inside a call that checks no flag (trajectory
    timing) would hold it longer. Everything that matters is done by then: plans answered, the matrix file closed
    (every save is atomic), ROS logs flushed by the context's shutdown.
    """
    idle = True
    if node is not None:
        node.request_stop()
        # Plans see the flag within the search's monitor period. The executor keeps turning meanwhile and a little
        # after: an action's result goes out from a task of the executor once its goal has ended.
        end = time.monotonic() + 0.5
        while executor is not None and time.monotonic() < end and not node.wait_idle(0.0):
            executor.spin_once(timeout_sec=0.01)
        idle = node.wait_idle(max(0.0, end - time.monotonic()))
        flush = time.monotonic() + 0.1
        while executor is not None and time.monotonic() < flush:
            executor.spin_once(timeout_sec=0.01)
        node.store.close()                # waits for a learning step being saved; later ones are refused
    if executor is not None:
        executor.shutdown(timeout_sec=0.2)
    if node is not None and idle:
        node.destroy_node()
    rclpy.try_shutdown()
    if not idle:
        print(f"{NODE_NAME}: a plan was still running when the node stopped; it was abandoned", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
