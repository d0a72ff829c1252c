"""State and motion validity for a robot in a scene: joint limits, self-collision and obstacles (Pinocchio + Coal)."""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Sequence

import coal
import numpy as np
import pinocchio as pin

from .errors import SceneError
from .model import RobotModel
from .scene import Scene, UnknownLinkError, attached_pair_checked, check_attached_links
from .verify import dense_samples

#: Obstacle margin [m] above half the default max_displacement (0.02 m): with it, a motion whose samples are all
#: valid is contact-free throughout (no robot point gets closer than 1 mm between two samples). The node's default.
SAFE_MARGIN = 0.011

#: Penetration [m] of a scene obstacle into a robot link fixed to the base that is still accepted (touching floors).
FIXED_CONTACT_TOLERANCE = 1e-4


def _bisection_order(n: int) -> np.ndarray:
    """Return the interior indices 1..n-1 ordered coarse to fine (midpoint first), to find a collision early."""
    order, seen, queue = [], set(), [(0, n)]
    while queue:
        nxt = []
        for lo, hi in queue:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            if mid not in seen:
                seen.add(mid)
                order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        queue = nxt
    return np.array(order, dtype=int)


@dataclass(frozen=True)
class BodyContact:
    """Two bodies closer than their margin: a robot link or an attached body, and a link, an attached body or an
    obstacle."""

    body_1: str                                        # robot link, or the attached body's name (attached_link set)
    body_2: str                                        # robot link, attached body (attached_link_2 set), obstacle
    obstacle: bool
    point: tuple[float, float, float] | None = None    # m, base frame (None: no contact point from Coal)
    normal: tuple[float, float, float] | None = None
    depth: float = 0.0                                 # m, as Coal reports it
    attached_link: str | None = None                   # the link carrying body_1 when body_1 is an attached body
    attached_link_2: str | None = None                 # the link carrying body_2 when body_2 is an attached body

    @property
    def text_1(self) -> str:
        """Return body 1 as the explanations name it."""
        return _body_text(self.body_1, self.attached_link)

    @property
    def text_2(self) -> str:
        """Return body 2 as the explanations name it ('obstacle ...' for an obstacle)."""
        return f"obstacle {self.body_2!r}" if self.obstacle else _body_text(self.body_2, self.attached_link_2)


def _body_text(body: str, attached_link: str | None) -> str:
    return body if attached_link is None else f"attached part {body!r} on link {attached_link!r}"


#: Backends of the checks (see CollisionChecker).
BACKENDS = ("auto", "python", "native")


def _model_text(model: pin.Model) -> str:
    """Return the model serialised for the compiled checks (kept per model: it never changes)."""
    key = id(model)
    cached = _MODEL_TEXT.get(key)
    if cached is None or cached[0] is not model:
        cached = _MODEL_TEXT[key] = (model, model.saveToString())
    return cached[1]


_MODEL_TEXT: dict = {}


def geometry_data_like(geom: pin.GeometryModel, gdata: pin.GeometryData) -> pin.GeometryData:
    """Return new geometry data of `geom` with the collision requests (margins, bounds) of `gdata`."""
    out = pin.GeometryData(geom)
    for src, dst in zip(gdata.collisionRequests, out.collisionRequests):
        dst.security_margin = src.security_margin
        dst.distance_upper_bound = src.distance_upper_bound
    return out


class CollisionChecker:
    """Check states and motions of `robot` against itself and the obstacles of `scene`.

    margin: safety distance [m] kept between the robot and obstacles (Coal security margin).
    self_margin: safety distance [m] between enabled self-collision pairs.
    resolution: largest joint-space step [rad, inf-norm] between checked samples of a motion.
    max_displacement: largest distance [m] any point of the robot may travel between checked samples of a motion,
        from a per-joint lever-arm bound (None = joint-space resolution only). With margin > max_displacement / 2
        (and self_margin > max_displacement) a motion whose samples are valid is collision-free throughout.
    backend: "auto" (the compiled checks of aastar_native when installed, else Python), "python" or "native".
        Both give the same answers; the compiled ones cost no Python per state and release the GIL.
    Joint limits count as obstacles: a state outside them is invalid.
    """

    def __init__(self, robot: RobotModel, scene: Scene | None = None, margin: float = 0.0,
                 resolution: float = 0.05, self_margin: float = 0.0, max_displacement: float | None = 0.02,
                 backend: str = "auto"):
        if not (margin >= 0 and math.isfinite(margin)):
            raise ValueError(f"margin must be a finite distance >= 0 m, got {margin}")
        if not (self_margin >= 0 and math.isfinite(self_margin)):
            raise ValueError(f"self_margin must be a finite distance >= 0 m, got {self_margin}")
        if not (resolution > 0 and math.isfinite(resolution)):
            raise ValueError(f"resolution must be a finite step > 0 rad, got {resolution}")
        self.robot = robot
        self.scene = scene if scene is not None else Scene()
        self.margin = float(margin)
        self.self_margin = float(self_margin)
        self.resolution = float(resolution)
        if max_displacement is not None and not (max_displacement > 0 and math.isfinite(max_displacement)):
            raise ValueError(f"max_displacement must be a finite distance > 0 m or None, got {max_displacement}")
        self.max_displacement = None if max_displacement is None else float(max_displacement)
        self._lower = robot.lower.copy()
        self._upper = robot.upper.copy()
        self._lower_list, self._upper_list = self._lower.tolist(), self._upper.tolist()
        self._model = robot.model
        self._data = robot.model.createData()
        self._geom, self._pair_labels = self._build_geometry()
        self.levers = self._lever_arms()   # over the robot's and the attached bodies' geometry
        self._gdata = pin.GeometryData(self._geom)
        for k, cp in enumerate(self._geom.collisionPairs):
            obstacle_pair = self._pair_labels[k][2]
            m = self.margin if obstacle_pair else self.self_margin
            self._gdata.collisionRequests[k].security_margin = m
            self._gdata.collisionRequests[k].distance_upper_bound = m + 1e-3
        self._manager = self._broad_phase()
        self._order_cache: dict[int, np.ndarray] = {}   # n -> bisection order / n, shape (n - 1, 1)
        self._lever_list = [float(v) for v in self.levers]
        self._no_samples = np.empty((0, self.robot.dof))
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self._native = self._compiled(backend)
        self.backend = "native" if self._native is not None else "python"
        self.reset_counters()

    # -- construction -----------------------------------------------------------------------------------------------

    def _build_geometry(self):
        """Copy the robot geometry, add the obstacles and the attached bodies, and pair them.

        Every moving link is paired with every obstacle. An attached body's shapes are geometries on the parent
        joint of their link (the link frame's placement in that joint times the shape's pose), paired with every
        obstacle and with every robot link but its own link and its touch links. Two attached bodies are paired
        shape by shape (after all other pairs, the earlier body first) unless they are on the same link (they
        never move relative to each other) or one's touch links name the other's link (a touch link lets a body
        touch that link and what is attached to it; docs/manipulation.md#carried-objects). Labels per pair:
        (body 1, body 2, body 2 is an obstacle, link of body 1 when body 1 is an attached body else None,
        link of body 2 when body 2 is an attached body else None). Pairs without an obstacle keep self_margin.
        """
        geom = self.robot.geometry.copy()
        n_robot = geom.ngeoms
        labels = [(self.robot.link_of(cp.first), self.robot.link_of(cp.second), False, None, None)
                  for cp in geom.collisionPairs]
        moving = [i for i in range(n_robot) if geom.geometryObjects[i].parentJoint != 0]
        fixed = [i for i in range(n_robot) if geom.geometryObjects[i].parentJoint == 0]
        obstacle_ids = []
        for obs in self.scene.obstacles:
            shape = obs.geometry()
            go = pin.GeometryObject(f"obstacle/{obs.name}", 0, 0, obs.placement(), shape)
            gid = geom.addGeometryObject(go)
            obstacle_ids.append((gid, obs.name))
            for i in fixed:
                self._check_fixed(obs, shape, i)
            for i in moving:
                geom.addCollisionPair(pin.CollisionPair(i, gid))
                labels.append((self.robot.link_of(i), obs.name, True, None, None))
        model = self._model
        seen = set()
        body_gids = []   # (body, geometry ids of its shapes), in the scene's order
        for body in self.scene.attached:
            label = f"attached body {body.name!r}"
            if body.name in seen:
                raise SceneError(f"{label}: the name is attached twice")
            seen.add(body.name)
            try:
                check_attached_links(body, self.robot)
            except UnknownLinkError as exc:
                raise SceneError(f"{label}: {exc}") from None
            if not body.shapes:
                raise SceneError(f"{label}: no shapes (an attached body needs a shape)")
            frame = model.frames[model.getFrameId(body.link)]
            allowed = {body.link, *body.touch_links}
            gids = []
            for shape_obs in body.shapes:
                try:
                    shape = shape_obs.geometry()
                except SceneError as exc:
                    raise SceneError(f"{label}: {exc}") from None
                go = pin.GeometryObject(f"attached/{body.name}/{shape_obs.name}", frame.parentJoint,
                                        model.getFrameId(body.link), frame.placement * shape_obs.placement(), shape)
                gid = geom.addGeometryObject(go)
                gids.append(gid)
                for gid_obs, name in obstacle_ids:
                    geom.addCollisionPair(pin.CollisionPair(gid, gid_obs))
                    labels.append((body.name, name, True, body.link, None))
                for i in range(n_robot):
                    link = self.robot.link_of(i)
                    if link not in allowed:
                        geom.addCollisionPair(pin.CollisionPair(i, gid))
                        labels.append((body.name, link, False, body.link, None))
            body_gids.append((body, gids))
        for k, (first, first_gids) in enumerate(body_gids):
            for second, second_gids in body_gids[k + 1:]:
                if not attached_pair_checked(first, second):
                    continue
                for g1 in first_gids:
                    for g2 in second_gids:
                        geom.addCollisionPair(pin.CollisionPair(g1, g2))
                        labels.append((first.name, second.name, False, first.link, second.link))
        return geom, labels

    def _broad_phase(self):
        """Return the broad-phase manager the validity checks use (on geometry data of its own).

        It tests the bounding boxes of the geometries, inflated by the pairs' security margins, before any
        narrow-phase call, so it answers exactly as a call on every pair does (test_checker compares the two).
        The naive manager tests every box pair; for a robot and a cell of a few dozen geometries it is the
        fastest of the managers measured (docs/tuning.md#collision-checking).
        """
        self._bp_gdata = geometry_data_like(self._geom, self._gdata)   # kept alive beside the manager
        return pin.BroadPhaseManager_NaiveCollisionManager(self._model, self._geom, self._bp_gdata)

    def _compiled(self, backend: str):
        """Return the compiled twin of this checker (same model, geometry, margins and sampling), or None."""
        if backend == "python":
            return None
        try:
            from aastar_native import _robot
        except ImportError as exc:
            if backend == "native":
                raise ValueError(f"backend 'native': the compiled checks are not installed ({exc})") from exc
            return None
        requests = self._gdata.collisionRequests
        return _robot.Checker(_model_text(self._model), self._geom.saveToString(),
                              [r.security_margin for r in requests], [r.distance_upper_bound for r in requests],
                              self._lower_list, self._upper_list, self._lever_list, self.resolution,
                              -1.0 if self.max_displacement is None else self.max_displacement)

    def validity_capsule(self):
        """Return the compiled checks for the compiled search (a capsule), or None for the Python checks."""
        return None if self._native is None else self._native.validity_capsule()

    def compiled_checks(self):
        """Return the compiled twin of these checks (aastar_native._robot.Checker), or None for the Python ones."""
        return self._native

    def _lever_arms(self) -> np.ndarray:
        """Return per joint an upper bound [m per rad, or 1 for prismatic] of how fast any robot point moves.

        Over the robot's geometry and the attached bodies' (a long part moves faster than the link carrying it).
        """
        model, geom = self._model, self._geom
        levers = np.zeros(model.nv)
        for j in range(1, model.njoints):
            prismatic = "P" in model.joints[j].shortname().replace("JointModel", "")[:1]
            reach = 0.0
            for go in geom.geometryObjects:
                p = go.parentJoint
                chain = []
                while p > j:
                    chain.append(p)
                    p = model.parents[p]
                if p != j:
                    continue
                go.geometry.computeLocalAABB()
                length = sum(float(np.linalg.norm(model.jointPlacements[i].translation)) for i in chain)
                reach = max(reach, length + float(np.linalg.norm(go.placement.translation)) + go.geometry.aabb_radius)
            levers[model.joints[j].idx_v] = 1.0 if prismatic else reach
        return levers

    def _check_fixed(self, obs, shape, gid: int) -> None:
        """Refuse an obstacle that intersects a link fixed to the base: no motion could ever avoid it."""
        go = self.robot.geometry.geometryObjects[gid]
        data = self._model.createData()
        pin.forwardKinematics(self._model, data, pin.neutral(self._model))
        placement = data.oMi[0] * go.placement
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        dist = coal.distance(go.geometry, coal.Transform3s(placement.rotation, placement.translation),
                             shape, coal.Transform3s(obs.placement().rotation, obs.placement().translation), req, res)
        if dist < -FIXED_CONTACT_TOLERANCE:
            raise SceneError(f"obstacle {obs.name!r} intersects the fixed robot link {self.robot.link_of(gid)!r} "
                             f"(penetration {-dist:.4f} m)")

    def copy(self) -> "CollisionChecker":
        """Return a checker of the same robot, scene and settings with data of its own (for another thread).

        It shares the read-only geometry and copies none of the scene work (obstacles, pairs, serialisation), so
        it costs a small part of building one; its counters start at 0.
        """
        twin = copy.copy(self)
        twin._data = self._model.createData()
        twin._gdata = geometry_data_like(self._geom, self._gdata)
        twin._manager = twin._broad_phase()
        twin._order_cache = {}
        twin._native = None if self._native is None else self._native.copy()
        twin.reset_counters()
        return twin

    def with_scene(self, scene: Scene) -> "CollisionChecker":
        """Return a new checker with the same robot and settings in `scene` (its `copy()` for the same scene)."""
        if scene is self.scene:
            return self.copy()
        return CollisionChecker(self.robot, scene, margin=self.margin, resolution=self.resolution,
                                self_margin=self.self_margin, max_displacement=self.max_displacement,
                                backend=self.backend)

    def without_margin(self) -> "CollisionChecker":
        """Return a checker of the same robot, scene and sampling that refuses contact only (both margins 0)."""
        return CollisionChecker(self.robot, self.scene, margin=0.0, resolution=self.resolution, self_margin=0.0,
                                max_displacement=self.max_displacement, backend=self.backend)


    # -- counters ---------------------------------------------------------------------------------------------------

    def reset_counters(self) -> None:
        """Zero the check counters and the collision time."""
        self._state_checks = 0
        self._motion_checks = 0
        self._collision_time = 0.0   # s spent inside Pinocchio/Coal collision calls
        if self._native is not None:
            self._native.state_checks = self._native.motion_checks = 0
            self._native.collision_time = 0.0

    @property
    def state_checks(self) -> int:
        """States checked (alone or as samples of motions) since the last reset."""
        return self._state_checks + (self._native.state_checks if self._native is not None else 0)

    @property
    def motion_checks(self) -> int:
        """Motions checked since the last reset."""
        return self._motion_checks + (self._native.motion_checks if self._native is not None else 0)

    @property
    def collision_time(self) -> float:
        """Seconds spent inside Pinocchio/Coal collision calls since the last reset."""
        return self._collision_time + (self._native.collision_time if self._native is not None else 0.0)

    @property
    def pair_count(self) -> int:
        """Return the number of checked collision pairs (self + obstacle)."""
        return len(self._geom.collisionPairs)

    # -- checks -----------------------------------------------------------------------------------------------------

    def is_state_valid(self, q: np.ndarray) -> bool:
        """Return True if `q` is inside the joint limits and collision-free (with the margins)."""
        if self._native is not None:
            return self._native.is_state_valid(q)
        self._state_checks += 1
        # Plain floats: two numpy comparisons cost as much as a Coal call on primitive shapes.
        for value, lower, upper in zip(q.tolist(), self._lower_list, self._upper_list):
            if value < lower or value > upper:
                return False
        t0 = time.perf_counter()
        hit = pin.computeCollisions(self._model, self._data, self._manager, q, True)
        self._collision_time += time.perf_counter() - t0
        return not hit

    def states_valid(self, qs: np.ndarray) -> np.ndarray:
        """Return a boolean per row of `qs` (n, dof), each counted as a state check."""
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof)
        if self._native is not None:
            return self._native.states_valid(qs)
        return np.array([self.is_state_valid(q) for q in qs], dtype=bool)

    def first_invalid(self, qs: np.ndarray) -> int:
        """Return the index of the first row of `qs` (n, dof) that is not a valid state, or -1 (checks stop there)."""
        qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, self.robot.dof)
        if self._native is not None:
            return int(self._native.first_invalid(qs))
        for i, q in enumerate(qs):
            if not self.is_state_valid(q):
                return i
        return -1

    def interior_samples(self, q0: np.ndarray, q1: np.ndarray, resolution: float | None = None) -> np.ndarray:
        """Return the interior samples (coarse to fine) of the segment q0 -> q1.

        Consecutive samples are at most `resolution` [rad, inf-norm] apart, and no robot point moves more than
        max_displacement [m] between them.
        """
        delta = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
        fractions = self._fractions(delta, resolution)
        return self._no_samples if fractions is None else q0 + fractions * delta

    def _fractions(self, delta: np.ndarray, resolution: float | None = None) -> np.ndarray | None:
        """Return the fractions (n - 1, 1) of the interior samples of a segment, coarse to fine, or None."""
        res = self.resolution if resolution is None else resolution
        # Plain floats: for six joints this is several times faster than numpy reductions. The travel bound is
        # summed in order, as the compiled checks do (builtin sum() rounds differently from Python 3.12 on).
        size = [abs(v) for v in delta.tolist()]
        steps = max(size) / res
        if self.max_displacement is not None:
            travel = 0.0
            for s, lever in zip(size, self._lever_list):
                travel += s * lever
            steps = max(steps, travel / self.max_displacement)
        n = math.ceil(steps - 1e-9)
        if n < 2:
            return None
        fractions = self._order_cache.get(n)
        if fractions is None:
            fractions = self._order_cache[n] = (_bisection_order(n) / n)[:, None]
        return fractions

    def is_motion_valid(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        """Return True if the straight joint-space segment q0 -> q1 is valid; the endpoints are assumed checked.

        q0, q1: numpy arrays (dof,), as for is_state_valid (the search's hot path takes no conversions).
        """
        if self._native is not None:
            return self._native.is_motion_valid(q0, q1)
        self._motion_checks += 1
        delta = q1 - q0
        fractions = self._fractions(delta)
        if fractions is None:
            return True
        # The joint limits are a box: a segment between two states within them stays within them, so the
        # samples only need the collision check (inlined: the search makes tens of thousands of these calls).
        model, data, manager = self._model, self._data, self._manager
        clock, collide = time.perf_counter, pin.computeCollisions
        # The midpoint alone first: most refused motions (the goal connections the search tries from every
        # expanded point) fail there, before the other samples are computed.
        t0 = clock()
        hit = collide(model, data, manager, q0 + fractions[0, 0] * delta, True)
        spent, checked = clock() - t0, 1
        if not hit:
            for q in q0 + fractions[1:] * delta:
                checked += 1
                t0 = clock()
                hit = collide(model, data, manager, q, True)
                spent += clock() - t0
                if hit:
                    break
        self._state_checks += checked
        self._collision_time += spent
        return not hit

    def is_segment_valid(self, q0: np.ndarray, q1: np.ndarray, step: float) -> bool:
        """Return True if the segment q0 -> q1 is valid at every state verify_path samples on it.

        For segments that must pass the dense re-check: `step` [rad, inf-norm], q1 included (dense_samples).
        """
        self._motion_checks += 1
        samples = np.array([q for _, q in dense_samples(q0, q1, step)]).reshape(-1, self.robot.dof)
        return self.first_invalid(samples) < 0

    # -- explanations -----------------------------------------------------------------------------------------------

    def explain(self, q: Sequence[float]) -> str | None:
        """Return why `q` is invalid (joint limit, or the first colliding pair of bodies), or None if valid."""
        q = self.robot.as_vector(q)
        why = self.robot.limit_violation(q)
        if why is not None:
            return why
        pin.computeCollisions(self._model, self._data, self._geom, self._gdata, q, False)
        for k, res in enumerate(self._gdata.collisionResults):
            if res.isCollision():
                return self._describe(k)
        return None

    def colliding_pairs(self, q: Sequence[float]) -> list[tuple[str, str]]:
        """Return every colliding (body, body) pair at `q`; obstacle names are prefixed with 'obstacle ', attached
        bodies named as "attached part 'name' on link 'link'"."""
        return [(c.text_1, c.text_2) for c in self.contacts(q)]

    def contacts(self, q: Sequence[float]) -> list["BodyContact"]:
        """Return every pair of bodies at `q` closer than its margin (in collision when the margin is 0).

        Each names the robot link or attached body, the other body (a link, an attached body when
        `attached_link_2` is set, or an obstacle's name when `obstacle`) and Coal's
        contact point [m, base frame], normal and penetration depth [m] when the narrow phase gave a contact.
        The same pairs, in the same order, as `explain` and `colliding_pairs` see.
        """
        q = self.robot.as_vector(q)
        pin.computeCollisions(self._model, self._data, self._geom, self._gdata, q, False)
        out = []
        for k, res in enumerate(self._gdata.collisionResults):
            if res.isCollision():
                a, b, obstacle, link, link_2 = self._pair_labels[k]
                point = normal = None
                depth = 0.0
                if res.numContacts() > 0:
                    contact = res.getContact(0)
                    values = [*map(float, contact.pos), *map(float, contact.normal), float(contact.penetration_depth)]
                    if all(math.isfinite(v) for v in values):   # a pair within its margin only has none
                        point, normal, depth = tuple(values[:3]), tuple(values[3:6]), values[6]
                out.append(BodyContact(a, b, obstacle, point, normal, depth, link, link_2))
        return out

    def _describe(self, k: int) -> str:
        a, b, obstacle, link, link_2 = self._pair_labels[k]
        margin = self.margin if obstacle else self.self_margin
        other = f"obstacle {b!r}" if obstacle else _body_text(b, link_2)
        a = _body_text(a, link)
        if margin > 0:
            # Distinguish real contact from a margin violation: tell the user how close it is.
            dist = pin.computeDistance(self._geom, self._gdata, k).min_distance
            if dist > 0:
                return f"{a} is {dist:.3f} m from {other}, inside the {margin:.3f} m safety margin"
        return f"{a} {'collides with' if link is None else 'touches'} {other}"
