# The paper's loss ablation (its Table 1; docs/reproduce_paper.md): ten rows of loss terms on/off, as named grid cells, each
# run with `replicates` seeds; the report gives every row's mean with a 95% interval over seeds and test pairs,
# and its paired difference against `compare_to` (docs/metrics.md).
#   python -m hykey_lit.sweep run ablations/loss_terms.yaml --scale demo     # CPU size: 30 trials, hours
#   python -m hykey_lit.sweep run ablations/loss_terms.yaml --scale demo --cells HyKey,HyKey-noPE,rel+desc,pk+rp+rel+desc
#   python -m hykey_lit.sweep report ablations/loss_terms.yaml --scale demo
# A term is "on" with its paper weight (pk 0.5, rp 1, rel 1, desc 5, epi 0.25) and off with weight 0.
name: loss_terms
kind: ablation                # the W&B job type of every trial
base: paper                   # the paper's recipe; --scale demo / tiny swap in the CPU-sized configs
metric: val/score             # Optuna's objective: the best validation score of the run
direction: maximize
storage: sqlite:///runs/sweeps/loss_terms.db
budget: {trials: 10}
replicates: 3                 # seeds per cell: replicate k of a cell is <cell>.r<k>, seed + 1000 k
heartbeat: {interval: 30, grace: 120}
scales:
  demo:                       # 10 trials x ~6 min on 2 CPU cores
    trainer.max_epochs: 6
    model.epi_warmup_epochs: 2
grid:
  - {name: rel+desc,         set: {model.weights: {pk: 0.0, rp: 0.0, rel: 1.0, desc: 5.0, epi: 0.0}}}
  - {name: pk+rel+desc,      set: {model.weights: {pk: 0.5, rp: 0.0, rel: 1.0, desc: 5.0, epi: 0.0}}}
  - {name: rp+rel+desc,      set: {model.weights: {pk: 0.0, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.0}}}
  - {name: rel+desc+epi,     set: {model.weights: {pk: 0.0, rp: 0.0, rel: 1.0, desc: 5.0, epi: 0.25}}}
  - {name: pk+rp+desc,       set: {model.weights: {pk: 0.5, rp: 1.0, rel: 0.0, desc: 5.0, epi: 0.0}}}
  - {name: pk+rp+rel+desc,   set: {model.weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.0}}}
  - {name: pk+rel+desc+epi,  set: {model.weights: {pk: 0.5, rp: 0.0, rel: 1.0, desc: 5.0, epi: 0.25}}}
  - {name: rp+rel+desc+epi,  set: {model.weights: {pk: 0.0, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.25}}}
  # HyKey-noPE has the same terms as the row above it in the paper's table: the epipolar term is never switched
  # on (schedule `null`). The paper's two rows differ as two training runs do; here it runs with its own seed, so
  # the pair of rows shows the run-to-run spread.
  - name: HyKey-noPE
    label: HyKey-noPE
    set: {model.weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.25}, model.epi_warmup_epochs: null,
          seed_everything: 7}
  - {name: HyKey, label: HyKey, set: {model.weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.25}}}
report:
  layout: terms
  compare_to: HyKey
  metrics:
    - {label: Rep AUC, key: test/planar/rep_auc, scale: 100}
    - {label: MS AUC, key: test/planar/ms_auc, scale: 100}
    - {label: mAA@10, key: test/pose/maa@10, scale: 100}
