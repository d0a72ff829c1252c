"""`aastar demo`: start the planner node, send a task set's plan requests with learning on, print each answer.

The node runs as a child process (the `aastar_planner` console script) and is talked to through a real rclpy
client over DDS on this machine. The learned matrix file stays behind; the next run starts from it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from .. import paths

DEFAULT_TASKS = "table_train.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default=DEFAULT_TASKS,
                        help=f"task file; a bare name is looked up in config/tasks/ (default {DEFAULT_TASKS})")
    parser.add_argument("--rounds", type=int, default=2, help="times the task set is sent (default 2)")
    parser.add_argument("--timeout", type=float, default=10.0, help="planning budget per request [s] (default 10)")
    parser.add_argument("--matrix-file", default=None,
                        help="learned matrix file (default: the node's, $ROS_HOME/aastar_ros/manutec_r2_matrix.json)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the node and the client (default: $ROS_DOMAIN_ID, else 0..99 by pid)")
    parser.add_argument("--no-learn", action="store_true", help="plan without learning")
    parser.add_argument("--moves", type=int, default=4,
                        help="then move the robot to this many task goals in turn through move_action (MoveIt's "
                             "interface) and the mock controller, each plan from where the robot stands (default 4; "
                             "0 = none)")
    parser.add_argument("--pick-place", action="store_true",
                        help="instead: pick-and-place cycles in the two-bin workcell, driven through pymoveit2 "
                             "(node/pick_place.py)")
    from .pick_place import add_arguments as pick_place_arguments

    pick_place_arguments(parser)


def _task_file(value: str) -> Path:
    path = Path(value)
    if path.is_file():
        return path.resolve()
    bundled = paths.config_dir() / "tasks" / value
    if bundled.is_file():
        return bundled
    raise FileNotFoundError(f"task file {value!r} not found (also looked in {paths.config_dir() / 'tasks'})")


def _node_command() -> list[str]:
    """Return the command that starts the node: the console script next to this Python, else the module."""
    script = Path(sys.executable).with_name("aastar_planner")
    if script.is_file():
        return [str(script)]
    found = shutil.which("aastar_planner")
    if found:
        return [found]
    return [sys.executable, "-m", "aastar_ros.node.planner_node"]


def _child_env(domain_id: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


class NodeProcess:
    """The planner node as a child process; stopped with SIGINT (a clean shutdown), killed if it hangs."""

    def __init__(self, ros_args: list[str], domain_id: int, log_path: Path, command: list[str] | None = None):
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self.log_path = log_path
        self._log = open(log_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen((command or _node_command()) + ["--ros-args", *ros_args],
                                     env=_child_env(domain_id), stdout=self._log, stderr=subprocess.STDOUT)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def tail(self, lines: int = 20) -> str:
        self._log.flush()
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


def code_names() -> dict[int, str]:
    """Return error code value -> constant name of PlanPath.Response."""
    from aastar_interfaces.srv import PlanPath

    return {getattr(PlanPath.Response, n): n for n in dir(PlanPath.Response)
            if n.isupper() and isinstance(getattr(PlanPath.Response, n), int)}


def run(args: argparse.Namespace) -> int:
    if getattr(args, "pick_place", False):
        from .pick_place import run as pick_place

        return pick_place(args)
    from .ros_env import domain_id_from_env, local_ros_defaults

    local_ros_defaults()
    domain_id = args.domain_id
    if domain_id is None:
        domain_id = domain_id_from_env()
    try:
        task_path = _task_file(args.tasks)
        from ..robot.tasks import load_tasks

        tasks = load_tasks(task_path)
    except (FileNotFoundError, ValueError) as exc:
        print(f"aastar demo: {exc}", file=sys.stderr)
        return 2
    if args.rounds < 1:
        print("aastar demo: --rounds must be >= 1", file=sys.stderr)
        return 2
    from ..pipeline.matrix_store import default_matrix_file

    matrix_file = Path(args.matrix_file).resolve() if args.matrix_file else default_matrix_file("manutec_r2")
    ros_args = ["--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                "-p", f"scene_file:={tasks.scene_path}", "-p", f"matrix_file:={matrix_file}",
                "-p", f"timeout:={float(args.timeout)}"]
    log_path = Path(os.environ["ROS_LOG_DIR"]) / f"aastar_planner_demo_{os.getpid()}.log"
    print(f"aastar demo: node on ROS_DOMAIN_ID {domain_id} (discovery {os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}), "
          f"scene {tasks.scene_path.name}, tasks {task_path.name} x {args.rounds}, matrix {matrix_file}")

    from aastar_interfaces.srv import PlanPath

    from .client import call, connect, spinning_node
    from .conversions import joint_state

    names = code_names()
    controller = None
    if args.moves > 0:
        start = ",".join(f"{float(v):g}" for v in next(iter(tasks)).start)
        controller = NodeProcess(["-p", f"initial_positions:=[{start}]"], domain_id,
                                 log_path.with_name(f"mock_controller_demo_{os.getpid()}.log"),
                                 command=[*_aastar_command(), "mock-controller"])
    node_proc = NodeProcess(ros_args, domain_id, log_path)
    answered = sent = 0
    moved = True
    try:
        with spinning_node("aastar_demo_client", domain_id) as client_node:
            client = client_node.create_client(PlanPath, "/aastar_planner/plan")
            try:   # a probe, not wait_for_service alone: see client.py
                connect(client, 60.0, lambda: None if node_proc.alive() else f"the node exited (code "
                                                                            f"{node_proc.proc.returncode})")
            except (RuntimeError, TimeoutError) as exc:
                print(f"aastar demo: {exc}:\n{node_proc.tail()}", file=sys.stderr)
                return 1
            joints = [f"joint_{i}" for i in range(1, 7)]
            print(f"{'#':>3}  {'task':<18} {'result':<26} {'time [s]':>8} {'expansions':>10} {'#P_opt':>6} "
                  f"{'step':>5} {'traj [s]':>8}")
            for rnd in range(args.rounds):
                for task in tasks:
                    request = PlanPath.Request(start=joint_state(joints, task.start),
                                               goal=joint_state(joints, task.goal),
                                               learn=not args.no_learn, timeout=float(args.timeout))
                    sent += 1
                    response = call(client, request, args.timeout + 30.0)
                    if response is None:
                        print(f"{sent:>3}  {task.name:<18} no answer within {args.timeout + 30.0:.0f} s")
                        continue
                    answered += 1
                    points = response.trajectory.points
                    last = points[-1].time_from_start if points else None
                    duration = last.sec + last.nanosec * 1e-9 if last is not None else 0.0
                    print(f"{sent:>3}  {task.name:<18} {names.get(response.error_code, response.error_code):<26} "
                          f"{response.planning_time:8.3f} {response.expansions:10d} {response.path_points:6d} "
                          f"{response.learning_step:5d} {duration:8.2f}", flush=True)
                    if response.error_code != PlanPath.Response.SUCCESS:
                        print(f"     {response.message}")
            if controller is not None:
                moved = _wait_for_joint_states(client, joints, next(iter(tasks)).start) and \
                    _moves(client_node, tasks, args.moves, args.timeout)
    finally:
        code = node_proc.stop()
        if controller is not None:
            controller.stop()
    print(f"aastar demo: {answered}/{sent} requests answered; node exited with code {code}; "
          f"learned matrix file: {matrix_file}")
    return 0 if answered == sent and code == 0 and moved else 1


def _wait_for_joint_states(client, joints, q, timeout: float = 30.0) -> bool:
    """Wait until the node has the mock controller's joint states: a plan without a start is not ROBOT_STATE_STALE.

    DDS discovery between the two processes can take a few seconds on a loaded machine.
    """
    import time

    from aastar_interfaces.srv import PlanPath

    from .client import call
    from .conversions import joint_state

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        response = call(client, PlanPath.Request(goal=joint_state(joints, q), timeout=5.0), 30.0)
        if response is not None and response.error_code != PlanPath.Response.ROBOT_STATE_STALE:
            return True
        time.sleep(0.2)
    print(f"aastar demo: the node had no joint state of the mock controller after {timeout:.0f} s", file=sys.stderr)
    return False


def _aastar_command() -> list[str]:
    script = Path(sys.executable).with_name("aastar")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "aastar_ros.cli"]


def _moves(client_node, tasks, count: int, timeout: float) -> bool:
    """Move the robot to `count` task goals in turn through move_action, each planned from where it stands."""
    import threading
    import time

    from moveit_msgs.action import MoveGroup
    from moveit_msgs.msg import Constraints, JointConstraint, MoveItErrorCodes

    from .client import action_client

    client = action_client(client_node, MoveGroup, "/move_action")   # rclpy's own may lose a response
    if not client.wait_for_server(timeout_sec=30.0):
        print("aastar demo: no move_action server (is moveit.enabled false?)", file=sys.stderr)
        return False
    codes = {getattr(MoveItErrorCodes, n): n for n in dir(MoveItErrorCodes)
             if n.isupper() and isinstance(getattr(MoveItErrorCodes, n), int)}
    print(f"\nmove_action through the mock controller: plan from where the robot stands, execute, plan again")
    print(f"{'#':>3}  {'goal of task':<18} {'result':<20} {'plan [s]':>8} {'motion [s]':>10}")
    ok = True
    goals = [t for t in tasks][:count]
    for k, task in enumerate(goals):
        goal = MoveGroup.Goal()
        goal.request.group_name = "manipulator"
        goal.request.allowed_planning_time = float(timeout)
        goal.request.goal_constraints.append(Constraints(joint_constraints=[
            JointConstraint(joint_name=f"joint_{i + 1}", position=float(v), tolerance_above=1e-3,
                            tolerance_below=1e-3, weight=1.0) for i, v in enumerate(task.goal)]))
        done = threading.Event()
        holder = {}
        started = time.monotonic()

        def on_goal(future, holder=holder, done=done):
            handle = future.result()
            if not handle.accepted:
                done.set()
                return
            handle.get_result_async().add_done_callback(lambda f: (holder.update(result=f.result().result),
                                                                   done.set()))

        client.send_goal_async(goal).add_done_callback(on_goal)
        if not done.wait(timeout + 120.0) or "result" not in holder:
            print(f"{k + 1:>3}  {task.name:<18} no result")
            ok = False
            continue
        result = holder["result"]
        motion = time.monotonic() - started - result.planning_time
        name = codes.get(result.error_code.val, str(result.error_code.val))
        print(f"{k + 1:>3}  {task.name:<18} {name:<20} {result.planning_time:8.3f} {motion:10.2f}", flush=True)
        if result.error_code.val != MoveItErrorCodes.SUCCESS:
            print(f"     {result.error_code.message}")
            ok = False
    client.destroy()
    return ok
