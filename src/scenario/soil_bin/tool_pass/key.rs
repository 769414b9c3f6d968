//! A pass's content key: what a finished or half-done pass is matched by before it is reused.

use super::*;

/// The fingerprint of everything a pass's result depends on ([`pass_inputs`]): what a
/// finished or half-done pass is matched by before it is reused. Stored as its hex text.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PassKey(pub(super) String);

impl std::fmt::Display for PassKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The content key of a pass (hex): a fingerprint of every input that changes its result —
/// the bed's state bit for bit, its simulation's configuration and materials, the preset's
/// values and pass settings (not its name or note: two presets with the same values share
/// their passes), the seed, the tool's name (its result reports it), triangles, working depth
/// and the speed. A finished or half-done pass is reused only when its key matches, so that
/// an edited design or preset or a rebuilt bed runs again.
pub fn pass_inputs(
    bed: &Bed,
    pass: &PassSettings,
    design_name: &str,
    mesh: &TriMesh,
    working_depth_m: f64,
    speed_kmh: f64,
) -> PassKey {
    let mut h = crate::dem::Fingerprint::default();
    h.bytes(b"pass v2");
    h.bytes(&bed.sim.state_hash().to_le_bytes());
    let preset = BinPreset {
        note: String::new(),
        soil_model: String::new(),
        ..bed.spec.preset.clone()
    };
    // serde_json writes maps sorted by key and floats exactly: the text is canonical.
    let content = serde_json::json!({
        "config": bed.sim.config(),
        "materials": bed.sim.materials(),
        "preset": preset,
        // Settings of mechanisms this build does not have: null, as in every key made.
        "sleep": null,
        "active_window": null,
        "pass_time_step_fraction": pass.time_step_fraction,
        "rolling_model": pass.rolling_model.unwrap_or(bed.sim.config().rolling_model),
    });
    let mut content = content;
    // Added only when set, so that every pass run to its travel limit keeps its key.
    if !bed.sim.config().tangential_model.is_default() {
        content["tangential_model"] = serde_json::json!(bed.sim.config().tangential_model);
    }
    if let Some(u) = pass.until_steady {
        content["until_steady"] = serde_json::json!(u);
    }
    if let Some(wall) = pass.symmetry {
        content["symmetry_plane"] = serde_json::json!({
            "half_bed": "pressed onto the plane",
            "wall": wall,
        });
        // Only when set, so that every half-bin pass keeps its key.
        if let Some(s) = pass.slab_width {
            content["symmetry_plane"]["slab_width_m"] = serde_json::json!(s);
        }
    }
    if let Some(g) = pass.soil_steel_surface_energy {
        content["pass_soil_steel_surface_energy_j_m2"] = serde_json::json!(g);
    }
    h.bytes(content.to_string().as_bytes());
    h.bytes(&bed.seed.to_le_bytes());
    hash_tool(&mut h, design_name, mesh, working_depth_m, speed_kmh);
    PassKey(format!("{:016x}", h.value()))
}

/// Adds the tool, its depth and the speed to a pass key.
fn hash_tool(
    h: &mut crate::dem::Fingerprint,
    design_name: &str,
    mesh: &TriMesh,
    working_depth_m: f64,
    speed_kmh: f64,
) {
    h.bytes(design_name.as_bytes());
    mesh.vertices.iter().for_each(|v| h.vec3(v));
    for t in &mesh.triangles {
        t.iter().for_each(|i| h.bytes(&i.to_le_bytes()));
    }
    h.f64(working_depth_m);
    h.f64(speed_kmh);
}

/// What a case folder's finished pass is matched by ([`super::outputs::finished_case`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PassIdentity {
    /// [`pass_inputs`].
    pub key: PassKey,
    /// The preset the pass runs under (its result reports it).
    pub preset: String,
}

/// The [`PassIdentity`] of a pass of `mesh` on `bed`.
pub fn pass_identity(
    bed: &Bed,
    pass: &PassSettings,
    design_name: &str,
    mesh: &TriMesh,
    working_depth_m: f64,
    speed_kmh: f64,
) -> PassIdentity {
    PassIdentity {
        key: pass_inputs(bed, pass, design_name, mesh, working_depth_m, speed_kmh),
        preset: bed.spec.name.clone(),
    }
}
