#!/usr/bin/env bash
# LIGGGHTS on the plate case of `subsoil bench` (issue 7), beside the peer's settled run.sh.
#   bash scripts/liggghts/plate.sh [20k|80k] [processes] [jkr|plain]
# `plain` runs in.plate_plain (plain Hertz-Mindlin, one material) and adds the plate's mean force along travel
# with its batch-means standard error to the JSON line (the cross-code check of the tool force, issue 20).
# Needs the peer's settled bed in $WORK (default /tmp/liggghts-bench; `bash ../shared/peers/liggghts/run.sh
# <size> 1` makes it). Writes the plate STL and the list of removed particles from the bed's dump with the
# rule of `bench_bed::add_plate`, runs in.plate, prints one JSON line like run.sh's, with "case":"plate".
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
peer=$(cd "$here/../../../shared/peers/liggghts" && pwd)
size=${1:-20k}; np=${2:-1}; model=${3:-jkr}
case "$model" in jkr) deck=in.plate ;; plain) deck=in.plate_plain ;; *) echo "model is jkr or plain" >&2; exit 2 ;; esac
case "$size" in
  20k) Lx=0.25 Ly=0.25 steps=3000 ;;
  80k) Lx=0.5  Ly=0.28 steps=1500 ;;
  *) echo "size is 20k or 80k" >&2; exit 2 ;;
esac
steps=${STEPS:-$steps}   # STEPS overrides the timed steps (a longer drag for the force check); MU, below
work=${WORK:-/tmp/liggghts-bench}
[ -f "$work/bed_$size.restart" ] || { echo "no $work/bed_$size.restart: run $peer/run.sh $size 1 first" >&2; exit 2; }
cp "$here/$deck" "$peer/material.inc" "$work/"
cd "$work"
# MU overrides the friction coefficient of every contact (MU=0.0: the frictionless check)
if [ -n "${MU:-}" ]; then sed -i "s/^variable mu  equal .*/variable mu  equal $MU/" material.inc; fi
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
# The bed as a data file (read by in.plate_plain): the dump's spheres, density 2580, spins zero.
rows = [list(map(float, l.split())) for l in lines[start:] if l.strip()]
with open(f"bed_{size}.data", "w") as f:
    f.write(f"bed_{size}.dump as a data file\n\n{len(rows)} atoms\n1 atom types\n\n")
    for k, name in enumerate("xyz"):
        b = lines[lines.index(next(l for l in lines if l.startswith("ITEM: BOX BOUNDS"))) + 1 + k].split()
        f.write(f"{b[0]} {b[1]} {name}lo {name}hi\n")
    f.write("\nAtoms\n\n")
    for r in rows:
        f.write(f"{int(r[0])} 1 {2 * r[1]!r} 2580 {r[2]!r} {r[3]!r} {r[4]!r}\n")
    f.write("\nVelocities\n\n")
    for r in rows:
        f.write(f"{int(r[0])} {r[5]!r} {r[6]!r} {r[7]!r} 0 0 0\n")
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
log="log.plate_${model}_${size}_np$np"
mpirun --allow-run-as-root --oversubscribe -np "$np" liggghts -in $deck -var tag $size -var Lx $Lx -var Ly $Ly \
  -var nsteps $steps -log "$log" -screen "screen.plate_${model}_${size}_np$np"
python3 - "$log" "$model" <<'PY'
import re, sys, json, statistics as st
lines = open(sys.argv[1]).read().splitlines()
rx = re.compile(r'Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms')
loops = [i for i, l in enumerate(lines) if rx.search(l)]
m = rx.search(lines[loops[-1]])
t, p, s, n = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
out = {"code": "liggghts", "case": "plate", "model": sys.argv[2], "particles": n, "processes": p, "steps": s,
       "wall_s": t, "particle_steps_per_s": n * s / t}
if sys.argv[2] == "plain":
    # The timed run's thermo table: the rows between its header and its "Loop time" line.
    head = max(i for i in range(loops[-1]) if lines[i].split()[:1] == ["Step"])
    cols = lines[head].split()
    k = next(j for j, c in enumerate(cols) if c in ("f_plate[1]", "plate[1]"))  # LIGGGHTS 3.8 drops the f_
    fx = [float(l.split()[k]) for l in lines[head + 2:loops[-1]] if l.split() and l.split()[0].isdigit()]
    # Batch means: batches at least 3 autocorrelation times long, at least 5 of them.
    mean = st.fmean(fx); d = [x - mean for x in fx]; var = st.fmean([x * x for x in d])
    tau, lag = 1.0, 1
    while lag < len(d) // 2:
        r = st.fmean([a * b for a, b in zip(d, d[lag:])]) / var
        if r <= 0: break
        tau += 2 * r; lag += 1
    b = max(1, int(3 * tau)); nb = len(fx) // b
    if nb < 5: b, nb = len(fx) // 5, 5
    bm = [st.fmean(fx[j * b:(j + 1) * b]) for j in range(nb)]
    blocks = [st.fmean(fx[j:j + 100]) for j in range(0, len(fx), 100)]  # 500 steps each
    out.update({"plate_force_x_n": mean, "plate_force_x_se_n": st.stdev(bm) / nb ** 0.5,
                "plate_force_x_blocks_n": blocks,
                "samples": len(fx), "sample_every_steps": 5, "tau_samples": tau, "batches": nb})
print(json.dumps(out))
PY
