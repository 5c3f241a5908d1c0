#!/usr/bin/env bash
# Train SAC experts in resumable chunks: each invocation of train_mujoco_expert.py runs CHUNK env steps and
# exits after checkpointing; a killed chunk resumes from the last checkpoint when this loop is started again.
# Usage: scripts/train_experts_in_chunks.sh TASK [TOTAL_STEPS] [CHUNK]
set -euo pipefail
task=$1; total=${2:-1000000}; chunk=${3:-50000}
mkdir -p checkpoints
while true; do
  out=$(OMP_NUM_THREADS=1 python scripts/train_mujoco_expert.py --task "$task" --total-steps "$total" \
        --stop-after "$chunk" 2>>"checkpoints/sac_${task}.stderr" | tee -a "checkpoints/sac_${task}.log")
  if grep -q "already trained" <<<"$out"; then break; fi
done
