"""The package builds with colcon into a prefix where `ros2 run seditor_ros safety_editor`
would find it (ament index marker, then lib/seditor_ros/<exe>), and that executable runs
with --ros-args and publishes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
from test_nodes_support import RosHarness, random_checkpoint

from seditor_ros.nodes.goal_planner import GoalPlanner
from seditor_ros.nodes.rule_shield import RuleShield
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.nodes.utility_maker import UtilityMaker
from sim_bridge.bridge_node import SimBridge

REPOSITORY = Path(__file__).resolve().parents[1]
EXECUTABLES = ("safety_editor", "rule_shield", "utility_maker", "goal_planner", "sim_bridge")
MANAGED_EXECUTABLES = ("managed_safety_editor", "managed_rule_shield")
"""The shields as lifecycle nodes: same node names, so the same params files."""
PARAMS_FILES = ("simulation", "nav2")
"""config/params/<use>.yaml: one file per use, for every node of that use."""


@pytest.fixture(scope="module")
def prefix(tmp_path_factory) -> Path:
    """`colcon build` (the venv's colcon) into a temporary install base."""
    work = tmp_path_factory.mktemp("colcon")
    colcon = Path(sys.executable).with_name("colcon")
    subprocess.run(
        [str(colcon), "--log-base", str(work / "log"), "build", "--paths", str(REPOSITORY),
         "--build-base", str(work / "build"), "--install-base", str(work / "install")],
        cwd=work, check=True, capture_output=True, timeout=300,
    )
    return work / "install" / "seditor_ros"


def ros2_run_path(prefix: Path, package: str, executable: str) -> Path:
    """What `ros2 run` does: the package's prefix from the ament index, then lib/<package>."""
    from ament_index_python.packages import get_package_prefix

    os.environ["AMENT_PREFIX_PATH"] = str(prefix)
    try:
        package_prefix = Path(get_package_prefix(package))
    finally:
        del os.environ["AMENT_PREFIX_PATH"]
    path = package_prefix / "lib" / package / executable
    assert os.access(path, os.X_OK), f"{path} is not an executable file"
    return path


def test_the_layout_is_what_ros2_run_and_launch_expect(prefix: Path) -> None:
    assert (prefix / "share/ament_index/resource_index/packages/seditor_ros").is_file()
    assert (prefix / "share/seditor_ros/package.xml").is_file()
    for use in PARAMS_FILES:
        assert (prefix / f"share/seditor_ros/config/params/{use}.yaml").is_file()
    assert (prefix / "share/seditor_ros/launch/seditor.launch.py").is_file()
    for executable in EXECUTABLES + MANAGED_EXECUTABLES:
        assert ros2_run_path(prefix, "seditor_ros", executable).parent == (
            prefix / "lib/seditor_ros"
        )


def test_the_installed_safety_editor_starts_with_ros_args_and_publishes(
    prefix: Path, tmp_path: Path
) -> None:
    executable = ros2_run_path(prefix, "seditor_ros", "safety_editor")
    checkpoint = random_checkpoint(tmp_path)
    # As `source install/setup.bash` would: the installed Python package, the ament index.
    site_packages = next((prefix / "lib").glob("python3*/site-packages"))
    env = {**os.environ, "AMENT_PREFIX_PATH": str(prefix), "PYTHONPATH": str(site_packages)}
    ros = RosHarness()
    helper = ros.helper_node()
    commands: list[TwistStamped] = []  # config/params/simulation.yaml sets stamped: true
    statuses: list[str] = []
    helper.create_subscription(TwistStamped, "cmd_vel", commands.append, 10)
    helper.create_subscription(
        DiagnosticArray, "/diagnostics",
        lambda array: statuses.extend(status.message for status in array.status), 10,
    )
    params_file = prefix / "share/seditor_ros/config/params/simulation.yaml"
    process = subprocess.Popen(
        [str(executable), "--ros-args", "--params-file", str(params_file),
         "-p", f"checkpoint:={checkpoint}", "-p", "failsafe_rate:=10.0"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        # No sensors and no proposals yet: it must be stopping the robot and saying why.
        assert ros.spin_until(lambda: len(commands) >= 2, 60.0), "no cmd_vel from the executable"
        assert ros.spin_until(lambda: any("no message yet" in s for s in statuses), 10.0)
        assert all(c.twist.linear.x == 0.0 and c.twist.angular.z == 0.0 for c in commands)
        assert process.poll() is None
    finally:
        process.terminate()
        try:
            output = process.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            process.kill()  # never leave a node running behind the test
            output = process.communicate()[0]
        ros.close()
    assert process.returncode in (0, -15), output
    assert f"editing PointGoal1 commands with {checkpoint}" in output, output


NODE_CLASSES = {
    "safety_editor": SafetyEditor, "rule_shield": RuleShield, "utility_maker": UtilityMaker,
    "goal_planner": GoalPlanner, "sim_bridge": SimBridge,
}


@pytest.mark.parametrize("use", PARAMS_FILES)
@pytest.mark.parametrize("name", list(NODE_CLASSES))
def test_each_installed_params_file_sets_valid_parameters(prefix: Path, tmp_path, use: str,
                                                          name: str):
    """Every value config/params/<use>.yaml gives a node (its own section and the `/**`
    one) has the declared type and passes validation."""
    node_class = NODE_CLASSES[name]
    path = prefix / f"share/seditor_ros/config/params/{use}.yaml"
    sections = yaml.safe_load(path.read_text())
    values = parameter_dict_from_yaml_file(
        str(path), use_wildcard=True, target_nodes=[name] if name in sections else ["/**"]
    )
    overrides = [
        Parameter.from_parameter_msg(value) for key, value in values.items() if key != "checkpoint"
    ]
    if node_class in (SafetyEditor, UtilityMaker):
        overrides.append(Parameter("checkpoint", value=str(random_checkpoint(tmp_path))))
    ros = RosHarness()
    try:
        node = ros.add(node_class(context=ros.context, parameter_overrides=overrides))
        # `/**` gives every node the shared settings; a node declares the ones it reads.
        given = [parameter for parameter in overrides if node.has_parameter(parameter.name)]
        assert given, f"{use}.yaml sets nothing {name} reads"
        for parameter in given:
            assert node.get_parameter(parameter.name).value == parameter.value
    finally:
        ros.close()
