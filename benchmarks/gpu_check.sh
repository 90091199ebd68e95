#!/usr/bin/env bash
# Every GPU measurement the open issues ask for, in one run of a few minutes (issue 15, part 6). On a machine
# with a CUDA build of torch and this package installed:
#   bash benchmarks/gpu_check.sh [OUT_DIR]
# Writes one log per benchmark to OUT_DIR (default gpu_check/) and prints the tables.
set -uo pipefail
cd "$(dirname "$0")/.."
out="${1:-gpu_check}"
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/device.txt"
# inference: bf16 and fp32, compiled and not, batch 1 and 6, 272x512 (target >= 235 frames/s on an H100)
python benchmarks/inference.py --device cuda --batches 1 6 --repeats 5 --compile 2>&1 | tee "$out/inference.log"
# the training step at the paper's batch: auto (= plain layers on CUDA) and the CPU kernels, against the plain
# per-image step (target >= 30 samples/s on an H100)
for impl in auto cpu; do
    python benchmarks/training.py --device cuda --batch 6 --repeats 3 --implementation "$impl" 2>&1 \
        | tee "$out/training_$impl.log"
done
# validation: per-pair cost on the GPU (target: matching of a pair under 1 ms besides RANSAC)
python benchmarks/validation.py --device cuda --repeats 7 2>&1 | tee "$out/validation.log"
