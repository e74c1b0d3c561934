# utility_maker parameters: the UM half of a checkpoint proposes on cmd_vel_proposal.
utility_maker:
  ros__parameters:
    task: PointGoal1
    checkpoint: ""              # empty: <share>/seditor_ros/models/<task>.safetensors
    stamped: true               # TwistStamped stamped with the sensor set (sync_proposals)
    frame_id: base_link
