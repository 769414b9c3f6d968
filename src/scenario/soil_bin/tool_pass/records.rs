//! What a pass records and reports: force records, the pass's summary, its times along travel,
//! and the draft's statistics over its window.

use super::*;

/// One force record: the mean over a save interval. Read back from JSON by its field names
/// and from a pass checkpoint by its format (`ForceSampleV6`).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ForceSample {
    /// End of the interval, s.
    pub t_s: f64,
    /// Mean force of the soil on the tool, N (x = travel, z = up).
    pub force_n: [f64; 3],
    /// Mean torque about the tine tip, N·m.
    pub torque_nm: [f64; 3],
    /// Tool tip position along travel, m.
    pub tool_x_m: f64,
    /// Mean force on each part of the tool ([`ToolPart::ALL`] order), N; none for a tool
    /// without parts (an STL design, a plate).
    #[serde(default)]
    pub part_force_n: Option<[[f64; 3]; 3]>,
}

/// [`ForceSample`] as read now: its own fields, by name in JSON (others ignored) or in order
/// in a checkpoint of the newest format.
#[derive(Deserialize)]
#[serde(rename = "ForceSample")]
struct ForceSampleV7 {
    t_s: f64,
    force_n: [f64; 3],
    torque_nm: [f64; 3],
    tool_x_m: f64,
    #[serde(default)]
    part_force_n: Option<[[f64; 3]; 3]>,
}

/// A force record in a pass checkpoint of formats 5 and 6: with the awake fraction of the
/// sleeping particles (read and dropped), so that a pass cut off by an older build resumes.
#[derive(Deserialize)]
#[serde(rename = "ForceSample")]
struct ForceSampleV6 {
    t_s: f64,
    force_n: [f64; 3],
    torque_nm: [f64; 3],
    tool_x_m: f64,
    _awake_fraction: f64,
    part_force_n: Option<[[f64; 3]; 3]>,
}

impl<'de> Deserialize<'de> for ForceSample {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        // Outside a checkpoint `reading_version` is the newest format.
        let r = if checkpoint::reading_version() <= 6 {
            let r = ForceSampleV6::deserialize(d)?;
            ForceSampleV7 {
                t_s: r.t_s,
                force_n: r.force_n,
                torque_nm: r.torque_nm,
                tool_x_m: r.tool_x_m,
                part_force_n: r.part_force_n,
            }
        } else {
            ForceSampleV7::deserialize(d)?
        };
        Ok(ForceSample {
            t_s: r.t_s,
            force_n: r.force_n,
            torque_nm: r.torque_nm,
            tool_x_m: r.tool_x_m,
            part_force_n: r.part_force_n,
        })
    }
}

/// The steady-window force on one part of the tool.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartForce {
    /// Which part.
    pub part: ToolPart,
    /// Mean draft on it over the steady window, N.
    pub draft_n: f64,
    /// Batch-means standard error of `draft_n`, N.
    pub draft_se_n: f64,
    /// Mean vertical force on it, N (positive = up).
    pub vertical_n: f64,
    /// Batch-means standard error of `vertical_n`, N.
    pub vertical_se_n: f64,
}

impl PartForce {
    /// The window means of each part from the records `window` (none where they have no
    /// part split).
    pub fn from_records(window: &[ForceSample]) -> Result<Option<Vec<PartForce>>> {
        let Some(split) = window
            .iter()
            .map(|s| s.part_force_n)
            .collect::<Option<Vec<_>>>()
            .filter(|v| !v.is_empty())
        else {
            return Ok(None);
        };
        ToolPart::ALL
            .iter()
            .map(|&part| {
                let k = part.index();
                let draft: Vec<f64> = split.iter().map(|p| -p[k][0]).collect();
                let vertical: Vec<f64> = split.iter().map(|p| p[k][2]).collect();
                let (d, v) = (batch_means(&draft)?, batch_means(&vertical)?);
                Ok(PartForce {
                    part,
                    draft_n: d.mean,
                    draft_se_n: d.se,
                    vertical_n: v.mean,
                    vertical_se_n: v.se,
                })
            })
            .collect::<Result<Vec<_>>>()
            .map(Some)
    }
}

/// What a tool pass measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TillResult {
    /// Design name (CSS, CBSH, CBSA, ...).
    pub design: String,
    /// Travel speed, km/h.
    pub speed_kmh: f64,
    /// Mean draft over the steady window, N (the soil's resistance to travel, −F_x).
    pub draft_n: f64,
    /// Standard deviation of the draft samples in the window, N.
    pub draft_sd_n: f64,
    /// Batch-means standard error of `draft_n`, N: the within-pass noise of the window mean.
    #[serde(default)]
    pub draft_se_n: Option<f64>,
    /// Degrees of freedom of `draft_se_n` (batches − 1).
    #[serde(default)]
    pub draft_se_df: Option<f64>,
    /// True where the window was too short for the batch rule and `draft_se_n` is its
    /// conservative fallback.
    #[serde(default)]
    pub draft_se_conservative: Option<bool>,
    /// Mean vertical force over the window, N (positive = up).
    pub vertical_n: f64,
    /// Batch-means standard error of `vertical_n`, N (none in older summaries, as `draft_se_n`).
    #[serde(default)]
    pub vertical_se_n: Option<f64>,
    /// Mean side force over the window, N.
    pub side_n: f64,
    /// Steady window, s.
    pub window_s: [f64; 2],
    /// Disturbance coefficient Ad/At.
    pub d: f64,
    /// Bulkiness Ae/At.
    pub q: f64,
    /// Plough-pan disturbance rate Apd/Ap.
    pub w: f64,
    /// Areas, mm².
    pub at_mm2: f64,
    /// Disturbed area, mm².
    pub ad_mm2: f64,
    /// Elevated area, mm².
    pub ae_mm2: f64,
    /// Plough-pan area under the disturbed width, mm².
    pub ap_mm2: f64,
    /// Disturbed plough-pan area, mm².
    pub apd_mm2: f64,
    /// Preset and bed seed.
    pub preset: String,
    /// Bed seed.
    pub seed: u64,
    /// Particles in the bed.
    pub particles: usize,
    /// Steps simulated.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the pass, s.
    pub wall_s: f64,
    /// [`pass_inputs`] of the pass (empty in results written before it existed).
    #[serde(default)]
    pub inputs: PassKey,
    /// The steady-window force on each part of the tool (edge, shank, tine); none for a tool
    /// without parts and in results written before the split existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<Vec<PartForce>>,
    /// What the steady rule says of the pass (`docs/convergence.md`); none in summaries
    /// written before the rule existed (a comparison judges those from their records).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steadiness: Option<Steadiness>,
    /// What ended the pass; none in summaries written before passes could end steady.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_by: Option<PassEnd>,
}

/// What ended a pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassEnd {
    /// The tool reached the travel limit (the far-wall margin or `max_duration_s`).
    TravelLimit,
    /// A window ending at the tool passed the steady rule with a small enough standard error
    /// (the preset's `until_steady`).
    Steady,
    /// A guard of the simulation stopped it after the tool was in the soil (grains jammed
    /// against the tool or a wall: the overlap or speed guard; the pass's warnings say which,
    /// where and when); the records before it are the pass's.
    Guard,
}

impl TillResult {
    /// True only for a pass the steady rule judged steady (a pass never judged is not).
    pub fn is_steady(&self) -> bool {
        self.steadiness.is_some_and(|s| s.steady)
    }

    /// "steady from 250 mm of travel", "not steady" or "not judged", for reports.
    pub fn steadiness_label(&self) -> String {
        match &self.steadiness {
            Some(s) if s.steady => format!("steady from {:.0} mm of travel", s.from_travel_mm),
            Some(_) => "not steady".into(),
            None => "not judged".into(),
        }
    }
}

/// When a pass's tool is wholly in the soil and when it stops, and where its tip started:
/// what the steady rule and the draft's window read from a pass's records.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassTimes {
    /// The tool is wholly inside the bin from this time, s.
    pub immersed_s: f64,
    /// The pass's planned end, s.
    pub end_s: f64,
    /// The tip's x at the start, m (travel = tip x − this).
    pub start_tip_x_m: f64,
}

/// Each record's travel of the tool tip from where it started, m: the tool moves at
/// constant speed from t = 0, so the start is read off any record.
pub fn travel_of(speed_kmh: f64, samples: &[ForceSample]) -> Vec<f64> {
    let Some(first) = samples.first() else {
        return Vec::new();
    };
    let start = first.tool_x_m - speed_kmh / 3.6 * first.t_s;
    samples.iter().map(|s| s.tool_x_m - start).collect()
}

impl PassTimes {
    /// The times of a pass of a tool `length_x_m` long at `speed_kmh` in a bin of `preset`.
    pub fn of(preset: &BinPreset, length_x_m: f64, speed_kmh: f64) -> Self {
        let speed = speed_kmh / 3.6;
        let clearance = preset.tool_start_clearance_mm * 1e-3;
        let travel = preset.length_mm * 1e-3 - preset.far_wall_margin_mm * 1e-3 + clearance;
        Self {
            immersed_s: (clearance + length_x_m) / speed,
            end_s: (travel / speed).min(preset.max_duration_s),
            start_tip_x_m: -clearance,
        }
    }

    /// The tool tip's travel from where it starts at a record, m.
    pub fn travel(&self, sample: &ForceSample) -> f64 {
        sample.tool_x_m - self.start_tip_x_m
    }
}

/// The draft's window and the window means of the other forces.
#[derive(Debug, Clone, PartialEq)]
pub struct DraftStatistics {
    /// The draft's window and its statistics.
    pub window: SteadyWindow,
    /// What the steady rule says of the pass.
    pub steadiness: Steadiness,
    /// Mean vertical force over the window, N.
    pub vertical_n: f64,
    /// Its batch-means SE, N.
    pub vertical_se_n: f64,
    /// Mean side force over the window, N.
    pub side_n: f64,
    /// Each part's window-mean force, where the records carry them.
    pub parts: Option<Vec<PartForce>>,
}

/// The steady rule on a pass's records; the window is its steady window where the pass is
/// steady, else the trimmed window of [`steady_window`] (a pass that is not steady still
/// reports a draft, marked so by its `steadiness`).
pub fn draft_statistics(times: &PassTimes, samples: &[ForceSample]) -> Result<DraftStatistics> {
    let t: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    let draft: Vec<f64> = samples.iter().map(|s| -s.force_n[0]).collect();
    let steadiness = steadiness_of(times, samples)?;
    let window = if steadiness.steady {
        let first = samples.partition_point(|s| s.t_s < times.immersed_s);
        window_over(
            &t,
            &draft,
            first + steadiness.first_record,
            first + steadiness.end_record,
        )?
    } else {
        let opts = SteadyWindowOptions {
            immersed_time_s: Some(times.immersed_s),
            far_wall_time_s: Some(times.end_s),
            ..Default::default()
        };
        steady_window(&t, &draft, &opts)?
    };
    let records = &samples[window.first_index..window.end_index];
    let nw = records.len().max(1) as f64;
    let vertical: Vec<f64> = records.iter().map(|s| s.force_n[2]).collect();
    Ok(DraftStatistics {
        window,
        steadiness,
        vertical_n: vertical.iter().sum::<f64>() / nw,
        vertical_se_n: batch_means(&vertical)?.se,
        side_n: records.iter().map(|s| s.force_n[1]).sum::<f64>() / nw,
        parts: PartForce::from_records(records)?,
    })
}

/// The steady rule on a pass's records (`docs/convergence.md`).
fn steadiness_of(times: &PassTimes, samples: &[ForceSample]) -> Result<Steadiness> {
    let (travel, draft) = kinematic_records(times, samples);
    SteadyRule::default().assess(&travel, &draft)
}

/// Travel (m) and draft (N) of the records inside the kinematic window (the tool immersed),
/// and the index of the first of them.
pub(super) fn kinematic_records(
    times: &PassTimes,
    samples: &[ForceSample],
) -> (Vec<f64>, Vec<f64>) {
    samples
        .iter()
        .filter(|s| s.t_s >= times.immersed_s && s.t_s <= times.end_s + 1e-12)
        .map(|s| (times.travel(s), -s.force_n[0]))
        .unzip()
}
