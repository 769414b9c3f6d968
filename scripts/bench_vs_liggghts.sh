#!/usr/bin/env bash
# Interleaved speed comparison with LIGGGHTS on the identical settled beds (issue 7).
#   bash scripts/bench_vs_liggghts.sh [repetitions] > bench.jsonl
# Each repetition, for 20k and 80k: LIGGGHTS 1 process (settled, then plate), subsoil (1 and 2
# threads, settled and plate, full JKR and γ = 0) on the peer's own bed dump, LIGGGHTS 2
# processes (settled, plate). One JSON object per line; summarise with scripts/bench_summary.py.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
peer="$root/../shared/peers/liggghts/run.sh"
plate="$root/scripts/liggghts/plate.sh"   # the plate case on the peer side (our deck)
work=${WORK:-/tmp/liggghts-bench}
reps=${1:-3}
cd "$root"
cargo build --release --quiet
for size in 20k 80k; do
  [ -f "$work/bed_$size.dump" ] || bash "$peer" "$size" 1 >/dev/null   # pours and settles once
done
for rep in $(seq "$reps"); do
  for size in 20k 80k; do
    echo "{\"rep\":$rep,\"size\":\"$size\",\"peer\":$(bash "$peer" "$size" 1 2>/dev/null | tail -1)}"
    echo "{\"rep\":$rep,\"size\":\"$size\",\"peer\":$(bash "$plate" "$size" 1 2>/dev/null | tail -1)}"
    target/release/subsoil bench --peer-bed "$work/bed_$size.dump" --threads 1,2 \
      --cases settled,plate --models jkr,hm --json |
      python3 -c "import json,sys; [print(json.dumps({'rep':$rep,'size':'$size','ours':r})) for r in json.load(sys.stdin)]"
    echo "{\"rep\":$rep,\"size\":\"$size\",\"peer\":$(bash "$peer" "$size" 2 2>/dev/null | tail -1)}"
    echo "{\"rep\":$rep,\"size\":\"$size\",\"peer\":$(bash "$plate" "$size" 2 2>/dev/null | tail -1)}"
  done
done
