# Clearpath Jackal (jackal_control control.yaml; jackal_navigation costmap params) with a
# typical front-mounted 270-degree planar scanner. See seditor_ros/profiles.py for what each
# field means.
name: jackal
description: Clearpath Jackal with a front 270-degree scanner (blind behind)
drive: differential          # skid-steer, four wheels
footprint:                   # 0.42 x 0.33 m, counter-clockwise from the front right corner
  polygon: [[0.21, -0.165], [0.21, 0.165], [-0.21, 0.165], [-0.21, -0.165]]
max_linear_speed: 2.0        # m/s
max_angular_speed: 4.0       # rad/s
max_linear_acceleration: 20.0  # m/s^2
max_angular_acceleration: 25.0 # rad/s^2
control_rate: 50.0           # Hz: jackal_control's controller rate
lidar:                       # a Hokuyo UST-10LX-class scanner
  rays: 541                  # 0.5 degrees apart
  angle_min: -2.356194       # -135 degrees
  angle_max: 2.356194        # +135 degrees: 90 degrees behind the robot unseen
  range_min: 0.05
  range_max: 20.0
  scan_rate: 25.0            # Hz
  noise_sigma: 0.015         # +-30 mm, taken as 2 sigma
  noise_proportional: 0.0
  dropout: 0.005             # chosen
  too_close: "-inf"          # REP 117
  mount: {x: 0.12, y: 0.0, yaw: 0.0}
