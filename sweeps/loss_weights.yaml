# An open search over the loss weights, the epipolar warm-up and the learning rate: TPE sampling, median
# pruning on val/score after every validation.
#   python -m hykey_lit.sweep run sweeps/loss_weights.yaml --scale demo --max-trials 5
#   python -m hykey_lit.sweep run sweeps/loss_weights.yaml --storage postgresql://user:pw@host/db   # many machines
name: loss_weights
kind: search
base: paper
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/loss_weights.db
budget: {trials: 40}
sampler_seed: 0
pruner: {type: median, n_startup_trials: 4, n_warmup_steps: 2}
heartbeat: {interval: 30, grace: 120}
search:
  model.lr: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  model.weights.pk: {type: float, low: 0.05, high: 2.0, log: true}
  model.weights.desc: {type: float, low: 1.0, high: 10.0, log: true}
  model.weights.epi: {type: float, low: 0.02, high: 1.0, log: true}
  model.epi_warmup_epochs: {type: int, low: 0, high: 5}
report:
  layout: params
