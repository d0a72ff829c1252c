"""Scene files: the issue's YAML shape, mesh loading, and errors naming the obstacle and field."""

import struct

import pytest
import yaml

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.errors import SceneError
from aastar_ros.robot.scene import Scene, load_scene

ISSUE_SCENE = """
obstacles:
  - name: table
    box: {size: [1.2, 0.8, 0.04]}
    pose: {xyz: [0.9, 0.0, 0.38], rpy: [0.0, 0.0, 0.0]}
  - name: post
    cylinder: {radius: 0.05, length: 1.0}
    pose: {xyz: [0.6, 0.5, 0.5]}
  - name: ball
    sphere: {radius: 0.1}
    pose: {xyz: [0.5, -0.4, 1.2]}
  - name: part
    mesh: {file: part.stl, scale: [1.0, 1.0, 1.0]}
    pose: {xyz: [0.7, 0.0, 0.45]}
"""


def write_stl(path, size=0.1):
    """Write a binary STL tetrahedron with edge `size` [m]."""
    v = [(0, 0, 0), (size, 0, 0), (0, size, 0), (0, 0, size)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            f.write(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0))


def test_issue_example_loads_with_mesh_relative_to_the_scene_file(tmp_path, r2):
    (tmp_path / "sub").mkdir()
    write_stl(tmp_path / "sub" / "part.stl")
    path = tmp_path / "sub" / "scene.yaml"
    path.write_text(ISSUE_SCENE)
    scene = load_scene(path)
    assert scene.names == ("table", "post", "ball", "part")
    assert scene.obstacles[1].rpy == (0.0, 0.0, 0.0)
    assert scene.obstacles[3].params[0] == str((tmp_path / "sub" / "part.stl").resolve())
    checker = CollisionChecker(r2, scene)
    assert checker.pair_count == 6 + 4 * 6  # enabled self pairs + 6 moving links x 4 obstacles
    # The ball at z = 1.2 touches the upright arm only after it swings there; the tool reaches the mesh part.
    assert checker.explain([0, 0, 0, 0, 0, 0]) is None
    assert Scene.from_dict(scene.to_dict(), base_dir=path.parent).names == scene.names


@pytest.mark.parametrize("bundled", ["free", "table", "window", "shelf"])
def test_bundled_scenes_load_and_leave_the_zero_pose_free(bundled, scenes_dir, r2):
    scene = load_scene(scenes_dir / f"{bundled}.yaml")
    assert "floor" in scene.names
    assert CollisionChecker(r2, scene).explain([0, 0, 0, 0, 0, 0]) is None


@pytest.mark.parametrize("obstacle, message", [
    ({"name": "a", "cone": {"radius": 1}, "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': unknown shape 'cone'"),
    ({"name": "a", "box": {"size": [1, -1, 1]}, "pose": {"xyz": [0, 0, 0]}}, r"obstacle 'a': box.size\[1\] must be positive"),
    ({"name": "a", "sphere": {"radius": 0}, "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': sphere.radius must be positive"),
    ({"name": "a", "cylinder": {"radius": 0.1}, "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': cylinder: missing field 'length'"),
    ({"name": "a", "box": {"size": [1, 1, 1]}}, "obstacle 'a': missing field 'pose'"),
    ({"name": "a", "box": {"size": [1, 1, 1]}, "pose": {"rpy": [0, 0, 0]}}, "obstacle 'a': pose: missing field 'xyz'"),
    ({"name": "a", "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': missing shape field"),
    ({"box": {"size": [1, 1, 1]}, "pose": {"xyz": [0, 0, 0]}}, "obstacle #0: missing field 'name'"),
    ({"name": "a", "mesh": {"file": "nope.stl"}, "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': mesh.file: mesh file not found"),
    ({"name": "a", "box": {"size": [1, 1]}, "pose": {"xyz": [0, 0, 0]}}, "obstacle 'a': box.size must be a list of 3"),
])
def test_bad_obstacles_are_refused_naming_obstacle_and_field(tmp_path, obstacle, message):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"obstacles": [obstacle]}))
    with pytest.raises(SceneError, match=message):
        load_scene(path)


def test_file_level_errors(tmp_path, r2):
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "none.yaml")
    (tmp_path / "s.yaml").write_text("obstacle: []\n")
    with pytest.raises(SceneError, match="missing field 'obstacles'"):
        load_scene(tmp_path / "s.yaml")
    box = {"box": {"size": [0.1, 0.1, 0.1]}, "pose": {"xyz": [2, 2, 2]}}
    with pytest.raises(SceneError, match="obstacle 'x': field 'name' is not unique"):
        Scene.from_dict({"obstacles": [{"name": "x", **box}, {"name": "x", **box}]})
    # An obstacle through the fixed base can never be avoided: refused when the checker is built.
    inside = Scene.from_dict({"obstacles": [{"name": "pillar", "box": {"size": [0.1, 0.1, 0.1]},
                                             "pose": {"xyz": [0, 0, 0.1]}}]})
    with pytest.raises(SceneError, match="obstacle 'pillar' intersects the fixed robot link 'base_link'"):
        CollisionChecker(r2, inside)
