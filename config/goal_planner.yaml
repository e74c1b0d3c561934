# goal_planner parameters: the scripted goal-seeking planner (drives at the goal, ignores
# obstacles) proposes on cmd_vel_proposal: a drop-in for utility_maker, same parameters
# but the checkpoint. Set for the simulated lockstep pipeline; on a real robot use
# sensor_sync: latest (the node's default, see config/safety_editor.yaml), stamped: false.
goal_planner:
  ros__parameters:
    task: PointGoal1
    sensor_sync: stamp          # one proposal per sensor set of one stamp (lockstep)
    control_rate: 0.0           # latest: Hz of proposals; 0: the robot's trained rate
    sensor_timeout: 0.25        # latest: s; no proposal while a sensor topic is older
    stamped: true               # TwistStamped stamped with the sensor set (sync_proposals)
    frame_id: base_link
