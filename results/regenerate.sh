#!/usr/bin/env bash
# Regenerate the committed reports of every shipped problem (results/<problem>/).
# Run from the repository root after `pip install .`:   bash results/regenerate.sh
# The dense problems take minutes (the full 1° DP on 10000 points dominates).
set -euo pipefail
cd "$(dirname "$0")/.."
for problem in milling_path milling_positions milling_custom_constraint bonnet_point bonnet_raster \
               milling_path_1000 milling_path_10000; do
  echo "== $problem"
  nlpplan solve "problems/$problem.toml" --out "results/$problem"
done
