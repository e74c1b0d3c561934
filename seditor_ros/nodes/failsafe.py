"""The shields' fail-safe state machine and diagnostics contents, without rclpy.

`FailSafe` decides, from the inputs' health at a moment, whether the robot must stop and
why (a list of `Cause`s), and which causes are new since the last evaluation, so that the
node logs each kind once per episode of failure and says when editing resumes.
`ShieldStatus` counts what the shield did and turns it into the key/value pairs of its
/diagnostics status. The node (command_shield) only feeds them and publishes: unit tests
drive both without DDS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# diagnostic_msgs/DiagnosticStatus levels (single bytes), ordered by severity.
OK, WARN, ERROR, STALE = b"\x00", b"\x01", b"\x02", b"\x03"


@dataclass(frozen=True)
class Cause:
    """Why the shield is failing safe. `kind` is what is logged once per failure episode."""

    kind: str
    level: bytes
    text: str


@dataclass(frozen=True)
class SensorHealth:
    """What the sensor inputs look like at one moment (from the set assembler)."""

    missing: list[str]
    """Topics that never delivered a message."""
    stale: list[str]
    """Topics whose newest message is older than the sensor timeout."""
    last_set_time: float | None
    """Steady time of the last complete sensor set, None before the first."""
    by_stamp: bool
    """Sets are assembled by equal header stamps (sensor_sync: stamp)."""


@dataclass(frozen=True)
class Evaluation:
    causes: list[Cause]
    """Every current cause (empty: the shield may edit)."""
    new: list[Cause]
    """Causes of a kind that was not active at the previous evaluation: log these."""
    recovered: bool
    """All causes cleared since the previous evaluation."""
    changed: bool
    """The set of active kinds changed (publish diagnostics now)."""


class FailSafe:
    """Latched input faults and timeouts -> causes to stop the robot.

    Faults latch until the next valid input of the same kind clears them: an invalid sensor
    set until a valid set, an invalid proposal until a valid proposal, an inference error
    until an edit succeeds.
    """

    def __init__(self, sensor_timeout: float, proposal_timeout: float,
                 proposal_topic: str = "cmd_vel_proposal") -> None:
        self.sensor_timeout = sensor_timeout
        self.proposal_timeout = proposal_timeout
        self.proposal_topic = proposal_topic
        """The resolved (remapped) proposal topic, as causes name it."""
        self.type_mismatches: list[str] = []
        """Inputs whose publishers send another message type (the node asks the graph)."""
        self.starting = False
        """Start-up: causes are expected (inputs not yet there) and logged at INFO."""
        self.invalid_sensors: str | None = None
        self.invalid_proposal: str | None = None
        self.inference_error: str | None = None
        self.last_proposal_time: float | None = None
        self.unmatched_since: float | None = None
        """sync_proposals: arrival of the oldest proposal still waiting for the sensor set
        of its stamp (None: the latest proposal found its set)."""
        self.active_kinds: set[str] = set()
        self.causes: list[Cause] = []

    def causes_at(self, now: float, sensors: SensorHealth) -> list[Cause]:
        causes = []
        if sensors.missing:
            causes.append(
                Cause("sensor_missing", STALE, f"no message yet on {', '.join(sensors.missing)}")
            )
        if sensors.stale:
            causes.append(Cause(
                "sensor_stale", STALE,
                f"sensor input older than {self.sensor_timeout:g} s on "
                f"{', '.join(sensors.stale)}",
            ))
        no_recent_set = sensors.last_set_time is None or (
            now - sensors.last_set_time > self.sensor_timeout
        )
        if not (sensors.missing or sensors.stale) and no_recent_set:
            matching = " (one stamp on every topic)" if sensors.by_stamp else ""
            causes.append(Cause(
                "sensor_set_incomplete", STALE,
                f"no complete sensor set{matching} in {self.sensor_timeout:g} s",
            ))
        if self.invalid_sensors is not None:
            causes.append(
                Cause("sensor_invalid", ERROR, f"invalid sensor input: {self.invalid_sensors}")
            )
        if self.last_proposal_time is None:
            causes.append(
                Cause("proposal_missing", STALE, f"no proposal yet on {self.proposal_topic}")
            )
        elif now - self.last_proposal_time > self.proposal_timeout:
            causes.append(Cause(
                "proposal_stale", STALE,
                f"proposal older than {self.proposal_timeout:g} s on {self.proposal_topic}",
            ))
        if self.type_mismatches:
            causes.append(Cause(
                "input_type_mismatch", ERROR,
                f"wrong message type: {'; '.join(self.type_mismatches)}",
            ))
        if self.unmatched_since is not None and now - self.unmatched_since > self.proposal_timeout:
            causes.append(Cause(
                "proposal_unmatched", ERROR,
                f"no proposal matched a sensor set's stamp in {self.proposal_timeout:g} s "
                "(sync_proposals: do the proposer and the sensors share one clock?)",
            ))
        if self.invalid_proposal is not None:
            causes.append(
                Cause("proposal_invalid", ERROR, f"invalid proposal: {self.invalid_proposal}")
            )
        if self.inference_error is not None:
            causes.append(
                Cause("inference_error", ERROR, f"inference failed: {self.inference_error}")
            )
        return causes

    def proposal_silent(self, now: float) -> bool:
        """No proposal yet, or none within the timeout."""
        return self.last_proposal_time is None or (
            now - self.last_proposal_time > self.proposal_timeout
        )

    def evaluate(self, now: float, sensors: SensorHealth) -> Evaluation:
        """The current causes, and what changed since the previous evaluation."""
        causes = self.causes_at(now, sensors)
        kinds = {cause.kind for cause in causes}
        new = [cause for cause in causes if cause.kind not in self.active_kinds]
        evaluation = Evaluation(
            causes=causes,
            new=new,
            recovered=bool(self.active_kinds) and not kinds,
            changed=kinds != self.active_kinds,
        )
        self.active_kinds, self.causes = kinds, causes
        return evaluation


STOPPED = 0.01
"""Normalized command magnitude (each axis) at or below which the robot is held still."""
ASKS_TO_MOVE = 0.05
"""Normalized proposal magnitude (either axis) above which the proposer wants to move."""


@dataclass
class ShieldStatus:
    """What the shield did: counters and the latest edit, reported on /diagnostics."""

    stuck_after: float = 3.0
    """Seconds of commands held at zero while proposals ask to move before WARN (stuck)."""
    held_since: float | None = None
    """Steady time since which every command was zero while proposals asked to move."""
    stuck_reported: bool = False
    """The current hold has been reported (logged once per hold)."""
    edits: int = 0
    """Proposals turned into commands (edited, or passed through while disabled)."""
    failsafe_commands: int = 0
    """Zero-velocity commands published because of a cause."""
    stale_proposals_dropped: int = 0
    """Proposals that waited in the queue longer than proposal_timeout (not executed)."""
    commands_limited: int = 0
    """Commands the hard limits changed."""
    last_clipped: list[str] = field(default_factory=list)
    """The limits that clipped the latest command."""
    last_edit: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    """(proposal, executed action, the edit's own output) of the latest command."""
    latencies: list[float] = field(default_factory=list)
    """Seconds from each proposal's arrival to its command, since the last report."""

    def record_command(self, proposal: np.ndarray, action: np.ndarray, delta: np.ndarray,
                       clipped: list[str], latency: float, now: float) -> None:
        held = bool(np.all(np.abs(action) <= STOPPED) and np.any(np.abs(proposal) > ASKS_TO_MOVE))
        if not held:
            self.held_since, self.stuck_reported = None, False
        elif self.held_since is None:
            self.held_since = now
        self.edits += 1
        self.commands_limited += bool(clipped)
        self.last_clipped = clipped
        self.last_edit = (proposal, action, delta)
        self.latencies.append(latency)

    def stuck(self, now: float) -> bool:
        """The shield has held the robot still longer than `stuck_after` while the proposals
        ask to move (a stop zone it cannot leave, an editor that keeps braking)."""
        return self.held_since is not None and now - self.held_since > self.stuck_after

    def became_stuck(self, now: float) -> bool:
        """stuck, and not reported yet in this hold (report it once)."""
        if self.stuck(now) and not self.stuck_reported:
            self.stuck_reported = True
            return True
        return False

    def stuck_text(self, now: float) -> str:
        assert self.held_since is not None
        return (f"stuck: the command has been held at zero for {now - self.held_since:.1f} s "
                "while the proposals ask to move")

    def summary(self, causes: list[Cause], enabled: bool, active: bool, now: float) -> (
        tuple[bytes, str]
    ):
        """(level, message) of the status: the worst cause, or what the shield is doing."""
        if not active:
            return WARN, "inactive (lifecycle): proposals are ignored, no commands"
        if causes:
            level = max(cause.level for cause in causes)
            return level, "fail-safe (zero velocity): " + "; ".join(c.text for c in causes)
        if not enabled:
            return WARN, "editing disabled: pass-through"
        if self.stuck(now):
            return WARN, self.stuck_text(now)
        return OK, "editing"

    def values(self, enabled: bool, sensor_sync: str) -> list[tuple[str, str]]:
        """Key/value pairs of the status; the latencies restart with every report."""
        values = [
            ("enabled", str(enabled)),
            ("sensor_sync", sensor_sync),
            ("edits", str(self.edits)),
            ("failsafe_commands", str(self.failsafe_commands)),
            ("stale_proposals_dropped", str(self.stale_proposals_dropped)),
            ("limits_clipped", ", ".join(self.last_clipped) or "none"),
            ("commands_limited", str(self.commands_limited)),
        ]
        if self.last_edit is not None:
            proposal, action, delta = self.last_edit
            values += [
                ("proposal", _format(proposal)),
                ("edited_action", _format(action)),
                ("|delta_a|", f"{float(np.linalg.norm(delta)):.4f}"),
            ]
        if self.latencies:
            values += [
                ("latency_ms_mean", f"{1e3 * np.mean(self.latencies):.3f}"),
                ("latency_ms_max", f"{1e3 * np.max(self.latencies):.3f}"),
            ]
            self.latencies = []
        return values


def _format(action: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(value):+.4f}" for value in action) + "]"
