#!/usr/bin/env bash
# The detection benchmark of issue 16 from scratch: city traffic (the batch city's lights,
# reservations and missions) with failures that start mid-run, graded severities and motion-capture
# artefacts -> every network trained and every baseline fitted -> the benchmark table and plots.
#   scripts/benchmark.sh [OUT_DIR]          (default data/benchmark; `make detection-benchmark`)
# Sizes (environment): TRAIN_HOURS (car-hours, default 12), TEST_HOURS (12: 18 cars per failing
# profile), SELECTION_HOURS (6: the streaming detectors' calibration and selection data, drawn like the test data), CARS (per run, 8), RUN_MINUTES (5), SEED (16; the test data use SEED + 1), EPOCHS
# (default train.yaml's), RESTARTS (1), BOOTSTRAP (1000), CLOSED_LOOP_MINUTES (5; 0 = off) of
# CLOSED_LOOP_CARS (4) nominal cars in the batch city per method (false flags per nominal car-hour
# in closed loop). Training data: severities 0.3-1.0, the five paper modes; test data: severities
# 0.05-1.0 (below the training range too) and the unseen steering_bias variant.
# With SHIP=1 the trained networks and fitted baselines are copied into src/intersection_manager/models/
# (the shipped models; failure_detector.yaml deploys the val split's winner) and the tables and
# plots into results/benchmark/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-$ROOT/data/benchmark}"
TRAIN_HOURS="${TRAIN_HOURS:-12}"
TEST_HOURS="${TEST_HOURS:-12}"
SELECTION_HOURS="${SELECTION_HOURS:-6}"
CARS="${CARS:-8}"
RUN_MINUTES="${RUN_MINUTES:-5}"
SEED="${SEED:-16}"
EPOCHS="${EPOCHS:-}"
RESTARTS="${RESTARTS:-1}"
BOOTSTRAP="${BOOTSTRAP:-1000}"
CLOSED_LOOP_MINUTES="${CLOSED_LOOP_MINUTES:-5}"
CLOSED_LOOP_CARS="${CLOSED_LOOP_CARS:-4}"
TRAIN_SEVERITY="0.3 1.0"
TEST_SEVERITY="0.05 1.0"
# half of the cars nominal: city traffic is mostly nominal driving, and nominal is one class of five
TRAIN_MODES="nominal,nominal,nominal,nominal,periodic,lane_shift,speeding,manual"
TEST_MODES="nominal,nominal,nominal,periodic,lane_shift,speeding,manual,steering_bias"
CFG="$ROOT/src/minicity_experiments/config/benchmark"
mkdir -p "$OUT"
start=$(date +%s)
step() { echo "benchmark: $1 ($(( $(date +%s) - start )) s)"; }

step "generate the training data"
# shellcheck disable=SC2086
minicity generate --scenario city_traffic --map city --cars "$CARS" --hours "$TRAIN_HOURS" \
  --run-minutes "$RUN_MINUTES" --severity $TRAIN_SEVERITY --modes "$TRAIN_MODES" --seed "$SEED" \
  --out "$OUT/train_bags" --no-progress
step "generate the test data"
# shellcheck disable=SC2086
minicity generate --scenario city_traffic --map city --cars "$CARS" --hours "$TEST_HOURS" \
  --run-minutes "$RUN_MINUTES" --severity $TEST_SEVERITY --modes "$TEST_MODES" --seed "$(( SEED + 1 ))" \
  --out "$OUT/test_bags" --no-progress
step "generate the selection data (drawn like the test data, its own seed)"
# shellcheck disable=SC2086
minicity generate --scenario city_traffic --map city --cars "$CARS" --hours "$SELECTION_HOURS" \
  --run-minutes "$RUN_MINUTES" --severity $TEST_SEVERITY --modes "$TEST_MODES" --seed "$(( SEED + 2 ))" \
  --out "$OUT/selection_bags" --no-progress
step "datasets"
minicity dataset "$OUT"/train_bags/*.bag --out "$OUT/trainval" --config "$CFG/dataset_trainval.yaml" --force
minicity dataset "$OUT"/test_bags/*.bag --out "$OUT/test" --config "$CFG/dataset_test.yaml" --force
minicity dataset "$OUT"/selection_bags/*.bag --out "$OUT/selection" --config "$CFG/dataset_selection.yaml" --force
for model in stream-lstm stream-gru stream-cfc residual-cusum; do
  step "train $model (continuous tracks; its alarm calibrated on the selection data)"
  minicity train --model "$model" --data "$OUT/trainval" --calibration-data "$OUT/selection" --out "$OUT/models" \
    --no-progress ${EPOCHS:+--epochs "$EPOCHS"}
done
for model in lstm gru cfc mlp speed-mlp fft-mlp; do
  step "train $model"
  minicity train --model "$model" --data "$OUT/trainval" --out "$OUT/models" --restarts "$RESTARTS" \
    --no-progress ${EPOCHS:+--epochs "$EPOCHS"}
done
step "fit the threshold baselines on the val split and compare every method there"
# (--models-dir: a baseline kind resolves to its file there, or is fitted on the val split; never
# to the shipped figure-eight thresholds)
rm -f "$OUT"/models/{speed-threshold,fft-threshold,kalman}.json
minicity evaluate --data "$OUT/trainval" --split val --models "$OUT"/models/{lstm,gru,cfc,mlp,speed-mlp,fft-mlp}.safetensors \
  speed-threshold fft-threshold kalman --models-dir "$OUT/models" --save-baselines "$OUT/models" \
  --json "$OUT/val_table.json" --markdown "$OUT/val_table.md"
step "delay against false alarms on the selection data (the deployed detector is its winner), then on the test data"
minicity stream-eval --data "$OUT/selection" --split val --bags "$OUT/selection_bags" --models "$OUT"/models/stream-*.safetensors \
  "$OUT"/models/{residual-cusum,lstm,gru,cfc,mlp}.safetensors --bootstrap "$BOOTSTRAP" --out "$OUT/stream_selection" > /dev/null
minicity stream-eval --data "$OUT/test" --bags "$OUT/test_bags" --models "$OUT"/models/stream-*.safetensors \
  "$OUT"/models/{residual-cusum,lstm,gru,cfc,mlp}.safetensors "$OUT"/models/{speed-threshold,fft-threshold,kalman}.json \
  --bootstrap "$BOOTSTRAP" --out "$OUT/stream_test" > /dev/null
step "the benchmark table on the test data"
# shellcheck disable=SC2086
minicity benchmark-eval --data "$OUT/test" --bags "$OUT/test_bags" --models "$OUT"/models/{lstm,gru,cfc,mlp,speed-mlp,fft-mlp}.safetensors \
  "$OUT"/models/{speed-threshold,fft-threshold,kalman}.json --train-severity $TRAIN_SEVERITY --bootstrap "$BOOTSTRAP" \
  --closed-loop-minutes "$CLOSED_LOOP_MINUTES" --closed-loop-cars "$CLOSED_LOOP_CARS" \
  --json "$OUT/benchmark.json" --markdown "$OUT/benchmark.md" --plots "$OUT/plots"
step "done; results in $OUT"
if [ "${SHIP:-0}" = 1 ]; then
  mkdir -p "$ROOT/src/intersection_manager/models" "$ROOT/results/benchmark"
  cp "$OUT"/models/*.safetensors "$OUT"/models/*.json "$OUT"/models/*.train.yaml "$ROOT/src/intersection_manager/models/"
  cp "$OUT"/{benchmark,val_table}.{md,json} "$ROOT/results/benchmark/"
  for d in stream_selection stream_test; do
    for f in "$OUT/$d"/*; do cp "$f" "$ROOT/results/benchmark/${d}_$(basename "$f" | sed 's/^stream_eval//; s/^_//')"; done
  done
  cp "$OUT"/plots/*.png "$ROOT/results/benchmark/" 2>/dev/null || true
  echo "benchmark: shipped the models in src/intersection_manager/models/, the tables in results/benchmark/"
fi
