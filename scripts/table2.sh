#!/usr/bin/env bash
# Regenerates the paper's validation table (Table I) from scratch: batch SIL data -> dataset ->
# every network trained -> every method evaluated on the held-out test split.
#   scripts/table2.sh [OUT_DIR]          (default data/table2; `make table2`)
# With SHIP=1 the trained networks and fitted baselines are copied into
# src/intersection_manager/models/figure8/ (the figure-eight models, kept for the paper's tables;
# the shipped defaults are the detection benchmark's, scripts/benchmark.sh) and the table into results/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-$ROOT/data/table2}"
HOURS="${HOURS:-5}"
SEED="${SEED:-1}"
EPOCHS="${EPOCHS:-}"
mkdir -p "$OUT"
cd "$ROOT"
start=$(date +%s)
if [ -f "$OUT/bags/generate_manifest.json" ] && [ "${REGEN:-0}" != 1 ]; then
  echo "table2: reusing the bags in $OUT/bags (REGEN=1 to generate them again)"
else
  minicity generate --hours "$HOURS" --run-minutes 2 --seed "$SEED" --out "$OUT/bags" --no-progress
fi
minicity dataset "$OUT"/bags/*.bag --out "$OUT/dataset"
for model in lstm gru cfc mlp speed-mlp fft-mlp; do
  minicity train --model "$model" --data "$OUT/dataset" --out "$OUT/models" --no-progress ${EPOCHS:+--epochs "$EPOCHS"}
done
minicity evaluate --data "$OUT/dataset" --models "$OUT"/models/*.safetensors speed-threshold fft-threshold kalman \
  --save-baselines "$OUT/models" --json "$OUT/table2.json" --markdown "$OUT/table2.md" --plots "$OUT/plots"
echo "table2: $(( $(date +%s) - start )) s; results in $OUT"
if [ "${SHIP:-0}" = 1 ]; then
  mkdir -p src/intersection_manager/models/figure8 results
  cp "$OUT"/models/*.safetensors "$OUT"/models/*.json src/intersection_manager/models/figure8/ 2>/dev/null || true
  cp "$OUT"/models/*.train.yaml src/intersection_manager/models/figure8/
  cp "$OUT/table2.md" "$OUT/table2.json" results/
  cp "$OUT"/plots/*.png results/ 2>/dev/null || true
  echo "figure-eight models in src/intersection_manager/models/figure8/, table in results/"
fi
