"""Bodies attached to robot links (carried parts): checked as parts of the robot by both backends, in the lever-arm
bound that sets the motion sampling, named in the explanations, moved between the world and a link."""

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros.core import native
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.errors import SceneError
from aastar_ros.robot.experience import scene_key
from aastar_ros.robot.scene import (AttachedBody, Obstacle, Scene, UnknownLinkError, attached_pair_checked,
                                    check_attached_links, load_scene)

BACKENDS = ["python"] + (["native"] if native.available() else [])

#: A 0.6 m bar on the tool (load_point), along the tool's z axis; at q = 0 the tool points up at z = 1.88 m.
BAR = Obstacle("bar", "box", (0.06, 0.06, 0.6), (0.0, 0.0, 0.3), (0.0, 0.0, 0.0))
#: A plate 0.25 m above the tool at q = 0: the arm clears it, the bar does not.
PLATE = Obstacle("plate", "box", (0.4, 0.4, 0.05), (0.0, 0.0, 2.2), (0.0, 0.0, 0.0))
Q0 = np.zeros(6)


def carried(*obstacles, touch=("link_6",), link="load_point", shapes=(BAR,)):
    return Scene(tuple(obstacles), attached=(AttachedBody("bar", link, tuple(shapes), tuple(touch)),))


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_part_collides_where_the_arm_does_not_and_the_explanation_names_it(r2, backend):
    empty = CollisionChecker(r2, Scene((PLATE,)), backend=backend)
    loaded = CollisionChecker(r2, carried(PLATE), backend=backend)
    assert empty.is_state_valid(Q0) and empty.explain(Q0) is None
    assert not loaded.is_state_valid(Q0)
    assert loaded.explain(Q0) == "attached part 'bar' on link 'load_point' touches obstacle 'plate'"
    (contact,) = loaded.contacts(Q0)
    assert (contact.body_1, contact.body_2, contact.obstacle, contact.attached_link) == ("bar", "plate", True,
                                                                                        "load_point")
    assert loaded.colliding_pairs(Q0) == [("attached part 'bar' on link 'load_point'", "obstacle 'plate'")]
    # Bent down by joint 3, the tool leaves the plate: the part is free too.
    q = np.array([0.0, 0.0, 1.2, 0.0, 0.0, 0.0])
    assert loaded.is_state_valid(q) and empty.is_state_valid(q)
    # The motion between them: the empty gripper's motion passes, the carried part's is refused.
    assert empty.is_motion_valid(q, Q0 + [0, 0, 0.3, 0, 0, 0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_margin_applies_to_the_part_and_the_text_says_how_close(r2, backend):
    plate = Obstacle("plate", "box", (0.4, 0.4, 0.05), (0.0, 0.0, 2.48 + 0.025 + 0.005), (0.0, 0.0, 0.0))
    touching = CollisionChecker(r2, carried(plate), backend=backend)
    assert touching.is_state_valid(Q0)          # 5 mm above the bar's end
    kept = CollisionChecker(r2, carried(plate), margin=SAFE_MARGIN, backend=backend)
    assert not kept.is_state_valid(Q0)
    assert kept.explain(Q0) == ("attached part 'bar' on link 'load_point' is 0.005 m from obstacle 'plate', inside "
                                "the 0.011 m safety margin")


@pytest.mark.parametrize("backend", BACKENDS)
def test_touch_links_and_the_own_link_are_not_checked_other_links_are(r2, backend):
    # A part reaching back through link_6 and link_5: touch links say which links may touch it.
    back = Obstacle("bar", "box", (0.06, 0.06, 0.5), (0.0, 0.0, -0.2), (0.0, 0.0, 0.0))
    free = CollisionChecker(r2, carried(shapes=(back,), touch=("link_6", "link_5", "link_4")), backend=backend)
    assert free.is_state_valid(Q0)
    hit = CollisionChecker(r2, carried(shapes=(back,), touch=("link_6",)), backend=backend)
    assert not hit.is_state_valid(Q0)
    assert {c.body_2 for c in hit.contacts(Q0)} <= {"link_5", "link_4"}
    assert all(c.attached_link == "load_point" and not c.obstacle for c in hit.contacts(Q0))
    assert hit.explain(Q0).startswith("attached part 'bar' on link 'load_point' touches link_")


def test_the_pairs_of_an_attached_body(r2):
    base = CollisionChecker(r2, Scene((PLATE,)), backend="python")
    loaded = CollisionChecker(r2, carried(PLATE), backend="python")
    # one pair with the plate, one with each of the 7 robot geometries but link_6 (a touch link)
    assert loaded.pair_count - base.pair_count == 1 + 6
    labels = loaded._pair_labels[base.pair_count:]
    assert ("bar", "plate", True, "load_point", None) in labels
    assert {b for a, b, obstacle, _, _ in labels if not obstacle} == {"base_link", "link_1", "link_2", "link_3",
                                                                     "link_4", "link_5"}


def test_the_lever_arms_bound_the_part_s_points(r2):
    """How far any point moves per rad sets the motion sampling: it must hold for the part's corners too."""
    long_bar = Obstacle("bar", "box", (0.05, 0.05, 1.2), (0.0, 0.0, 0.6), (0.0, 0.0, 0.0))
    without = CollisionChecker(r2, Scene(), backend="python").levers
    levers = CollisionChecker(r2, carried(shapes=(long_bar,)), backend="python").levers
    assert np.all(levers > without)
    corners = np.array([[x, y, z] for x in (-0.025, 0.025) for y in (-0.025, 0.025) for z in (0.0, 1.2)])
    model, data = r2.model, r2.model.createData()
    tool = model.getFrameId("load_point")
    rng = np.random.default_rng(5)
    worst = np.zeros(6)
    for q in rng.uniform(r2.lower, r2.upper, (300, 6)):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        points = [data.oMf[tool].act(c) for c in corners]
        for j in range(1, 7):
            origin = data.oMi[j].translation
            worst[j - 1] = max(worst[j - 1], max(np.linalg.norm(p - origin) for p in points))
    assert np.all(worst <= levers + 1e-9)      # the distance from a joint bounds the speed per rad about it
    assert np.any(worst > without)             # the robot-only bound would not hold: the part could tunnel


@pytest.mark.skipif(not native.available(), reason="compiled backend missing")
def test_both_backends_judge_states_and_motions_with_a_part_alike(r2):
    from aastar_ros.paths import config_dir
    from aastar_ros.robot.scene import load_scene

    scene = load_scene(config_dir() / "scenes" / "window.yaml")
    scene = Scene(scene.obstacles, attached=carried().attached)
    py = CollisionChecker(r2, scene, margin=SAFE_MARGIN, self_margin=0.005, backend="python")
    nat = CollisionChecker(r2, scene, margin=SAFE_MARGIN, self_margin=0.005, backend="native")
    empty = CollisionChecker(r2, Scene(scene.obstacles), margin=SAFE_MARGIN, self_margin=0.005, backend="native")
    rng = np.random.default_rng(11)
    qs = rng.uniform(r2.lower, r2.upper, (3000, 6))
    expected = np.array([py.is_state_valid(q) for q in qs])
    np.testing.assert_array_equal(nat.states_valid(qs), expected)
    assert nat.first_invalid(qs) == py.first_invalid(qs)
    # the part makes some states invalid that the empty gripper's are not
    assert np.sum(empty.states_valid(qs) & ~expected) > 0
    inside, ends = qs[:600], np.clip(qs[:600] + rng.uniform(-0.6, 0.6, (600, 6)), r2.lower, r2.upper)
    py.reset_counters()
    nat.reset_counters()
    motions = [(py.is_motion_valid(a, b), nat.is_motion_valid(a, b)) for a, b in zip(inside, ends)]
    assert all(x == y for x, y in motions) and 0 < sum(x for x, _ in motions) < len(motions)
    assert (py.state_checks, py.motion_checks) == (nat.state_checks, nat.motion_checks)
    for q in qs[~expected][:50]:
        assert py.explain(q) == nat.explain(q)


def test_bad_attached_bodies_are_refused_naming_the_fault(r2):
    with pytest.raises(SceneError, match=r"attached body 'bar': link 'gripper' is not a link of robot"):
        CollisionChecker(r2, carried(link="gripper"))
    with pytest.raises(SceneError, match=r"attached body 'bar': touch link 'finger' is not a link"):
        CollisionChecker(r2, carried(touch=("finger",)))
    with pytest.raises(SceneError, match=r"attached body 'bar': no shapes"):
        CollisionChecker(r2, carried(shapes=()))
    bad_mesh = Obstacle("bar", "mesh", ("/nonexistent/part.stl", 1.0, 1.0, 1.0), (0, 0, 0), (0, 0, 0))
    with pytest.raises(SceneError, match=r"attached body 'bar': obstacle 'bar': mesh.file"):
        CollisionChecker(r2, carried(shapes=(bad_mesh,)))


def test_detach_leaves_the_part_where_the_link_put_it_and_attach_takes_it_back(r2):
    q = np.array([0.3, 0.4, 0.5, 0.2, 0.6, 0.1])
    link_pose = r2.frame_placement(q, "load_point")
    scene = carried(PLATE).detached("bar", link_pose)
    assert scene.attached == () and scene.names == ("plate", "bar")
    world_bar = scene.obstacles[1]
    np.testing.assert_allclose(world_bar.placement().homogeneous, (link_pose * BAR.placement()).homogeneous,
                               atol=1e-12)
    again = scene.attached_from_world(("bar",), AttachedBody("bar", "load_point", (), ("link_6",)), link_pose)
    assert again.names == ("plate",)
    np.testing.assert_allclose(again.attached[0].shapes[0].placement().homogeneous, BAR.placement().homogeneous,
                               atol=1e-9)
    with pytest.raises(SceneError, match=r"detach: no attached body 'box' \(attached: bar\)"):
        carried().detached("box", link_pose)
    with pytest.raises(SceneError, match=r"no world obstacle 'box'"):
        Scene((PLATE,)).attached_from_world(("box",), AttachedBody("box", "load_point", ()), link_pose)


def test_the_roadmap_s_validity_key_holds_what_is_attached(r2):
    empty = CollisionChecker(r2, Scene((PLATE,)), backend="python")
    loaded = CollisionChecker(r2, carried(PLATE), backend="python")
    assert scene_key(empty) != scene_key(loaded)
    assert scene_key(loaded) == scene_key(CollisionChecker(r2, carried(PLATE), backend="python"))


def test_the_roadmap_checks_its_edges_again_with_a_part_and_reuses_the_empty_world_s_after_detach(r2, tmp_path):
    """A path learned with an empty gripper is cached valid; with a part that hits it, the same roadmap never answers
    with it (its edges are judged again with the part); detached, the empty world's answers apply again."""
    from aastar_ros.experience import RoadmapStore
    from aastar_ros.paths import config_dir
    from aastar_ros.robot.experience import Experience, ExperienceOptions
    from aastar_ros.robot.planner import JointSpacePlanner
    from aastar_ros.robot.tasks import load_tasks
    from aastar_ros.robot.verify import verify_path

    tasks = load_tasks(config_dir() / "tasks" / "table.yaml")
    scene, task = tasks.scene(), tasks.tasks[0]      # around_box_high
    start, goal = np.asarray(task.start), np.asarray(task.goal)
    side_bar = Obstacle("bar", "box", (0.04, 0.4, 0.04), (0.0, 0.2, 0.0), (0.0, 0.0, 0.0))
    loaded = Scene(scene.obstacles, attached=(AttachedBody("bar", "load_point", (side_bar,), ("link_6",)),))
    store = RoadmapStore(tmp_path / "r.sqlite", r2.name, r2.joint_names, log=lambda *a: None)
    experience = Experience(store, ExperienceOptions(plain_first=0, head_start=5.0))
    empty = JointSpacePlanner(r2, CollisionChecker(r2, scene, margin=SAFE_MARGIN))
    experience.add(experience.plan(empty, start, goal, timeout=10.0))
    again = experience.plan(empty, start, goal, timeout=10.0)
    assert again.extra["answered_by"] == "roadmap"
    assert not verify_path(CollisionChecker(r2, loaded), again.final_path).ok, "the part must hit the learned path"
    carrying = JointSpacePlanner(r2, CollisionChecker(r2, loaded, margin=SAFE_MARGIN))
    answer = experience.plan(carrying, start, goal, timeout=20.0)
    report = verify_path(CollisionChecker(r2, loaded), answer.final_path)
    assert report.ok, report.reason
    assert all(carrying.checker.is_motion_valid(a, b) for a, b in zip(answer.final_path[:-1], answer.final_path[1:]))
    # Detached: the empty world's answer comes back from the roadmap, as it was.
    back = experience.plan(empty, start, goal, timeout=10.0)
    assert back.extra["answered_by"] == "roadmap"
    assert verify_path(CollisionChecker(r2, scene), back.final_path).ok
    store.close()


@pytest.mark.skipif(not native.available(), reason="compiled backend missing")
@pytest.mark.parametrize("task_file", ["table.yaml", "window.yaml"])
def test_bundled_tasks_with_a_part_plan_identically_with_both_backends(r2, task_file):
    from aastar_ros.paths import config_dir
    from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
    from aastar_ros.robot.tasks import load_tasks

    ts = load_tasks(config_dir() / "tasks" / task_file, r2)
    part = Obstacle("part", "box", (0.04, 0.04, 0.08), (0.0, 0.0, 0.08), (0.0, 0.0, 0.0))
    scene = Scene(ts.scene().obstacles, attached=(AttachedBody("part", "load_point", (part,), ("link_6",)),))
    answers = {}
    for backend in ("python", "native"):
        checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN, backend=backend)
        planner = JointSpacePlanner(r2, checker, options=PlannerOptions(backend=backend, timeout=None))
        answers[backend] = []
        for task in ts:
            if not (checker.is_state_valid(np.asarray(task.start)) and checker.is_state_valid(np.asarray(task.goal))):
                answers[backend].append((task.name, "ends invalid with the part"))
                continue
            r = planner.plan(task.start, task.goal)
            answers[backend].append((task.name, r.final_path.tobytes(), r.cost, r.expansions, r.state_checks,
                                     r.motion_checks))
    assert answers["python"] == answers["native"]
    assert sum(len(a) > 2 for a in answers["native"]) >= 2     # some tasks were planned with the part


# -- two attached bodies -----------------------------------------------------------------------------------------------

#: A 0.1 m cube on link_3 and one on the tool (load_point), both centred at (0.35, 0, 1.3) in the base frame at q = 0
#: (link_3's frame is at z = 0.9, the tool's at z = 1.88, neither rotated): they overlap, and each alone touches
#: nothing. Joint 4 turns the forearm (and the tool's cube) a quarter turn about the vertical: the cubes part.
BLOCK = AttachedBody("block", "link_3", (Obstacle("block", "box", (0.1, 0.1, 0.1), (0.35, 0.0, 0.4), (0.0, 0.0, 0.0)),))
PART = AttachedBody("part", "load_point",
                    (Obstacle("part", "box", (0.1, 0.1, 0.1), (0.35, 0.0, -0.58), (0.0, 0.0, 0.0)),))
TURNED = np.array([0.0, 0.0, 0.0, np.pi / 2, 0.0, 0.0])


def _moved(body, dx=0.0, link=None, touch=None):
    shape = body.shapes[0]
    xyz = (shape.xyz[0] + dx, *shape.xyz[1:])
    return AttachedBody(body.name, link or body.link, (Obstacle(shape.name, "box", shape.params, xyz, shape.rpy),),
                        body.touch_links if touch is None else tuple(touch))


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_attached_bodies_on_two_links_collide_with_each_other_naming_both(r2, backend):
    for alone in (BLOCK, PART):
        checker = CollisionChecker(r2, Scene(attached=(alone,)), backend=backend)
        assert checker.is_state_valid(Q0) and checker.is_state_valid(TURNED)
    both = CollisionChecker(r2, Scene(attached=(BLOCK, PART)), backend=backend)
    assert not both.is_state_valid(Q0)
    assert both.explain(Q0) == ("attached part 'block' on link 'link_3' touches attached part 'part' on link "
                                "'load_point'")
    (contact,) = both.contacts(Q0)
    assert (contact.body_1, contact.attached_link, contact.body_2, contact.attached_link_2, contact.obstacle) == \
        ("block", "link_3", "part", "load_point", False)
    assert both.colliding_pairs(Q0) == [("attached part 'block' on link 'link_3'",
                                         "attached part 'part' on link 'load_point'")]
    # Apart: the quarter turn of joint 4 takes the tool's cube off the block, and a motion there is refused on the way.
    assert both.is_state_valid(TURNED) and both.explain(TURNED) is None
    assert not both.is_motion_valid(TURNED, -TURNED)
    assert both.is_motion_valid(TURNED, TURNED + [0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    # One pair per two shapes, after every other pair, labelled with both bodies and links.
    singles = CollisionChecker(r2, Scene(attached=(BLOCK,)), backend="python").pair_count + \
        CollisionChecker(r2, Scene(attached=(PART,)), backend="python").pair_count - \
        CollisionChecker(r2, Scene(), backend="python").pair_count
    assert both.pair_count == singles + 1
    assert both._pair_labels[-1] == ("block", "part", False, "link_3", "load_point")


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_attached_bodies_keep_the_self_margin_and_the_text_says_how_close(r2, backend):
    near = _moved(PART, dx=0.1 + 0.003)          # the tool's cube 3 mm beside the block at q = 0
    scene = Scene(attached=(BLOCK, near))
    assert CollisionChecker(r2, scene, backend=backend).is_state_valid(Q0)
    assert CollisionChecker(r2, scene, margin=0.01, backend=backend).is_state_valid(Q0)   # not an obstacle pair
    kept = CollisionChecker(r2, scene, self_margin=0.005, backend=backend)
    assert not kept.is_state_valid(Q0)
    assert kept.explain(Q0) == ("attached part 'block' on link 'link_3' is 0.003 m from attached part 'part' on link "
                                "'load_point', inside the 0.005 m safety margin")


@pytest.mark.parametrize("backend", BACKENDS)
def test_bodies_on_one_link_and_bodies_a_touch_link_allows_are_never_paired(r2, backend):
    empty = CollisionChecker(r2, Scene(), backend="python").pair_count
    # the same link: both on link_3, overlapping, never moving relative to each other
    twin = AttachedBody("twin", "link_3", BLOCK.shapes)
    same = CollisionChecker(r2, Scene(attached=(BLOCK, twin)), backend=backend)
    assert same.is_state_valid(Q0) and same.pair_count == empty + 2 * 6   # each with the 6 other links' geometries
    assert not attached_pair_checked(BLOCK, twin)
    # a touch link naming the other body's link, on either side
    for a, b in ((_moved(BLOCK, touch=["load_point"]), PART), (BLOCK, _moved(PART, touch=["link_3"]))):
        assert not attached_pair_checked(a, b) and not attached_pair_checked(b, a)
        checker = CollisionChecker(r2, Scene(attached=(a, b)), backend=backend)
        assert checker.is_state_valid(Q0), checker.explain(Q0)
        assert not any(label[4] is not None for label in checker._pair_labels)
    # a touch link naming another link does not: the pair stays
    other = _moved(PART, touch=["link_6"])
    assert attached_pair_checked(BLOCK, other)
    assert not CollisionChecker(r2, Scene(attached=(BLOCK, other)), backend=backend).is_state_valid(Q0)
    # two links fixed to each other (link_6 and the tool point on joint 6) are two links: paired, as MoveIt does
    rigid = AttachedBody("rigid", "link_6", (Obstacle("rigid", "box", (0.1, 0.1, 0.1), (0.35, 0.0, -0.33),
                                                      (0.0, 0.0, 0.0)),))
    checker = CollisionChecker(r2, Scene(attached=(rigid, PART)), backend=backend)
    assert checker.explain(TURNED) == ("attached part 'rigid' on link 'link_6' touches attached part 'part' on link "
                                       "'load_point'")


@pytest.mark.skipif(not native.available(), reason="compiled backend missing")
def test_both_backends_judge_two_attached_bodies_alike(r2):
    scene = Scene(attached=(BLOCK, PART, _moved(carried().attached[0], touch=["link_6"])))
    py = CollisionChecker(r2, scene, self_margin=0.005, backend="python")
    nat = CollisionChecker(r2, scene, self_margin=0.005, backend="native")
    alone = [CollisionChecker(r2, Scene(attached=(b,)), self_margin=0.005, backend="native") for b in scene.attached]
    rng = np.random.default_rng(17)
    qs = np.vstack([Q0, TURNED, rng.uniform(r2.lower, r2.upper, (2000, 6)) * [0.3, 0.3, 0.3, 1.0, 1.0, 1.0]])
    expected = np.array([py.is_state_valid(q) for q in qs])
    np.testing.assert_array_equal(nat.states_valid(qs), expected)
    # some states are invalid only through a pair of two attached bodies
    each_valid = np.logical_and.reduce([c.states_valid(qs) for c in alone])
    only_pairs = each_valid & ~expected
    assert only_pairs.sum() > 10
    for q in qs[only_pairs][:30]:
        assert py.explain(q) == nat.explain(q)
        assert " attached part 'part' on link 'load_point'" in py.explain(q)
    ends = np.clip(qs[:400] + rng.uniform(-0.8, 0.8, (400, 6)), r2.lower, r2.upper)
    py.reset_counters()
    nat.reset_counters()
    motions = [(py.is_motion_valid(a, b), nat.is_motion_valid(a, b)) for a, b in zip(qs[:400], ends)]
    assert all(x == y for x, y in motions) and 0 < sum(x for x, _ in motions) < len(motions)
    assert (py.state_checks, py.motion_checks) == (nat.state_checks, nat.motion_checks)


def test_the_clearance_queries_see_two_attached_bodies_with_the_self_margin(r2):
    from aastar_ros.robot.clearance import clearance_of

    near = _moved(PART, dx=0.1 + 0.02)           # 20 mm beside the block at q = 0
    backends = ["python"] + (["native"] if native.available() else [])
    for backend in backends:
        checker = CollisionChecker(r2, Scene(attached=(BLOCK, near)), self_margin=0.005, backend=backend)
        each = [CollisionChecker(r2, Scene(attached=(b,)), self_margin=0.005, backend=backend) for b in (BLOCK, near)]
        value = float(clearance_of(checker, backend)(Q0[None])[0])
        assert value == pytest.approx(0.02 - 0.005, abs=1e-6)
        assert all(float(clearance_of(c, backend)(Q0[None])[0]) > value + 0.01 for c in each)
    if native.available():
        checker = CollisionChecker(r2, Scene(attached=(BLOCK, near)), self_margin=0.005, backend="native")
        rng = np.random.default_rng(3)
        qs = np.vstack([Q0, rng.uniform(r2.lower, r2.upper, (200, 6)) * 0.3])
        py, nat = clearance_of(checker, "python")(qs), clearance_of(checker, "native")(qs)
        np.testing.assert_allclose(nat, py, atol=1e-5)


# -- check_attached_links ----------------------------------------------------------------------------------------------

def test_check_attached_links_names_the_unknown_link_and_lists_the_robot_s(r2):
    check_attached_links(AttachedBody("bar", "load_point", (BAR,), ("link_6", "link_5")), r2)   # known: no error
    known = ", ".join(r2.link_names())
    with pytest.raises(UnknownLinkError) as info:
        check_attached_links(AttachedBody("bar", "gripper", (BAR,), ("finger",)), r2)
    assert str(info.value) == f"link 'gripper' is not a link of robot {r2.name!r} ({known})"
    assert (info.value.field, info.value.link, info.value.links) == ("link", "gripper", r2.link_names())
    with pytest.raises(UnknownLinkError) as info:
        check_attached_links(AttachedBody("bar", "load_point", (BAR,), ("link_6", "finger", "palm")), r2)
    assert str(info.value) == f"touch link 'finger' is not a link of robot {r2.name!r} ({known})"   # the first one
    assert (info.value.field, info.value.link) == ("touch link", "finger")
    assert info.value.why == f"is not a link of robot {r2.name!r} ({known})"
    assert isinstance(info.value, SceneError)


# -- attached bodies in scene files ------------------------------------------------------------------------------------

def _docs_example() -> str:
    """Return the YAML example of the scene file format's attached section (docs/file_formats.md)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "file_formats.md").read_text()
    section = text.split("### Attached bodies", 1)[1]
    return section.split("```yaml\n", 1)[1].split("```", 1)[0]


def test_the_documented_scene_file_with_a_tool_and_a_part_loads_and_checks(r2, tmp_path):
    path = tmp_path / "cell.yaml"
    path.write_text(_docs_example())
    scene = load_scene(path, r2)
    assert scene.names == ("floor",) and scene.attached_names == ("gripper", "part")
    gripper, part = scene.attached
    assert (gripper.link, gripper.touch_links, [o.name for o in gripper.shapes]) == \
        ("link_6", (), ["gripper_palm", "gripper_jaw_left", "gripper_jaw_right"])
    assert (part.link, part.touch_links, [o.name for o in part.shapes]) == ("load_point", ("link_6",), ["part"])
    assert part.shapes[0].xyz == (0.0, 0.0, 0.08) and part.shapes[0].params == (0.06, 0.04, 0.1)
    backends = ["python"] + (["native"] if native.available() else [])
    for backend in backends:
        checker = CollisionChecker(r2, scene, backend=backend)
        assert checker.is_state_valid(Q0), checker.explain(Q0)
        # The part sits in the jaws: without the touch link the gripper and the part touch.
        strict = Scene(scene.obstacles, attached=(gripper, AttachedBody("part", "load_point", part.shapes)))
        checker = CollisionChecker(r2, strict, backend=backend)
        assert not checker.is_state_valid(Q0)
        assert checker.explain(Q0).startswith("attached part 'gripper' on link 'link_6' touches attached part 'part'")
    # written back and read again: the same scene
    again = Scene.from_dict(scene.to_dict(), base_dir=tmp_path, robot=r2)
    assert again.attached == scene.attached and again.obstacles == scene.obstacles


def test_bad_attached_bodies_in_a_scene_file_are_refused_naming_body_field_and_link(r2, tmp_path):
    known = ", ".join(r2.link_names())
    box = {"box": {"size": [0.1, 0.1, 0.1]}, "pose": {"xyz": [0, 0, 0]}}

    def refused(attached, match, robot=r2, **extra):
        data = {"obstacles": [], "attached": attached, **extra}
        with pytest.raises(SceneError, match=match):
            Scene.from_dict(data, base_dir=tmp_path, source=tmp_path / "cell.yaml", robot=robot)

    cell = r"cell\.yaml: "
    refused([{"name": "tool", "link": "gripper", "shapes": [box]}],
            cell + r"attached body 'tool': link 'gripper' is not a link of robot 'manutec_r2' \(" + known + r"\)$")
    refused([{"name": "tool", "link": "link_6", "touch_links": ["link_5", "finger"], "shapes": [box]}],
            cell + r"attached body 'tool': touch link 'finger' is not a link of robot 'manutec_r2' \(")
    refused([{"name": "tool", "link": "link_6"}], cell + r"attached body 'tool': missing field 'shapes'")
    refused([{"name": "tool", "shapes": [box]}], cell + r"attached body 'tool': missing field 'link'")
    refused([{"link": "link_6", "shapes": [box]}], cell + r"attached body #0: missing field 'name'")
    refused([{"name": "tool", "link": "link_6", "shapes": [box], "pose": {}}],
            cell + r"attached body 'tool': unknown field 'pose'")
    refused([{"name": "tool", "link": "link_6", "shapes": []}], cell + r"attached body 'tool': field 'shapes' must be")
    refused([{"name": "tool", "link": "link_6", "touch_links": "link_5", "shapes": [box]}],
            cell + r"attached body 'tool': field 'touch_links' must be a list of link names")
    refused([{"name": "tool", "link": "link_6", "shapes": [{"name": "jaw", "box": {"size": [0.1, -0.1, 0.1]},
                                                             "pose": {"xyz": [0, 0, 0]}}]}],
            cell + r"attached body 'tool': shapes: obstacle 'jaw': box\.size\[1\] must be positive")
    refused([{"name": "tool", "link": "link_6", "shapes": [box, box]}],
            cell + r"attached body 'tool': shapes: obstacle #0: missing field 'name'")
    refused([{"name": "tool", "link": "link_6", "shapes": [box]}, {"name": "tool", "link": "link_5", "shapes": [box]}],
            cell + r"attached body 'tool': field 'name' is not unique")
    refused({"name": "tool"}, cell + r"field 'attached' must be a list")
    refused([], cell + r"unknown field 'attach' \(known: obstacles, attached\)", attach=[])
    # Without a robot the file loads; the checker then refuses the link, naming the body.
    scene = Scene.from_dict({"obstacles": [], "attached": [{"name": "tool", "link": "gripper", "shapes": [box]}]})
    assert scene.attached[0].shapes[0].name == "tool"   # the one shape takes the body's name
    with pytest.raises(SceneError, match=r"attached body 'tool': link 'gripper' is not a link of robot"):
        CollisionChecker(r2, scene)
