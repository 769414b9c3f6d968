#!/usr/bin/env python3
"""LAMMPS variables for scripts/lammps/in.funnel: our funnel test of one Table 1 layer, mapped.

Usage: params.py LAYER SEED OURS_RESULT_JSON [MATERIAL_JSON] [FUNNEL_JSON]
Prints `-var NAME VALUE` pairs for `lmp`. Experiment knob: FRICTION_SCALE=k multiplies the
soil-soil sliding, rolling and twisting coefficients by k (default 1: the mapping), to mimic our
larger friction base (docs/lammps.md, difference 1); ROLLING_SCALE=k multiplies the soil-soil
rolling and twisting coefficients alone (0: no rolling resistance between grains, where the two
rolling models cannot differ; difference 2); INITIAL=initial.csv and DATA=file: the at-once fill
(`subsoil repose --fill at-once` writes initial.csv): LAMMPS starts from the same particles, which
params.py writes to DATA as a data file, with a feed tube up to just above the highest one;
ZONE_DIAMETERS=h pours from a zone h
particle diameters tall instead of funnel.json's, so that `fix pour`'s batches are smaller (one
batch per fall through the zone; difference 7). The mapping is written down in docs/lammps.md; every
number here is derived from the same files our run read (Table 1, funnel.json) and from our
run's result.json (particle count, time step), so the two codes run the same test.
Standard library only.
"""
import json
import math
import os
import sys

G_ACC = 9.81


def tsuji_alpha(e):
    """LAMMPS `damping tsuji`: the damping prefactor it derives from the restitution it is given."""
    return (1.2728 - 4.2783 * e + 11.087 * e**2 - 22.348 * e**3 + 27.467 * e**4
            - 18.022 * e**5 + 4.8218 * e**6)


def edem_beta(e):
    """Our (EDEM's) β = ln e / √(ln² e + π²)."""
    l = math.log(e)
    return l / math.sqrt(l * l + math.pi**2)


def tsuji_input_for(e_ours):
    """The restitution to hand `damping tsuji` so that its damping force equals ours.

    Ours: F = 2√(5/6)|β| √(S_n m*) v with S_n = 2E*a.  LAMMPS tsuji: F = α √(m* (4/3)E*a) v.
    Equal when α = √5 |β|; α(e) is monotone, solved by bisection."""
    target = math.sqrt(5.0) * abs(edem_beta(e_ours))
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if tsuji_alpha(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def at_once(csv_path, data_path, rho, r_max, d, box_xy):
    """Writes our at-once fill (x_m,y_m,z_m,radius_m) as a LAMMPS data file; the deck's variables."""
    rows = []
    with open(csv_path) as f:
        header = f.readline().strip()
        if header != "x_m,y_m,z_m,radius_m":
            sys.exit(f"{csv_path}: header {header!r}, expected x_m,y_m,z_m,radius_m")
        for line in f:
            if line.strip():
                rows.append([float(x) for x in line.split(",")])
    top = max(z + r for _, _, z, r in rows)
    with open(data_path, "w") as out:
        out.write(f"At-once funnel fill from {csv_path}\n\n{len(rows)} atoms\n1 atom types\n\n")
        out.write(f"{-box_xy} {box_xy} xlo xhi\n{-box_xy} {box_xy} ylo yhi\n")
        out.write(f"{-4 * d} {top + 6 * d} zlo zhi\n\nAtoms # sphere\n\n")
        for i, (x, y, z, r) in enumerate(rows, 1):
            out.write(f"{i} 1 {2 * r:.12g} {rho:.12g} {x:.12g} {y:.12g} {z:.12g}\n")
    # The tube reaches above the fill (ours is taller; nothing rises, so above the fill it
    # cannot matter) and at least a diameter above the rim (the region needs a height).
    return {"fill": "at_once", "data": data_path, "z_tube_above_fill": top + 1.05 * r_max}


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    layer_name, seed, ours = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    material = sys.argv[4] if len(sys.argv) > 4 else "calibration/table1.json"
    funnel = sys.argv[5] if len(sys.argv) > 5 else "calibration/funnel.json"
    model = json.load(open(material))
    spec = json.load(open(funnel))
    run = json.load(open(ours))
    layer = next((l for l in model["layers"] if l["name"] == layer_name), None)
    if layer is None:
        sys.exit(f"{material}: no layer {layer_name}")
    if run.get("layer") != layer_name:
        sys.exit(f"{ours} is a run of {run.get('layer')}, not {layer_name}")
    steel = model["steel"]

    r = run["particle_radius_m"]
    d = 2.0 * r
    spread = model["radius_spread_percent"] / 100.0
    r_min, r_max = r * (1 - spread), r * (1 + spread)

    # Materials: Young's modulus from G and ν (LAMMPS takes E and ν).
    g_s, nu_s, rho = layer["shear_modulus_pa"], layer["poisson_ratio"], layer["particle_density_kg_m3"]
    e_s = 2 * g_s * (1 + nu_s)
    g_w, nu_w = steel["shear_modulus_pa"], steel["poisson_ratio"]
    e_w = 2 * g_w * (1 + nu_w)
    # Effective moduli as ours (SPEC §2.2).
    e_ss = 1 / (2 * (1 - nu_s**2) / e_s)
    g_ss = 1 / (2 * (2 - nu_s) / g_s)
    e_sw = 1 / ((1 - nu_s**2) / e_s + (1 - nu_w**2) / e_w)
    g_sw = 1 / ((2 - nu_s) / g_s + (2 - nu_w) / g_w)
    # fix wall/gran (this LAMMPS) forms E_eff = E/(2(1-ν)) from the one E, ν it is given
    # (measured with a one-particle probe, docs/lammps.md): hand it the E that gives our E*.
    nu_wall_in = nu_s
    e_wall_in = 2 * (1 - nu_wall_in) * e_sw
    ss, sw = layer["soil_soil"], layer["soil_steel"]
    if sw["surface_energy_j_m2"] != 0.0:
        sys.exit("soil-steel surface energy is not 0: the deck's walls are Hertz (see docs/lammps.md)")

    # Rolling: LAMMPS caps the rolling force at μ_roll·Fncrit and applies it at R*; ours caps the
    # torque at μ_r·F·R_i. Equal particles: R* = R/2, so μ_roll = 2μ_r; a flat wall: R* = R.
    # Spring stiff (the normal stiffness at rest) and critically damped, so that it acts as a cap.
    m = rho * 4 / 3 * math.pi * r**3
    inertia = 0.4 * m * r * r
    r_pair = r / 2
    a0 = (9 * math.pi * ss["surface_energy_j_m2"] * r_pair**2 / e_ss) ** (1 / 3)   # JKR, zero load
    k_roll_ss = 2 * e_ss * a0
    a_w = (3 * m * G_ACC * r / (4 * e_sw)) ** (1 / 3)   # Hertz, one particle's weight
    k_roll_sw = 2 * e_sw * a_w
    gamma_roll_ss = 2 * math.sqrt(k_roll_ss * inertia / 2) / r_pair
    gamma_roll_sw = 2 * math.sqrt(k_roll_sw * inertia) / r
    # Twisting: our CDT opposes the whole spin, also about the contact normal, with the same cap
    # μ_r·F·R. LAMMPS `twisting sds` caps the twisting torque at μ_tw·Fncrit (μ_tw a length):
    # μ_tw = μ_r·R. Same rotational stiffness as the rolling spring, critically damped.
    k_tw_ss, k_tw_sw = k_roll_ss * r_pair**2, k_roll_sw * r**2
    gamma_tw_ss = 2 * math.sqrt(k_tw_ss * inertia / 2)
    gamma_tw_sw = 2 * math.sqrt(k_tw_sw * inertia)

    # Geometry (funnel.json, diameters → m).
    f = spec["funnel"]
    r_orif, r_top = 0.5 * f["orifice_diameters"] * d, 0.5 * f["top_diameters"] * d
    z_orif = f["orifice_height_diameters"] * d
    z_rim = z_orif + (r_top - r_orif) / math.tan(math.radians(f["cone_half_angle_deg"]))
    plate_r = 0.5 * spec["plate_diameters"] * d
    zone_h = float(os.environ.get("ZONE_DIAMETERS", spec["feed"]["zone_height_diameters"])) * d
    zone_lo = z_rim + r_max
    zone_r = max(0.8 * r_top - r_max, r_max)
    v_in = spec["feed"]["inlet_speed_m_s"]

    # fix pour: one batch each time a particle falls through the zone; batch size for the rate.
    dt = run["time_step_s"]
    t_fall = (v_in - math.sqrt(v_in**2 + 2 * G_ACC * zone_h)) / -G_ACC
    nfreq = int(t_fall / dt + 0.5)
    rate = spec["feed"]["rate_per_s"]
    nper = max(1, round(rate * nfreq * dt))
    vol_zone = math.pi * zone_r**2 * zone_h
    vol_one = 4 / 3 * math.pi * r_max**3
    volfrac = (nper + 0.5) * vol_one / vol_zone

    scale = float(os.environ.get("FRICTION_SCALE", "1"))
    roll_scale = float(os.environ.get("ROLLING_SCALE", "1"))
    chunk = max(1, round(spec["check_interval_s"] / dt))
    unit_weight = m * G_ACC * d
    v = {
        "seed": seed,
        "n_particles": run["particles"],
        "dt": dt,
        "chunk": chunk,
        "time_limit": spec["time_limit_s"],
        "min_rest": spec["min_rest_time_s"],
        "ke_ratio": spec["rest_kinetic_energy_ratio"],
        "unit_weight": unit_weight,
        "rho": rho,
        "dlo": 2 * r_min,
        "dhi": 2 * r_max,
        "skin": 0.25 * r_min,
        # soil-soil
        "E_soil": e_s,
        "nu_soil": nu_s,
        "gamma_ss": ss["surface_energy_j_m2"],
        "e_tsuji_ss": tsuji_input_for(ss["restitution"]),
        "xgt_ss": math.sqrt(4 * g_ss / e_ss),
        "mu_ss": scale * ss["static_friction"],
        "kroll_ss": k_roll_ss,
        "groll_ss": gamma_roll_ss,
        "muroll_ss": roll_scale * scale * 2 * ss["rolling_friction"],
        "ktw_ss": k_tw_ss,
        "gtw_ss": gamma_tw_ss,
        "mutw_ss": roll_scale * scale * ss["rolling_friction"] * r,
        # soil-steel
        "E_wall": e_wall_in,
        "nu_wall": nu_wall_in,
        "kt_wall": 8 * g_sw,
        "e_tsuji_sw": tsuji_input_for(sw["restitution"]),
        "xgt_sw": math.sqrt(4 * g_sw / e_sw),
        "mu_sw": sw["static_friction"],
        "kroll_sw": k_roll_sw,
        "groll_sw": gamma_roll_sw,
        "muroll_sw": sw["rolling_friction"],
        "ktw_sw": k_tw_sw,
        "gtw_sw": gamma_tw_sw,
        "mutw_sw": sw["rolling_friction"] * r,
        # geometry
        "r_orif": r_orif,
        "r_top": r_top,
        "z_orif": z_orif,
        "z_rim": z_rim,
        "plate_r": plate_r,
        "box_xy": plate_r + 4 * d,
        "box_zlo": -4 * d,
        "box_zhi": zone_lo + zone_h + 6 * d,
        "zone_r": zone_r,
        "zone_lo": zone_lo,
        "zone_hi": zone_lo + zone_h,
        "v_in": v_in,
        "volfrac": volfrac,
    }
    initial = os.environ.get("INITIAL")
    if initial:
        v.update(at_once(initial, os.environ["DATA"], rho, r_max, d, v["box_xy"]))
        v["z_tube"] = max(v.pop("z_tube_above_fill"), z_rim + d)
        v["box_zhi"] = max(v["box_zhi"], v["z_tube"] + 6 * d)
    else:
        v["fill"] = "metered"
    print(" ".join(f"-var {k} {val:.12g}" if isinstance(val, float) else f"-var {k} {val}"
                   for k, val in v.items()))
    sys.stderr.write(
        f"params: {layer_name} seed {seed}: {run['particles']} particles, dt {dt:.4g} s, "
        f"pour {nper} every {nfreq} steps ({nper / (nfreq * dt):.0f}/s), "
        f"tsuji e' {v['e_tsuji_ss']:.4f} (soil) {v['e_tsuji_sw']:.4f} (steel)"
        f"{f', soil-soil friction x{scale:g} (experiment)' if scale != 1 else ''}"
        f"{f', soil-soil rolling x{roll_scale:g} (experiment)' if roll_scale != 1 else ''}\n")


if __name__ == "__main__":
    main()
