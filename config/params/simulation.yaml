# The simulated pipeline, in lockstep: sim_bridge -> utility_maker (or goal_planner) ->
# safety_editor (or rule_shield) -> sim_bridge. One file for every node; swap a node for
# the other with the same file:
#
#   ros2 run seditor_ros sim_bridge --ros-args --params-file config/params/simulation.yaml
#   ros2 run seditor_ros utility_maker --ros-args --params-file config/params/simulation.yaml
#   ros2 run seditor_ros safety_editor --ros-args --params-file config/params/simulation.yaml
#
# `<executable> --help` lists every parameter with its default and description.
/**:  # every node of the pipeline
  ros__parameters:
    task: PointGoal1            # robot and lidar groups; the shields load models/<task>.safetensors
    # stamp: one frame per set of messages with one header stamp, as sim_bridge publishes
    # them (deterministic lockstep, step for step equal to training). A real robot's
    # drivers stamp each sensor on its own clock: use config/params/nav2.yaml there.
    sensor_sync: stamp
    stamped: true               # TwistStamped on cmd_vel and cmd_vel_proposal, stamped with
    proposal_stamped: true      #   the sensor set each proposal was computed from, so the
    sync_proposals: true        #   shield edits it with that same set (lockstep)
    sensor_timeout: 0.25        # s; older sensor input -> zero velocity
    proposal_timeout: 0.25      # s; older proposal -> zero velocity
sim_bridge:
  ros__parameters:
    seed: 0                     # seed of the first episode
    mode: lockstep              # lockstep: one step per cmd_vel; realtime: control rate
    auto_reset: true            # start a new episode when one ends
