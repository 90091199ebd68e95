name: x
base: tiny
metric: val/score
heartbeat: {interval: .inf}
grid:
- {name: a}
