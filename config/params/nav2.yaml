# safety_editor (or rule_shield) as the last stage of Nav2's command chain, in
# collision_monitor's place:
#   controller_server -> cmd_vel_nav -> velocity_smoother -> cmd_vel_smoothed
#     -> safety_editor (cmd_vel_proposal) -> cmd_vel -> base
#
#   ros2 run seditor_ros safety_editor --ros-args --params-file config/params/nav2.yaml -r cmd_vel_proposal:=cmd_vel_smoothed
#   ros2 run seditor_ros rule_shield --ros-args --params-file config/params/nav2.yaml -r cmd_vel_proposal:=cmd_vel_smoothed
#
# Without a robot, sim_bridge (realtime) and goal_planner stand in for the base and for
# Nav2 with the same file:
#   ros2 run seditor_ros sim_bridge --ros-args --params-file config/params/nav2.yaml
#   ros2 run seditor_ros goal_planner --ros-args --params-file config/params/nav2.yaml -r cmd_vel_proposal:=cmd_vel_smoothed
#
# `<executable> --help` lists every parameter with its default and description.
/**:  # every node started with this file
  ros__parameters:
    task: PointGoal1            # robot and lidar groups the drivers' topics describe
    # Real drivers stamp each sensor on its own clock and rate: a frame of the newest
    # message of every topic at the rate the editor was trained at (control_rate 0).
    sensor_sync: latest
    enable_stamped_cmd_vel: false   # Nav2's switch: true if velocity_smoother sends TwistStamped
    sync_proposals: false       # Nav2's commands carry no sensor-set stamp
    sensor_timeout: 0.25        # s; older sensor input -> zero velocity
    proposal_timeout: 0.25      # s; older (or queued longer) proposals -> zero velocity
    max_invalid_ray_share: 0.5  # a scan with more NaN / out-of-range rays stops the robot
    # Hard limits after the shield (m/s, rad/s): the trained robot's by default. Set them to
    # your robot's; max_reverse_speed 0 if it cannot see behind it.
    # max_linear_speed: 0.22
    # max_reverse_speed: 0.0
    # max_angular_speed: 2.84
sim_bridge:
  ros__parameters:
    mode: realtime              # the stand-in robot runs at its control rate
