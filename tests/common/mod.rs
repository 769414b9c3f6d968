//! Helpers shared by the integration tests that drive the `subsoil` binary.

use std::path::{Path, PathBuf};

/// The project root (settings files, designs).
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// An empty scratch folder `subsoil-<group>-<name>-<pid>` under the system's temporary folder.
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("subsoil-{group}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// CBSA scaled down to the `tiny` bin (100 mm deep) under `name`, with its grooves or without.
pub fn small_cbsa(name: &str, grooves: bool) -> serde_json::Value {
    let text = std::fs::read_to_string(root().join("designs/cbsa.json")).unwrap();
    let mut d: serde_json::Value = serde_json::from_str(&text).unwrap();
    d["name"] = name.into();
    d["working_depth_mm"] = 100.0.into();
    d["shank"] = serde_json::json!({ "thickness_mm": 16.0, "width_mm": 25.0, "arc_radius_mm": 80.0,
        "arc_angle_deg": 20.0, "height_above_surface_mm": 40.0, "bevel_mm": 5.0 });
    d["tine"] = serde_json::json!({ "width_mm": 80.0, "length_mm": 60.0, "lift_angle_deg": 23.0,
        "thickness_mm": 5.0, "lead_mm": 8.0 });
    d["edge"]["top_above_surface_mm"] = 20.0.into();
    if grooves {
        d["grooves"]["band_mm"] = serde_json::json!([30.0, 90.0]);
    } else {
        d.as_object_mut().unwrap().remove("grooves");
    }
    d
}
