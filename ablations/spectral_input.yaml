# Does the spectrum help? The same HyKeyNet and recipe trained on what `model.input` lets the network see of the
# cube (models/spectral_input.py): the 16 bands, a pseudo-RGB image (CIE 1931 from the cube, sRGB), the band mean
# (a grey camera), 8 alternate bands; and the learned RGB baselines the paper compares with, trained here with
# the same losses on the pseudo-RGB: an ALIKE-style and a SuperPoint-style network (demo widths; no pretrained
# weights can be downloaded). Every cell is tested on the same pairs; paired differences against the 16 bands.
#   python -m hykey_lit.sweep run ablations/spectral_input.yaml --scale demo
#   python -m hykey_lit.sweep report ablations/spectral_input.yaml --scale demo
name: spectral_input
kind: ablation
base: paper
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/spectral_input.db
budget: {trials: 6}
replicates: 3
heartbeat: {interval: 30, grace: 120}
scales:
  demo:
    trainer.max_epochs: 6
    model.epi_warmup_epochs: 2
grid:
  - {name: hsi, label: 16 bands, set: {model.input: hsi}}
  - {name: rgb, label: pseudo-RGB, set: {model.input: rgb}}
  - {name: mean, label: band mean, set: {model.input: mean}}
  - {name: bands8, label: 8 alternate bands, set: {model.input: "bands=0,2,4,6,8,10,12,14"}}
  - name: alike-rgb
    label: ALIKE-style (RGB)
    set: {model.input: rgb, model.network: {class_path: hykey_lit.models.HSAlikeNet,
                                            init_args: {channels: [8, 16, 32, 32], dim: 32}}}
  - name: superpoint-rgb
    label: SuperPoint-style (RGB)
    set: {model.input: rgb, model.network: {class_path: hykey_lit.models.HSSPNNet,
                                            init_args: {channels: [16, 16, 32, 32], dim: 32}}}
report:
  layout: params              # no loss-term columns: every cell trains all five terms
  compare_to: hsi
  metrics:
    - {label: Rep AUC, key: test/planar/rep_auc, scale: 100}
    - {label: MS AUC, key: test/planar/ms_auc, scale: 100}
    - {label: MMA AUC, key: test/planar/mma_auc, scale: 100}
    - {label: mAA@10, key: test/pose/maa@10, scale: 100}
