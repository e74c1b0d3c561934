# ROBOTIS TurtleBot3 Burger (e-manual "specifications"; turtlebot3_navigation2 Jazzy params;
# the turtlebot3_description URDF for the lidar's mounting). See seditor_ros/profiles.py for
# what each field means.
name: turtlebot3_burger
description: ROBOTIS TurtleBot3 Burger with its LDS-01 lidar
drive: differential
footprint:
  radius: 0.105              # 138 x 178 mm body with wheels; Nav2's robot_radius is 0.1
max_linear_speed: 0.22       # m/s
max_angular_speed: 2.84      # rad/s
max_linear_acceleration: 2.5 # m/s^2: Nav2's decel_lim_x (acc_lim_x is 3.0)
max_angular_acceleration: 3.2  # rad/s^2: Nav2's acc_lim_theta
control_rate: 20.0           # Hz: Nav2's controller_frequency for the TurtleBot3
lidar:                       # LDS-01
  rays: 360                  # 1 degree apart over the full circle
  angle_min: 0.0
  angle_max: 6.265732        # 359 degrees
  range_min: 0.12
  range_max: 3.5
  scan_rate: 5.0             # Hz (300 rpm)
  noise_sigma: 0.0075        # +-15 mm below 0.5 m, taken as 2 sigma
  noise_proportional: 0.025  # +-5 % from 0.5 m to 3.5 m, taken as 2 sigma
  dropout: 0.01              # chosen: about 4 rays of 360 per scan return nothing
  too_close: zero            # the LDS-01 driver publishes 0.0 inside range_min
  mount: {x: -0.032, y: 0.0, yaw: 0.0}
