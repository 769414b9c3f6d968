#!/usr/bin/env bash
# The 2-D blade (docs/validation.md#2-d-blade): flat blades at two rakes and two depths pulled at
# 5 km/h through the blade-slab preset (a 100 mm slab between two shear-free walls), each until
# steady. Each pass checkpoints into its out folder and resumes when the script is run again;
# summary.json and forces.csv are copied to results/validation/blade/<case>/ as each finishes.
# Then `subsoil draft-model --blade ...` gives the plane-strain wedge for the same blades.
# Usage: scripts/validation/blade_2d.sh [case ...]   (cases: 90-200 90-100 60-200 60-100)
set -uo pipefail
cd "$(dirname "$0")/../.."
. scripts/lib/keep_case.sh
bin=${SUBSOIL_BIN:-target/release/subsoil}
cases=("$@")
[ ${#cases[@]} -gt 0 ] || cases=(90-200 60-200 90-100 60-100)
for c in "${cases[@]}"; do
  out=results/till/blade/$c
  echo "== blade $c ($(date -u +%H:%M:%S))"
  if "$bin" till --bin calibration/soil_bin_validation.json --preset blade-slab \
      --design designs/blade/blade-$c.json --speed-kmh 5 --seed 1 --out "$out" --no-vtk; then
    keep_case "$out" "results/validation/blade/$c"
  else
    echo "!! blade $c failed"
  fi
done
echo "== done ($(date -u +%H:%M:%S))"
