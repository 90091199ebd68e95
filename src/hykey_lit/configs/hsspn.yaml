# Network override: the HSSPN (SuperPoint-style) baseline at demo size. Use after a base config:
#   python -m hykey_lit.fit --config demo --config hsspn --run_name demo-hsspn
model:
  network:
    class_path: hykey_lit.models.HSSPNNet
    init_args:
      channels: [16, 16, 32, 32]
      dim: 32
