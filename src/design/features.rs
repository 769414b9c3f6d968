//! The design features a soil model must resolve: thicknesses, groove widths and depths, the
//! ridges between grooves. A feature smaller than a grain's diameter is below the DEM's
//! resolution: the grains bridge it, and what it does to the draft cannot be simulated at that
//! grain size (`docs/validation.md#feature-size`).

use super::Design;
use serde::Serialize;

/// One dimension of a design that the soil has to resolve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Feature {
    /// What it is ("groove width", "tine thickness", ...).
    pub name: &'static str,
    /// Its size, mm.
    pub size_mm: f64,
}

/// The features of `design` (none known for an STL tool).
pub fn features(design: &Design) -> Vec<Feature> {
    let Design::Parametric(p) = design else {
        return Vec::new();
    };
    let mut f = vec![
        Feature {
            name: "shank thickness",
            size_mm: p.shank.thickness_mm,
        },
        Feature {
            name: "tine thickness",
            size_mm: p.tine.thickness_mm,
        },
    ];
    if p.shank.bevel_mm > 0.0 {
        f.push(Feature {
            name: "shank bevel",
            size_mm: p.shank.bevel_mm,
        });
    }
    if let Some(g) = &p.grooves {
        f.push(Feature {
            name: "groove width",
            size_mm: g.width_mm,
        });
        f.push(Feature {
            name: "groove depth",
            size_mm: g.depth_mm,
        });
        f.push(Feature {
            name: "ridge between grooves",
            size_mm: g.spacing_mm - g.width_mm,
        });
    }
    f
}

/// The features of `design` smaller than a grain of diameter `grain_diameter_mm`.
pub fn unresolved(design: &Design, grain_diameter_mm: f64) -> Vec<Feature> {
    features(design)
        .into_iter()
        .filter(|f| f.size_mm < grain_diameter_mm)
        .collect()
}

/// "groove width 5 mm, groove depth 2.5 mm", for warnings and reports.
pub fn describe(features: &[Feature]) -> String {
    features
        .iter()
        .map(|f| format!("{} {} mm", f.name, f.size_mm))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::load_design;
    use std::path::Path;

    fn design(name: &str) -> Design {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        load_design(&root.join(format!("designs/{name}.json"))).unwrap()
    }

    #[test]
    fn the_bionic_grooves_are_below_a_4_mm_radius_grain() {
        // 8 mm grains: the 5 mm wide, 2.5 mm deep grooves are not resolved; the 8 mm tine is
        // (not smaller than a grain); the 10 mm ridges are.
        let cbsa = design("cbsa");
        let names: Vec<&str> = unresolved(&cbsa, 8.0).iter().map(|f| f.name).collect();
        assert_eq!(names, ["groove width", "groove depth"]);
        // 20 mm grains (quick) miss the tine and the ridges too.
        let coarse: Vec<&str> = unresolved(&cbsa, 20.0).iter().map(|f| f.name).collect();
        assert_eq!(
            coarse,
            [
                "tine thickness",
                "shank bevel",
                "groove width",
                "groove depth",
                "ridge between grooves"
            ]
        );
        assert_eq!(
            describe(&unresolved(&cbsa, 8.0)),
            "groove width 5 mm, groove depth 2.5 mm"
        );
        // CSS has no grooves: at 8 mm nothing is below a grain.
        assert!(unresolved(&design("css"), 8.0).is_empty());
    }
}
