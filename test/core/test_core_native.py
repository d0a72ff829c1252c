"""The compiled search against the Python reference: the same answers, counters and errors on every problem.

Both backends run the same PlanRun; the compiled one transcribes the reference operation for operation
(native/src/search.cpp), so they must agree exactly, path and counters alike, with the checks, the guide and
the monitor given as Python callables.
"""

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import (AdaptiveMatrix, BudgetExceededError, PlanCanceledError, SearchExhaustedError,
                             SearchOptions, native, plan)
from core_support import GridWorld
from test_core_oracle_property import build, problems

pytestmark = pytest.mark.skipif(not native.available(), reason=f"compiled search missing: {native.import_error()}")

PROPERTY = settings(derandomize=True, max_examples=120, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
OPTIONS = [dict(), dict(epsilon=3.0), dict(epsilon=3.0, anytime=True, epsilon_step=0.5),
           dict(epsilon=2.0, bidirectional=True, bidirectional_slice=3, bidirectional_after=2),
           dict(epsilon=4.0, anytime=True, bidirectional=True, bidirectional_slice=2, guide_turns=2, guide_after=3),
           dict(epsilon=2.5, guide_turns=3, max_expansions=7)]


def _answer(backend, *args, **kwargs):
    try:
        r = plan(*args, backend=backend, **kwargs)
        return ("path", r.path.tobytes(), r.rows, r.cost, r.epsilon, r.expansions, r.state_checks, r.motion_checks,
                r.reference_points, r.termination, r.direction, r.goal_index, r.extra.get("expansions_by_direction"),
                [s[1:] for s in r.solutions])
    except (SearchExhaustedError, BudgetExceededError) as exc:
        return (type(exc).__name__, exc.stats)


def test_the_compiled_search_is_installed():
    """The set-up builds it: a missing build would silently fall back to the (slower) reference."""
    assert native.available(), native.import_error()
    from aastar_ros.core.run import search_backend

    assert search_backend("auto") is native.NativeSearch


def test_deadlines_use_the_clock_of_perf_counter():
    from aastar_native import _search

    before = time.perf_counter()
    now = _search.monotonic_now()
    assert before <= now <= time.perf_counter()


@PROPERTY
@given(problems(), st.sampled_from(range(len(OPTIONS))), st.booleans())
def test_both_backends_give_the_same_answer(p, which, second_goal):
    matrix, world = build(p)
    opts = SearchOptions(quantum=p["quantum"], connect_steps=p["connect"], **OPTIONS[which])
    goal = p["goal"]
    if second_goal:
        goal = [p["goal"], tuple(float(v) for v in np.array(p["start"]) + (np.array(p["goal"]) - p["start"]) / 3)]
        if not any(world.cell_free(g) for g in goal):
            return
    elif not world.cell_free(goal):
        return
    guided = "guide_after" in OPTIONS[which] or "guide_turns" in OPTIONS[which]
    guide = (lambda qs: 0.8 * np.abs(np.asarray(qs) - np.asarray(p["goal"])).sum(axis=1)) if guided else None
    back = (lambda qs: 0.6 * np.abs(np.asarray(qs) - np.asarray(p["start"])).sum(axis=1)) if guided else None
    args = (matrix, p["start"], goal, world.is_state_valid, world.is_motion_valid, opts)
    assert _answer("python", *args, guide=guide, reverse_guide=back) == \
        _answer("native", *args, guide=guide, reverse_guide=back)


def test_errors_raised_by_a_check_come_through():
    def broken(q):
        raise RuntimeError("state check broke")

    with pytest.raises(RuntimeError, match="state check broke"):
        plan(AdaptiveMatrix.unit([1.0, 1.0]), (0, 0), (5, 0), lambda q: float(q[0]) == 0.0 or broken(q),
             lambda a, b: True, backend="native")


def test_the_compiled_search_polls_the_monitor_and_stops():
    free = lambda q: True  # noqa: E731
    never_there = lambda a, b: not np.allclose(b, (0.5, 0.5))  # noqa: E731
    seen = []
    with pytest.raises(PlanCanceledError):
        plan(AdaptiveMatrix.unit([1.0, 1.0]), (0, 0), (0.5, 0.5), free, never_there,
             monitor=lambda progress: seen.append(progress) or len(seen) < 2, backend="native")
    # (the first report may come before the first expansion on a loaded machine: the monitor runs by the clock)
    assert len(seen) == 2 and seen[1].expansions > seen[0].expansions >= 0


def test_a_timeout_ends_the_compiled_search():
    free = lambda q: True  # noqa: E731
    never_there = lambda a, b: not np.allclose(b, (0.5, 0.5))  # noqa: E731
    started = time.perf_counter()
    with pytest.raises(BudgetExceededError) as info:
        plan(AdaptiveMatrix.unit([1.0, 1.0]), (0, 0), (0.5, 0.5), free, never_there, SearchOptions(timeout=0.1),
             backend="native")
    assert info.value.reason == "timeout" and 0.1 <= time.perf_counter() - started < 2.0


def test_a_goal_ringed_by_walls_is_exhausted_alike():
    ring = [(x, y) for x in range(2, 7) for y in range(2, 7) if max(abs(x - 4), abs(y - 4)) == 2]
    world = GridWorld((0, 0), (8, 8), blocked=ring, sample=0.1)
    args = (AdaptiveMatrix.unit([1.0, 1.0]), (0, 0), (4, 4), world.is_state_valid, world.is_motion_valid,
            SearchOptions(bidirectional=True))
    assert _answer("python", *args)[0] == "SearchExhaustedError"
    assert _answer("python", *args) == _answer("native", *args)
    assert not math.isnan(_answer("native", *args)[1]["expansions"])

