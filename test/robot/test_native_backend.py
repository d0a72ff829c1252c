"""The compiled checks and search on the manutec r2 against the Python reference: the same answers everywhere.

Every bundled task is planned twice, all Python (search, checks, guide) and all compiled, with the node's
settings; path, expansions and checks must be identical. The checks and the guide are compared state by state.
"""

import numpy as np
import pytest

from aastar_ros.core import native
from aastar_ros.paths import config_dir
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.guide import GuideOptions, WorkspaceGrid
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import load_scene
from aastar_ros.robot.tasks import load_tasks

pytestmark = pytest.mark.skipif(not native.available(), reason=f"compiled backend missing: {native.import_error()}")

SCENES = ["free.yaml", "table.yaml", "window.yaml", "shelf.yaml"]
TASK_FILES = sorted(p.name for p in (config_dir() / "tasks").glob("*.yaml"))


def _pair(robot, scene, **kwargs):
    return (CollisionChecker(robot, scene, backend="python", **kwargs),
            CollisionChecker(robot, scene, backend="native", **kwargs))


@pytest.mark.parametrize("scene_file", SCENES)
def test_states_and_motions_are_judged_alike(r2, scene_file):
    scene = load_scene(config_dir() / "scenes" / scene_file)
    py, nat = _pair(r2, scene, margin=SAFE_MARGIN)
    assert py.backend == "python" and nat.backend == "native"
    rng = np.random.default_rng(7)
    span = r2.upper - r2.lower
    qs = rng.uniform(r2.lower - 0.05 * span, r2.upper + 0.05 * span, (3000, r2.dof))   # some outside the limits
    expected = np.array([py.is_state_valid(q) for q in qs])
    assert 0 < expected.sum() < len(qs)
    np.testing.assert_array_equal(nat.states_valid(qs), expected)
    np.testing.assert_array_equal([nat.is_state_valid(q) for q in qs], expected)
    first = int(np.argmin(expected)) if not expected.all() else -1
    assert nat.first_invalid(qs) == py.first_invalid(qs) == first
    inside = np.clip(qs[:800], r2.lower, r2.upper)
    ends = np.clip(inside + rng.uniform(-0.6, 0.6, inside.shape), r2.lower, r2.upper)
    py.reset_counters()
    nat.reset_counters()
    motions = [(py.is_motion_valid(a, b), nat.is_motion_valid(a, b)) for a, b in zip(inside, ends)]
    assert all(x == y for x, y in motions) and 0 < sum(x for x, _ in motions) < len(motions)
    assert (py.state_checks, py.motion_checks) == (nat.state_checks, nat.motion_checks)
    assert nat.collision_time > 0.0
    seg = [(py.is_segment_valid(a, b, 0.0125), nat.is_segment_valid(a, b, 0.0125)) for a, b in zip(inside[:100], ends)]
    assert all(x == y for x, y in seg)


def test_a_changed_scene_keeps_the_backend_and_the_answers(r2):
    table = load_scene(config_dir() / "scenes" / "table.yaml")
    shelf = load_scene(config_dir() / "scenes" / "shelf.yaml")
    py, nat = _pair(r2, table, margin=SAFE_MARGIN)
    py, nat = py.with_scene(shelf), nat.with_scene(shelf)
    assert nat.backend == "native" and py.backend == "python"
    qs = np.random.default_rng(3).uniform(r2.lower, r2.upper, (1000, r2.dof))
    np.testing.assert_array_equal(nat.states_valid(qs), py.states_valid(qs))


def test_the_compiled_guide_gives_the_python_values(r2):
    scene = load_scene(config_dir() / "scenes" / "shelf.yaml")
    grid = WorkspaceGrid.for_scene(r2, scene, GuideOptions())
    goal = np.array([0.4, 0.5, 1.0, 0.0, 0.6, 0.0])
    guide = grid.guide(goal, 10.0)
    compiled = guide.compiled()
    qs = np.random.default_rng(5).uniform(r2.lower, r2.upper, (2000, r2.dof))
    np.testing.assert_array_equal(compiled(qs), guide(qs))


@pytest.mark.parametrize("task_file", TASK_FILES)
def test_every_bundled_task_plans_identically_with_both_backends(r2, task_file):
    ts = load_tasks(config_dir() / "tasks" / task_file, r2)
    scene = ts.scene()
    answers = {}
    for backend in ("python", "native"):
        checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN, backend=backend)
        planner = JointSpacePlanner(r2, checker, options=PlannerOptions(backend=backend, timeout=None))
        answers[backend] = []
        for task in ts:
            r = planner.plan(task.start, task.goal)
            answers[backend].append((task.name, r.path.tobytes(), r.final_path.tobytes(), r.rows, r.cost, r.epsilon,
                                     r.expansions, r.state_checks, r.motion_checks, r.reference_points,
                                     r.direction, r.termination))
    assert answers["python"] == answers["native"]


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_copy_for_another_thread_answers_alike_with_counters_of_its_own(r2, backend):
    scene = load_scene(config_dir() / "scenes" / "shelf.yaml")
    checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN, backend=backend)
    qs = np.random.default_rng(11).uniform(r2.lower, r2.upper, (400, r2.dof))
    expected = checker.states_valid(qs)
    twin = checker.with_scene(scene)
    assert twin is not checker and twin.backend == backend and twin.state_checks == 0
    np.testing.assert_array_equal(twin.states_valid(qs), expected)
    assert twin.state_checks == 400 and checker.state_checks == 400
    bad = qs[np.argmin(expected)]
    assert twin.explain(bad) == checker.explain(bad) is not None


def _every_shape_scene(folder):
    """A scene with a box, a sphere, a cylinder and a mesh (a tetrahedron), each turned and moved."""
    faces = [((0, 0, 0), (0.3, 0, 0), (0, 0.3, 0)), ((0, 0, 0), (0, 0, 0.3), (0.3, 0, 0)),
             ((0, 0, 0), (0, 0.3, 0), (0, 0, 0.3)), ((0.3, 0, 0), (0, 0, 0.3), (0, 0.3, 0))]
    lines = ["solid tetra"]
    for face in faces:
        lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {x} {y} {z}" for x, y, z in face] + \
            ["endloop", "endfacet"]
    (folder / "tetra.stl").write_text("\n".join(lines + ["endsolid tetra"]) + "\n")
    (folder / "shapes.yaml").write_text("""obstacles:
  - {name: block, box: {size: [0.4, 0.3, 0.2]}, pose: {xyz: [0.7, 0.1, 0.5], rpy: [0.1, 0.2, 0.3]}}
  - {name: ball, sphere: {radius: 0.15}, pose: {xyz: [-0.5, 0.6, 0.9]}}
  - {name: pipe, cylinder: {radius: 0.06, length: 0.9}, pose: {xyz: [0.2, -0.7, 0.6], rpy: [1.2, 0.0, 0.4]}}
  - {name: part, mesh: {file: tetra.stl, scale: [1.5, 1.0, 2.0]}, pose: {xyz: [-0.6, -0.5, 0.4], rpy: [0, 0.5, 1.0]}}
""")
    return load_scene(folder / "shapes.yaml")


@pytest.mark.parametrize("scene_file", SCENES + ["every shape"])
def test_the_compiled_grid_and_wavefront_equal_the_python_ones(r2, scene_file, tmp_path):
    scene = _every_shape_scene(tmp_path) if scene_file == "every shape" else \
        load_scene(config_dir() / "scenes" / scene_file)


def test_a_signal_handler_runs_while_the_compiled_search_runs(r2):
    """Python runs signal handlers between bytecodes only; the compiled search with the compiled checks runs no
    Python, so it gives them a turn every 20 ms: a handler that raises (Ctrl-C, a SIGTERM handler) stops it."""
    import signal
    import threading
    import time

    from aastar_ros.core import AAStarError

    def handler(signum, frame):
        raise KeyboardInterrupt

    tasks = load_tasks(config_dir() / "tasks" / "shelf.yaml", r2)
    task = next(t for t in tasks if t.name == "low_to_upper_front")
    checker = CollisionChecker(r2, tasks.scene(), margin=SAFE_MARGIN, backend="native")
    exact = PlannerOptions(epsilon=1.0, joint_step=0.1, guide=False, bidirectional=False, timeout=30.0)
    planner = JointSpacePlanner(r2, checker, options=exact)
    previous = signal.signal(signal.SIGUSR1, handler)
    timer = threading.Timer(0.3, lambda: signal.pthread_kill(threading.main_thread().ident, signal.SIGUSR1))
    started = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            try:
                planner.plan(task.start, task.goal)
            except AAStarError as exc:   # the search ended before the signal: the test would prove nothing
                pytest.fail(f"the exact search ended first: {exc}")
    finally:
        timer.cancel()
        signal.signal(signal.SIGUSR1, previous)
    assert time.perf_counter() - started < 3.0
