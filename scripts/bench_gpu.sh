#!/usr/bin/env bash
# `make bench-gpu`: the full-width model on a GPU in about 14 minutes. Generation of one clip of 15 s,
# 2 min and 200 s (fp32 and bf16; paper anchors on an A100: ~20 ms / 15 s, ~150 ms / 2 min), then
# training throughput (clips/s) at the paper's 128-frame windows, batch 8 per GPU, then two learning
# runs through `vgtraj bench learn`: the probe preset (toy traffic at 32x18) and LEARN_MINUTES (8) of
# the paper preset itself on toy traffic at 96x54 (iterations/s, structural read, sample GIFs under
# OUT/learn_*/train/samples). JSON lines go to OUT/generate.jsonl, OUT/train.jsonl, OUT/learn.jsonl.
#   scripts/bench_gpu.sh [OUT]            env: PRESET (conf/train/paper.yaml), DEVICE (cuda),
#                                         WIDTH_MULT, CLIP_FRAMES, BATCH, RUNS (5), STEPS (10),
#                                         LEARN_MINUTES (8; 0 skips both learning runs)
# CPU check of the script itself (8 min): DEVICE=cpu WIDTH_MULT=0.03125 CLIP_FRAMES=16 BATCH=2 RUNS=1 STEPS=2 \
#   LEARN_MINUTES=1 scripts/bench_gpu.sh   (WIDTH_MULT reaches the paper learning run too: at full width it
#   needs more than 24 GiB of host memory)
set -euo pipefail
OUT=${1:-runs/bench_gpu}
VG=${VG:-.venv/bin/vgtraj}
PRESET=${PRESET:-conf/train/paper.yaml}
DEVICE=${DEVICE:-cuda}
RUNS=${RUNS:-5}
STEPS=${STEPS:-10}
LEARN_MINUTES=${LEARN_MINUTES:-8}
mkdir -p "$OUT"
: > "$OUT/generate.jsonl"
: > "$OUT/train.jsonl"
: > "$OUT/learn.jsonl"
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

# One learning run: its output to OUT/NAME.out and .log (stderr), its JSON line (stdout's last) to
# learn.jsonl; a run that ends without one (killed, out of memory) is reported and the script goes on.
learn() {
  local name=$1 rc=0 last
  shift
  $VG bench learn --out "$OUT/$name" "$@" > "$OUT/$name.out" 2> "$OUT/$name.log" || rc=$?
  last=$(tail -n 1 "$OUT/$name.out")
  if .venv/bin/python -c 'import json, sys; json.loads(sys.argv[1])' "$last" 2>/dev/null; then
    echo "$last" | tee -a "$OUT/learn.jsonl"
  else
    echo "learn $name: no result (exit status $rc; 137 is a kill, often out of memory); the end of $OUT/$name.log:" >&2
    tail -c 600 "$OUT/$name.log" | tr '\r' '\n' | tail -n 5 >&2
  fi
}
if [ "$LEARN_MINUTES" != 0 ]; then
  accel=(--trainer.accelerator "$([ "$DEVICE" = cpu ] && echo cpu || echo gpu)" --run.wandb false)
  learn learn_probe --config probe --minutes 4 "${accel[@]}"
  width=()
  [ -n "${WIDTH_MULT:-}" ] && width+=(--model.width_mult "$WIDTH_MULT")
  learn learn_paper --config "$PRESET" --raster paper --clips 256 --samples 16 --minutes "$LEARN_MINUTES" \
    --trainer.max_steps 100000 "${accel[@]}" "${width[@]}"
fi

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
for r in (json.loads(line) for line in open(f"{out}/learn.jsonl")):
    g = r["generated"]
    print(f"learn {r['preset']}: {r['iterations']} iterations in {r['train_seconds']:.0f} s "
          f"({r['iterations'] / max(r['train_seconds'], 1e-9):.2f} it/s); ego {g['ego_present']:.2f}, "
          f"lanes {g['lane_share']:.3f}, agents/frame {g['agents_per_frame']:.2f}, learns traffic: {r['learns_traffic']}")
PY
