# The paper's two questions on the demo, with the searched recipe (configs/demo.yaml, from
# sweeps/demo_recipe.yaml): does the epipolar term help (HyKey against HyKey-noPE, the same recipe with the term
# never switched on), and does the spectrum help (the 16 bands against the pseudo-RGB image, and against the
# learned RGB baselines trained with the same losses on it; HS-ALIKE, the ALIKE-style network on the 16 bands,
# tells the spectrum's effect apart from the network's). Every cell is trained with `replicates` seeds and
# tested on the same pairs; the report gives paired differences against HyKey over seeds and pairs, and
# `sweep plan` the replicates a difference of a given size needs. The RGB networks have the widths of the demo's
# HyKeyNet (16/32/64, D 32), as configs/hs_alike.yaml and hsspn.yaml; those of ablations/spectral_input.yaml
# match the previous demo (8/16/32).
#   HYKEY_SWEEP_THREADS=1 python -m hykey_lit.sweep run ablations/demo_claims.yaml --workers 2
#   python -m hykey_lit.sweep report ablations/demo_claims.yaml
#   python -m hykey_lit.sweep plan ablations/demo_claims.yaml --detect 3 --metric mAA@10
name: demo_claims
kind: ablation
base: demo
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/demo_claims.db
replicates: 3
heartbeat: {interval: 30, grace: 120}
grid:
  - {name: hykey, label: HyKey}
  - {name: hykey-noPE, label: HyKey-noPE, set: {model.epi_warmup_epochs: null}}
  - {name: rgb, label: pseudo-RGB, set: {model.input: rgb}}
  - name: alike-rgb
    label: ALIKE-style (RGB)
    set: {model.input: rgb, model.network: {class_path: hykey_lit.models.HSAlikeNet,
                                            init_args: {channels: [16, 32, 64, 64], dim: 32}}}
  - name: hs-alike
    label: HS-ALIKE (16 bands)
    set: {model.network: {class_path: hykey_lit.models.HSAlikeNet, init_args: {channels: [16, 32, 64, 64], dim: 32}}}
  - name: superpoint-rgb
    label: SuperPoint-style (RGB)
    set: {model.input: rgb, model.network: {class_path: hykey_lit.models.HSSPNNet,
                                            init_args: {channels: [32, 32, 64, 64], dim: 32}}}
report:
  layout: params
  compare_to: hykey
  metrics: [Rep AUC, MS AUC, MMA AUC, MHA AUC, mAA@5, mAA@10, mAA@20]
