"""The shields' fail-safe state machine and diagnostics contents, without DDS (one DDS
test per cause lives in test_editor.py)."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from seditor_ros.nodes.failsafe import ERROR, OK, STALE, WARN, FailSafe, SensorHealth, ShieldStatus
from seditor_ros.nodes.sensor_inputs import SensorSet, StampMatcher

HEALTHY = SensorHealth(missing=[], stale=[], last_set_time=10.0, by_stamp=False)


def kinds(causes) -> set[str]:
    return {cause.kind for cause in causes}


def test_levels_are_diagnostic_msgs_levels() -> None:
    assert (OK, WARN, ERROR, STALE) == (
        DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
        DiagnosticStatus.STALE,
    )


def test_each_new_kind_is_reported_once_and_recovery_once() -> None:
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.25)
    nothing = SensorHealth(missing=["scan/hazards", "imu"], stale=[], last_set_time=None,
                           by_stamp=False)
    first = failsafe.evaluate(0.0, nothing)
    assert kinds(first.causes) == {"sensor_missing", "proposal_missing"}
    assert kinds(first.new) == kinds(first.causes) and first.changed and not first.recovered
    assert "scan/hazards, imu" in first.causes[0].text
    again = failsafe.evaluate(0.1, nothing)
    assert again.new == [] and not again.changed  # logged once, not every tick

    failsafe.last_proposal_time = 10.0
    healthy = failsafe.evaluate(10.1, HEALTHY)
    assert healthy.causes == [] and healthy.recovered and healthy.changed
    assert not failsafe.evaluate(10.2, HEALTHY).recovered


def test_timeouts_make_inputs_stale() -> None:
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.5)
    failsafe.last_proposal_time = 10.0
    # The last set is 0.4 s old (> 0.25), the proposal not yet (< 0.5).
    assert kinds(failsafe.evaluate(10.4, HEALTHY).causes) == {"sensor_set_incomplete"}
    late = failsafe.evaluate(10.6, HEALTHY)
    assert kinds(late.causes) == {"sensor_set_incomplete", "proposal_stale"}
    assert "older than 0.5 s" in next(c.text for c in late.causes if c.kind == "proposal_stale")
    stamped = SensorHealth(missing=[], stale=["odom"], last_set_time=None, by_stamp=True)
    causes = failsafe.evaluate(10.6, stamped).causes
    assert kinds(causes) == {"sensor_stale", "proposal_stale"}  # incomplete only if all fresh
    incomplete = SensorHealth(missing=[], stale=[], last_set_time=None, by_stamp=True)
    text = next(c.text for c in failsafe.evaluate(10.6, incomplete).causes
                if c.kind == "sensor_set_incomplete")
    assert "one stamp on every topic" in text


def test_faults_latch_until_cleared() -> None:
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.25)
    failsafe.last_proposal_time = 10.0
    failsafe.invalid_proposal = "non-finite linear.x"
    failsafe.inference_error = "RuntimeError: boom"
    failsafe.invalid_sensors = "scan/vases: 63 rays"
    causes = failsafe.evaluate(10.1, HEALTHY).causes
    assert kinds(causes) == {"proposal_invalid", "inference_error", "sensor_invalid"}
    assert all(cause.level == ERROR for cause in causes)
    assert failsafe.evaluate(10.15, HEALTHY).new == []
    failsafe.invalid_proposal = None
    assert kinds(failsafe.evaluate(10.2, HEALTHY).causes) == {"inference_error", "sensor_invalid"}


def test_status_summary_and_values() -> None:
    status = ShieldStatus()
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.25)
    causes = failsafe.evaluate(0.0, SensorHealth(["imu"], [], None, False)).causes
    level, message = status.summary(causes, enabled=True, active=True, now=0.0)
    assert level == STALE and message.startswith("fail-safe (zero velocity): no message yet")
    assert status.summary([], enabled=True, active=True, now=0.0) == (OK, "editing")
    assert status.summary([], enabled=False, active=True, now=0.0)[0] == WARN
    assert status.summary(causes, enabled=True, active=False, now=0.0)[1].startswith("inactive")

    proposal, action = np.array([0.5, 0.0]), np.array([0.2, 0.1])
    status.record_command(proposal, action, action - proposal, ["max_linear_speed"], 0.002, 1.0)
    status.record_command(proposal, action, action - proposal, [], 0.004, 1.1)
    values = dict(status.values(enabled=True, sensor_sync="latest"))
    assert values["edits"] == "2" and values["commands_limited"] == "1"
    assert values["limits_clipped"] == "none"  # the latest command was not clipped
    assert values["edited_action"] == "[+0.2000, +0.1000]"
    assert values["latency_ms_mean"] == "3.000" and values["latency_ms_max"] == "4.000"
    assert "latency_ms_mean" not in dict(status.values(enabled=True, sensor_sync="latest"))


def test_proposals_that_never_match_a_sensor_set_stop_the_robot() -> None:
    """sync_proposals with stamps from another clock: proposals keep coming (not stale),
    none is ever executed; after proposal_timeout that is a cause, not silence."""
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.25)
    sensors = SensorHealth(missing=[], stale=[], last_set_time=10.3, by_stamp=True)
    failsafe.last_proposal_time = 10.1
    failsafe.unmatched_since = 10.0
    assert failsafe.evaluate(10.2, sensors).causes == []  # it may still find its set
    failsafe.last_proposal_time = 10.3
    (cause,) = failsafe.evaluate(10.3, sensors).causes
    assert cause.kind == "proposal_unmatched" and cause.level == ERROR
    failsafe.unmatched_since = None  # a proposal found its set
    assert failsafe.evaluate(10.3, sensors).recovered


def test_stamp_matcher_pairs_in_either_order_and_forgets_on_a_new_episode() -> None:
    matcher = StampMatcher(limit=2)
    frame = np.zeros(3, dtype=np.float32)

    def sensor_set(stamp_ns: int, new_episode: bool = False) -> SensorSet:
        return SensorSet(stamp_ns, frame, new_episode=new_episode, duplicate=False)

    first = sensor_set(20)
    assert matcher.add_set(first) is None
    assert matcher.add_proposal(20, "proposal A") is first  # set first
    assert matcher.add_proposal(40, "proposal B") is None  # proposal first: it waits
    assert matcher.add_set(sensor_set(40)) == "proposal B"
    assert matcher.add_proposal(60, "proposal C") is None
    assert matcher.add_set(sensor_set(0, new_episode=True)) is None
    assert matcher.add_set(sensor_set(60)) is None  # C belonged to the old episode
    for stamp in (80, 100, 120):
        matcher.add_set(sensor_set(stamp))
    assert matcher.add_proposal(80, "late") is None  # only the last `limit` sets are kept


def test_a_shield_that_holds_the_robot_still_while_proposals_ask_to_move_is_not_ok() -> None:
    status = ShieldStatus(stuck_after=3.0)
    proposal, zero = np.array([0.5, 0.0]), np.zeros(2)
    for now in np.arange(0.0, 3.0, 0.1):  # held still for 2.9 s: not yet stuck
        status.record_command(proposal, zero, zero - proposal, [], 0.001, now)
    assert status.summary([], enabled=True, active=True, now=2.95) == (OK, "editing")
    assert not status.became_stuck(2.95)
    status.record_command(proposal, zero, zero - proposal, [], 0.001, 3.2)
    level, message = status.summary([], enabled=True, active=True, now=3.2)
    assert level == WARN and message.startswith("stuck: the command has been held at zero")
    assert status.became_stuck(3.2) and not status.became_stuck(3.3)  # reported once
    # A zero proposal held at zero is the proposer's choice; a moving command ends the hold.
    status.record_command(zero, zero, zero, [], 0.001, 3.4)
    assert status.summary([], enabled=True, active=True, now=3.4) == (OK, "editing")
    status.record_command(proposal, zero, zero - proposal, [], 0.001, 3.5)
    status.record_command(proposal, np.array([0.0, 0.3]), zero, [], 0.001, 7.0)  # turns away
    assert status.summary([], enabled=True, active=True, now=7.0) == (OK, "editing")


def test_causes_name_the_resolved_proposal_topic_and_a_wrong_message_type() -> None:
    failsafe = FailSafe(sensor_timeout=0.25, proposal_timeout=0.25,
                        proposal_topic="/cmd_vel_smoothed")
    (missing,) = failsafe.evaluate(10.0, HEALTHY).causes
    assert missing.text == "no proposal yet on /cmd_vel_smoothed"
    failsafe.type_mismatches = ["/cmd_vel_smoothed is published as geometry_msgs/msg/Twist"]
    mismatch = next(c for c in failsafe.evaluate(10.1, HEALTHY).causes
                    if c.kind == "input_type_mismatch")
    assert mismatch.level == ERROR and "geometry_msgs/msg/Twist" in mismatch.text
    failsafe.last_proposal_time = 9.9
    failsafe.type_mismatches = []
    (stale,) = failsafe.evaluate(10.2, HEALTHY).causes
    assert stale.text == "proposal older than 0.25 s on /cmd_vel_smoothed"
