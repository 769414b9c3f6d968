//! Sleeping particles: a particle at rest stops being integrated, and the pairs of two
//! sleepers stop being evaluated, until something disturbs it (`docs/physics.md#sleeping-particles`).
//!
//! A particle falls asleep at the end of a window of [`SleepSettings::calm_steps`] steps over
//! which its mean velocity (its displacement over the window's time) and its mean spin times
//! its radius stayed below a fraction of √(g r), and its mean net force below a fraction of
//! its weight. Means over a window, not the values of one step: a settled grain vibrates in
//! its contacts (≈ 2 mm/s and a quarter of its weight at any instant in a settled Table 1 bed)
//! without going anywhere. Asleep it keeps its position, with zero velocity and spin. Its
//! pairs with awake particles are evaluated as usual (the awake one feels a fixed particle);
//! its pairs with other sleepers are skipped, their contact histories kept. Those skipped pairs
//! exert a constant force (neither particle moves), which is accounted once, when a pair starts
//! or stops being skipped, in the sleeper's *frozen* force: the evaluated force plus the frozen
//! force is its true net force. A sleeper wakes when that net force, as a running mean over a
//! quarter of the window (awake neighbours vibrate too), departs from its value at falling
//! asleep by more than [`SleepSettings::wake_force_fraction`] of its weight, or when a
//! mesh (a tool) comes within the neighbour list's reach. Every decision is taken per particle
//! from its own state at one stage of the step (after the gather), so results do not depend on
//! the thread count.

use crate::dem::mesh::Vec3;
use crate::error::{Error, Result};

/// Thresholds of sleeping particles (all relative to the particle).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SleepSettings {
    /// A particle may sleep when its mean velocity and mean spin × radius over a window stay
    /// below this fraction of √(g r) (0.01 of a 4 mm grain: 2 mm/s).
    pub speed_fraction: f64,
    /// A particle may sleep when its mean net force over the window stays below this fraction
    /// of its weight.
    pub force_fraction: f64,
    /// A sleeper wakes when its net force moves this fraction of its weight away from its
    /// value at falling asleep.
    pub wake_force_fraction: f64,
    /// Steps of the window over which the means are taken.
    pub calm_steps: u32,
}

impl Default for SleepSettings {
    fn default() -> Self {
        SleepSettings {
            speed_fraction: 0.01,
            force_fraction: 0.1,
            wake_force_fraction: 0.3,
            calm_steps: 200,
        }
    }
}

impl SleepSettings {
    /// Refuses thresholds that would put moving particles to sleep or never wake them.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, why: String| Err(Error::field("sleep", field, why));
        if !(self.speed_fraction > 0.0 && self.speed_fraction <= 0.1) {
            return bad(
                "speed_fraction",
                format!(
                    "is {}: it must lie in (0, 0.1] of √(g r); above that, falling particles count as calm",
                    self.speed_fraction
                ),
            );
        }
        for (field, value) in [
            ("force_fraction", self.force_fraction),
            ("wake_force_fraction", self.wake_force_fraction),
        ] {
            if !(value > 0.0 && value <= 10.0) {
                return bad(
                    field,
                    format!("is {value}: it must lie in (0, 10] of a particle's weight"),
                );
            }
        }
        if self.calm_steps == 0 {
            return bad(
                "calm_steps",
                "is 0: a window must have at least one step".into(),
            );
        }
        Ok(())
    }
}

/// A particle's sleep status as the pair kernel reads it.
pub(crate) const AWAKE: u8 = 0;
pub(crate) const ASLEEP: u8 = 1;

/// The sleep state of every particle (part of the simulation's state: stored in checkpoints).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct SleepState {
    /// [`AWAKE`] or [`ASLEEP`], as decided at the end of the last step.
    pub status: Vec<u8>,
    /// The status the last pair evaluation used (the frozen forces follow it).
    pub evaluated: Vec<u8>,
    /// Steps of an awake particle's current window; of a sleeper, the steps of its
    /// reference's mean (up to a quarter window).
    pub calm: Vec<u32>,
    /// An awake particle's position at the start of its window, m.
    pub anchor: Vec<Vec3>,
    /// An awake particle's sum of net force over its window, N.
    pub force_sum: Vec<Vec3>,
    /// An awake particle's sum of spin over its window, rad/s.
    pub spin_sum: Vec<Vec3>,
    /// A sleeper's mean net force over its first quarter window asleep, N.
    pub reference: Vec<Vec3>,
    /// A sleeper's running mean of its net force's departure from `reference`, N.
    pub departure: Vec<Vec3>,
    /// The constant force of a sleeper's skipped pairs (with other sleepers), N.
    pub frozen: Vec<Vec3>,
}

impl SleepState {
    /// The particles at `positions`, all awake, their windows starting now.
    pub fn awake(positions: &[Vec3]) -> Self {
        let n = positions.len();
        SleepState {
            status: vec![AWAKE; n],
            evaluated: vec![AWAKE; n],
            calm: vec![0; n],
            anchor: positions.to_vec(),
            force_sum: vec![Vec3::zeros(); n],
            spin_sum: vec![Vec3::zeros(); n],
            reference: vec![Vec3::zeros(); n],
            departure: vec![Vec3::zeros(); n],
            frozen: vec![Vec3::zeros(); n],
        }
    }

    /// Appends an awake particle at `x`.
    pub fn push(&mut self, x: Vec3) {
        self.status.push(AWAKE);
        self.evaluated.push(AWAKE);
        self.calm.push(0);
        self.anchor.push(x);
        self.force_sum.push(Vec3::zeros());
        self.spin_sum.push(Vec3::zeros());
        self.reference.push(Vec3::zeros());
        self.departure.push(Vec3::zeros());
        self.frozen.push(Vec3::zeros());
    }

    /// Whether some particle's status differs from the one the last pair evaluation used.
    pub fn changed(&self) -> bool {
        self.status != self.evaluated
    }

    /// Particles asleep now.
    pub fn asleep_count(&self) -> usize {
        self.status.iter().filter(|&&s| s == ASLEEP).count()
    }
}

/// A frozen far field: an axis-aligned box inside which every particle is awake. When the box
/// is set with `freeze_outside`, every particle outside it falls asleep at the next sleep stage,
/// whatever its motion; a held particle then wakes when the box reaches it or when its net force
/// departs from its value at freezing (the wake rule above: a push from the disturbed soil
/// releases it), and once awake outside the box it stays awake. With a box, the calm rule is not
/// used. The box is the caller's to move (a tool pass moves it with the tool); every decision
/// is per particle at the sleep stage, so results stay thread-independent.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActiveRegion {
    /// Lower corner, m.
    pub lo: Vec3,
    /// Upper corner, m.
    pub hi: Vec3,
}

impl ActiveRegion {
    /// Whether the centre `x` lies inside (bounds included).
    pub fn contains(&self, x: &Vec3) -> bool {
        (0..3).all(|k| x[k] >= self.lo[k] && x[k] <= self.hi[k])
    }
}

/// Sleeping particles of a simulation: the settings, the state and, for a frozen far field,
/// the active region.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct Sleep {
    pub settings: SleepSettings,
    pub state: SleepState,
    pub region: Option<ActiveRegion>,
    /// Freeze every particle outside `region` at the next sleep stage.
    pub freeze_pending: bool,
}

/// What the sleep stage decides for one particle at the end of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Decision {
    /// Stays awake (integrate as usual).
    Awake,
    /// Falls asleep now (velocity and spin set to zero, position kept).
    FallsAsleep,
    /// Stays asleep.
    Asleep,
    /// Wakes now: integrated from this step's opening kick on (its frozen pairs are released
    /// at the next evaluation, half a kick away from where they were frozen).
    Wakes,
}

/// One particle's limits: speed (m/s), force to sleep and force to wake (N).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    pub speed: f64,
    pub force: f64,
    pub wake_force: f64,
}

impl Limits {
    /// The limits of a particle of `radius` and `mass` under gravity `g`.
    #[inline(always)]
    pub fn new(s: &SleepSettings, g: f64, radius: f64, mass: f64) -> Self {
        Limits {
            speed: s.speed_fraction * (g * radius).sqrt(),
            force: s.force_fraction * mass * g,
            wake_force: s.wake_force_fraction * mass * g,
        }
    }
}

/// One particle's entries of a [`SleepState`].
pub(crate) struct Entry<'a> {
    pub asleep: bool,
    pub calm: &'a mut u32,
    pub anchor: &'a mut Vec3,
    pub force_sum: &'a mut Vec3,
    pub spin_sum: &'a mut Vec3,
    pub reference: &'a mut Vec3,
    pub departure: &'a mut Vec3,
    pub frozen: &'a Vec3,
}

/// The sleep decision of one particle from its end-of-step position `x`, spin `w` and
/// evaluated net force `force` (a sleeper's frozen force is added here); `near_mesh`: a mesh
/// is within reach; `window_s`: the window's duration. Updates the window.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn decide(
    e: Entry<'_>,
    x: &Vec3,
    w: &Vec3,
    force: &Vec3,
    radius: f64,
    limits: &Limits,
    calm_steps: u32,
    window_s: f64,
    near_mesh: bool,
) -> Decision {
    if e.asleep {
        if near_mesh {
            restart(e, x);
            return Decision::Wakes;
        }
        return sleeper(e, x, force, limits, calm_steps);
    }
    if near_mesh {
        restart(e, x);
        return Decision::Awake;
    }
    *e.calm += 1;
    *e.force_sum += force;
    *e.spin_sum += w;
    if *e.calm < calm_steps {
        return Decision::Awake;
    }
    let n = f64::from(calm_steps);
    let travel = limits.speed * window_s;
    let spin = e.spin_sum.norm() / n * radius;
    let mean_force = *e.force_sum / n;
    let quiet = (x - *e.anchor).norm_squared() < travel * travel
        && spin < limits.speed
        && mean_force.norm_squared() < limits.force * limits.force;
    restart(e, x);
    if quiet {
        Decision::FallsAsleep
    } else {
        Decision::Awake
    }
}

/// A sleeper's decision from its net force (`force` evaluated, plus its frozen force). For
/// its first quarter window asleep it takes its reference, the mean net force it feels held
/// at rest (waking only to a blow of a quarter window's worth of the wake limit); afterwards
/// it wakes when the running mean of its departure from that reference
/// exceeds the wake limit. Why not the force of the window it fell asleep at: held where it
/// happens to be mid-vibration, a grain deep in a bed feels an elastic and a damping force
/// that its window's mean (≈ 0) does not have, several of its weights; measured from that
/// mean, half of a resting dry bed woke within 0.01 s of falling asleep, over and over
/// (`results/BENCH.md`).
fn sleeper(e: Entry<'_>, x: &Vec3, force: &Vec3, limits: &Limits, calm_steps: u32) -> Decision {
    let net = force + e.frozen;
    // While asleep, `calm` counts the steps of the reference's mean.
    let quarter = (calm_steps / 4).max(1);
    if *e.calm < quarter {
        // Meanwhile a blow that the running mean would take in one step (a grain driven into
        // it by a tool: a quarter window is millimetres of travel) wakes it at once.
        let blow = limits.wake_force * f64::from(quarter);
        if *e.calm > 0 && (net - *e.reference).norm_squared() > blow * blow {
            restart(e, x);
            return Decision::Wakes;
        }
        *e.calm += 1;
        *e.reference += (net - *e.reference) / f64::from(*e.calm);
        *e.departure = Vec3::zeros();
        return Decision::Asleep;
    }
    // A running mean over a quarter of the window.
    let a = 1.0 / f64::from(quarter);
    *e.departure += (net - *e.reference - *e.departure) * a;
    if e.departure.norm_squared() > limits.wake_force * limits.wake_force {
        restart(e, x);
        Decision::Wakes
    } else {
        Decision::Asleep
    }
}

/// The decision under a frozen far field: asleep outside `region`, awake inside. A particle
/// that wakes starts a fresh calm window, as after any wake.
pub(crate) fn decide_by_region(
    e: Entry<'_>,
    x: &Vec3,
    force: &Vec3,
    region: &ActiveRegion,
    freeze: bool,
    limits: &Limits,
    calm_steps: u32,
) -> Decision {
    match (e.asleep, region.contains(x)) {
        (true, true) => {
            restart(e, x);
            Decision::Wakes
        }
        // The wake rule of a sleeper, as in `decide`.
        (true, false) => sleeper(e, x, force, limits, calm_steps),
        (false, false) if freeze => {
            restart(e, x);
            Decision::FallsAsleep
        }
        (false, _) => Decision::Awake,
    }
}

/// Starts a new window at `x`.
#[inline(always)]
fn restart(e: Entry<'_>, x: &Vec3) {
    *e.calm = 0;
    *e.anchor = *x;
    *e.force_sum = Vec3::zeros();
    *e.spin_sum = Vec3::zeros();
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: SleepSettings = SleepSettings {
        speed_fraction: 0.01,
        force_fraction: 0.1,
        wake_force_fraction: 0.3,
        calm_steps: 4,
    };
    const DT: f64 = 1e-3;

    /// A particle drifting at `v` with net force `f` for `steps` steps: its last decision.
    fn drift(v: f64, f: f64, steps: u32) -> Decision {
        let mut st = SleepState::awake(&[Vec3::zeros()]);
        let limits = Limits::new(&S, 9.81, 0.004, 1e-3);
        let mut d = Decision::Awake;
        for k in 1..=steps {
            // A vibration of ± 10 × the drift on top: the window's mean sees through it.
            // (The window's ends fall on calm steps: only its displacement counts.)
            let wobble = if k % 2 == 1 { 10.0 * v } else { 0.0 };
            let x = Vec3::new(v * DT * f64::from(k) + wobble * DT, 0.0, 0.0);
            d = decide(
                entry(&mut st),
                &x,
                &Vec3::zeros(),
                &Vec3::new(0.0, 0.0, f + if k % 2 == 0 { 5.0 * f } else { -5.0 * f }),
                0.004,
                &limits,
                S.calm_steps,
                f64::from(S.calm_steps) * DT,
                false,
            );
        }
        d
    }

    fn entry(st: &mut SleepState) -> Entry<'_> {
        Entry {
            asleep: st.status[0] == ASLEEP,
            calm: &mut st.calm[0],
            anchor: &mut st.anchor[0],
            force_sum: &mut st.force_sum[0],
            spin_sum: &mut st.spin_sum[0],
            reference: &mut st.reference[0],
            departure: &mut st.departure[0],
            frozen: &st.frozen[0],
        }
    }

    #[test]
    fn a_particle_sleeps_when_its_window_means_are_calm_and_not_before() {
        // √(g r) = 0.198 m/s for r = 4 mm: the speed limit is 1.98 mm/s.
        assert_eq!(drift(1.9e-3, 0.0, 3), Decision::Awake);
        assert_eq!(drift(1.9e-3, 0.0, 4), Decision::FallsAsleep);
        assert_eq!(drift(2.1e-3, 0.0, 4), Decision::Awake);
        assert_eq!(drift(2.1e-3, 0.0, 8), Decision::Awake);
        // The mean force limit: 0.1 × 1 g × 9.81 m/s² = 0.98 mN (the vibration averages out).
        assert_eq!(drift(0.0, 0.9e-3, 4), Decision::FallsAsleep);
        assert_eq!(drift(0.0, 1.1e-3, 4), Decision::Awake);
    }

    /// The first of `steps` steps at which a sleeper (reference 0.2 mN, `frozen` force) wakes
    /// under the evaluated force `force(k)` with a window of `calm_steps`.
    fn wakes_at(
        force: impl Fn(usize) -> f64,
        frozen: f64,
        near: bool,
        calm_steps: u32,
        steps: usize,
    ) -> Option<usize> {
        let limits = Limits::new(&S, 9.81, 0.004, 1e-3);
        let mut st = SleepState::awake(&[Vec3::zeros()]);
        st.status[0] = ASLEEP;
        st.reference[0] = Vec3::new(0.0, 0.0, 0.2e-3);
        // Its reference taken already (a quarter window asleep).
        st.calm[0] = (calm_steps / 4).max(1);
        st.frozen[0] = Vec3::new(0.0, 0.0, frozen);
        (1..=steps).find(|&k| {
            decide(
                entry(&mut st),
                &Vec3::zeros(),
                &Vec3::zeros(),
                &Vec3::new(0.0, 0.0, force(k)),
                0.004,
                &limits,
                calm_steps,
                1e-3,
                near,
            ) == Decision::Wakes
        })
    }

    #[test]
    fn a_sleeper_wakes_when_its_net_force_moves_for_long_enough_or_a_mesh_comes_near() {
        // Evaluated plus frozen against the reference 0.2 mN; the wake limit is 2.94 mN.
        // With a window of 4 steps the running mean takes a step's departure at once.
        assert_eq!(wakes_at(|_| -5.0e-3, 7.9e-3, false, 4, 50), None);
        assert_eq!(wakes_at(|_| -5.0e-3, 8.3e-3, false, 4, 50), Some(1));
        assert_eq!(wakes_at(|_| 0.2e-3, 0.0, true, 4, 50), Some(1));
        // A window of 40 steps: a departure twice the limit (5.88 mN past the reference)
        // needs 1 − 0.9^k > 1/2, first at k = 7.
        assert_eq!(wakes_at(|_| 6.08e-3, 0.0, false, 40, 50), Some(7));
        // A force alternating at ten times the limit averages out over a long window.
        let alternating = |k: usize| {
            if k.is_multiple_of(2) {
                29.4e-3
            } else {
                -29.4e-3
            }
        };
        assert_eq!(wakes_at(alternating, 0.0, false, 400, 200), None);
    }

    #[test]
    fn a_sleeper_measures_its_departure_from_the_force_it_feels_held_not_from_its_window() {
        // Calm over the window (mean force 0), but held it feels a whole weight (9.81 mN: the
        // elastic and damping force of its vibration), beyond the wake limit of 2.94 mN.
        let limits = Limits::new(&S, 9.81, 0.004, 1e-3);
        let mut st = SleepState::awake(&[Vec3::zeros()]);
        let step = |st: &mut SleepState, fz: f64| {
            decide(
                entry(st),
                &Vec3::zeros(),
                &Vec3::zeros(),
                &Vec3::new(0.0, 0.0, fz),
                0.004,
                &limits,
                40,
                40.0 * DT,
                false,
            )
        };
        let mut d = Decision::Awake;
        for k in 1..=40 {
            d = step(&mut st, if k % 2 == 0 { 9.81e-3 } else { -9.81e-3 });
        }
        assert_eq!(d, Decision::FallsAsleep);
        st.status[0] = ASLEEP;
        // Held: 9.81 mN, give or take the vibration of awake neighbours (± 2 mN).
        let held = |k: usize| 9.81e-3 + if k.is_multiple_of(2) { 2e-3 } else { -2e-3 };
        for k in 0..200 {
            assert_eq!(step(&mut st, held(k)), Decision::Asleep, "step {k}");
        }
        assert!(
            (st.reference[0].z - 9.81e-3).abs() < 0.3e-3,
            "{:?}",
            st.reference[0]
        );
        // A push of 0.4 weights on top wakes it within a few quarter windows.
        let woke = (0..40).position(|k| step(&mut st, held(k) + 3.9e-3) == Decision::Wakes);
        assert!(matches!(woke, Some(k) if k > 5), "{woke:?}");
    }

    #[test]
    fn settings_outside_their_ranges_are_refused() {
        assert!(SleepSettings::default().validate().is_ok());
        for s in [
            SleepSettings {
                speed_fraction: 0.0,
                ..S
            },
            SleepSettings {
                speed_fraction: 0.5,
                ..S
            },
            SleepSettings {
                force_fraction: -1.0,
                ..S
            },
            SleepSettings {
                wake_force_fraction: f64::NAN,
                ..S
            },
            SleepSettings { calm_steps: 0, ..S },
        ] {
            assert!(s.validate().is_err(), "{s:?}");
        }
    }
}
