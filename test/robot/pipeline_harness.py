"""A Pipeline on a real robot model and checker for the robot-layer tests: the bundled joint limits, a unit matrix
(0.3 rad) in a temporary matrix file, no roadmap, and no joint states (a request without a start is refused
ROBOT_STATE_STALE)."""

from __future__ import annotations

from aastar_ros.robot.scene import Scene


def make_pipeline(robot, scene: Scene = Scene(), margin: float = 0.011):
    import tempfile
    from pathlib import Path

    from aastar_ros.core.learning import LearningRule
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.codes import Refused
    from aastar_ros.pipeline.matrix_store import MatrixStore
    from aastar_ros.pipeline.pipeline import Pipeline, PipelineOptions
    from aastar_ros.pipeline.world import WorldModel
    from aastar_ros.robot.checker import CollisionChecker
    from aastar_ros.robot.ik import IKOptions
    from aastar_ros.robot.model import data_path
    from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
    from aastar_ros.robot.trajectory import TrajectoryOptions, load_joint_limits

    limits = load_joint_limits(data_path("config", "joint_limits.yaml"), robot.joint_names, robot.lower, robot.upper,
                               robot.velocity)
    store = MatrixStore(Path(tempfile.mkdtemp()) / "matrix.json", JointSpacePlanner.unit_matrix(robot, 0.3),
                        LearningRule(increment=2.0))
    options = PipelineOptions(planner=PlannerOptions(), trajectory=TrajectoryOptions(), ik=IKOptions(), limits=limits)

    def no_current_state(*_):
        raise Refused(codes.ROBOT_STATE_STALE, "no joint state in this test")

    return Pipeline(robot, options, WorldModel(CollisionChecker(robot, scene, margin=margin)), store, None,
                    no_current_state)
