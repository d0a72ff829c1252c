"""Packaging: manifests, the generated services, the aastar command, a colcon build."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import ros_domains

REPO = Path(__file__).resolve().parent.parent
VENV = Path(sys.prefix)

RUNTIME_DEPS = {
    "rclpy",
    "sensor_msgs",
    "trajectory_msgs",
    "shape_msgs",
    "geometry_msgs",
    "visualization_msgs",
    "std_srvs",
    "aastar_interfaces",
}

PLAN_PATH_CODES = {
    "SUCCESS": 1,
    "PLANNING_FAILED": -1,
    "TIMED_OUT": -6,
    "PREEMPTED": -7,
    "START_STATE_IN_COLLISION": -10,
    "START_STATE_VIOLATES_PATH_CONSTRAINTS": -11,
    "GOAL_IN_COLLISION": -12,
    "GOAL_VIOLATES_PATH_CONSTRAINTS": -13,
    "INVALID_GOAL_CONSTRAINTS": -16,
    "INVALID_ROBOT_STATE": -17,
    "INVALID_LINK_NAME": -18,
    "FRAME_TRANSFORM_FAILURE": -21,
    "ROBOT_STATE_STALE": -23,
    "START_STATE_INVALID": -26,
    "GOAL_STATE_INVALID": -27,
    "NO_IK_SOLUTION": -31,
    "INVALID_REQUEST": -100,
    "NO_PATH_FOR_MATRIX": -101,
    "MATRIX_FILE_ERROR": -102,
    "ROADMAP_FILE_ERROR": -103,
}


def clean_env(**overrides):
    """Return os.environ for a child process, without the ROS bootstrapper's guard.

    An inherited guard would stop a child venv's bootstrapper from setting
    LD_LIBRARY_PATH for its own libraries.
    """
    env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
    env.update(overrides)
    return env


# --- manifests ------------------------------------------------------------


def test_package_xml_lists_runtime_deps():
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / "package.xml"))
    assert package.name == "aastar_ros"
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    missing = RUNTIME_DEPS - {dep.name for dep in package.exec_depends}
    assert not missing, f"package.xml lacks exec_depend {sorted(missing)}"


def test_interfaces_package_xml_is_a_rosidl_package():
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / "interfaces" / "package.xml"))
    assert package.name == "aastar_interfaces"
    assert package.package_format == 3
    assert package.get_build_type() == "ament_cmake"
    assert "rosidl_interface_packages" in {group.name for group in package.member_of_groups}
    assert "rosidl_default_generators" in {dep.name for dep in package.buildtool_depends}


def test_share_dir_is_the_repository_in_a_checkout():
    from aastar_ros import paths

    assert paths.share_dir() == REPO
    assert paths.urdf_dir() == REPO / "urdf"
    assert paths.config_dir() == REPO / "config"


# --- generated services ---------------------------------------------------


def test_plan_path_error_codes():
    """MoveIt's MoveItErrorCodes values, the same in both services and both actions."""
    from aastar_interfaces import action, srv

    for holder in (srv.PlanPath.Response, srv.PlanToPose.Response, action.PlanPath.Result, action.PlanToPose.Result):
        for name, value in PLAN_PATH_CODES.items():
            assert getattr(holder, name) == value, (holder, name)
        defined = {n for n in dir(holder) if n.isupper() and isinstance(getattr(holder, n), int)}
        assert defined == set(PLAN_PATH_CODES), (holder, defined ^ set(PLAN_PATH_CODES))
    assert len(set(PLAN_PATH_CODES.values())) == len(PLAN_PATH_CODES)


def test_plan_path_fields():
    from aastar_interfaces.srv import PlanPath

    assert PlanPath.Request.get_fields_and_field_types() == {
        "start": "sensor_msgs/JointState",
        "goal": "sensor_msgs/JointState",
        "learn": "boolean",
        "timeout": "double",
        "path_constraints": "moveit_msgs/Constraints",
    }
    assert PlanPath.Response.get_fields_and_field_types() == {
        "error_code": "int32",
        "message": "string",
        "trajectory": "trajectory_msgs/JointTrajectory",
        "expansions": "uint32",
        "reference_points": "uint32",
        "path_points": "uint32",
        "path_cost": "double",
        "planning_time": "double",
        "learning_step": "uint32",
        "epsilon": "double",
        "matrix_used": "string",
        "validity_checks": "uint32",
        "trajectory_start": "sensor_msgs/JointState",
        "start_source": "string",
        "answered_by": "string",
        "roadmap_nodes": "uint32",
        "roadmap_edges": "uint32",
    }


def test_actions_carry_the_services_fields():
    """The action goals are the service requests and the results the responses; the feedback is the same."""
    from aastar_interfaces import action, srv

    for name in ("PlanPath", "PlanToPose"):
        act, service = getattr(action, name), getattr(srv, name)
        assert act.Goal.get_fields_and_field_types() == service.Request.get_fields_and_field_types(), name
        assert act.Result.get_fields_and_field_types() == service.Response.get_fields_and_field_types(), name
        assert act.Feedback.get_fields_and_field_types() == {
            "elapsed": "double", "expansions": "uint32", "bound": "double", "direction": "string",
            "matrix": "string", "phase": "string"}
    assert srv.PlanToPose.Request.get_fields_and_field_types() == {
        "start": "sensor_msgs/JointState", "pose": "geometry_msgs/PoseStamped", "tool_frame": "string",
        "position_tolerance": "double", "orientation_tolerance": "double", "learn": "boolean", "timeout": "double",
        "path_constraints": "moveit_msgs/Constraints"}
    pose_only = set(srv.PlanToPose.Response.get_fields_and_field_types()) - set(
        srv.PlanPath.Response.get_fields_and_field_types())
    assert pose_only == {"goal", "ik_solutions", "position_error", "orientation_error"}


def test_set_obstacles_fields():
    from aastar_interfaces.srv import SetObstacles

    assert SetObstacles.Request.get_fields_and_field_types() == {
        "names": "sequence<string>",
        "primitives": "sequence<shape_msgs/SolidPrimitive>",
        "poses": "sequence<geometry_msgs/Pose>",
        "mesh_names": "sequence<string>",
        "meshes": "sequence<shape_msgs/Mesh>",
        "mesh_poses": "sequence<geometry_msgs/Pose>",
        "append": "boolean",
    }
    assert SetObstacles.Response.get_fields_and_field_types() == {
        "success": "boolean",
        "message": "string",
    }


# --- the aastar command ---------------------------------------------------


def test_cli_help_lists_subcommands_without_importing_them():
    code = (
        "import sys\n"
        "from aastar_ros import cli\n"
        "try:\n"
        "    cli.main(['--help'])\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0, exc.code\n"
        "loaded = sorted(m for _, (m, _) in cli.SUBCOMMANDS.items() if m in sys.modules)\n"
        "print('LOADED', loaded)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=clean_env(), capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    from aastar_ros.cli import SUBCOMMANDS

    for name in SUBCOMMANDS:
        assert name in out.stdout
    assert "LOADED []" in out.stdout


def test_cli_dispatches_to_a_registered_module(tmp_path, monkeypatch, capsys):
    from aastar_ros import cli

    (tmp_path / "aastar_probe_cmd.py").write_text(
        "def add_arguments(parser):\n"
        "    parser.add_argument('--times', type=int, required=True)\n"
        "def run(args):\n"
        "    print('probe' * args.times)\n"
        "    return 3\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.SUBCOMMANDS, "probe", ("aastar_probe_cmd", "test subcommand"))
    assert cli.main(["probe", "--times", "2"]) == 3
    assert capsys.readouterr().out.strip() == "probeprobe"


def test_cli_names_a_missing_module(monkeypatch, capsys):
    from aastar_ros import cli

    monkeypatch.setitem(cli.SUBCOMMANDS, "ghost", ("aastar_ros.no_such_module", "absent"))
    assert cli.main(["ghost"]) == 2
    err = capsys.readouterr().err
    assert "aastar ghost" in err and "aastar_ros.no_such_module" in err


def test_cli_names_missing_hooks(tmp_path, monkeypatch, capsys):
    from aastar_ros import cli

    (tmp_path / "aastar_hookless_cmd.py").write_text("def run(args):\n    return 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.SUBCOMMANDS, "hookless", ("aastar_hookless_cmd", "no add_arguments"))
    assert cli.main(["hookless"]) == 2
    assert "add_arguments" in capsys.readouterr().err


def test_cli_rejects_unknown_subcommand(capsys):
    from aastar_ros import cli

    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-command"])
    assert exc.value.code == 2
    assert "no-such-command" in capsys.readouterr().err


# --- colcon build of the packages -------------------------------------------------


def install_env(install_dir):
    """Return the environment of a shell that sourced install_dir/setup.bash."""
    out = subprocess.run(
        ["bash", "-c", f'. "{install_dir}/setup.bash" && env -0'],
        env=clean_env(),
        capture_output=True,
        timeout=60,
        check=True,
    )
    pairs = (item.split("=", 1) for item in out.stdout.decode().split("\0") if "=" in item)
    env = dict(pairs)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


MSGS_PACKAGES = ("object_recognition_msgs", "octomap_msgs", "control_msgs", "moveit_msgs")


def colcon_build(ws, base_paths, *extra, cmake_args=()):
    """Run colcon build against the venv (standing in for a ROS installation) in workspace ws."""
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        pytest.fail(f"{colcon} missing: run scripts/setup_env.sh (build-requirements.txt installs colcon)")
    env = clean_env(
        AMENT_PREFIX_PATH=str(VENV),
        CMAKE_PREFIX_PATH=str(VENV),
        PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
        COLCON_HOME=str(ws / "colcon_home"),
    )
    cmd = [
        str(colcon),
        "--log-base", str(ws / "log"),
        "build",
        "--base-paths", *map(str, base_paths),
        "--build-base", str(ws / "build"),
        "--install-base", str(ws / "install"),
        "--parallel-workers", "1",
        "--event-handlers", "console_direct-",
        *extra,
        "--cmake-args",
        f"-DPython3_EXECUTABLE={VENV / 'bin' / 'python'}",
        f"-DCMAKE_PREFIX_PATH={VENV}",
        "-DBUILD_TESTING=OFF",
        *cmake_args,
    ]
    out = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"colcon build failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
    return ws / "install"


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """Build the workspace as docs/setup.md says, msgs/ included; return the install dir.

    The venv is the underlay here and already has the four message packages (the set-up built
    them), so colcon finds ours and each generates nothing, as next to a ROS installation that
    has them: a few seconds, not the many minutes of building moveit_msgs again.
    test_colcon_builds_a_message_package_in_full covers a build of one of them.
    """
    ws = tmp_path_factory.mktemp("colcon_ws")
    return colcon_build(ws, [REPO, REPO / "interfaces", REPO / "native", REPO / "msgs"])


def test_colcon_skips_message_packages_an_underlay_provides(colcon_install):
    ws = colcon_install.parent
    for package in MSGS_PACKAGES:
        log = (ws / "log" / "latest_build" / package / "stdout_stderr.log").read_text()
        assert f"{package}: already provided by {VENV}" in log, log[-2000:]
        assert not (colcon_install / package / "share" / package / "package.xml").exists(), package
        assert not list((colcon_install / package).glob("lib/python*/site-packages/" + package)), package
    code = "import moveit_msgs.srv, control_msgs.action; print(moveit_msgs.srv.__file__)"
    out = subprocess.run([str(VENV / "bin" / "python"), "-c", code], env=install_env(colcon_install),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(VENV)), out.stdout


def test_colcon_builds_a_message_package_in_full(tmp_path):
    """Where no installation provides it (forced here), a message package builds in full under colcon.

    octomap_msgs, the smallest (about half a minute): the C++ headers and typesupports a ROS
    user's C++ code needs come with it, unlike the venv's C-and-Python-only build.
    """
    install = colcon_build(tmp_path, [REPO / "msgs"], "--packages-select", "octomap_msgs",
                           cmake_args=["-DAASTAR_MSGS_FORCE_BUILD=ON"])
    prefix = install / "octomap_msgs"
    assert (prefix / "include" / "octomap_msgs" / "octomap_msgs" / "msg" / "octomap.hpp").is_file()
    assert list((prefix / "lib").glob("liboctomap_msgs__rosidl_typesupport_fastrtps_cpp.so"))
    code = ("from octomap_msgs.msg import Octomap; from octomap_msgs.srv import GetOctomap\n"
            "import octomap_msgs; print(octomap_msgs.__file__)")
    out = subprocess.run([str(VENV / "bin" / "python"), "-c", code], cwd=tmp_path, env=install_env(install),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(prefix)), out.stdout


def test_colcon_installs_executables_where_ros2_run_looks(colcon_install):
    for name in ("aastar_planner", "aastar"):
        script = colcon_install / "aastar_ros" / "lib" / "aastar_ros" / name
        assert script.is_file(), f"{script} missing"
        assert os.access(script, os.X_OK), f"{script} is not executable"
    share = colcon_install / "aastar_ros" / "share"
    assert (share / "aastar_ros" / "package.xml").is_file()
    assert (share / "ament_index" / "resource_index" / "packages" / "aastar_ros").is_file()


def test_colcon_install_space_provides_services_and_data(colcon_install, tmp_path):
    code = (
        "import aastar_ros, aastar_interfaces\n"
        "from aastar_interfaces.srv import PlanPath, PlanToPose, SetObstacles\n"
        "from aastar_interfaces.action import PlanPath as PlanPathAction, PlanToPose as PlanToPoseAction\n"
        "from aastar_ros import paths\n"
        "assert PlanPath.Response.NO_PATH_FOR_MATRIX == -101\n"
        "PlanPath.Request(); SetObstacles.Request(); PlanToPose.Request()\n"
        "PlanPathAction.Goal(); PlanToPoseAction.Feedback()\n"
        "import aastar_native\n"
        "from aastar_ros.core import native\n"
        "from aastar_ros.robot.checker import CollisionChecker\n"
        "from aastar_ros.robot.model import RobotModel\n"
        "assert native.available(), native.import_error()\n"
        "assert CollisionChecker(RobotModel.manutec_r2()).backend == 'native'\n"
        "print('NATIVE', aastar_native.__file__)\n"
        "print('IFACE', aastar_interfaces.__file__)\n"
        "print('PKG', aastar_ros.__file__)\n"
        "print('SHARE', paths.share_dir())\n"
    )
    env = install_env(colcon_install)
    # Run from an empty folder so the checkout cannot shadow the install space.
    out = subprocess.run(
        [str(VENV / "bin" / "python"), "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if " " in line)
    assert lines["IFACE"].startswith(str(colcon_install / "aastar_interfaces")), lines["IFACE"]
    assert lines["NATIVE"].startswith(str(colcon_install / "aastar_native")), lines["NATIVE"]
    assert lines["PKG"].startswith(str(colcon_install / "aastar_ros")), lines["PKG"]
    assert lines["SHARE"] == str(colcon_install / "aastar_ros" / "share" / "aastar_ros")

    help_out = subprocess.run(
        [str(colcon_install / "aastar_ros" / "lib" / "aastar_ros" / "aastar"), "--help"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
    )
    assert help_out.returncode == 0, help_out.stderr
    assert "paper" in help_out.stdout


def test_node_from_the_install_space_answers_a_plan_request(colcon_install, tmp_path):
    """Start aastar_planner where `ros2 run` finds it and plan through a real client over DDS."""
    import signal

    from aastar_interfaces.srv import PlanPath
    from aastar_ros.node.client import call, connect, spinning_node

    domain_id = ros_domains.claim("test_packaging", 41)
    env = install_env(colcon_install)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "log"), ROS_HOME=str(tmp_path / "home"))
    script = colcon_install / "aastar_ros" / "lib" / "aastar_ros" / "aastar_planner"
    params = colcon_install / "aastar_ros" / "share" / "aastar_ros" / "config" / "aastar_planner.yaml"
    log = open(tmp_path / "node.log", "w")
    node_proc = subprocess.Popen([str(script), "--ros-args", "--params-file", str(params),
                                  "-p", "scene_file:=free.yaml"],
                                 cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        with spinning_node("packaging_client", domain_id) as client_node:
            client = client_node.create_client(PlanPath, "/aastar_planner/plan")
            connect(client, 60.0, lambda: None if node_proc.poll() is None else (tmp_path / "node.log").read_text())
            joints = [f"joint_{i}" for i in range(1, 7)]
            request = PlanPath.Request(learn=True, timeout=5.0)
            request.start.name = request.goal.name = joints
            request.start.position = [0.0, 0.3, 1.2, 0.0, 0.5, 0.0]
            request.goal.position = [0.6, 0.5, 1.0, 0.0, 0.8, 0.0]
            response = call(client, request, 60.0)
            assert response is not None, "no answer from the installed node"
    finally:
        if node_proc.poll() is None:
            node_proc.send_signal(signal.SIGINT)
            try:
                node_proc.wait(15)
            except subprocess.TimeoutExpired:
                node_proc.kill()
                node_proc.wait()
        log.close()
    output = (tmp_path / "node.log").read_text()
    assert response.error_code == PlanPath.Response.SUCCESS, response.message
    assert len(response.trajectory.points) >= 2 and response.learning_step == 1
    # The installed node read its data from the install space, and kept its matrix under ROS_HOME.
    assert str(colcon_install / "aastar_ros" / "share" / "aastar_ros" / "config" / "scenes" / "free.yaml") in output
    assert (tmp_path / "home" / "aastar_ros" / "manutec_r2_matrix.json").is_file()
    assert node_proc.returncode == 0, output
