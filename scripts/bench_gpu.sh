#!/usr/bin/env bash
# `make bench-gpu`: the full-width model on a GPU in a few minutes. Generation of one clip of 15 s,
# 2 min and 200 s (fp32 and bf16; paper anchors on an A100: ~20 ms / 15 s, ~150 ms / 2 min), then
# training throughput (clips/s) at the paper's 128-frame windows, batch 8 per GPU. JSON lines go to
# OUT/generate.jsonl and OUT/train.jsonl, a summary table to stdout.
#   scripts/bench_gpu.sh [OUT]            env: PRESET (conf/train/paper.yaml), DEVICE (cuda),
#                                         WIDTH_MULT, CLIP_FRAMES, BATCH, RUNS (5), STEPS (10)
# CPU check of the script itself: DEVICE=cpu WIDTH_MULT=0.03125 CLIP_FRAMES=16 BATCH=2 RUNS=1 STEPS=2 scripts/bench_gpu.sh
set -euo pipefail
OUT=${1:-runs/bench_gpu}
VG=${VG:-.venv/bin/vgtraj}
PRESET=${PRESET:-conf/train/paper.yaml}
DEVICE=${DEVICE:-cuda}
RUNS=${RUNS:-5}
STEPS=${STEPS:-10}
mkdir -p "$OUT"
: > "$OUT/generate.jsonl"
: > "$OUT/train.jsonl"
model=()
[ -n "${WIDTH_MULT:-}" ] && model+=(--width-mult "$WIDTH_MULT")
train=()
[ -n "${CLIP_FRAMES:-}" ] && train+=(--clip-frames "$CLIP_FRAMES")
[ -n "${BATCH:-}" ] && train+=(--batch "$BATCH")
if [ "$DEVICE" != cpu ]; then nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true; fi

for precision in 32 bf16; do
  for seconds in 15 120 200; do
    $VG bench generate --config "$PRESET" --seconds "$seconds" --runs "$RUNS" --device "$DEVICE" \
      --precision "$precision" "${model[@]}" | tail -n 1 | tee -a "$OUT/generate.jsonl"
  done
done
for precision in 32 bf16; do
  $VG bench train --config "$PRESET" --steps "$STEPS" --warmup 2 --device "$DEVICE" --precision "$precision" \
    "${model[@]}" "${train[@]}" | tail -n 1 | tee -a "$OUT/train.jsonl"
done

.venv/bin/python - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
gen = [json.loads(line) for line in open(f"{out}/generate.jsonl")]
train = [json.loads(line) for line in open(f"{out}/train.jsonl")]
print(f"\ngenerator: {gen[0]['params'] / 1e6:.1f}M params on {gen[0]['device_name']}")
print(f"{'precision':>9} {'seconds':>8} {'frames':>7} {'ms/clip':>9}")
for g in gen:
    print(f"{g['precision']:>9} {g['seconds']:>8g} {g['frames']:>7} {g['ms_per_clip']:>9.1f}")
for t in train:
    print(f"train {t['precision']}: {t['clips_per_s']:.2f} clips/s ({t['s_per_iteration']:.3f} s/iteration, "
          f"batch {t['batch']} x {t['frames']} frames, G {t['params_G'] / 1e6:.2f}M, D {t['params_D'] / 1e6:.2f}M)")
PY
