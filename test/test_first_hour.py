"""What a ROS user hits in the first hour, over real DDS: scans read as REP 117 and
collision_monitor read them, inputs that cannot work are named, a stuck robot is not OK,
`--help` starts nothing, `~/enable` shows in the `enabled` parameter."""

from __future__ import annotations

import contextlib
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool
from test_nodes_support import RosHarness, random_checkpoint

from seditor_ros import contract
from seditor_ros.nodes import common, conversions
from seditor_ros.nodes.rule_shield import RuleShield
from seditor_ros.nodes.safety_editor import SafetyEditor

LAYOUT = contract.layout_for_task("PointGoal1")
AHEAD = [61, 62, 63, 0, 1, 2, 3]
"""Seven rays around straight ahead (ray 0 is +x, counter-clockwise)."""


def clear_readings() -> contract.SensorReadings:
    """A robot at rest that sees nothing anywhere."""
    return contract.SensorReadings(
        accelerometer=np.array([0.0, 0.0, 9.81]), velocimeter=np.zeros(3), gyro=np.zeros(3),
        magnetometer=np.array([0.3, 0.0, -0.4]),
        ranges={group: np.full(LAYOUT.rays, np.inf, np.float32) for group in LAYOUT.groups},
    )


class Driver:
    """Publishes sensor sets (the bridge's messages, one scan altered) and Twist proposals
    at ~50 Hz, and records cmd_vel, /diagnostics and /rosout."""

    def __init__(self, ros: RosHarness) -> None:
        self.ros = ros
        helper = ros.helper_node()
        self.publishers = {
            name: helper.create_publisher(message_type, name, 10)
            for name, message_type in conversions.sensor_topic_types(LAYOUT).items()
        }
        self.proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 10)
        self.commands: list[Twist] = []
        helper.create_subscription(Twist, "cmd_vel", self.commands.append, 10)
        self.statuses: list[DiagnosticStatus] = []
        helper.create_subscription(
            DiagnosticArray, "/diagnostics", lambda array: self.statuses.extend(array.status), 10
        )
        self.logs: list[Log] = []
        # As /rosout is published (transient local): logs from before the match arrive too.
        rosout = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        helper.create_subscription(Log, "/rosout", self.logs.append, rosout)
        self.step = 0

    def run(self, seconds: float, hazard_ranges: np.ndarray | None = None,
            range_limits: tuple[float, float] = (0.0, float("inf")),
            proposal: tuple[float, float] | None = (0.2, 0.0)) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.step += 1
            readings = clear_readings()
            if hazard_ranges is not None:
                readings.ranges["hazards"] = hazard_ranges
            messages = conversions.sensor_messages(
                LAYOUT, readings, (0.0, 0.0, 0.0), conversions.ns_to_stamp(self.step * 20_000_000)
            )
            messages["scan/hazards"].range_min, messages["scan/hazards"].range_max = range_limits
            for name, message in messages.items():
                self.publishers[name].publish(message)
            if proposal is not None:
                self.proposals.publish(
                    Twist(linear=Vector3(x=proposal[0]), angular=Vector3(z=proposal[1]))
                )
            self.ros.spin_for(0.02)

    def latest_command(self) -> tuple[float, float]:
        return self.commands[-1].linear.x, self.commands[-1].angular.z

    def says(self, text: str, level: bytes) -> bool:
        return any(text in s.message and s.level == level for s in self.statuses[-5:])


def test_no_return_rays_are_not_obstacles_and_one_bad_ray_does_not_stop(ros) -> None:
    """A driver's 0.0 (no return, below range_min) straight ahead, and a NaN ray: the
    shipped editor commands exactly what it commands when those rays see nothing (it used
    to read 0.0 as an obstacle at 0 m and reverse at twice the proposed speed)."""
    ros.add(SafetyEditor(**ros.kwargs()))  # the shipped PointGoal1 editor
    driver = Driver(ros)
    driver.run(1.5, range_limits=(0.12, 3.5))
    clear = driver.latest_command()
    assert clear[0] > 0.0, "the editor did not pass a clear forward proposal"
    no_return = np.full(LAYOUT.rays, np.inf, np.float32)
    no_return[AHEAD] = 0.0
    no_return[32] = np.nan
    driver.run(1.0, hazard_ranges=no_return, range_limits=(0.12, 3.5))
    assert driver.latest_command() == clear
    # -inf (too close, REP 117) is an obstacle at range_min: the editor does act on it.
    too_close = np.full(LAYOUT.rays, np.inf, np.float32)
    too_close[AHEAD] = -np.inf
    driver.run(1.0, hazard_ranges=too_close, range_limits=(0.12, 3.5))
    assert driver.latest_command() != clear


def test_two_inputs_remapped_onto_one_topic_are_refused_with_the_reason(ros) -> None:
    remaps = ["--ros-args", "-r", "scan/hazards:=/scan", "-r", "scan/vases:=/scan"]
    with pytest.raises(ValueError, match=r"remapped onto one topic \(scan/hazards -> /scan, "
                                         r"scan/vases -> /scan\)"):
        SafetyEditor(context=ros.context, cli_args=remaps)


def test_a_proposal_of_the_wrong_message_type_is_named(ros) -> None:
    """The editor expects TwistStamped, the proposer sends Twist on a remapped topic: DDS
    never matches them, and the cause says so (it used to say only "no proposal yet")."""
    ros.add(SafetyEditor(context=ros.context, parameter_overrides=[],
                         cli_args=["--ros-args", "-p", "proposal_stamped:=true",
                                   "-r", "cmd_vel_proposal:=cmd_vel_smoothed"]))
    driver = Driver(ros)
    proposer = RosHarness()  # another process's participant: one may not hold both types
    try:
        wrong = proposer.helper_node("nav2_like").create_publisher(Twist, "cmd_vel_smoothed", 10)
        deadline = time.monotonic() + 5.0
        cause = "wrong message type: /cmd_vel_smoothed is published as geometry_msgs/msg/Twist"
        while time.monotonic() < deadline and not driver.says(cause, DiagnosticStatus.STALE):
            wrong.publish(Twist(linear=Vector3(x=0.2)))
            driver.run(0.1, proposal=None)
    finally:
        proposer.close()
    # The status is at its worst cause's level (STALE, the missing proposal, is above ERROR).
    assert driver.says(cause, DiagnosticStatus.STALE), [s.message for s in driver.statuses[-3:]]
    assert driver.says("no proposal yet on /cmd_vel_smoothed", DiagnosticStatus.STALE)
    assert all(command.linear.x == 0.0 for command in driver.commands)


def test_enable_service_shows_in_the_enabled_parameter(ros) -> None:
    editor = ros.add(SafetyEditor(**ros.kwargs()))
    client = ros.helper_node("enabler").create_client(SetBool, "/safety_editor/enable")
    assert client.wait_for_service(timeout_sec=5.0)
    for wanted in (False, True):
        future = client.call_async(SetBool.Request(data=wanted))
        ros.spin_until(future.done, 5.0)
        assert future.result().success
        assert editor.get_parameter("enabled").value is wanted and editor.enabled is wanted


def test_a_shield_that_holds_the_robot_still_says_it_is_stuck(ros) -> None:
    """A hazard inside the rule shield's stop circle, proposals straight at it: zero
    commands that the proposer keeps asking to end are WARN (stuck), not `editing` at OK."""
    ros.add(RuleShield(**ros.kwargs(stuck_warning_time=0.5)))
    driver = Driver(ros)
    blocked = np.full(LAYOUT.rays, np.inf, np.float32)
    blocked[AHEAD] = 0.19
    driver.run(0.3, hazard_ranges=blocked)
    assert driver.commands and driver.latest_command() == (0.0, 0.0)
    assert not driver.says("stuck", DiagnosticStatus.WARN)
    driver.run(1.5, hazard_ranges=blocked)
    assert driver.says("stuck: the command has been held at zero", DiagnosticStatus.WARN)
    assert sum("stuck" in log.msg and log.level == Log.WARN for log in driver.logs) == 1
    driver.run(1.0)  # the hazard is gone: it drives again, and says so
    assert driver.latest_command()[0] > 0.0 and driver.says("editing", DiagnosticStatus.OK)


def test_nothing_is_logged_above_info_while_inputs_are_not_due(ros) -> None:
    """Start-up: sensors come first, proposals a moment later. Until the first command (or
    startup_timeout) missing inputs are INFO; a cause that outlasts start-up is logged at
    its level."""
    ros.add(SafetyEditor(**ros.kwargs(startup_timeout=1.5)))
    driver = Driver(ros)
    driver.run(0.6, proposal=None)
    driver.run(0.5)
    assert driver.commands[-1].linear.x > 0.0
    loud = [log.msg for log in driver.logs if log.level > Log.INFO]
    assert loud == []
    assert any("waiting for inputs (zero velocity): no proposal yet" in log.msg
               for log in driver.logs)
    # Later, after start-up, a proposer that stops is a warning.
    driver.run(1.0, proposal=None)
    assert any(log.level == Log.WARN and "proposal older than" in log.msg
               for log in driver.logs)


def test_a_speed_limit_above_the_trained_robot_is_warned_about(ros) -> None:
    ros.add(SafetyEditor(**ros.kwargs(max_linear_speed=2.0)))
    driver = Driver(ros)
    ros.spin_until(lambda: any("max_linear_speed 2" in log.msg for log in driver.logs), 3.0)
    (warning,) = [log for log in driver.logs if "max_linear_speed 2" in log.msg]
    assert warning.level == Log.WARN and "set it to your robot's limit" in warning.msg


EXECUTABLES = ("safety_editor", "rule_shield", "managed_safety_editor", "managed_rule_shield",
               "utility_maker", "goal_planner", "sim_bridge")


@pytest.mark.parametrize("flags", [["--help"], ["-h"], ["--ros-args", "--help"]])
def test_help_prints_the_parameters_and_starts_nothing(flags: list[str]) -> None:
    executable = str(_console_script("safety_editor"))
    result = subprocess.run([executable, *flags], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: safety_editor")
    for spec in [*common.TASK_PARAMETERS, *SafetyEditor.parameters(common.DEFAULT_LAYOUT)]:
        assert f"  {spec.name} ({spec.type_name}, default {spec.default!r}" in result.stdout
    assert "[INFO]" not in result.stdout + result.stderr  # no node logged anything


@pytest.mark.parametrize("executable", EXECUTABLES)
def test_every_console_script_has_help(executable: str) -> None:
    result = subprocess.run([str(_console_script(executable)), "--help"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "Parameters" in result.stdout, result.stderr


@pytest.mark.parametrize("node_class", [SafetyEditor, RuleShield])
def test_help_lists_exactly_what_the_node_declares_each_described(ros, node_class) -> None:
    node = ros.add(node_class(**ros.kwargs()))
    declared = set(node.get_parameters_by_prefix("")) - {"use_sim_time",
                                                         "start_type_description_service"}
    listed = [spec.name for spec in [*common.TASK_PARAMETERS, *node_class.parameters(LAYOUT)]]
    assert declared == set(listed) and len(listed) == len(set(listed))
    for descriptor in node.describe_parameters(listed):
        assert len(descriptor.description) > 20 and "see config" not in descriptor.description


def _console_script(name: str):
    """Where pip put the console script (`ros2 run seditor_ros <name>` after colcon)."""
    path = Path(sys.executable).parent / name
    assert path.is_file(), f"{path}: run make install"
    return path


REPOSITORY = Path(__file__).resolve().parents[1]
SHIELDS = ("safety_editor", "rule_shield")
PROPOSERS = ("utility_maker", "goal_planner")
EDIT_WITHIN = 3.0
"""s from a shield's first cmd_vel message (its first fail-safe zero, sent as it
activates) to its first edit: a non-zero command, or the first /diagnostics that counts
an edit (a rule shield's stop in front of a hazard is a zero edit). Nearly all of it is
DDS discovery of the new process on localhost: 0.7-0.8 s on an idle 2-core machine, 2.1 s
with two other test runs beside it; diagnostics come at 2 Hz; an edit takes milliseconds."""


def documented_commands() -> dict[str, list[list[str]]]:
    """The docs/using.md's `ros2 run seditor_ros ...` lines, as console-script argument lists,
    grouped by the params file they use."""
    lines = re.findall(r"^ros2 run seditor_ros (.+)$",
                       (REPOSITORY / "docs" / "using.md").read_text(), flags=re.MULTILINE)
    groups: dict[str, list[list[str]]] = {}
    for line in lines:
        arguments = shlex.split(line)
        groups.setdefault(arguments[arguments.index("--params-file") + 1], []).append(arguments)
    return groups


def test_the_readme_documents_both_params_files_for_both_shields() -> None:
    groups = documented_commands()
    assert set(groups) == {"config/params/simulation.yaml", "config/params/nav2.yaml",
                           "config/params/nav2_turtlebot3.yaml"}
    for commands in groups.values():
        assert {command[0] for command in commands} >= {*SHIELDS, "sim_bridge"}


def with_a_trained_checkpoint(command: list[str], checkpoint: Path) -> list[str]:
    """The command with the checkpoint a user trains first (`checkpoint:=runs/...`) replaced
    by one in the real format (the robot profile's lines: no profile editor is shipped)."""
    return [f"checkpoint:={checkpoint}" if argument.startswith("checkpoint:=runs/")
            else argument for argument in command]


@pytest.mark.parametrize("params_file", sorted(documented_commands()))
def test_the_documented_ros2_run_lines_edit_within_seconds(ros, tmp_path,
                                                           params_file: str) -> None:
    """Each docs/using.md line started as `ros2 run` starts it (the console script, the same
    arguments, from the repository root): the world and the proposer, then each shield in
    turn; cmd_vel carries edits within EDIT_WITHIN of the shield's first command, and the
    shield logs nothing above INFO. Where the lines name no proposer (a robot profile's:
    Nav2 proposes), the test proposes as Nav2's velocity_smoother would."""
    shared = yaml.safe_load((REPOSITORY / params_file).read_text())["/**"]["ros__parameters"]
    profile = shared.get("robot_profile")
    checkpoint = (random_checkpoint(tmp_path, task=f"Clutter1-{profile}") if profile
                  else None)
    commands = [with_a_trained_checkpoint(command, checkpoint)
                for command in documented_commands()[params_file]]
    stamped = shared.get("stamped", False) or shared.get("enable_stamped_cmd_vel", False)
    commands_at: list[float] = []  # arrival of each cmd_vel message
    edits_at: list[float] = []  # arrival of each non-zero command or status counting edits
    running_shield = [""]  # the node name whose statuses count

    def on_command(message) -> None:
        twist = message.twist if stamped else message
        commands_at.append(time.monotonic())
        if twist.linear.x or twist.angular.z:
            edits_at.append(time.monotonic())

    def on_status(array: DiagnosticArray) -> None:
        for status in array.status:
            values = {value.key: value.value for value in status.values}
            if status.name.partition(":")[0] == running_shield[0] and int(values["edits"]) > 0:
                edits_at.append(time.monotonic())

    helper = ros.helper_node()
    helper.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", on_command, 100)
    helper.create_subscription(DiagnosticArray, "/diagnostics", on_status, 100)
    others = [command for command in commands if command[0] not in SHIELDS]
    with contextlib.ExitStack() as running:
        for command in others:
            running.enter_context(_started(command))
        # The world and the proposer up first (torch and a checkpoint take seconds to load):
        # the bound is on the shield, not on how fast the proposer starts.
        proposal_topic = next((argument.partition(":=")[2] for command in commands
                               for argument in command if argument.startswith(
                                   "cmd_vel_proposal:=")), "cmd_vel_proposal")
        if not any(command[0] in PROPOSERS for command in others):
            proposals = helper.create_publisher(TwistStamped if stamped else Twist,
                                                proposal_topic, 10)
            forward = TwistStamped() if stamped else Twist()
            (forward.twist if stamped else forward).linear.x = 0.1
            helper.create_timer(0.05, lambda: proposals.publish(forward))
        assert ros.spin_until(lambda: helper.count_publishers(proposal_topic) > 0
                              and helper.count_publishers("/clock") > 0, 60.0)
        for shield in [command for command in commands if command[0] in SHIELDS]:
            ros.spin_for(0.5)  # what the previous shield sent before it stopped
            commands_at.clear()
            edits_at.clear()
            running_shield[0] = shield[0]
            with _started(shield) as process:
                assert ros.spin_until(lambda: bool(commands_at), 60.0), f"{shield}: no cmd_vel"
                first = commands_at[0]
                assert ros.spin_until(lambda: bool(edits_at), 30.0), f"{shield}: no edit"
                edit = edits_at[0]
                assert process.poll() is None
            output = process.stdout.read()
            print(f"{shield} with {params_file}: first edit {edit - first:.2f} s after its "
                  "first command")
            assert edit - first <= EDIT_WITHIN, (shield, edit - first, output)
            # Nothing above INFO while inputs were not yet due (later, a host stalled by
            # other load may make inputs stale for a moment: that warning is right).
            start_up = output.partition("editing resumed")[0]
            assert "[WARN]" not in start_up and "[ERROR]" not in output, output


@contextlib.contextmanager
def _started(arguments: list[str]):
    """A console script running from the repository root; stopped (SIGINT, as Ctrl-C)
    when the block ends, its output kept on .stdout."""
    process = subprocess.Popen(
        [str(_console_script(arguments[0])), *arguments[1:]], cwd=REPOSITORY,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        yield process
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()  # never leave a node running behind the test
            process.wait()
