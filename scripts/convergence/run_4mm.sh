#!/usr/bin/env bash
# The convergence study's long 4 mm passes (docs/convergence.md): CSS at 5 km/h on the standard bed
# (seed 1) and on that bed tiled to longer and wider bins. Each pass checkpoints into its out folder
# and resumes when the script is run again; finished passes are reused. Small outputs (summary.json,
# forces.csv) are copied to results/convergence/<preset>/ as each case finishes.
# Usage: scripts/convergence/run_4mm.sh [preset ...]   (default: all, cheapest first)
set -uo pipefail
cd "$(dirname "$0")/../.."
. scripts/lib/keep_case.sh
bin=${SUBSOIL_BIN:-target/release/subsoil}
presets=("$@")
[ ${#presets[@]} -gt 0 ] || presets=(standard-W800 standard-L1200 standard-L1200-W800)
"$bin" bed --preset standard --seed 1 || exit 1
for p in "${presets[@]}"; do
  file=calibration/soil_bin_convergence.json
  [ "$p" = standard ] && file=calibration/soil_bin.json
  out=results/till/convergence/$p
  echo "== $p ($(date -u +%H:%M:%S))"
  if "$bin" till --bin "$file" --preset "$p" --design designs/css.json --speed-kmh 5 \
      --seed 1 --out "$out" --no-vtk; then
    keep_case "$out" "results/convergence/$p"
  else
    echo "!! $p failed"
  fi
done
echo "== done ($(date -u +%H:%M:%S))"
