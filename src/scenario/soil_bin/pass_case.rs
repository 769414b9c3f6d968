//! A tool pass as a case of the one result cache (`crate::experiment::cache`, kind `pass`):
//! keyed by its content ([`pass_inputs`]), holding its summary and force records. The
//! comparison, a single `till` and the design search read and fill the same cache, so a pass
//! any of them ran — CSS at 5 km/h on a preset's bed, say — is not run again by another.

use super::bed::Bed;
use super::spec::PassSettings;
use super::tool_pass::{
    ForceSample, PassEvent, PassKey, TillOutcome, TillResult, pass_inputs, run_tool_pass,
};
use crate::dem::mesh::TriMesh;
use crate::design::ToolPart;
use crate::error::Result;
use crate::experiment::Experiment;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::path::Path;

/// A finished pass as the result cache holds it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StoredPass {
    /// The pass's summary (design and preset as the pass that ran it called them).
    pub result: TillResult,
    /// Its force records (what pairs designs on a shared bed).
    pub samples: Vec<ForceSample>,
}

impl StoredPass {
    /// The stored pass of a finished run.
    pub fn of(outcome: &TillOutcome) -> Self {
        StoredPass {
            result: outcome.result.clone(),
            samples: outcome.samples.clone(),
        }
    }

    /// The pass as the asking preset names it: a preset of the same values shares the pass.
    pub fn relabelled(mut self, preset: &str) -> Self {
        self.result.preset = preset.to_string();
        self
    }
}

/// One pass of a tool through a bed, ready to run or to be found in the cache.
pub struct PassRun<'a> {
    /// The bed.
    pub bed: &'a Bed,
    /// How the pass runs on it (part of the key).
    pub pass: &'a PassSettings,
    /// The tool's name (its result reports it; part of the key).
    pub design_name: &'a str,
    /// The tool, placed as it is pulled (a sideways shift included).
    pub mesh: &'a TriMesh,
    /// Each triangle's part, or none.
    pub parts: &'a [ToolPart],
    /// Working depth, m.
    pub working_depth_m: f64,
    /// Travel speed, km/h.
    pub speed_kmh: f64,
    /// Where the pass checkpoints, to resume after an interruption.
    pub resume: Option<&'a Path>,
    /// Hears the pass's records as it runs.
    pub observer: RefCell<PassObserver<'a>>,
}

/// Hears a pass's records ([`PassRun::observer`]).
pub type PassObserver<'a> = Box<dyn for<'s> FnMut(PassEvent<'s>) + 'a>;

impl Experiment for PassRun<'_> {
    const KIND: &'static str = "pass";
    type Key = PassKey;
    type Output = StoredPass;

    fn key(&self) -> Result<PassKey> {
        Ok(pass_inputs(
            self.bed,
            self.pass,
            self.design_name,
            self.mesh,
            self.working_depth_m,
            self.speed_kmh,
        ))
    }

    fn run(&self, warn: &dyn Fn(String)) -> Result<StoredPass> {
        let mut observer = self.observer.borrow_mut();
        let outcome = run_tool_pass(
            self.bed,
            self.pass,
            self.design_name,
            self.mesh,
            self.parts,
            self.working_depth_m,
            self.speed_kmh,
            self.resume,
            |e: PassEvent<'_>| observer(e),
        )?;
        outcome.warnings.iter().for_each(|w| warn(w.clone()));
        Ok(StoredPass::of(&outcome))
    }

    fn check(stored: &StoredPass) -> std::result::Result<(), String> {
        (stored.result.draft_n.is_finite() && !stored.samples.is_empty())
            .then_some(())
            .ok_or_else(|| "holds a pass without a finite draft or force records".into())
    }
}
