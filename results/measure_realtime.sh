#!/bin/bash
# The realtime figure (docs/results.md): PointGoal1's and CarGoal1's editors behind the planner,
# 200 episodes each on the shipped models' block, in process (seditor-eval) and through the
# realtime ROS pipeline (bench/realtime_pipeline.py) on the same layouts. Run it with nothing
# else on the machine (about 35 min); rows already written are kept.
set -u
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-53}
REPORT="session 16 (2026-12-22): the shipped models' tables (README, model cards, docs/results.md)"
mkdir -p results/realtime
for task in PointGoal1 CarGoal1; do
  out=results/realtime/$task-planner-learned.json
  [ -f "$out" ] || { echo "$(date +%T) $out"; .venv/bin/seditor-eval --checkpoint models/$task.safetensors --proposals planner --shield learned --episodes 200 --fresh-block "$REPORT" --record "$out" > /dev/null; }
done
for task in PointGoal1 CarGoal1; do
  [ -f "results/realtime/$task-planner-learned-realtime.json" ] ||
    .venv/bin/python bench/realtime_pipeline.py "results/realtime/$task-planner-learned.json"
done
echo "$(date +%T) done"
