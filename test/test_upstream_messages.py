"""The message packages of msgs/ against the upstream definitions they stand in for.

test/data/upstream_type_hashes.json holds what rosidl computed from the upstream sources (its
"source" and "how_computed" say which commits and how): the RIHS01 type hash of every type, the
constants and the default values (which the hash leaves out). Here the installed packages (ours
in the venv, or a ROS installation's where that is what imports) must match all of it, so that a
MoveIt or ros2_control peer on a real ROS installation talks to ours over DDS.
"""

import importlib
import json
import os
from pathlib import Path

import pytest

DATA = json.loads((Path(__file__).resolve().parent / "data" / "upstream_type_hashes.json").read_text())
PACKAGES = ["object_recognition_msgs", "octomap_msgs", "control_msgs", "moveit_msgs"]
# The parts of a service or an action that carry user-defined fields and constants.
PARTS = {"msg": [None], "srv": ["Request", "Response"], "action": ["Goal", "Result", "Feedback"]}


def share_dir(package):
    """Return share/<package> of the prefix the package's Python module is imported from."""
    module = importlib.import_module(package)
    prefix = Path(module.__file__).resolve().parents[4]  # <prefix>/lib/pythonX.Y/site-packages/<package>
    share = prefix / "share" / package
    assert share.is_dir(), f"{share} missing for {module.__file__}"
    return share


def installed_interfaces(package):
    """Return {'<package>/msg/Name', ...} as registered in the package's ament index entry."""
    index = share_dir(package).parent / "ament_index" / "resource_index" / "rosidl_interfaces" / package
    names = set()
    for line in index.read_text().split():
        path = Path(line)
        if path.suffix == ".idl":
            names.add(f"{package}/{path.parent.as_posix()}/{path.stem}")
    return names


def installed_descriptions(package):
    """Return {type name: (hash, {field: default value})} from the installed type description files."""
    found = {}
    for json_file in sorted(share_dir(package).glob("*/*.json")):
        content = json.loads(json_file.read_text())
        hashes = {entry["type_name"]: entry["hash_string"] for entry in content["type_hashes"]}
        message = content["type_description_msg"]
        for description in [message["type_description"], *message["referenced_type_descriptions"]]:
            name = description["type_name"]
            if not name.startswith(package + "/"):
                continue
            defaults = {f["name"]: f["default_value"] for f in description["fields"] if f["default_value"] != ""}
            entry = (hashes[name], defaults)
            assert found.setdefault(name, entry) == entry, f"{name} differs between installed files"
    return found


def upstream(package, table):
    return {name: value for name, value in DATA[table].items() if name.startswith(package + "/")}


def differences(ours, theirs):
    """Return {key: (ours, theirs)} for every key whose values differ (None where one side lacks it)."""
    return {k: (ours.get(k), theirs.get(k)) for k in sorted(set(ours) | set(theirs)) if ours.get(k) != theirs.get(k)}


def part_classes(interface):
    """Yield (type name, Python class) of a msg, or of a srv's or an action's user-defined parts."""
    package, kind, name = interface.split("/")
    cls = getattr(importlib.import_module(f"{package}.{kind}"), name)
    for part in PARTS[kind]:
        if part is None:
            yield interface, cls
        else:
            yield f"{interface}_{part}", getattr(cls, part)


def constants_of(cls):
    """Return the constants of a generated message class, as {name: value}."""
    meta = type(cls)
    values = getattr(meta, f"_{meta.__name__}__constants")
    return {k: (v[0] if isinstance(v, bytes) and len(v) == 1 else v) for k, v in values.items()}


def test_data_covers_the_upstream_packages():
    assert set(DATA["source"]) == set(PACKAGES)
    for package in PACKAGES:
        assert len(DATA["source"][package]["commit"]) == 40, package
    counts = {package: len(DATA["interfaces"][package]) for package in PACKAGES}
    assert counts == {"object_recognition_msgs": 8, "octomap_msgs": 4, "control_msgs": 36, "moveit_msgs": 81}


@pytest.mark.parametrize("package", PACKAGES)
def test_the_types_are_upstreams(package):
    """No type missing, none extra; each imports."""
    assert installed_interfaces(package) == set(DATA["interfaces"][package])
    for interface in DATA["interfaces"][package]:
        for _, cls in part_classes(interface):
            cls()


@pytest.mark.parametrize("package", PACKAGES)
def test_type_hashes_equal_upstreams(package):
    """Every type, the Request/Response/Event and action parts included, hashes as upstream's."""
    ours = {name: entry[0] for name, entry in installed_descriptions(package).items()}
    wrong = differences(ours, upstream(package, "hashes"))
    assert not wrong, f"{len(wrong)} types (ours, upstream's): {wrong}"


@pytest.mark.parametrize("package", PACKAGES)
def test_default_values_equal_upstreams(package):
    ours = {name: entry[1] for name, entry in installed_descriptions(package).items() if entry[1]}
    wrong = differences(ours, upstream(package, "default_values"))
    assert not wrong, f"default values (ours, upstream's): {wrong}"


@pytest.mark.parametrize("package", PACKAGES)
def test_constants_equal_upstreams(package):
    theirs = upstream(package, "constants")
    ours = {}
    for interface in DATA["interfaces"][package]:
        for name, cls in part_classes(interface):
            values = constants_of(cls)
            if values:
                ours[name] = values
    wrong = {name: differences(ours.get(name, {}), theirs.get(name, {})) for name in set(ours) | set(theirs)}
    wrong = {name: diff for name, diff in sorted(wrong.items()) if diff}
    assert not wrong, f"constants (ours, upstream's): {wrong}"


def test_defaults_and_constants_in_python():
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import MotionPrimitive
    from moveit_msgs.msg import CollisionObject, MoveItErrorCodes

    assert MotionPrimitive().type == MotionPrimitive.UNKNOWN == -1
    assert MoveItErrorCodes.NO_IK_SOLUTION == -31 and MoveItErrorCodes().val == 0
    assert CollisionObject.MOVE == b"\x03"
    assert FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED == -5


def test_message_hashes_on_the_wire():
    """The hash the middleware announces for a publisher of each message type is upstream's."""
    import rclpy

    messages = [name for package in PACKAGES for name in DATA["interfaces"][package] if "/msg/" in name]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("upstream_hash_check", context=context)
        try:
            announced = {}
            for i, name in enumerate(messages):
                package, _, type_name = name.split("/")
                cls = getattr(importlib.import_module(f"{package}.msg"), type_name)
                topic = f"/upstream_hash_check/t{i}"
                node.create_publisher(cls, topic, 1)
                (info,) = node.get_publishers_info_by_topic(topic)
                announced[name] = str(info.topic_type_hash)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    wrong = differences(announced, {name: DATA["hashes"][name] for name in messages})
    assert not wrong, f"announced type hashes (ours, upstream's): {wrong}"


def test_pymoveit2_imports():
    import pymoveit2

    assert hasattr(pymoveit2, "MoveIt2")
