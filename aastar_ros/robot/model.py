"""Robot model: a URDF (+ SRDF) loaded into Pinocchio with its Coal collision geometry, reduced to the planned joints."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from .errors import RobotError

#: Repository (or installed share) root holding urdf/ and config/.
PACKAGE_ROOT = Path(__file__).resolve().parents[2]


def data_path(*parts: str) -> Path:
    """Return a path inside the package data (urdf/, config/), from the source tree or the installed share."""
    local = PACKAGE_ROOT.joinpath(*parts)
    if local.exists():
        return local
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("aastar_ros")).joinpath(*parts)
    except Exception:  # noqa: BLE001 - not installed through ament: report the source-tree path
        return local


MANUTEC_URDF = data_path("urdf", "manutec_r2.urdf")
MANUTEC_SRDF = data_path("urdf", "manutec_r2.srdf")


def example_robot_data_share() -> Path:
    """Return the directory that package:// URLs of example-robot-data resolve against."""
    import example_robot_data

    here = Path(example_robot_data.__file__).resolve()
    for parent in here.parents:
        if parent.name == "cmeel.prefix":
            return parent / "share"
    raise RobotError(f"cannot find cmeel.prefix/share above {here}")


#: URDF and SRDF of the example-robot-data robots supported out of the box (relative to the share directory).
EXAMPLE_ROBOTS = {
    "ur5": ("example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
            "example-robot-data/robots/ur_description/srdf/ur5.srdf"),
    "panda": ("example-robot-data/robots/panda_description/urdf/panda.urdf",
              "example-robot-data/robots/panda_description/srdf/panda.srdf"),
}


def _chain_joints(model: pin.Model) -> list[int]:
    """Return the joint ids of the serial chain from the root up to the first branching."""
    children: dict[int, list[int]] = {}
    for jid in range(1, model.njoints):
        children.setdefault(model.parents[jid], []).append(jid)
    chain, current = [], 0
    while len(children.get(current, [])) == 1:
        current = children[current][0]
        chain.append(current)
    return chain


@dataclass(frozen=True)
class RobotModel:
    """A robot reduced to its planned joints, with its collision geometry and self-collision pairs.

    Joint vectors are in `joint_names` order [rad for revolute, m for prismatic joints].
    """

    name: str
    model: pin.Model
    geometry: pin.GeometryModel            # collision geometry with the enabled self-collision pairs
    joint_names: tuple[str, ...]
    lower: np.ndarray                      # position limits
    upper: np.ndarray
    velocity: np.ndarray                   # rad/s or m/s
    urdf_path: Path
    srdf_path: Path | None
    locked: dict = field(default_factory=dict)   # locked joint name -> value

    @property
    def dof(self) -> int:
        """Return the number of planned joints."""
        return len(self.joint_names)

    @classmethod
    def from_urdf(cls, urdf_path: str | os.PathLike, srdf_path: str | os.PathLike | None = None, *,
                  joints: Sequence[str] | None = None, package_dirs: Sequence[str | os.PathLike] = (),
                  reference: str | None = None) -> "RobotModel":
        """Load a URDF (+ SRDF disabled collision pairs) and keep `joints` (default: the serial chain) as planned joints.

        Other joints are locked at the SRDF group state `reference` (default: "default"/"home" if present, else the
        neutral configuration clamped into the limits).
        """
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise RobotError(f"URDF file not found: {urdf_path}")
        dirs = [str(p) for p in package_dirs]
        try:
            full = pin.buildModelFromUrdf(str(urdf_path))
            geom = pin.buildGeomFromUrdf(full, str(urdf_path), pin.GeometryType.COLLISION, package_dirs=dirs)
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise RobotError(f"cannot load URDF {urdf_path}: {exc}") from exc
        srdf = Path(srdf_path) if srdf_path is not None else None
        if srdf is not None and not srdf.is_file():
            raise RobotError(f"SRDF file not found: {srdf}")

        q_ref = pin.neutral(full)
        q_ref = np.clip(q_ref, full.lowerPositionLimit, full.upperPositionLimit)
        if srdf is not None:
            pin.loadReferenceConfigurations(full, str(srdf), False)
            names = [str(k) for k in full.referenceConfigurations]
            pick = reference if reference is not None else next((n for n in ("default", "home") if n in names), None)
            if pick is not None:
                if pick not in names:
                    raise RobotError(f"{srdf}: no group_state named {pick!r} (has {sorted(names)})")
                q_ref = np.array(full.referenceConfigurations[pick])

        if joints is None:
            keep = [j for j in _chain_joints(full) if full.joints[j].nq == 1 and full.joints[j].nv == 1]
        else:
            keep = []
            for name in joints:
                if not full.existJointName(name):
                    raise RobotError(f"{urdf_path}: no joint named {name!r}")
                keep.append(full.getJointId(name))
        for j in keep:
            if full.joints[j].nq != 1 or full.joints[j].nv != 1:
                raise RobotError(f"{urdf_path}: joint {full.names[j]!r} is not a 1-dof revolute/prismatic joint "
                                 f"(continuous joints need finite limits: declare them revolute)")
        if not keep:
            raise RobotError(f"{urdf_path}: no planned joints")
        lock = [j for j in range(1, full.njoints) if j not in keep]
        locked = {full.names[j]: float(q_ref[full.joints[j].idx_q]) for j in lock if full.joints[j].nq == 1}

        geom.addAllCollisionPairs()
        if srdf is not None:
            pin.removeCollisionPairs(full, geom, str(srdf), False)
        if lock:
            model, geom = pin.buildReducedModel(full, geom, lock, q_ref)
        else:
            model = full
        # Bodies rigidly attached to the same joint (after locking) cannot move relative to each other.
        for cp in list(geom.collisionPairs):
            if geom.geometryObjects[cp.first].parentJoint == geom.geometryObjects[cp.second].parentJoint:
                geom.removeCollisionPair(cp)

        names = tuple(model.names[1:])
        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        for i, n in enumerate(names):
            if not (np.isfinite(lower[i]) and np.isfinite(upper[i]) and lower[i] < upper[i]):
                raise RobotError(f"{urdf_path}: joint {n!r} has no finite position limits ({lower[i]}, {upper[i]})")
        return cls(name=model.name or urdf_path.stem, model=model, geometry=geom, joint_names=names,
                   lower=lower, upper=upper, velocity=np.array(model.velocityLimit, dtype=float),
                   urdf_path=urdf_path, srdf_path=srdf, locked=locked)

    @classmethod
    def manutec_r2(cls, srdf: bool = True) -> "RobotModel":
        """Load the bundled manutec r2 (with its generated SRDF unless `srdf` is False)."""
        return cls.from_urdf(MANUTEC_URDF, MANUTEC_SRDF if srdf else None)

    @classmethod
    def example_robot(cls, name: str) -> "RobotModel":
        """Load a robot from example-robot-data by short name ("ur5", "panda") through its URDF and SRDF."""
        if name not in EXAMPLE_ROBOTS:
            raise RobotError(f"unknown example robot {name!r}; known: {sorted(EXAMPLE_ROBOTS)}")
        share = example_robot_data_share()
        urdf, srdf = EXAMPLE_ROBOTS[name]
        return cls.from_urdf(share / urdf, share / srdf, package_dirs=[share])

    def as_vector(self, q: Sequence[float], what: str = "q") -> np.ndarray:
        """Return `q` as a float vector of length dof, or raise RobotError naming `what`."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.dof,):
            raise RobotError(f"{what} must have {self.dof} values ({', '.join(self.joint_names)}), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise RobotError(f"{what} has a non-finite value: {arr.tolist()}")
        return arr

    def limit_violation(self, q: np.ndarray) -> str | None:
        """Return why `q` is outside the position limits, or None."""
        for i, name in enumerate(self.joint_names):
            if q[i] > self.upper[i]:
                return f"{name} = {q[i]:.3f} rad is above its upper limit {self.upper[i]:.3f} rad"
            if q[i] < self.lower[i]:
                return f"{name} = {q[i]:.3f} rad is below its lower limit {self.lower[i]:.3f} rad"
        return None

    def frame_position(self, q: Sequence[float], frame: str) -> np.ndarray:
        """Return the position [m] of `frame` in the base frame at `q`."""
        if not self.model.existFrame(frame):
            raise RobotError(f"robot {self.name!r} has no frame {frame!r}")
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.as_vector(q))
        return np.array(data.oMf[self.model.getFrameId(frame)].translation)

    def link_of(self, geometry_id: int) -> str:
        """Return the link (frame) name a collision geometry is attached to."""
        go = self.geometry.geometryObjects[geometry_id]
        return self.model.frames[go.parentFrame].name
