#!/usr/bin/env bash
# LIGGGHTS on the plate case of `subsoil bench` (issue 7), beside the peer's settled run.sh.
#   bash scripts/liggghts/plate.sh [20k|80k] [processes]
# Needs the peer's settled bed in $WORK (default /tmp/liggghts-bench; `bash ../shared/peers/liggghts/run.sh
# <size> 1` makes it). Writes the plate STL and the list of removed particles from the bed's dump with the
# rule of `bench_bed::add_plate`, runs in.plate, prints one JSON line like run.sh's, with "case":"plate".
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
peer=$(cd "$here/../../../shared/peers/liggghts" && pwd)
size=${1:-20k}; np=${2:-1}
case "$size" in
  20k) Lx=0.25 Ly=0.25 steps=3000 ;;
  80k) Lx=0.5  Ly=0.28 steps=1500 ;;
  *) echo "size is 20k or 80k" >&2; exit 2 ;;
esac
work=${WORK:-/tmp/liggghts-bench}
[ -f "$work/bed_$size.restart" ] || { echo "no $work/bed_$size.restart: run $peer/run.sh $size 1 first" >&2; exit 2; }
cp "$here/in.plate" "$peer/material.inc" "$work/"
cd "$work"
python3 - "$size" <<'PY'
# The plate and the removed particles, as bench_bed::add_plate places them (from particle centres).
import sys
size = sys.argv[1]
lines = open(f"bed_{size}.dump").read().splitlines()
start = lines.index(next(l for l in lines if l.startswith("ITEM: ATOMS"))) + 1
atoms = [list(map(float, l.split()[:5])) for l in lines[start:] if l.strip()]
lo = [min(a[2 + k] for a in atoms) for k in range(3)]
hi = [max(a[2 + k] for a in atoms) for k in range(3)]
ly, top = hi[1] - lo[1], hi[2]
x0 = lo[0] + 0.2 * (hi[0] - lo[0])
plo = [x0, lo[1] + 0.25 * ly, top - 0.06]
phi = [x0 + 0.01, lo[1] + 0.75 * ly, top + 0.05]
rmax = max(a[1] for a in atoms)
gone = []
for a in atoms:
    d = [max(plo[k] - a[2 + k], a[2 + k] - phi[k], 0.0) for k in range(3)]
    if sum(x * x for x in d) ** 0.5 <= 1.01 * rmax:
        gone.append(int(a[0]))
with open(f"gone_{size}.inc", "w") as f:
    f.write("group gone id 0\n")  # no atom has id 0: the group exists even when empty
    for k in range(0, len(gone), 40):
        f.write("group gone id " + " ".join(map(str, gone[k:k + 40])) + "\n")
# A closed cuboid, outward normals, 12 triangles.
v = [[(plo, phi)[(i >> k) & 1][k] for k in range(3)] for i in range(8)]
quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
with open(f"plate_{size}.stl", "w") as f:
    f.write("solid plate\n")
    for q in quads:
        for tri in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            a, b, c = (v[i] for i in tri)
            u = [b[k] - a[k] for k in range(3)]
            w = [c[k] - a[k] for k in range(3)]
            n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
            s = sum(x * x for x in n) ** 0.5
            f.write(" facet normal {} {} {}\n  outer loop\n".format(*(x / s for x in n)))
            for p in (a, b, c):
                f.write("   vertex {:.9e} {:.9e} {:.9e}\n".format(*p))
            f.write("  endloop\n endfacet\n")
    f.write("endsolid plate\n")
PY
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mpirun --allow-run-as-root --oversubscribe -np "$np" liggghts -in in.plate -var tag $size -var Lx $Lx -var Ly $Ly \
  -var nsteps $steps -log "log.plate_${size}_np$np" -screen "screen.plate_${size}_np$np"
python3 - "log.plate_${size}_np$np" <<'PY'
import re, sys, json
rx = re.compile(r'Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms')
last = [m for m in map(rx.search, open(sys.argv[1])) if m][-1]
t, p, s, n = float(last.group(1)), int(last.group(2)), int(last.group(3)), int(last.group(4))
print(json.dumps({"code": "liggghts", "case": "plate", "particles": n, "processes": p, "steps": s, "wall_s": t,
                  "particle_steps_per_s": n * s / t}))
PY
