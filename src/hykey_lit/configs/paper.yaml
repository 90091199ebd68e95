# The paper's recipe (the paper; docs/decisions.md): HyKeyNet 16-32/64/128-128, batch 6 half in-vivo half robotic,
# 10,000 frames per epoch, 20 epochs, 400 detected + 400 random keypoints, 272x512 cubes, epipolar term on
# after 5 epochs with lambda 0.25. For a GPU:
#   python -m hykey_lit.fit --config paper --data.robotic_root /data/robotic --data.invivo_root /data/invivo
seed_everything: 42
run_name: paper
profile: gpu   # bf16-mixed, cudnn.benchmark, float32 matmul precision 'high' (see fit.PROFILES)
trainer:
  accelerator: auto
  devices: auto
  max_epochs: 20
  gradient_clip_val: 1.0
  val_check_interval: 0.5
  log_every_n_steps: 50
  use_distributed_sampler: false
model:
  network:
    class_path: hykey_lit.HyKeyNet
  weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.25}
  epi_warmup_epochs: 5
  top_k: 400
  eval_top_k: 1024
  lr: 0.0003
  weight_decay: 0.0001
  warmup_steps: 500
  image_log_every_n_steps: 500
data:
  robotic_root: null
  invivo_root: null
  batch_size: 6
  invivo_fraction: 0.5
  frames_per_epoch: 10000
  val_frames: 2000
  partner_stride: 20
  partner_max_offset: 100
  eval_partner_offset: 25
  num_workers: 8
