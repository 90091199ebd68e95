# When to switch the epipolar term on (the paper's schedule; docs/protocol.md and docs/reproduce_paper.md):
# after 0, 1, 2, 5 or 10 epochs in one run, never (HyKey-noPE), or the reference code's two-stage recipe
# (train without it, then fine-tune with it from that run's best checkpoint, lambda_epi 0.1 from step 0).
#   python -m hykey_lit.sweep run ablations/epi_warmup.yaml --scale demo
name: epi_warmup
kind: schedule
base: paper
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/epi_warmup.db
budget: {trials: 7}
replicates: 3
heartbeat: {interval: 30, grace: 120}
fixed:
  model.weights: {pk: 0.5, rp: 1.0, rel: 1.0, desc: 5.0, epi: 0.25}
scales:
  demo:                       # 12 short epochs, so that "after 10 epochs" still leaves two with the term on
    trainer.max_epochs: 12
    data.frames_per_epoch: 120
  tiny:
    trainer.max_epochs: 12
grid:
  - {name: warmup-0, set: {model.epi_warmup_epochs: 0}}
  - {name: warmup-1, set: {model.epi_warmup_epochs: 1}}
  - {name: warmup-2, set: {model.epi_warmup_epochs: 2}}
  - {name: warmup-5, set: {model.epi_warmup_epochs: 5}}
  - {name: warmup-10, set: {model.epi_warmup_epochs: 10}}
  - {name: never, label: never (noPE), set: {model.epi_warmup_epochs: null}}
  - name: two-stage
    label: two-stage
    set: {model.epi_warmup_epochs: null}
    then: {model.epi_warmup_epochs: 0, model.weights.epi: 0.1}
report:
  layout: schedule
  compare_to: never           # what switching the term on (at each epoch) changes; --compare-to warmup-5 etc.
