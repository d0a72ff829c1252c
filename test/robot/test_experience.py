"""Planning from experience with real Pinocchio/Coal checks: a path learned and asked again, an obstacle added across
it, the local planner joining an end, which search answered."""

import numpy as np
import pytest

from aastar_ros.core import AdaptiveMatrix, InvalidGoalError, InvalidStartError
from aastar_ros.experience import RoadmapStore, edge_key
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.experience import Experience, ExperienceOptions, scene_key
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.scene import Obstacle, Scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path

# A start of around_box_wrist from which no straight motion reaches the two nearest nodes of that task's path.
FAR_START = (-0.43, 0.032, 2.501, 1.069, -1.467, 0.429)


@pytest.fixture(scope="module")
def table(r2, tasks_dir):
    tasks = load_tasks(tasks_dir / "table.yaml")
    return tasks, tasks.scene()


#: A head start no roadmap query here needs up: which planner answers does not depend on the machine's speed.
SURE = ExperienceOptions(plain_first=0, head_start=5.0)


@pytest.fixture()
def experience(r2, tmp_path):
    store = RoadmapStore(tmp_path / "r.sqlite", r2.name, r2.joint_names, log=lambda *a: None)
    yield Experience(store, SURE)
    store.close()


def planner_in(r2, scene, matrix=None):
    return JointSpacePlanner(r2, CollisionChecker(r2, scene, margin=SAFE_MARGIN), matrix)


def assert_sound(r2, scene, result, start, goal):
    """The answer runs from exactly start to exactly goal and passes the dense re-check (contact, margin 0) and
    the planner's own motion check on every segment."""
    path = result.final_path
    assert np.array_equal(path[0], start) and np.array_equal(path[-1], goal)
    report = verify_path(CollisionChecker(r2, scene), path)
    assert report.ok, report.reason
    margin = CollisionChecker(r2, scene, margin=SAFE_MARGIN)
    assert all(margin.is_motion_valid(a, b) for a, b in zip(path[:-1], path[1:]))


def jittered(checker, q, seed):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        out = np.asarray(q) + rng.uniform(-0.1, 0.1, len(q))
        if checker.is_state_valid(out):
            return out
    raise AssertionError("no valid jittered configuration")


def test_a_learned_path_answers_the_same_task_asked_again(r2, table, experience):
    tasks, scene = table
    task = tasks.tasks[1]
    planner = planner_in(r2, scene)
    first = experience.plan(planner, task.start, task.goal, timeout=10.0)
    assert first.extra["answered_by"] == "initial_matrix" and first.expansions > 0
    added = experience.add(first)
    assert added.nodes >= 2 and added.edges >= 1
    start, goal = jittered(planner.checker, task.start, 1), jittered(planner.checker, task.goal, 2)
    again = experience.plan(planner, start, goal, timeout=10.0)
    assert again.extra["answered_by"] == "roadmap" and again.matrix == "roadmap"
    assert_sound(r2, scene, again, start, goal)
    checked = again.extra["roadmap"]["edges_checked"]
    assert checked >= 2 and again.extra["roadmap_nodes"], again.extra
    # Asked once more in the same scene: the stored edges' answers are cached, only the new ends are checked.
    third = experience.plan(planner, start, goal, timeout=10.0)
    assert third.extra["answered_by"] == "roadmap"
    assert third.extra["roadmap"]["edges_checked"] < checked
    assert np.array_equal(third.final_path, again.final_path)


def blocking_ball(r2, scene, path, start, goal):
    """Return a ball on the tool point's route along `path` that blocks it, leaving start and goal valid."""
    frame = r2.model.frames[len(r2.model.frames) - 1].name
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    ends = np.cumsum(seg)
    for frac in (0.4, 0.3, 0.5, 0.6, 0.7):
        at = frac * ends[-1]
        i = int(np.searchsorted(ends, at))
        q = path[i] + (path[i + 1] - path[i]) * (at - (ends[i] - seg[i])) / seg[i]
        ball = Obstacle("ball", "sphere", (0.08,), tuple(float(v) for v in r2.frame_position(q, frame)),
                        (0.0, 0.0, 0.0))
        blocked = Scene(scene.obstacles + (ball,))
        check = CollisionChecker(r2, blocked, margin=SAFE_MARGIN)
        if check.is_state_valid(np.asarray(start)) and check.is_state_valid(np.asarray(goal)) \
                and not verify_path(check, path).ok:
            return blocked
    raise AssertionError("no ball blocks the path")


def test_a_task_asked_again_exactly_goes_along_its_stored_edges_known_valid(r2, table, experience):
    """The same start and goal again: both are nodes, and the answer follows stored edges alone (no candidate edge
    tried). Added with the checker it was planned with, the path's stored edges are known valid in that scene: the
    repeated query checks no edge; in another scene (a part in the gripper) they are unknown and checked."""
    tasks, scene = table
    task = tasks.tasks[1]
    planner = planner_in(r2, scene)
    first = experience.plan(planner, task.start, task.goal, timeout=10.0)
    added = experience.add(first, planner.checker)
    snapshot = experience.store.cached
    path_edges = [edge_key(a, b) for a, b in zip(added.path_nodes[:-1], added.path_nodes[1:])]
    _, known, _ = experience.validity.get((snapshot.generation, scene_key(planner.checker)))
    assert path_edges and all(known.get(k) is True for k in path_edges)
    again = experience.plan(planner, task.start, task.goal, timeout=10.0)
    stats = again.extra["roadmap"]
    assert again.extra["answered_by"] == "roadmap" and stats["stored_route"] == 1
    assert stats["edges_checked"] == 0 and stats["edges_refused"] == 0
    assert set(again.extra["roadmap_edges"]) <= set(snapshot.edges)
    assert_sound(r2, scene, again, np.asarray(task.start), np.asarray(task.goal))
    # The same ends unknown in another scene: the stored edges are checked there, none taken on trust.
    other = planner_in(r2, Scene(scene.obstacles + (Obstacle(name="far", shape="box", params=(0.1, 0.1, 0.1),
                                                               xyz=(3.0, 3.0, 3.0), rpy=(0.0, 0.0, 0.0)),)))
    there = experience.plan(other, task.start, task.goal, timeout=10.0)
    assert there.extra["answered_by"] == "roadmap" and there.extra["roadmap"]["edges_checked"] >= len(
        there.extra["roadmap_edges"])


def test_only_stored_edges_on_the_path_s_own_motions_are_noted_valid(r2, table, experience):
    """note_valid marks an edge whose ends both lie on one motion of the answered path; an edge from a node the
    path was merged onto (off the path by up to the merge radius) stays unknown."""
    tasks, scene = table
    task = tasks.tasks[0]
    planner = planner_in(r2, scene)
    first = experience.plan(planner, task.start, task.goal, timeout=10.0)
    experience.add(first)                                 # no checker: nothing noted
    snapshot = experience.store.cached
    key = (snapshot.generation, scene_key(planner.checker))
    assert not any(experience.validity.get(key)[1].values())
    path = first.final_path
    assert len(path) > 2
    nudged = path.copy()
    nudged[1:-1] += 0.003                                 # within the merge radius: merged onto the same nodes
    added = experience.store.add_path(nudged)
    assert set(added.path_nodes[1:-1]) <= set(snapshot.ids.tolist())   # merged, not created
    assert experience.note_valid(nudged, added, scene_key(planner.checker)) == 0
    again = experience.store.add_path(path)
    marked = experience.note_valid(path, again, scene_key(planner.checker))
    assert marked == len([1 for a, b in zip(again.path_nodes[:-1], again.path_nodes[1:]) if a != b])


def test_an_obstacle_across_the_stored_path_never_gets_a_colliding_answer(r2, table, experience):
    tasks, scene = table
    task = tasks.tasks[0]
    planner = planner_in(r2, scene)
    learned = experience.plan(planner, task.start, task.goal, timeout=10.0)
    experience.add(learned)
    stored = experience.store.snapshot()
    blocked = blocking_ball(r2, scene, learned.final_path, task.start, task.goal)
    after = planner_in(r2, blocked)
    answer = experience.plan(after, task.start, task.goal, timeout=20.0)
    assert_sound(r2, blocked, answer, np.asarray(task.start), np.asarray(task.goal))
    # The refused edges are refused in the new scene only; the store keeps them.
    generation = stored.generation
    _, new_edges, _ = experience.validity.get((generation, scene_key(after.checker)))
    _, old_edges, _ = experience.validity.get((generation, scene_key(planner.checker)))
    refused = [k for k, ok in new_edges.items() if ok is False and k[0] > 0]
    experience.add(answer)
    assert refused and all(k in experience.store.snapshot().edges for k in refused if k in stored.edges)
    assert all(old_edges.get(k) is not False for k in refused)
    # The obstacle goes: the roadmap answers again from what the old scene's checks said.
    back = experience.plan(planner, task.start, task.goal, timeout=10.0)
    assert back.extra["answered_by"] == "roadmap"
    assert_sound(r2, scene, back, np.asarray(task.start), np.asarray(task.goal))


def test_the_local_planner_joins_an_end_no_straight_motion_reaches(r2, table, tmp_path):
    tasks, scene = table
    task = tasks.tasks[1]
    store = RoadmapStore(tmp_path / "r.sqlite", r2.name, r2.joint_names, log=lambda *a: None)
    experience = Experience(store, ExperienceOptions(end_neighbors=2, plain_first=0, head_start=5.0))
    planner = planner_in(r2, scene)
    experience.add(experience.plan(planner, task.start, task.goal, timeout=10.0))
    start = np.array(FAR_START)
    answer = experience.plan(planner, start, task.goal, timeout=10.0)
    stats = answer.extra["roadmap"]
    assert answer.extra["answered_by"] == "roadmap", answer.extra
    assert stats["local_searches"] >= 1 and stats["local_expansions"] >= 1 and stats["edges_refused"] >= 2
    assert answer.expansions == stats["local_expansions"] + answer.extra["plain_expansions"]
    assert_sound(r2, scene, answer, start, np.asarray(task.goal))
    store.close()


def test_which_search_answered_and_what_an_empty_roadmap_leaves_to_it(r2, table, experience):
    tasks, scene = table
    task = tasks.tasks[1]
    plain = experience.plan(planner_in(r2, scene), task.start, task.goal, timeout=10.0)
    assert plain.extra["answered_by"] == "initial_matrix" and not plain.extra["roadmap"].get("edges_checked")
    unit = JointSpacePlanner.unit_matrix(r2, 0.1)
    heavier = AdaptiveMatrix(unit.base_moves, unit.base_costs, np.where(np.arange(12)[:, None] == 0, 2.0, 1.0)
                             * np.ones((12, 7)), names=unit.names)
    learned = experience.plan(planner_in(r2, scene, heavier), task.start, task.goal, timeout=10.0)
    assert learned.extra["answered_by"] in ("learned_matrix", "initial_matrix")
    assert learned.extra["answered_by"] == ("initial_matrix" if learned.matrix == "initial" else "learned_matrix")
    # A straight motion needs no roadmap: the search's first expansion answers.
    free = experience.plan(planner_in(r2, Scene()), tasks.tasks[1].start, tasks.tasks[1].goal, timeout=10.0)
    assert free.extra["answered_by"] == "initial_matrix" and free.expansions == 1


def test_bad_ends_are_explained_before_any_roadmap_work(r2, table, experience):
    tasks, scene = table
    planner = planner_in(r2, scene)
    inside = (0.0, 1.2, 0.6, 0.0, 0.9, 0.0)   # the arm down in the table
    assert planner.checker.explain(inside)
    with pytest.raises(InvalidStartError, match="start is not a valid state: .*"):
        experience.plan(planner, inside, tasks.tasks[1].goal)
    with pytest.raises(InvalidGoalError, match="goal is not a valid state: .*"):
        experience.plan(planner, tasks.tasks[1].start, inside)


def test_marker_points_are_the_tool_points_of_the_nodes(r2, table, experience):
    tasks, scene = table
    experience.add(experience.plan(planner_in(r2, scene), tasks.tasks[1].start, tasks.tasks[1].goal))
    ids, points, segments = experience.tool_points(r2)
    snap = experience.store.snapshot()
    frame = r2.model.frames[len(r2.model.frames) - 1].name
    assert len(ids) == snap.node_count == len(points) and len(segments) == snap.edge_count
    for node, p in zip(ids.tolist(), points):
        assert np.allclose(p, r2.frame_position(snap.position(node), frame))
    a, b = next(iter(snap.edges))
    assert any(np.allclose(s, [points[snap.row[a]], points[snap.row[b]]]) for s in segments)
    assert edge_key(b, a) == (a, b)


def test_a_familiar_task_goes_to_the_roadmap_first_and_a_new_one_to_the_search(r2, table, tmp_path):
    tasks, scene = table
    task = tasks.tasks[1]
    planner = planner_in(r2, scene)
    store = RoadmapStore(tmp_path / "f.sqlite", r2.name, r2.joint_names, log=lambda *a: None)
    experience = Experience(store, ExperienceOptions(plain_first=50, head_start=5.0, familiar_radius=0.1))
    experience.add(experience.plan(planner, task.start, task.goal, timeout=10.0))
    start, goal = jittered(planner.checker, task.start, 1), jittered(planner.checker, task.goal, 2)
    assert np.max(np.abs(start - task.start)) <= 0.1 and np.max(np.abs(goal - task.goal)) <= 0.1
    again = experience.plan(planner, start, goal, timeout=10.0)
    # Both ends within 0.1 rad of stored nodes: the roadmap answers before the plain search has expanded anything.
    assert again.extra["answered_by"] == "roadmap" and again.extra["plain_expansions"] == 0
    assert_sound(r2, scene, again, start, goal)
    # A goal far from every node: the plain search makes its first expansions alone, as without the option.
    other = tasks.tasks[3]
    assert min(np.max(np.abs(store.snapshot().positions - np.asarray(other.goal)), axis=1)) > 0.1
    assert not experience._familiar(planner, task.start, other.goal)
    assert experience._familiar(planner, start, goal)
    store.close()


def test_bad_options_are_refused():
    for field, value, words in (("share", 1.0, "share must be in"), ("head_start", -1.0, "head_start"),
                                ("familiar_radius", -0.1, "familiar_radius"),
                                ("local_expansions", 0, "local_expansions"), ("local_attempts", -1, "local_attempts")):
        with pytest.raises(ValueError, match=words):
            ExperienceOptions(**{field: value})


def test_a_waypoint_on_a_joint_limit_passes_the_dense_check(r2):
    """A roadmap node may sit exactly on a joint limit (the jitter of a benchmark clips to it): the dense re-check
    samples the waypoint itself, not q0 + (q1 - q0), which rounds to one ulp beyond the limit here."""
    checker = CollisionChecker(r2, Scene())
    q0 = np.array([0.0, 0.3, 1.2, 0.0, -1.772, 0.0])
    q1 = q0.copy()
    q1[4] = r2.upper[4]
    assert q0[4] + (q1[4] - q0[4]) > r2.upper[4], "the rounding this test is about"
    assert checker.is_state_valid(q1) and checker.is_state_valid(q0)
    report = verify_path(checker, np.array([q0, q1]))
    assert report.ok, report.reason
