#!/usr/bin/env python3
"""Medians and ratios of a bench_vs_liggghts.sh log (JSON lines on stdin) as Markdown."""
import json
import statistics
import sys
from collections import defaultdict

peer, ours = defaultdict(list), defaultdict(list)
for line in sys.stdin:
    if not line.strip().startswith("{"):
        continue
    r = json.loads(line)
    if "peer" in r:
        p = r["peer"]
        peer[(r["size"], p["processes"])].append(p["particle_steps_per_s"] / 1e6)
    else:
        o = r["ours"]
        ours[(r["size"], o["case"], o["model"], o["threads"])].append(o["particle_steps_per_s"] / 1e6)

fmt = lambda v: ", ".join(f"{x:.2f}" for x in v)
print("| bed | case | model | threads | subsoil M/s median (runs) | LIGGGHTS M/s median (runs), same procs | ratio |")
print("|---|---|---|---|---|---|---|")
for (size, case, model, t), v in sorted(ours.items()):
    p = peer.get((size, t), [])
    m, pm = statistics.median(v), statistics.median(p) if p else float("nan")
    print(f"| {size} | {case} | {model} | {t} | {m:.2f} ({fmt(v)}) | {pm:.2f} ({fmt(p)}) | {m / pm:.2f}x |")
for size in sorted({k[0] for k in ours}):
    for case in ("settled", "plate"):
        for model in ("hm+jkr+cdt", "hm+cdt"):
            a, b = ours.get((size, case, model, 1)), ours.get((size, case, model, 2))
            if a and b:
                print(f"\n{size} {case} {model}: 1 -> 2 threads {statistics.median(b) / statistics.median(a):.2f}x", end="")
print()
