# safety_editor as the last stage of a TurtleBot3's Nav2 command chain (Nav2 Jazzy), in
# collision_monitor's place, on the robot's own scan and odometry:
#   controller_server -> cmd_vel_nav -> velocity_smoother -> cmd_vel_smoothed
#     -> safety_editor (cmd_vel_proposal) -> cmd_vel -> base
#
#   ros2 run seditor_ros safety_editor --ros-args --params-file config/params/nav2_turtlebot3.yaml -r cmd_vel_proposal:=cmd_vel_smoothed -p checkpoint:=runs/tb3/policy.safetensors
#
# The robot profile (config/robots/turtlebot3_burger.yaml) fixes the topics (scan, odom),
# the scan's geometry the checkpoint was trained on, and the speeds the commands mean.
# Without a robot, sim_bridge stands in for it in the profile's world (realtime: the
# scan at the lidar's 5 Hz) with the same file:
#   ros2 run seditor_ros sim_bridge --ros-args --params-file config/params/nav2_turtlebot3.yaml
#
# `<executable> --help` lists every parameter with its default and description.
/**:  # every node started with this file
  ros__parameters:
    robot_profile: turtlebot3_burger
    # Real drivers stamp each sensor on its own clock and rate: a frame of the newest
    # message of every topic at the profile's control rate (control_rate 0).
    sensor_sync: latest
    enable_stamped_cmd_vel: true    # Nav2 Jazzy's default: velocity_smoother sends TwistStamped
    sync_proposals: false       # Nav2's commands carry no sensor-set stamp
    sensor_timeout: 0.5         # s (2.5 scan periods at 5 Hz); older input -> zero velocity
    proposal_timeout: 0.25      # s; older (or queued longer) proposals -> zero velocity
    max_invalid_ray_share: 0.5  # a scan with more NaN / out-of-range rays stops the robot
    # Hard limits after the shield: the profile's speeds by default (0.22 m/s, 2.84 rad/s);
    # 0 reverse if the robot may not back up blind.
    # max_reverse_speed: 0.0
sim_bridge:
  ros__parameters:
    task: Clutter1-turtlebot3_burger
    mode: realtime              # the stand-in robot runs at its control rate
    stamped: true               # cmd_vel as TwistStamped, as the shield publishes it
