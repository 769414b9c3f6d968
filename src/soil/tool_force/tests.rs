//! Unit tests of `tool_force`.

use super::*;

fn deg(x: f64) -> f64 {
    x.to_radians()
}

fn soil(c: f64, phi_deg: f64, delta_deg: f64) -> Soil {
    Soil {
        cohesion_pa: c,
        friction_angle_rad: deg(phi_deg),
        unit_weight_n_m3: 1300.0 * G,
        density_kg_m3: 1300.0,
        interface_friction_rad: deg(delta_deg),
        adhesion_pa: 0.0,
        surcharge_pa: 0.0,
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-12)
}

#[test]
fn smooth_vertical_wall_in_clay_has_the_textbook_factors_at_45_degrees() {
    // α = 90°, δ = 0, φ = 0, β = 45°: D = cot 45° = 1.
    let f = n_factors(FRAC_PI_2, 0.0, 0.0, FRAC_PI_4);
    assert!(close(f.n_gamma, 0.5, 1e-12), "{f:?}");
    assert!(close(f.n_c, 2.0, 1e-12), "{f:?}");
    assert!(close(f.n_q, 1.0, 1e-12), "{f:?}");
    assert!(close(f.n_ca, 1.0, 1e-12), "{f:?}");
    assert!(close(f.n_a, 2.0, 1e-12), "{f:?}");
    // N_c = 2 / sin 2β for φ = 0: 45° is its minimum, and N_γ = ½ for every β.
    for b in [20.0, 30.0, 60.0, 70.0] {
        let g = n_factors(FRAC_PI_2, 0.0, 0.0, deg(b));
        assert!(close(g.n_c, 2.0 / (2.0 * deg(b)).sin(), 1e-12));
        assert!(g.n_c > 2.0);
        assert!(close(g.n_gamma, 0.5, 1e-12));
    }
}

#[test]
fn smooth_vertical_wall_gives_rankine_passive_factors_at_45_minus_half_phi() {
    for phi in [10.0, 20.0, 30.0, 40.0] {
        let kp = (deg(45.0 + 0.5 * phi)).tan().powi(2);
        let f = n_factors(FRAC_PI_2, 0.0, deg(phi), deg(45.0 - 0.5 * phi));
        assert!(close(f.n_gamma, 0.5 * kp, 1e-12), "φ {phi}: {f:?}");
        assert!(close(f.n_q, kp, 1e-12), "φ {phi}: {f:?}");
        assert!(close(f.n_c, 2.0 * kp.sqrt(), 1e-12), "φ {phi}: {f:?}");
    }
    // φ = 30°: K_p = 3 exactly.
    let f = n_factors(FRAC_PI_2, 0.0, deg(30.0), deg(30.0));
    assert!(close(f.n_gamma, 1.5, 1e-12) && close(f.n_c, 2.0 * 3f64.sqrt(), 1e-12));
}

#[test]
fn wide_smooth_vertical_wall_gives_rankine_passive_force() {
    let (d, w) = (0.3, 1.0);
    for (c, phi) in [(0.0, 30.0), (0.0, 36.0), (2000.0, 25.0), (1500.0, 0.0)] {
        let s = soil(c, phi, 0.0);
        let kp = (deg(45.0 + 0.5 * phi)).tan().powi(2);
        let rankine = 0.5 * s.unit_weight_n_m3 * d * d * kp * w + 2.0 * c * d * kp.sqrt() * w;
        let wg = wedge(&s, FRAC_PI_2, w, d, 0.0, Failure::TwoD).unwrap();
        assert!(
            close(wg.draft_n(), rankine, 1e-9),
            "c {c}, φ {phi}: {} vs {rankine}",
            wg.draft_n()
        );
        assert!(close(wg.failure_angle_rad, deg(45.0 - 0.5 * phi), 1e-5));
        // Smooth vertical wall: no vertical force.
        assert!(wg.static_vertical_n.abs() < 1e-9 * rankine);
    }
}

#[test]
fn rough_vertical_wall_gives_coulomb_passive_coefficient() {
    // Coulomb (planar wedge), vertical wall, level surface:
    // K_p = cos²φ / (cos δ (1 − √(sin(φ+δ) sin φ / cos δ))²); P = ½ γ d² K_p, inclined at δ.
    for (phi, delta) in [(30.0, 10.0), (30.0, 20.0), (35.0, 25.0), (25.0, 15.0)] {
        let (p, dl) = (deg(phi), deg(delta));
        let root = ((p + dl).sin() * p.sin() / dl.cos()).sqrt();
        let kp = p.cos().powi(2) / (dl.cos() * (1.0 - root).powi(2));
        let s = soil(0.0, phi, delta);
        let (d, w) = (0.25, 1.0);
        let wg = wedge(&s, FRAC_PI_2, w, d, 0.0, Failure::TwoD).unwrap();
        let p_resultant = wg.draft_n() / (FRAC_PI_2 + dl).sin();
        let expected = 0.5 * s.unit_weight_n_m3 * d * d * kp * w;
        assert!(
            close(p_resultant, expected, 1e-7),
            "φ {phi}, δ {delta}: {p_resultant} vs {expected}"
        );
        assert!(close(wg.factors.n_gamma, 0.5 * kp, 1e-7));
    }
}

#[test]
fn cohesion_and_friction_limits_of_the_wide_wall() {
    let (d, w) = (0.35, 0.5);
    // c → 0: the cohesion term vanishes, the weight term stays.
    let frictional = wedge(&soil(0.0, 32.0, 0.0), FRAC_PI_2, w, d, 0.0, Failure::TwoD)
        .unwrap()
        .draft_n();
    let tiny_c = wedge(&soil(1e-6, 32.0, 0.0), FRAC_PI_2, w, d, 0.0, Failure::TwoD)
        .unwrap()
        .draft_n();
    assert!(close(tiny_c, frictional, 1e-6));
    // φ → 0: ½ γ d² w + 2 c d w (undrained clay against a smooth wall).
    let s = soil(3000.0, 0.0, 0.0);
    let clay = wedge(&s, FRAC_PI_2, w, d, 0.0, Failure::TwoD).unwrap();
    assert!(close(
        clay.draft_n(),
        0.5 * s.unit_weight_n_m3 * d * d * w + 2.0 * 3000.0 * d * w,
        1e-9
    ));
    let near_zero = wedge(
        &soil(3000.0, 1e-4, 0.0),
        FRAC_PI_2,
        w,
        d,
        0.0,
        Failure::TwoD,
    )
    .unwrap();
    assert!(close(near_zero.draft_n(), clay.draft_n(), 1e-3));
}

#[test]
fn draft_rises_with_cohesion_friction_depth_and_speed() {
    let tool = |s: &Soil, d: f64, v: f64| {
        wedge(s, deg(23.0), 0.16, d, v, Failure::Crescent)
            .unwrap()
            .draft_n()
    };
    let base = soil(1000.0, 32.0, 26.0);
    let h0 = tool(&base, 0.35, 5.0 / 3.6);
    let more_c = Soil {
        cohesion_pa: 1500.0,
        ..base
    };
    let more_phi = Soil {
        friction_angle_rad: deg(34.0),
        ..base
    };
    assert!(tool(&more_c, 0.35, 5.0 / 3.6) > h0);
    assert!(tool(&more_phi, 0.35, 5.0 / 3.6) > h0);
    assert!(tool(&base, 0.40, 5.0 / 3.6) > h0);
    assert!(tool(&base, 0.35, 7.0 / 3.6) > h0);
    assert!(tool(&base, 0.35, 3.0 / 3.6) < h0);
    // Speed enters through the inertia term only, ∝ v² at a fixed β.
    let still = wedge(&base, deg(23.0), 0.16, 0.35, 0.0, Failure::Crescent).unwrap();
    assert_eq!(still.inertia_draft_n, 0.0);
    // Side crescents add to the 2-D wedge of the same width.
    let flat = wedge(&base, deg(23.0), 0.16, 0.35, 0.0, Failure::TwoD).unwrap();
    assert!(still.draft_n() > flat.draft_n());
    // Along the depth sequence the draft keeps rising.
    let mut last = 0.0;
    for k in 1..=10 {
        let h = tool(&base, 0.05 * k as f64, 5.0 / 3.6);
        assert!(h > last);
        last = h;
    }
}

#[test]
fn the_minimum_over_beta_is_a_minimum() {
    let s = soil(1000.0, 33.0, 27.0);
    for (rake, failure) in [
        (23.0, Failure::Crescent),
        (77.0, Failure::Crescent),
        (45.0, Failure::TwoD),
    ] {
        let best = wedge(&s, deg(rake), 0.1, 0.3, 1.4, failure).unwrap();
        for db in [-0.02, -0.005, 0.005, 0.02] {
            let b = best.failure_angle_rad + db;
            if b > 0.0 && b < PI - deg(rake) - deg(27.0) - deg(33.0) {
                let other = wedge_at(&s, deg(rake), 0.1, 0.3, 1.4, failure, b);
                assert!(other.draft_n() >= best.draft_n() * (1.0 - 1e-12));
            }
        }
    }
}

#[test]
fn narrow_smooth_vertical_tine_in_clay_matches_the_hand_derived_crescent_force() {
    // α = 90°, δ = 0, φ = 0, weightless: N_c = 2 / sin 2β, m = cot β, N_a = sec² β, so
    // H(β) = c d (2 / sin 2β)(w + d (2 cot β + 1)/3) + ρ v² d sec²β (w + 0.6 d).
    let (c, w, d, rho, v) = (2000.0, 0.03, 0.25, 1300.0, 2.0);
    let s = Soil {
        unit_weight_n_m3: 0.0,
        density_kg_m3: rho,
        ..soil(c, 0.0, 0.0)
    };
    let h = |b: f64| {
        c * d * 2.0 / (2.0 * b).sin() * (w + d * (2.0 / b.tan() + 1.0) / 3.0)
            + rho * v * v * d / b.cos().powi(2) * (w + 0.6 * d)
    };
    let n = 200_000;
    let (b_best, h_best) = (1..n)
        .map(|k| {
            let b = FRAC_PI_2 * k as f64 / n as f64;
            (b, h(b))
        })
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .unwrap();
    let wg = wedge(&s, FRAC_PI_2, w, d, v, Failure::Crescent).unwrap();
    assert!(
        close(wg.draft_n(), h_best, 1e-8),
        "{} vs {h_best}",
        wg.draft_n()
    );
    assert!((wg.failure_angle_rad - b_best).abs() < 1e-4);
    let b = wg.failure_angle_rad;
    assert!(close(
        wg.inertia_draft_n,
        rho * v * v * d / b.cos().powi(2) * (w + 0.6 * d),
        1e-12
    ));
}

#[test]
fn very_wide_crescent_tool_tends_to_the_two_d_wedge() {
    let s = soil(1000.0, 30.0, 20.0);
    let per_width =
        |w: f64, f: Failure| wedge(&s, deg(45.0), w, 0.2, 0.0, f).unwrap().draft_n() / w;
    let flat = per_width(1.0, Failure::TwoD);
    assert!(close(per_width(1e4, Failure::Crescent), flat, 1e-3));
    assert!(per_width(0.05, Failure::Crescent) > 5.0 * flat);
}

#[test]
fn no_wedge_without_equilibrium_is_an_error() {
    let s = soil(1000.0, 50.0, 45.0);
    let e = wedge(&s, deg(90.0), 0.1, 0.3, 0.0, Failure::TwoD).unwrap_err();
    assert!(e.to_string().contains("equilibrium"), "{e}");
    let neg = Soil {
        cohesion_pa: -1.0,
        ..soil(0.0, 30.0, 10.0)
    };
    assert!(
        wedge(&neg, deg(45.0), 0.1, 0.3, 0.0, Failure::TwoD)
            .unwrap_err()
            .to_string()
            .contains("cohesion")
    );
}

#[test]
fn prandtl_factors_match_the_tables() {
    let (nc, nq) = prandtl_factors(0.0);
    assert!(close(nc, 2.0 + PI, 1e-12) && close(nq, 1.0, 1e-12));
    // Standard tabulated values (Prandtl–Reissner): φ = 30° → N_q 18.40, N_c 30.14;
    // φ = 20° → 6.40, 14.83.
    let (nc, nq) = prandtl_factors(deg(30.0));
    assert!(
        close(nq, 18.40, 1e-3) && close(nc, 30.14, 1e-3),
        "{nc} {nq}"
    );
    let (nc, nq) = prandtl_factors(deg(20.0));
    assert!(close(nq, 6.40, 1e-3) && close(nc, 14.83, 1e-3), "{nc} {nq}");
    let (nc_small, _) = prandtl_factors(1e-5);
    assert!(close(nc_small, 2.0 + PI, 1e-4));
}

fn two_layers() -> LayeredSoil {
    LayeredSoil {
        layers: vec![
            Layer {
                bottom_m: 0.26,
                cohesion_pa: 960.0,
                friction_angle_rad: deg(33.6),
                bulk_density_kg_m3: 1290.0,
                steel_friction: 0.57,
            },
            Layer {
                bottom_m: 0.35,
                cohesion_pa: 1180.0,
                friction_angle_rad: deg(30.1),
                bulk_density_kg_m3: 1430.0,
                steel_friction: 0.49,
            },
        ],
        adhesion_pa: 0.0,
        surcharge_pa: 0.0,
    }
}

#[test]
fn layer_averages_follow_the_stated_rules() {
    let s = two_layers();
    let eq = s.equivalent(0.35, [0.284, 0.35]).unwrap();
    let (a, b) = (0.26 / 0.35, 0.09 / 0.35);
    assert!(close(eq.cohesion_pa, a * 960.0 + b * 1180.0, 1e-12));
    let tan = a * deg(33.6).tan() + b * deg(30.1).tan();
    assert!(close(eq.friction_angle_rad, tan.atan(), 1e-12));
    // Wedge weight: ∫ρ(d − z)dz = 1290 (0.35·0.26 − 0.26²/2) + 1430 (0.35²/2 − 0.35·0.26 + 0.26²/2).
    let m = 1290.0 * (0.35 * 0.26 - 0.5 * 0.26 * 0.26)
        + 1430.0 * (0.5 * 0.35 * 0.35 - 0.35 * 0.26 + 0.5 * 0.26 * 0.26);
    assert!(close(
        eq.unit_weight_n_m3,
        2.0 * m * G / (0.35 * 0.35),
        1e-12
    ));
    assert!(close(eq.density_kg_m3, a * 1290.0 + b * 1430.0, 1e-12));
    // The foot's face lies in the pan: its μ.
    assert!(close(eq.interface_friction_rad, 0.49f64.atan(), 1e-12));
    // A uniform profile is its own average.
    let one = s.equivalent(0.2, [0.0, 0.2]).unwrap();
    assert!(close(one.unit_weight_n_m3, 1290.0 * G, 1e-12));
    assert!(close(one.cohesion_pa, 960.0, 1e-12));
    assert!(close(one.interface_friction_rad, 0.57f64.atan(), 1e-12));
    // δ is capped at φ.
    let mut rough = s.clone();
    rough.layers[0].steel_friction = 2.0;
    let capped = rough.equivalent(0.2, [0.0, 0.2]).unwrap();
    assert_eq!(capped.interface_friction_rad, capped.friction_angle_rad);
    // Too deep for the profile.
    assert!(
        s.equivalent(0.4, [0.0, 0.4])
            .unwrap_err()
            .to_string()
            .contains("350 mm")
    );
}

#[test]
fn lateral_force_integrates_each_layer_exactly() {
    let s = two_layers();
    let w = 0.03;
    let got = s.lateral_draft_n(w, 0.2, 0.35).unwrap();
    let mut want = 0.0;
    // Fine midpoint rule as the reference.
    let n = 20000;
    for k in 0..n {
        let z = 0.2 + 0.15 * (k as f64 + 0.5) / n as f64;
        let l = if z < 0.26 { &s.layers[0] } else { &s.layers[1] };
        let (nc, nq) = prandtl_factors(l.friction_angle_rad);
        let k0 = 1.0 - l.friction_angle_rad.sin();
        want += w * (l.cohesion_pa * nc + k0 * s.overburden_pa(z) * nq) * 0.15 / n as f64;
    }
    assert!(close(got, want, 1e-6), "{got} vs {want}");
    assert_eq!(s.lateral_draft_n(w, 0.3, 0.3).unwrap(), 0.0);
    assert!(close(
        s.overburden_pa(0.35),
        (1290.0 * 0.26 + 1430.0 * 0.09) * G,
        1e-12
    ));
}

#[test]
fn critical_depth_splits_a_narrow_tine_and_spares_a_wide_foot() {
    let s = two_layers();
    let narrow = Element {
        width_m: 0.03,
        rake_rad: deg(78.0),
        depth_m: 0.33,
        face_m: [0.0, 0.33],
        critical_depth_m: 0.18,
    };
    let f = element_force(&s, &narrow, 1.4, Failure::Crescent).unwrap();
    assert_eq!(f.crescent_depth_m, 0.18);
    assert!(f.lateral_draft_n > 0.0);
    let all_crescent = Element {
        critical_depth_m: 1.0,
        ..narrow
    };
    let g = element_force(&s, &all_crescent, 1.4, Failure::Crescent).unwrap();
    assert_eq!(g.lateral_draft_n, 0.0);
    assert_eq!(g.crescent_depth_m, 0.33);
    // For this narrow tine the lateral mechanism is the cheaper one below 0.18 m.
    assert!(f.draft_n() < g.draft_n());
    // Draft components add up.
    assert!(close(
        f.draft_n(),
        f.crescent_draft_n + f.lateral_draft_n + f.inertia_draft_n,
        1e-15
    ));
}

#[test]
fn outline_gives_chord_rake_depths_and_faces() {
    // Foot of the edge 36 mm ahead of the vertical upper part, 330 mm deep; vertical from
    // 100 mm depth up.
    let edge = [[0.036, -0.33], [0.0, -0.1], [0.0, 0.0], [0.0, 0.2]];
    let t = Subsoiler::from_outline(&edge, 0.03, 0.16, 0.17, deg(23.0), 0.35, 6.0).unwrap();
    assert!(close(t.shank.rake_rad, (0.33f64).atan2(0.036), 1e-12));
    assert!(close(t.shank.depth_m, 0.33, 1e-12));
    assert!(close(t.shank.critical_depth_m, 0.18, 1e-12));
    assert!(close(
        t.foot.face_m[0],
        0.35 - 0.17 * deg(23.0).sin(),
        1e-12
    ));
    assert!(close(t.foot.critical_depth_m, 0.96, 1e-12));
    let above = [[0.0, 0.01], [0.0, 0.2]];
    assert!(Subsoiler::from_outline(&above, 0.03, 0.16, 0.17, 0.4, 0.35, 6.0).is_err());
    let short = [[0.0, -0.3], [0.0, -0.1]];
    assert!(Subsoiler::from_outline(&short, 0.03, 0.16, 0.17, 0.4, 0.35, 6.0).is_err());
}

#[test]
fn subsoiler_estimates_bracket_and_rise_with_speed() {
    let s = two_layers();
    let edge = [
        [-0.035, -0.331],
        [-0.108, -0.101],
        [-0.108, 0.0],
        [-0.108, 0.2],
    ];
    let t = Subsoiler::from_outline(&edge, 0.03, 0.16, 0.17, deg(23.0), 0.35, 6.0).unwrap();
    let mut last = 0.0;
    for v in [3.0, 5.0, 7.0] {
        let f = subsoiler_force(&s, &t, v / 3.6).unwrap();
        assert!(f.superposed_draft_n > f.foot_only_draft_n);
        assert!(f.foot_only_draft_n > last);
        last = f.foot_only_draft_n;
        // The 23° foot pulls the tool down.
        assert!(f.foot.vertical_n() < 0.0);
        assert_eq!(f.foot.lateral_draft_n, 0.0);
    }
}
