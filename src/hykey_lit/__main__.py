"""hykey_lit commands (each with --help; each also a console script, hykey-<command>):
  python -m hykey_lit.fit        train (no arguments: the synthetic demo on a CPU), then test
  python -m hykey_lit.evaluate   planar and pose benchmarks of a --checkpoint or a --detector (sift, orb);
                                 --compare for one table
  python -m hykey_lit.infer      one pair in, a match figure out
  python -m hykey_lit.track      keypoints tracked through a scene (survival, drift)
  python -m hykey_lit.export     a --checkpoint as ONNX or as the HyKey release's folder
  python -m hykey_lit.convert    your own spectral cubes as hykey_lit scenes
  python -m hykey_lit.sweep      run|status|report|plan an ablation grid or a search (ablations/, sweeps/) with Optuna
  python -m hykey_lit.synth      write a synthetic dataset in the real on-disk format (--report DIR: realism)
  python -m hykey_lit.data.stats compute band-normalisation stats for a dataset"""

print(__doc__)
