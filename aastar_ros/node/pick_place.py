"""`aastar demo --pick-place`: pick-and-place cycles in the two-bin workcell, as a pymoveit2 user would drive them.

The planner node runs as move_group and the mock controller as the robot (two child processes, DDS on this
machine); this process is the user: pymoveit2 5.0.0, unchanged. A cycle takes a part from bin A to bin B:

    approach   straight down onto the part (compute_cartesian_path)
    grasp      attach the part to the tool (AttachedCollisionObject ADD: the world object moves onto the link)
    lift       straight up
    transfer   planned with the part attached, kept upright (an orientation path constraint), over the divider
    place      straight down into bin B
    release    detach (REMOVE: the part stays in bin B where the tool put it)
    retreat    straight up
    back       planned, empty gripper, to above bin A

Each move is plan() then execute(); planning time is the plan's round trip as the user sees it, motion time the
trajectory's duration. Before each cycle the part left in bin B is taken away and a new one put into bin A (the
cell's conveyor), so every cycle asks the same. The roadmap starts empty: the table shows how much faster later
cycles plan.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import paths

SCENE = "two_bins.yaml"
TOOL = "load_point"
JOINTS = [f"joint_{i}" for i in range(1, 7)]
#: The part: a box standing upright in the middle of a bin, on the bin's 15 mm grate (not modelled: it lies within
#: the planner's margin, and a part resting on it would always be in contact).
PART_SIZE = (0.05, 0.05, 0.10)
PART_BOTTOM = 0.415                      # m, above the table top at 0.40
BIN_A, BIN_B = (0.7, -0.4), (0.7, 0.4)   # m, bin centres (x, y)
#: The tool holds the part 40 mm out along its z axis (link_6's box ends 25 mm past the tool frame).
GRIP_GAP = 0.04
GRASP_Z = PART_BOTTOM + PART_SIZE[2] + GRIP_GAP
LIFT = 0.25                              # m, the straight moves' length
STEPS = ("approach", "grasp", "lift", "transfer", "place", "release", "retreat", "back")
#: Seed of the tool-down configuration above bin A (the mock controller starts there).
SEED_A = (-0.52, 0.19, 1.16, 0.0, 1.79, 2.62)
#: Keep the part upright while carried: the tool's x and y axes within 0.3 rad, free about the tool's z axis.
UPRIGHT_TOLERANCE = (0.3, 0.3, 3.2)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cycles", type=int, default=5, help="pick-and-place cycles (default 5)")
    parser.add_argument("--max-step", type=float, default=0.005,
                        help="compute_cartesian_path max_step [m] of the straight moves (default 0.005)")
    parser.add_argument("--no-upright", action="store_true",
                        help="transfer without the orientation path constraint")


@dataclass
class Cell:
    """The cell's tool poses (base frame) and the configuration the robot starts in."""

    above_a: pin.SE3
    at_a: pin.SE3
    above_b: pin.SE3
    at_b: pin.SE3
    start: np.ndarray


def cell_poses() -> Cell:
    """Return the cell's tool poses: pointing down above and at the part in bin A, and the same in bin B.

    Bin B's orientation is the mirror configuration's (joint 1 negated), so the wrist need not turn half a turn.
    """
    from ..robot.ik import IKOptions, IKSolver
    from ..robot.model import RobotModel

    robot = RobotModel.manutec_r2()
    down = np.diag([1.0, -1.0, -1.0])
    solver = IKSolver(robot, TOOL)
    above = pin.SE3(down, np.array([BIN_A[0], BIN_A[1], GRASP_Z + LIFT]))
    result = solver.solve(above, [("seed", SEED_A)], IKOptions(position_tolerance=1e-5, orientation_tolerance=1e-5))
    if not result.solutions:
        raise RuntimeError(f"no configuration reaches the pose above bin A: {result.describe_failure(IKOptions())}")
    start = result.solutions[0].q
    mirror = start * np.array([-1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    rotation_b = robot.frame_placement(mirror, TOOL).rotation

    def at(xy, z, rotation):
        return pin.SE3(rotation, np.array([xy[0], xy[1], z]))

    return Cell(above, at(BIN_A, GRASP_Z, down), at(BIN_B, GRASP_Z + LIFT, rotation_b),
                at(BIN_B, GRASP_Z, rotation_b), start)


def _quat(rotation) -> tuple[float, float, float, float]:
    q = pin.Quaternion(rotation)
    q.normalize()
    return (float(q.x), float(q.y), float(q.z), float(q.w))


def _position(pose: pin.SE3) -> tuple[float, float, float]:
    return tuple(float(v) for v in pose.translation)


@dataclass
class StepResult:
    name: str
    ok: bool = False
    planning: float = 0.0    # s, the plan's round trip (or the scene change's, for grasp and release)
    motion: float = 0.0      # s, the executed trajectory's duration
    how: str = ""            # "cartesian", "planned" or "scene"
    message: str = ""
    tilt: float | None = None   # rad, largest angle of the tool's z axis from straight down over the trajectory

    @property
    def scene_step(self) -> bool:
        return self.how == "scene"


@dataclass
class CycleResult:
    steps: list[StepResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return len(self.steps) == len(STEPS) and all(s.ok for s in self.steps)

    @property
    def planning(self) -> float:
        """Seconds of planning: the moves' plan round trips (grasp and release are scene changes)."""
        return sum(s.planning for s in self.steps if not s.scene_step)

    @property
    def scene(self) -> float:
        return sum(s.planning for s in self.steps if s.scene_step)

    def step_ratio(self, first: "CycleResult") -> float | None:
        """Return the median over the moves of this cycle's plan round trip over the same move's in `first` (None
        when no move of both has a time): one move slowed by a load peak in either cycle moves it little, where
        it moves the ratio of the totals by its whole delay."""
        before = {s.name: s.planning for s in first.steps if not s.scene_step and s.planning > 0}
        ratios = [s.planning / before[s.name] for s in self.steps if not s.scene_step and s.name in before]
        return float(np.median(ratios)) if ratios else None

    @property
    def motion(self) -> float:
        return sum(s.motion for s in self.steps)


@functools.lru_cache(maxsize=1)
def moveit2_class():
    """Return pymoveit2's MoveIt2 with its action clients (execute_trajectory, move_action) built by
    node/client.py's action_client, the rest of it unchanged.

    rclpy 7.1.6's ActionClient drops a goal response that an executor thread takes before the goal request's
    sequence number is recorded (ros2/rclpy#1123): the node executed the move, but pymoveit2 never heard that it
    was accepted, and wait_until_executed waited out its timeout. The QoS are pymoveit2 5.0.0's own.
    """
    import pymoveit2
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

    from .client import action_client

    factory = "_MoveIt2__create_action_client"
    if not callable(getattr(pymoveit2.MoveIt2, factory, None)):
        raise RuntimeError("this pymoveit2 builds its action clients in another way than 5.0.0 (no "
                           "MoveIt2.__create_action_client): node/pick_place.py cannot give it race-free clients")

    def qos(reliability, depth: int) -> QoSProfile:
        return QoSProfile(durability=QoSDurabilityPolicy.VOLATILE, reliability=reliability,
                          history=QoSHistoryPolicy.KEEP_LAST, depth=depth)

    reliable, best_effort = QoSReliabilityPolicy.RELIABLE, QoSReliabilityPolicy.BEST_EFFORT

    class MoveIt2(pymoveit2.MoveIt2):
        def _MoveIt2__create_action_client(self, action_type, action_name):
            return action_client(self._node, action_type, action_name, goal_service_qos_profile=qos(reliable, 1),
                                 result_service_qos_profile=qos(reliable, 5),
                                 cancel_service_qos_profile=qos(reliable, 5),
                                 feedback_sub_qos_profile=qos(best_effort, 1),
                                 status_sub_qos_profile=qos(best_effort, 1), callback_group=self._callback_group)

    return MoveIt2


class PickPlace:
    """The user's side: a pymoveit2 MoveIt2 on a node of its own, driving the cycles."""

    def __init__(self, node, cell: Cell, max_step: float, upright: bool, timeout: float):
        from rclpy.callback_groups import ReentrantCallbackGroup

        self.node, self.cell, self.max_step, self.upright, self.timeout = node, cell, max_step, upright, timeout
        self.moveit2 = moveit2_class()(node=node, joint_names=JOINTS, base_link_name="base_link",
                                       end_effector_name=TOOL, group_name="manipulator",
                                       callback_group=ReentrantCallbackGroup())
        self.moveit2.allowed_planning_time = float(timeout)   # the plans' budget (pymoveit2's default is 0.5 s)
        from ..robot.model import RobotModel

        self.robot = RobotModel.manutec_r2()
        self.cartesian = self._cartesian_available()

    def _cartesian_available(self) -> bool:
        from moveit_msgs.srv import GetCartesianPath

        client = self.node.create_client(GetCartesianPath, "compute_cartesian_path")
        try:
            return client.wait_for_service(timeout_sec=10.0)
        finally:
            self.node.destroy_client(client)

    # -- the scene ---------------------------------------------------------------------------------------------------

    def scene(self):
        """Return the node's planning scene (get_planning_scene), or None."""
        if not self.moveit2.update_planning_scene(timeout_sec=5.0):
            return None
        return self.moveit2.planning_scene

    def wait_scene(self, predicate, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            scene = self.scene()
            if scene is not None and predicate(scene):
                return True
            time.sleep(0.05)
        return False

    @staticmethod
    def world_ids(scene) -> set[str]:
        return {o.id for o in scene.world.collision_objects}

    @staticmethod
    def attached_ids(scene) -> set[str]:
        return {a.object.id for a in scene.robot_state.attached_collision_objects}

    def new_part(self) -> bool:
        """Take away a part left in bin B and put a new one into bin A (not timed: the cell's conveyor)."""
        scene = self.scene()
        if scene is None:
            return False
        if "part" in self.world_ids(scene):
            self.moveit2.remove_collision_object("part")
            if not self.wait_scene(lambda s: "part" not in self.world_ids(s)):
                return False
        position = (BIN_A[0], BIN_A[1], PART_BOTTOM + PART_SIZE[2] / 2)
        self.moveit2.add_collision_box(id="part", size=PART_SIZE, position=position, quat_xyzw=(0.0, 0.0, 0.0, 1.0),
                                       frame_id="base_link")
        return self.wait_scene(lambda s: "part" in self.world_ids(s))

    # -- the steps ---------------------------------------------------------------------------------------------------

    def move(self, name: str, pose: pin.SE3, straight: bool, constrained: bool = False) -> StepResult:
        """Plan a move of the tool to `pose` (straight: compute_cartesian_path), then execute it."""
        step = StepResult(name, how="cartesian" if straight and self.cartesian else "planned")
        moveit2 = self.moveit2
        if constrained:
            moveit2.set_path_orientation_constraint(quat_xyzw=_quat(pose.rotation), frame_id="base_link",
                                                    target_link=TOOL, tolerance=UPRIGHT_TOLERANCE,
                                                    parameterization=1)
            step.how += ", upright"
        began = time.perf_counter()
        trajectory = moveit2.plan(position=_position(pose), quat_xyzw=_quat(pose.rotation), frame_id="base_link",
                                  target_link=TOOL, tolerance_position=1e-3, tolerance_orientation=1e-2,
                                  cartesian=straight and self.cartesian, cartesian_max_step=self.max_step,
                                  cartesian_fraction_threshold=0.999, timeout_sec=self.timeout + 30.0)
        step.planning = time.perf_counter() - began
        if constrained:
            moveit2.clear_path_constraints()
        if trajectory is None or not trajectory.points:
            step.message = "no plan"
            return step
        last = trajectory.points[-1].time_from_start
        step.motion = last.sec + last.nanosec * 1e-9
        step.tilt = self.tilt(trajectory)
        if not moveit2.execute(trajectory) or not moveit2.wait_until_executed(timeout_sec=step.motion + 30.0):
            code = moveit2.get_last_execution_error_code()
            step.message = f"execution failed ({code.val if code is not None else 'no code'})"
            return step
        step.ok = True
        return step

    def tilt(self, trajectory) -> float:
        """Return the largest angle [rad] of the tool's z axis from straight down at the trajectory's points."""
        names = list(trajectory.joint_names)
        order = [names.index(j) for j in JOINTS]
        worst = 0.0
        for point in trajectory.points:
            q = np.array([point.positions[i] for i in order])
            z = self.robot.frame_placement(q, TOOL).rotation[:, 2]
            worst = max(worst, float(np.arccos(np.clip(-z[2], -1.0, 1.0))))
        return worst

    def grasp(self) -> StepResult:
        step = StepResult("grasp", how="scene")
        began = time.perf_counter()
        self.moveit2.attach_collision_object(id="part", link_name=TOOL, touch_links=["link_6"])
        step.ok = self.wait_scene(lambda s: "part" in self.attached_ids(s) and "part" not in self.world_ids(s))
        step.planning = time.perf_counter() - began
        step.message = "" if step.ok else "the part was not attached"
        return step

    def release(self) -> StepResult:
        step = StepResult("release", how="scene")
        began = time.perf_counter()
        self.moveit2.detach_collision_object("part")
        step.ok = self.wait_scene(lambda s: "part" not in self.attached_ids(s) and "part" in self.world_ids(s))
        step.planning = time.perf_counter() - began
        step.message = "" if step.ok else "the part was not released"
        return step

    def cycle(self) -> CycleResult:
        out = CycleResult()
        c = self.cell
        plan = [lambda: self.move("approach", c.at_a, straight=True),
                self.grasp,
                lambda: self.move("lift", c.above_a, straight=True),
                lambda: self.move("transfer", c.above_b, straight=False, constrained=self.upright),
                lambda: self.move("place", c.at_b, straight=True),
                self.release,
                lambda: self.move("retreat", c.above_b, straight=True),
                lambda: self.move("back", c.above_a, straight=False)]
        for step in plan:
            result = step()
            out.steps.append(result)
            if not result.ok:
                break
        return out


def print_cycle(k: int, cycle: CycleResult, first: CycleResult | None, out=sys.stdout) -> None:
    print(f"\ncycle {k}: {'done' if cycle.ok else 'FAILED'}", file=out)
    print(f"  {'step':<9} {'how':<18} {'plan [ms]':>10} {'scene [ms]':>10} {'motion [s]':>10} {'tilt [deg]':>10}",
          file=out)
    for s in cycle.steps:
        plan, scene = ("", f"{s.planning * 1e3:10.1f}") if s.scene_step else (f"{s.planning * 1e3:10.1f}", "")
        tilt = "" if s.tilt is None else f"{np.degrees(s.tilt):10.1f}"
        print(f"  {s.name:<9} {s.how:<18} {plan:>10} {scene:>10} {s.motion:10.2f} {tilt:>10}"
              + (f"   {s.message}" if s.message else ""), file=out)
    ratio = ""
    if first is not None and first.planning > 0:
        steps = cycle.step_ratio(first)
        ratio = (f"   ratio to cycle 1: planning {cycle.planning / first.planning:.2f}x"
                 + (f" (median of the moves' ratios {steps:.2f}x)" if steps is not None else "")
                 + (f", motion {cycle.motion / first.motion:.2f}x" if first.motion > 0 else ""))
    print(f"  {'total':<9} {'':<18} {cycle.planning * 1e3:10.1f} {cycle.scene * 1e3:10.1f} {cycle.motion:10.2f}"
          f"{ratio}", file=out, flush=True)


def print_summary(cycles: list[CycleResult], out=sys.stdout) -> None:
    print("\nper cycle: planning time (the six moves' plan round trips), motion time, ratios to cycle 1 (plan "
          "ratio: of the totals; step ratio: the median of the moves' own ratios)", file=out)
    print(f"  {'cycle':>5} {'plan [ms]':>10} {'motion [s]':>10} {'plan ratio':>10} {'step ratio':>10} "
          f"{'motion ratio':>12}", file=out)
    first = cycles[0]
    for k, c in enumerate(cycles, 1):
        steps = c.step_ratio(first)
        print(f"  {k:>5} {c.planning * 1e3:10.1f} {c.motion:10.2f} {c.planning / first.planning:10.2f} "
              f"{'' if steps is None else f'{steps:.2f}':>10} "
              f"{c.motion / first.motion if first.motion else 0.0:12.2f}" + ("" if c.ok else "  FAILED"),
              file=out, flush=True)


def run(args: argparse.Namespace) -> int:
    """Start the node and the mock controller, run the cycles, print the tables; 0 when every cycle succeeded."""
    from .demo import NodeProcess, _aastar_command
    from .ros_env import domain_id_from_env, local_ros_defaults

    local_ros_defaults()
    domain_id = args.domain_id if args.domain_id is not None else domain_id_from_env()
    if args.cycles < 1:
        print("aastar demo --pick-place: --cycles must be >= 1", file=sys.stderr)
        return 2
    cell = cell_poses()
    folder = Path(tempfile.mkdtemp(prefix="aastar_pick_place_"))
    matrix_file = Path(args.matrix_file).resolve() if args.matrix_file else folder / "matrix.json"
    scene = paths.config_dir() / "scenes" / SCENE
    ros_args = ["-r", "__node:=move_group", "--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                "-p", f"scene_file:={scene}", "-p", f"matrix_file:={matrix_file}",
                "-p", f"roadmap.file:={folder / 'roadmap.sqlite'}", "-p", f"timeout:={float(args.timeout)}"]
    log_dir = Path(os.environ["ROS_LOG_DIR"])
    print(f"aastar demo --pick-place: node as move_group on ROS_DOMAIN_ID {domain_id} (discovery "
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}), scene {SCENE}, {args.cycles} cycles, an empty roadmap "
          f"in {folder}")
    start = ",".join(f"{float(v):.9g}" for v in cell.start)
    controller = NodeProcess(["-p", f"initial_positions:=[{start}]"], domain_id,
                             log_dir / f"mock_controller_pick_place_{os.getpid()}.log",
                             command=[*_aastar_command(), "mock-controller"])
    node_proc = NodeProcess(ros_args, domain_id, log_dir / f"aastar_planner_pick_place_{os.getpid()}.log")
    cycles: list[CycleResult] = []
    try:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain_id)
        user = rclpy.create_node("pick_place_user", context=context)
        executor = MultiThreadedExecutor(num_threads=4, context=context)
        executor.add_node(user)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        demo = None
        try:
            ready = _wait_ready(user, node_proc)
            if ready is not None:
                print(f"aastar demo --pick-place: {ready}:\n{node_proc.tail()}", file=sys.stderr)
                return 1
            demo = PickPlace(user, cell, args.max_step, not args.no_upright, float(args.timeout))
            if not demo.cartesian:
                print("aastar demo --pick-place: no compute_cartesian_path: the straight moves are planned moves")
            if not _wait_robot(demo, cell.start):
                print("aastar demo --pick-place: the node has no joint state of the mock controller", file=sys.stderr)
                return 1
            for k in range(1, args.cycles + 1):
                if not demo.new_part():
                    print(f"aastar demo --pick-place: cycle {k}: the part could not be put into bin A",
                          file=sys.stderr)
                    break
                cycle = demo.cycle()
                cycles.append(cycle)
                print_cycle(k, cycle, cycles[0] if k > 1 else None)
                if not cycle.ok:
                    break
        finally:
            executor.shutdown()
            spinner.join(timeout=5.0)
            # pymoveit2's entities go after the spin has stopped: destroyed under a spinning executor, its wait set
            # met a destroyed handle (InvalidHandle in the spin thread).
            if demo is not None:
                demo.moveit2.destroy()
            user.destroy_node()
            rclpy.try_shutdown(context=context)
    finally:
        code = node_proc.stop()
        controller.stop()
    if cycles:
        print_summary(cycles)
    ok = len(cycles) == args.cycles and all(c.ok for c in cycles)
    print(f"aastar demo --pick-place: {sum(c.ok for c in cycles)}/{args.cycles} cycles done; node exited with code "
          f"{code}; node log {node_proc.log_path}")
    return 0 if ok and code == 0 else 1


def _wait_ready(user, node_proc, timeout: float = 90.0) -> str | None:
    """Wait for the node's move_group interfaces; return why not, or None."""
    from moveit_msgs.srv import GetMotionPlan

    client = user.create_client(GetMotionPlan, "plan_kinematic_path")
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end:
            if not node_proc.alive():
                return f"the node exited (code {node_proc.proc.returncode})"
            if client.wait_for_service(timeout_sec=0.5):
                return None
        return f"no plan_kinematic_path after {timeout:.0f} s"
    finally:
        user.destroy_client(client)


def _wait_robot(demo: PickPlace, q, timeout: float = 60.0) -> bool:
    """Wait until pymoveit2 and the node both have the mock controller's joint states (discovery can lag)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        scene = demo.scene() if demo.moveit2.joint_state is not None else None
        if scene is not None and len(scene.robot_state.joint_state.position) == len(JOINTS) and \
                np.allclose(scene.robot_state.joint_state.position, q, atol=1e-3):
            return True
        time.sleep(0.2)
    return False
