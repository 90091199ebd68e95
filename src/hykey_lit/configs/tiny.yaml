# Seconds-long runs on the `tiny` synthetic preset: tests and smoke checks.
seed_everything: 0
run_name: tiny
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 1
  precision: 32-true
  gradient_clip_val: 1.0
  log_every_n_steps: 1
  num_sanity_val_steps: 0
  enable_progress_bar: false
  use_distributed_sampler: false
model:
  network:
    class_path: hykey_lit.HyKeyNet
    init_args:
      channels: [4, 8, 8]
      dim: 8
  epi_warmup_epochs: 0
  top_k: 32
  eval_top_k: 64
  warmup_steps: 5
data:
  synthetic: tiny
  batch_size: 4
  frames_per_epoch: 8
  val_frames: 4
  test_frames: 4
  partner_stride: 2
  partner_max_offset: 6
  eval_partner_offset: 3
  num_workers: 0
