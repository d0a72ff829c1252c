"""A workspace guide for the joint-space search: how far the tool point still has to travel around obstacles.

Joint-space heuristics are blind to obstacles: in front of a wall with a window, the cheapest-looking joint
motion drives the arm straight into the wall and the search must fill the whole pocket before it finds the
window. Search-based arm planners (SBPL/SMPL, Cohen, Chitta and Likhachev) add a breadth-first search of the
end effector's voxel grid from the goal around the obstacles. We do the same: a 6-connected wavefront over
voxels free of (inflated) obstacles gives, for every voxel, the length of a collision-free route of the tool
point to the goal. `WorkspaceGuide.__call__` maps joint configurations to that length in cost units.

The guide is not admissible (it is an estimate, not a bound); the core uses it only to order passes with
epsilon > 1 and proves each answer's bound with its own admissible heuristic.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .model import RobotModel
from .scene import Scene


@dataclass(frozen=True)
class GuideOptions:
    """Options of the workspace guide.

    voxel: edge of a voxel [m].
    clearance: obstacles are inflated by this distance [m] for the tool point's route.
    lever: tool travel assumed per radian of joint motion [m/rad]; one metre of route costs
        cost_per_radian / lever. How the defaults were chosen: docs/tuning.md.
    frame: robot frame whose origin is the tool point; None = the last frame of the model.
    """

    voxel: float = 0.08
    clearance: float = 0.05
    lever: float = 0.2
    frame: str | None = None

    def __post_init__(self):
        for name, low, strict in (("voxel", 0.0, True), ("clearance", 0.0, False), ("lever", 0.0, True)):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and math.isfinite(value) and (value > low if strict else value >= low)
            if not ok:
                raise ValueError(f"guide {name} must be a finite number {'>' if strict else '>='} {low:g}, "
                                 f"got {value!r}")


def _local(obstacle, points: np.ndarray) -> np.ndarray:
    """Return points [m, base frame] in the obstacle's frame, R^T (p - t), summed in order (as the compiled grid)."""
    placement = obstacle.placement()
    d = points - placement.translation
    rot = np.asarray(placement.rotation)
    return d[:, :1] * rot[0] + d[:, 1:2] * rot[1] + d[:, 2:3] * rot[2]


def _inside(obstacle, points: np.ndarray, inflate: float) -> np.ndarray:
    """Return which points [m, base frame] lie inside the obstacle grown by `inflate` [m]."""
    local = _local(obstacle, points)
    if obstacle.shape == "box":
        half = np.array(obstacle.params, dtype=float) / 2 + inflate
        return np.all(np.abs(local) <= half, axis=1)
    if obstacle.shape == "sphere":
        x, y, z = local.T
        return np.sqrt(x * x + y * y + z * z) <= obstacle.params[0] + inflate
    if obstacle.shape == "cylinder":
        radius, length = obstacle.params
        return ((np.hypot(local[:, 0], local[:, 1]) <= radius + inflate)
                & (np.abs(local[:, 2]) <= length / 2 + inflate))
    lo, hi = _local_bounds(obstacle)
    return np.all((local >= lo - inflate) & (local <= hi + inflate), axis=1)


def _local_bounds(obstacle) -> tuple[np.ndarray, np.ndarray]:
    """Return a mesh's axis-aligned bounding box in its own frame (conservative for a guide)."""
    geometry = obstacle.geometry()
    geometry.computeLocalAABB()
    box = geometry.aabb_local
    return np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)


def _compiled_module(backend: str):
    """Return aastar_native._robot for backend "auto"/"native" when installed, else None."""
    if backend == "python":
        return None
    try:
        from aastar_native import _robot
    except ImportError as exc:
        if backend == "native":
            raise ValueError(f"backend 'native': the compiled guide is not installed ({exc})") from exc
        return None
    return _robot


class WorkspaceGrid:
    """The voxels around a robot that its tool point may cross in a scene; built once per scene."""

    def __init__(self, robot: RobotModel, scene: Scene, options: GuideOptions = GuideOptions(), backend: str = "auto"):
        self.robot, self.scene, self.options = robot, scene, options
        self.compiled = _compiled_module(backend)   # the grid and the wavefronts compiled (same values), or None
        model = robot.model
        frame = options.frame if options.frame is not None else model.frames[len(model.frames) - 1].name
        self.frame_id = model.getFrameId(frame)
        reach = sum(float(np.linalg.norm(p.translation)) for p in model.jointPlacements[1:])
        reach += float(np.linalg.norm(model.frames[self.frame_id].placement.translation)) + 0.1
        voxel = options.voxel
        n = int(np.ceil(2 * reach / voxel)) + 1
        self.origin = np.full(3, -reach)
        self.shape = np.array([n, n, n])
        axes = [self.origin[j] + voxel * np.arange(n) for j in range(3)]
        self.centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        if self.compiled is not None:
            self.free = self._compiled_free(scene, n)
        else:
            occupied = np.zeros(len(self.centres), dtype=bool)
            for obstacle in scene.obstacles:
                occupied |= _inside(obstacle, self.centres, options.clearance)
            self.free = ~occupied.reshape(tuple(self.shape))
        self._last = n - 1

    def _compiled_free(self, scene: Scene, n: int) -> np.ndarray:
        kinds, params, rotations, translations = [], [], [], []
        for obstacle in scene.obstacles:
            kind = ("box", "sphere", "cylinder").index(obstacle.shape) if obstacle.shape != "mesh" else 3
            if kind == 3:
                lo, hi = _local_bounds(obstacle)
                params.append([float(v) for v in np.concatenate([lo, hi])])
            else:
                params.append([float(v) for v in obstacle.params])
            placement = obstacle.placement()
            kinds.append(kind)
            rotations.append([float(v) for v in np.asarray(placement.rotation).ravel()])
            translations.append([float(v) for v in placement.translation])
        free = self.compiled.free_voxels([float(v) for v in self.origin], float(self.options.voxel), n, kinds, params,
                                         rotations, translations, float(self.options.clearance))
        return np.asarray(free).astype(bool)

    _cache: "OrderedDict[tuple, WorkspaceGrid]" = OrderedDict()
    _cache_lock = threading.Lock()

    @classmethod
    def for_scene(cls, robot: RobotModel, scene: Scene, options: GuideOptions = GuideOptions(),
                  backend: str = "auto") -> "WorkspaceGrid":
        """Return the grid of (robot, scene, options), built once and kept for the last few scenes."""
        backend = "native" if _compiled_module(backend) is not None else "python"   # "auto" resolved: one entry
        key = (id(robot.model), scene.obstacles, options, backend)
        with cls._cache_lock:
            grid = cls._cache.get(key)
            if grid is not None and grid.robot.model is robot.model:
                cls._cache.move_to_end(key)
                return grid
        grid = cls(robot, scene, options, backend)
        with cls._cache_lock:
            cls._cache[key] = grid
            while len(cls._cache) > 8:
                cls._cache.popitem(last=False)
        return grid

    def index(self, points: np.ndarray) -> np.ndarray:
        """Return the index (n, 3) of the voxel whose centre is nearest to each point (rows of `points`, m),
        clipped to the grid."""
        offset = (np.asarray(points, dtype=float).reshape(-1, 3) - self.origin) / self.options.voxel
        idx = np.floor(offset + 0.5).astype(int)
        np.maximum(idx, 0, out=idx)   # in place: np.clip costs twice as much on a few points
        return np.minimum(idx, self._last, out=idx)

    def guide(self, goal, cost_per_radian: float) -> "WorkspaceGuide":
        """Return the guide towards the goal configuration `goal` [rad]."""
        return WorkspaceGuide(self, goal, cost_per_radian)


class WorkspaceGuide:
    """Tool-point route length to the goal around the obstacles, in cost units, as a search guide.

    Args:
        grid: the scene's workspace grid.
        goal: goal configuration [rad], robot.joint_names order; or several (n, dof): the route to the nearest.
        cost_per_radian: cost rate of the matrix (cost per radian of joint motion).
    """

    def __init__(self, grid: WorkspaceGrid, goal, cost_per_radian: float):
        self.grid = grid
        self.model = grid.robot.model
        self.data = self.model.createData()
        self.frame_id = grid.frame_id
        self.scale = cost_per_radian / grid.options.lever
        self.distance = self._wavefront(self.tool_points(np.atleast_2d(np.asarray(goal, dtype=float))))

    def tool_point(self, q: np.ndarray) -> np.ndarray:
        """Return the tool point [m] of the configuration `q`."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).translation

    def tool_points(self, configs: np.ndarray) -> np.ndarray:
        """Return the tool point [m] of each configuration (rows of `configs`)."""
        return np.array([self.tool_point(q).tolist() for q in configs]).reshape(-1, 3)

    def _wavefront(self, goal_points: np.ndarray) -> np.ndarray:
        """Return the route length [m] from every voxel to the nearest goal's voxel (6-connected, through free
        voxels); goal_points (n, 3) [m]."""
        grid = self.grid
        voxel, shape = grid.options.voxel, tuple(grid.shape)
        if grid.compiled is not None:
            return np.asarray(grid.compiled.wavefront(np.ascontiguousarray(grid.free, dtype=np.uint8),
                                                      [float(v) for v in grid.origin], float(voxel),
                                                      np.ascontiguousarray(goal_points, dtype=float),
                                                      float(grid.options.clearance)))
        free = np.pad(grid.free, 1)   # a blocked border: neighbours never leave the grid
        radius = grid.options.clearance + 1.5 * voxel
        sources = grid.index(goal_points)
        reach = int(math.ceil(radius / voxel)) + 1
        inner = free[1:-1, 1:-1, 1:-1]   # a view: writes go to `free`
        for goal_point, source in zip(goal_points, sources):
            # A goal may sit close to a surface: free its neighbourhood so the wave can leave it.
            box = tuple(slice(max(c - reach, 0), min(c + reach + 1, n)) for c, n in zip(source, shape))
            d = grid.centres.reshape(shape + (3,))[box] - goal_point
            inner[box] |= np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]) <= radius
        # Breadth-first over the frontier's flat indices: each voxel is touched once per neighbour.
        padded = free.shape
        free = free.ravel()
        offsets = np.array([1, -1, padded[2], -padded[2], padded[1] * padded[2], -padded[1] * padded[2]])
        steps = np.full(free.size, -1, dtype=np.int32)
        owner = np.empty(free.size, dtype=np.int64)   # which copy of a voxel reached twice in a layer is kept
        frontier = np.unique(np.ravel_multi_index(tuple((sources + 1).T), padded))
        steps[frontier] = 0
        n = 0
        while frontier.size:
            n += 1
            nb = (frontier[:, None] + offsets).ravel()
            nb = nb[free[nb] & (steps[nb] < 0)]
            steps[nb] = n
            # Keep one copy of each voxel: exactly one position wins the write of its index.
            positions = np.arange(nb.size)
            owner[nb] = positions
            frontier = nb[owner[nb] == positions]
        steps = steps.reshape(padded)[1:-1, 1:-1, 1:-1]
        distance = steps.astype(float) * voxel
        # Unreachable voxels (inside obstacles, enclosed): beyond every reachable one.
        distance[steps < 0] = (n + 1) * voxel
        return distance

    def compiled(self):
        """Return this guide as the compiled aastar_native Guide (same values, no Python per call), or None."""
        try:
            from aastar_native import _robot
        except ImportError:
            return None
        from .checker import _model_text

        grid = self.grid
        return _robot.Guide(_model_text(self.model), int(self.frame_id), [float(v) for v in grid.origin],
                            float(grid.options.voxel), [int(v) for v in grid.shape],
                            np.ascontiguousarray(self.distance, dtype=float).ravel(), float(self.scale))

    def __call__(self, configs: np.ndarray) -> np.ndarray:
        """Return the guide value [cost units] of each configuration (rows of `configs`)."""
        idx = self.grid.index(self.tool_points(configs))
        return self.scale * self.distance[idx[:, 0], idx[:, 1], idx[:, 2]]
