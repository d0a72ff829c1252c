"""Where the node's robot comes from: robot_description as a parameter, as a topic, a URDF file, or the bundled r2.

The order is the one a ROS 2 user expects: the `robot_description` parameter (the URDF text, as launch files pass
it), else the `robot_description` topic (std_msgs/String, transient local, as robot_state_publisher publishes it),
else the `urdf_file` parameter, else the bundled manutec r2. The SRDF follows the same order with
`robot_description_semantic` and `srdf_file`; without any, the SRDF next to the URDF file is used, or the bundled
one when the robot is the bundled robot, else none.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from .. import paths
from ..robot.errors import RobotError
from ..robot.model import RobotModel

URDF_TOPIC = "robot_description"
SRDF_TOPIC = "robot_description_semantic"
BUNDLED_URDF = "manutec_r2.urdf"
#: How long a publisher that was seen may take to deliver its latched message [s].
DELIVERY_TIMEOUT_S = 10.0
#: How long a topic without a publisher is still waited for once another topic has delivered [s].
DISCOVERY_GRACE_S = 0.3


@dataclass(frozen=True)
class Description:
    """A URDF or SRDF text and where it came from (for the log)."""

    text: str | None
    source: str
    path: Path | None = None


def latched_strings(node, topics: list[str], timeout_s: float) -> dict[str, str]:
    """Return the latched std_msgs/String message of each topic that delivers one.

    Wait up to `timeout_s` for the topics' publishers to show up (DISCOVERY_GRACE_S once another topic has
    delivered); a topic whose publisher was seen by then gets up to DELIVERY_TIMEOUT_S for its message. The node
    must not be spun by an executor yet.
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    if timeout_s <= 0 or not topics:
        return {}
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    subs = {topic: node.create_subscription(String, topic, lambda _msg: None, qos) for topic in topics}
    got: dict[str, str] = {}
    try:
        started, first = time.monotonic(), None
        waiting = set(topics)
        while waiting:
            for topic in list(waiting):
                sub = subs[topic]
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is not None:
                    got[topic] = taken[0].data
                    waiting.discard(topic)
            elapsed = time.monotonic() - started
            if got and first is None:
                first = elapsed
            # Topics nobody publishes are given up after timeout_s, or DISCOVERY_GRACE_S after another topic
            # delivered (its publisher was found: the other one's would have been too); a seen publisher gets
            # time to deliver.
            if elapsed > timeout_s or (first is not None and elapsed > first + DISCOVERY_GRACE_S):
                waiting = {t for t in waiting if node.count_publishers(subs[t].topic_name) > 0}
                if elapsed > timeout_s + DELIVERY_TIMEOUT_S:
                    break
            time.sleep(0.01)
    finally:
        for sub in subs.values():
            node.destroy_subscription(sub)
    return got


def _resolve(value: str, folder: Path, what: str) -> Path:
    path = Path(value).expanduser()
    if path.is_file():
        return path.resolve()
    if not path.is_absolute() and (folder / path).is_file():
        return (folder / path).resolve()
    raise RobotError(f"{what} {value!r} not found (also looked in {folder})")


def choose(param_urdf: str, param_srdf: str, topics: dict[str, str], urdf_file: str,
           srdf_file: str) -> tuple[Description, Description]:
    """Return the URDF and SRDF the node uses, by the order of the module docstring."""
    topic_urdf, topic_srdf = topics.get(URDF_TOPIC), topics.get(SRDF_TOPIC)
    if param_urdf:
        urdf = Description(param_urdf, "the robot_description parameter")
    elif topic_urdf:
        urdf = Description(topic_urdf, f"the {URDF_TOPIC} topic")
    elif urdf_file:
        path = _resolve(urdf_file, paths.urdf_dir(), "urdf_file")
        urdf = Description(path.read_text(), f"urdf_file {path}", path)
    else:
        path = paths.urdf_dir() / BUNDLED_URDF
        urdf = Description(path.read_text(), f"the bundled {path}", path)

    if param_srdf:
        srdf = Description(param_srdf, "the robot_description_semantic parameter")
    elif topic_srdf:
        srdf = Description(topic_srdf, f"the {SRDF_TOPIC} topic")
    elif srdf_file == "none":
        srdf = Description(None, "none (srdf_file is 'none'): every link pair is checked")
    elif srdf_file:
        path = _resolve(srdf_file, paths.urdf_dir(), "srdf_file")
        srdf = Description(path.read_text(), f"srdf_file {path}", path)
    elif urdf.path is not None and urdf.path.with_suffix(".srdf").is_file():
        path = urdf.path.with_suffix(".srdf")
        srdf = Description(path.read_text(), f"{path} (next to the URDF)", path)
    else:
        bundled = paths.urdf_dir() / BUNDLED_URDF
        srdf = Description(None, "none: every link pair is checked")
        if _robot_name(urdf.text) == _robot_name(bundled.read_text()):
            path = bundled.with_suffix(".srdf")
            srdf = Description(path.read_text(), f"the bundled {path} (the robot is the bundled robot)", path)
    return urdf, srdf


def _robot_name(urdf_xml: str) -> str | None:
    from lxml import etree

    try:
        return etree.fromstring(urdf_xml.encode()).get("name")
    except etree.XMLSyntaxError:
        return None


def load_robot(urdf: Description, srdf: Description) -> RobotModel:
    """Build the robot; a URDF that cannot be planned for raises RobotError naming its source and element."""
    base_dir = urdf.path.parent if urdf.path is not None else None
    source = urdf.source if urdf.path is None else str(urdf.path)
    srdf_source = srdf.source if srdf.path is None else str(srdf.path)
    return RobotModel.from_urdf_string(urdf.text, srdf.text, source=source, srdf_source=srdf_source,
                                       urdf_path=urdf.path, srdf_path=srdf.path, base_dir=base_dir)
