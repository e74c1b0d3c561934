"""The wire: ROS messages <-> the contract's sensor readings and normalized actions.

One table of the sensor topics (`sensor_topics`: default name, message type, readings ->
message, message -> fields) serves both sides: the bridge packs, the nodes unpack. Every
number is copied, never recomputed, so float64 message fields stay float64 and LaserScan
ranges stay float32 until contract.frame_from_readings turns them into the observation,
exactly as the gym env does.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Quaternion, Twist, TwistStamped, Vector3
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, LaserScan, MagneticField

from seditor_ros import contract

SCAN_FRAME = "base_scan"
BASE_FRAME = "base_link"
ODOM_FRAME = "odom"
CASTER_FRAME = "caster"
UNKNOWN_COVARIANCE = [-1.0] + [0.0] * 8
"""REP 145: a first covariance element of -1 means the field carries no estimate."""


def stamp_to_ns(stamp: Time) -> int:
    """A header stamp as integer nanoseconds: the exact key sensor sets are matched by."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


# ---------------------------------------------------------------------------------------
# Readings -> messages (the bridge)


def _vector_message(values: np.ndarray) -> Vector3:
    x, y, z = (float(value) for value in values)
    return Vector3(x=x, y=y, z=z)


def scan_message(ranges: np.ndarray, stamp: Time, scan_time: float = 0.0) -> LaserScan:
    """64 rays counter-clockwise from +x, float32 metres, +inf where nothing is hit."""
    ranges = np.asarray(ranges, dtype=np.float32)
    increment = 2.0 * math.pi / ranges.shape[0]
    message = LaserScan(
        angle_min=0.0,
        angle_max=increment * (ranges.shape[0] - 1),
        angle_increment=increment,
        scan_time=scan_time,
        range_min=0.0,
        range_max=math.inf,
    )
    message.header.stamp, message.header.frame_id = stamp, SCAN_FRAME
    message.ranges = array.array("f", ranges.tobytes())  # bit-exact float32
    return message


def imu_message(readings: contract.SensorReadings, stamp: Time) -> Imu:
    message = Imu(
        linear_acceleration=_vector_message(readings.accelerometer),
        angular_velocity=_vector_message(readings.gyro),
        orientation_covariance=UNKNOWN_COVARIANCE,
    )
    message.header.stamp, message.header.frame_id = stamp, BASE_FRAME
    return message


def odom_message(
    readings: contract.SensorReadings, pose: tuple[float, float, float], stamp: Time
) -> Odometry:
    """Pose (x, y, yaw) in `odom`; twist = velocimeter (linear) and gyro in base_link."""
    x, y, yaw = pose
    message = Odometry(child_frame_id=BASE_FRAME)
    message.header.stamp, message.header.frame_id = stamp, ODOM_FRAME
    message.pose.pose.position = Point(x=float(x), y=float(y), z=0.0)
    message.pose.pose.orientation = yaw_quaternion(yaw)
    message.twist.twist.linear = _vector_message(readings.velocimeter)
    message.twist.twist.angular = _vector_message(readings.gyro)
    return message


def magnetic_field_message(readings: contract.SensorReadings, stamp: Time) -> MagneticField:
    message = MagneticField(magnetic_field=_vector_message(readings.magnetometer))
    message.header.stamp, message.header.frame_id = stamp, BASE_FRAME
    return message


def caster_imu_message(readings: contract.SensorReadings, stamp: Time) -> Imu:
    w, x, y, z = (float(value) for value in readings.caster_quaternion)
    message = Imu(
        orientation=Quaternion(x=x, y=y, z=z, w=w),
        angular_velocity=_vector_message(readings.caster_angular_velocity),
        linear_acceleration_covariance=UNKNOWN_COVARIANCE,
    )
    message.header.stamp, message.header.frame_id = stamp, CASTER_FRAME
    return message


def profile_scan_message(layout: contract.ProfileFrameLayout, ranges: np.ndarray,
                         stamp: Time) -> LaserScan:
    """A robot profile's scan as its driver publishes it (the profile's geometry and range
    limits; ranges bit-exact float32, +inf, -inf or 0.0 as the driver sends them)."""
    lidar = layout.profile.lidar
    message = LaserScan(
        angle_min=lidar.angle_min, angle_max=lidar.angle_max,
        angle_increment=lidar.angle_increment, scan_time=lidar.scan_period,
        range_min=lidar.range_min, range_max=lidar.range_max,
    )
    message.header.stamp, message.header.frame_id = stamp, SCAN_FRAME
    message.ranges = array.array("f", np.asarray(ranges, dtype=np.float32).tobytes())
    return message


def profile_odom_message(readings: contract.ProfileReadings, pose: tuple[float, float, float],
                         stamp: Time) -> Odometry:
    """Pose (x, y, yaw) in `odom`; the twist (forward, turn) in base_link."""
    x, y, yaw = pose
    message = Odometry(child_frame_id=BASE_FRAME)
    message.header.stamp, message.header.frame_id = stamp, ODOM_FRAME
    message.pose.pose.position = Point(x=float(x), y=float(y), z=0.0)
    message.pose.pose.orientation = yaw_quaternion(yaw)
    message.twist.twist.linear.x, message.twist.twist.angular.z = readings.twist
    return message


# ---------------------------------------------------------------------------------------
# Messages -> readings (the nodes)


def vector(message: Vector3) -> np.ndarray:
    return np.array([message.x, message.y, message.z], dtype=np.float64)


def quaternion_wxyz(message: Quaternion) -> np.ndarray:
    """geometry_msgs order is (x, y, z, w); the contract's is (w, x, y, z)."""
    return np.array([message.w, message.x, message.y, message.z], dtype=np.float64)


SCAN_ANGLE_TOLERANCE = 1e-4
"""rad: how far a scan's angle_min and angle_increment may be from the contract's."""


def scan_ranges(
    message: LaserScan, max_invalid_share: float = contract.MAX_INVALID_RAY_SHARE
) -> np.ndarray:
    """LaserScan.ranges as float32 metres, read as REP 117 (contract.ranges_from_scan).

    The contract's rays start at 0 rad (the robot's +x) and step 2π/64 counter-clockwise;
    a scan with another geometry would put every obstacle at a wrong bearing, so it is a
    ValueError (the node fails safe), not something to reinterpret. So is a scan with
    more than `max_invalid_share` invalid rays; fewer read as no return.
    """
    increment = 2.0 * np.pi / contract.RAYS_PER_GROUP
    if not (abs(message.angle_min) <= SCAN_ANGLE_TOLERANCE
            and abs(message.angle_increment - increment) <= SCAN_ANGLE_TOLERANCE):
        raise ValueError(
            f"scan geometry angle_min {message.angle_min:.6g} rad, angle_increment "
            f"{message.angle_increment:.6g} rad; the contract needs 0 and 2π/"
            f"{contract.RAYS_PER_GROUP} = {increment:.6g} (counter-clockwise from +x)"
        )
    ranges, invalid = contract.ranges_from_scan(
        np.asarray(message.ranges, dtype=np.float32), message.range_min, message.range_max
    )
    refuse_mostly_invalid(message, invalid, max_invalid_share)
    return ranges


def refuse_mostly_invalid(message: LaserScan, invalid: int, max_invalid_share: float) -> None:
    """A ValueError naming the count when more than `max_invalid_share` of the rays are
    invalid (fewer are read as no return: one bad ray never stops a robot)."""
    if invalid > max_invalid_share * len(message.ranges):
        raise ValueError(
            f"{invalid} of {len(message.ranges)} rays invalid (NaN or outside range_min "
            f"{message.range_min:g} .. range_max {message.range_max:g} m), more than "
            f"max_invalid_ray_share {max_invalid_share:g}"
        )


def profile_scan_sectors(layout: contract.ProfileFrameLayout, message: LaserScan,
                         max_invalid_share: float) -> np.ndarray:
    """A robot profile's LaserScan as its editor's sectors (contract.sectors_from_scan).

    The scan must have the profile's geometry (ray count, angle_min, angle_increment): on
    another, every sector would hold other bearings, so it is a ValueError naming both (the
    node fails safe). Its own range_min and range_max decide which readings are valid (REP
    117): a robot's driver says what its lidar can measure.
    """
    lidar = layout.profile.lidar
    rays = len(message.ranges)
    if not (rays == lidar.rays
            and abs(message.angle_min - lidar.angle_min) <= SCAN_ANGLE_TOLERANCE
            and abs(message.angle_increment - lidar.angle_increment) <= SCAN_ANGLE_TOLERANCE):
        raise ValueError(
            f"scan geometry {rays} rays from angle_min {message.angle_min:.6g} rad by "
            f"{message.angle_increment:.6g} rad; the {layout.robot} profile's lidar has "
            f"{lidar.rays} rays from {lidar.angle_min:.6g} rad by {lidar.angle_increment:.6g} "
            "rad (the checkpoint was trained on that scan)"
        )
    sectors, invalid = contract.sectors_from_scan(
        layout, np.asarray(message.ranges, dtype=np.float32), message.range_min,
        message.range_max)
    refuse_mostly_invalid(message, invalid, max_invalid_share)
    return sectors


# Each sensor topic contributes named fields to one SensorReadings; the assembler merges
# the fields of all topics that share a header stamp.
def imu_fields(message: Imu) -> dict[str, np.ndarray]:
    return {
        "accelerometer": vector(message.linear_acceleration),
        "gyro": vector(message.angular_velocity),
    }


def odom_fields(message: Odometry) -> dict[str, np.ndarray]:
    return {"velocimeter": vector(message.twist.twist.linear)}


def magnetic_field_fields(message: MagneticField) -> dict[str, np.ndarray]:
    return {"magnetometer": vector(message.magnetic_field)}


def caster_imu_fields(message: Imu) -> dict[str, np.ndarray]:
    return {
        "caster_quaternion": quaternion_wxyz(message.orientation),
        "caster_angular_velocity": vector(message.angular_velocity),
    }


def scan_fields(group: str, max_invalid_share: float) -> (
    Callable[[LaserScan], dict[str, np.ndarray]]
):
    return lambda message: {f"scan/{group}": scan_ranges(message, max_invalid_share)}


def profile_odom_fields(message: Odometry) -> dict[str, np.ndarray]:
    return {"twist": np.array([message.twist.twist.linear.x, message.twist.twist.angular.z])}


def readings_from_fields(groups: tuple[str, ...], fields: dict[str, np.ndarray]) -> (
    contract.SensorReadings
):
    """Merge the fields of all topics of one stamp (scans keyed `scan/<group>`)."""
    return contract.SensorReadings(
        accelerometer=fields["accelerometer"],
        velocimeter=fields["velocimeter"],
        gyro=fields["gyro"],
        magnetometer=fields["magnetometer"],
        ranges={group: fields[f"scan/{group}"] for group in groups},
        caster_quaternion=fields.get("caster_quaternion"),
        caster_angular_velocity=fields.get("caster_angular_velocity"),
    )


# ---------------------------------------------------------------------------------------
# The sensor topics


Pose = tuple[float, float, float]
"""(x, y, yaw) of the robot in `odom`."""


@dataclass(frozen=True)
class SensorTopic:
    name: str
    """Default (remappable) topic name."""
    message_type: type
    pack: Callable[[Any, Pose, Time, float], Any]
    """(readings, pose, stamp, scan period) -> message: what the bridge publishes (readings:
    contract.SensorReadings, or contract.ProfileReadings in a profile world)."""
    unpack: Callable[[Any], dict[str, np.ndarray]]
    """message -> the named fields it contributes to one SensorReadings: what nodes read."""


def _scan_topic(group: str, max_invalid_share: float) -> SensorTopic:
    return SensorTopic(
        f"scan/{group}", LaserScan,
        lambda readings, pose, stamp, period: scan_message(readings.ranges[group], stamp, period),
        scan_fields(group, max_invalid_share),
    )


def profile_sensor_topics(layout: contract.ProfileFrameLayout,
                          max_invalid_share: float) -> list[SensorTopic]:
    """A robot profile's inputs: one LaserScan on `scan` and the odometry on `odom`, the
    topics every Nav2 robot publishes."""
    return [
        SensorTopic("scan", LaserScan, lambda readings, pose, stamp, period: (
            profile_scan_message(layout, readings.scan, stamp)),
            lambda message: {"sectors": profile_scan_sectors(layout, message,
                                                             max_invalid_share)}),
        SensorTopic("odom", Odometry, lambda readings, pose, stamp, period: (
            profile_odom_message(readings, pose, stamp)), profile_odom_fields),
    ]


def sensor_topics(
    layout: contract.TaskLayout,
    max_invalid_share: float = contract.MAX_INVALID_RAY_SHARE,
) -> list[SensorTopic]:
    """The topics whose messages make one observation frame of `layout` (a scan with more
    than `max_invalid_share` invalid rays is refused when read)."""
    if isinstance(layout, contract.ProfileFrameLayout):
        return profile_sensor_topics(layout, max_invalid_share)
    topics = [_scan_topic(group, max_invalid_share) for group in layout.groups]
    topics += [
        SensorTopic("imu", Imu, lambda readings, pose, stamp, period: imu_message(
            readings, stamp), imu_fields),
        SensorTopic("odom", Odometry, lambda readings, pose, stamp, period: odom_message(
            readings, pose, stamp), odom_fields),
        SensorTopic("magnetic_field", MagneticField, lambda readings, pose, stamp, period: (
            magnetic_field_message(readings, stamp)), magnetic_field_fields),
    ]
    if "caster_rotation" in dict(layout.sensors):
        topics.append(SensorTopic("caster/imu", Imu, lambda readings, pose, stamp, period: (
            caster_imu_message(readings, stamp)), caster_imu_fields))
    return topics


def sensor_messages(
    layout: contract.TaskLayout,
    readings: contract.SensorReadings | contract.ProfileReadings,
    pose: Pose,
    stamp: Time,
) -> dict[str, Any]:
    """Topic (default name) -> message for one sensor set, every header with `stamp`."""
    period = layout.control_dt
    return {topic.name: topic.pack(readings, pose, stamp, period)
            for topic in sensor_topics(layout)}


def sensor_topic_types(layout: contract.TaskLayout) -> dict[str, type]:
    return {topic.name: topic.message_type for topic in sensor_topics(layout)}


# ---------------------------------------------------------------------------------------
# Velocity commands


def twist_from_action(robot: str | contract.TaskLayout, action: np.ndarray) -> Twist:
    forward, turn = contract.action_to_velocity(robot, action)
    return Twist(linear=Vector3(x=forward), angular=Vector3(z=turn))


def action_from_twist(robot: str | contract.TaskLayout, twist: Twist) -> np.ndarray:
    """Normalized float32 action; raises ValueError on a non-finite command."""
    return contract.velocity_to_action(robot, twist.linear.x, twist.angular.z)


def twist_of(message: Twist | TwistStamped) -> Twist:
    return message.twist if isinstance(message, TwistStamped) else message
