"""The 3D world of the paper experiment: Coal collision, bounds, bottleneck, long-step motion checks."""

import numpy as np
import pytest

from aastar_ros.core import AdaptiveMatrix, SearchExhaustedError, plan
from aastar_ros.experiments.world3d import FREE, OCCUPIED, PAPER_WORLD, SMALL_WORLD, World3D, WorldSpec


@pytest.fixture(scope="module")
def paper_world():
    return World3D(PAPER_WORLD)


@pytest.fixture(scope="module")
def small_world():
    world = World3D(SMALL_WORLD)
    world.precompute()
    return world


@pytest.mark.parametrize("pose, occupied", [
    ((14, 16, 0), False),   # the start
    ((70, 66, 0), False),   # the goal
    ((14, 47, 0), False),   # L spans y 47..57, the wall starts at 57.5
    ((14, 48, 0), True),    # L spans y 48..58: 0.5 into the wall
    ((30, 60, 0), True),    # corner inside the wall
    ((60, 37, 18), False),  # 90 deg: legs x 50..60, y 37..57, just under the wall
    ((0, 0, 0), False),     # L spans x 0..20, y 0..10; bounds at -0.5
    ((0, 0, 18), True),     # 90 deg: short leg reaches x = -10, through the -x bound
    ((10, 0, 18), False),   # 90 deg: x 0..10, y 0..20
    ((117, 50, 36), False), # 180 deg: x 97..117, y 40..50
    ((117, 50, 0), True),   # 0 deg: long leg reaches x = 137, through the +x bound
])
def test_hand_picked_reference_points(paper_world, pose, occupied):
    assert paper_world.occupied(*pose) is occupied
    assert paper_world.is_state_valid(np.array(pose, dtype=float)) is (not occupied)


def test_rotated_pose_against_geometry(paper_world):
    # 45 deg at (40, 30): the long leg's tip sits at (40 + 20 cos45, 30 + 20 sin45) = (54.1, 44.1),
    # clear of the wall (y >= 57.5); moving the corner up to y = 44 puts the tip at y 58.1.
    assert not paper_world.occupied(40, 30, 9)
    tip = paper_world.outline(40, 30, 9)[1]
    np.testing.assert_allclose(tip, [40 + 20 * np.sqrt(0.5), 30 + 20 * np.sqrt(0.5)])
    assert paper_world.occupied(40, 44, 9)


def _axis_aligned_occupancy(spec: WorldSpec, t: int) -> np.ndarray:
    """Occupancy of one axis-aligned orientation (0, 90, 180, 270 deg) from rectangle overlap alone."""
    a, b, w = spec.long_leg_units, spec.short_leg_units, spec.leg_thickness_units
    quarter = round(t * spec.theta_step_deg / 90.0) % 4
    legs = [(0, a, 0, w), (0, w, 0, b)]                    # x0, x1, y0, y1 in the L's frame
    rot = {0: lambda x0, x1, y0, y1: (x0, x1, y0, y1), 1: lambda x0, x1, y0, y1: (-y1, -y0, x0, x1),
           2: lambda x0, x1, y0, y1: (-x1, -x0, -y1, -y0), 3: lambda x0, x1, y0, y1: (y0, y1, -x1, -x0)}[quarter]
    legs = [rot(*leg) for leg in legs]
    walls = [(-1e9, spec.gap_x_min_units, spec.wall_y_min_units, spec.wall_y_max_units),
             (spec.gap_x_max_units, 1e9, spec.wall_y_min_units, spec.wall_y_max_units)]
    lo_x, hi_x, lo_y, hi_y = -0.5, spec.nx - 0.5, -0.5, spec.ny - 0.5
    occ = np.zeros((spec.nx, spec.ny), dtype=bool)
    for i in range(spec.nx):
        for j in range(spec.ny):
            for x0, x1, y0, y1 in legs:
                x0, x1, y0, y1 = x0 + i, x1 + i, y0 + j, y1 + j
                outside = x0 < lo_x or x1 > hi_x or y0 < lo_y or y1 > hi_y
                hit = any(x0 < wx1 and x1 > wx0 and y0 < wy1 and y1 > wy0 for wx0, wx1, wy0, wy1 in walls)
                if outside or hit:
                    occ[i, j] = True
    return occ


@pytest.mark.parametrize("t", [0, 9, 18, 27])
def test_coal_matches_rectangle_overlap_at_right_angles(small_world, t):
    expected = _axis_aligned_occupancy(SMALL_WORLD, t)
    got = small_world.occupancy[:, :, t] == OCCUPIED
    assert np.array_equal(got, expected), np.argwhere(got != expected)[:5]


def test_precompute_equals_lazy_checks(small_world):
    lazy = World3D(SMALL_WORLD)
    rng = np.random.default_rng(3)
    for i, j, t in zip(rng.integers(0, 40, 300), rng.integers(0, 40, 300), rng.integers(0, 36, 300)):
        assert lazy.occupied(i, j, t) == (small_world.occupancy[i, j, t] == OCCUPIED)
    assert set(np.unique(small_world.occupancy)) <= {FREE, OCCUPIED}


def test_outside_the_grid_is_invalid(small_world):
    for q in ([-1, 5, 0], [40, 5, 0], [5, 5, -1], [5, 5, 36]):
        assert not small_world.is_state_valid(np.array(q, dtype=float))
    with pytest.raises(ValueError, match="3 finite numbers"):
        small_world.is_state_valid(np.array([1.0, 2.0]))


@pytest.mark.parametrize("spec", [SMALL_WORLD, PAPER_WORLD], ids=["small", "paper"])
def test_bottleneck_forces_rotation(spec):
    """With the orientation held at the start's, no path exists; with rotation, one does."""
    world = World3D(spec)
    start, goal = world.start_goal()
    t0 = start[2]
    fixed = AdaptiveMatrix.unit([1.0, 1.0])
    with pytest.raises(SearchExhaustedError):
        plan(fixed, start[:2], goal[:2], lambda q: world.is_state_valid([q[0], q[1], t0]),
             lambda a, b: world.is_motion_valid([a[0], a[1], t0], [b[0], b[1], t0]))
    if spec is SMALL_WORLD:
        result = plan(AdaptiveMatrix.unit([1.0, 1.0, 1.0]), start, goal, world.is_state_valid, world.is_motion_valid)
        y = result.path[:, 1]
        wall_rows = (y + 0.5 > spec.wall_y_min_units) & (y - 0.5 < spec.wall_y_max_units)
        assert wall_rows.any()
        assert np.all(np.abs(result.path[wall_rows, 2] - t0) * spec.theta_step_deg >= 30)


def test_long_step_never_jumps_through_the_wall(small_world):
    below, above = np.array([10.0, 10.0, 9.0]), np.array([10.0, 30.0, 9.0])   # 90 deg, x 6..10
    assert small_world.is_state_valid(below) and small_world.is_state_valid(above)
    assert not small_world.is_motion_valid(below, above)
    # The same long step through the gap is fine: at 90 deg the L spans x 21..25 there.
    assert small_world.is_motion_valid(np.array([25.0, 10.0, 9.0]), np.array([25.0, 24.0, 9.0]))


def test_long_rotation_checks_the_orientations_between(small_world):
    # Under the wall's left part: at 0 and 180 deg the L lies flat (y 8..16), at 90 deg it reaches y 20.
    a, b = np.array([12.0, 12.0, 0.0]), np.array([12.0, 12.0, 18.0])
    assert small_world.is_state_valid(a) and small_world.is_state_valid(b)
    assert not small_world.is_state_valid(np.array([12.0, 12.0, 9.0]))
    assert not small_world.is_motion_valid(a, b)


def test_bad_spec_is_refused():
    with pytest.raises(ValueError, match="start x=50"):
        WorldSpec(nx=40, start=(50, 1, 0))
    with pytest.raises(ValueError, match="leg_thickness_units"):
        World3D(WorldSpec(leg_thickness_units=15.0))
