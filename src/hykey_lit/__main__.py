"""``python -m hykey_lit`` lists the commands."""

print(__doc__.strip() if False else """hykey_lit commands (each with --help):
  python -m hykey_lit.fit        train (no arguments: the synthetic demo on a CPU), then test
  python -m hykey_lit.synth      write a synthetic dataset in the real on-disk format (--report DIR: realism)
  python -m hykey_lit.data.stats compute band-normalisation stats for a dataset""")
