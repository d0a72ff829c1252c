"""The roadmap graph: merging, subdividing, eviction and the lazy graph search, on hand-built roadmaps with exact
answers and against brute-force oracles."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import InvalidInputError
from aastar_ros.experience import (GOAL, START, Change, QueryGraph, Roadmap, RoadmapOptions, Usage, component,
                                   edge_key, eviction_order, lazy_shortest_path, merge_path, shortest_path)
from aastar_ros.experience.roadmap import plan_eviction, subdivide
from aastar_ros.experience.search import check_order

PROPERTY = settings(derandomize=True, max_examples=80, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def roadmap(nodes, edges=(), options=RoadmapOptions(), usage=None):
    """A 2-D roadmap from {id: (x, y)} and [(a, b)], edge lengths Euclidean."""
    nodes = {i: np.array(q, dtype=float) for i, q in nodes.items()}
    lengths = {edge_key(a, b): float(np.linalg.norm(nodes[a] - nodes[b])) for a, b in edges}
    return Roadmap(2, nodes, lengths, node_usage=usage, options=options)


def drive(search, valid):
    """Run a lazy search; answer each request with valid(u, v); return (result, requests)."""
    asked = []
    try:
        request = next(search)
        while True:
            asked.append(request)
            request = search.send(valid(*request))
    except StopIteration as stop:
        return stop.value, asked


# -- merging ---------------------------------------------------------------------------------------------------


def test_points_within_the_radius_become_the_node_and_others_new_nodes():
    rm = roadmap({1: (0, 0), 2: (1, 0)})
    plan = merge_path(rm, [(0.04, -0.04), (0.5, 0.0), (0.5, 0.03), (0.97, 0.02), (2, 0)], radius=0.05)
    # (0.5, 0.03) is within 0.05 of the new node (0.5, 0): it repeats it and drops out.
    assert plan.sequence == (("node", 1), ("new", 0), ("node", 2), ("new", 1))
    assert np.array_equal(np.array(plan.new_points), [[0.5, 0.0], [2.0, 0.0]])
    assert [(a, b) for a, b, _ in plan.edges] == [(("node", 1), ("new", 0)), (("new", 0), ("node", 2)),
                                                  (("node", 2), ("new", 1))]
    assert [round(d, 12) for *_, d in plan.edges] == [0.5, 0.5, 1.0]   # lengths between the nodes' own positions


def test_merging_uses_the_largest_joint_difference_and_the_nearest_node():
    rm = roadmap({1: (0, 0), 2: (0.09, 0)})
    # inf-norm 0.049 to node 1 (L2 0.0693): merged; the nearer of two nodes wins.
    assert merge_path(rm, [(0.049, 0.049)], 0.05).sequence == (("node", 1),)
    assert merge_path(rm, [(0.06, 0.0)], 0.05).sequence == (("node", 2),)
    assert merge_path(rm, [(0.0, 0.05)], 0.05).sequence == (("new", 0),)   # exactly the radius: not closer


def test_a_path_that_returns_to_its_own_point_reuses_it():
    rm = roadmap({})
    plan = merge_path(rm, [(0, 0), (1, 0), (0.01, 0.01)], 0.05)
    assert plan.sequence == (("new", 0), ("new", 1), ("new", 0)) and len(plan.new_points) == 2


def test_long_segments_are_split_into_equal_pieces():
    out = subdivide(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.2]]), 0.3)
    assert np.allclose(out, [[0, 0], [0.25, 0], [0.5, 0], [0.75, 0], [1, 0], [1, 0.2]])
    assert len(merge_path(roadmap({}), [(0, 0), (1, 0)], 0.05, max_edge_length=0.5).new_points) == 3


def test_bad_paths_and_options_are_refused():
    with pytest.raises(InvalidInputError, match=r"shape \(n, 2\)"):
        merge_path(roadmap({}), [(0, 0, 0)], 0.05)
    with pytest.raises(InvalidInputError, match="non-finite"):
        merge_path(roadmap({}), [(0, math.nan)], 0.05)
    for field, value in (("merge_radius", 0.0), ("max_nodes", 1), ("evict_to", 0.0), ("candidate_penalty", 0.5),
                         ("neighbors", -1), ("max_edges", 0), ("connect_radius", math.nan)):
        with pytest.raises(InvalidInputError, match=f"RoadmapOptions.{field}"):
            RoadmapOptions(**{field: value})


def greedy_oracle(existing, points, radius):
    """Sequential merge, written plainly: nearest node (existing or new) by the largest coordinate difference."""
    nodes = [("node", i, np.array(q)) for i, q in existing.items()]
    sequence, new = [], 0
    for q in points:
        dist = [float(np.max(np.abs(p - q))) for *_, p in nodes]
        j = int(np.argmin(dist)) if dist else -1
        if j >= 0 and dist[j] < radius:
            ref = nodes[j][:2]
        else:
            ref = ("new", new)
            nodes.append(("new", new, np.array(q)))
            new += 1
        if not sequence or sequence[-1] != ref:
            sequence.append(ref)
    return tuple(sequence)


coordinate = st.floats(-1.0, 1.0, allow_nan=False).map(lambda v: round(v, 4))
point = st.tuples(coordinate, coordinate)


@PROPERTY
@given(existing=st.lists(point, max_size=12, unique=True), path=st.lists(point, min_size=1, max_size=20),
       radius=st.sampled_from([0.05, 0.2, 0.5]))
def test_merge_matches_the_sequential_oracle_and_keeps_nodes_apart(existing, path, radius):
    # The existing nodes obey the rule themselves: build them by merging too.
    base = Roadmap(2)
    nodes = {}
    for q in existing:
        if base.merge_target(q, radius) is None and all(np.max(np.abs(np.array(q) - p)) >= radius
                                                        for p in nodes.values()):
            nodes[len(nodes) + 1] = np.array(q, dtype=float)
    rm = roadmap(nodes)
    plan = merge_path(rm, path, radius)
    expected = greedy_oracle(nodes, [np.array(q, dtype=float) for q in path], radius)
    # Ties in distance are measure-zero for these grids; compare exactly.
    assert plan.sequence == expected
    everything = list(nodes.values()) + list(plan.new_points)
    for a, b in itertools.combinations(everything, 2):
        assert np.max(np.abs(a - b)) >= radius
    refs = {("node", i): q for i, q in nodes.items()} | {("new", j): q for j, q in enumerate(plan.new_points)}
    for q in path:
        assert min(np.max(np.abs(refs[r] - np.array(q))) for r in plan.sequence) < radius


# -- eviction --------------------------------------------------------------------------------------------------


def test_eviction_takes_the_least_recently_then_least_used_nodes():
    usage = {1: Usage(5, 3), 2: Usage(1, 3), 3: Usage(9, 1), 4: Usage(0, 7), 5: Usage(2, 7)}
    opts = RoadmapOptions(max_nodes=3, evict_to=2 / 3)
    rm = roadmap({i: (i, 0) for i in usage}, [(1, 2), (2, 3), (3, 4), (4, 5)], opts, usage)
    assert eviction_order(rm) == [3, 2, 1, 4, 5]
    assert plan_eviction(rm) == (frozenset({3, 2, 1}), frozenset())
    assert plan_eviction(rm, protected_nodes={2}) == (frozenset({3, 1, 4}), frozenset())
    after = rm.apply(Change(removed_nodes=frozenset({3, 2, 1})))
    assert after.node_count == 2 and after.edges == {(4, 5): 1.0}


def test_edges_above_their_cap_go_least_recently_used_first():
    opts = RoadmapOptions(max_nodes=100, max_edges=2, evict_to=1.0)
    nodes = {i: (i, 0) for i in range(1, 5)}
    rm = Roadmap(2, {i: np.array(q, float) for i, q in nodes.items()},
                 {(1, 2): 1.0, (2, 3): 1.0, (3, 4): 1.0, (1, 4): 3.0},
                 edge_usage={(1, 2): Usage(3, 4), (2, 3): Usage(1, 1), (3, 4): Usage(2, 1), (1, 4): Usage(0, 9)},
                 options=opts)
    assert plan_eviction(rm) == (frozenset(), frozenset({(2, 3), (3, 4)}))
    assert plan_eviction(rm, protected_edges={(2, 3)}) == (frozenset(), frozenset({(3, 4), (1, 2)}))


@PROPERTY
@given(usage=st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=2, max_size=15),
       cap=st.integers(2, 10), keep=st.sampled_from([0.5, 0.9, 1.0]), data=st.data())
def test_eviction_matches_a_sort_by_usage(usage, cap, keep, data):
    nodes = {i + 1: (float(i), 0.0) for i in range(len(usage))}
    use = {i + 1: Usage(u, t) for i, (u, t) in enumerate(usage)}
    protected = set(data.draw(st.lists(st.sampled_from(sorted(nodes)), max_size=3)))
    rm = roadmap(nodes, [], RoadmapOptions(max_nodes=cap, evict_to=keep), use)
    gone, _ = plan_eviction(rm, protected)
    if len(nodes) <= cap:
        assert gone == frozenset()
        return
    target = max(1, int(cap * keep))
    order = [i for i in sorted(nodes, key=lambda i: (use[i].last_used, use[i].uses, i)) if i not in protected]
    assert gone == frozenset(order[:len(nodes) - target])
    assert not gone & protected


# -- graph search ----------------------------------------------------------------------------------------------


def square():
    """    4 ---- 3
           |      |
           1 ---- 2      a unit square of stored edges, START left of 1, GOAL right of 3."""
    opts = RoadmapOptions(neighbors=0, candidate_penalty=2.0)
    rm = roadmap({1: (0, 0), 2: (1, 0), 3: (1, 1), 4: (0, 1)}, [(1, 2), (2, 3), (3, 4), (4, 1)], opts)
    return QueryGraph(rm, (-0.5, 0.0), (1.5, 1.0), end_neighbors=1)


def test_the_lazy_search_checks_the_ends_first_and_goes_round_a_refused_edge():
    graph = square()
    assert graph.kind(START, 1) == "candidate" and graph.kind(1, 2) == "stored" and graph.kind(1, 3) == "candidate"
    known = {}
    result, asked = drive(lazy_shortest_path(graph, known), lambda u, v: edge_key(u, v) != (2, 3))
    # Weights: START-1 and 3-GOAL are candidates (0.5 * 2), the stored edges are 1 each; 1-2-3 and 1-4-3 tie,
    # and the first found (through 2) is refused at 2-3, so the answer goes round through 4.
    assert result == ([START, 1, 4, 3, GOAL], pytest.approx(4.0))
    assert asked == [(START, 1), (3, GOAL), (1, 2), (2, 3), (1, 4), (4, 3)]
    assert known[(2, 3)] is False and known[(1, 4)] is True
    # Asked again with what is known: no request, the same path.
    assert drive(lazy_shortest_path(graph, known), lambda u, v: pytest.fail("nothing left to check")) == (result, [])


def test_no_path_when_every_way_is_refused_and_the_component_shows_why():
    graph = square()
    known = {}
    result, asked = drive(lazy_shortest_path(graph, known), lambda u, v: edge_key(u, v) not in {(2, 3), (3, 4)})
    assert result is None
    assert asked == [(START, 1), (3, GOAL), (1, 2), (2, 3), (1, 4), (4, 3)]
    assert component(graph, START, known) == {START, 1, 2, 4}
    assert len(asked) == len(set(asked)), "an edge was asked twice"


def test_a_local_edge_replaces_a_refused_connection():
    graph = square()
    known = {edge_key(START, 1): False}
    assert drive(lazy_shortest_path(graph, known), lambda u, v: True)[0] is None
    graph.add_local(START, 4, np.array([(-0.5, 0.0), (-0.5, 1.0), (0.0, 1.0)]))
    assert graph.kind(4, START) == "local"
    result, asked = drive(lazy_shortest_path(graph, known), lambda u, v: True)
    assert result[0] == [START, 4, 3, GOAL] and result[1] == pytest.approx(1.5 + 1 + 1.0)
    assert (START, 4) not in asked and (4, START) not in asked   # local edges are valid
    assert np.allclose(graph.expand(result[0]), [(-0.5, 0), (-0.5, 1), (0, 1), (1, 1), (1.5, 1)])


def test_candidate_edges_join_near_nodes_within_the_radius_only():
    opts = RoadmapOptions(neighbors=2, connect_radius=1.5, candidate_penalty=1.0)
    rm = roadmap({1: (0, 0), 2: (1, 0), 3: (2, 0), 4: (5, 0)}, [], opts)
    assert rm.candidates(2) == ((1, 1.0), (3, 1.0)) or rm.candidates(2) == ((3, 1.0), (1, 1.0))
    assert rm.candidates(4) == ()
    graph = QueryGraph(rm, (-1, 0), (2.5, 0), end_neighbors=1)
    result, _ = drive(lazy_shortest_path(graph, {}), lambda u, v: True)
    assert result == ([START, 1, 2, 3, GOAL], pytest.approx(3.5))
    assert shortest_path(QueryGraph(rm, (-1, 0), (5.5, 0), end_neighbors=1), START, GOAL) is None


def test_checks_alternate_from_both_ends():
    assert check_order([1, 2, 3, 4, 5]) == [1, 5, 2, 4, 3]
    assert check_order([]) == []


def oracle_distance(graph: QueryGraph, valid) -> float:
    """Floyd-Warshall over every edge of the query graph that `valid` accepts (or that is local)."""
    nodes = [START, GOAL] + [int(i) for i in graph.roadmap.ids]
    index = {u: k for k, u in enumerate(nodes)}
    n = len(nodes)
    dist = np.full((n, n), math.inf)
    np.fill_diagonal(dist, 0.0)
    for u in nodes:
        for v, w in graph.neighbors(u):
            if graph.kind(u, v) == "local" or valid(u, v):
                dist[index[u], index[v]] = min(dist[index[u], index[v]], w)
    for k in range(n):
        dist = np.minimum(dist, dist[:, k:k + 1] + dist[k:k + 1, :])
    return float(dist[index[START], index[GOAL]])


@PROPERTY
@given(points=st.lists(point, min_size=1, max_size=14, unique=True), data=st.data(),
       neighbors=st.integers(0, 4), penalty=st.sampled_from([1.0, 1.5, 3.0]), epsilon=st.sampled_from([1.0, 1.5]))
def test_the_lazy_search_finds_the_shortest_valid_path_of_the_oracle(points, data, neighbors, penalty, epsilon):
    opts = RoadmapOptions(neighbors=neighbors, connect_radius=1.0, candidate_penalty=penalty)
    nodes = {i + 1: q for i, q in enumerate(points)}
    pairs = list(itertools.combinations(sorted(nodes), 2))
    stored = data.draw(st.lists(st.sampled_from(pairs), max_size=20, unique=True)) if pairs else []
    graph = QueryGraph(roadmap(nodes, stored, opts), data.draw(point), data.draw(point),
                       end_neighbors=data.draw(st.integers(1, 3)))
    bad = set(data.draw(st.lists(st.sampled_from(pairs + [edge_key(START, i) for i in nodes]
                                                 + [edge_key(GOAL, i) for i in nodes]), max_size=12)))

    def valid(u, v):
        return edge_key(u, v) not in bad

    result, asked = drive(lazy_shortest_path(graph, {}, epsilon=epsilon), valid)
    best = oracle_distance(graph, valid)
    if math.isinf(best):
        assert result is None
    else:
        path, weight = result
        if epsilon == 1.0:
            assert weight == pytest.approx(best, rel=1e-9, abs=1e-12)
        else:   # weighted A*: within epsilon of the shortest
            assert best - 1e-9 <= weight <= epsilon * best + 1e-9
        assert path[0] == START and path[-1] == GOAL
        assert all(valid(u, v) for u, v in zip(path[:-1], path[1:]))
        total = sum(dict(graph.neighbors(u))[v] for u, v in zip(path[:-1], path[1:]))
        assert total == pytest.approx(weight)
    assert len({edge_key(*e) for e in asked}) == len(asked), "an edge was asked twice"


@PROPERTY
@given(points=st.lists(point, min_size=2, max_size=16, unique=True), more=st.lists(point, max_size=4),
       data=st.data())
def test_candidate_lists_carried_over_a_change_equal_fresh_ones(points, more, data):
    opts = RoadmapOptions(neighbors=3, connect_radius=0.8)
    nodes = {i + 1: q for i, q in enumerate(points)}
    old = roadmap(nodes, [], opts)
    for u in nodes:
        old.candidates(u)
    removed = frozenset(data.draw(st.lists(st.sampled_from(sorted(nodes)), max_size=3)))
    added = {100 + j: np.array(q, dtype=float) for j, q in enumerate(more)}
    new = old.apply(Change(added_nodes=added, removed_nodes=removed))
    fresh = new.with_options(opts)
    for u in new.row:
        assert sorted(new.candidates(u)) == sorted(fresh.candidates(u)), u


@pytest.mark.parametrize("flat_min", [512, 3], ids=["default", "flattened-often"])
def test_a_change_applied_in_place_gives_the_roadmap_built_again(monkeypatch, flat_min):
    """Roadmap.apply shares what a change does not touch when its new ids are above the held ones (_applied:
    Layered maps, a row buffer grown in place); the result must equal the roadmap built from scratch
    (_rebuilt), over random changes, with the maps' deltas kept long and flattened often; a second change of
    an older snapshot (whose buffer another one grew) too, and no snapshot changes."""
    import random

    from aastar_ros.experience.roadmap import Change, Layered, Roadmap, Usage, edge_key

    monkeypatch.setattr(Layered, "FLAT_MIN", flat_min)

    rng, pick = np.random.default_rng(21), random.Random(21)
    nodes = {i: rng.uniform(-1, 1, 3) for i in range(1, 41)}
    edges = {edge_key(i, i + 1): 0.5 for i in range(1, 40)}
    road = Roadmap(3, nodes, edges, {i: Usage(1, 1) for i in nodes}, {k: Usage(1, 1) for k in edges}, 1, "g", 1)
    next_id, fast = 41, 0
    for step in range(300):
        held = road.ids.tolist()
        removed = frozenset(pick.sample(held, min(len(held), pick.randrange(0, 4)))) if step % 3 == 0 else frozenset()
        added = {next_id + j: rng.uniform(-1, 1, 3) for j in range(pick.randrange(0, 4))}
        next_id += len(added) + pick.randrange(0, 2)
        alive = [i for i in held if i not in removed] + list(added)
        added_edges = {}
        for _ in range(pick.randrange(0, 5)):
            if len(alive) >= 2:
                a, b = pick.sample(alive, 2)
                added_edges[edge_key(a, b)] = float(rng.uniform(0.1, 2.0))
        old_edges = list(road.edges)
        removed_edges = frozenset(pick.sample(old_edges, min(len(old_edges), pick.randrange(0, 3))))
        node_usage = {i: Usage(pick.randrange(1, 9), step) for i in pick.sample(alive, min(len(alive), 3))}
        node_usage[10 ** 6] = Usage(1, step)   # a node that is not there: no usage kept for it
        edge_usage = {k: Usage(pick.randrange(1, 9), step) for k in list(added_edges)[:2] + old_edges[:2]}
        change = Change(added_nodes=added, removed_nodes=removed, added_edges=added_edges,
                        removed_edges=removed_edges, node_usage=node_usage, edge_usage=edge_usage, tick=step + 2,
                        paths_added=1)
        quick, slow = road._applied(change), road._rebuilt(change)
        assert quick is not None
        fast += 1
        assert np.array_equal(quick.ids, slow.ids) and np.array_equal(quick.positions, slow.positions)
        assert quick.row == slow.row and quick.edges == slow.edges and quick.adjacency == slow.adjacency
        assert quick.node_usage == slow.node_usage and quick.edge_usage == slow.edge_usage
        assert (quick.tick, quick.paths_added, quick.generation) == (slow.tick, slow.paths_added, slow.generation)
        prev = road
        before = ({u: dict(v) for u, v in prev.adjacency.items()}, dict(prev.edges), dict(prev.node_usage),
                  prev.ids.copy(), prev.positions.copy())
        road = road.apply(change)
        assert road.nearest(rng.uniform(-1, 1, 3), 1) or road.node_count == 0
        if step % 5 == 4 and not removed:
            # The older snapshot changed again: its rows' buffer now ends at another snapshot's rows.
            other = Change(added_nodes={next_id: rng.uniform(-1, 1, 3)}, paths_added=1)
            branch, rebuilt = prev.apply(other), prev._rebuilt(other)
            assert np.array_equal(branch.ids, rebuilt.ids) and np.array_equal(branch.positions, rebuilt.positions)
            assert branch.row == rebuilt.row and branch.adjacency == rebuilt.adjacency
            assert np.array_equal(road.ids, slow.ids) and np.array_equal(road.positions, slow.positions)
        after = ({u: dict(v) for u, v in prev.adjacency.items()}, dict(prev.edges), dict(prev.node_usage))
        assert after == before[:3], "applying a change altered the snapshot it was applied to"
        assert np.array_equal(prev.ids, before[3]) and np.array_equal(prev.positions, before[4])
    assert fast == 300
    # An id not above the held ones is built again.
    assert road._applied(Change(added_nodes={int(road.ids[0]) - 1 if road.ids[0] > 1 else 0: np.zeros(3)})) is None


@PROPERTY
@given(st.lists(st.tuples(st.dictionaries(st.integers(0, 30), st.integers()), st.sets(st.integers(0, 30))),
                max_size=40),
       st.integers(0, 6))
def test_a_layered_map_reads_as_the_dict_it_stands_for(changes, flat_min):
    """Layered.changed against a plain dict changed the same way (removals, then sets), the deltas flattened
    early and late; every older mapping stays as it was."""
    from aastar_ros.experience.roadmap import Layered

    class Small(Layered):
        FLAT_MIN = flat_min

    layered, oracle, history = Small({}), {}, []
    for sets, removed in changes:
        for key in removed:
            oracle.pop(key, None)
        oracle.update(sets)
        layered = layered.changed(sets, removed)
        history.append((layered, dict(oracle)))
        assert len(layered) == len(oracle) and dict(layered.items()) == oracle and set(layered) == set(oracle)
        for key in range(-1, 32):
            assert (key in layered) == (key in oracle) and layered.get(key, "none") == oracle.get(key, "none")
    for old, seen in history:
        assert dict(old.items()) == seen


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 90), k=st.integers(1, 12),
       p=st.sampled_from([2, np.inf]), radius=st.sampled_from([math.inf, 0.3, 0.8]))
def test_the_first_nearest_queries_without_a_tree_answer_as_the_tree(seed, n, k, p, radius):
    """A snapshot's first BRUTE_QUERIES queries (distances to every node) and the kd-tree's answers agree: the
    same distances, the same nodes (random positions: no ties)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    road = Roadmap(3, {i: rng.uniform(-1, 1, 3) for i in range(1, n + 1)})
    truth = cKDTree(road.positions)
    for j, q in enumerate(rng.uniform(-1.2, 1.2, (Roadmap.BRUTE_QUERIES + 2, 3))):
        got = road.nearest(q, k, radius, p)
        assert (road._tree is None) == (j < Roadmap.BRUTE_QUERIES)   # the query after them builds the tree
        d, i = truth.query(q, k=min(k, n), p=p, distance_upper_bound=radius)
        want = [(float(a), int(road.ids[b])) for a, b in zip(np.atleast_1d(d), np.atleast_1d(i)) if b < n]
        assert [u for _, u in got] == [u for _, u in want]
        assert np.allclose([a for a, _ in got], [a for a, _ in want], rtol=0, atol=1e-12)


def test_a_change_keeps_the_nearest_node_index_it_can(monkeypatch):
    """A change that moves no row keeps the kd-tree; one that only adds rows to a large roadmap (from
    GROWN_INDEX_MIN nodes) gets the old tree and one over the new rows (GrownIndex); a removal, or a small
    roadmap, builds the tree whole at its first query. Every one answers as a kd-tree over all rows."""
    from scipy.spatial import cKDTree

    from aastar_ros.experience.roadmap import GrownIndex

    rng = np.random.default_rng(5)
    nodes = {i: rng.uniform(-1, 1, 3) for i in range(1, 61)}
    road = Roadmap(3, nodes, {edge_key(i, i + 1): 0.3 for i in range(1, 60)})
    road._kdtree()   # the tree that queries after the first BRUTE_QUERIES build

    def answers_right(r):
        truth = cKDTree(r.positions)
        for q in rng.uniform(-1, 1, (20, 3)):
            d, i = truth.query(q, k=3)
            assert [u for _, u in r.nearest(q, 3)] == [int(r.ids[j]) for j in i]

    counted = road.apply(Change(node_usage={5: Usage(2, 3)}, edge_usage={(5, 6): Usage(2, 3)}, tick=3))
    assert counted._tree is road._tree
    answers_right(counted)
    small = road.apply(Change(added_nodes={61: rng.uniform(-1, 1, 3)}))
    assert small._tree is None
    answers_right(small)
    monkeypatch.setattr(Roadmap, "GROWN_INDEX_MIN", 10)
    grown = road.apply(Change(added_nodes={61 + j: rng.uniform(-1, 1, 3) for j in range(7)},
                              added_edges={(60, 61): 0.2}))
    assert isinstance(grown._tree, GrownIndex) and grown._tree.base is road._tree
    answers_right(grown)
    cut = grown.apply(Change(removed_nodes=frozenset({3})))
    assert cut._tree is None
    answers_right(cut)
