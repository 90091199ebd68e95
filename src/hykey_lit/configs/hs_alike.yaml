# Network override: the HS-ALIKE baseline at demo size, the widths of
# ablations/demo_claims.yaml's cells. Use after a base config:
#   python -m hykey_lit.fit --config demo --config hs_alike --run_name demo-hs_alike
model:
  network:
    class_path: hykey_lit.models.HSAlikeNet
    init_args:
      channels: [16, 32, 64, 64]
      dim: 32
