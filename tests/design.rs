//! Design files → meshes: watertightness, volumes, side areas, claw edge, grooves, STL, errors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use subsoil::dem::mesh::{TriMesh, Vec3};
use subsoil::design::claw::claw_y;
use subsoil::design::{
    Design, DesignVariable, EdgeSpec, ParametricDesign, build_mesh, layout, load_design, summary,
};

const MIN_AREA: f64 = 1e-10; // m² (1e-4 mm²)

fn design_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("designs")
        .join(name)
}

fn load(name: &str) -> Design {
    load_design(&design_path(name)).expect("shipped design loads")
}

fn parametric(d: &Design) -> ParametricDesign {
    match d {
        Design::Parametric(p) => p.clone(),
        Design::Stl(_) => panic!("expected a parametric design"),
    }
}

fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("subsoil_design_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn assert_clean(mesh: &TriMesh, what: &str) {
    let topo = mesh.topology(MIN_AREA);
    assert!(topo.is_watertight(), "{what}: {topo:?}");
    assert!(
        mesh.signed_volume() > 0.0,
        "{what}: volume {}",
        mesh.signed_volume()
    );
}

#[test]
fn shipped_designs_mesh_closed_outward_and_small() {
    for name in ["css.json", "cbsh.json", "cbsa.json"] {
        let d = load(name);
        let mesh = build_mesh(&d).expect("mesh");
        assert_clean(&mesh, name);
        assert!(mesh.len() < 30_000, "{name}: {} triangles", mesh.len());
        let (lo, hi) = mesh.bounding_box();
        assert!(
            (lo.z + d.working_depth_m()).abs() < 1e-12,
            "{name}: lowest point {}",
            lo.z
        );
        assert!(hi.z > 0.1, "{name}: shank must rise above the soil surface");
        assert!(
            lo.y.abs() > 0.07 && (lo.y + hi.y).abs() < 1e-12,
            "{name}: symmetric about y = 0"
        );
    }
    assert_eq!(load("css.json").name(), "CSS");
    assert_eq!(load("cbsh.json").name(), "CBSH");
    assert_eq!(load("cbsa.json").name(), "CBSA");
}

#[test]
fn positive_controls_are_css_with_one_dimension_changed() {
    // designs/controls/ (docs/validation.md#positive-controls): each file is CSS but for its
    // name, note and the one value its name says, and meshes clean.
    let css: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(design_path("css.json")).unwrap()).unwrap();
    let mut seen = 0;
    for (file, path, value) in [
        ("css-depth-250.json", "/working_depth_mm", 250.0),
        ("css-depth-300.json", "/working_depth_mm", 300.0),
        ("css-depth-400.json", "/working_depth_mm", 400.0),
        ("css-width-120.json", "/tine/width_mm", 120.0),
        ("css-width-200.json", "/tine/width_mm", 200.0),
        ("css-lift-17.json", "/tine/lift_angle_deg", 17.0),
        ("css-lift-29.json", "/tine/lift_angle_deg", 29.0),
    ] {
        let full = design_path("controls").join(file);
        let mut d: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&full).unwrap()).unwrap();
        assert_eq!(
            d.pointer(path).and_then(|v| v.as_f64()),
            Some(value),
            "{file}"
        );
        *d.pointer_mut(path).unwrap() = css.pointer(path).unwrap().clone();
        d["name"] = css["name"].clone();
        d["note"] = css["note"].clone();
        assert_eq!(d, css, "{file} differs from CSS elsewhere");
        let design = load_design(&full).expect("control loads");
        assert_clean(&build_mesh(&design).expect("mesh"), file);
        seen += 1;
    }
    // Every design file there is checked (plan.json is the plan, not a design).
    let files = std::fs::read_dir(design_path("controls"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("css-")
        })
        .count();
    assert_eq!(files, seen, "every control file is checked");
    assert!(design_path("controls").join("plan.json").exists());
}

/// Blunt edge (bevel 0): shank volume = side area × thickness − grooves, tine = prism.
fn analytic_volume(d: &Design) -> f64 {
    let p = parametric(d);
    let lay = layout(d).expect("layout");
    let t = p.shank.thickness_mm * 1e-3;
    let grooves: f64 = lay
        .grooves
        .iter()
        .map(|g| 2.0 * g.width() * g.length() * lay.groove_depth)
        .sum();
    let tine = 0.5 * p.tine.width_mm * p.tine.length_mm * p.tine.thickness_mm * 1e-9;
    lay.profile.side_area() * t - grooves + tine
}

#[test]
fn blunt_shank_volume_equals_analytic_with_and_without_grooves() {
    for name in ["css.json", "cbsa.json"] {
        let mut p = parametric(&load(name));
        p.shank.bevel_mm = 0.0;
        let d = Design::Parametric(p);
        let mesh = build_mesh(&d).expect("mesh");
        assert_clean(&mesh, name);
        let want = analytic_volume(&d);
        let got = mesh.signed_volume();
        assert!(
            ((got - want) / want).abs() < 1e-6,
            "{name}: volume {got} vs analytic {want}"
        );
    }
}

#[test]
fn bionic_shanks_keep_the_css_side_area() {
    let css = layout(&load("css.json")).expect("css").profile.side_area();
    for name in ["cbsh.json", "cbsa.json"] {
        let mut d = load(name);
        for scale in [0.8, 1.0, 1.2] {
            d.set_variable(DesignVariable::EdgeScale, scale)
                .expect("edge_scale in range");
            let a = layout(&d).expect("layout").profile.side_area();
            assert!(
                ((a - css) / css).abs() < 0.01,
                "{name} scale {scale}: {a} vs CSS {css}"
            );
            // The claw edge does narrow the lower shank, so the rear had to move back.
            assert!(layout(&d).expect("layout").profile.rear_offset > 0.0);
        }
    }
}

/// Inverse of the documented claw mapping: for each edge-line vertex between foot and top,
/// solve its chord parameter for the pixel, and compare the bulge.
fn check_claw_edge(d: &Design) {
    let p = parametric(d);
    let EdgeSpec::BadgerClaw {
        edge_scale,
        px_range,
        top_above_surface_mm,
    } = p.edge
    else {
        panic!("claw design expected")
    };
    let mesh = build_mesh(d).expect("mesh");
    let top_z = top_above_surface_mm * 1e-3;
    // The tine's tip also lies on y = 0: keep only the shank's edge line.
    let foot_z = layout(d).expect("layout").profile.foot.y;
    let mut edge: Vec<Vec3> = mesh
        .vertices
        .iter()
        .filter(|v| v.y == 0.0 && v.z <= top_z + 1e-12 && v.z >= foot_z - 1e-12)
        .copied()
        .collect();
    edge.sort_by(|a, b| a.z.total_cmp(&b.z));
    let foot = edge[0];
    let top = *edge.last().expect("top vertex");
    assert!((top.z - top_z).abs() < 1e-12, "edge top at {} m", top.z);
    assert!(edge.len() > 30, "only {} edge vertices", edge.len());
    let c = |x: f64| (x, claw_y(x));
    let (c0, c1) = (c(px_range[0]), c(px_range[1]));
    let q = (c1.0 - c0.0, c1.1 - c0.1);
    let qn = (q.0 * q.0 + q.1 * q.1).sqrt();
    let chord = top - foot;
    let k = chord.norm() / qn;
    let e = chord / chord.norm();
    let rear = Vec3::new(-e.z, 0.0, e.x); // rearward normal (x < 0) for an edge rising rearward
    assert!(rear.x < 0.0);
    let t_of = |x: f64| ((x - c0.0) * q.0 + (claw_y(x) - c0.1) * q.1) / (qn * qn);
    let h_of = |x: f64| ((x - c0.0) * q.1 - (claw_y(x) - c0.1) * q.0) / qn;
    // The claw lies on one side of its chord; the documented map puts that side rearward.
    let side = h_of(0.5 * (px_range[0] + px_range[1])).signum();
    let mut max_err: f64 = 0.0;
    for v in &edge {
        let r = v - foot;
        let t = r.dot(&e) / chord.norm();
        let h = r.dot(&rear);
        let (mut lo, mut hi) = (px_range[0], px_range[1]);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if t_of(mid) < t { lo = mid } else { hi = mid }
        }
        let want = edge_scale * k * side * h_of(0.5 * (lo + hi));
        max_err = max_err.max((h - want).abs());
    }
    assert!(max_err < 1e-7, "edge off the scaled claw by {max_err} m");
    // The bulge is real: some vertex sits well off the chord.
    let bulge = edge
        .iter()
        .map(|v| (v - foot).dot(&rear))
        .fold(0.0, f64::max);
    assert!(bulge > 0.02 * edge_scale, "bulge {bulge} m");
}

#[test]
fn leading_edge_lies_on_the_scaled_claw_polynomial() {
    let mut d = load("cbsa.json");
    check_claw_edge(&d);
    d.set_variable(DesignVariable::EdgeScale, 1.15)
        .expect("edge_scale");
    check_claw_edge(&d);
}

/// Groove floors found in the mesh: triangles lying on y = t/2 − depth, grouped by shared vertices.
fn measured_floors(mesh: &TriMesh, y_floor: f64) -> Vec<Vec<Vec3>> {
    let on = |i: u32| (mesh.vertices[i as usize].y - y_floor).abs() < 1e-12;
    let tris: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&i| on(i)))
        .copied()
        .collect();
    let mut group: HashMap<u32, usize> = HashMap::new();
    let mut floors: Vec<Vec<u32>> = Vec::new();
    for t in &tris {
        let found = t.iter().find_map(|i| group.get(i).copied());
        let g = found.unwrap_or_else(|| {
            floors.push(Vec::new());
            floors.len() - 1
        });
        for &i in t {
            if group.insert(i, g).is_none() {
                floors[g].push(i);
            }
        }
    }
    floors
        .iter()
        .map(|f| f.iter().map(|&i| mesh.vertices[i as usize]).collect())
        .collect()
}

#[test]
fn grooves_measured_from_the_mesh_match_the_file() {
    for (name, step_deg) in [("cbsh.json", 0.0), ("cbsa.json", 3.0)] {
        let d = load(name);
        let p = parametric(&d);
        let g = p.grooves.clone().expect("grooves");
        let mesh = build_mesh(&d).expect("mesh");
        let y_floor = (0.5 * p.shank.thickness_mm - g.depth_mm) * 1e-3;
        let mut floors = measured_floors(&mesh, y_floor);
        assert_eq!(
            measured_floors(&mesh, -y_floor).len(),
            floors.len(),
            "{name}: both faces grooved"
        );
        assert_eq!(floors.len(), summary(&d, &mesh).groove_count, "{name}");
        assert!(floors.len() >= 8, "{name}: {} grooves", floors.len());
        floors.sort_by(|a, b| a[0].z.total_cmp(&b[0].z));
        // Leading edge line (y = 0), ordered upward.
        let foot_z = layout(&d).expect("layout").profile.foot.y;
        let mut edge: Vec<Vec3> = mesh
            .vertices
            .iter()
            .filter(|v| v.y == 0.0 && v.z >= foot_z - 1e-12)
            .copied()
            .collect();
        edge.sort_by(|a, b| a.z.total_cmp(&b.z));
        let mut starts = Vec::new();
        for (k, f) in floors.iter().enumerate() {
            assert_eq!(f.len(), 4, "{name}: groove floor is a rectangle");
            // Sort corners: the two long sides give the axis; the short side the width.
            let mut e: Vec<(f64, Vec3, Vec3)> = Vec::new();
            for i in 0..4 {
                for j in i + 1..4 {
                    e.push(((f[j] - f[i]).norm(), f[i], f[j]));
                }
            }
            e.sort_by(|a, b| a.0.total_cmp(&b.0));
            let width = e[0].0;
            assert!(
                (width - g.width_mm * 1e-3).abs() < 1e-9,
                "{name}: width {width}"
            );
            let (a, b) = (e[2].1, e[2].2); // a long side (sides sort before the diagonals)
            let dir = if a.x > b.x { a - b } else { b - a }; // pointing forward
            let angle = (-dir.z).atan2(dir.x).to_degrees(); // rising rearward = positive
            let want = k as f64 * step_deg;
            assert!(
                (angle - want).abs() < 1e-6,
                "{name}: groove {k} at {angle}°, want {want}°"
            );
            // Axis: midpoints of the two short sides.
            let c: Vec3 = f.iter().sum::<Vec3>() / 4.0;
            let axis = dir / dir.norm();
            // Arc length where the axis meets the leading edge.
            let mut s = 0.0;
            let mut hit = None;
            for w in edge.windows(2) {
                let (p0, p1) = (w[0], w[1]);
                let seg = p1 - p0;
                // Solve c + λ axis = p0 + μ seg in x–z.
                let det = axis.x * (-seg.z) - axis.z * (-seg.x);
                if det.abs() > 1e-15 {
                    let r = p0 - c;
                    let mu = (axis.x * r.z - axis.z * r.x) / det;
                    if (0.0..=1.0).contains(&mu) {
                        hit = Some(s + mu * seg.norm());
                        break;
                    }
                }
                s += seg.norm();
            }
            starts.push(hit.expect("groove axis meets the leading edge"));
        }
        for w in starts.windows(2) {
            let gap = w[1] - w[0];
            assert!(
                (gap - g.spacing_mm * 1e-3).abs() < 1e-7,
                "{name}: start gap {gap} m"
            );
        }
    }
}

fn random_design(rng: &mut ChaCha8Rng, base: &ParametricDesign) -> ParametricDesign {
    let mut p = base.clone();
    p.working_depth_mm = rng.random_range(250.0..400.0);
    p.shank.thickness_mm = rng.random_range(20.0..40.0);
    p.shank.width_mm = rng.random_range(60.0..90.0);
    p.shank.arc_radius_mm = rng.random_range(300.0..500.0);
    p.shank.arc_angle_deg = rng.random_range(25.0..40.0);
    p.shank.height_above_surface_mm = rng.random_range(150.0..250.0);
    p.shank.bevel_mm = rng.random_range(0.0..20.0);
    p.tine.width_mm = rng.random_range(120.0..200.0);
    p.tine.length_mm = rng.random_range(170.0..220.0);
    p.tine.lift_angle_deg = rng.random_range(18.0..28.0);
    p.tine.thickness_mm = rng.random_range(6.0..10.0);
    p.tine.lead_mm = rng.random_range(35.0..50.0);
    if rng.random_bool(0.25) {
        p.edge = EdgeSpec::Arc;
    } else if let EdgeSpec::BadgerClaw { edge_scale, .. } = &mut p.edge {
        *edge_scale = rng.random_range(0.8..1.2);
    }
    if let Some(g) = &mut p.grooves {
        g.spacing_mm = rng.random_range(8.0..25.0);
        g.angle_step_deg = rng.random_range(0.0..6.0);
        g.width_mm = rng.random_range(3.0f64..6.0).min(0.6 * g.spacing_mm);
        g.depth_mm = rng.random_range(1.0..3.0);
        let lo = rng.random_range(90.0..150.0);
        g.band_mm = [lo, lo + rng.random_range(80.0..180.0)];
    }
    p
}

#[test]
fn random_valid_parameter_sets_mesh_watertight() {
    let base = parametric(&load("cbsa.json"));
    let mut rng = ChaCha8Rng::seed_from_u64(20250306);
    let (mut valid, mut tries) = (0, 0);
    while valid < 20 && tries < 80 {
        tries += 1;
        let p = random_design(&mut rng, &base);
        let json = serde_json::to_string(&p).expect("serialises");
        let d = Design::Parametric(p);
        let Ok(mesh) = build_mesh(&d) else { continue };
        valid += 1;
        let topo = mesh.topology(MIN_AREA);
        assert!(topo.is_watertight(), "{json}: {topo:?}");
        assert!(mesh.signed_volume() > 0.0, "{json}");
        assert!(mesh.len() < 30_000, "{json}: {} triangles", mesh.len());
        let (lo, _) = mesh.bounding_box();
        assert!(
            (lo.z + d.working_depth_m()).abs() < 1e-9,
            "{json}: lowest point {}",
            lo.z
        );
    }
    assert!(
        valid >= 20,
        "only {valid} of {tries} random designs were valid"
    );
}

#[test]
fn stl_write_read_round_trip_and_stl_design_form() {
    let dir = scratch_dir("stl");
    let d = load("cbsa.json");
    let mesh = build_mesh(&d).expect("mesh");
    let stl = dir.join("cbsa.stl");
    subsoil::io::stl::write_stl(&stl, &mesh, 1000.0).expect("write");
    let back = subsoil::io::stl::read_stl(&stl, 1e-3).expect("read");
    assert_eq!(back.len(), mesh.len());
    assert_eq!(back.vertices.len(), mesh.vertices.len());
    let (v0, v1) = (mesh.signed_volume(), back.signed_volume());
    assert!(((v1 - v0) / v0).abs() < 1e-5, "volume {v0} → {v1}");
    assert!(back.topology(MIN_AREA).is_watertight());
    // The user-CAD form reads it back with unit and placement.
    let json = r#"{"name": "mine", "stl": {"path": "cbsa.stl", "unit_mm": 1.0, "translate_mm": [10, 0, -5],
            "require_closed": true}, "working_depth_mm": 355}"#;
    let file = dir.join("mine.json");
    std::fs::write(&file, json).expect("write design");
    let user = load_design(&file).expect("STL design loads");
    assert_eq!(user.name(), "mine");
    assert!((user.working_depth_m() - 0.355).abs() < 1e-12);
    let m2 = build_mesh(&user).expect("mesh");
    let (lo0, _) = back.bounding_box();
    let (lo2, _) = m2.bounding_box();
    assert!((lo2 - lo0 - Vec3::new(0.01, 0.0, -0.005)).norm() < 1e-9);
    let s = summary(&user, &m2);
    let sp = summary(&d, &mesh);
    assert!(((s.volume_mm3 - sp.volume_mm3) / sp.volume_mm3).abs() < 1e-5);
    assert!(
        user.clone()
            .set_variable(DesignVariable::SpacingMm, 12.0)
            .is_err()
    );
    // A mesh with a hole is refused where closure is required.
    let mut open = back.clone();
    open.triangles.pop();
    subsoil::io::stl::write_stl(&dir.join("open.stl"), &open, 1000.0).expect("write");
    std::fs::write(
        &file,
        r#"{"name": "holey", "stl": {"path": "open.stl", "unit_mm": 1.0}}"#,
    )
    .expect("write");
    let err = load_design(&file)
        .expect_err("open mesh refused")
        .to_string();
    assert!(err.contains("stl.require_closed"), "{err}");
    std::fs::write(
        &file,
        r#"{"name": "none", "stl": {"path": "missing.stl", "unit_mm": 1.0}}"#,
    )
    .expect("write");
    let err = load_design(&file).expect_err("missing STL").to_string();
    assert!(err.contains("missing.stl"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn design_round_trips_through_json_and_variables_apply() {
    let dir = scratch_dir("roundtrip");
    for name in ["css.json", "cbsh.json", "cbsa.json"] {
        let d = load(name);
        let out = dir.join(name);
        d.save(&out).expect("save");
        let again = load_design(&out).expect("reload");
        assert_eq!(again, d, "{name}");
        let original: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(design_path(name)).expect("read"))
                .expect("json");
        assert_eq!(
            serde_json::to_value(&again).expect("value"),
            original,
            "{name}: same JSON form"
        );
    }
    let mut d = load("cbsa.json");
    assert_eq!(d.variable(DesignVariable::AngleStepDeg).expect("var"), 3.0);
    d.set_variable(DesignVariable::AngleStepDeg, 5.0)
        .expect("set");
    d.set_variable(DesignVariable::SpacingMm, 20.0)
        .expect("set");
    assert_eq!(d.variable(DesignVariable::AngleStepDeg).expect("var"), 5.0);
    assert_eq!(d.variable(DesignVariable::SpacingMm).expect("var"), 20.0);
    let mesh = build_mesh(&d).expect("mesh");
    assert!(mesh.topology(MIN_AREA).is_watertight());
    let out = dir.join("best.json");
    d.save(&out).expect("save");
    assert_eq!(
        load_design(&out)
            .expect("reload")
            .variable(DesignVariable::SpacingMm)
            .expect("var"),
        20.0
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn error_for(edit: impl Fn(&mut serde_json::Value), base: &str) -> String {
    let dir = scratch_dir("bad");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(design_path(base)).expect("read"))
            .expect("json");
    edit(&mut v);
    let file = dir.join(format!("bad_{}.json", rand::random::<u32>()));
    std::fs::write(&file, v.to_string()).expect("write");
    let err = load_design(&file).expect_err("must be refused").to_string();
    assert!(
        err.contains(&file.display().to_string()),
        "error names the file: {err}"
    );
    std::fs::remove_file(&file).ok();
    err
}

#[test]
fn bad_inputs_give_errors_naming_the_field() {
    let e = error_for(|v| v["shank"]["thickness_mm"] = (-30.0).into(), "css.json");
    assert!(e.contains("shank.thickness_mm"), "{e}");
    let e = error_for(|v| v["tine"]["length_mm"] = 0.0.into(), "css.json");
    assert!(e.contains("tine.length_mm"), "{e}");
    let e = error_for(|v| v["grooves"]["width_mm"] = 16.0.into(), "cbsh.json");
    assert!(e.contains("grooves.width_mm"), "{e}");
    let e = error_for(
        |v| v["grooves"]["band_mm"] = serde_json::json!([120.0, 900.0]),
        "cbsa.json",
    );
    assert!(e.contains("grooves.band_mm"), "{e}");
    let e = error_for(
        |v| v["grooves"]["band_mm"] = serde_json::json!([-50.0, 200.0]),
        "cbsa.json",
    );
    assert!(e.contains("grooves.band_mm"), "{e}");
    let e = error_for(|v| v["edge"]["edge_scale"] = (-1.0).into(), "cbsa.json");
    assert!(e.contains("edge.edge_scale"), "{e}");
    let e = error_for(|v| v["shank"]["thicknes_mm"] = 30.0.into(), "css.json");
    assert!(e.contains("thicknes_mm"), "unknown field named: {e}");
    let e = error_for(
        |v| v["edge"] = serde_json::json!({"type": "spline"}),
        "css.json",
    );
    assert!(e.contains("spline"), "{e}");
    // Design variables.
    let mut css = load("css.json");
    let e = css
        .set_variable(DesignVariable::EdgeScale, 1.1)
        .expect_err("CSS has no claw")
        .to_string();
    assert!(e.contains("edge_scale"), "{e}");
    let e = css
        .set_variable(DesignVariable::AngleStepDeg, 2.0)
        .expect_err("CSS has no grooves")
        .to_string();
    assert!(e.contains("angle_step_deg"), "{e}");
    let mut cbsa = load("cbsa.json");
    let e = "groove_angle"
        .parse::<DesignVariable>()
        .expect_err("unknown")
        .to_string();
    assert!(e.contains("groove_angle"), "{e}");
    let e = cbsa
        .set_variable(DesignVariable::SpacingMm, 4.0)
        .expect_err("narrower than the grooves")
        .to_string();
    assert!(e.contains("grooves.width_mm"), "{e}");
    assert_eq!(
        cbsa.variable(DesignVariable::SpacingMm).expect("unchanged"),
        15.0
    );
    let e = load_design(Path::new("/nonexistent/design.json"))
        .expect_err("missing")
        .to_string();
    assert!(e.contains("/nonexistent/design.json"), "{e}");
}
