"""The aastar_planner node: Adaptive AA* joint-space planning for the manutec r2 as ROS 2 services and actions.

The node holds what its front ends share: the parameters, the robot, one world, the request pipeline
(pipeline/pipeline.py), the joint states, the trajectory topic and the markers. The front ends are thin adapters
over the pipeline, each a file of its own: the node's own interfaces (aastar_frontend.py) and, unless
moveit.enabled is false, MoveIt's move_group interfaces (moveit/).
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import sqlite3
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from .. import paths
from ..core import LearningRule
from ..experience import (RoadmapOptions, RoadmapStore, RoadmapStoreError, is_database_url,
                          roadmap_file_beside)
from ..pipeline import codes
from ..pipeline.codes import Refused, code_name
from ..pipeline.matrix_store import MatrixStore, default_matrix_file
from ..pipeline.pipeline import CurrentState, Pipeline, PipelineOptions
from ..pipeline.requests import PlanOutcome
from ..pipeline.roadmap_writer import RoadmapWriter
from ..pipeline.world import World, WorldModel
from ..robot.checker import CollisionChecker
from ..robot.errors import RobotError, SceneError
from ..robot.experience import Experience
from ..robot.guide import WorkspaceGrid
from ..robot.planner import JointSpacePlanner
from ..robot.scene import load_scene
from ..robot.trajectory import load_joint_limits
from . import conversions, parameters, roadmap_markers, robot_source
from .aastar_frontend import AastarFrontEnd
from .joint_states import JointStateCache, StaleStateError
from .markers import path_markers
from .parameters import PARAMETERS, ConfigError, _TYPES  # noqa: F401 - ConfigError is the node's start-up error
from .request_lane import RequestLane
from .ros_env import log_line

NODE_NAME = "aastar_planner"
#: Parameters set to what the node loaded once it has started (MoveIt clients read them); read-only after that.
_LOADED_TEXTS = ("robot_description", "robot_description_semantic")
_SEVERITY = {"error": LoggingSeverity.ERROR, "warn": LoggingSeverity.WARN, "info": LoggingSeverity.INFO}


def names_code(code: int) -> str:
    """Return the name of an error code."""
    return code_name(code)


def _resolve(value: str, folder: Path, what: str) -> Path:
    path = Path(os.path.expanduser(value))
    if path.is_file():
        return path.resolve()
    if not path.is_absolute() and (folder / path).is_file():
        return (folder / path).resolve()
    raise ConfigError(f"{what} {value!r} not found (also looked in {folder})")


class AfterAnswer:
    """A thread for what a plan's answer need not wait for: its log line and its ~/planned_path markers.

    Building the markers (a MarkerArray of the robot's shapes at several poses) and the log line cost about 8 ms
    per plan, half of a free-line request's round trip, when rclpy's logger still looked up its caller's source
    line (ros_env.log_line does not); here they run after the answer has left. Every log line is written in
    order; of several plans waiting, only the newest plan's markers are built (each replaces the last on the
    latched topic anyway), and only once the topic has a subscriber: one that comes later gets the last plan's
    markers within LISTEN_PERIOD.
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
            if path is not None:        # None: a line alone (a refused plan), the waiting markers stay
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
    """The planner node: parameters, robot, world, pipeline, joint states, trajectory topic, markers; its front
    ends serve the interfaces (AastarFrontEnd: ~/plan, ~/plan_to_pose, ...; MoveItFrontEnd: move_group's)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, description) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, type=_TYPES[type(default)], read_only=name not in _LOADED_TEXTS))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.params = p
        # Set by request_stop() (SIGINT, SIGTERM, destroy_node): every plan in flight stops at its next check.
        self.stopping = threading.Event()
        parameters.check(p)

        self.robot, self.robot_source, texts = self._load_robot(p)
        self.names = self.robot.joint_names
        limits_file = _resolve(p["joint_limits_file"], paths.config_dir(), "joint_limits_file") \
            if p["joint_limits_file"] else paths.config_dir() / "joint_limits.yaml"
        robot_limits = load_joint_limits(limits_file, self.names, self.robot.lower, self.robot.upper,
                                         self.robot.velocity)
        self.limits = robot_limits.scaled(p["velocity_scaling"], p["acceleration_scaling"])
        self.trajectory_options = parameters.trajectory_options(p)
        self.ik_options = parameters.ik_options(p)
        self.planner_options = parameters.planner_options(p)
        self._links = self.robot.link_names()
        self.tool_frame = p["tool_frame"] or self.robot.tip_link
        if self.tool_frame not in self._links:
            raise ConfigError(f"tool_frame {self.tool_frame!r} is not a link of robot {self.robot.name!r} "
                              f"(links: {', '.join(self._links)})")

        scene_path = _resolve(p["scene_file"], paths.config_dir() / "scenes", "scene_file")
        scene = load_scene(scene_path)
        checker = CollisionChecker(self.robot, scene, margin=p["margin"], resolution=p["motion_check_step"])
        self.world_model = WorldModel(checker)
        # Meshes given in messages are written here for the checker to load; made when the first one arrives, so a
        # node that fails to start or never sees a mesh leaves no folder behind.
        self._mesh_dir: Path | None = None
        self._mesh_dir_lock = threading.Lock()
        self._warm_guide(scene)

        rule = LearningRule(increment=p["learning.increment"],
                            top_k=p["learning.top_k"] if p["learning.top_k"] > 0 else None,
                            min_share=p["learning.min_share"],
                            max_weight=p["learning.max_weight"] if p["learning.max_weight"] > 0 else None)
        self.matrix_file = Path(os.path.expanduser(p["matrix_file"])) if p["matrix_file"] \
            else default_matrix_file(self.robot.name)
        initial = JointSpacePlanner.unit_matrix(self.robot, p["resolution"])
        self.store = self._open_matrix(p, initial, rule)
        self.experience = self._open_roadmap(p)
        # The roadmap write after the answer (journaled before it); paths a killed node journaled are added now.
        self.roadmap_writer = None if self.experience is None else RoadmapWriter(
            self.experience, self.experience.store.path if isinstance(self.experience.store.path, Path)
            else roadmap_file_beside(self.matrix_file), self._log)

        self.joint_states = JointStateCache(self.names, self.get_clock().now, functools.partial(self._log, "warn"))
        options = PipelineOptions(planner=self.planner_options, trajectory=self.trajectory_options,
                                  ik=self.ik_options, limits=robot_limits,
                                  velocity_scaling=p["velocity_scaling"],
                                  acceleration_scaling=p["acceleration_scaling"], max_timeout=p["max_timeout"],
                                  joint_state_max_age=p["joint_state_max_age"],
                                  joint_state_wait=p["joint_state_wait"],
                                  learning_enabled=p["learning.enabled"], planning_frame=p["frame_id"],
                                  tool_frame=self.tool_frame)
        self.pipeline = Pipeline(self.robot, options, self.world_model, self.store, self.experience,
                                 self._current_state, self._log, roadmap_writer=self.roadmap_writer)

        self._goals = 0
        self._goal_lock = threading.Lock()
        #: Threads the executor needs: every goal plans in one, services and admin calls keep a few more.
        self.executor_threads = p["max_concurrent_goals"] + 6

        # Plans run side by side; obstacle and matrix changes get their own group so a long plan never blocks them.
        self.plan_group = ReentrantCallbackGroup()
        self.admin_group = MutuallyExclusiveCallbackGroup()
        # The plan services and the joint states (a controller's 100 Hz or more) on an executor of their own
        # (request_lane.py), so neither wakes the executor of this node's many other entities.
        self.lane = RequestLane(self, self.executor_threads)
        self.lane.create_subscription(JointState, "joint_states", self.joint_states.on_message,
                                      qos_profile_sensor_data)
        self.trajectory_pub = self.create_publisher(
            JointTrajectory, "~/trajectory",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.latched_qos = latched
        self.marker_pub = self.create_publisher(MarkerArray, "~/scene_markers", latched)
        self.path_marker_pub = self.create_publisher(MarkerArray, "~/planned_path", latched)
        self._after_answer = AfterAnswer(lambda line: log_line(self.get_logger(), LoggingSeverity.INFO, line),
                                         self._publish_path,
                                         lambda: self.path_marker_pub.get_subscription_count() > 0)
        self._answer_listeners = []
        if self.experience is not None:
            self.roadmap_pub = self.create_publisher(MarkerArray, "~/roadmap_markers", latched)
            self._roadmap_shown = None
            self.publish_roadmap()
            self.create_timer(1.0, self.publish_roadmap, callback_group=self.admin_group)
        if p["experience_url"].strip():   # the fleet stores' state on /diagnostics
            from diagnostic_msgs.msg import DiagnosticArray

            self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.create_timer(1.0, self.publish_diagnostics, callback_group=self.admin_group)
        self.front_ends = [AastarFrontEnd(self)]
        self.world_model.add_listener(self._on_world_change)
        if p["moveit.enabled"]:
            self._start_moveit(texts)
        self._publish_loaded_texts(texts)
        self._publish_markers()
        self.lane.start()    # ~/plan, ~/plan_to_pose and joint_states from here on, the node whole
        self.get_logger().info(
            f"ready: robot {self.robot.name} ({', '.join(self.names)}; tool frame {self.tool_frame}), "
            f"{self.robot_source}, scene {scene_path} ({len(scene.obstacles)} obstacles), matrix {self.matrix_file} "
            f"at learning step {self.store.learned.step}")

    def _start_moveit(self, texts) -> None:
        """Serve move_group's interfaces, when moveit_msgs and control_msgs are installed (the set-up builds them)."""
        try:
            from .moveit.front_end import MoveItFrontEnd   # the only user of moveit_msgs and control_msgs
        except ImportError as exc:
            self.get_logger().error(f"move_group interfaces off: {exc} (the set-up builds moveit_msgs and "
                                    "control_msgs; moveit.enabled false turns this off without the error)")
            return
        self.front_ends.append(MoveItFrontEnd(self, texts))

    def _load_robot(self, p: dict):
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
        return robot, source, (urdf.text, srdf.text)

    def _publish_loaded_texts(self, texts) -> None:
        """Put the URDF and SRDF the node loaded into its robot_description parameters (pymoveit2 reads them),
        then refuse every change of them: they describe the loaded robot."""
        self.set_parameters([Parameter(name, value=text or "") for name, text in zip(_LOADED_TEXTS, texts)])

        def refuse(changes):
            names = [c.name for c in changes if c.name in _LOADED_TEXTS]
            if names:
                return SetParametersResult(successful=False, reason=f"{', '.join(names)} describe the robot the "
                                                                    "node loaded at start-up; restart to change it")
            return SetParametersResult(successful=True)

        self.add_on_set_parameters_callback(refuse)

    def _log(self, level: str, message: str) -> None:
        log_line(self.get_logger(), _SEVERITY.get(level, LoggingSeverity.INFO), message)

    @property
    def world(self) -> World:
        return self.world_model.current

    @property
    def roadmap_file(self) -> Path | None:
        return self.experience.store.path if self.experience is not None else None

    # -- what the front ends share -----------------------------------------------------------------------------------

    def _current_state(self, max_age_s: float, wait_s: float = 0.0) -> CurrentState:
        try:
            current = self.joint_states.current(max_age_s, wait_s)
        except StaleStateError as exc:
            raise Refused(codes.ROBOT_STATE_STALE, str(exc)) from None
        return CurrentState(current.q, current.stamp_msg)

    def start_from_message(self, state: JointState) -> np.ndarray | None:
        """Return a request's start [rad] from a JointState; None (the current state) when it names no joint."""
        if len(state.name) == 0:
            if len(state.position):
                raise Refused(codes.INVALID_ROBOT_STATE, f"start: {len(state.position)} positions but no joint "
                                                         "names (no names at all plans from the current joint state)")
            return None
        try:
            return conversions.joint_vector(state, self.names, "start")
        except conversions.ConversionError as exc:
            raise Refused(codes.INVALID_ROBOT_STATE, str(exc)) from None

    def link_frame(self, frame_id: str) -> str | None:
        """Return the robot link a pose's frame names, None for the planning frame; Refused for other frames."""
        frame = frame_id.lstrip("/")
        if frame in ("", self.params["frame_id"], self._links[0]):
            return None
        if frame not in self._links:
            raise Refused(codes.FRAME_TRANSFORM_FAILURE,
                          f"pose frame {frame_id!r} is neither the planning frame {self.params['frame_id']!r} nor a "
                          f"link of robot {self.robot.name!r} ({', '.join(self._links)}); the node resolves no "
                          "other frames (it has no TF)")
        return frame

    def trajectory_msg(self, traj) -> JointTrajectory:
        return conversions.trajectory_msg(self.names, traj.times, traj.positions, traj.velocities,
                                          self.get_clock().now().to_msg(), self.params["frame_id"])

    def add_answer_listener(self, listener) -> None:
        """Call `listener(outcome, trajectory message)` after every plan that has a trajectory (DisplayTrajectory)."""
        self._answer_listeners.append(listener)

    def answered(self, outcome: PlanOutcome, trajectory: JointTrajectory | None, began: float | None = None) -> None:
        """After a plan's answer is built: publish its trajectory, then log and draw it after the answer has left.

        began: perf_counter() when the service callback began; the log line's "callback" is the time from then
        to the end of this call (the rest of the round trip is rclpy's and the transport's).
        """
        if trajectory is None:
            # A refused plan logs its code, its reason and its phases too (after the answer, as an answered one).
            if began is not None:
                outcome.timings["callback"] = time.perf_counter() - began
            timings = ", ".join(f"{k} {v * 1e3:.1f}" for k, v in outcome.timings.items())
            self._after_answer.submit(f"plan: {code_name(outcome.code)}: {outcome.message}; ms: {timings}", None)
            return
        mark = time.perf_counter()
        self.trajectory_pub.publish(trajectory)
        for listener in self._answer_listeners:
            listener(outcome, trajectory)
        outcome.timings["publish"] = time.perf_counter() - mark
        if began is not None:
            outcome.timings["callback"] = time.perf_counter() - began
        traj = outcome.trajectory
        timings = ", ".join(f"{k} {v * 1e3:.1f}" for k, v in outcome.timings.items())
        self._after_answer.submit(
            f"plan: {code_name(outcome.code)}, {outcome.expansions} expansions, {outcome.path_points} points, "
            f"answered by {outcome.answered_by}, trajectory attempt {traj.attempts}, {len(traj.times)} points, "
            f"{traj.duration:.2f} s long; step {outcome.learning_step}; ms: {timings}",
            (traj.positions, trajectory.header.stamp))

    def accept_goal(self, action: str) -> GoalResponse:
        """Accept an action goal while fewer than max_concurrent_goals plan, else reject it (the log says why)."""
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

    def goal_done(self) -> None:
        with self._goal_lock:
            self._goals -= 1

    # -- stopping ----------------------------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Make every plan in flight stop at its next check (within the search's monitor period) and refuse new ones.

        Safe to call from a signal handler: it only sets an event.
        """
        self.stopping.set()

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until no plan is in flight; return False when some still run after `timeout_s`."""
        return self.pipeline.wait_idle(timeout_s)

    def destroy_node(self):
        self.request_stop()
        self.wait_idle(1.0)
        self._after_answer.close()
        for front_end in self.front_ends:
            front_end.destroy()
        self.lane.destroy()
        self.store.close()
        if self.roadmap_writer is not None:
            self.roadmap_writer.close()
        if self.experience is not None:
            self.experience.store.close()
        if self._mesh_dir is not None:
            shutil.rmtree(self._mesh_dir, ignore_errors=True)
        return super().destroy_node()

    @property
    def mesh_dir(self) -> Path:
        """The node's folder for meshes received in messages (removed by destroy_node)."""
        with self._mesh_dir_lock:
            if self._mesh_dir is None:
                self._mesh_dir = Path(tempfile.mkdtemp(prefix="aastar_meshes_"))
            return self._mesh_dir

    # -- the world and its markers -----------------------------------------------------------------------------------

    def _on_world_change(self, world: World) -> None:
        self._publish_markers()
        self._warm_guide(world.scene)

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

    def _open_matrix(self, p, initial, rule):
        """The learned matrix: in the fleet's database when experience_url is set (versioned), else the file."""
        url = p["experience_url"].strip()
        if not url:
            return MatrixStore(self.matrix_file, initial, rule, log=self._log)
        if not is_database_url(url):   # the value itself is not repeated: it may hold a password
            raise ConfigError("experience_url must be a postgresql:// URL, or empty for the SQLite file")
        from ..pipeline.pg_matrix_store import PostgresMatrixStore

        try:
            return PostgresMatrixStore(url, self.robot.name, initial, rule, log=self._log,
                                       db_timeout_s=p["experience.db_timeout"], poll_s=p["experience.poll_interval"],
                                       spool=self._fleet_spool(p).with_suffix(".matrix.jsonl"),
                                       copy=self._fleet_spool(p).with_suffix(".matrix_copy.json"))
        except (RoadmapStoreError, ValueError) as exc:
            raise ConfigError(f"experience_url: {exc}") from exc

    def _fleet_spool(self, p) -> Path:
        """The fleet store's spool of queued paths (experience.spool, else beside the matrix file); the matrix's
        spool (.matrix.jsonl), the roadmap's local copy (.copy.npz) and the matrix's (.matrix_copy.json) are beside it."""
        beside = roadmap_file_beside(self.matrix_file)
        return Path(os.path.expanduser(p["experience.spool"])) if p["experience.spool"] else \
            beside.with_name(beside.stem + "_spool.jsonl")

    def _open_roadmap(self, p) -> Experience | None:
        """Open the roadmap store (experience_url's database, else beside the matrix file unless roadmap.file names
        one), or None when disabled."""
        if not p["roadmap.enabled"]:
            return None
        if p["roadmap.max_nodes"] < 2:
            raise ConfigError(f"roadmap.max_nodes must be >= 2 nodes, got {p['roadmap.max_nodes']}")
        if not (p["roadmap.merge_radius"] > 0 and math.isfinite(p["roadmap.merge_radius"])):
            raise ConfigError(f"roadmap.merge_radius must be a finite angle > 0 rad, got {p['roadmap.merge_radius']}")
        path = Path(os.path.expanduser(p["roadmap.file"])) if p["roadmap.file"] \
            else roadmap_file_beside(self.matrix_file)
        options = RoadmapOptions(merge_radius=p["roadmap.merge_radius"], max_nodes=p["roadmap.max_nodes"])
        url = p["experience_url"].strip()
        if url:
            if not is_database_url(url):   # the value itself is not repeated: it may hold a password
                raise ConfigError("experience_url must be a postgresql:// URL, or empty for the SQLite file")
            from ..experience.fleet import FleetRoadmapStore   # psycopg only in the fleet mode

            spool = self._fleet_spool(p)
            try:
                return Experience(FleetRoadmapStore(url, self.robot.name, self.names, options, log=self._log,
                                                    spool=spool, db_timeout_s=p["experience.db_timeout"],
                                                    poll_s=p["experience.poll_interval"],
                                                    copy_file=spool.with_suffix(".copy.npz")))
            except (RoadmapStoreError, ValueError) as exc:
                raise ConfigError(f"experience_url: {exc}") from exc
        try:
            store = RoadmapStore(path, self.robot.name, self.names, options, log=self._log)
        except (RoadmapStoreError, sqlite3.Error) as exc:
            raise ConfigError(f"roadmap.file: cannot open {path}: {exc}") from exc
        return Experience(store)

    def publish_diagnostics(self) -> None:
        """Publish the fleet stores' state (OK, or WARN while the server is away) on /diagnostics."""
        from .fleet_diagnostics import fleet_diagnostics

        try:
            self.diagnostics_pub.publish(fleet_diagnostics(
                self.get_fully_qualified_name(), self.experience.store if self.experience is not None else None,
                self.store, self.get_clock().now().to_msg()))
        except Exception as exc:  # noqa: BLE001 - a timer callback: an escaping exception would stop the executor
            self.get_logger().error(f"diagnostics failed: {type(exc).__name__}: {exc}")

    def publish_roadmap(self) -> None:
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


def main(args=None) -> int:
    """Run the node until SIGINT or SIGTERM; stop within a second, also while plans run.

    The first signal cancels every plan in flight and ends the spin loop, which then shuts down in order.
    """
    from .ros_env import spin_until_signal

    node, executor, code = spin_until_signal(
        args, PlannerNode, lambda node: node.executor_threads,
        (ConfigError, RobotError, SceneError, ValueError, OSError), NODE_NAME, on_signal=lambda node: node.request_stop())
    return _shut_down(node, executor, code)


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
