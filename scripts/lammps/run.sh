#!/usr/bin/env bash
# One LAMMPS run of our metered-pour funnel test, measured by our silhouette code.
#   bash scripts/lammps/run.sh LAYER SEED OURS_RESULT_JSON
# OURS_RESULT_JSON: result.json of our run of the same layer (it gives the particle count and the
# time step); e.g. from `subsoil repose --layer LAYER --out DIR`. Writes under
# ${RUNS:-/work/runs/lammps}/LAYER/seed-SEED/: final.dump, log.lammps, status, measure.json.
# Serial LAMMPS at nice 5 (the machine is shared). Prints the measurement's JSON.
# FILL=at_once: start from our at-once fill (initial.csv beside OURS_RESULT_JSON, from
# `subsoil repose --fill at-once --out DIR`) instead of a metered pour. FUNNEL=file: funnel
# settings other than calibration/funnel.json (the same file our run used).
set -euo pipefail
layer=${1:?layer name}
seed=${2:?seed}
ours=${3:?result.json of our run of this layer}
root=$(cd "$(dirname "$0")/../.." && pwd)
dir=${RUNS:-/work/runs/lammps}/$layer/seed-$seed
subsoil=${SUBSOIL:-$root/target/release/subsoil}
lmp=${LMP:-lmp}
mkdir -p "$dir"
cd "$root"
measure_fill=()
if [ "${FILL:-metered}" = at_once ]; then
  export INITIAL="$(dirname "$ours")/initial.csv" DATA="$dir/initial.data"
  measure_fill=(--fill at-once)
fi
funnel=${FUNNEL:-calibration/funnel.json}
vars=$(python3 scripts/lammps/params.py "$layer" "$seed" "$ours" calibration/table1.json "$funnel")
start=$(date +%s.%N)
# shellcheck disable=SC2086  # $vars is a list of -var NAME VALUE words
nice -n 5 "$lmp" -in scripts/lammps/in.funnel -log "$dir/log.lammps" -screen none \
  $vars -var dump "$dir/final.dump" -var status "$dir/status"
wall=$(python3 -c "import time; print(f'{time.time() - $start:.1f}')")
read -r _ settled _ time_s _ feed_end _ fed _ in_funnel _ ke < "$dir/status"
flag=""
[ "$settled" = 1 ] || flag="--unsettled"
# shellcheck disable=SC2086
"$subsoil" repose --layer "$layer" --measure "$dir/final.dump" --spec "$funnel" $flag "${measure_fill[@]}" --out "$dir" --json \
  > "$dir/measure.json"
python3 - "$dir" "$wall" "$settled" "$time_s" "$feed_end" "$fed" <<'PY'
import json, sys
d, wall, settled, t, feed_end, fed = sys.argv[1:]
m = json.load(open(f"{d}/measure.json"))
m["lammps"] = {"wall_s": float(wall), "settled": settled == "1", "sim_time_s": float(t),
               "feed_end_s": float(feed_end), "fed": int(float(fed))}
json.dump(m, open(f"{d}/measure.json", "w"), indent=2)
print(json.dumps(m))
PY
