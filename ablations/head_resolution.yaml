# Where HyKey's points lose their precision (issue "points that stay put", docs/decisions.md): the demo recipe's
# network with the paper's head (its finest input the 1/2-resolution map after the first max-pool), with the
# coarse maps upsampled on their pixel centres instead of the paper's align-corners, and with the head that also
# sees the first stage before its pool, that head with three times the reprojection weight, and that head with
# the learned keypoint refinement (the default of configs/demo.yaml). Each cell is trained with
# `replicates` seeds and tested on the same pairs; the report gives paired differences against the paper's head
# over seeds and pairs, the localisation among them (Loc@3 px: lower is better).
#   HYKEY_SWEEP_THREADS=1 python -m hykey_lit.sweep run ablations/head_resolution.yaml --workers 2
#   python -m hykey_lit.sweep report ablations/head_resolution.yaml
#   python -m hykey_lit.sweep plan ablations/head_resolution.yaml --detect 0.05 --metric "Loc@3 px"
name: head_resolution
kind: ablation
base: demo
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/head_resolution.db
replicates: 3
heartbeat: {interval: 30, grace: 120}
grid:
  - name: paper-head
    label: paper head
    set: {model.network.init_args: {full_resolution: false, refine_radius: 0}}
  - name: pixel-centres
    label: pixel-centre upsampling
    set: {model.network.init_args: {full_resolution: false, upsample: pixel-centres, refine_radius: 0}}
  - {name: full-res-head, label: full-resolution head, set: {model.network.init_args.refine_radius: 0}}
  # does the reprojection term still limit the precision? (measured by hand, 3 seeds: 0.03 px; docs/expected_numbers.md)
  - name: full-res-rp3
    label: full-resolution head, 3x L_rp
    set: {model.weights: {rp: 3.0}, model.network.init_args.refine_radius: 0}
  # the refinement trains without touching the detector: full-res-head's detectors, refined (measured by hand with
  # evaluate --subpixel on the same checkpoints, 3 seeds: Loc@3 -0.05 px; docs/expected_numbers.md)
  - {name: full-res-refined, label: "full-resolution head, learned refinement"}
report:
  layout: params
  compare_to: paper-head
  metrics:
    - Rep AUC
    - MS AUC
    - MMA AUC
    - {label: MMA@1, key: test/planar/mma@1, scale: 100}
    - {label: MHA@1, key: test/planar/mha@1, scale: 100}
    - mAA@10
    - Loc@3 px
