# paper_multinode: 2 nodes x 4 GPUs, DDP, bf16-mixed, total batch 8 (1 per GPU), 100k iterations.
# Lightning reads the cluster environment, so the same command runs under either launcher:
#   SLURM:    #SBATCH --nodes=2 --ntasks-per-node=4 --gpus-per-node=4
#             srun .venv/bin/vgtraj train --config conf/train/paper_multinode.yaml --data.shards /data/shards
#   torchrun: on every node (NODE_RANK 0 and 1):
#             torchrun --nnodes 2 --nproc-per-node 4 --node-rank $NODE_RANK --master-addr HOST0 \
#               --master-port 29500 -m vgtraj.cli train --config conf/train/paper_multinode.yaml --data.shards ...
# Keep trainer.num_nodes x trainer.devices equal to the launcher's world size. Shards must number
# >= 8 ranks x data.num_workers; default_root_dir must be on a shared filesystem (rank 0 writes).
seed_everything: 0
trainer:
  accelerator: gpu
  num_nodes: 2
  devices: 4
  strategy: ddp_find_unused_parameters_true
  precision: bf16-mixed
  max_steps: 100000
  log_every_n_steps: 50
  default_root_dir: runs/paper_multinode
model:
  width_mult: 1.0
  gen_frames: 160
  ema_half_life_kimg: 37.0
  ema_rampup_kimg: 200.0
data:
  clip_frames: 128
  batch_size: 1
  num_workers: 4
  shuffle_buffer: 256
run:
  checkpoint_every: 5000
samples:
  every: 1000
fvd:
  every: 5000
  num_clips: 256
# learning curves without I3D weights: tracks from 80 G_ema clips of 15 s vs the real ones (the paper's
# 80-vs-120 protocol), the nine JSDs and the structural read to W&B and metrics.csv, report.html redrawn
scene_eval:
  every: 5000
  num_clips: 80
  seconds: 15.0
