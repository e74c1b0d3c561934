# The backstop's defaults (seditor_ros.rule_shield.backstop), once: shared settings at the
# top, a robot's own under its name (a robot without a section takes the shared ones).
# Tuned on screening seeds only (margins and horizon); how: docs/training.md, "The backstop".
time_before_collision: 1.0
simulation_time_step: 0.05
speed_step: 0.1
footprint_padding: 0.03
hazard_margin: 0.05
lateral_slip_time: 0.0
max_linear_acceleration: null  # a robot profile's own
point:
  # Chosen by seditor-backstop-sweep (results/backstop_sweep/PointGoal1-planner.json).
  hazard_margin: 0.1
  time_before_collision: 0.5
  # Measured in the world (seditor-eval's POINT): braking from 1 m/s takes 0.1 s (its
  # 0.05 N thrust on 5.2 g); sideways it keeps its velocity but for joint damping
  # (mass / damping = 0.52 s), so turning at speed makes it slide.
  max_linear_acceleration: 10.0
  lateral_slip_time: 0.52
car:
  # The shared margin and horizon: chosen for it by seditor-backstop-sweep
  # (results/backstop_sweep/CarGoal1-planner.json).
  # Braking from 0.6 m/s takes about 0.16 s; its wheels do not slide sideways.
  max_linear_acceleration: 3.5
