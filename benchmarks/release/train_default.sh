#!/usr/bin/env bash
# The shipped default, from nothing, on this kind of machine (2 CPU cores: about 3 hours in all):
#
#   bash benchmarks/release/train_default.sh WORK [JOBS]
#
# 1. the policy's training set, `grmg data generate --recipe policy --seed 1000` (the same episodes
#    as the shipped default's), and 40 fresh episodes of the held-out variant D whose goal frames the
#    model card scores,
# 2. the `cpu` policy with a keypose input and a locator (its preset steps and batch), the
#    backbone-feature cache filled by JOBS processes first (default: one per core), then its
#    locator stage: a fresh locator (the `cells` head) alone, trained on that policy with the rest
#    frozen (grmg/policy/locator.py says why it cannot learn inside the first run),
# 3. the export into grmg/pretrained/default with its model card (benchmarks/release/ship_default.py),
# 4. the agent study on the exported policy and the shipped goal generator
#    (benchmarks/studies/agent_tasks.py: single tasks on A and D, chains on D, next to the replay,
#    random and expert rows), whose table then goes into the model card.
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

POLICY=(--config cpu --set keypose_input=true --set w_keypose=0.1 --set locator_size=128)
resume() { [ -d "$1/checkpoints" ] && echo --resume; true; }
grmg train policy --data "$WORK/data" --out "$WORK/trunk" "${POLICY[@]}" --feature-jobs "$JOBS" --quiet $(resume "$WORK/trunk")
LOCATOR=(--set locator_head=cells)  # the stage's own locator: a mixture over the cells (grmg/policy/locator.py)
grmg train policy --data "$WORK/data" --out "$WORK/policy" "${POLICY[@]}" "${LOCATOR[@]}" --stage locator \
  --init "$WORK/trunk" --feature-jobs "$JOBS" --quiet $(resume "$WORK/policy")

CARD=(--data-command "grmg data generate --out DATA --recipe policy --seed 1000; grmg data generate --out D --variants D --episodes 40 --seed 777"
  --trunk-command "OMP_NUM_THREADS=1 grmg train policy --data DATA --out TRUNK ${POLICY[*]} --feature-jobs $JOBS"
  --policy-command "OMP_NUM_THREADS=1 grmg train policy --data DATA --out RUN ${POLICY[*]} ${LOCATOR[*]} --stage locator --init TRUNK")
python3 benchmarks/release/ship_default.py --policy "$WORK/policy" --trunk "$WORK/trunk" --data "$WORK/D" --split all \
  --chains 0 "${CARD[@]}"
python3 benchmarks/studies/agent_tasks.py --policy default --workers "$JOBS" --work "$WORK/agent_tasks"
python3 benchmarks/release/ship_default.py --card-only --study benchmarks/results/agent_tasks.json "${CARD[@]}"
