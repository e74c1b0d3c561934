# utility_maker parameters: the UM half of a checkpoint proposes on cmd_vel_proposal.
# Set for the simulated lockstep pipeline; on a real robot use sensor_sync: latest (the
# node's default, see config/safety_editor.yaml) and stamped: false.
utility_maker:
  ros__parameters:
    task: PointGoal1
    checkpoint: ""              # empty: <share>/seditor_ros/models/<task>.safetensors
    sensor_sync: stamp          # one proposal per sensor set of one stamp (lockstep)
    control_rate: 0.0           # latest: Hz of proposals; 0: the rate the policy was trained at
    sensor_timeout: 0.25        # latest: s; no proposal while a sensor topic is older
    stamped: true               # TwistStamped stamped with the sensor set (sync_proposals)
    frame_id: base_link
