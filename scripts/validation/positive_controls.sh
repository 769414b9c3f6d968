#!/usr/bin/env bash
# Positive controls (docs/validation.md#positive-controls): CSS at 5 km/h with its working depth
# (250/300/350/400 mm), tine width (120/160/200 mm) and lift angle (17/23/29°) varied one at a
# time, all on one bed of the preset; `subsoil controls` then pairs the levels record by record
# and judges each factor. Each pass checkpoints and is
# reused once finished (the result cache of passes), so the script resumes where it stopped.
# Usage: scripts/validation/positive_controls.sh [bin-file preset]
#        (default: calibration/soil_bin.json standard)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${SUBSOIL_BIN:-target/release/subsoil}
file=${1:-calibration/soil_bin.json}
preset=${2:-standard}
designs=$(ls designs/css.json designs/controls/css-*.json | paste -sd, -)
# One bed (the plan's seed), not the preset's replicate beds: the levels are paired on it.
"$bin" compare --bin "$file" --preset "$preset" --speeds-kmh 5 --designs "$designs" --seeds 1 \
  --out "results/validation/controls/$preset"
"$bin" controls --plan designs/controls/plan.json --results "results/validation/controls/$preset"
