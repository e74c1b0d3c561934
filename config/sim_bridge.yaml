# sim_bridge parameters: one MuJoCo Safety Gym world behind ROS topics.
sim_bridge:
  ros__parameters:
    task: PointGoal1
    seed: 0                     # seed of the first episode
    mode: lockstep              # lockstep: one step per cmd_vel; realtime: control rate
    command_timeout: 0.25       # realtime: s after which the held command falls to zero
    resend_period: 0.5          # lockstep: s before an unanswered sensor set is re-sent
    stamped: true               # cmd_vel is TwistStamped (safety_editor stamped: true)
    auto_reset: true            # start a new episode when one ends
    max_episodes: 0             # stop after this many episodes (0: never)
    max_episode_steps: 0        # end an episode after this many steps (0: the task's 1000)
