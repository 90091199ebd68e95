name: x
base: tiny
metric: val/score
report: true
grid:
- {name: a}
