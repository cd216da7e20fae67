#!/usr/bin/env bash
# `make demo`: the whole pipeline from nothing on CPU, ending with the path of report.html.
#   SUMO scenes (or REAL=DIR of ScenarioNet/WOMD scenes) -> rasterize -> train `demo` preset
#   -> generate -> extract -> eval -> report. Every stage writes under WORK and a rerun resumes.
set -euo pipefail
WORK=${1:-runs/demo}
REAL=${2:-}
VG=.venv/bin/vgtraj
export WANDB_MODE=${WANDB_MODE:-offline}
mkdir -p "$WORK"
started=$(date +%s)
step() { printf '\n==> [%4ds] %s\n' "$(( $(date +%s) - started ))" "$*"; }

if [ -n "$REAL" ]; then
  SCENES=$REAL
else
  SCENES=$WORK/scenes
  step "simulating SUMO scenes into $SCENES"
  if [ ! -f "$SCENES/dataset_summary.pkl" ]; then
    $VG sumo --out "$SCENES" --networks 4 --scenes-per-network 10 --seconds 15 --seed 0
  fi
fi
step "scenes"
$VG inspect "$SCENES" | tail -n 12

step "rasterizing into $WORK/shards (the cpu raster: the paper's window at 32x18)"
$VG rasterize "$SCENES" --out "$WORK/shards" --config cpu --workers 2
$VG info "$WORK/shards"
$VG preview "$WORK/shards" --out "$WORK/real_preview.gif" --clips 8 --scale 6

step "training the demo preset (a fixed 750 iterations; 6-16 minutes on 2 vCPUs, by host)"
CKPT=$WORK/train/checkpoints/last.ckpt
if [ ! -f "$WORK/train/DONE" ]; then
  resume=()
  [ -f "$CKPT" ] && resume=(--ckpt_path "$CKPT")
  $VG train --config demo --data.shards "$WORK/shards" \
    --trainer.default_root_dir "$WORK/train" "${resume[@]}"
  touch "$WORK/train/DONE"
fi

step "generating 64 clips of 15 s with G_ema (agents come and go by clip: 16 read them with a standard error of ~0.2)"
rm -rf "$WORK/generated"  # derived from the checkpoint and the seed: regenerate rather than mix runs
$VG generate --ckpt "$CKPT" --num 64 --seconds 15 --out "$WORK/generated" --seed 0
$VG preview "$WORK/generated" --out "$WORK/generated_preview.gif" --clips 8 --scale 6

step "extracting trajectories from real and generated clips"
$VG extract "$WORK/shards" --out "$WORK/tracks/real"
$VG extract "$WORK/generated" --out "$WORK/tracks/generated"

step "evaluating generated against real"
$VG eval --real "$WORK/shards" --generated "$WORK/generated" --out "$WORK/eval"

step "done"
echo "Report: $(cd "$WORK/eval" && pwd)/report.html"
