"""hykey_lit commands (each with --help):
  python -m hykey_lit.fit        train (no arguments: the synthetic demo on a CPU), then test
  python -m hykey_lit.evaluate   planar and pose benchmarks of a checkpoint or sift/orb; --compare for a table
  python -m hykey_lit.infer      one pair in, a match figure out
  python -m hykey_lit.sweep      run|status|report an ablation grid or a search (ablations/, sweeps/) with Optuna
  python -m hykey_lit.synth      write a synthetic dataset in the real on-disk format (--report DIR: realism)
  python -m hykey_lit.data.stats compute band-normalisation stats for a dataset"""

print(__doc__)
