"""Fuzz the real node (a child process) over DDS with generated hostile requests: ~/plan, the ~/plan_path action
(with cancels at random moments and bursts beyond max_concurrent_goals) and ~/plan_to_pose.

Every request must be answered within its timeout plus a margin, with an error code the interface defines and that
the request's defects call for; a successful answer must pass an outside re-check (a pose goal: reached within its
tolerances by forward kinematics); the node must stay alive; a valid request after each storm must still succeed.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.bench.soak import Clients, NodeChild, code_names, colliding_configuration, plan_request
from aastar_ros.node.client import action_client, action_probe_goal, call, connect, connect_action
from aastar_ros.robot.tasks import load_tasks
from rel_helpers import JOINTS, Oracle

R = PlanPath.Response
CODES = code_names()
DEFAULT_TIMEOUT_S = 2.0      # the node's default budget (request timeout 0)
MARGIN_S = 15.0              # answer deadline beyond the budget: trajectory timing and a loaded machine
MAX_TIMEOUT_S = 60.0          # the node's max_timeout default
FUZZ_BUDGET_S = 45.0         # wall-clock bound of the ~/plan storm; examples after it are not sent
ACTION_BUDGET_S = 15.0       # the same for the action storm
POSE_BUDGET_S = 20.0         # and for the pose storm
MAX_EXAMPLES = 1500

CASE_VARIANTS = [str.upper, str.capitalize, lambda n: n + " ", lambda n: " " + n, lambda n: n.replace("_", "-"),
                 lambda n: n.replace("1", "\uff11"), lambda n: n.replace("o", "\u00f6"), lambda n: n + "\u200b"]
NAME = st.one_of(
    st.sampled_from(JOINTS),
    st.builds(lambda n, f: f(n), st.sampled_from(JOINTS), st.sampled_from(CASE_VARIANTS)),
    st.sampled_from(["", " ", "gripper", "joint_0", "joint_7", "joint_10", "joint_", "\u2603", "\U0001f916",
                     "j" * 300]),
    st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12),
)
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e6, -1e6, 3.5, -3.5]
VALUE = st.one_of(st.floats(-3.0, 3.0), st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True))
TIMEOUT = st.one_of(st.sampled_from([0.0, -1.0, -1e-9, 1e-12, 1e-9, 1e-6, 1e-3, math.nan, math.inf, -math.inf,
                                     1e300, -0.0]),
                    st.floats(0.01, 1.0))


@st.composite
def joint_state(draw, bases):
    """A JointState built from a base configuration and a few mutations, or a random one, or an empty one."""
    kind = draw(st.sampled_from(["mutated", "mutated", "mutated", "random", "empty"]))
    if kind == "empty":
        return [], []
    if kind == "random":
        n = draw(st.integers(0, 9))
        return draw(st.lists(NAME, min_size=n, max_size=n)), draw(st.lists(VALUE, min_size=0, max_size=9))
    names, values = list(JOINTS), list(draw(st.sampled_from(bases)))
    order = draw(st.permutations(range(6)))
    names, values = [names[i] for i in order], [values[i] for i in order]
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["value", "drop", "duplicate", "extra", "rename", "extra_position",
                                   "drop_position", "many_extra"]))
        i = draw(st.integers(0, max(0, len(names) - 1)))
        if op == "value" and values:
            values[min(i, len(values) - 1)] = draw(VALUE)
        elif op == "drop" and names:
            del names[i]
            if values:
                del values[min(i, len(values) - 1)]
        elif op == "duplicate" and names:
            names.append(names[i])
            values.append(draw(VALUE))
        elif op == "extra":
            names.insert(i, draw(NAME))
            values.insert(i, draw(VALUE))
        elif op == "rename" and names:
            names[i] = draw(NAME)
        elif op == "extra_position":
            values.append(draw(VALUE))
        elif op == "drop_position" and values:
            values.pop()
        elif op == "many_extra":
            n = draw(st.integers(50, 2000))
            names += [f"passive_{k}" for k in range(n)]
            values += [float(k) for k in range(n)]
    return names, values


def state_codes(names, values, invalid_code, what: str):
    """Return (codes, q) of one joint state of a request: its defects, or its planned-joint vector."""
    planned = [i for i, n in enumerate(names) if n in JOINTS]
    given_names = [names[i] for i in planned]
    if what == "start" and not names:
        # No names: the current state, which nobody publishes here; positions without names are malformed.
        return {R.INVALID_ROBOT_STATE if values else R.ROBOT_STATE_STALE}, None
    if (len(names) != len(values) or sorted(given_names) != sorted(JOINTS)
            or not all(math.isfinite(values[i]) for i in planned)):
        return {R.INVALID_ROBOT_STATE}, None
    return set(), np.array([values[names.index(j)] for j in JOINTS])


def timeout_codes(timeout: float) -> set:
    return {R.INVALID_REQUEST} if not math.isfinite(timeout) or timeout < 0 or timeout > MAX_TIMEOUT_S else set()


def expected_codes(oracle: Oracle, start, goal, timeout: float) -> frozenset:
    """Return the codes a request's defects call for (any one is right when it has several)."""
    codes = timeout_codes(timeout)
    qs = []
    for (names, values), limit_code, what in ((start, R.START_STATE_INVALID, "start"),
                                              (goal, R.GOAL_STATE_INVALID, "goal")):
        found, q = state_codes(names, values, limit_code, what)
        codes |= found
        if q is None:
            continue
        if oracle.robot.limit_violation(q):
            codes.add(limit_code)
        qs.append(q)
    if codes:
        return frozenset(codes)
    if not oracle.margin_checker.is_state_valid(qs[0]):
        return frozenset({R.START_STATE_IN_COLLISION})
    if not oracle.margin_checker.is_state_valid(qs[1]):
        return frozenset({R.GOAL_IN_COLLISION})
    return frozenset({R.SUCCESS, R.TIMED_OUT, R.NO_PATH_FOR_MATRIX, R.PLANNING_FAILED})


@pytest.fixture(scope="module")
def node(domain_id, work):
    """The node as a child process, one client node with a ~/plan client, the two actions and ~/plan_to_pose."""
    from aastar_interfaces.action import PlanPath as PlanPathAction
    from aastar_interfaces.srv import PlanToPose

    child = NodeChild(domain_id, work / "fuzz_node.log", work / "fuzz_matrix.json", "table.yaml", DEFAULT_TIMEOUT_S,
                      extra=("-p", "max_expansions:=4000"))
    clients = Clients(domain_id, 1)
    try:
        clients.connect(child)
        client_node = clients.nodes[0]
        pose = client_node.create_client(PlanToPose, "/aastar_planner/plan_to_pose")
        connect(pose, 30.0, probe=PlanToPose.Request(timeout=math.nan))
        action = action_client(client_node, PlanPathAction, "/aastar_planner/plan_path")
        connect_action(action, action_probe_goal(PlanPathAction), 30.0)
        yield child, clients, action, pose
    finally:
        clients.close()
        code = child.stop()
        assert code == 0, f"node exit code {code}:\n{child.output()[-3000:]}"


@pytest.fixture(scope="module")
def cell():
    """The oracle of the table cell, its tasks, a colliding configuration and the bases of generated states."""
    oracle = Oracle("table.yaml")
    collision = tuple(colliding_configuration(oracle.robot, oracle.checker, seed=1))
    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    bases = [t.start for t in tasks] + [t.goal for t in tasks] + [
        collision, tuple(oracle.robot.lower), tuple(oracle.robot.upper),
        tuple((oracle.robot.lower + oracle.robot.upper) / 2), tuple(oracle.robot.lower - 1e-6),
        tuple(oracle.robot.upper + 0.5)]
    return oracle, tasks, collision, bases


def _paired(pairing, start, goal, tasks, collision, oracle):
    if pairing == "same":
        return start, start
    if pairing == "into_collision":     # a valid start, so that the goal's collision is what gets reported
        return (list(JOINTS), list(tasks.tasks[0].start)), (list(JOINTS), list(collision))
    if pairing == "past_a_limit":       # a valid start, so that the goal's limit is what gets reported
        return (list(JOINTS), list(tasks.tasks[0].start)), (list(JOINTS), list(oracle.robot.upper + 0.5))
    return start, goal


PAIRING = st.sampled_from(["independent"] * 4 + ["same", "into_collision", "past_a_limit"])


def _deadline(timeout: float) -> float:
    budget = DEFAULT_TIMEOUT_S if timeout == 0 else timeout
    return (min(budget, 30.0) if math.isfinite(budget) and budget > 0 else 0.0) + MARGIN_S


def _q(state):
    names, values = state
    return [values[names.index(j)] for j in JOINTS]


def test_hostile_requests_all_get_a_defined_code_in_time(node, cell):
    child, clients, _action, _pose = node
    oracle, tasks, collision, bases = cell
    client = clients.clients[0]
    t_end = time.monotonic() + FUZZ_BUDGET_S
    tried, codes, rechecked = [0], Counter(), [0]

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(start=joint_state(bases), goal=joint_state(bases), timeout=TIMEOUT, learn=st.booleans(), pairing=PAIRING)
    def fuzz(start, goal, timeout, learn, pairing):
        if time.monotonic() > t_end:
            return   # the storm's time bound: later examples are not sent
        start, goal = _paired(pairing, start, goal, tasks, collision, oracle)
        request = plan_request(start[1], goal[1], learn, timeout, start_names=start[0], goal_names=goal[0])
        deadline = _deadline(timeout)
        sent = time.monotonic()
        response = call(client, request, deadline)
        tried[0] += 1
        assert response is not None, (f"no answer within {deadline:.1f} s to start={start} goal={goal} "
                                      f"timeout={timeout}; node alive: {child.alive()}")
        assert time.monotonic() - sent <= deadline
        assert child.alive(), f"the node died:\n{child.output()[-3000:]}"
        codes[response.error_code] += 1
        assert response.error_code in CODES, f"undefined code {response.error_code}: {response.message}"
        allowed = expected_codes(oracle, start, goal, timeout)
        assert response.error_code in allowed, (
            f"{CODES[response.error_code]} ({response.message!r}) for start={start} goal={goal} timeout={timeout}; "
            f"expected one of {[CODES[c] for c in allowed]}")
        assert response.message, "every answer carries a message"
        if response.error_code == R.SUCCESS:
            problem = oracle.recheck(response.trajectory, _q(start), _q(goal))
            assert problem is None, f"trajectory sent by the node fails the re-check: {problem}"
            rechecked[0] += 1

    fuzz()
    summary = ", ".join(f"{CODES[c]}: {n}" for c, n in codes.most_common())
    print(f"\nfuzz ~/plan: {tried[0]} requests tried, {rechecked[0]} trajectories re-checked; {summary}")
    assert tried[0] >= 50, f"only {tried[0]} requests in {FUZZ_BUDGET_S} s"
    provoked = {R.INVALID_REQUEST, R.INVALID_ROBOT_STATE, R.ROBOT_STATE_STALE, R.START_STATE_INVALID,
                R.GOAL_STATE_INVALID, R.START_STATE_IN_COLLISION, R.GOAL_IN_COLLISION, R.SUCCESS}
    assert provoked <= set(codes), f"the storm missed codes {provoked - set(codes)}: {summary}"
    _still_plans(child, client, oracle, tasks)


def _still_plans(child, client, oracle, tasks):
    """After a storm: the node is alive, a valid request still succeeds, nothing escaped as a traceback."""
    assert child.alive()
    task = tasks.tasks[0]
    response = call(client, plan_request(task.start, task.goal, True, 10.0), 10.0 + MARGIN_S)
    assert response is not None and response.error_code == R.SUCCESS, response and response.message
    assert oracle.recheck(response.trajectory, task.start, task.goal) is None
    assert "Traceback" not in child.output(), child.output()[-3000:]


class _Goal:
    """One action goal: sent, perhaps canceled after `cancel_after` s, waited for; status and result kept."""

    def __init__(self, action, goal):
        self.done = threading.Event()
        self.status = self.result = None
        self.accepted = None
        self._response = threading.Event()
        future = action.send_goal_async(goal)
        future.add_done_callback(self._on_response)

    def _on_response(self, future):
        self.handle = future.result()
        self.accepted = self.handle.accepted
        self._response.set()
        if self.accepted:
            self.handle.get_result_async().add_done_callback(self._on_result)

    def _on_result(self, future):
        self.status, self.result = future.result().status, future.result().result
        self.done.set()

    def wait_response(self, timeout: float) -> bool:
        return self._response.wait(timeout)


def test_hostile_action_goals_with_cancels_and_bursts(node, cell):
    """~/plan_path with the same hostile goals, a cancel at a random moment of some, and bursts beyond the limit."""
    from action_msgs.msg import GoalStatus

    from aastar_interfaces.action import PlanPath as PlanPathAction

    child, clients, action, _pose = node
    oracle, tasks, collision, bases = cell
    t_end = time.monotonic() + ACTION_BUDGET_S
    tried, codes, statuses, canceled = [0], Counter(), Counter(), [0]
    terminal = {R.SUCCESS: GoalStatus.STATUS_SUCCEEDED, R.PREEMPTED: GoalStatus.STATUS_CANCELED}

    def check(goal: _Goal, allowed, label):
        assert goal.wait_response(10.0), f"no goal response to {label}"
        assert goal.accepted, f"a single goal was rejected: {label}"
        assert goal.done.wait(_deadline(float(goal.timeout))), f"no result for {label}; alive: {child.alive()}"
        result = goal.result
        codes[result.error_code] += 1
        statuses[goal.status] += 1
        assert result.error_code in allowed, (f"{CODES.get(result.error_code, result.error_code)} "
                                              f"({result.message!r}) for {label}; expected one of "
                                              f"{[CODES[c] for c in allowed]}")
        assert goal.status == terminal.get(result.error_code, GoalStatus.STATUS_ABORTED), (goal.status, label)
        assert result.message

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(start=joint_state(bases), goal=joint_state(bases), timeout=TIMEOUT, pairing=PAIRING,
           cancel=st.one_of(st.none(), st.floats(0.0, 0.3)), task=st.one_of(st.none(), st.integers(0, 4)))
    def fuzz(start, goal, timeout, pairing, cancel, task):
        if time.monotonic() > t_end:
            return
        start, goal = _paired(pairing, start, goal, tasks, collision, oracle)
        if cancel is not None and task is not None:   # a valid plan, canceled while it may still run
            t = tasks.tasks[task]
            start, goal, timeout = (list(JOINTS), list(t.start)), (list(JOINTS), list(t.goal)), 2.0
        request = plan_request(start[1], goal[1], False, timeout, start_names=start[0], goal_names=goal[0])
        sent = _Goal(action, PlanPathAction.Goal(start=request.start, goal=request.goal, learn=False,
                                                 timeout=request.timeout))
        sent.timeout = timeout
        allowed = set(expected_codes(oracle, start, goal, timeout))
        if cancel is not None:
            assert sent.wait_response(10.0)
            time.sleep(cancel)
            if sent.accepted:
                sent.handle.cancel_goal_async()
                canceled[0] += 1
            allowed.add(R.PREEMPTED)      # unless the goal had ended first
        check(sent, allowed, f"start={start} goal={goal} timeout={timeout} cancel={cancel}")
        tried[0] += 1

    fuzz()
    # A burst of four long goals at once: two are planned (max_concurrent_goals 2), the rest rejected while they run.
    task = tasks.tasks[1]
    burst = [_Goal(action, PlanPathAction.Goal(start=plan_request(task.start, task.goal, False, 2.0).start,
                                               goal=plan_request(task.start, task.goal, False, 2.0).goal,
                                               timeout=2.0)) for _ in range(4)]
    for goal in burst:
        goal.timeout = 2.0
        assert goal.wait_response(10.0)
    accepted = [g for g in burst if g.accepted]
    for goal in accepted:
        check(goal, {R.SUCCESS, R.TIMED_OUT, R.PLANNING_FAILED}, "burst goal")
    summary = ", ".join(f"{CODES[c]}: {n}" for c, n in codes.most_common())
    print(f"\nfuzz ~/plan_path: {tried[0]} goals ({canceled[0]} canceled at random), burst: {len(accepted)} of 4 "
          f"accepted; {summary}")
    assert tried[0] >= 20, f"only {tried[0]} goals in {ACTION_BUDGET_S} s"
    assert codes[R.PREEMPTED] > 0 and codes[R.SUCCESS] > 0 and codes[R.INVALID_ROBOT_STATE] > 0, summary
    # Two are planned at once; a goal is rejected only while two run (one of the two may end before the last).
    assert len(accepted) >= 2
    if len(accepted) < 4:
        assert "plan_path: goal rejected: 2 goals are planning already (max_concurrent_goals 2)" in child.output()
    _still_plans(child, clients.clients[0], oracle, tasks)


LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "flange", "load_point")
_FRAMES = st.sampled_from(("", "base_link", "/base_link", "link_1", "link_6", "flange", "map", "world", "base_link ",
                           "BASE_LINK", "joint_1"))
FRAME = st.one_of(st.just(""), st.just("base_link"), _FRAMES, NAME)
_TOOLS = st.sampled_from(("load_point", "flange", "link_6", "link_3", "tool0", "load_point/", "joint_6"))
TOOL = st.one_of(st.just(""), st.just(""), _TOOLS, NAME)
TOLERANCE = st.one_of(st.sampled_from([0.0, 0.0, 1e-3, 0.01, 0.05, math.pi, 10.0, 1e9, -1e-3, -0.0, math.nan,
                                       math.inf, 5e-324]), st.floats(0.0, 0.2))
QUAT_SPECIAL = [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (0.0, math.inf, 0.0, 0.0), (1e300, 0.0, 0.0, 1e300),
                (5e-324, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1e-6), (3.0, -4.0, 0.0, 12.0)]


def pose_codes(oracle, start, frame, tool, position, quaternion, tolerances, timeout):
    """Return the codes a pose request's defects call for, else those of a plan to a pose."""
    codes = timeout_codes(timeout)
    if tool and tool not in LINKS:
        codes.add(R.INVALID_LINK_NAME)
    if not all(math.isfinite(v) for v in position):
        codes.add(R.INVALID_GOAL_CONSTRAINTS)
    norm = math.hypot(*quaternion) if all(math.isfinite(v) for v in quaternion) else math.nan
    if not (math.isfinite(norm) and norm > 1e-9):
        codes.add(R.INVALID_GOAL_CONSTRAINTS)
    if any(not math.isfinite(t) or t < 0 for t in tolerances):
        codes.add(R.INVALID_GOAL_CONSTRAINTS)
    if frame.lstrip("/") not in ("",) + LINKS:
        codes.add(R.FRAME_TRANSFORM_FAILURE)
    found, q = state_codes(*start, R.START_STATE_INVALID, "start")
    codes |= found
    if q is not None and oracle.robot.limit_violation(q):
        codes.add(R.START_STATE_INVALID)
    if codes:
        return frozenset(codes)
    if not oracle.margin_checker.is_state_valid(q):
        return frozenset({R.START_STATE_IN_COLLISION})
    return frozenset({R.SUCCESS, R.NO_IK_SOLUTION, R.TIMED_OUT, R.NO_PATH_FOR_MATRIX, R.PLANNING_FAILED})


def test_hostile_pose_goals_get_a_defined_code_and_successes_reach_the_pose(node, cell):
    import pinocchio as pin

    from aastar_interfaces.srv import PlanToPose
    from aastar_ros.robot.ik import pose_error

    child, clients, _action, pose = node
    oracle, tasks, collision, bases = cell
    robot = oracle.robot
    rng = np.random.default_rng(3)
    reachable = []
    while len(reachable) < 12:
        q = rng.uniform(robot.lower, robot.upper)
        if oracle.margin_checker.is_state_valid(q):
            reachable.append(robot.frame_placement(q, "load_point"))
    t_end = time.monotonic() + POSE_BUDGET_S
    tried, codes, reached = [0], Counter(), [0]

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(start=joint_state(bases), frame=FRAME, tool=TOOL, base=st.integers(0, len(reachable) - 1),
           shift=st.one_of(st.just((0.0, 0.0, 0.0)), st.tuples(*[st.floats(-0.3, 0.3)] * 3),
                           st.tuples(*[st.sampled_from(SPECIAL)] * 3)),
           quaternion=st.one_of(st.none(), st.sampled_from(QUAT_SPECIAL), st.tuples(*[st.floats(-1, 1)] * 4)),
           tolerances=st.tuples(TOLERANCE, TOLERANCE), timeout=TIMEOUT,
           valid_start=st.booleans())
    def fuzz(start, frame, tool, base, shift, quaternion, tolerances, timeout, valid_start):
        if time.monotonic() > t_end:
            return
        if valid_start:
            start = (list(JOINTS), list(tasks.tasks[0].start))
        target = reachable[base]
        position = tuple(float(a + b) for a, b in zip(target.translation, shift))
        if quaternion is None:
            qt = pin.Quaternion(target.rotation)
            quaternion = (qt.x, qt.y, qt.z, qt.w)
        request = PlanToPose.Request(start=plan_request(start[1], start[1], False, 1.0, start_names=start[0]).start,
                                     tool_frame=tool, position_tolerance=float(tolerances[0]),
                                     orientation_tolerance=float(tolerances[1]), timeout=float(timeout))
        request.pose.header.frame_id = frame
        p = request.pose.pose
        p.position.x, p.position.y, p.position.z = position
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in quaternion)
        deadline = _deadline(timeout)
        response = call(pose, request, deadline)
        tried[0] += 1
        label = (f"start={start} frame={frame!r} tool={tool!r} position={position} quaternion={quaternion} "
                 f"tolerances={tolerances} timeout={timeout}")
        assert response is not None, f"no answer within {deadline:.1f} s to {label}; alive: {child.alive()}"
        assert child.alive(), f"the node died:\n{child.output()[-3000:]}"
        codes[response.error_code] += 1
        allowed = pose_codes(oracle, start, frame, tool, position, quaternion, tolerances, timeout)
        assert response.error_code in allowed, (f"{CODES.get(response.error_code, response.error_code)} "
                                                f"({response.message!r}) for {label}; expected one of "
                                                f"{[CODES[c] for c in allowed]}")
        assert response.message
        if response.error_code == R.SUCCESS:
            q0 = _q(start)
            assert oracle.recheck(response.trajectory, q0) is None
            final = np.array(response.trajectory.points[-1].positions)
            # The target in the base frame: a pose in a link's frame is taken at the start.
            link = frame.lstrip("/")
            goal = pin.SE3(pin.Quaternion(*(np.array([quaternion[3], *quaternion[:3]]) /
                                            math.hypot(*quaternion))).toRotationMatrix(), np.array(position))
            if link not in ("", "base_link"):
                goal = robot.frame_placement(q0, link) * goal
            distance, angle = pose_error(robot.frame_placement(final, tool or "load_point"), goal)
            p_tol = tolerances[0] or 1e-3
            o_tol = tolerances[1] or 1e-2
            assert distance <= p_tol + 1e-9, (distance, label)
            assert o_tol >= math.pi or angle <= o_tol + 1e-9, (angle, label)
            reached[0] += 1

    fuzz()
    summary = ", ".join(f"{CODES[c]}: {n}" for c, n in codes.most_common())
    print(f"\nfuzz ~/plan_to_pose: {tried[0]} requests tried, {reached[0]} poses reached and re-checked; {summary}")
    assert tried[0] >= 30, f"only {tried[0]} requests in {POSE_BUDGET_S} s"
    provoked = {R.SUCCESS, R.NO_IK_SOLUTION, R.INVALID_GOAL_CONSTRAINTS, R.INVALID_LINK_NAME,
                R.FRAME_TRANSFORM_FAILURE, R.INVALID_REQUEST}
    assert provoked <= set(codes), f"the storm missed codes {provoked - set(codes)}: {summary}"
    _still_plans(child, clients.clients[0], oracle, tasks)
