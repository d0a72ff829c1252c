"""The workspace guide: voxel occupancy of inflated shapes, the tool-point wavefront, the grid cache, and
planning the window tasks with and without it (paths densely re-checked)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.guide import GuideOptions, WorkspaceGrid
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import Scene, load_scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path

# Margin > max_displacement / 2: valid samples imply a collision-free continuous motion (see CollisionChecker).
PLAN_MARGIN = 0.011
VOXEL = GuideOptions().voxel


def _distance_to_shape(shape, points):
    """Return the Euclidean distance [m] of each point to the (solid) shape; 0 inside. Independent of guide.py."""
    kind, params, xyz, rpy = shape
    # URDF rpy are fixed-axis x, y, z rotations: scipy's extrinsic "xyz".
    rotation = Rotation.from_euler("xyz", rpy).as_matrix()
    local = (points - np.asarray(xyz)) @ rotation
    if kind == "box":
        return np.linalg.norm(np.maximum(np.abs(local) - np.asarray(params) / 2, 0.0), axis=1)
    if kind == "sphere":
        return np.maximum(np.linalg.norm(local, axis=1) - params[0], 0.0)
    radius, length = params
    radial = np.maximum(np.hypot(local[:, 0], local[:, 1]) - radius, 0.0)
    axial = np.maximum(np.abs(local[:, 2]) - length / 2, 0.0)
    return np.hypot(radial, axial)


SHAPES = {
    "box": ("box", (0.3, 0.2, 0.5), (0.6, 0.1, 0.5), (0.3, 0.0, 0.5)),
    "sphere": ("sphere", (0.25,), (-0.4, 0.5, 0.8), (0.0, 0.0, 0.0)),
    "cylinder": ("cylinder", (0.15, 0.6), (0.2, -0.6, 0.6), (1.2, 0.0, 0.4)),
}
# How far beyond `clearance` the grown shape reaches: a box grows per axis (corners), a cylinder radially
# and axially, a sphere exactly.
CORNER = {"box": np.sqrt(3.0), "sphere": 1.0, "cylinder": np.sqrt(2.0)}


def _scene_of(name):
    kind, params, xyz, rpy = SHAPES[name]
    if kind == "box":
        spec = {"size": list(params)}
    elif kind == "sphere":
        spec = {"radius": params[0]}
    else:
        spec = {"radius": params[0], "length": params[1]}
    return Scene.from_dict({"obstacles": [{"name": name, kind: spec,
                                           "pose": {"xyz": list(xyz), "rpy": list(rpy)}}]})


@pytest.mark.parametrize("options", [GuideOptions(), GuideOptions(voxel=0.1, clearance=0.12)],
                         ids=["default", "coarse"])
@pytest.mark.parametrize("name", ["box", "sphere", "cylinder"])
def test_grid_marks_the_inflated_obstacle_occupied_and_far_voxels_free(r2, name, options):
    grid = WorkspaceGrid(r2, _scene_of(name), options)
    free = grid.free.reshape(-1)
    dist = _distance_to_shape(SHAPES[name], grid.centres)
    clearance = options.clearance
    inside = dist == 0.0
    assert inside.sum() >= 8, "the shape covers voxel centres (the check below is not vacuous)"
    assert not free[inside].any()
    # Everything within the clearance is occupied (the guide keeps the tool point that far away) ...
    near = dist <= clearance - 1e-9
    assert not free[near].any(), grid.centres[near & free][:3]
    # ... and everything beyond the grown shape is free.
    far = dist > CORNER[name] * clearance + 1e-9
    assert free[far].all(), grid.centres[far & ~free][:3]
    assert far.sum() > 0.9 * len(free)


@pytest.mark.parametrize("field, value", [("voxel", 0.0), ("clearance", -0.01), ("lever", float("nan")),
                                          ("lever", 0)])
def test_bad_guide_options_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"guide {field} must be a finite number"):
        GuideOptions(**{field: value})


def test_grid_of_an_empty_scene_is_all_free_and_covers_the_reach(r2):
    grid = WorkspaceGrid(r2, Scene())
    assert grid.free.all()
    configs = np.random.default_rng(5).uniform(r2.lower, r2.upper, size=(200, r2.dof))
    tools = grid.guide(np.zeros(r2.dof), 1.0).tool_points(configs)
    top = grid.origin + (grid.shape - 1) * grid.options.voxel
    assert np.all(tools > grid.origin) and np.all(tools < top)   # no pose's tool point is clipped to the edge


def test_guide_is_zero_at_the_goal_and_follows_the_route_length_in_free_space(r2, scenes_dir):
    """With only the floor, the 6-connected route between voxels is their L1 distance (up to rounding)."""
    scene = load_scene(scenes_dir / "free.yaml")
    grid = WorkspaceGrid(r2, scene)
    checker = CollisionChecker(r2, scene)
    goal = np.array([0.3, 0.4, 0.5, 0.0, 0.6, 0.0])
    guide = grid.guide(goal, 1.0)
    assert guide.scale == pytest.approx(1.0 / GuideOptions().lever)
    assert guide(goal[None, :])[0] == 0.0
    goal_tool = guide.tool_points(goal[None, :])[0]

    rng = np.random.default_rng(11)
    configs = rng.uniform(r2.lower, r2.upper, size=(300, r2.dof))
    tools = guide.tool_points(configs)
    keep = [i for i in range(len(configs)) if tools[i, 2] > 0.15 and checker.is_state_valid(configs[i])]
    assert len(keep) >= 50
    configs, tools = configs[keep], tools[keep]
    metres = guide(configs) / guide.scale
    l1 = np.abs(tools - goal_tool).sum(axis=1)
    # Each of the two end points is rounded to its voxel centre: at most half a voxel per axis each.
    assert np.all(np.abs(metres - l1) <= 3 * VOXEL + 1e-9), np.max(np.abs(metres - l1))
    # Farther tool points get larger values.
    order = np.argsort(l1)
    assert metres[order[-1]] > metres[order[0]]
    assert np.corrcoef(metres, l1)[0, 1] > 0.99
    # The value is linear in the cost rate: cost_per_radian / lever per metre.
    doubled = grid.guide(goal, 2.0)
    np.testing.assert_allclose(doubled(configs), 2.0 * guide(configs))


def test_guide_values_are_the_route_lengths_of_the_tool_points_voxels(r2, scenes_dir):
    """The guide looks up the voxel of each tool point (WorkspaceGrid.index) and scales its route length."""
    scene = load_scene(scenes_dir / "shelf.yaml")
    grid = WorkspaceGrid(r2, scene)
    guide = grid.guide(np.array([0.41, 0.28, 0.97, -0.58, 1.07, -0.53]), 0.7)
    configs = np.random.default_rng(5).uniform(r2.lower, r2.upper, size=(200, r2.dof))
    idx = grid.index(guide.tool_points(configs))
    expected = guide.scale * guide.distance[idx[:, 0], idx[:, 1], idx[:, 2]]
    np.testing.assert_array_equal(guide(configs), expected)
    assert len(set(expected.tolist())) > 10   # not a constant: the sample spans many route lengths
    np.testing.assert_array_equal(guide(configs[:1]), expected[:1])


def _plain_wavefront(grid, goal_point):
    """Breadth-first search voxel by voxel (a reference independent of guide.py's array code)."""
    from collections import deque
    shape = tuple(int(n) for n in grid.shape)
    voxel = grid.options.voxel
    centres = grid.centres.reshape(shape + (3,))
    near = np.linalg.norm(centres - goal_point, axis=-1) <= grid.options.clearance + 1.5 * voxel
    free = grid.free | near
    source = tuple(int(v) for v in grid.index(goal_point[None, :])[0])
    steps = np.full(shape, -1)
    steps[source] = 0
    queue = deque([source])
    while queue:
        v = queue.popleft()
        for axis in range(3):
            for d in (-1, 1):
                w = list(v)
                w[axis] += d
                w = tuple(w)
                if 0 <= w[axis] < shape[axis] and free[w] and steps[w] < 0:
                    steps[w] = steps[v] + 1
                    queue.append(w)
    distance = steps * voxel
    distance[steps < 0] = (steps.max() + 2) * voxel
    return distance


@pytest.mark.parametrize("goal", [[0.41, 0.28, 0.97, -0.58, 1.07, -0.53],    # tool between two boards
                                  [0.23, 0.69, 1.78, 1.23, 1.25, -1.64]])       # tool 0.11 m above the floor
def test_wavefront_matches_a_plain_breadth_first_search(r2, scenes_dir, goal):
    grid = WorkspaceGrid(r2, load_scene(scenes_dir / "shelf.yaml"), GuideOptions(voxel=0.12))
    guide = grid.guide(np.array(goal), 1.0)
    reference = _plain_wavefront(grid, guide.tool_points(np.array(goal)[None, :])[0])
    np.testing.assert_array_equal(guide.distance, reference)
    assert (reference == reference.max()).sum() > 100   # the boards' and floor's voxels are unreachable


# Found by sampling the window scene (seeded) and checked below: valid configurations whose tool points lie
# behind the wall's solid part (below-right of the window), in front of it opposite, and behind the wall
# near the first one.
BEHIND_SOLID = [0.18, 0.35, 1.21, -2.04, -1.19, -2.4]     # tool ~ (0.94, 0.38, 0.78)
IN_FRONT = [0.42, -0.48, 2.2, 1.97, 0.62, -2.72]           # tool ~ (0.59, 0.41, 0.76)
BEHIND_NEAR = [0.08, 0.28, 1.2, 2.88, -1.39, 2.08]         # tool ~ (0.93, 0.01, 0.71)


#: The fine lattice these guide tests were written on: 0.1 rad rows, epsilon 3, the forward search alone first.
FINE = dict(joint_step=0.1, epsilon=3.0, bidirectional_after=1000)

@pytest.fixture(scope="module")
def window(r2, scenes_dir):
    scene = load_scene(scenes_dir / "window.yaml")
    return scene, WorkspaceGrid.for_scene(r2, scene), CollisionChecker(r2, scene)


def test_window_guide_routes_the_tool_around_the_solid_wall(r2, window):
    scene, grid, checker = window
    goal, start, near = (np.array(q) for q in (BEHIND_SOLID, IN_FRONT, BEHIND_NEAR))
    for q in (goal, start, near):
        assert checker.is_state_valid(q), checker.explain(q)
    guide = grid.guide(goal, 1.0)
    goal_tool, start_tool, near_tool = guide.tool_points(np.array([goal, start, near]))
    # Preconditions: the wall (x in [0.7, 0.8]) separates start from goal, and the straight tool segment
    # crosses occupied voxels; the near point is on the goal's side.
    assert start_tool[0] < 0.65 < 0.85 < goal_tool[0] and near_tool[0] > 0.85
    segment = start_tool + np.linspace(0.0, 1.0, 101)[:, None] * (goal_tool - start_tool)
    idx = grid.index(segment)
    assert not grid.free[idx[:, 0], idx[:, 1], idx[:, 2]].all()

    assert guide(goal[None, :])[0] == 0.0
    route = guide(start[None, :])[0] / guide.scale
    straight = float(np.linalg.norm(start_tool - goal_tool))
    l1 = float(np.abs(start_tool - goal_tool).sum())
    assert route > 2.0 * straight, (route, straight)
    assert route > l1 + 0.5, (route, l1)          # a real detour to the window, not the grid's L1 metric
    # On the goal's side of the wall the route is direct.
    near_route = guide(near[None, :])[0] / guide.scale
    assert abs(near_route - float(np.abs(near_tool - goal_tool).sum())) <= 3 * VOXEL + 1e-9
    assert near_route < route


def test_window_guide_puts_voxels_inside_the_wall_beyond_every_reachable_one(r2, window):
    """Voxels in the wall and the free ones the wave cannot reach (under the floor) get one value, larger
    than that of every free voxel above the floor."""
    _scene, grid, _checker = window
    guide = grid.guide(np.array(BEHIND_SOLID), 1.0)
    inside_wall = tuple(grid.index(np.array([[0.75, 0.6, 0.5]]))[0])
    assert not grid.free[inside_wall]
    above_floor = grid.free & (grid.centres[:, 2] > 0.1).reshape(grid.free.shape)
    assert above_floor.sum() > 0.4 * grid.free.size
    assert guide.distance[inside_wall] > guide.distance[above_floor].max()
    assert guide.distance[inside_wall] == guide.distance.max()


def test_for_scene_builds_a_grid_once_per_robot_scene_and_options(r2, scenes_dir, window):
    scene, grid, _checker = window
    assert WorkspaceGrid.for_scene(r2, scene) is grid
    assert WorkspaceGrid.for_scene(r2, scene, GuideOptions()) is grid
    # The same scene file loaded again has the same obstacles: the same grid.
    assert WorkspaceGrid.for_scene(r2, load_scene(scenes_dir / "window.yaml")) is grid
    other = WorkspaceGrid.for_scene(r2, load_scene(scenes_dir / "table.yaml"))
    assert other is not grid and other.scene.names != scene.names
    assert not np.array_equal(other.free, grid.free)
    coarse = WorkspaceGrid.for_scene(r2, scene, GuideOptions(voxel=0.12))
    assert coarse is not grid and coarse.options.voxel == 0.12
    assert WorkspaceGrid.for_scene(r2, scene) is grid      # still cached after the others


# -- planning the window tasks ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def window_tasks(r2, tasks_dir):
    ts = load_tasks(tasks_dir / "window.yaml", r2)
    assert ts.names() == ("through_from_left", "through_from_front", "through_from_right")
    return ts


@pytest.fixture(scope="module")
def window_results(r2, window_tasks):
    """Plan every window task with the guide on and off on the fine lattice (0.1 rad, epsilon 3, the forward search
    alone for 1000 expansions), where through_from_front needs fewer expansions than guide_after and
    through_from_left more; return {(guide, task name): (planner, result)}."""
    scene = window_tasks.scene()
    out = {}
    for guide in (True, False):
        planner = JointSpacePlanner(r2, CollisionChecker(r2, scene, margin=PLAN_MARGIN),
                                    options=PlannerOptions(timeout=30.0, guide=guide, **FINE))
        for task in window_tasks:
            out[guide, task.name] = (planner, planner.plan(np.array(task.start), np.array(task.goal)))
    return out


@pytest.mark.parametrize("guide", [True, False], ids=["guide", "no_guide"])
def test_planner_solves_the_window_tasks_with_and_without_the_guide(r2, window_tasks, window_results, guide):
    dense = CollisionChecker(r2, window_tasks.scene())
    step = dense.resolution / 5
    for task in window_tasks:
        _planner, result = window_results[guide, task.name]
        np.testing.assert_array_equal(result.path[0], task.start)
        np.testing.assert_array_equal(result.path[-1], task.goal)
        assert result.path_points >= 3
        assert result.epsilon >= 1.0 and np.isfinite(result.cost)
        report = verify_path(dense, result.path, step=step)
        assert report.ok, (task.name, report.reason)
        assert report.samples > len(result.path)


def test_the_guide_changes_only_searches_that_outlast_guide_after(window_results):
    """through_from_front needs fewer than guide_after expansions: the same search with the guide on;
    through_from_left needs more, and the guided search expands fewer points."""
    after = PlannerOptions().guide_after
    _p, easy_on = window_results[True, "through_from_front"]
    _p, easy_off = window_results[False, "through_from_front"]
    assert easy_off.expansions < after
    assert easy_on.path.tolist() == easy_off.path.tolist() and easy_on.expansions == easy_off.expansions
    _p, hard_on = window_results[True, "through_from_left"]
    _p, hard_off = window_results[False, "through_from_left"]
    assert hard_off.expansions > after
    assert hard_on.expansions < hard_off.expansions, (hard_on.expansions, hard_off.expansions)


def test_a_guide_after_beyond_the_search_never_builds_the_grid(r2, window_tasks, window_results):
    task = window_tasks.tasks[0]
    planner = JointSpacePlanner(r2, CollisionChecker(r2, window_tasks.scene(), margin=PLAN_MARGIN),
                                options=PlannerOptions(timeout=30.0, guide=True, guide_after=10**9, **FINE))
    result = planner.plan(np.array(task.start), np.array(task.goal))
    _p, unguided = window_results[False, task.name]
    assert result.path.tolist() == unguided.path.tolist() and result.expansions == unguided.expansions
    assert planner._grid is None   # the lazy guide was never called
