# Network override: the HSSPN (SuperPoint-style) baseline at demo size, the widths of
# ablations/demo_claims.yaml's cells. Use after a base config:
#   python -m hykey_lit.fit --config demo --config hsspn --run_name demo-hsspn
model:
  network:
    class_path: hykey_lit.models.HSSPNNet
    init_args:
      channels: [32, 32, 64, 64]
      dim: 32
