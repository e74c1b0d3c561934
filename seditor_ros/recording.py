"""Record ROS topics to MCAP as rosbag2 does, and read them back.

The files use the ROS 2 MCAP profile that `ros2 bag` (rosbag2_storage_mcap) and Foxglove
read: one `ros2msg` schema per message type (the type's .msg text followed by every type
it uses, in rosbag2's layout) and `cdr` messages. The recorder stores the bytes exactly
as they arrived over DDS (raw subscriptions), so replaying a file republishes the same
bytes and recording costs no serialization. The reader decodes with mcap_ros2, from the
schemas in the file alone, as any other MCAP tool would.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import re
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from seditor_ros import contract
from seditor_ros.nodes.conversions import sensor_topics

METADATA_NAME = "seditor_ros"
"""Name of the MCAP metadata record holding what the recording was made with."""

RECORDER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable, as every publisher of the shield loop is (a best-effort publisher, such as a
lidar driver, would go unheard); the deep queue keeps messages while the executor is busy
with the other nodes."""

_SEPARATOR = "=" * 80
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})


class RecordedMessage(NamedTuple):
    topic: str
    message: Any
    """Decoded by mcap_ros2 from the file's schema: the fields of the ROS message."""
    log_time_ns: int
    """When the recorder received it (system time, ns), as rosbag2 logs messages."""
    data: bytes
    """The CDR bytes as received: a Publisher republishes them as they are."""


def shield_topics(layout: contract.ObservationLayout) -> dict[str, type]:
    """What goes through a stamped shield loop: every sensor topic of the layout (the
    bridge's), the proposal, the command and /diagnostics."""
    topics = {topic.name: topic.message_type for topic in sensor_topics(layout)}
    topics.update({
        "cmd_vel_proposal": TwistStamped, "cmd_vel": TwistStamped, "/diagnostics": DiagnosticArray,
    })
    return topics


def run_metadata(
    checkpoint: Path, editor_parameters: Mapping[str, Any], **details: Any
) -> dict[str, str]:
    """The metadata record of a shield run: the checkpoint (name and SHA-256), the
    editor's parameters (JSON, to replay the run through a fresh editor) and `details`."""
    return {
        "checkpoint": checkpoint.name,
        "checkpoint_sha256": checkpoint_digest(checkpoint),
        "editor_parameters": json.dumps(dict(editor_parameters)),
        **{name: str(value) for name, value in details.items()},
    }


def checkpoint_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def message_definition(message_type: type) -> tuple[str, str]:
    """(schema name, ros2msg schema text) of a ROS message class, laid out as rosbag2 does:
    "sensor_msgs/msg/LaserScan" and its .msg text, then each type it uses (recursively)
    once, after a line of 80 '=' and "MSG: pkg/Type"."""
    package = message_type.__module__.split(".")[0]
    root = f"{package}/{message_type.__name__}"
    texts: dict[str, str] = {}
    queue = [root]
    while queue:
        name = queue.pop(0)
        if name not in texts:
            texts[name] = _msg_file(*name.split("/")).read_text().rstrip("\n")
            queue += _used_types(name.split("/")[0], texts[name])
    parts = [texts.pop(root)]
    parts += [f"{_SEPARATOR}\nMSG: {name}\n{text}" for name, text in texts.items()]
    return f"{package}/msg/{message_type.__name__}", "\n".join(parts) + "\n"


def _msg_file(package: str, name: str) -> Path:
    # The ament index's layout: <prefix>/share/<package>/msg/<Name>.msg. The ROS wheels
    # install their share/ into the virtual environment's prefix.
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        path = Path(prefix) / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no {package}/msg/{name}.msg under {[*prefixes, sys.prefix]}")


def _used_types(package: str, text: str) -> list[str]:
    """The non-primitive field types of a .msg text, as "pkg/Type"."""
    used = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        base = re.sub(r"\[.*\]$", "", line.split()[0]).split("<=")[0]
        if base in _PRIMITIVES:
            continue
        parts = base.split("/")
        used.append(f"{parts[0]}/{parts[-1]}" if len(parts) > 1 else f"{package}/{base}")
    return used


class McapRecorder(Node):
    """Subscribes to `topics` (name -> message class) and writes every message with its
    receive time to an MCAP file; the file is complete once the node is destroyed."""

    def __init__(
        self,
        path: Path,
        topics: Mapping[str, type],
        metadata: Mapping[str, str] | None = None,
        **node_kwargs: Any,
    ) -> None:
        super().__init__("mcap_recorder", **node_kwargs)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = path.open("wb")
        self._writer = Writer(self._stream)
        self._writer.start(profile="ros2", library="seditor_ros recording (mcap)")
        if metadata:
            self._writer.add_metadata(METADATA_NAME, dict(metadata))
        self.counts: dict[str, int] = {}
        """Messages written per (fully qualified) topic."""
        schemas: dict[str, int] = {}
        for topic, message_type in topics.items():
            name, text = message_definition(message_type)
            if name not in schemas:
                schemas[name] = self._writer.register_schema(
                    name, SchemaEncoding.ROS2, text.encode()
                )
            resolved = self.resolve_topic_name(topic)
            channel = self._writer.register_channel(resolved, MessageEncoding.CDR, schemas[name])
            self.counts[resolved] = 0
            self.create_subscription(
                message_type, topic, functools.partial(self._write, channel, resolved),
                RECORDER_QOS, raw=True,
            )

    def _write(self, channel: int, topic: str, data: bytes, info: dict) -> None:
        self._writer.add_message(
            channel, log_time=info["received_timestamp"], data=data,
            publish_time=info["source_timestamp"], sequence=self.counts[topic],
        )
        self.counts[topic] += 1

    def destroy_node(self) -> None:
        if not self._stream.closed:
            self._writer.finish()  # the summary and index that readers seek by
            self._stream.close()
        super().destroy_node()


def read_messages(path: Path) -> Iterator[RecordedMessage]:
    """The messages of an MCAP file in receive-time order."""
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            yield RecordedMessage(channel.topic, decoded, message.log_time, message.data)


def recorded_topics(path: Path) -> dict[str, type]:
    """Topic -> ROS message class of every channel in an MCAP file."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        raise ValueError(f"{path} has no summary: the recording was not finished")
    return {
        channel.topic: message_class(summary.schemas[channel.schema_id].name)
        for channel in summary.channels.values()
    }


def read_metadata(path: Path) -> dict[str, str]:
    """The recorder's metadata record of an MCAP file (empty if it has none)."""
    with path.open("rb") as stream:
        for record in make_reader(stream).iter_metadata():
            if record.name == METADATA_NAME:
                return dict(record.metadata)
    return {}


def message_class(schema_name: str) -> type:
    """The ROS message class of a schema name such as "sensor_msgs/msg/LaserScan"."""
    package, kind, name = schema_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)
