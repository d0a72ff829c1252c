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


def package_share(package: str, package_dirs: Sequence[str | os.PathLike] = ()) -> Path | None:
    """Return the folder a package:// URL of `package` resolves to, or None.

    Looked up in `package_dirs` (folders holding package folders, as Pinocchio takes them), then the ament index,
    then the example-robot-data share of the venv.
    """
    for folder in package_dirs:
        if (Path(folder) / package).is_dir():
            return Path(folder) / package
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # noqa: BLE001 - not in the ament index (or no index at all)
        pass
    try:
        share = example_robot_data_share()
    except Exception:  # noqa: BLE001 - example-robot-data is optional here
        return None
    return share / package if (share / package).is_dir() else None


def resolve_mesh(filename: str, package_dirs: Sequence[str | os.PathLike] = (),
                 base_dir: Path | None = None) -> Path | None:
    """Return the file a URDF mesh filename names (package://, file:// or a path), or None when there is none."""
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        share = package_share(package, package_dirs)
        path = share / rest if share is not None else None
    elif filename.startswith("file://"):
        path = Path(filename[len("file://"):])
    else:
        path = Path(filename)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
    return path if path is not None and path.is_file() else None


def check_urdf(urdf_xml: str, source: str = "URDF", package_dirs: Sequence[str | os.PathLike] = (),
               base_dir: Path | None = None) -> list[Path]:
    """Check that a robot can be planned for; raise RobotError naming the element at fault.

    Refused: text that is not XML, a collision mesh whose file cannot be found, no revolute or prismatic joint on
    the serial chain from the root, a continuous or multi-dof joint on that chain, a planned joint without finite
    limits. Return the folders that hold the packages of the package:// meshes (for Pinocchio's package_dirs).
    """
    import io

    import yourdfpy
    from lxml import etree

    try:
        etree.fromstring(urdf_xml.encode())
    except etree.XMLSyntaxError as exc:
        raise RobotError(f"{source}: not valid XML: {exc}") from None
    try:
        robot = yourdfpy.URDF.load(io.BytesIO(urdf_xml.encode()), build_scene_graph=False, load_meshes=False,
                                   build_collision_scene_graph=False, load_collision_meshes=False).robot
    except Exception as exc:  # noqa: BLE001 - yourdfpy's parser errors are of many kinds
        raise RobotError(f"{source}: not a URDF: {exc}") from None
    if robot is None or not robot.links:
        raise RobotError(f"{source}: the URDF has no <link>")
    dirs: list[Path] = []
    for link in robot.links:
        for i, collision in enumerate(link.collisions):
            mesh = collision.geometry.mesh if collision.geometry is not None else None
            if mesh is None:
                continue
            path = resolve_mesh(mesh.filename, package_dirs, base_dir)
            if path is None:
                where = ""
                if mesh.filename.startswith("package://"):
                    package = mesh.filename[len("package://"):].split("/", 1)[0]
                    if package_share(package, package_dirs) is None:
                        where = f" (package {package!r} is not in the ament index nor in the package folders)"
                raise RobotError(f"{source}: link {link.name!r} <collision> #{i}: mesh {mesh.filename!r} "
                                 f"not found{where}")
            if mesh.filename.startswith("package://"):
                dirs.append(path.parents[len(Path(mesh.filename[len("package://"):]).parts) - 1])
    children: dict[str, list] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
    child_links = {j.child for j in robot.joints}
    roots = [link.name for link in robot.links if link.name not in child_links]
    if len(roots) != 1:
        raise RobotError(f"{source}: the links must form one tree, found the roots {roots}")

    def moving_below(name: str) -> list:
        """Return the non-fixed joints below link `name`, looking through fixed joints (as Pinocchio does)."""
        out = []
        for joint in children.get(name, []):
            out += moving_below(joint.child) if joint.type == "fixed" else [joint]
        return out

    # The serial chain as RobotModel plans it: from the root up to the first branching of moving joints.
    planned, link = [], roots[0]
    while len(below := moving_below(link)) == 1:
        joint = below[0]
        if joint.type in ("revolute", "prismatic"):
            limit = joint.limit
            if limit is None or limit.lower is None or limit.upper is None or not limit.lower < limit.upper:
                raise RobotError(f"{source}: joint {joint.name!r} ({joint.type}) has no finite position limits: "
                                 "give its <limit> lower < upper")
            planned.append(joint.name)
        else:
            raise RobotError(f"{source}: joint {joint.name!r} on the arm's chain is {joint.type}; the planner needs "
                             "1-dof joints with finite limits (declare it revolute with a <limit>)")
        link = joint.child
    if not planned:
        raise RobotError(f"{source}: no serial chain of revolute or prismatic joints from the root link "
                         f"{roots[0]!r}")
    return dirs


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
    urdf_path: Path | None                 # None: the URDF came as text (robot_description)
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
        srdf_xml = srdf.read_text() if srdf is not None else None
        return cls._reduced(full, geom, srdf_xml, str(urdf_path), str(srdf), joints, reference,
                            urdf_path=urdf_path, srdf_path=srdf, default_name=urdf_path.stem)

    @classmethod
    def from_urdf_string(cls, urdf_xml: str, srdf_xml: str | None = None, *, source: str = "robot_description",
                         srdf_source: str = "robot_description_semantic", joints: Sequence[str] | None = None,
                         package_dirs: Sequence[str | os.PathLike] = (), reference: str | None = None,
                         urdf_path: Path | None = None, srdf_path: Path | None = None,
                         base_dir: Path | None = None) -> "RobotModel":
        """Build the model from URDF (and SRDF) text, as robot_state_publisher and move_group publish them.

        The URDF is checked first (check_urdf): a robot that cannot be planned for raises RobotError naming the link
        or joint at fault. `source` and `srdf_source` name where the texts came from, in messages; relative mesh
        paths are taken from `base_dir` (the URDF file's folder, when it came from a file).
        """
        if not isinstance(urdf_xml, str) or not urdf_xml.strip():
            raise RobotError(f"{source}: the URDF is empty")
        dirs = list(package_dirs) + [str(d) for d in check_urdf(urdf_xml, source, package_dirs, base_dir)]
        try:
            full = pin.buildModelFromXML(urdf_xml)
            geom = pin.buildGeomFromUrdfString(full, urdf_xml, pin.GeometryType.COLLISION,
                                               package_dirs=[str(d) for d in dirs])
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise RobotError(f"{source}: cannot load the URDF: {exc}") from exc
        return cls._reduced(full, geom, srdf_xml, source, srdf_source, joints, reference,
                            urdf_path=urdf_path, srdf_path=srdf_path, default_name="robot")

    @classmethod
    def _reduced(cls, full: pin.Model, geom: pin.GeometryModel, srdf_xml: str | None, label: str, srdf_label: str,
                 joints: Sequence[str] | None, reference: str | None, *, urdf_path, srdf_path,
                 default_name: str) -> "RobotModel":
        """Lock every joint but the planned ones and drop the collision pairs the SRDF disables."""
        q_ref = pin.neutral(full)
        q_ref = np.clip(q_ref, full.lowerPositionLimit, full.upperPositionLimit)
        if srdf_xml is not None:
            try:
                pin.loadReferenceConfigurationsFromXML(full, srdf_xml, False)
            except Exception as exc:  # noqa: BLE001 - Pinocchio's parser errors are plain exceptions
                raise RobotError(f"{srdf_label}: cannot read the SRDF: {exc}") from exc
            names = [str(k) for k in full.referenceConfigurations]
            pick = reference if reference is not None else next((n for n in ("default", "home") if n in names), None)
            if pick is not None:
                if pick not in names:
                    raise RobotError(f"{srdf_label}: no group_state named {pick!r} (has {sorted(names)})")
                q_ref = np.array(full.referenceConfigurations[pick])

        if joints is None:
            keep = [j for j in _chain_joints(full) if full.joints[j].nq == 1 and full.joints[j].nv == 1]
        else:
            keep = []
            for name in joints:
                if not full.existJointName(name):
                    raise RobotError(f"{label}: no joint named {name!r}")
                keep.append(full.getJointId(name))
        for j in keep:
            if full.joints[j].nq != 1 or full.joints[j].nv != 1:
                raise RobotError(f"{label}: joint {full.names[j]!r} is not a 1-dof revolute/prismatic joint "
                                 f"(continuous joints need finite limits: declare them revolute)")
        if not keep:
            raise RobotError(f"{label}: no planned joints")
        lock = [j for j in range(1, full.njoints) if j not in keep]
        locked = {full.names[j]: float(q_ref[full.joints[j].idx_q]) for j in lock if full.joints[j].nq == 1}

        geom.addAllCollisionPairs()
        if srdf_xml is not None:
            pin.removeCollisionPairsFromXML(full, geom, srdf_xml, False)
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
                raise RobotError(f"{label}: joint {n!r} has no finite position limits ({lower[i]}, {upper[i]})")
        return cls(name=model.name or default_name, model=model, geometry=geom, joint_names=names,
                   lower=lower, upper=upper, velocity=np.array(model.velocityLimit, dtype=float),
                   urdf_path=urdf_path, srdf_path=srdf_path, locked=locked)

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
        return np.array(self.frame_placement(q, frame).translation)

    @property
    def tip_link(self) -> str:
        """Return the URDF's last link on the planned chain (the last body frame): the default tool frame."""
        return self.link_names()[-1]

    def link_names(self) -> tuple[str, ...]:
        """Return the names of the robot's links (body frames), root first."""
        return tuple(f.name for f in self.model.frames if f.type == pin.FrameType.BODY)

    def frame_placement(self, q: Sequence[float], frame: str) -> pin.SE3:
        """Return the pose of `frame` in the base frame at `q` (translation [m], rotation)."""
        if not self.model.existFrame(frame):
            raise RobotError(f"robot {self.name!r} has no frame {frame!r}")
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.as_vector(q))
        return pin.SE3(data.oMf[self.model.getFrameId(frame)])

    def link_of(self, geometry_id: int) -> str:
        """Return the link (frame) name a collision geometry is attached to."""
        go = self.geometry.geometryObjects[geometry_id]
        return self.model.frames[go.parentFrame].name
