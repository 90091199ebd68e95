# The search behind configs/demo.yaml: the CPU recipe that trains the best model in a fixed time. TPE sampling
# (4 random trials, then modelled), median pruning on val/score after every validation, and a wall-clock budget
# per trial: training stops at budget.trial_minutes (trainer.max_time) and the trial scores its best epoch so
# far, so a recipe too big for the budget is scored on what it reached. Trials are not tested (selection on
# validation only); the winner is tested over seeds afterwards (ablations/demo_claims.yaml).
#   HYKEY_SWEEP_THREADS=1 python -m hykey_lit.sweep run sweeps/demo_recipe.yaml --workers 2
#   python -m hykey_lit.sweep report sweeps/demo_recipe.yaml     # best trials, importances, score vs time
# Two single-thread workers on 2 cores: the budget of 10 minutes on one shared core is about 6 minutes of a
# quiet 2-core fit (docs/expected_numbers.md).
name: demo_recipe
kind: search
base: demo
metric: val/score
direction: maximize
storage: sqlite:///runs/sweeps/demo_recipe.db
budget: {trials: 10, trial_minutes: 10}
sampler_seed: 0
sampler: {n_startup_trials: 4}
pruner: {type: median, n_startup_trials: 4, n_warmup_steps: 3}
heartbeat: {interval: 30, grace: 120}
fixed:
  test: false
  data.val_frames: 48      # 48 planar + 48 posed validation pairs: a steadier selection signal than 24
search:
  model.network.init_args.channels: {type: categorical, choices: [[8, 16, 32], [12, 24, 48], [16, 32, 64]]}
  model.network.init_args.dim: {type: categorical, choices: [32, 64]}
  trainer.max_epochs: {type: int, low: 6, high: 14}
  model.lr: {type: float, low: 5.0e-4, high: 3.0e-3, log: true}
  model.weights.desc: {type: float, low: 2.0, high: 10.0, log: true}
  model.weights.epi: {type: float, low: 0.05, high: 0.5, log: true}
  model.epi_warmup_epochs: {type: int, low: 2, high: 8}
  model.top_k: {type: categorical, choices: [100, 150, 300]}
start_from:                # the previous demo recipe (8/16/32, D 32, 8 epochs), the search's reference point
  - model.network.init_args.channels: [8, 16, 32]
    model.network.init_args.dim: 32
    trainer.max_epochs: 8
    model.lr: 1.0e-3
    model.weights.desc: 5.0
    model.weights.epi: 0.25
    model.epi_warmup_epochs: 3
    model.top_k: 150
report:
  layout: params
