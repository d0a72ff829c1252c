"""`aastar soak`: the planner node under bounded load, and killed with SIGKILL while it learns.

Load phase: the node runs as a child process (the `aastar_planner` console script) with learning on and a matrix
file in a work folder. Several clients, each its own rclpy node, send a seeded mix of valid and invalid requests;
every request must be answered within its timeout plus a margin, with the error code its input calls for. At the
end the matrix file must hold exactly one learning step per acknowledged learn request.

Kill phase: the node is started, sent learn requests one at a time, and killed with SIGKILL at a random moment,
again and again. After every kill the matrix file must load, agree with its own history, and hold the last
acknowledged step or the one that was in flight; the next node must continue from it.

Prints Markdown tables; exits 1 when a request went unanswered or got an unexpected code, a learning step was
lost or applied twice, the matrix file was unusable after a kill, or the node died.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import paths
from ..node.client import JOINTS, call, connect

DEFAULT_TASKS = "table.yaml"


# -- the node as a child process ---------------------------------------------------------------------------------


def node_command() -> list[str]:
    """Return the command that starts the node: the console script next to this Python, else the module."""
    script = Path(sys.executable).with_name("aastar_planner")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "aastar_ros.node.planner_node"]


def rss_kib(pid: int) -> int | None:
    """Return the resident set size [KiB] of process `pid` from /proc, or None when it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class NodeChild:
    """One aastar_planner process on `domain_id`; stdout and stderr go to `log_path`."""

    def __init__(self, domain_id: int, log_path: Path, matrix_file: Path, scene: str, timeout_s: float,
                 extra: tuple[str, ...] = ()):
        env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
        env["ROS_DOMAIN_ID"] = str(domain_id)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env["PYTHONFAULTHANDLER"] = "1"   # SIGABRT then dumps every thread's stack into the log
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "w", encoding="utf-8")
        args = node_command() + ["--ros-args", "--params-file", str(paths.config_dir() / "aastar_planner.yaml"),
                                 "-p", f"scene_file:={scene}", "-p", f"matrix_file:={matrix_file}",
                                 "-p", f"timeout:={float(timeout_s)}", *extra]
        self.started = time.monotonic()
        # A shell's background job inherits SIGINT ignored, and so would the node: stop() relies on SIGINT.
        self.proc = subprocess.Popen(args, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     preexec_fn=_default_sigint)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL: no handler runs, no file is closed cleanly."""
        if self.alive():
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()
        self._log.close()

    def stop(self, timeout_s: float = 15.0) -> int:
        """SIGINT (a clean shutdown); if it hangs, SIGABRT (a stack dump in the log), then SIGKILL.

        Return the exit code (negative: the signal that ended it).
        """
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.send_signal(signal.SIGABRT)
                try:
                    self.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")


# -- clients -----------------------------------------------------------------------------------------------------


_SERIAL = itertools.count()


class Clients:
    """A context on `domain_id` with `count` client nodes (one PlanPath client each), spun in a thread."""

    def __init__(self, domain_id: int, count: int, service: str = "/aastar_planner/plan"):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        from aastar_interfaces.srv import PlanPath

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = MultiThreadedExecutor(num_threads=max(2, count), context=self.context)
        serial = next(_SERIAL)
        self.nodes = [rclpy.create_node(f"aastar_soak_client_{os.getpid()}_{serial}_{i}", context=self.context)
                      for i in range(count)]
        self.clients = [node.create_client(PlanPath, service) for node in self.nodes]
        for node in self.nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def connect(self, node: NodeChild | None, timeout_s: float = 60.0) -> float:
        """Wait until every client got an answer to a harmless probe; return the seconds waited (client.connect)."""
        def alive():
            if node is None or node.alive():
                return None
            return f"the node exited with code {node.proc.returncode}:\n{node.output()[-3000:]}"

        t0 = time.monotonic()
        for client in self.clients:
            try:
                connect(client, max(0.0, timeout_s - (time.monotonic() - t0)), alive)
            except TimeoutError:
                raise RuntimeError(f"no answer from the node within {timeout_s:.0f} s") from None
        return time.monotonic() - t0

    def servers(self, settle_s: float = 1.5) -> int:
        """Return how many servers of the plan service are on the domain (after `settle_s` of discovery)."""
        time.sleep(settle_s)
        return self.nodes[0].count_services(self.clients[0].srv_name)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# -- requests ----------------------------------------------------------------------------------------------------


def joint_state(names, positions):
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    return msg


def plan_request(start, goal, learn: bool, timeout_s: float, start_names=JOINTS, goal_names=JOINTS):
    from aastar_interfaces.srv import PlanPath

    return PlanPath.Request(start=joint_state(start_names, start), goal=joint_state(goal_names, goal),
                            learn=bool(learn), timeout=float(timeout_s))


def code_names() -> dict[int, str]:
    """Return error code value -> constant name of PlanPath.Response."""
    from aastar_interfaces.srv import PlanPath

    r = PlanPath.Response
    return {getattr(r, n): n for n in dir(r) if n.isupper() and isinstance(getattr(r, n), int)}


@dataclass(frozen=True)
class Case:
    """One request of the mix, with the codes its input allows and the client's deadline [s]."""

    kind: str
    request: object
    allowed: frozenset
    deadline_s: float
    valid: bool


class RequestMix:
    """Seeded valid and invalid requests for one scene.

    Args:
        tasks: (start, goal) pairs that are collision-free in the scene.
        collision: a configuration inside the limits that collides in the scene.
        lower, upper: joint limits [rad].
        timeout_s: planning budget of valid requests [s].
        invalid_share: fraction of invalid requests (0..1).
        learn_share: fraction of valid requests sent with learn = true.
        margin_s: answer deadline beyond the request's timeout [s].

    A valid request may end in PLANNING_FAILED: the path was found but no trajectory passed the dense check,
    a defined answer (the node refuses rather than sends); the tables count it.
    """

    def __init__(self, tasks, collision, lower, upper, timeout_s: float, invalid_share: float = 0.4,
                 learn_share: float = 0.7, margin_s: float = 20.0):
        from aastar_interfaces.srv import PlanPath

        self.r = PlanPath.Response
        self.tasks = [(tuple(s), tuple(g)) for s, g in tasks]
        self.collision = tuple(collision)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.timeout_s, self.invalid_share, self.learn_share = timeout_s, invalid_share, learn_share
        self.margin_s = margin_s

    def case(self, rng: random.Random) -> Case:
        r = self.r
        start, goal = rng.choice(self.tasks)
        if rng.random() >= self.invalid_share:
            learn = rng.random() < self.learn_share
            if rng.random() < 0.5:
                start, goal = goal, start
            return Case("valid_learn" if learn else "valid", plan_request(start, goal, learn, self.timeout_s),
                        frozenset({r.SUCCESS, r.TIMED_OUT, r.NO_PATH_FOR_MATRIX, r.PLANNING_FAILED}),
                        self.timeout_s + self.margin_s, True)
        j = rng.randrange(len(JOINTS))
        kind = rng.choice(["nan", "inf", "missing_joint", "duplicate_joint", "length_mismatch", "start_above_limit",
                           "goal_below_limit", "negative_timeout", "nan_timeout", "start_in_collision",
                           "goal_in_collision", "same_start_goal", "tiny_timeout", "empty", "extra_joints"])
        t, m = self.timeout_s, self.margin_s
        bad_state = frozenset({r.INVALID_ROBOT_STATE})
        if kind in ("nan", "inf"):
            q = list(start)
            q[j] = math.nan if kind == "nan" else rng.choice([math.inf, -math.inf])
            return Case(kind, plan_request(q, goal, True, t), bad_state, m, False)
        if kind == "missing_joint":
            names = [n for i, n in enumerate(JOINTS) if i != j]
            q = [v for i, v in enumerate(goal) if i != j]
            return Case(kind, plan_request(start, q, True, t, goal_names=names), bad_state, m, False)
        if kind == "duplicate_joint":
            names = list(JOINTS) + [JOINTS[j]]
            return Case(kind, plan_request(list(start) + [start[j]], goal, True, t, start_names=names), bad_state, m,
                        False)
        if kind == "length_mismatch":
            return Case(kind, plan_request(list(start) + [0.0], goal, True, t), bad_state, m, False)
        if kind == "start_above_limit":
            q = list(start)
            q[j] = self.upper[j] + rng.uniform(1e-3, 1.0)
            return Case(kind, plan_request(q, goal, True, t), frozenset({r.START_STATE_INVALID}), m, False)
        if kind == "goal_below_limit":
            q = list(goal)
            q[j] = self.lower[j] - rng.uniform(1e-3, 1.0)
            return Case(kind, plan_request(start, q, True, t), frozenset({r.GOAL_STATE_INVALID}), m, False)
        if kind in ("negative_timeout", "nan_timeout"):
            bad = -rng.uniform(1e-6, 10.0) if kind == "negative_timeout" else math.nan
            return Case(kind, plan_request(start, goal, True, bad), frozenset({r.INVALID_REQUEST}), m, False)
        if kind == "start_in_collision":
            return Case(kind, plan_request(self.collision, goal, True, t), frozenset({r.START_STATE_IN_COLLISION}),
                        t + m, False)
        if kind == "goal_in_collision":
            return Case(kind, plan_request(start, self.collision, True, t), frozenset({r.GOAL_IN_COLLISION}), t + m,
                        False)
        if kind == "same_start_goal":
            return Case(kind, plan_request(start, start, False, t), frozenset({r.SUCCESS}), t + m, False)
        if kind == "tiny_timeout":
            tiny = rng.choice([1e-9, 1e-6, 1e-3])
            return Case(kind, plan_request(start, goal, False, tiny), frozenset({r.TIMED_OUT, r.SUCCESS}), tiny + m,
                        False)
        if kind == "empty":
            from aastar_interfaces.srv import PlanPath

            return Case(kind, PlanPath.Request(), bad_state, m, False)
        # extra joints that are not planned, in a shuffled order: a valid request in disguise
        names = list(JOINTS) + ["gripper_finger", "conveyor"]
        order = list(range(len(names)))
        rng.shuffle(order)
        values = list(start) + [rng.uniform(-5, 5), math.nan]
        return Case(kind, plan_request([values[i] for i in order], goal, False, t,
                                       start_names=[names[i] for i in order]),
                    frozenset({r.SUCCESS, r.TIMED_OUT, r.NO_PATH_FOR_MATRIX, r.PLANNING_FAILED}), t + m, False)


def colliding_configuration(robot, checker, seed: int = 0) -> np.ndarray:
    """Return a seeded random configuration inside the limits that collides in the checker's scene."""
    rng = np.random.default_rng(seed)
    for _ in range(10000):
        q = rng.uniform(robot.lower, robot.upper)
        if not checker.is_state_valid(q):
            return q
    raise RuntimeError("no colliding configuration found in 10000 samples")


def load_mix(task_file: str, timeout_s: float, invalid_share: float, seed: int, margin_s: float = 20.0):
    """Return (RequestMix, scene path) for a bundled or given task file."""
    from ..robot.checker import CollisionChecker
    from ..robot.model import RobotModel
    from ..robot.tasks import load_tasks

    path = Path(task_file)
    if not path.is_file():
        path = paths.config_dir() / "tasks" / task_file
    tasks = load_tasks(path)
    robot = RobotModel.manutec_r2()
    checker = CollisionChecker(robot, tasks.scene())
    collision = colliding_configuration(robot, checker, seed)
    mix = RequestMix([(t.start, t.goal) for t in tasks], collision, robot.lower, robot.upper, timeout_s,
                     invalid_share=invalid_share, margin_s=margin_s)
    return mix, tasks.scene_path


# -- the matrix file ---------------------------------------------------------------------------------------------


def matrix_problems(path: Path):
    """Load the matrix file; return (LearnedMatrix or None, problems).

    Beyond loading: the history has one entry per step, numbered 1..step, and the weights are exactly the
    initial weights plus one increment per rewarded row of the history (a mixture of two states would not be).
    """
    from ..core import MatrixFileError, load_matrix

    try:
        learned = load_matrix(path)
    except MatrixFileError as exc:
        return None, [f"{path} does not load: {exc}"]
    problems = []
    if len(learned.history) != learned.step:
        problems.append(f"step {learned.step} but {len(learned.history)} history entries")
    numbers = [int(entry.get("step", -1)) for entry in learned.history]
    if numbers != list(range(1, len(numbers) + 1)):
        problems.append(f"history steps are not 1..n: {numbers[:10]}...")
    rule = learned.rule
    if rule.decay == 0 and rule.prune_threshold is None and rule.max_weight is None and not rule.proportional:
        # Replay the history: each step adds the increment to its rewarded rows, or goes back to the weights
        # after an earlier step ("rolled_back_to", after a fallback to the initial matrix).
        states = [learned.initial.weights.copy()]
        for entry in learned.history:
            back = entry.get("rolled_back_to")
            if back is not None:
                target = 0 if back == "initial" else int(back)
                if not 0 <= target < len(states):
                    problems.append(f"step {entry.get('step')} rolls back to step {back}, which is not earlier")
                    break
                weights = states[target].copy()
            else:
                weights = states[-1].copy()
                for row in entry.get("rewarded", []):
                    weights[int(row)] += rule.increment
            states.append(weights)
        else:
            if not np.allclose(learned.matrix.weights, states[-1], rtol=0, atol=1e-9):
                problems.append("weights differ from the replayed history (a mixed state)")
    return learned, problems


def temp_files(path: Path) -> set[Path]:
    """Return the temporary files save_matrix leaves behind when killed mid-write."""
    return set(path.parent.glob(f".{path.name}.*.tmp"))


# -- the load phase ----------------------------------------------------------------------------------------------


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


@dataclass
class LoadReport:
    sent: int = 0
    answered: int = 0
    unanswered: list = field(default_factory=list)        # (kind, deadline)
    unexpected: list = field(default_factory=list)        # (kind, code, message)
    codes: Counter = field(default_factory=Counter)
    kinds: Counter = field(default_factory=Counter)
    latency_s: dict = field(default_factory=lambda: {"valid": [], "invalid": []})
    learn_acks: list = field(default_factory=list)         # learning_step of each successful learn request
    rss_kib: list = field(default_factory=list)            # (requests answered, RSS) samples
    initial_step: int = 0
    final_step: int | None = None
    matrix_problems: list = field(default_factory=list)
    node_died: str | None = None
    exit_code: int | None = None
    seconds: float = 0.0
    max_servers: int = 1                                   # plan servers seen on the domain (ours = 1)

    def lost_steps(self) -> list[str]:
        out = []
        acks = sorted(self.learn_acks)
        if len(set(acks)) != len(acks):
            dup = sorted(s for s, n in Counter(acks).items() if n > 1)
            out.append(f"learning steps acknowledged twice: {dup[:10]}")
        expected = self.initial_step + len(acks)
        if self.final_step is not None and self.final_step != expected:
            out.append(f"final learning step {self.final_step}, expected {expected} "
                       f"({self.initial_step} + {len(acks)} acknowledged updates)")
        if acks and acks != list(range(self.initial_step + 1, self.initial_step + len(acks) + 1)):
            out.append("acknowledged learning steps are not consecutive")
        return out

    def failures(self) -> list[str]:
        out = [f"{len(self.unanswered)} requests unanswered"] if self.unanswered else []
        out += [f"{len(self.unexpected)} unexpected error codes"] if self.unexpected else []
        out += self.lost_steps() + self.matrix_problems
        if self.node_died:
            out.append(self.node_died)
        if self.max_servers > 1:
            out.append(f"another planner joined the domain ({self.max_servers} plan servers): answers may have come "
                       "from it, so the counts above are not the node's alone; rerun on a free --domain-id")
        return out


def run_load(work: Path, domain_id: int, mix: RequestMix, scene: Path, requests: int | None, minutes: float | None,
             clients: int, seed: int, log=print) -> LoadReport:
    """Run the load phase and return its report (the node is started and stopped here)."""
    matrix = work / "load_matrix.json"
    report = LoadReport()
    if matrix.exists():
        learned, _ = matrix_problems(matrix)
        report.initial_step = learned.step if learned else 0
    node = NodeChild(domain_id, work / "load_node.log", matrix, str(scene), mix.timeout_s)
    pool = Clients(domain_id, clients)
    lock = threading.Lock()
    counter = iter(range(10 ** 9))
    t0 = time.monotonic()
    stop_at = t0 + minutes * 60 if minutes else math.inf

    def worker(client):
        while True:
            with lock:
                index = next(counter)
                if (requests is not None and index >= requests) or time.monotonic() > stop_at or report.node_died:
                    return
                report.sent += 1
            case = mix.case(random.Random(f"{seed}/{index}"))
            t = time.monotonic()
            response = call(client, case.request, case.deadline_s)
            latency = time.monotonic() - t
            with lock:
                report.kinds[case.kind] += 1
                if response is None:
                    report.unanswered.append((case.kind, case.deadline_s))
                    if not node.alive():
                        report.node_died = f"the node died (exit code {node.proc.returncode})"
                    continue
                report.answered += 1
                report.codes[response.error_code] += 1
                report.latency_s["valid" if case.valid else "invalid"].append(latency)
                if response.error_code not in case.allowed:
                    report.unexpected.append((case.kind, response.error_code, response.message[:200]))
                # A roadmap answer made no search, so no learning step.
                if case.request.learn and response.error_code == mix.r.SUCCESS and response.answered_by != "roadmap":
                    report.learn_acks.append(int(response.learning_step))
                if report.answered % 25 == 0:
                    report.rss_kib.append((report.answered, rss_kib(node.pid)))
                    report.max_servers = max(report.max_servers, pool.nodes[0].count_services(client.srv_name))
                    log(f"  {report.answered} answered, RSS {report.rss_kib[-1][1]} KiB, "
                        f"{time.monotonic() - t0:.0f} s")

    try:
        pool.connect(node)
        report.rss_kib.append((0, rss_kib(node.pid)))
        threads = [threading.Thread(target=worker, args=(c,), daemon=True) for c in pool.clients]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        report.rss_kib.append((report.answered, rss_kib(node.pid)))
        if not node.alive():
            report.node_died = f"the node died (exit code {node.proc.returncode})"
    except RuntimeError as exc:
        report.node_died = str(exc)
    finally:
        report.seconds = time.monotonic() - t0
        pool.close()
        report.exit_code = node.stop()
    if report.exit_code not in (0, None) and not report.node_died:
        report.node_died = f"the node exited with code {report.exit_code} on SIGINT"
    if report.learn_acks or matrix.exists():
        learned, problems = matrix_problems(matrix)
        report.matrix_problems = problems
        report.final_step = learned.step if learned else None
    else:
        report.final_step = report.initial_step
    return report


# -- the kill phase ----------------------------------------------------------------------------------------------


@dataclass
class KillReport:
    kills: int = 0
    survived: int = 0                 # kills after which the file loaded, agreed with itself and with the acks
    during_write: int = 0             # kills that left a temporary file behind (the kill hit a save)
    before_ready: int = 0             # kills before the node answered
    acked_steps: int = 0
    file_step: int = 0
    problems: list = field(default_factory=list)
    restart_s: list = field(default_factory=list)
    seconds: float = 0.0


def run_kills(work: Path, domain_id: int, mix: RequestMix, scene: Path, kills: int, seed: int,
              window_s: float = 1.5, log=print, matrix: Path | None = None, write_share: float = 0.3) -> KillReport:
    """Start, load and SIGKILL the node `kills` times; check the matrix file after each kill.

    window_s: kills at a random moment come within this many seconds after the first answer.
    write_share: share of kills aimed at a save (sent the moment a temporary file of the matrix appears).
    """
    from ..core import MatrixFileError, load_matrix

    matrix = matrix or work / "kill_matrix.json"
    rng = random.Random(seed)
    report = KillReport()
    t0 = time.monotonic()
    learned, problems = matrix_problems(matrix) if matrix.exists() else (None, [])
    last_file_step = learned.step if learned else 0
    pool = Clients(domain_id, 1)
    client = pool.clients[0]
    tasks = [(s, g) for s, g in mix.tasks] + [(g, s) for s, g in mix.tasks]
    try:
        for trial in range(kills):
            node = NodeChild(domain_id, work / f"kill_node_{trial}.log", matrix, str(scene), mix.timeout_s)
            # Some kills hit the start-up (loading the file), some the save itself (the moment its temporary file
            # appears), the rest a random moment of the learning loop.
            draw = rng.random()
            early, at_write = draw < 0.2, 0.2 <= draw < 0.2 + write_share
            acked = last_file_step
            sent_learn = 0
            first_ack = None
            stop = threading.Event()

            def sender():
                nonlocal acked, sent_learn, first_ack
                k = 0
                while not stop.is_set():
                    start, goal = tasks[(trial + k) % len(tasks)]
                    k += 1
                    sent_learn += 1
                    response = call(client, plan_request(start, goal, True, mix.timeout_s),
                                    mix.timeout_s + mix.margin_s, abort=stop)
                    if response is None:
                        return
                    # An answer that arrived before the kill counts: its step was saved before it was sent. A roadmap
                    # answer made no search, so no learning step.
                    if response.error_code == mix.r.SUCCESS and response.answered_by != "roadmap":
                        if first_ack is None:
                            first_ack = int(response.learning_step)
                        acked = int(response.learning_step)

            before = temp_files(matrix)
            if early:
                time.sleep(rng.uniform(0.1, 3.0))
                if node.alive() and not _answered(node):
                    report.before_ready += 1
            else:
                try:
                    report.restart_s.append(pool.connect(node))
                except RuntimeError as exc:
                    report.problems.append(f"kill {trial}: {exc}")
                    node.kill()
                    break
                th = threading.Thread(target=sender, daemon=True)
                th.start()
                if at_write:
                    _wait_for_temp_file(matrix, before, 3 * window_s + mix.timeout_s)
                else:
                    time.sleep(rng.uniform(0.0, window_s))
            node.kill()
            report.kills += 1
            stop.set()
            if not early:
                th.join(mix.timeout_s + mix.margin_s)
            left = temp_files(matrix) - before
            report.during_write += bool(left)
            ok = True
            learned, problems = matrix_problems(matrix) if matrix.exists() else (None, [])
            if matrix.exists() and learned is None or problems:
                report.problems.append(f"kill {trial}: " + "; ".join(problems))
                ok = False
            step = learned.step if learned else 0
            if first_ack is not None and first_ack != last_file_step + 1:
                report.problems.append(f"kill {trial}: the node continued at step {first_ack}, "
                                       f"the file held {last_file_step}")
                ok = False
            # An acknowledged step was saved before its answer left; at most the one in flight may follow it.
            if not (acked <= step <= acked + 1) or step > last_file_step + sent_learn:
                report.problems.append(f"kill {trial}: file step {step}, last acknowledged {acked}, "
                                       f"{sent_learn} learn requests sent from step {last_file_step}")
                ok = False
            if list(matrix.parent.glob(f"{matrix.name}.corrupt-*")):
                report.problems.append(f"kill {trial}: the node moved the matrix file aside as corrupt")
                ok = False
            report.acked_steps += max(0, acked - last_file_step)
            report.survived += ok
            last_file_step = step
            if (trial + 1) % 10 == 0:
                log(f"  {trial + 1} kills, file at step {step}, {report.during_write} during a write")
    finally:
        pool.close()
    try:
        report.file_step = load_matrix(matrix).step if matrix.exists() else 0
    except MatrixFileError as exc:
        report.problems.append(str(exc))
    report.seconds = time.monotonic() - t0
    return report


def _wait_for_temp_file(matrix: Path, before: set, timeout_s: float) -> bool:
    """Poll (about every 0.2 ms) until a new temporary file of `matrix` exists: a save is under way."""
    prefix, folder = f".{matrix.name}.", str(matrix.parent)
    old = {p.name for p in before}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for name in os.listdir(folder):
            if name.startswith(prefix) and name.endswith(".tmp") and name not in old:
                return True
        time.sleep(0.0002)
    return False


def _answered(node: NodeChild) -> bool:
    return " ready: " in node.output()


# -- the command -------------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--requests", type=int, default=None,
                        help="requests of the load phase (default 200 unless --minutes is given)")
    parser.add_argument("--minutes", type=float, default=None, help="duration limit of the load phase [min]")
    parser.add_argument("--clients", type=int, default=4, help="concurrent clients, each its own node (default 4)")
    parser.add_argument("--kills", type=int, default=0, help="SIGKILL trials of the kill phase (default 0)")
    parser.add_argument("--tasks", default=DEFAULT_TASKS,
                        help=f"task file (its scene is the node's); a bare name is looked up in config/tasks/ "
                             f"(default {DEFAULT_TASKS})")
    parser.add_argument("--timeout", type=float, default=5.0, help="planning budget of valid requests [s] (default 5)")
    parser.add_argument("--invalid-share", type=float, default=0.4, help="share of invalid requests (default 0.4)")
    parser.add_argument("--max-rss-growth-mib", type=float, default=200.0,
                        help="fail when the node's RSS grows more than this from the first sample (default 200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the node and the clients (default: $ROS_DOMAIN_ID, else by pid)")
    parser.add_argument("--work-dir", default=None, help="folder of the matrix files and node logs (default: a temp dir)")


def _table(rows, header) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def format_load(report: LoadReport) -> str:
    names = code_names()
    rss = [v for _, v in report.rss_kib if v is not None]
    lat = report.latency_s
    allv = lat["valid"] + lat["invalid"]
    rows = [("requests sent", report.sent), ("requests answered", report.answered),
            ("unanswered (lost)", len(report.unanswered)), ("unexpected error codes", len(report.unexpected)),
            ("learn updates acknowledged", len(report.learn_acks)),
            ("learning step: start -> end", f"{report.initial_step} -> {report.final_step}"),
            ("learning steps lost or doubled", len(report.lost_steps())),
            ("duration [s]", f"{report.seconds:.0f}"),
            ("node alive to the end, clean exit", "yes" if not report.node_died else f"no: {report.node_died}")]
    out = ["### Load", _table(rows, ("figure", "value"))]
    out.append(_table([(names.get(c, c), c, n) for c, n in sorted(report.codes.items(), key=lambda x: -x[1])],
                      ("error code", "value", "responses")))
    lrows = []
    for label, values in (("valid", lat["valid"]), ("invalid", lat["invalid"]), ("all", allv)):
        if values:
            lrows.append((label, len(values), *(f"{1000 * percentile(values, q):.0f}" for q in (50, 95, 99)),
                          f"{1000 * max(values):.0f}"))
    out.append(_table(lrows, ("requests", "n", "p50 [ms]", "p95 [ms]", "p99 [ms]", "max [ms]")))
    if rss:
        marks = [report.rss_kib[0]] + [report.rss_kib[len(report.rss_kib) * i // 4] for i in (1, 2, 3)] \
            + [report.rss_kib[-1]]
        out.append(_table([(n, f"{v / 1024:.1f}" if v else "-") for n, v in marks],
                          ("after requests", "node RSS [MiB]")))
    for kind, code, message in report.unexpected[:10]:
        out.append(f"- unexpected: {kind}: {names.get(code, code)}: {message}")
    for kind, deadline in report.unanswered[:10]:
        out.append(f"- unanswered: {kind} within {deadline:.1f} s")
    out += [f"- {line}" for line in report.lost_steps()]
    return "\n\n".join(out)


def format_kills(report: KillReport) -> str:
    rows = [("SIGKILLs", report.kills), ("survived (file loads, consistent, no acked step lost)", report.survived),
            ("kills during a save (temporary file left)", report.during_write),
            ("kills during start-up", report.before_ready),
            ("learning steps acknowledged", report.acked_steps), ("file learning step at the end", report.file_step),
            ("restart to first answer, median [s]", f"{percentile(report.restart_s, 50):.1f}"),
            ("duration [s]", f"{report.seconds:.0f}")]
    out = ["### Kills", _table(rows, ("figure", "value"))]
    out += [f"- {p}" for p in report.problems[:20]]
    return "\n\n".join(out)


def run(args: argparse.Namespace) -> int:
    from ..node.ros_env import domain_id_from_env, local_ros_defaults

    if args.requests is None and args.minutes is None:
        args.requests = 200
    for name in ("clients", "kills"):
        if getattr(args, name) < (1 if name == "clients" else 0):
            print(f"aastar soak: --{name} is out of range", file=sys.stderr)
            return 2
    work = Path(args.work_dir) if args.work_dir else Path(tempfile.mkdtemp(prefix="aastar_soak_"))
    work.mkdir(parents=True, exist_ok=True)
    local_ros_defaults(work / "ros_log")
    domain_id = args.domain_id if args.domain_id is not None else domain_id_from_env()
    try:
        mix, scene = load_mix(args.tasks, args.timeout, args.invalid_share, args.seed)
    except (FileNotFoundError, ValueError) as exc:
        print(f"aastar soak: {exc}", file=sys.stderr)
        return 2
    print(f"aastar soak: ROS_DOMAIN_ID {domain_id} (discovery {os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}), "
          f"scene {scene.name}, {args.clients} clients, work folder {work}", flush=True)
    # A request reaches every server of its name on the domain, and the first answer wins: another planner on
    # this domain would answer in ours' place. Refuse to share the domain.
    probe = Clients(domain_id, 1)
    try:
        busy = probe.servers()
    finally:
        probe.close()
    if busy:
        print(f"aastar soak: ROS_DOMAIN_ID {domain_id} already has {busy} server(s) of /aastar_planner/plan; "
              "choose another with --domain-id", file=sys.stderr)
        return 2
    failures = []
    if args.requests or args.minutes:
        load = run_load(work, domain_id, mix, scene, args.requests, args.minutes, args.clients, args.seed,
                        log=lambda m: print(m, flush=True))
        print(format_load(load), flush=True)
        failures += load.failures()
        rss = [v for _, v in load.rss_kib if v]
        if rss and (rss[-1] - rss[0]) / 1024 > args.max_rss_growth_mib:
            failures.append(f"node RSS grew {(rss[-1] - rss[0]) / 1024:.0f} MiB (limit {args.max_rss_growth_mib})")
    if args.kills:
        kills = run_kills(work, domain_id, mix, scene, args.kills, args.seed, log=lambda m: print(m, flush=True))
        print(format_kills(kills), flush=True)
        failures += kills.problems
        if kills.survived != kills.kills or kills.kills < args.kills:
            failures.append(f"{kills.survived} of {args.kills} kills survived")
    for line in failures:
        print(f"FAILED: {line}", file=sys.stderr)
    print("aastar soak: " + ("FAILED" if failures else "passed"))
    return 1 if failures else 0
