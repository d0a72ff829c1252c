"""Fuzz ~/plan of the real node (a child process) over DDS with generated hostile requests.

Every request must be answered within its timeout plus a margin, with an error code the .srv defines and that the
request's defects call for; the node must stay alive; a valid request after the storm must still succeed.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_interfaces.srv import PlanPath
from aastar_ros import paths
from aastar_ros.node.client import call
from aastar_ros.bench.soak import Clients, NodeChild, code_names, colliding_configuration, plan_request
from aastar_ros.robot.tasks import load_tasks
from rel_helpers import JOINTS, Oracle

R = PlanPath.Response
CODES = code_names()
DEFAULT_TIMEOUT_S = 2.0      # the node's default budget (request timeout 0)
MARGIN_S = 15.0              # answer deadline beyond the budget: trajectory timing and a loaded machine
MAX_TIMEOUT_S = 60.0          # the node's max_timeout default
FUZZ_BUDGET_S = 70.0         # wall-clock bound of the storm; examples after it are not sent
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


def expected_codes(oracle: Oracle, start, goal, timeout: float) -> frozenset:
    """Return the codes a request's defects call for (any one is right when it has several)."""
    codes = set()
    if not math.isfinite(timeout) or timeout < 0 or timeout > MAX_TIMEOUT_S:
        codes.add(R.INVALID_REQUEST)
    qs = []
    for (names, values), limit_code in ((start, R.START_STATE_INVALID), (goal, R.GOAL_STATE_INVALID)):
        planned = [i for i, n in enumerate(names) if n in JOINTS]
        given_names = [names[i] for i in planned]
        if (len(names) != len(values) or sorted(given_names) != sorted(JOINTS)
                or not all(math.isfinite(values[i]) for i in planned)):
            codes.add(R.INVALID_ROBOT_STATE)
            continue
        q = np.array([values[names.index(j)] for j in JOINTS])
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
    child = NodeChild(domain_id, work / "fuzz_node.log", work / "fuzz_matrix.json", "table.yaml", DEFAULT_TIMEOUT_S,
                      extra=("-p", "max_expansions:=4000"))
    clients = Clients(domain_id, 1)
    try:
        clients.connect(child)
        yield child, clients
    finally:
        clients.close()
        code = child.stop()
        assert code == 0, f"node exit code {code}:\n{child.output()[-3000:]}"


def test_hostile_requests_all_get_a_defined_code_in_time(node):
    child, clients = node
    client = clients.clients[0]
    oracle = Oracle("table.yaml")
    collision = tuple(colliding_configuration(oracle.robot, oracle.checker, seed=1))
    tasks = load_tasks(paths.config_dir() / "tasks" / "table.yaml")
    bases = [t.start for t in tasks] + [t.goal for t in tasks] + [collision, tuple(oracle.robot.lower), tuple(oracle.robot.upper),
             tuple((oracle.robot.lower + oracle.robot.upper) / 2), tuple(oracle.robot.lower - 1e-6),
             tuple(oracle.robot.upper + 0.5)]
    t_end = time.monotonic() + FUZZ_BUDGET_S
    tried, codes, rechecked = [0], Counter(), [0]

    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(start=joint_state(bases), goal=joint_state(bases), timeout=TIMEOUT, learn=st.booleans(),
           pairing=st.sampled_from(["independent"] * 4 + ["same", "into_collision", "past_a_limit"]))
    def fuzz(start, goal, timeout, learn, pairing):
        if time.monotonic() > t_end:
            return   # the storm's time bound: later examples are not sent
        if pairing == "same":
            goal = start
        elif pairing == "into_collision":   # a valid start, so that the goal's collision is what gets reported
            start, goal = (list(JOINTS), list(tasks.tasks[0].start)), (list(JOINTS), list(collision))
        elif pairing == "past_a_limit":     # a valid start, so that the goal's limit is what gets reported
            start, goal = (list(JOINTS), list(tasks.tasks[0].start)), (list(JOINTS), list(oracle.robot.upper + 0.5))
        request = plan_request(start[1], goal[1], learn, timeout, start_names=start[0], goal_names=goal[0])
        budget = DEFAULT_TIMEOUT_S if timeout == 0 else timeout
        deadline = (min(budget, 30.0) if math.isfinite(budget) and budget > 0 else 0.0) + MARGIN_S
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
            q0 = [start[1][start[0].index(j)] for j in JOINTS]
            q1 = [goal[1][goal[0].index(j)] for j in JOINTS]
            problem = oracle.recheck(response.trajectory, q0, q1)
            assert problem is None, f"trajectory sent by the node fails the re-check: {problem}"
            rechecked[0] += 1

    fuzz()
    summary = ", ".join(f"{CODES[c]}: {n}" for c, n in codes.most_common())
    print(f"\nfuzz: {tried[0]} requests tried, {rechecked[0]} trajectories re-checked; {summary}")
    assert tried[0] >= 50, f"only {tried[0]} requests in {FUZZ_BUDGET_S} s"
    provoked = {R.INVALID_REQUEST, R.INVALID_ROBOT_STATE, R.START_STATE_INVALID, R.GOAL_STATE_INVALID,
                R.START_STATE_IN_COLLISION, R.GOAL_IN_COLLISION, R.SUCCESS}
    assert provoked <= set(codes), f"the storm missed codes {provoked - set(codes)}: {summary}"

    # After the storm: the node is alive and a valid request still succeeds.
    assert child.alive()
    task = tasks.tasks[0]
    response = call(client, plan_request(task.start, task.goal, True, 10.0), 10.0 + MARGIN_S)
    assert response is not None and response.error_code == R.SUCCESS, response and response.message
    assert oracle.recheck(response.trajectory, task.start, task.goal) is None
    assert "Traceback" not in child.output(), child.output()[-3000:]
