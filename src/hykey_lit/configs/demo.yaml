# The default of `python -m hykey_lit.fit`: the built-in synthetic demo data, a CPU-sized HyKeyNet, minutes on
# 2 CPU cores. The recipe is the best trial (trial 4 of 10, val/score 0.7058) of sweeps/demo_recipe.yaml, its
# values rounded to 3 digits (docs/expected_numbers.md, "The searched demo recipe"). The paper's recipe is
# paper.yaml.
seed_everything: 42
run_name: demo
trainer:
  accelerator: auto
  devices: 1
  max_epochs: 7
  precision: 32-true
  gradient_clip_val: 1.0
  log_every_n_steps: 5
  num_sanity_val_steps: 0
  use_distributed_sampler: false   # the DataModule shards its own samplers across ranks
model:
  network:
    class_path: hykey_lit.HyKeyNet
    init_args:
      channels: [16, 32, 64]
      dim: 32
      full_resolution: true   # the head also sees stage 1 before its pool (docs/decisions.md, "A full-resolution path")
      refine_radius: 2        # a learned keypoint refinement after DKD (docs/decisions.md, "refines its keypoints")
  weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 2.02, epi: 0.0895}
  epi_warmup_epochs: 5
  top_k: 300
  eval_top_k: 300
  lr: 0.00288
  warmup_steps: 40
  image_log_every_n_steps: 100
data:
  synthetic: demo
  batch_size: 6
  frames_per_epoch: 240
  val_frames: 48              # 48 planar + 48 posed pairs pick the best epoch (as in the search)
  test_frames: null           # all: 712 planar pairs, 636 with a real partner (docs/expected_numbers.md)
  partner_stride: 2
  partner_max_offset: 8
  eval_partner_offset: 6      # ~16 deg between real partners: where SIFT's pose is best on these cubes
  num_workers: 2
