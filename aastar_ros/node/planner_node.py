"""The aastar_planner node: Adaptive AA* joint-space planning for the manutec r2 as ROS 2 services.

A thin adapter: messages are turned into numpy at the edge, the robot layer plans, the trajectory module
times the path, and the result goes back into messages. Every failure becomes an error code and a message.
"""

from __future__ import annotations

import math
import signal
import os
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from aastar_interfaces.srv import PlanPath, SetObstacles

from .. import paths
from ..core import (AAStarError, BudgetExceededError, InvalidGoalError, InvalidInputError, InvalidStartError,
                    LearningRule, SearchExhaustedError)
from ..robot.checker import SAFE_MARGIN, CollisionChecker
from ..robot.errors import RobotError, SceneError
from ..robot.model import RobotModel
from ..robot.guide import GuideOptions, WorkspaceGrid
from ..robot.planner import JointSpacePlanner, PlannerOptions
from ..robot.scene import Scene, load_scene
from ..robot.trajectory import TrajectoryError, TrajectoryOptions, load_joint_limits, time_parameterize
from . import conversions
from .matrix_store import MatrixStore, default_matrix_file

NODE_NAME = "aastar_planner"
R = PlanPath.Response

# name: (default, description). The same defaults are in config/aastar_planner.yaml; a test keeps them equal.
PARAMETERS = {
    "urdf_file": ("", "Robot URDF; empty = the bundled manutec r2 (urdf/manutec_r2.urdf)."),
    "srdf_file": ("", "SRDF with the disabled self-collision pairs; empty = the bundled one next to the "
                      "bundled URDF, 'none' = no SRDF."),
    "scene_file": ("table.yaml", "Obstacle scene (YAML); a bare name is looked up in config/scenes/."),
    "joint_limits_file": ("", "ROS joint_limits YAML with velocity and acceleration limits; "
                              "empty = config/joint_limits.yaml."),
    "matrix_file": ("", "Learned matrix file; empty = $ROS_HOME/aastar_ros/<robot>_matrix.json "
                        "($ROS_HOME defaults to ~/.ros)."),
    "frame_id": ("base_link", "Frame of the trajectory header and of the scene markers."),
    "resolution": (0.1, "Step of the initial unit matrix rows [rad]."),
    "motion_check_step": (0.05, "Largest joint step [rad, inf-norm] between collision checks along a motion."),
    "margin": (SAFE_MARGIN, "Safety distance [m] kept between the robot and obstacles; above half the checker's "
                            "2 cm displacement bound per motion sample, every checked motion is collision-free in "
                            "between."),
    "epsilon": (3.0, "Starting heuristic inflation f = g + epsilon * h (>= 1)."),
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
    "bidirectional_after": (1000, "Expansions the search from the start makes alone before the search from the goal "
                                  "starts (>= 0): tasks it solves within them cost nothing extra."),
    "shortcut": (True, "Straighten the found path between its own points where the motion check allows, before "
                       "timing it (deterministic; path_points and path_cost stay the search's)."),
    "learning.enabled": (True, "Apply a learning step after plans requested with learn = true."),
    "learning.increment": (2.0, "Added to each weight of a rewarded row per learning step."),
    "learning.top_k": (0, "Rows rewarded per learning step (by contribution to the path); 0 = every used row."),
    "learning.min_share": (0.0, "Smallest share of the path's steps a row needs to be rewarded (0..1)."),
    "learning.max_weight": (10.0, "Upper limit of any weight; 0 = no limit."),
    "velocity_scaling": (0.5, "Factor (0, 1] on the joint velocity limits used for timing."),
    "acceleration_scaling": (0.5, "Factor (0, 1] on the joint acceleration limits used for timing."),
    "trajectory.max_deviation": (TrajectoryOptions().max_deviation_m,
                                 "Largest distance [m] any robot point of a blended corner strays from the checked "
                                 "path (bounded through the checker's lever arms); 0 = stop at every corner."),
    "trajectory.verify_step": (TrajectoryOptions().verify_step_rad,
                               "Largest joint step [rad, inf-norm] between states checked along the interpolated "
                               "trajectory (finer than motion_check_step); no robot point moves more than the "
                               "checker's max_displacement (2 cm) between them either."),
    "trajectory.limit_tolerance": (TrajectoryOptions().limit_tolerance,
                                   "Relative velocity/acceleration excess accepted by the check (rounding only: the "
                                   "trajectory meets its limits exactly)."),
    "trajectory.blend_retries": (TrajectoryOptions().blend_retries,
                                 "Smaller blends (a quarter of the deviation each) tried at a corner whose blend "
                                 "fails the check."),
    "trajectory.stop_at_corners": (TrajectoryOptions().stop_at_corners,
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


class PlannerNode(Node):
    """Serve ~/plan, ~/set_obstacles and ~/reset_matrix; publish ~/trajectory and ~/scene_markers."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, description) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, type=_TYPES[type(default)], read_only=True))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.params = p

        urdf = _resolve(p["urdf_file"], paths.urdf_dir(), "urdf_file") if p["urdf_file"] \
            else paths.urdf_dir() / "manutec_r2.urdf"
        if p["srdf_file"] == "none":
            srdf = None
        elif p["srdf_file"]:
            srdf = _resolve(p["srdf_file"], paths.urdf_dir(), "srdf_file")
        else:
            srdf = urdf.with_suffix(".srdf") if urdf.with_suffix(".srdf").is_file() else None
        self.robot = RobotModel.from_urdf(urdf, srdf)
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
        self._warm_guide(scene)

        rule = LearningRule(increment=p["learning.increment"],
                            top_k=p["learning.top_k"] if p["learning.top_k"] > 0 else None,
                            min_share=p["learning.min_share"],
                            max_weight=p["learning.max_weight"] if p["learning.max_weight"] > 0 else None)
        self.matrix_file = Path(os.path.expanduser(p["matrix_file"])) if p["matrix_file"] \
            else default_matrix_file(self.robot.name)
        initial = JointSpacePlanner.unit_matrix(self.robot, p["resolution"])
        self.store = MatrixStore(self.matrix_file, initial, rule, log=self._log)

        # Plans run side by side; obstacle and matrix changes get their own group so a long plan never blocks them.
        self._plan_group = ReentrantCallbackGroup()
        self._admin_group = MutuallyExclusiveCallbackGroup()
        self.trajectory_pub = self.create_publisher(
            JointTrajectory, "~/trajectory",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.marker_pub = self.create_publisher(
            MarkerArray, "~/scene_markers",
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_service(PlanPath, "~/plan", self._on_plan, callback_group=self._plan_group)
        self.create_service(SetObstacles, "~/set_obstacles", self._on_set_obstacles,
                            callback_group=self._admin_group)
        self.create_service(Trigger, "~/reset_matrix", self._on_reset_matrix, callback_group=self._admin_group)
        self._publish_markers()
        self.get_logger().info(
            f"ready: robot {self.robot.name} ({', '.join(self.names)}), scene {scene_path} "
            f"({len(scene.obstacles)} obstacles), matrix {self.matrix_file} at learning step {self.store.learned.step}")

    def _log(self, level: str, message: str) -> None:
        # rclpy refuses one call site logging at different severities: one call per level.
        logger = self.get_logger()
        if level == "error":
            logger.error(message)
        elif level == "warn":
            logger.warning(message)
        else:
            logger.info(message)

    def destroy_node(self):
        self.store.close()
        return super().destroy_node()

    @property
    def world(self) -> World:
        return self._world

    # -- ~/plan ------------------------------------------------------------------------------------------------------

    def _on_plan(self, request: PlanPath.Request, response: PlanPath.Response) -> PlanPath.Response:
        try:
            self._plan(request, response)
        except Exception as exc:  # noqa: BLE001 - the service edge: never let an exception escape
            self.get_logger().error(f"plan failed unexpectedly: {traceback.format_exc()}")
            response.error_code = R.PLANNING_FAILED
            response.message = f"internal error: {type(exc).__name__}: {exc}"
        response.learning_step = max(response.learning_step, 0)
        return response

    def _fail(self, response, code: int, message: str):
        response.error_code = code
        response.message = message
        response.learning_step = self.store.learned.step
        return response

    def _plan(self, request: PlanPath.Request, response: PlanPath.Response) -> None:
        started = time.perf_counter()
        timeout = float(request.timeout)
        if not math.isfinite(timeout) or timeout < 0:
            return self._fail(response, R.INVALID_REQUEST,
                              f"timeout must be 0 (the node's default, {self.planner_options.timeout} s) or a finite "
                              f"number of seconds > 0, got {timeout}")
        if timeout > self.params["max_timeout"]:
            return self._fail(response, R.INVALID_REQUEST,
                              f"timeout {timeout} s is above the node's max_timeout {self.params['max_timeout']} s")
        if timeout == 0:
            timeout = self.planner_options.timeout
        try:
            start = conversions.joint_vector(request.start, self.names, "start")
            goal = conversions.joint_vector(request.goal, self.names, "goal")
        except conversions.ConversionError as exc:
            return self._fail(response, R.INVALID_ROBOT_STATE, str(exc))
        for what, q, code in (("start", start, R.START_STATE_INVALID), ("goal", goal, R.GOAL_STATE_INVALID)):
            why = self.robot.limit_violation(q)
            if why:
                return self._fail(response, code, f"{what} is outside the joint limits: {why}")

        world = self.world   # one consistent scene for the whole request
        # Each request gets its own checker: Pinocchio/Coal data are not shared between threads.
        checker = world.checker.with_scene(world.scene)
        learned = self.store.learned
        planner = JointSpacePlanner(self.robot, checker, learned, self.planner_options)
        try:
            result = planner.plan(start, goal, timeout=timeout)
        except InvalidStartError as exc:
            return self._fail(response, R.START_STATE_IN_COLLISION, str(exc))
        except InvalidGoalError as exc:
            return self._fail(response, R.GOAL_IN_COLLISION, str(exc))
        except BudgetExceededError as exc:
            self._fill_stats(response, exc.stats)
            return self._fail(response, R.TIMED_OUT, f"no path found within the budget ({exc})")
        except SearchExhaustedError as exc:
            self._fill_stats(response, exc.stats)
            return self._fail(response, R.NO_PATH_FOR_MATRIX,
                              f"no path exists for this matrix and resolution {self.planner_options.joint_step} rad "
                              f"({exc})")
        except (InvalidInputError, RobotError) as exc:
            return self._fail(response, R.INVALID_REQUEST, str(exc))
        except AAStarError as exc:
            return self._fail(response, R.PLANNING_FAILED, f"{type(exc).__name__}: {exc}")

        response.expansions = int(result.expansions)
        response.reference_points = int(result.reference_points)
        response.path_points = int(result.path_points)
        response.path_cost = float(result.cost)
        response.epsilon = float(result.epsilon)
        response.matrix_used = result.matrix
        response.validity_checks = int(result.state_checks + result.motion_checks)

        searched = time.perf_counter()
        try:
            traj = time_parameterize(result.final_path, self.limits, checker, self.trajectory_options)
        except TrajectoryError as exc:
            response.planning_time = time.perf_counter() - started
            return self._fail(response, R.PLANNING_FAILED, f"path found but refused: {exc}")
        response.trajectory = conversions.trajectory_msg(
            self.names, traj.times, traj.positions, traj.velocities, self.get_clock().now().to_msg(),
            self.params["frame_id"])

        step = learned.step
        code, message = R.SUCCESS, f"planned {result.path_points} points, trajectory {traj.duration:.3f} s"
        if request.learn and self.params["learning.enabled"]:
            try:
                step = self.store.update(result).step
                message += f", learning step {step} saved to {self.matrix_file}"
            except OSError as exc:
                step = self.store.learned.step
                code = R.MATRIX_FILE_ERROR
                message += f", but the learned matrix could not be saved to {self.matrix_file}: {exc}"
        elif request.learn:
            message += " (learning is disabled: learning.enabled is false)"
        response.planning_time = time.perf_counter() - started
        response.learning_step = step
        response.error_code = code
        response.message = message
        self.trajectory_pub.publish(response.trajectory)
        self.get_logger().info(
            f"plan: {names_code(code)}, search {searched - started:.3f} s ({result.expansions} expansions, "
            f"{result.path_points} points), trajectory {time.perf_counter() - searched:.3f} s "
            f"(attempt {traj.attempts}, {len(traj.times)} points, {traj.duration:.2f} s long), step {step}")

    @staticmethod
    def _fill_stats(response, stats: dict) -> None:
        response.expansions = int(stats.get("expansions", 0))
        response.reference_points = int(stats.get("reference_points", 0))
        response.validity_checks = int(stats.get("state_checks", 0) + stats.get("motion_checks", 0))

    # -- ~/set_obstacles ---------------------------------------------------------------------------------------------

    def _on_set_obstacles(self, request: SetObstacles.Request, response: SetObstacles.Response):
        try:
            with self._world_lock:
                current = self.world
                scene = conversions.scene_from_request(request.names, request.primitives, request.poses,
                                                       current.scene if request.append else None)
                checker = current.checker.with_scene(scene)
                self._world = World(scene, checker, current.version + 1)
            self._publish_markers()
            self._warm_guide(scene)
            response.success = True
            response.message = (f"{len(scene.obstacles)} obstacles now "
                                f"({'added' if request.append else 'replaced with'} {len(request.names)})")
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
        threading.Thread(target=WorkspaceGrid.for_scene, name="aastar-guide-grid", daemon=True,
                         args=(self.robot, scene, self.planner_options.guide_options)).start()

    def _publish_markers(self) -> None:
        self.marker_pub.publish(conversions.scene_markers(self.world.scene, self.params["frame_id"],
                                                          self.get_clock().now().to_msg()))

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
    """Run the node until Ctrl-C or shutdown."""
    from .ros_env import local_ros_defaults

    local_ros_defaults()
    # A process started in the background inherits SIGINT ignored; Ctrl-C and `kill -INT` must still stop it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, RobotError, SceneError, ValueError, OSError) as exc:
        print(f"{NODE_NAME}: cannot start: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
