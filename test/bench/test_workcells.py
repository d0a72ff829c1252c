"""The workcell generator: reproducible files, every type, valid and colliding tasks, nothing in the robot's base."""

import math

import numpy as np
import pytest

from aastar_ros.bench.workcells import (TYPES, GenerationError, GeneratorOptions, Reach, WorkcellGenerator,
                                        draw_layout, format_scene, scene_of, task_files, workcell_type)
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.errors import TaskError
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import Scene, load_scene
from aastar_ros.robot.tasks import Task, format_task_set, load_tasks
from bench_support import SEEDS, SMALL, aastar

TINY = GeneratorOptions(tasks=1, free_tasks=1, proof_checks=50_000)


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


@pytest.fixture(scope="module")
def generator(robot):
    return WorkcellGenerator(robot, TINY)


def test_reach_is_measured_from_the_model(robot):
    reach = Reach.of(robot)
    assert reach.shoulder == pytest.approx((0.0, 0.0, 0.40))
    assert reach.arm == pytest.approx(0.5 + 0.73 + 0.25)          # shoulder -> load point at q = 0
    # The base cylinder (radius 0.15) and the turret box reach further than 0.15 m from the axis.
    assert 0.3 < reach.keep_radius < 0.5 and 0.5 < reach.keep_height < 0.8


def test_the_same_seed_gives_byte_identical_files_alone_or_in_a_batch(workcells, tmp_path):
    aastar("tasks", "generate", "--seed", SEEDS[1], "--out", tmp_path, *SMALL)
    alone = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.yaml"))
    assert [str(p) for p in alone] == ["scenes/cylinders_1001.yaml", "tasks/cylinders_1001.yaml",
                                       "tasks/cylinders_1001_free.yaml"]
    for rel in alone:
        assert (tmp_path / rel).read_bytes() == (workcells / rel).read_bytes(), rel


def test_generated_files_load_with_the_nodes_checker_and_keep_their_promises(workcells, robot, generator):
    files = task_files(workcells)
    assert [f.stem for f in files] == ["boxes_1000", "cylinders_1001"]
    for path in files:
        plain = load_tasks(path, robot)
        checker = CollisionChecker(robot, plain.scene(), margin=SAFE_MARGIN)
        taskset = load_tasks(path, robot, checker)            # starts and goals valid with the margin
        assert taskset.kind == workcell_type(taskset.seed) and taskset.seed in SEEDS
        info = taskset.workcell
        assert info["proof"] == {"planner": "RRTConnect", "max_state_checks": 100000, "margin_m": SAFE_MARGIN,
                                 "motion_check_step_rad": 0.05}
        assert len(info["rrtconnect_state_checks"]) == len(taskset) == 2
        free = load_tasks(path.with_name(path.stem + "_free.yaml"), robot, checker)
        assert len(free) == 1
        for task, line_free in [(t, False) for t in taskset] + [(t, True) for t in free]:
            start, goal = np.array(task.start), np.array(task.goal)
            assert checker.is_motion_valid(start, goal) is line_free, task.name
            assert np.max(np.abs(start - goal)) >= TINY.min_joint_move
            assert np.linalg.norm(generator.tool_point(start) - generator.tool_point(goal)) >= TINY.min_tool_move
            # Values as written: 0.1 mrad.
            assert all(round(v, 4) == v for v in task.start + task.goal)


def test_rrtconnect_solves_the_generated_tasks_again(workcells, robot):
    """An independent proof: a new RRTConnect run with a time limit solves every task (the generator's own proof
    had a state-check budget and another seed)."""
    from aastar_ros.bench.ompl_planners import OmplJointPlanner, OmplOptions

    for path in task_files(workcells):
        taskset = load_tasks(path, robot)
        checker = CollisionChecker(robot, taskset.scene(), margin=SAFE_MARGIN)
        planner = OmplJointPlanner(checker)
        for task in taskset:
            result = planner.plan(task.start, task.goal, OmplOptions(time_limit_s=20.0, simplify_time_s=0.0))
            assert result.success, (path.stem, task.name)


@pytest.mark.parametrize("kind", TYPES)
def test_every_type_gives_a_workcell_with_proved_tasks(kind, robot, generator):
    seed = next(s for s in range(2000, 2000 + len(TYPES)) if workcell_type(s) == kind)    # the seed picks the type
    cell = generator.generate(seed)
    assert cell.kind == kind and cell.name == f"{kind}_{seed}"
    assert len(cell.tasks) == 1 and len(cell.free_tasks) == 1 and cell.proof_checks[0] <= TINY.proof_checks
    checker = CollisionChecker(robot, cell.scene, margin=SAFE_MARGIN)
    assert cell.scene.obstacles[0].name == "floor" and len(cell.scene.obstacles) >= 3
    for task in cell.tasks:
        assert checker.explain(task.start) is None and checker.explain(task.goal) is None
        assert not checker.is_motion_valid(np.array(task.start), np.array(task.goal))
    files = cell.files()
    assert set(files) == {f"scenes/{cell.name}.yaml", f"tasks/{cell.name}.yaml", f"tasks/{cell.name}_free.yaml"}


@pytest.mark.parametrize("kind", TYPES)
def test_no_layout_puts_an_obstacle_into_the_base_or_the_turret(kind, robot, generator):
    rng = np.random.default_rng(7)
    kept = 0
    for _ in range(25):
        scene = scene_of(draw_layout(kind, rng, generator.reach))
        if generator._clear_of_base(scene) is not None:
            continue                                          # the generator draws another layout
        kept += 1
        CollisionChecker(robot, scene, margin=SAFE_MARGIN)    # refuses an obstacle in a fixed link (SceneError)
        reach = generator.reach
        for obs in scene.obstacles[1:]:
            # Nothing within the keep-out radius below the keep-out height, checked on the obstacle's own centre.
            x, y, z = obs.xyz
            assert math.hypot(x, y) > reach.keep_radius or z > reach.keep_height, obs.name
    assert kept >= 20, f"{kind}: {kept} of 25 layouts clear of the base"


def test_the_keep_out_check_finds_an_obstacle_at_the_base(robot, generator):
    from aastar_ros.robot.errors import SceneError
    from aastar_ros.robot.scene import Obstacle

    floor = scene_of(draw_layout("boxes", np.random.default_rng(1), generator.reach)).obstacles[0]
    post = Obstacle("post", "cylinder", (0.05, 1.0), (0.3, 0.0, 0.5), (0.0, 0.0, 0.0))   # beside the turret
    assert generator._clear_of_base(Scene((floor, post))) == "post"
    inside = Obstacle("inside", "box", (0.1, 0.1, 0.1), (0.0, 0.0, 0.1), (0.0, 0.0, 0.0))  # in the base link
    assert generator._clear_of_base(Scene((floor, inside))) == "inside"
    with pytest.raises(SceneError, match="intersects the fixed robot link"):
        CollisionChecker(robot, Scene((floor, inside)))


def test_a_seed_that_cannot_be_solved_raises_naming_it(robot):
    hopeless = WorkcellGenerator(robot, GeneratorOptions(tasks=50, free_tasks=0, proof_checks=1, layouts=1,
                                                         candidates_per_task=1))
    with pytest.raises(GenerationError, match=r"seed 2001 \(cylinders\): no layout of 1 gave 50 proved tasks"):
        hopeless.generate(2001)


def test_scene_text_round_trips(generator, tmp_path):
    scene = scene_of(draw_layout("shelf", np.random.default_rng(3), generator.reach))
    path = tmp_path / "s.yaml"
    path.write_text(format_scene(scene, "header"))
    again = load_scene(path)
    assert again.obstacles == scene.obstacles
    assert format_scene(again, "header") == path.read_text()
    with pytest.raises(ValueError, match="primitives only"):
        format_scene(Scene((again.obstacles[0].__class__("m", "mesh", ("x.stl", 1, 1, 1), (0, 0, 0), (0, 0, 0)),)))


def test_task_files_carry_a_checked_workcell_mapping(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("obstacles: []\n")
    tasks = [Task("a", (0.0, 0.3, 1.2, 0.0, 0.5, 0.0), (0.6, 0.5, 1.0, 0.0, 0.8, 0.0))]
    good = tmp_path / "good.yaml"
    good.write_text(format_task_set("s.yaml", tasks, workcell={"type": "beams", "seed": 1009, "extra": [1, 2]},
                                    header="two\nlines"))
    taskset = load_tasks(good)
    assert (taskset.kind, taskset.seed, taskset.workcell["extra"]) == ("beams", 1009, [1, 2])
    assert taskset.tasks == tuple(tasks)
    plain = tmp_path / "plain.yaml"
    plain.write_text(format_task_set("s.yaml", tasks))
    assert (load_tasks(plain).kind, load_tasks(plain).seed) == ("s", None)   # the scene's stem
    for mapping, words in ((["x"], "must be a mapping"), ({"seed": 3}, "workcell.type"),
                           ({"type": "x", "seed": 0}, "workcell.seed"), ({"type": "x", "seed": True}, "workcell.seed")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(f"scene: s.yaml\nworkcell: {mapping}\ntasks:\n  - {{name: a, start: [0, 0, 0, 0, 0, 0], "
                       f"goal: [1, 0, 0, 0, 0, 0]}}\n")
        with pytest.raises(TaskError, match=words):
            load_tasks(bad)


def test_generate_command_refuses_bad_numbers(tmp_path):
    for args, words in ((["--seed", "0"], "--seed must be >= 1"), (["--seed", "5", "--count", "0"], "--count"),
                        (["--seed", "5", "--tasks", "0"], "tasks must be an integer >= 1")):
        proc = aastar("tasks", "generate", *args, "--out", tmp_path, check=False)
        assert proc.returncode == 2 and words in proc.stderr, proc.stderr
    assert not list(tmp_path.iterdir())
