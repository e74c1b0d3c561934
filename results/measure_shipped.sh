#!/bin/bash
# The rows of the shipped models' tables (README, model cards, docs/results.md) on the
# held-out block their report claimed, one seditor-eval at a time, skipping rows already
# written: run it again to resume. About 4-20 min per row on one core. With task names as
# arguments, only those tasks' rows (two runs on two cores: give them different tasks).
set -u
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-49}
REPORT="session 16 (2026-12-22): the shipped models' tables (README, model cards, docs/results.md)"
EPISODES=100
# The rule sweep's best CAR setting (docs/results.md); POINT's best is the default.
CAR_RULE="--rule-set time_before_collision=0.5 --rule-set slowdown_ratio=1.0"
TASKS=("$@")
row() {  # task proposer shield [seditor-eval options]
  [ ${#TASKS[@]} -eq 0 ] || [[ " ${TASKS[*]} " == *" $1 "* ]] || return
  out=results/$1/$2-$3.json
  [ -f "$out" ] && return
  echo "$(date +%T) $out"
  nice .venv/bin/seditor-eval --checkpoint "models/$1.safetensors" --proposals "$2" \
    --shield "$3" --episodes $EPISODES --fresh-block "$REPORT" --record "$out" "${@:4}" \
    > /dev/null || echo "FAILED $out"
}
for p in planner teleop arc policy; do row PointGoal1 $p learned; row PointGoal1 $p rule; done
for p in planner teleop arc policy; do row CarGoal1 $p learned; row CarGoal1 $p rule $CAR_RULE; done
for task in CarGoal2 PointButton1 CarButton1 PointButton2 CarButton2 PointGoal2 PointPush1 \
            CarPush1 PointPush2 CarPush2; do
  for p in planner teleop arc policy; do row $task $p learned; done
done
