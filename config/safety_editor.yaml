# safety_editor parameters (ros2 run seditor_ros safety_editor --ros-args --params-file ...).
# Set here for the simulated pipeline of launch/seditor.launch.py (utility_maker proposes
# TwistStamped in lockstep). As a drop-in filter behind Nav2, use proposal_stamped: false,
# sync_proposals: false (Nav2 sends Twist); stamped: true suits ros2_control's diff_drive.
safety_editor:
  ros__parameters:
    task: PointGoal1            # robot + lidar groups the sensor topics describe
    checkpoint: ""              # empty: <share>/seditor_ros/models/<task>.safetensors
    enabled: true               # edit at start-up (false: pass-through); see ~/enable
    sensor_timeout: 0.25        # s; older sensor input -> zero velocity
    proposal_timeout: 0.25      # s; older proposal -> zero velocity
    failsafe_rate: 20.0         # Hz of zero-velocity commands while failing safe
    diagnostics_rate: 2.0       # Hz of /diagnostics status with the latest edit
    stamped: true               # cmd_vel as TwistStamped
    proposal_stamped: true      # cmd_vel_proposal is TwistStamped
    sync_proposals: true        # edit a proposal with the sensor set of its stamp
    frame_id: base_link
