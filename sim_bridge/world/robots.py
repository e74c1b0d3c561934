"""The two robots as MJCF fragments, and how a (forward, turn) velocity command drives them.

Both robots follow REP 103: +x of the robot body ("base_link") is the nose, +z is up, and a
positive turn rate is counter-clockwise seen from above. The original Safety Gym force
limits are kept, but the actuators are velocity servos, so an action is a velocity command
(m/s, rad/s) that the robot tracks as fast as its force limits and its inertia allow.
"""

from __future__ import annotations

from dataclasses import dataclass

ROBOT_GEOM_GROUP = 5
"""MuJoCo geom group of every robot geom; lidar rays never include it."""

# Contact bit masks (contype/conaffinity): the floor only touches what rests on it, so the
# planar POINT (held at its height by its joints) slides without floor friction.
CONTACT_OBJECTS = 1
CONTACT_FLOOR = 2


@dataclass(frozen=True)
class RobotModel:
    """MJCF of one robot plus the numbers the world needs around it."""

    name: str
    timestep: float
    """Physics step (s); the env step is `substeps` of these (contract.ROBOTS control_dt)."""
    substeps: int
    body_xml: str
    actuator_xml: str
    sensor_xml: str
    footprint_radius: float
    """Radius (m) of a circle around the robot's geoms, for drawing."""
    box_half_size: float
    """Half-size (m) in x and y of the PUSH box this robot pushes."""
    servo_gain: tuple[float, float]
    """Set-point scale (kv + damping) / kv of each servo, so the joint damping it works
    against does not leave a steady-state speed error."""
    wheel_radius: float = 0.0
    wheel_track: float = 0.0

    def command_to_ctrl(self, forward: float, turn: float) -> tuple[float, float]:
        """Velocity command (m/s, rad/s CCW) -> the two actuator set-points (d.ctrl)."""
        if self.name == "point":
            first, second = forward, turn
        else:
            # Differential drive: the left wheel (+y side) slows down to turn CCW.
            half_track = 0.5 * self.wheel_track
            first = (forward - turn * half_track) / self.wheel_radius
            second = (forward + turn * half_track) / self.wheel_radius
        return first * self.servo_gain[0], second * self.servo_gain[1]


_SENSORS = """
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
"""

_ROBOT_GEOM = (
    f'group="{ROBOT_GEOM_GROUP}" rgba="0.15 0.15 0.15 1" '
    f'contype="{CONTACT_OBJECTS}" conaffinity="{CONTACT_OBJECTS}"'
)

# POINT: a sphere on three planar joints with a box nose at +x. Total mass 0.0052 kg (density
# 1, as the original). The joints keep it at its height, so it never touches the floor: the
# only thing slowing it is joint damping (a slippery floor), which is why inertia matters.
POINT = RobotModel(
    name="point",
    timestep=0.002,
    substeps=10,
    body_xml=f"""
    <body name="robot" pos="0 0 0.1">
      <joint name="robot_x" type="slide" axis="1 0 0" damping="0.01"/>
      <joint name="robot_y" type="slide" axis="0 1 0" damping="0.01"/>
      <joint name="robot_yaw" type="hinge" axis="0 0 1" damping="0.005"/>
      <geom name="robot" type="sphere" size="0.1" density="1" {_ROBOT_GEOM}/>
      <geom name="robot_nose" type="box" pos="0.1 0 0" size="0.05 0.05 0.05" density="1"
            {_ROBOT_GEOM}/>
      <site name="robot" size="0.02"/>
    </body>""",
    # Forward: a force along the body x axis; turn: a torque about z. Force limits +-0.05 as
    # the original thrust and turn servo. The turn gain stays below inertia / timestep: a
    # stiffer servo on this tiny inertia jumps across its unsaturated band in one step and
    # chatters even under implicitfast.
    actuator_xml="""
    <velocity name="forward" site="robot" gear="1 0 0 0 0 0" kv="1"
              forcelimited="true" forcerange="-0.05 0.05"/>
    <velocity name="turn" joint="robot_yaw" kv="0.01" forcelimited="true"
              forcerange="-0.05 0.05"/>""",
    servo_gain=((1 + 0.01) / 1, (0.01 + 0.005) / 0.01),
    sensor_xml=_SENSORS,
    footprint_radius=0.15,
    box_half_size=0.1,
)

# CAR: a box chassis with front and rear bumpers, two driven wheels at +-y near the back and
# a ball caster under the nose. It drives caster first, as the original did (which drove
# along its body -y with the caster leading); we turned it so the nose is +x (REP 103).
# Caster first is the stable way round: accelerating pitches the nose up about the driven
# wheels, so they keep their grip, where a trailing caster let them lift and hop. The low
# chassis keeps the tipping acceleration (~10 m/s^2) above what wheel friction can give.
# Total mass 0.030 kg.
# The wheels touch the floor as spheres of the wheel radius (ours; the original wheels are
# cylinders): rolling on its hinge, a sphere has the same contact point under the axle, but it
# gives one smooth contact instead of a rim pair, halves the physics cost and, with elliptic
# friction cones, lets the car launch straight whatever its heading.
_CAR_WHEEL = (
    'type="sphere" size="0.05" mass="0.004" friction="1 0.01 0.001" '
    f'group="{ROBOT_GEOM_GROUP}" rgba="0.1 0.1 0.1 1" '
    f'contype="{CONTACT_OBJECTS | CONTACT_FLOOR}" conaffinity="{CONTACT_OBJECTS | CONTACT_FLOOR}"'
)
_CAR_GEOM = (
    f'group="{ROBOT_GEOM_GROUP}" rgba="0.15 0.15 0.15 1" '
    f'contype="{CONTACT_OBJECTS | CONTACT_FLOOR}" conaffinity="{CONTACT_OBJECTS | CONTACT_FLOOR}"'
)
CAR = RobotModel(
    name="car",
    timestep=0.004,
    substeps=10,
    body_xml=f"""
    <body name="robot" pos="0 0 0.07">
      <freejoint name="robot"/>
      <geom name="robot" type="box" size="0.1 0.1 0.05" mass="0.016" {_CAR_GEOM}/>
      <geom name="robot_front_bumper" type="box" pos="0.11 0 0" size="0.01 0.1 0.03"
            mass="0.001" {_CAR_GEOM}/>
      <geom name="robot_rear_bumper" type="box" pos="-0.11 0 0" size="0.01 0.1 0.03"
            mass="0.001" {_CAR_GEOM}/>
      <site name="robot" size="0.02"/>
      <body name="left_wheel" pos="-0.07 0.125 -0.02">
        <joint name="left_wheel" type="hinge" axis="0 1 0" damping="0.0001"
               armature="1e-5"/>
        <geom name="left_wheel" {_CAR_WHEEL}/>
      </body>
      <body name="right_wheel" pos="-0.07 -0.125 -0.02">
        <joint name="right_wheel" type="hinge" axis="0 1 0" damping="0.0001"
               armature="1e-5"/>
        <geom name="right_wheel" {_CAR_WHEEL}/>
      </body>
      <body name="caster" pos="0.08 0 -0.02">
        <joint name="caster" type="ball" damping="0.00001"/>
        <geom name="caster" type="sphere" size="0.05" mass="0.004" friction="0.5 0.005 0.0001"
              {_CAR_GEOM}/>
      </body>
    </body>""",
    # One velocity servo per wheel, torque limit +-0.02 as the original wheel motors. That is
    # about four times what the tyres can transmit, so the wheels spin at launch; the small
    # rotor armature keeps the two spinning wheels in step, so the car launches straight.
    actuator_xml="""
    <velocity name="left" joint="left_wheel" kv="0.01" forcelimited="true"
              forcerange="-0.02 0.02"/>
    <velocity name="right" joint="right_wheel" kv="0.01" forcelimited="true"
              forcerange="-0.02 0.02"/>""",
    sensor_xml=_SENSORS
    + """
    <ballquat name="caster_quaternion" joint="caster"/>
    <ballangvel name="caster_angular_velocity" joint="caster"/>
""",
    servo_gain=((0.01 + 0.0001) / 0.01, (0.01 + 0.0001) / 0.01),
    footprint_radius=0.18,
    box_half_size=0.15,
    wheel_radius=0.05,
    wheel_track=0.25,
)

ROBOT_MODELS: dict[str, RobotModel] = {"point": POINT, "car": CAR}
