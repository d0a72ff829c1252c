"""The search with a guide: bounds still proved against the oracle, guide_after, alternation, a U-shaped trap.

A guide is any non-negative cost-to-go estimate (n, k) -> (n,); it need not be admissible. Passes with
epsilon > 1 pop in turn from the anchor list (g + eps * h) and the guided list (g + eps * max(h, guide));
the pass at epsilon 1 uses h alone, so anytime searches still end optimal.
Unit rows (AdaptiveMatrix.unit, the paper's A_0 order): 0 = -x, 1 = +x, 2 = -y, 3 = +y.
"""

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from aastar_ros.core import AdaptiveMatrix, SearchExhaustedError, SearchOptions, plan, plan_learned
from core_support import Graph, GridWorld, check_path
from test_core_oracle_property import build, problems

MX, PX, MY, PY = 0, 1, 2, 3
UNIT = AdaptiveMatrix.unit([1.0, 1.0])
TOL = 1e-9


class CountingGuide:
    """Wrap a guide function: check the call contract and record every configuration asked for."""

    def __init__(self, k, values):
        self.k, self.values = k, values
        self.calls = 0
        self.points = []

    def __call__(self, configs):
        configs = np.asarray(configs)
        assert configs.ndim == 2 and configs.shape[1] == self.k and len(configs) >= 1, configs.shape
        self.calls += 1
        self.points.extend(map(tuple, configs.tolist()))
        out = np.asarray(self.values(configs), dtype=float)
        assert out.shape == (len(configs),) and np.all(out >= 0)
        return out


def hashed(seed, scale):
    """Return configs -> pseudo-random values in [0, scale), fixed per point (seeded integer hash)."""
    def values(configs):
        keys = np.rint(configs * 1000).astype(np.int64).astype(np.uint64)
        h = np.full(len(keys), np.uint64(seed * 2654435761 + 1469598103934665603 % 2**63), dtype=np.uint64)
        for j in range(keys.shape[1]):
            h = (h ^ keys[:, j]) * np.uint64(1099511628211)
            h ^= h >> np.uint64(29)
        return scale * (h % np.uint64(10007)).astype(float) / 10007.0
    return values


def repelling(goal, scale):
    """Return a misleading guide: largest at the goal, zero far from it (it pulls the search away)."""
    goal = np.asarray(goal, dtype=float)

    def values(configs):
        return scale * np.maximum(0.0, 20.0 - np.abs(configs - goal).sum(axis=1))
    return values


def decoy(point, scale):
    """Return a misleading guide: the L1 distance to a point that is not the goal."""
    point = np.asarray(point, dtype=float)

    def values(configs):
        return scale * np.abs(configs - point).sum(axis=1)
    return values


@st.composite
def guided_problems(draw):
    p = draw(problems())
    p["eps"] = draw(st.sampled_from([2.0, 2.5, 3.0]))
    p["guide_after"] = draw(st.sampled_from([0, 0, 2, 10**6]))
    p["turns"] = draw(st.sampled_from([1, 1, 4]))
    kind = draw(st.sampled_from(["hash", "repel", "decoy", "zero"]))
    scale = draw(st.sampled_from([0.5, 3.0, 30.0, 1e6]))
    if kind == "hash":
        values = hashed(draw(st.integers(0, 2**20)), scale)
    elif kind == "repel":
        values = repelling(p["goal"], scale)
    elif kind == "decoy":
        values = decoy([draw(st.integers(-2, 6)) for _ in range(p["k"])], scale)
    else:
        values = lambda configs: np.zeros(len(configs))  # noqa: E731
    p["guide"] = (kind, scale, values)
    return p


GUIDE_PROPERTY = settings(derandomize=True, max_examples=40, deadline=None, database=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@GUIDE_PROPERTY
@given(guided_problems())
def test_a_guide_keeps_the_proved_bounds_of_the_oracle(p):
    matrix, world = build(p)
    q, eps, k = p["quantum"], p["eps"], p["k"]
    start, goal = p["start"], p["goal"]
    region = p["connect"]
    best = Graph(matrix, start, goal, world.cell_free, world.is_motion_valid, q, region).dijkstra()
    args = (matrix, start, goal, world.is_state_valid, world.is_motion_valid)
    single_opts = SearchOptions(quantum=q, epsilon=eps, guide_after=p["guide_after"], guide_turns=p["turns"],
                                connect_steps=region)
    anytime_opts = SearchOptions(quantum=q, epsilon=eps, anytime=True, final_epsilon=1.0, epsilon_step=0.5,
                                 guide_after=p["guide_after"], guide_turns=p["turns"], connect_steps=region)
    values = p["guide"][2]

    if math.isinf(best):
        with pytest.raises(SearchExhaustedError):
            plan(*args, single_opts, guide=CountingGuide(k, values))
        with pytest.raises(SearchExhaustedError):
            plan(*args, anytime_opts, guide=CountingGuide(k, values))
        return

    single = plan(*args, single_opts, guide=CountingGuide(k, values))
    check_path(single, matrix, start, goal, world.cell_free, world.is_motion_valid, q, connect_steps=region)
    assert single.epsilon >= 1.0
    assert single.cost <= single.epsilon * best * (1 + TOL) + TOL, (single.cost, single.epsilon, best)
    assert single.cost >= best * (1 - TOL) - TOL
    for _t, c, e in single.solutions:
        assert c <= e * best * (1 + TOL) + TOL

    anytime = plan(*args, anytime_opts, guide=CountingGuide(k, values))
    check_path(anytime, matrix, start, goal, world.cell_free, world.is_motion_valid, q, connect_steps=region)
    assert anytime.epsilon == 1.0
    assert anytime.termination in ("optimal", "final_epsilon")
    assert math.isclose(anytime.cost, best, rel_tol=TOL, abs_tol=TOL), (anytime.cost, best)
    costs = [c for _t, c, _e in anytime.solutions]
    assert costs == sorted(costs, reverse=True)
    for _t, c, e in anytime.solutions:
        assert e >= 1.0 and c <= e * best * (1 + TOL) + TOL


@st.composite
def larger_worlds(draw):
    """Bigger boxes than the shared generator: 2-D [0, 9]^2 or 3-D [0, 4]^3, axis and diagonal rows."""
    k = draw(st.sampled_from([2, 3]))
    size = 9 if k == 2 else 4
    rows = [r for r in np.ndindex(*(3,) * k) if any(v != 1 for v in r)]
    moves = np.array(rows, dtype=float) - 1.0
    if draw(st.booleans()):
        moves = moves[np.abs(moves).sum(axis=1) == 1]          # axis rows only
    costs = [draw(st.floats(0.5, 3.0)) for _ in range(len(moves))]
    cells = list(np.ndindex(*(size + 1,) * k))
    density = draw(st.sampled_from([0.1, 0.3, 0.45]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    blocked = {c for c in cells if rng.random() < density}
    start, goal = (cells[i] for i in rng.choice(len(cells), 2, replace=False))
    blocked -= {start, goal}
    eps = draw(st.sampled_from([2.0, 2.5, 3.0]))
    kind = draw(st.sampled_from(["hash", "repel", "decoy"]))
    scale = draw(st.sampled_from([1.0, 10.0, 1e4]))
    values = {"hash": hashed(draw(st.integers(0, 2**20)), scale), "repel": repelling(goal, scale),
              "decoy": decoy(start, scale)}[kind]
    return dict(k=k, size=size, moves=moves, costs=costs, blocked=blocked, start=tuple(map(float, start)),
                goal=tuple(map(float, goal)), eps=eps, values=values,
                guide_after=draw(st.sampled_from([0, 5])))


@GUIDE_PROPERTY
@given(larger_worlds())
def test_a_guide_keeps_the_proved_bounds_in_larger_worlds(p):
    matrix = AdaptiveMatrix(p["moves"], p["costs"])
    world = GridWorld((0,) * p["k"], (p["size"],) * p["k"], blocked=p["blocked"], sample=0.1)
    start, goal, eps, k = p["start"], p["goal"], p["eps"], p["k"]
    best = Graph(matrix, start, goal, world.cell_free, world.is_motion_valid).dijkstra()
    args = (matrix, start, goal, world.is_state_valid, world.is_motion_valid)
    single_opts = SearchOptions(epsilon=eps, guide_after=p["guide_after"])
    anytime_opts = SearchOptions(epsilon=eps, anytime=True, guide_after=p["guide_after"])
    if math.isinf(best):
        for opts in (single_opts, anytime_opts):
            with pytest.raises(SearchExhaustedError):
                plan(*args, opts, guide=CountingGuide(k, p["values"]))
        return
    single = plan(*args, single_opts, guide=CountingGuide(k, p["values"]))
    check_path(single, matrix, start, goal, world.cell_free, world.is_motion_valid)
    assert 1.0 <= single.epsilon and single.cost <= single.epsilon * best * (1 + TOL) + TOL
    anytime = plan(*args, anytime_opts, guide=CountingGuide(k, p["values"]))
    check_path(anytime, matrix, start, goal, world.cell_free, world.is_motion_valid)
    assert anytime.epsilon == 1.0
    assert math.isclose(anytime.cost, best, rel_tol=TOL, abs_tol=TOL), (anytime.cost, best)


def test_the_guided_generator_covers_both_outcomes_and_every_guide():
    """The drawn problems include solvable and unsolvable ones and all four kinds of guide.

    Each is searched for on its own (hypothesis.find), so the test does not depend on which problems one run of a
    fixed number of draws happens to produce (a full suite under load once drew no unsolvable one in 200).
    """
    def unsolvable(p) -> bool:
        matrix, world = build(p)
        graph = Graph(matrix, p["start"], p["goal"], world.cell_free, world.is_motion_valid, p["quantum"])
        return math.isinf(graph.dijkstra())

    search = settings(GUIDE_PROPERTY, max_examples=2000, phases=[Phase.generate])   # the first found, unshrunk
    assert unsolvable(find(guided_problems(), unsolvable, settings=search))
    assert not unsolvable(find(guided_problems(), lambda p: not unsolvable(p), settings=search))
    for kind in ("hash", "repel", "decoy", "zero"):
        assert find(guided_problems(), lambda p, kind=kind: p["guide"][0] == kind, settings=search)["guide"][0] == kind


# -- guide_after ---------------------------------------------------------------------------------------



def _open_plan(guide=None, **options):
    world = GridWorld((-10, -10), (10, 10))
    return plan(UNIT, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid,
                SearchOptions(epsilon=2.0, **options), guide=guide)


def test_guide_after_beyond_the_expansions_needed_never_calls_the_guide():
    plain = _open_plan()
    needed = plain.expansions
    assert needed >= 5
    for after in (needed + 1, needed + 1000, 10**9):
        guide = CountingGuide(2, repelling((6, 3), 5.0))
        res = _open_plan(guide, guide_after=after)
        assert guide.calls == 0, after
        # Untouched by the guide: the very same search.
        assert res.path.tolist() == plain.path.tolist() and res.expansions == plain.expansions
        assert res.cost == plain.cost and res.epsilon == plain.epsilon


def test_guide_after_equal_to_the_expansions_needed_never_calls_the_guide():
    """The search that finds the goal with exactly guide_after expansions is done: asking the guide then
    (for the robot: building the voxel grid and its wavefront) is wasted work."""
    plain = _open_plan()
    guide = CountingGuide(2, repelling((6, 3), 5.0))
    res = _open_plan(guide, guide_after=plain.expansions)
    assert res.expansions == plain.expansions and res.path.tolist() == plain.path.tolist()
    assert guide.calls == 0, f"guide asked for {len(guide.points)} points after the goal was reached"


def test_guide_after_within_the_expansions_needed_calls_the_guide():
    needed = _open_plan().expansions
    for after in (0, 1, needed - 1):
        guide = CountingGuide(2, repelling((6, 3), 5.0))
        res = _open_plan(guide, guide_after=after)
        assert guide.calls >= 1, after
        assert res.cost <= res.epsilon * 9.0 + TOL and res.cost >= 9.0


def test_guide_after_zero_guides_from_the_first_expansion():
    """guide_after=0 adds the guided list at the first expansion (the start's): its four successors come first."""
    guide = CountingGuide(2, hashed(7, 3.0))
    _open_plan(guide, guide_after=0)
    assert guide.calls >= 2
    assert set(guide.points[0:4]) == {(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)}


def test_the_guide_is_asked_once_per_point():
    """A guide is a function of the point: each point's value is computed once, however many neighbours reach it."""
    world = GridWorld((-10, -10), (10, 10))
    guide = CountingGuide(2, repelling((6, 3), 5.0))
    res = plan(UNIT, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid,
               SearchOptions(epsilon=2.0, guide_after=0), guide=guide)
    assert res.expansions >= 5
    assert len(guide.points) == len(set(guide.points))
    # Every successor of every expanded point was asked for once: more points than calls.
    assert len(guide.points) > guide.calls


@pytest.mark.parametrize("eps", [2.0, 5.0])
def test_more_guide_turns_follow_a_perfect_guide_closer_and_keep_the_bound(eps):
    """guide_turns = 4: four guided pops per anchor pop. The U-shaped trap with the exact wavefront guide."""
    world, start, goal = parse(TRAP)
    best = _optimum(world, start, goal)
    results = {}
    for turns in (1, 4):
        results[turns] = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
                              SearchOptions(epsilon=eps, guide_after=0, guide_turns=turns),
                              guide=CountingGuide(2, wavefront(world, goal)))
        check_path(results[turns], UNIT, start, goal, world.cell_free, world.is_motion_valid)
        assert results[turns].cost <= results[turns].epsilon * best + TOL
    assert results[4].expansions <= results[1].expansions
    # One anchor pop in five: little more than the path itself is expanded.
    assert results[4].expansions <= 1.25 * results[4].path_points + 2, (results[4].expansions,
                                                                        results[4].path_points)


def test_the_epsilon_one_search_never_calls_the_guide():
    world = GridWorld((-10, -10), (10, 10))
    guide = CountingGuide(2, repelling((6, 3), 5.0))
    plain = plan(UNIT, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid)
    res = plan(UNIT, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid,
               SearchOptions(epsilon=1.0, guide_after=0), guide=guide)
    assert guide.calls == 0
    assert res.path.tolist() == plain.path.tolist() and res.expansions == plain.expansions
    assert res.cost == 9.0 and res.epsilon == 1.0


def test_plan_learned_passes_the_guide_to_the_initial_matrix():
    """+x rows 3 long overshoot the 3x3 box; the initial matrix of the portfolio is guided too.

        y=2   . . .
        y=1   . # .
        y=0   S # G
    """
    weights = np.ones((4, 3))
    weights[PX] = 3.0
    long_x = UNIT.with_weights(weights)
    world = GridWorld((0, 0), (2, 2), blocked=[(1, 0), (1, 1)])
    guide = CountingGuide(2, hashed(3, 2.0))
    res = plan_learned(long_x, (0, 0), (2, 0), world.is_state_valid, world.is_motion_valid,
                       SearchOptions(epsilon=2.0, guide_after=0), guide=guide)
    assert res.matrix == "initial" and res.cost == 6.0
    check_path(res, UNIT, (0, 0), (2, 0), world.cell_free, world.is_motion_valid)
    # (1, 2) is reachable with unit rows only: the initial matrix consulted the guide.
    assert (1.0, 2.0) in guide.points


# -- mazes ---------------------------------------------------------------------------------------------

def parse(art):
    """Return (world, start, goal) of an ASCII map: top line is the largest y."""
    lines = [line.strip() for line in art.strip().splitlines()]
    height, width = len(lines), len(lines[0])
    free, start, goal = [], None, None
    for row, line in enumerate(lines):
        y = height - 1 - row
        for x, ch in enumerate(line):
            if ch != "#":
                free.append((x, y))
            if ch == "S":
                start = (x, y)
            if ch == "G":
                goal = (x, y)
    return GridWorld((0, 0), (width - 1, height - 1), free=free), start, goal


def wavefront(world, goal):
    """Return the exact 4-connected step count of every free cell to the goal (a perfect guide)."""
    shape = world.occupied.shape
    dist = np.full(shape, np.inf)
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (x + dx, y + dy)
            if 0 <= n[0] < shape[0] and 0 <= n[1] < shape[1] and not world.occupied[n] and dist[n] == np.inf:
                dist[n] = dist[x, y] + 1
                queue.append(n)
    far = np.nanmax(np.where(np.isinf(dist), np.nan, dist)) + 1

    def values(configs):
        idx = np.clip(np.rint(configs).astype(int), 0, np.array(shape) - 1)
        d = dist[idx[:, 0], idx[:, 1]]
        return np.where(np.isinf(d), far, d)
    return values


MAZE = """
#################
#S..#.......#...#
#.#.#.#####.#.#.#
#.#...#...#...#.#
#.#####.#.#####.#
#.....#.#.......#
#####.#.#######.#
#...#.#.....#...#
#.#.#.#####.#.###
#.#...#.....#..G#
#################
"""

# A U-shaped wall open towards S: the L1 heuristic drives the search into the pocket.
TRAP = """
.......................
.......................
.......................
.......#########.......
...............#.......
...............#.......
...............#.......
...............#.......
...S...........#....G..
...............#.......
...............#.......
...............#.......
...............#.......
.......#########.......
.......................
.......................
.......................
"""


def _optimum(world, start, goal):
    return Graph(UNIT, start, goal, world.cell_free, world.is_motion_valid).dijkstra()


@pytest.mark.parametrize("eps", [2.0, 3.0])
@pytest.mark.parametrize("kind", ["repel", "decoy", "huge"])
@pytest.mark.parametrize("art", ["maze", "trap"])
def test_a_misleading_guide_still_finds_the_path_through_a_maze(art, eps, kind):
    world, start, goal = parse({"maze": MAZE, "trap": TRAP}[art])
    best = _optimum(world, start, goal)
    assert math.isfinite(best)
    values = {"repel": repelling(goal, 50.0), "decoy": decoy(start, 50.0),
              "huge": lambda configs: np.full(len(configs), 1e12)}[kind]
    plain = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid, SearchOptions(epsilon=eps))
    guide = CountingGuide(2, values)
    res = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
               SearchOptions(epsilon=eps, guide_after=0), guide=guide)
    assert guide.calls >= 1
    check_path(res, UNIT, start, goal, world.cell_free, world.is_motion_valid)
    assert res.cost <= res.epsilon * best + TOL
    # The anchor list gets every other expansion: at most twice the unguided work (plus the first turn).
    assert res.expansions <= 2 * plain.expansions + 1, (res.expansions, plain.expansions)
    anytime = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
                   SearchOptions(epsilon=eps, anytime=True, guide_after=0), guide=CountingGuide(2, values))
    assert anytime.epsilon == 1.0 and anytime.cost == best


def test_a_misleading_guide_on_an_unsolvable_maze_exhausts():
    world, start, goal = parse(MAZE.replace("#...#.#.....#...#", "#...#.#.....#####"))
    assert math.isinf(_optimum(world, start, goal))
    with pytest.raises(SearchExhaustedError):
        plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
             SearchOptions(epsilon=3.0, guide_after=0), guide=CountingGuide(2, repelling(goal, 50.0)))


@pytest.mark.parametrize("eps", [2.0, 3.0])
def test_a_good_guide_leads_around_the_u_shaped_trap(eps):
    world, start, goal = parse(TRAP)
    best = _optimum(world, start, goal)
    plain = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid, SearchOptions(epsilon=eps))
    guide = CountingGuide(2, wavefront(world, goal))
    guided = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
                  SearchOptions(epsilon=eps, guide_after=0), guide=guide)
    check_path(guided, UNIT, start, goal, world.cell_free, world.is_motion_valid)
    assert guided.cost <= guided.epsilon * best + TOL
    assert guided.expansions < plain.expansions, (guided.expansions, plain.expansions)
    # The perfect guide expands little more than twice the path (alternation with the anchor).
    assert guided.expansions <= 2 * guided.path_points + 2, (guided.expansions, guided.path_points)
    again = plan(UNIT, start, goal, world.is_state_valid, world.is_motion_valid,
                 SearchOptions(epsilon=eps, guide_after=0), guide=CountingGuide(2, wavefront(world, goal)))
    assert again.expansions == guided.expansions and again.path.tolist() == guided.path.tolist()
