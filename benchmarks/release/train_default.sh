#!/usr/bin/env bash
# The shipped default, from nothing, on this kind of machine (2 CPU cores: about 5.5 hours in all):
#
#   bash benchmarks/release/train_default.sh WORK [JOBS]
#
# 1. the policy's training set, `grmg data generate --recipe policy --seed 1000` (the same episodes
#    as the shipped default's), and 40 fresh episodes of the held-out variant D whose goal frames the
#    model card scores,
# 2. the goal generator: the `cpu` configuration on 300 expert episodes (its preset steps), then two
#    runs of 2000 steps on the policy's training set (lr 2e-4, then 1e-4), with every sample at the
#    one timestep its one-step sampler evaluates and the static frame 3 steps back as a second input
#    (grmg/goalgen/config.py says why),
# 3. the `cpu` policy with a keypose input and a locator (its preset steps and batch), each step
#    trained with the keypose of the gripper phase it continues, as the agent holds it
#    (keypose_phase, grmg/policy/config.py says why), the
#    backbone-feature cache filled by JOBS processes first (default: one per core), then its
#    locator stage: a fresh locator (the `cells` head) alone, trained on that policy with the rest
#    frozen (grmg/policy/locator.py says why it cannot learn inside the first run),
# 4. the export into grmg/pretrained/default with its model card (benchmarks/release/ship_default.py),
# 5. the agent study on the exported policy and goal generator
#    (benchmarks/studies/agent_tasks.py: single tasks on A and D, chains on D, next to the replay,
#    random and expert rows and the same policy with oracle, copied and black goals), whose table
#    then goes into the model card.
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

resume() { [ -d "$1/checkpoints" ] && echo --resume; true; }
grmg data generate --out "$WORK/goalgen_data" --episodes 300 --seed 1000 --quiet
grmg train goalgen --data "$WORK/goalgen_data" --out "$WORK/goalgen_first" --config cpu --quiet $(resume "$WORK/goalgen_first")
GOALGEN=(--config cpu --steps 2000 --warmup-steps 50 --set sampler_timestep_share=1.0 --set past_offset=3)
grmg train goalgen --data "$WORK/data" --out "$WORK/goalgen_second" "${GOALGEN[@]}" --lr 2e-4 --init "$WORK/goalgen_first" \
  --quiet $(resume "$WORK/goalgen_second")
grmg train goalgen --data "$WORK/data" --out "$WORK/goalgen" "${GOALGEN[@]}" --lr 1e-4 --init "$WORK/goalgen_second" \
  --quiet $(resume "$WORK/goalgen")

POLICY=(--config cpu --set keypose_input=true --set w_keypose=0.1 --set locator_size=128 --set keypose_phase=continued)
grmg train policy --data "$WORK/data" --out "$WORK/trunk" "${POLICY[@]}" --feature-jobs "$JOBS" --quiet $(resume "$WORK/trunk")
LOCATOR=(--set locator_head=cells)  # the stage's own locator: a mixture over the cells (grmg/policy/locator.py)
grmg train policy --data "$WORK/data" --out "$WORK/policy" "${POLICY[@]}" "${LOCATOR[@]}" --stage locator \
  --init "$WORK/trunk" --feature-jobs "$JOBS" --quiet $(resume "$WORK/policy")

CARD=(--data-command "grmg data generate --out DATA --recipe policy --seed 1000; grmg data generate --out D --variants D --episodes 40 --seed 777"
  --trunk-command "OMP_NUM_THREADS=1 grmg train policy --data DATA --out TRUNK ${POLICY[*]} --feature-jobs $JOBS"
  --policy-command "OMP_NUM_THREADS=1 grmg train policy --data DATA --out RUN ${POLICY[*]} ${LOCATOR[*]} --stage locator --init TRUNK"
  --goalgen-command "OMP_NUM_THREADS=1 grmg train goalgen --data DATA --out RUN ${GOALGEN[*]} --lr 1e-4 --init SECOND, where SECOND = the same with --lr 2e-4 --init FIRST, FIRST = OMP_NUM_THREADS=1 grmg train goalgen --data G --out FIRST --config cpu and G = grmg data generate --out G --episodes 300 --seed 1000")
python3 benchmarks/release/ship_default.py --policy "$WORK/policy" --trunk "$WORK/trunk" --goalgen "$WORK/goalgen" \
  --data "$WORK/D" --split all --chains 0 "${CARD[@]}"
python3 benchmarks/studies/agent_tasks.py --policy default --workers "$JOBS" --work "$WORK/agent_tasks"
python3 benchmarks/release/ship_default.py --card-only --study benchmarks/results/agent_tasks.json "${CARD[@]}"
