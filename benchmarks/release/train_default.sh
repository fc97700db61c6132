#!/usr/bin/env bash
# The shipped default, from nothing, on this kind of machine (2 CPU cores: about 3 hours in all):
#
#   bash benchmarks/release/train_default.sh WORK [JOBS]
#
# 1. the policy's training set, `grmg data generate --recipe policy --seed 1000` (the same episodes
#    as the shipped default's), and 40 fresh episodes of the held-out variant D whose goal frames the
#    model card scores,
# 2. the `cpu` policy (its preset steps and batch), the backbone-feature cache filled by JOBS
#    processes first (default: one per core),
# 3. the agent study (benchmarks/studies/agent_tasks.py: single tasks on A and D, chains on D, next to
#    the replay, random and expert rows) on that policy and the shipped goal generator,
# 4. the export into grmg/pretrained/default with its model card (benchmarks/release/ship_default.py).
# Every step skips what WORK already holds (generation skips written episodes, the training resumes,
# the study reuses its reports), so an interrupted run continues where it stopped.
set -euo pipefail
WORK=${1:?usage: train_default.sh WORK [JOBS]}
JOBS=${2:-$(nproc)}
cd "$(dirname "$0")/../.."
export MUJOCO_GL=${MUJOCO_GL:-egl} OMP_NUM_THREADS=1 PYTHONUNBUFFERED=1
mkdir -p "$WORK"

grmg data generate --out "$WORK/data" --recipe policy --seed 1000 --quiet
grmg data generate --out "$WORK/D" --variants D --episodes 40 --seed 777 --quiet

RESUME=()
[ -d "$WORK/policy/checkpoints" ] && RESUME=(--resume)
grmg train policy --data "$WORK/data" --out "$WORK/policy" --config cpu --feature-jobs "$JOBS" --quiet "${RESUME[@]}"

python3 benchmarks/studies/agent_tasks.py --policy "$WORK/policy" --workers "$JOBS" --work "$WORK/agent_tasks"
python3 benchmarks/release/ship_default.py --policy "$WORK/policy" --data "$WORK/D" --split all --chains 0 \
  --study benchmarks/results/agent_tasks.json \
  --data-command "grmg data generate --out DATA --recipe policy --seed 1000; grmg data generate --out D --variants D --episodes 40 --seed 777" \
  --policy-command "OMP_NUM_THREADS=1 grmg train policy --data DATA --out RUN --config cpu --feature-jobs $JOBS"
