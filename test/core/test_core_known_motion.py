"""A straight motion start -> goal checked by the caller: the run takes the verdict (PlanRun known_motions) instead
of checking that motion again, in both backends, and answers exactly as without it."""

import math

import numpy as np
import pytest

from aastar_ros.core import AdaptiveMatrix, InvalidInputError, PlanRun, SearchOptions, native
from aastar_ros.core.lattice import Lattice
from aastar_ros.core.learning import portfolio_run
from aastar_ros.core.search import Search
from core_support import GridWorld

UNIT = AdaptiveMatrix.unit([1.0, 1.0])
BACKENDS = ["python"] + (["native"] if native.available() else [])
# Every expanded point tries the straight step to the goal, as in the robot planner.
EVERY = SearchOptions(epsilon=6.0, connect_steps=math.inf)
OPTIONS = [EVERY, SearchOptions(epsilon=3.0, connect_steps=math.inf, bidirectional=True, bidirectional_slice=2)]


class CountingWorld(GridWorld):
    """A GridWorld that counts the checks of each motion (a -> b, as given)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.motions: dict = {}

    def is_motion_valid(self, a, b) -> bool:
        key = (tuple(np.asarray(a, dtype=float).tolist()), tuple(np.asarray(b, dtype=float).tolist()))
        self.motions[key] = self.motions.get(key, 0) + 1
        return super().is_motion_valid(a, b)


def _fields(r):
    return (r.path.tobytes(), r.rows, r.cost, r.epsilon, r.expansions, r.state_checks, r.motion_checks,
            r.reference_points, r.termination, r.direction, r.goal_index, r.matrix,
            r.extra.get("expansions_by_direction"))


def _run(world, start, goal, opts, backend, known=None):
    return PlanRun(UNIT, start, goal, world.is_state_valid, world.is_motion_valid, opts, backend=backend,
                   known_motions=known).finish()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("which", range(len(OPTIONS)))
def test_a_valid_straight_motion_checked_before_is_not_checked_again(backend, which):
    start, goal = (0.0, 0.0), (5.3, 3.1)
    line = (start, goal)
    plain, told = CountingWorld((-2, -2), (8, 8)), CountingWorld((-2, -2), (8, 8))
    before = _run(plain, start, goal, OPTIONS[which], backend)
    after = _run(told, start, goal, OPTIONS[which], backend, {0: True})
    assert before.path_points == 2 and before.expansions == 1   # the first expansion's straight step answers
    assert plain.motions[line] == 1 and line not in told.motions
    # The same answer, counters included: the verdict counts as the check it replaces.
    assert _fields(after) == _fields(before)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_verdict_is_what_the_search_takes(backend):
    """A verdict that contradicts the world shows that it is used: told the free line is invalid, the search finds
    another way, as it would if the line were blocked (and both backends agree)."""
    start, goal = (0.0, 0.0), (5.3, 3.1)
    world = CountingWorld((-2, -2), (8, 8))
    lied = _run(world, start, goal, EVERY, backend, {0: False})
    assert lied.expansions > 1 and lied.path_points > 2
    assert (start, goal) not in world.motions
    assert _fields(lied) == _fields(_run(CountingWorld((-2, -2), (8, 8)), start, goal, EVERY, "python",
                                         {0: False}))


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_invalid_straight_motion_checked_before_is_not_checked_again(backend):
    start, goal = (0.0, 0.0), (6.0, 0.0)
    blocked = [(3, y) for y in range(-1, 2)]
    plain, told = CountingWorld((-2, -4), (8, 4), blocked), CountingWorld((-2, -4), (8, 4), blocked)
    before = _run(plain, start, goal, OPTIONS[1], backend)
    after = _run(told, start, goal, OPTIONS[1], backend, {0: False})
    assert plain.motions[(start, goal)] >= 1 and (start, goal) not in told.motions   # (both directions try it)
    assert _fields(after) == _fields(before) and before.path_points > 2


def test_start_and_goal_on_one_reference_point_take_the_verdict_too():
    start, goal = (0.0, 0.0), (2e-7, 1e-7)   # within half a quantum (1e-6) of each other
    world = CountingWorld((-2, -2), (2, 2))
    assert _run(world, start, goal, EVERY, "python", {0: True}).path_points == 2
    assert not world.motions


def test_the_portfolio_gives_the_verdict_to_both_matrices():
    start, goal = (0.0, 0.0), (5.3, 3.1)
    learned = AdaptiveMatrix(UNIT.base_moves, UNIT.base_costs, np.full((4, 3), 2.0), names=UNIT.names)
    world = CountingWorld((-2, -2), (8, 8))
    result = portfolio_run(learned, start, goal, world.is_state_valid, world.is_motion_valid, EVERY,
                           backend=BACKENDS[-1], known_motions={0: True}).finish()
    assert result.path_points == 2 and (start, goal) not in world.motions


def test_a_verdict_for_a_goal_the_search_does_not_have_is_refused():
    world = GridWorld((-2, -2), (8, 8))
    search = Search(Lattice.of(UNIT, 1.0), np.zeros(2), np.array([[5.0, 3.0]]), world.is_state_valid,
                    world.is_motion_valid, SearchOptions())
    with pytest.raises(InvalidInputError, match="no goal 1"):
        search.know_connect(1, True)
