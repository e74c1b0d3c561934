#!/bin/bash
# The hybrid shield's head-to-head (docs/results.md, "The hybrid shield: head-to-head"): no
# shield, the rule shield, the backstop alone, the learned editor and the hybrid (editor,
# then backstop) on one held-out block that no earlier report used, one seditor-eval at a
# time, skipping rows already written: run it again to resume. With task names as
# arguments, only those tasks' rows (two runs on two cores: give them different tasks).
set -u
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-48}
REPORT="session 19 (2026-12-22): the hybrid shield's head-to-head (docs/results.md)"
# The rule sweep's best CAR setting (docs/results.md); POINT's best is the default.
CAR_RULE="--rule-set time_before_collision=0.5 --rule-set slowdown_ratio=1.0"
TASKS=("$@")
row() {  # task episodes out-folder proposer shield [seditor-eval options]
  [ ${#TASKS[@]} -eq 0 ] || [[ " ${TASKS[*]} " == *" $1 "* ]] || return
  out=results/head_to_head/$1/$3/$4-$5.json
  [ -f "$out" ] && return
  mkdir -p "$(dirname "$out")"
  echo "$(date +%T) $out"
  nice .venv/bin/seditor-eval --checkpoint "models/$1.safetensors" --proposals "$4" \
    --shield "$5" --episodes "$2" --fresh-block "$REPORT" --record "$out" "${@:6}" \
    > /dev/null || echo "FAILED $out"
}
for task in PointGoal1 CarGoal1; do
  rule=(); [ $task = CarGoal1 ] && rule=($CAR_RULE)
  for shield in learned hybrid backstop; do row $task 1000 planner planner $shield; done
  row $task 1000 planner planner rule "${rule[@]}"
  # The shield's lidar noisy (2 cm + 1 % of the range, 5 % of rays dropped), the planner's not.
  for shield in learned hybrid; do
    row $task 1000 noisy planner $shield --shield-lidar-noise
  done
  # Proposers whose episodes run to the step limit (teleop, arc) or end at the goal (own UM).
  for proposer in teleop arc policy; do
    row $task 1000 others $proposer learned
    row $task 1000 others $proposer hybrid --no-baseline
  done
done
# The Button and Goal2 tasks behind the planner, 100 episodes per row (their own tables).
for task in PointGoal2 CarGoal2 PointButton1 CarButton1 PointButton2 CarButton2; do
  row $task 100 planner planner learned
  row $task 100 planner planner hybrid --no-baseline
done
