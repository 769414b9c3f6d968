#!/usr/bin/env python3
"""Medians and ratios of a bench_vs_liggghts.sh log (JSON lines on stdin) as Markdown.

Each of our runs is compared with LIGGGHTS on the same bed and case at the same thread/process
count: settled with the peer's run.sh, plate with scripts/liggghts/plate.sh. The plate is also
compared with LIGGGHTS settled, the reference used before our LIGGGHTS plate deck existed."""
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
        peer[(r["size"], p.get("case", "settled"), p["processes"])].append(p["particle_steps_per_s"] / 1e6)
    else:
        o = r["ours"]
        ours[(r["size"], o["case"], o["model"], o["threads"])].append(o["particle_steps_per_s"] / 1e6)

fmt = lambda v: ", ".join(f"{x:.2f}" for x in v)
med = lambda v: statistics.median(v) if v else float("nan")
print("| bed | case | model | threads | subsoil M/s median (runs) | LIGGGHTS same case, M/s median (runs) | ratio | ratio vs LIGGGHTS settled |")
print("|---|---|---|---|---|---|---|---|")
for (size, case, model, t), v in sorted(ours.items()):
    p, s = peer.get((size, case, t), []), peer.get((size, "settled", t), [])
    m = med(v)
    print(f"| {size} | {case} | {model} | {t} | {m:.2f} ({fmt(v)}) | {med(p):.2f} ({fmt(p)}) | {m / med(p):.2f}x | {m / med(s):.2f}x |")
for size in sorted({k[0] for k in ours}):
    for case in ("settled", "plate"):
        for model in ("hm+jkr+cdt", "hm+cdt"):
            a, b = ours.get((size, case, model, 1)), ours.get((size, case, model, 2))
            if a and b:
                print(f"\n{size} {case} {model}: 1 -> 2 threads {med(b) / med(a):.2f}x", end="")
print()
