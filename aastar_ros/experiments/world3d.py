"""The paper's 3D world: an L-shaped object in a plane, a wall with a bottleneck.

Configuration space: reference points ``(x, y, t)`` on a grid of ``nx * ny * n_theta``
points. ``x`` and ``y`` are in grid units (one unit = the spacing of reference
points), ``t`` is the orientation index (one unit = ``theta_step_deg`` degrees,
5 deg in the paper), so the paper's unit matrix A_0 moves one reference point per
step. Orientation is a bounded grid dimension (``0 <= t < n_theta``); the search
does not wrap around from 355 deg to 0 deg.

The object's reference point r_O is the outer corner of the L. Collision of the
object at a reference point is computed with Coal (``coal.Box`` for both legs of
the L, the wall pieces and the four workspace bounds, ``coal.collide``) and cached
per reference point in an occupancy array. The planner sees the world only through
:meth:`World3D.is_state_valid` and :meth:`World3D.is_motion_valid`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import coal
import numpy as np

UNKNOWN = -1
FREE = 0
OCCUPIED = 1

# Half-integer obstacle faces keep every axis-aligned pose at least 0.5 units away
# from touching contact, where a collision answer would depend on round-off.
_FACE = 0.5
_SLAB_DEPTH = 1.0  # z extent of every box (units); all geometry lies in the plane z = 0
_BOUND_THICKNESS = 50.0  # units; thick enough that no pose can reach past a bound


@dataclass(frozen=True)
class WorldSpec:
    """Size of the grid, the L-shaped object, the wall, and the task.

    Lengths in grid units (the spacing of reference points in x and y); orientation
    in grid steps of ``theta_step_deg`` degrees.
    """

    nx: int = 118
    ny: int = 118
    n_theta: int = 72
    theta_step_deg: float = 5.0
    long_leg_units: float = 20.0
    short_leg_units: float = 10.0
    leg_thickness_units: float = 3.0
    wall_y_min_units: float = 57.5
    wall_y_max_units: float = 63.5
    gap_x_min_units: float = 56.5
    gap_x_max_units: float = 70.5
    start: tuple[int, int, int] = (14, 16, 0)
    goal: tuple[int, int, int] = (70, 66, 0)

    def __post_init__(self) -> None:
        for name in ("nx", "ny", "n_theta"):
            if int(getattr(self, name)) < 2:
                raise ValueError(f"WorldSpec.{name} must be >= 2, got {getattr(self, name)}")
        for name in ("long_leg_units", "short_leg_units", "leg_thickness_units", "theta_step_deg"):
            if not getattr(self, name) > 0:
                raise ValueError(f"WorldSpec.{name} must be > 0, got {getattr(self, name)}")
        if not self.wall_y_min_units < self.wall_y_max_units:
            raise ValueError("WorldSpec.wall_y_min_units must be < wall_y_max_units")
        if not self.gap_x_min_units < self.gap_x_max_units:
            raise ValueError("WorldSpec.gap_x_min_units must be < gap_x_max_units")
        for name in ("start", "goal"):
            p = getattr(self, name)
            if len(p) != 3:
                raise ValueError(f"WorldSpec.{name} must be (x, y, t), got {p!r}")
            for value, size, dim in zip(p, self.shape, "xyt"):
                if not 0 <= int(value) < size:
                    raise ValueError(f"WorldSpec.{name} {dim}={value} outside the grid [0, {size - 1}]")

    @property
    def shape(self) -> tuple[int, int, int]:
        return (int(self.nx), int(self.ny), int(self.n_theta))

    @property
    def size(self) -> int:
        return int(self.nx) * int(self.ny) * int(self.n_theta)


#: The paper's world: 118 x 118 x 72 = 1 002 528 reference points, 5 deg per orientation step.
PAPER_WORLD = WorldSpec()

#: A reduced world for quick runs and tests: 40 x 40 x 36 reference points, 10 deg per step.
SMALL_WORLD = WorldSpec(
    nx=40, ny=40, n_theta=36, theta_step_deg=10.0,
    long_leg_units=8.0, short_leg_units=4.0, leg_thickness_units=1.0,
    wall_y_min_units=19.5, wall_y_max_units=21.5, gap_x_min_units=20.5, gap_x_max_units=26.5,
    start=(6, 6, 0), goal=(30, 25, 0),
)

WORLDS = {"paper": PAPER_WORLD, "small": SMALL_WORLD}


@dataclass(frozen=True)
class Obstacle:
    """Axis-aligned box obstacle in the plane: ``[x_min, x_max] x [y_min, y_max]`` (units)."""

    name: str
    x_min: float
    x_max: float
    y_min: float
    y_max: float


@dataclass
class CollisionStats:
    """Counters of the collision checker (Coal calls, cached answers, time in seconds)."""

    coal_calls: int = 0
    states_computed: int = 0
    cache_hits: int = 0
    motion_checks: int = 0
    precompute_time_s: float = 0.0


class World3D:
    """Occupancy of the L-shaped object over the 3D grid, computed with Coal on demand."""

    def __init__(self, spec: WorldSpec = WorldSpec()) -> None:
        self.spec = spec
        a, b, w = spec.long_leg_units, spec.short_leg_units, spec.leg_thickness_units
        if w >= min(a, b):
            raise ValueError("WorldSpec.leg_thickness_units must be smaller than both legs of the L")
        # The L in its own frame: the corner r_O at the origin, the long leg along +x,
        # the short leg along +y.
        self._legs = [
            (coal.Box(a, w, _SLAB_DEPTH), np.array([a / 2.0, w / 2.0, 0.0])),
            (coal.Box(w, b, _SLAB_DEPTH), np.array([w / 2.0, b / 2.0, 0.0])),
        ]
        self._outline_local = np.array([[0, 0], [a, 0], [a, w], [w, w], [w, b], [0, b]], dtype=float)
        self.obstacles = self._make_obstacles()
        self._obstacle_geoms = [
            (coal.Box(o.x_max - o.x_min, o.y_max - o.y_min, _SLAB_DEPTH),
             coal.Transform3s(np.eye(3), np.array([(o.x_min + o.x_max) / 2, (o.y_min + o.y_max) / 2, 0.0])))
            for o in self.obstacles
        ]
        self._obstacle_boxes = np.array([[o.x_min, o.x_max, o.y_min, o.y_max] for o in self.obstacles])
        self._request = coal.CollisionRequest()
        self._result = coal.CollisionResult()
        self.occupancy = np.full(spec.shape, UNKNOWN, dtype=np.int8)
        self._off_grid: dict[tuple[float, float, float], bool] = {}
        self.stats = CollisionStats()
        # Per orientation: rotation matrix and the L's local AABB (relative to r_O),
        # used to skip Coal for obstacles whose box cannot touch the L.
        self._rot_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ geometry
    def _make_obstacles(self) -> list[Obstacle]:
        s = self.spec
        x_lo, x_hi = -_FACE, s.nx - 1 + _FACE
        y_lo, y_hi = -_FACE, s.ny - 1 + _FACE
        t = _BOUND_THICKNESS
        obstacles = [
            Obstacle("bound -x", x_lo - t, x_lo, y_lo - t, y_hi + t),
            Obstacle("bound +x", x_hi, x_hi + t, y_lo - t, y_hi + t),
            Obstacle("bound -y", x_lo - t, x_hi + t, y_lo - t, y_lo),
            Obstacle("bound +y", x_lo - t, x_hi + t, y_hi, y_hi + t),
        ]
        if s.gap_x_min_units > x_lo:
            obstacles.append(Obstacle("wall left", x_lo, s.gap_x_min_units, s.wall_y_min_units, s.wall_y_max_units))
        if s.gap_x_max_units < x_hi:
            obstacles.append(Obstacle("wall right", s.gap_x_max_units, x_hi, s.wall_y_min_units, s.wall_y_max_units))
        return obstacles

    def angle_rad(self, t: float) -> float:
        """Return the orientation of index ``t`` in radians."""
        return math.radians(float(t) * self.spec.theta_step_deg)

    def _rotation(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(float(t), 9)
        hit = self._rot_cache.get(key)
        if hit is None:
            th = self.angle_rad(t)
            c, s = math.cos(th), math.sin(th)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pts = self._outline_local @ rot[:2, :2].T
            aabb = np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])
            hit = (rot, aabb)
            self._rot_cache[key] = hit
        return hit

    def outline(self, x: float, y: float, t: float) -> np.ndarray:
        """Return the L's outline polygon (6, 2) at pose ``(x, y, t)`` in world units."""
        rot, _ = self._rotation(t)
        return self._outline_local @ rot[:2, :2].T + np.array([x, y])

    def collides(self, x: float, y: float, t: float) -> bool:
        """Return True when the L at pose ``(x, y, t)`` intersects a wall or a bound (Coal)."""
        rot, aabb = self._rotation(t)
        lo_x, hi_x, lo_y, hi_y = aabb[0] + x, aabb[1] + x, aabb[2] + y, aabb[3] + y
        boxes = self._obstacle_boxes
        near = (boxes[:, 0] <= hi_x) & (boxes[:, 1] >= lo_x) & (boxes[:, 2] <= hi_y) & (boxes[:, 3] >= lo_y)
        if not near.any():
            return False
        origin = np.array([x, y, 0.0])
        req, res = self._request, self._result
        for leg, centre in self._legs:
            tf = coal.Transform3s(rot, origin + rot @ centre)
            for k in np.flatnonzero(near):
                geom, otf = self._obstacle_geoms[k]
                res.clear()
                self.stats.coal_calls += 1
                if coal.collide(leg, tf, geom, otf, req, res):
                    return True
        return False

    # ------------------------------------------------------------------ grid
    def in_grid(self, i: int, j: int, t: int) -> bool:
        nx, ny, nt = self.spec.shape
        return 0 <= i < nx and 0 <= j < ny and 0 <= t < nt

    def occupied(self, i: int, j: int, t: int) -> bool:
        """Return True when reference point ``(i, j, t)`` is occupied (outside the grid counts as occupied)."""
        if not self.in_grid(i, j, t):
            return True
        v = self.occupancy[i, j, t]
        if v == UNKNOWN:
            self.stats.states_computed += 1
            v = OCCUPIED if self.collides(i, j, t) else FREE
            self.occupancy[i, j, t] = v
        else:
            self.stats.cache_hits += 1
        return v == OCCUPIED

    def precompute(self) -> float:
        """Fill the whole occupancy array with Coal; return the time taken in seconds."""
        t0 = time.perf_counter()
        nx, ny, nt = self.spec.shape
        xs = np.arange(nx)
        ys = np.arange(ny)
        for t in range(nt):
            _, aabb = self._rotation(t)
            layer = self.occupancy[:, :, t]
            unknown = layer == UNKNOWN
            # Reference points whose L-AABB overlaps no obstacle box are free without a Coal call.
            near = np.zeros((nx, ny), dtype=bool)
            for bx0, bx1, by0, by1 in self._obstacle_boxes:
                mx = (xs + aabb[0] <= bx1) & (xs + aabb[1] >= bx0)
                my = (ys + aabb[2] <= by1) & (ys + aabb[3] >= by0)
                near |= mx[:, None] & my[None, :]
            layer[unknown & ~near] = FREE
            for i, j in zip(*np.nonzero(unknown & near)):
                layer[i, j] = OCCUPIED if self.collides(i, j, t) else FREE
                self.stats.states_computed += 1
        elapsed = time.perf_counter() - t0
        self.stats.precompute_time_s += elapsed
        return elapsed

    # ------------------------------------------------------------------ planner callables
    def _grid_index(self, q) -> tuple[int, int, int] | None:
        r = np.rint(q)
        if np.all(np.abs(np.asarray(q, dtype=float) - r) <= 1e-6):
            return int(r[0]), int(r[1]), int(r[2])
        return None

    def _pose_occupied(self, q) -> bool:
        idx = self._grid_index(q)
        if idx is not None:
            return self.occupied(*idx)
        x, y, t = (float(v) for v in q)
        nx, ny, nt = self.spec.shape
        if not (0 <= x <= nx - 1 and 0 <= y <= ny - 1 and 0 <= t <= nt - 1):
            return True
        key = (round(x, 6), round(y, 6), round(t, 6))
        hit = self._off_grid.get(key)
        if hit is None:
            hit = self.collides(x, y, t)
            self._off_grid[key] = hit
        return hit

    def is_state_valid(self, q) -> bool:
        """Return True when the object at configuration ``q = (x, y, t)`` is collision-free."""
        q = np.asarray(q, dtype=float)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"configuration must be 3 finite numbers (x, y, t), got {q!r}")
        return not self._pose_occupied(q)

    def is_motion_valid(self, q_from, q_to) -> bool:
        """Return True when every reference point along the segment is free.

        The segment is sampled with at most one grid unit per dimension between
        samples (so a learned step of +7 in x checks all 6 points it passes over);
        samples on grid points use the occupancy cache, others are checked with Coal.
        """
        a = np.asarray(q_from, dtype=float)
        b = np.asarray(q_to, dtype=float)
        self.stats.motion_checks += 1
        n = int(math.ceil(float(np.max(np.abs(b - a))) - 1e-9))
        for s in range(1, n + 1):
            q = a + (b - a) * (s / n)
            if self._pose_occupied(q):
                return False
        return True

    def start_goal(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the task's start and goal configurations as float arrays."""
        return np.array(self.spec.start, dtype=float), np.array(self.spec.goal, dtype=float)

    def describe(self) -> dict:
        """Return a JSON-ready description of the world."""
        s = self.spec
        return {
            "grid": list(s.shape), "reference_points": s.size, "theta_step_deg": s.theta_step_deg,
            "object": {"shape": "L", "long_leg_units": s.long_leg_units, "short_leg_units": s.short_leg_units,
                       "leg_thickness_units": s.leg_thickness_units, "reference_point": "outer corner of the L"},
            "obstacles": [vars(o) for o in self.obstacles],
            "start": list(s.start), "goal": list(s.goal),
        }
