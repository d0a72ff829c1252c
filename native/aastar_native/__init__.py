"""The compiled search (_search) and checks (_robot) of aastar_ros; used through aastar_ros.core.native and
aastar_ros.robot.checker, never directly."""
