#!/usr/bin/env python3
"""Collects the at-once funnel runs of both codes into one CSV and a Markdown table.

Usage: collect_at_once.py OURS_DIR LAMMPS_DIR OUT_CSV
OURS_DIR/<orifice>/<layer>-<seed>/result.json: `subsoil repose --fill at-once --out …` runs;
LAMMPS_DIR/<orifice>/<layer>/seed-<seed>/measure.json: `FILL=at_once run.sh` from the same
particles (its initial.csv). <orifice> is a folder name such as `6d`. One CSV row per run; the
table (stdout) gives per orifice, layer and code: outcomes, particles that passed the orifice
(on the plate at the end) and held above it, mean ± sd over seeds. Standard library only.
"""
import csv
import glob
import json
import os
import re
import statistics
import sys

FIELDS = ["orifice", "layer", "seed", "code", "outcome", "passed", "held", "fell_off",
          "heap_height_d", "sim_time_s", "wall_s"]


def rows(ours_dir, lammps_dir):
    out = []
    for path in sorted(glob.glob(f"{ours_dir}/*/*-*/result.json")):
        orifice = path.split("/")[-3]
        m = re.fullmatch(r"(.+)-(\d+)", path.split("/")[-2])
        layer, seed = m.group(1), int(m.group(2))
        r = json.load(open(path))
        out.append({"orifice": orifice, "layer": layer, "seed": seed, "code": "subsoil",
                    "outcome": r["outcome"], "passed": r["particles_in_heap"],
                    "held": r["particles_in_funnel"], "fell_off": r["fell_off_plate"],
                    "heap_height_d": round(r["heap_height_diameters"], 2),
                    "sim_time_s": round(r["sim_time_s"], 3), "wall_s": round(r["wall_s"], 1)})
        lm = f"{lammps_dir}/{orifice}/{layer}/seed-{seed}/measure.json"
        if os.path.exists(lm):
            d = json.load(open(lm))
            x = d["runs"][0]
            out.append({"orifice": orifice, "layer": layer, "seed": seed, "code": "LAMMPS",
                        "outcome": x["outcome"], "passed": x["particles_in_heap"],
                        "held": x["particles_in_funnel"],
                        "fell_off": x["particles"] - x["particles_in_heap"] - x["particles_in_funnel"],
                        "heap_height_d": round(x["heap_height_diameters"], 2),
                        "sim_time_s": round(d["lammps"]["sim_time_s"], 3),
                        "wall_s": d["lammps"]["wall_s"]})
    return out


def mean_sd(v):
    if len(v) == 1:
        return f"{v[0]:.0f}"
    return f"{statistics.mean(v):.0f} ± {statistics.stdev(v):.0f}"


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    ours_dir, lammps_dir, out_csv = sys.argv[1:]
    data = rows(ours_dir, lammps_dir)
    with open(out_csv + ".tmp", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(data)
    os.replace(out_csv + ".tmp", out_csv)
    print("| orifice | layer | code | runs | outcomes | passed the orifice | held above it | sim. time, s |")
    print("|---|---|---|---|---|---|---|---|")
    keys = sorted({(r["orifice"], r["layer"], r["code"]) for r in data},
                  key=lambda k: (int(re.sub(r"\D", "", k[0]) or 0), k[1], k[2] != "subsoil"))
    for o, layer, code in keys:
        g = [r for r in data if (r["orifice"], r["layer"], r["code"]) == (o, layer, code)]
        outcomes = ", ".join(f"{c} ×{n}" for c, n in sorted(
            {c: sum(r["outcome"] == c for r in g) for c in {r["outcome"] for r in g}}.items()))
        print(f"| {o} | {layer} | {code} | {len(g)} | {outcomes} | "
              f"{mean_sd([r['passed'] for r in g])} | {mean_sd([r['held'] for r in g])} | "
              f"{statistics.mean(r['sim_time_s'] for r in g):.2f} |")


if __name__ == "__main__":
    main()
