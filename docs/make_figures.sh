#!/usr/bin/env bash
# Regenerate the README's figure from the project itself: a demo-preset dataset and its realism sheet.
set -euo pipefail
out="${1:-${TMPDIR:-/tmp}/hykey_lit_figures}"
python -m hykey_lit.synth --out "$out" --preset demo --seed 0
python -m hykey_lit.synth --report "$out" --sheet "$(dirname "$0")/synth_sheet.png"
