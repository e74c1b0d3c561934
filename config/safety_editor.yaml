# safety_editor parameters (ros2 run seditor_ros safety_editor --ros-args --params-file ...).
# Set here for the simulated lockstep pipeline of launch/seditor.launch.py (utility_maker
# proposes TwistStamped stamped with its sensor set). As a drop-in filter behind Nav2 on a
# real robot, use sensor_sync: latest, proposal_stamped: false, sync_proposals: false (Nav2
# sends Twist); stamped: true suits ros2_control's diff_drive_controller.
safety_editor:
  ros__parameters:
    task: PointGoal1            # robot + lidar groups the sensor topics describe
    checkpoint: ""              # empty: <share>/seditor_ros/models/<task>.safetensors
    enabled: true               # edit at start-up (false: pass-through); see ~/enable
    # stamp: one frame per set of messages with one header stamp, as sim_bridge publishes
    # them (deterministic lockstep, equal to training step for step). The node's default is
    # latest: real drivers stamp each sensor on its own clock and rate, so stamps never
    # match; a timer at control_rate builds a frame from the newest message of each topic.
    sensor_sync: stamp
    control_rate: 0.0           # latest: Hz of frames; 0: the rate the policy was trained at
    sensor_timeout: 0.25        # s; older sensor input -> zero velocity
    proposal_timeout: 0.25      # s; older proposal -> zero velocity
    failsafe_rate: 20.0         # Hz of zero-velocity commands while failing safe
    diagnostics_rate: 2.0       # Hz of /diagnostics status with the latest edit
    stamped: true               # cmd_vel as TwistStamped
    proposal_stamped: true      # cmd_vel_proposal is TwistStamped
    sync_proposals: true        # edit a proposal with the sensor set of its stamp (stamp only)
    frame_id: base_link
