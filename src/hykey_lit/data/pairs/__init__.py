"""Training and evaluation pairs from opened scenes: homography warps and photometric changes, real partners, the
seeded random streams, samplers, the datasets and the DataModule; the built-in data's provider point."""
