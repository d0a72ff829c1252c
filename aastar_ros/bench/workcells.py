"""Seeded workcells around the manutec r2's reach, with tasks that OMPL RRTConnect proves solvable.

A workcell comes from its seed alone: its type is TYPES[seed % len(TYPES)] (so any run of consecutive seeds holds
every type alike), its layout is drawn by numpy's generator seeded with the seed, and every size and distance is
a fraction of the robot's reach (shoulder height and shoulder-to-tool length at q = 0, read from the model).

Types: ``boxes`` (crates of several heights on the floor), ``cylinders`` (posts and horizontal pipes),
``shelf`` (compartments opening towards the robot), ``beams`` (horizontal beams on posts, the tool passes under
or over them), ``slot`` (a wall with one rectangular opening), ``passage`` (two blocks under a roof with a
narrow gap between them), ``posts`` (a row of tall vertical posts across the robot's front: the tool passes
between two of them), ``turn`` (half-turn transfers from a table in front to a table behind the robot with a
column beside it). Each type names *sites*: regions of the tool point (inside a compartment, behind the
wall through the slot, under a beam). A task joins configurations of two sites, found by inverse kinematics of
the tool point from random joint vectors, rounded to 0.1 mrad and then checked.

A task is kept when its start and goal are valid with the node's checker (obstacle margin SAFE_MARGIN, the
node's motion-check step), they are not close (joint step and tool travel below), the straight joint-space
line between them collides, and OMPL RRTConnect on that same checker solves it. The proof stops after a number
of state checks, not after a time, and each workcell is generated in a fresh process whose OMPL seed is the
workcell's: the same seed gives byte-identical files on any machine speed (and the same versions).
Free tasks (straight line valid, also not close) go into a file of their own, for the service round trip of
a request that needs no search.

Files (``aastar tasks generate``): ``scenes/<type>_<seed>.yaml``, ``tasks/<type>_<seed>.yaml`` (scene and
task-set formats of robot/scene.py and robot/tasks.py, with a ``workcell`` mapping: type, seed, generator
version, proof settings, RRTConnect's state checks per task) and ``tasks/<type>_<seed>_free.yaml``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..robot.checker import SAFE_MARGIN

#: Workcell types, in the order seeds cycle through them.
TYPES = ("boxes", "cylinders", "shelf", "beams", "slot", "passage", "posts", "turn")
#: Version of the generator's rules; a change of any rule that changes the files raises it (2: posts and turn,
#: eight types, so every seed's type changed).
GENERATOR_VERSION = 2
#: Frame whose origin is the tool point of the sites.
TOOL_FRAME = "load_point"


class GenerationError(RuntimeError):
    """A seed gave no workcell with enough proved tasks within the attempts allowed."""


@dataclass(frozen=True)
class GeneratorOptions:
    """What a workcell holds and how its tasks are proved (distances in m, angles in rad).

    tasks: tasks whose straight joint-space line collides, per workcell.
    free_tasks: tasks whose straight line is valid (the _free file), per workcell.
    proof_checks: state checks RRTConnect may spend on one task's proof (about 6 us each today: 400,000 are
        2-3 s); tasks it does not solve within them are not kept.
    min_joint_move: smallest largest-joint difference between start and goal (inf-norm) [rad].
    min_tool_move: smallest tool-point distance between start and goal [m].
    margin_m: obstacle margin of the checker (the node's); motion_check_step_rad: its motion-check step.
    layouts: layouts drawn per seed before the seed is given up (each with the seed's generator, in turn).
    candidates_per_task: candidate tasks tried per task wanted, per layout.
    ik_tries: inverse-kinematics tries per site; configs_per_site: valid configurations kept per site.
    """

    tasks: int = 6
    free_tasks: int = 2
    proof_checks: int = 400_000
    min_joint_move: float = 0.5
    min_tool_move: float = 0.3
    margin_m: float = SAFE_MARGIN
    motion_check_step_rad: float = 0.05
    layouts: int = 8
    candidates_per_task: int = 12
    ik_tries: int = 40
    configs_per_site: int = 6

    def __post_init__(self):
        for name in ("tasks", "proof_checks", "layouts", "candidates_per_task", "ik_tries", "configs_per_site"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not (isinstance(self.free_tasks, int) and self.free_tasks >= 0):
            raise ValueError(f"free_tasks must be an integer >= 0, got {self.free_tasks!r}")
        for name in ("min_joint_move", "min_tool_move", "margin_m", "motion_check_step_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def workcell_type(seed: int) -> str:
    """Return the type of the workcell of `seed`."""
    return TYPES[int(seed) % len(TYPES)]


def workcell_name(seed: int) -> str:
    """Return the file stem of the workcell of `seed` ("<type>_<seed>")."""
    return f"{workcell_type(seed)}_{int(seed)}"


# -- the robot's reach -----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Reach:
    """Sizes of the robot that workcells are drawn from [m, base frame].

    shoulder: position of the second joint at q = 0; arm: shoulder to tool point at q = 0;
    keep_radius, keep_height: a cylinder around the first axis holding the base and the turret (every link
    fixed to the base or to the first joint) with room around it; no obstacle enters it.
    """

    shoulder: tuple[float, float, float]
    arm: float
    keep_radius: float
    keep_height: float

    @classmethod
    def of(cls, robot, tool_frame: str = TOOL_FRAME, room: float = 0.15) -> "Reach":
        """Measure `robot` (RobotModel) at q = 0."""
        import pinocchio as pin

        model = robot.model
        data = model.createData()
        gdata = pin.GeometryData(robot.geometry)
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        pin.updateGeometryPlacements(model, data, robot.geometry, gdata)
        shoulder = np.array(data.oMi[2].translation) if model.njoints > 2 else np.zeros(3)
        tool = np.array(data.oMf[model.getFrameId(tool_frame)].translation)
        radius = height = 0.0
        for k, go in enumerate(robot.geometry.geometryObjects):
            if go.parentJoint > 1:
                continue
            go.geometry.computeLocalAABB()
            centre = gdata.oMg[k].translation
            r = go.geometry.aabb_radius
            radius = max(radius, float(np.hypot(centre[0], centre[1])) + r)
            height = max(height, float(centre[2]) + r)
        return cls(tuple(float(v) for v in shoulder), float(np.linalg.norm(tool - shoulder)),
                   radius + room, height + room)


# -- layouts ---------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Site:
    """A region of the tool point: a box [m] in the workcell's frame (x away from the robot, z up)."""

    name: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass
class Layout:
    """Obstacles and sites of one workcell, in a frame turned by `yaw` [rad] about the robot's first axis."""

    yaw: float
    obstacles: list = field(default_factory=list)      # (name, shape, params, local xyz, local rpy)
    sites: list = field(default_factory=list)
    pairs: list = field(default_factory=list)          # site-name pairs tasks join, most wanted first

    def add(self, name, shape, params, xyz, rpy=(0.0, 0.0, 0.0)):
        self.obstacles.append((name, shape, tuple(params), tuple(xyz), tuple(rpy)))

    def site(self, name, centre, half):
        self.sites.append(Site(name, tuple(float(c) for c in centre), tuple(max(float(h), 0.01) for h in half)))

    def to_world(self, local) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x, y, z = local
        return np.array([c * x - s * y, s * x + c * y, z])


def _r(value: float) -> float:
    """Round to 0.1 mm / 0.1 mrad, without a negative zero: what the files hold is what was checked."""
    return float(round(float(value), 4)) + 0.0


def scene_of(layout: Layout):
    """Return the Scene of `layout` in the robot base frame (values rounded as written)."""
    from ..robot.scene import Obstacle, Scene

    out = [Obstacle("floor", "box", (4.0, 4.0, 0.1), (0.0, 0.0, -0.05), (0.0, 0.0, 0.0))]
    for name, shape, params, xyz, rpy in layout.obstacles:
        world = layout.to_world(xyz)
        roll, pitch, yaw = rpy
        out.append(Obstacle(name, shape, tuple(_r(p) for p in params), tuple(_r(v) for v in world),
                            (_r(roll), _r(pitch), _r(_wrap(yaw + layout.yaw)))))
    return Scene(tuple(out))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _polar(distance, bearing, z=0.0):
    return (distance * math.cos(bearing), distance * math.sin(bearing), z)


def _boxes(rng, reach: Reach, layout: Layout) -> None:
    """Crates of several heights on the floor; the tool goes from above or behind one to another."""
    arm = reach.arm
    n = int(rng.integers(3, 6))
    for i in range(n):
        bearing, dist = rng.uniform(-1.0, 1.0), rng.uniform(0.4, 0.78) * arm
        sx, sy, sz = rng.uniform(0.15, 0.42) * arm / 1.48, rng.uniform(0.15, 0.42) * arm / 1.48, \
            rng.uniform(0.25, 1.0) * arm / 1.48
        x, y, _ = _polar(dist, bearing)
        layout.add(f"crate_{i}", "box", (sx, sy, sz), (x, y, sz / 2), (0.0, 0.0, bearing + rng.uniform(-0.4, 0.4)))
        layout.site(f"top{i}", (x, y, sz + 0.2), (0.3 * sx, 0.3 * sy, 0.08))
        fx, fy, _ = _polar(dist + max(sx, sy) / 2 + 0.16, bearing)
        layout.site(f"behind{i}", (fx, fy, max(0.25, 0.5 * sz)), (0.06, 0.1, min(0.1, 0.25 * sz)))
    # Sites of two different crates.
    crate = {f"{kind}{i}": i for i in range(n) for kind in ("top", "behind")}
    layout.pairs = [(a, b) for a in crate for b in crate if a < b and crate[a] != crate[b]]


def _cylinders(rng, reach: Reach, layout: Layout) -> None:
    """Vertical posts and horizontal pipes; the tool goes behind posts and under or over pipes."""
    arm = reach.arm
    for i in range(int(rng.integers(4, 7))):
        bearing, dist = rng.uniform(-1.2, 1.2), rng.uniform(0.4, 0.82) * arm
        radius, height = rng.uniform(0.04, 0.1), rng.uniform(0.8, 2.0)
        x, y, _ = _polar(dist, bearing)
        layout.add(f"post_{i}", "cylinder", (radius, height), (x, y, height / 2))
        bx, by, _ = _polar(dist + radius + 0.16, bearing)
        layout.site(f"behind_post{i}", (bx, by, rng.uniform(0.3, min(height, 1.3))), (0.06, 0.06, 0.1))
    for j in range(int(rng.integers(1, 3))):
        bearing, dist = rng.uniform(-0.6, 0.6), rng.uniform(0.45, 0.72) * arm
        radius, length, z = rng.uniform(0.04, 0.08), rng.uniform(1.0, 2.0), rng.uniform(0.5, 1.2)
        x, y, _ = _polar(dist, bearing)
        layout.add(f"pipe_{j}", "cylinder", (radius, length), (x, y, z), (math.pi / 2, 0.0, bearing))
        off = rng.uniform(-0.25, 0.25)
        sx, sy = x - off * math.sin(bearing), y + off * math.cos(bearing)
        layout.site(f"under_pipe{j}", (sx, sy, z - radius - 0.16), (0.08, 0.1, 0.05))
        layout.site(f"over_pipe{j}", (sx, sy, z + radius + 0.16), (0.08, 0.1, 0.05))
    names = [s.name for s in layout.sites]
    pipes = [(f"under_pipe{j}", f"over_pipe{j}") for j in range(2) if f"under_pipe{j}" in names]
    layout.pairs = pipes + [(a, b) for a in names for b in names if a < b and (a, b) not in pipes]


def _shelf(rng, reach: Reach, layout: Layout) -> None:
    """An open shelf facing the robot: two or three compartments; the tool goes between them and the front."""
    arm, t = reach.arm, 0.04
    front, depth, width = rng.uniform(0.45, 0.58) * arm, rng.uniform(0.3, 0.45), rng.uniform(0.7, 1.1)
    comps, height, bottom = int(rng.integers(2, 4)), rng.uniform(0.3, 0.42), rng.uniform(0.15, 0.45)
    top = bottom + comps * (height + t)
    x = front + depth / 2
    for side, sign in (("left", 1), ("right", -1)):
        layout.add(f"side_{side}", "box", (depth, t, top), (x, sign * (width + t) / 2, top / 2))
    layout.add("back", "box", (t, width + 2 * t, top), (front + depth + t / 2, 0.0, top / 2))
    for k in range(comps + 1):
        surface = bottom + k * (height + t)
        layout.add(f"board_{k}", "box", (depth, width, t), (x, 0.0, surface - t / 2))
        if k < comps:
            layout.site(f"comp{k}", (front + 0.3 * depth, 0.0, surface + height / 2),
                        (0.2 * depth, 0.3 * width, height / 2 - 0.08))
    layout.site("front", (front - 0.3, 0.0, (bottom + top) / 2), (0.1, 0.35 * width, 0.4 * (top - bottom)))
    names = [s.name for s in layout.sites]
    layout.pairs = [(a, b) for a in names for b in names if a < b]


def _beams(rng, reach: Reach, layout: Layout) -> None:
    """Horizontal beams on posts; the tool goes under, over and behind them."""
    arm = reach.arm
    for j in range(int(rng.integers(2, 4))):
        bearing, dist = rng.uniform(-0.7, 0.7), rng.uniform(0.45, 0.78) * arm
        z, b, length = rng.uniform(0.45, 1.35), rng.uniform(0.08, 0.15), rng.uniform(1.4, 2.4)
        turn = bearing + rng.uniform(-0.3, 0.3)
        x, y, _ = _polar(dist, bearing)
        layout.add(f"beam_{j}", "box", (b, length, b), (x, y, z), (0.0, 0.0, turn))
        for end, sign in (("a", 1), ("b", -1)):
            px, py = x - sign * length / 2 * math.sin(turn), y + sign * length / 2 * math.cos(turn)
            if math.hypot(px, py) > reach.keep_radius + b:
                layout.add(f"beam_{j}_post_{end}", "box", (b, b, z - b / 2), (px, py, (z - b / 2) / 2),
                           (0.0, 0.0, turn))
        off = rng.uniform(-0.3, 0.3)
        sx, sy = x - off * math.sin(turn), y + off * math.cos(turn)
        layout.site(f"under{j}", (sx, sy, z - b / 2 - 0.16), (0.08, 0.1, 0.05))
        layout.site(f"over{j}", (sx, sy, z + b / 2 + 0.16), (0.08, 0.1, 0.05))
        bx, by, _ = _polar(dist + b / 2 + 0.2, bearing)
        layout.site(f"behind{j}", (bx, by, z), (0.06, 0.1, 0.06))
    names = [s.name for s in layout.sites]
    layout.pairs = [(a, b) for a in names for b in names if a < b]


def _slot(rng, reach: Reach, layout: Layout) -> None:
    """A wall with one rectangular opening; the tool goes from the robot's side through the slot behind it."""
    arm = reach.arm
    front, t = rng.uniform(0.42, 0.55) * arm, rng.uniform(0.04, 0.08)
    wall_w, wall_h = rng.uniform(1.2, 2.0), rng.uniform(1.3, 1.8)
    slot_w, slot_h = rng.uniform(0.28, 0.5), rng.uniform(0.22, 0.45)
    centre, z = rng.uniform(-0.25, 0.25), rng.uniform(0.6, 1.1)
    x = front + t / 2
    left, right = wall_w / 2 - (centre + slot_w / 2), (centre - slot_w / 2) + wall_w / 2
    layout.add("wall_left", "box", (t, left, wall_h), (x, centre + slot_w / 2 + left / 2, wall_h / 2))
    layout.add("wall_right", "box", (t, right, wall_h), (x, centre - slot_w / 2 - right / 2, wall_h / 2))
    low = z - slot_h / 2
    layout.add("wall_below", "box", (t, slot_w, low), (x, centre, low / 2))
    high = wall_h - (z + slot_h / 2)
    layout.add("wall_above", "box", (t, slot_w, high), (x, centre, z + slot_h / 2 + high / 2))
    layout.site("behind", (front + t + 0.2, centre, z), (0.08, slot_w / 2 - 0.06, slot_h / 2 - 0.05))
    layout.site("front_left", (front - 0.3, 0.35, 0.9), (0.1, 0.15, 0.3))
    layout.site("front_right", (front - 0.3, -0.35, 0.9), (0.1, 0.15, 0.3))
    layout.pairs = [("behind", "front_left"), ("behind", "front_right"), ("front_left", "front_right")]


def _passage(rng, reach: Reach, layout: Layout) -> None:
    """Two blocks under a roof with a narrow gap between them; the tool goes into and through the gap."""
    arm = reach.arm
    front, depth, height = rng.uniform(0.4, 0.52) * arm, rng.uniform(0.25, 0.4), rng.uniform(0.9, 1.4)
    gap, centre = rng.uniform(0.17, 0.26), rng.uniform(-0.2, 0.2)
    wl, wr = rng.uniform(0.35, 0.6), rng.uniform(0.35, 0.6)
    x = front + depth / 2
    layout.add("block_left", "box", (depth, wl, height), (x, centre + gap / 2 + wl / 2, height / 2))
    layout.add("block_right", "box", (depth, wr, height), (x, centre - gap / 2 - wr / 2, height / 2))
    span = wl + gap + wr
    layout.add("roof", "box", (depth, span, 0.04), (x, centre + (wl - wr) / 2, height + 0.02))
    z = rng.uniform(0.35, min(0.9, height - 0.25))
    layout.site("in_gap", (front + depth / 2, centre, z), (depth / 2 - 0.05, gap / 2 - 0.07, 0.12))
    layout.site("behind", (front + depth + 0.15, centre, z), (0.06, gap / 2, 0.15))
    layout.site("front", (front - 0.3, centre, 0.8), (0.1, 0.25, 0.3))
    layout.pairs = [("behind", "front"), ("front", "in_gap"), ("behind", "in_gap")]


def _posts(rng, reach: Reach, layout: Layout) -> None:
    """A row of tall vertical posts across the robot's front; the tool passes between two of them to behind the row."""
    arm = reach.arm
    n = int(rng.integers(4, 6))
    dist, height = rng.uniform(0.45, 0.6) * arm, rng.uniform(1.9, 2.3)     # taller than the tool reaches
    radius = rng.uniform(0.05, 0.09)
    gaps = rng.uniform(0.26, 0.4, n - 1)                                     # clear width between posts [m]
    ys = np.concatenate([[0.0], np.cumsum(gaps + 2 * radius)])
    ys += rng.uniform(-0.15, 0.15) - ys.mean()
    for k, y in enumerate(ys):
        layout.add(f"post_{k}", "cylinder", (radius, height), (dist + rng.uniform(-0.04, 0.04), y, height / 2))
    z = rng.uniform(0.5, 1.0)
    for k in range(n - 1):
        y, half = (ys[k] + ys[k + 1]) / 2, max(0.03, gaps[k] / 2 - 0.1)
        layout.site(f"front{k}", (dist - radius - 0.3, y, z), (0.06, half, 0.1))
        layout.site(f"behind{k}", (dist + radius + 0.22, y, z + rng.uniform(-0.1, 0.1)), (0.05, half, 0.08))
    behind = [f"behind{k}" for k in range(n - 1)]
    front = [f"front{k}" for k in range(n - 1)]
    # From behind one gap to behind another first (out and in again between posts), then front to behind.
    layout.pairs = [(a, b) for a in behind for b in behind if a < b] + [(a, b) for a in front for b in behind]


def _turn(rng, reach: Reach, layout: Layout) -> None:
    """Half-turn transfers: a table in front, a table behind the robot with a column beside it (and one beside the
    way there); the tool goes from one table top to the other, the first joint turning about half a turn."""
    arm = reach.arm
    tables = {}
    for name, bearing in (("front", 0.0), ("back", math.pi + rng.uniform(-0.3, 0.3))):
        dist, top = rng.uniform(0.5, 0.68) * arm, rng.uniform(0.45, 0.8)
        sx, sy = rng.uniform(0.35, 0.55), rng.uniform(0.5, 0.8)
        x, y, _ = _polar(dist, bearing)
        layout.add(f"table_{name}", "box", (sx, sy, top), (x, y, top / 2), (0.0, 0.0, bearing))
        layout.site(f"{name}_table", (x, y, top + 0.18), (0.25 * sx, 0.25 * sy, 0.05))
        tables[name] = (bearing, dist)
    bearing, dist = tables["back"]
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    radius = rng.uniform(0.08, 0.15)
    cx, cy, _ = _polar(rng.uniform(0.5, 0.68) * arm, bearing + side * rng.uniform(0.45, 0.7))
    layout.add("column", "cylinder", (radius, rng.uniform(1.9, 2.4)), (cx, cy, 1.1))
    if rng.uniform() < 0.5:    # a second column on the way, beside the robot
        mx, my, _ = _polar(rng.uniform(0.55, 0.75) * arm, side * math.pi / 2 + rng.uniform(-0.4, 0.4))
        layout.add("column_side", "cylinder", (rng.uniform(0.06, 0.12), rng.uniform(1.9, 2.4)), (mx, my, 1.1))
    sx, sy, _ = _polar(0.55 * arm, -side * math.pi / 2)
    layout.site("side", (sx, sy, rng.uniform(0.6, 1.0)), (0.1, 0.1, 0.1))
    layout.pairs = [("back_table", "front_table"), ("back_table", "side"), ("front_table", "side")]


BUILDERS: dict[str, Callable] = {"boxes": _boxes, "cylinders": _cylinders, "shelf": _shelf, "beams": _beams,
                                 "slot": _slot, "passage": _passage, "posts": _posts, "turn": _turn}


def draw_layout(kind: str, rng: np.random.Generator, reach: Reach) -> Layout:
    """Draw one layout of type `kind`, turned to a random side of the robot."""
    layout = Layout(yaw=float(rng.uniform(-2.4, 2.4)))
    BUILDERS[kind](rng, reach, layout)
    return layout


# -- one workcell ----------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Workcell:
    """A generated workcell: its scene and its proved tasks (robot.tasks.Task), with how they were found."""

    seed: int
    kind: str
    scene: object                       # robot.scene.Scene
    tasks: tuple
    free_tasks: tuple
    proof_checks: tuple[int, ...]       # RRTConnect's state checks per task
    options: GeneratorOptions
    stats: dict = field(default_factory=dict, compare=False)   # time and attempts: not written

    @property
    def name(self) -> str:
        return f"{self.kind}_{self.seed}"

    def info(self) -> dict:
        """Return the ``workcell`` mapping of the task file."""
        o = self.options
        return {"type": self.kind, "seed": self.seed, "generator": GENERATOR_VERSION,
                "proof": {"planner": "RRTConnect", "max_state_checks": o.proof_checks, "margin_m": o.margin_m,
                          "motion_check_step_rad": o.motion_check_step_rad},
                "rrtconnect_state_checks": list(self.proof_checks)}

    def files(self) -> dict[str, str]:
        """Return {relative path: text} of the workcell's scene, task and free-task files."""
        from ..robot.tasks import format_task_set

        header = (f"Generated workcell {self.name} (type {self.kind}, seed {self.seed}, generator version "
                  f"{GENERATOR_VERSION}): aastar tasks generate --seed {self.seed}. Regenerate, do not edit.")
        scene_ref = f"../scenes/{self.name}.yaml"
        out = {f"scenes/{self.name}.yaml": format_scene(self.scene, header),
               f"tasks/{self.name}.yaml": format_task_set(
                   scene_ref, self.tasks, workcell=self.info(),
                   header=header + "\nTasks: the straight joint-space line collides; OMPL RRTConnect solved each "
                                   "on the node's checker within proof.max_state_checks state checks.")}
        if self.free_tasks:
            out[f"tasks/{self.name}_free.yaml"] = format_task_set(
                scene_ref, self.free_tasks, workcell={"type": self.kind, "seed": self.seed,
                                                      "generator": GENERATOR_VERSION, "straight_line": "free"},
                header=header + "\nTasks whose straight joint-space line is valid (no search needed).")
        return out


def format_scene(scene, header: str | None = None) -> str:
    """Return the YAML text of `scene` in the bundled scenes' layout (one flow mapping per field)."""
    lines = [f"# {line}" for line in (header or "").splitlines()] + ["obstacles:"]

    def num(values):
        return "[" + ", ".join(repr(_r(v)) for v in values) + "]"

    for obs in scene.obstacles:
        if obs.shape == "box":
            shape = f"box: {{size: {num(obs.params)}}}"
        elif obs.shape == "cylinder":
            shape = f"cylinder: {{radius: {_r(obs.params[0])!r}, length: {_r(obs.params[1])!r}}}"
        elif obs.shape == "sphere":
            shape = f"sphere: {{radius: {_r(obs.params[0])!r}}}"
        else:
            raise ValueError(f"obstacle {obs.name!r}: generated scenes hold primitives only, not {obs.shape}")
        lines += [f"  - name: {obs.name}", f"    {shape}", f"    pose: {{xyz: {num(obs.xyz)}, rpy: {num(obs.rpy)}}}"]
    return "\n".join(lines) + "\n"


class WorkcellGenerator:
    """Generate workcells for one robot; the proofs use OMPL, which must be seeded by the caller (see generate)."""

    def __init__(self, robot, options: GeneratorOptions = GeneratorOptions()):
        import pinocchio as pin
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_ERROR)   # a proof that fails is an ordinary outcome here

        self.robot = robot
        self.options = options
        self.reach = Reach.of(robot)
        self._model = robot.model
        self._data = robot.model.createData()
        self._tool = robot.model.getFrameId(TOOL_FRAME)
        self._pin = pin

    # -- geometry checks -----------------------------------------------------------------------------------------
    def _clear_of_base(self, scene) -> str | None:
        """Return the name of an obstacle (other than the floor) inside the keep-out cylinder, or None."""
        import coal

        reach = self.reach
        keep = coal.Cylinder(reach.keep_radius, reach.keep_height)
        keep_pose = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, reach.keep_height / 2 + 0.005]))
        for obs in scene.obstacles[1:]:
            placement = obs.placement()
            dist = coal.distance(obs.geometry(), coal.Transform3s(placement.rotation, placement.translation),
                                 keep, keep_pose, coal.DistanceRequest(), coal.DistanceResult())
            if dist <= 0.0:
                return obs.name
        return None

    def _reachable(self, layout: Layout, site: Site) -> bool:
        """Return whether the centre of `site` is within the tool point's reach, away from the shoulder."""
        shoulder, arm = np.array(self.reach.shoulder), self.reach.arm
        d = float(np.linalg.norm(layout.to_world(site.centre) - shoulder))
        return 0.3 * arm <= d <= 0.92 * arm

    # -- configurations ------------------------------------------------------------------------------------------
    def tool_point(self, q) -> np.ndarray:
        """Return the tool point [m] at `q` [rad]."""
        pin = self._pin
        pin.framesForwardKinematics(self._model, self._data, np.asarray(q, dtype=float))
        return np.array(self._data.oMf[self._tool].translation)

    def _ik(self, target: np.ndarray, q: np.ndarray, iterations: int = 60) -> np.ndarray | None:
        """Return q with the tool point at `target` (within 5 mm), by damped least squares from `q`, or None."""
        pin, model, data = self._pin, self._model, self._data
        lower, upper = self.robot.lower, self.robot.upper
        for _ in range(iterations):
            pin.framesForwardKinematics(model, data, q)
            err = target - data.oMf[self._tool].translation
            if float(np.linalg.norm(err)) < 0.005:
                return q
            jac = pin.computeFrameJacobian(model, data, q, self._tool, pin.LOCAL_WORLD_ALIGNED)[:3]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(3), err)
            largest = float(np.max(np.abs(dq)))
            if largest > 0.3:
                dq *= 0.3 / largest
            q = np.clip(q + dq, lower, upper)
        return None

    def _site_configs(self, layout: Layout, site: Site, checker, rng) -> list[np.ndarray]:
        """Return valid configurations (rounded as written) with the tool point in `site`."""
        o, robot = self.options, self.robot
        found = []
        for _ in range(o.ik_tries):
            local = np.array(site.centre) + rng.uniform(-1.0, 1.0, 3) * np.array(site.half)
            target = layout.to_world(local)
            q = self._ik(target, self._posture(target, rng))
            if q is None:
                continue
            q = np.array([_r(v) for v in q])
            if np.any(q - robot.lower < 0.02) or np.any(robot.upper - q < 0.02):
                continue   # clipped against a limit: not a posture a user would teach
            if checker.explain(q) is None:
                found.append(q)
                if len(found) >= o.configs_per_site:
                    break
        return found

    def _posture(self, target: np.ndarray, rng) -> np.ndarray:
        """Return a start of the inverse kinematics as a user would teach: turned towards `target`, elbow up.

        Joints beyond the sixth (another robot) start at random within their limits.
        """
        robot = self.robot
        q = rng.uniform(robot.lower, robot.upper)
        if robot.dof == 6:
            q[:] = [math.atan2(target[1], target[0]) + rng.normal(0.0, 0.3), rng.uniform(-0.4, 1.3),
                    rng.uniform(0.2, 2.4), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)]
        return np.clip(q, robot.lower, robot.upper)

    def _apart(self, a: np.ndarray, b: np.ndarray) -> bool:
        o = self.options
        return (float(np.max(np.abs(a - b))) >= o.min_joint_move
                and float(np.linalg.norm(self.tool_point(a) - self.tool_point(b))) >= o.min_tool_move)

    # -- the workcell ----------------------------------------------------------------------------------------------
    def generate(self, seed: int) -> Workcell:
        """Generate the workcell of `seed`.

        Reproducible only with OMPL seeded once by the caller before any OMPL use in the process and this the
        process's only workcell: generate_in_process does both.
        """
        from ..robot.checker import CollisionChecker
        from ..robot.errors import SceneError
        from ..robot.tasks import Task
        from .ompl_planners import OmplJointPlanner, OmplOptions

        o, kind = self.options, workcell_type(seed)
        rng = np.random.default_rng(int(seed))
        t0 = time.perf_counter()
        stats = {"layouts": 0, "candidates": 0, "proofs": 0, "proof_failures": 0}
        best = None
        for _ in range(o.layouts):
            stats["layouts"] += 1
            layout = draw_layout(kind, rng, self.reach)
            scene = scene_of(layout)
            if self._clear_of_base(scene) is not None:
                continue
            try:
                checker = CollisionChecker(self.robot, scene, margin=o.margin_m, resolution=o.motion_check_step_rad)
            except SceneError:
                continue
            configs = {s.name: self._site_configs(layout, s, checker, rng) if self._reachable(layout, s) else []
                       for s in layout.sites}
            pairs = [p for p in layout.pairs if configs[p[0]] and configs[p[1]]]
            if not pairs:
                continue
            ompl = OmplJointPlanner(checker)
            proof = OmplOptions("rrtconnect", time_limit_s=3600.0, simplify_time_s=0.0,
                                max_state_checks=o.proof_checks)
            tasks, checks, free, used, uses = [], [], [], set(), {}
            for k in range(o.candidates_per_task * o.tasks):
                if len(tasks) >= o.tasks and len(free) >= o.free_tasks:
                    break
                stats["candidates"] += 1
                a, b = pairs[k % len(pairs)] if k < len(pairs) else pairs[int(rng.integers(len(pairs)))]
                if rng.random() < 0.5:
                    a, b = b, a
                ia, ib = self._pick(configs[a], uses, a, rng), self._pick(configs[b], uses, b, rng)
                if (a, ia, b, ib) in used or (b, ib, a, ia) in used:
                    continue
                used.add((a, ia, b, ib))
                start, goal = configs[a][ia], configs[b][ib]
                if not self._apart(start, goal):
                    continue
                name = _unique(f"{a}_to_{b}", [t.name for t in tasks + free])
                if checker.is_motion_valid(start, goal):
                    if len(free) < o.free_tasks:
                        free.append(Task(name, tuple(start.tolist()), tuple(goal.tolist())))
                    continue
                if len(tasks) >= o.tasks:
                    continue
                stats["proofs"] += 1
                result = ompl.plan(start, goal, proof)
                if not result.success:
                    stats["proof_failures"] += 1
                    continue
                tasks.append(Task(name, tuple(start.tolist()), tuple(goal.tolist())))
                checks.append(int(result.state_checks))
                for key in ((a, ia), (b, ib)):
                    uses[key] = uses.get(key, 0) + 1
            free += self._free_moves(configs, checker, rng, o.free_tasks - len(free), [t.name for t in tasks + free])
            if len(tasks) >= o.tasks:
                stats["time_s"] = time.perf_counter() - t0
                return Workcell(int(seed), kind, scene, tuple(tasks), tuple(free), tuple(checks), o, stats)
            if best is None or len(tasks) > len(best[1]):
                best = (scene, tasks)
        raise GenerationError(f"seed {seed} ({kind}): no layout of {o.layouts} gave {o.tasks} proved tasks "
                              f"(best {0 if best is None else len(best[1])}; {stats['candidates']} candidates, "
                              f"{stats['proof_failures']} not solved by RRTConnect within {o.proof_checks} checks)")

    @staticmethod
    def _pick(configs: list, uses: dict, site: str, rng) -> int:
        """Return the index of a configuration of `site` among those used least by kept tasks so far."""
        counts = [uses.get((site, i), 0) for i in range(len(configs))]
        least = [i for i, c in enumerate(counts) if c == min(counts)]
        return least[int(rng.integers(len(least)))]

    def _free_moves(self, configs, checker, rng, wanted: int, names) -> list:
        """Return up to `wanted` tasks from a site configuration along a random direction whose line is valid."""
        from ..robot.tasks import Task

        out, names = [], list(names)
        pool = [(site, q) for site, qs in configs.items() for q in qs]
        robot = self.robot
        for _ in range(40 * wanted):
            if len(out) >= wanted or not pool:
                break
            site, start = pool[int(rng.integers(len(pool)))]
            step = rng.uniform(-1.0, 1.0, robot.dof)
            step *= rng.uniform(self.options.min_joint_move, 2 * self.options.min_joint_move) / np.max(np.abs(step))
            goal = np.array([_r(v) for v in np.clip(start + step, robot.lower, robot.upper)])
            if not self._apart(start, goal) or checker.explain(goal) is not None \
                    or not checker.is_motion_valid(start, goal):
                continue
            name = _unique(f"{site}_free", names)
            names.append(name)
            out.append(Task(name, tuple(start.tolist()), tuple(goal.tolist())))
        return out


def _unique(name: str, taken) -> str:
    taken = set(taken)
    k = 0
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"


# -- processes and files ---------------------------------------------------------------------------------------------

def generate_in_process(seed: int, options: dict) -> dict:
    """Generate the workcell of `seed` in this (fresh) process; return its files, or the error.

    OMPL's generators all derive from one process-wide seed, settable once before the first of them: hence one
    process per workcell, seeded with the workcell's seed.
    """
    from ..robot.model import RobotModel
    from .ompl_planners import seed_ompl

    seed_ompl(int(seed))
    try:
        cell = WorkcellGenerator(RobotModel.manutec_r2(), GeneratorOptions(**options)).generate(int(seed))
    except GenerationError as exc:
        return {"seed": int(seed), "error": str(exc)}
    return {"seed": cell.seed, "kind": cell.kind, "name": cell.name, "files": cell.files(),
            "tasks": len(cell.tasks), "free_tasks": len(cell.free_tasks), "stats": cell.stats}


def generate_files(seeds, out_dir: Path, options: GeneratorOptions = GeneratorOptions(), jobs: int = 2,
                   log: Callable[[str], None] = print) -> list[dict]:
    """Generate the workcells of `seeds` into out_dir (scenes/, tasks/), `jobs` processes at a time.

    Return one entry per seed, in seed order: name, kind, files written, stats, or error. Files of a seed are
    written once its process ends, so an interrupted run keeps every finished workcell.
    """
    import json
    import os
    import subprocess
    import sys
    from concurrent.futures import ThreadPoolExecutor, as_completed

    out_dir = Path(out_dir)
    seeds = [int(s) for s in seeds]
    settings = json.dumps(asdict(options))
    env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}

    def child(seed: int) -> dict:
        proc = subprocess.run([sys.executable, "-m", __name__, str(seed), settings], capture_output=True, text=True,
                              env=env)
        lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
        if proc.returncode != 0 or not lines:
            return {"seed": seed, "error": f"generator process exited with code {proc.returncode}: "
                                           f"{proc.stderr.strip()[-2000:]}"}
        return json.loads(lines[-1])

    results: dict[int, dict] = {}
    with ThreadPoolExecutor(max_workers=max(1, int(jobs))) as pool:
        for future in as_completed([pool.submit(child, seed) for seed in seeds]):
            entry = future.result()
            results[entry["seed"]] = entry
            if "error" in entry:
                log(f"seed {entry['seed']}: FAILED: {entry['error']}")
                continue
            for rel, text in entry["files"].items():
                path = out_dir / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
            s = entry["stats"]
            log(f"seed {entry['seed']}: {entry['name']}: {entry['tasks']} tasks, {entry['free_tasks']} free; "
                f"{s['layouts']} layouts, {s['candidates']} candidates, {s['proofs']} proofs "
                f"({s['proof_failures']} unsolved), {s['time_s']:.1f} s")
    return [results[s] for s in seeds]


def ensure_workcells(seeds, folder: Path, options: GeneratorOptions = GeneratorOptions(), jobs: int = 2,
                     log: Callable[[str], None] = print) -> list[Path]:
    """Return the task files of `seeds` in folder, generating those missing or made by other rules or options.

    A file is reused when its workcell mapping matches what generate would write for the seed (generator version,
    proof settings, number of tasks): generation is deterministic, so it would write the same file again.
    """
    from ..robot.tasks import load_tasks

    folder = Path(folder)
    wanted, files = [], {}
    proof = {"planner": "RRTConnect", "max_state_checks": options.proof_checks, "margin_m": options.margin_m,
             "motion_check_step_rad": options.motion_check_step_rad}
    for seed in seeds:
        path = folder / "tasks" / f"{workcell_name(seed)}.yaml"
        try:
            info = load_tasks(path).workcell if path.is_file() else None
        except Exception:  # noqa: BLE001 - an unreadable file is generated again
            info = None
        if (info is not None and info.get("generator") == GENERATOR_VERSION and info.get("proof") == proof
                and len(info.get("rrtconnect_state_checks", [])) == options.tasks):
            files[seed] = path
        else:
            wanted.append(seed)
    if wanted:
        log(f"generating {len(wanted)} workcells into {folder} ({len(seeds) - len(wanted)} reused)")
        for entry in generate_files(wanted, folder, options, jobs=jobs, log=log):
            if "error" in entry:
                raise GenerationError(entry["error"])
            files[entry["seed"]] = folder / "tasks" / f"{entry['name']}.yaml"
    return [files[s] for s in seeds]


def task_files(folder: Path) -> list[Path]:
    """Return the measured task files of a folder written by generate_files (or of a folder of task files)."""
    folder = Path(folder)
    base = folder / "tasks" if (folder / "tasks").is_dir() else folder
    return sorted(p for p in base.glob("*.yaml") if not p.stem.endswith(("_train", "_free")))


def free_task_file(task_file: Path) -> Path | None:
    """Return the free-line task file beside a task file, if there is one."""
    path = Path(task_file).with_name(Path(task_file).stem + "_free.yaml")
    return path if path.is_file() else None



def _main(argv) -> int:
    """Generate one workcell in this process: ``python -m aastar_ros.bench.workcells SEED OPTIONS_JSON``."""
    import json

    seed, settings = int(argv[0]), json.loads(argv[1])
    print(json.dumps(generate_in_process(seed, settings)), flush=True)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(_main(sys.argv[1:]))
