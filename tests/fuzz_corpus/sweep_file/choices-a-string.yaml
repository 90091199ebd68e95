name: x
base: tiny
metric: val/score
search:
  model.lr: {type: categorical, choices: abc}
