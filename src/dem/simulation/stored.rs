//! The stored form of a [`Simulation`] in checkpoints, beds and tool-pass restarts: a
//! record per checkpoint format (`crate::dem::checkpoint::VERSION`), so the in-memory struct
//! can change without making saved beds unreadable. Writing always uses the newest record;
//! reading picks the record of the file's format ([`checkpoint::reading_version`]) and
//! converts it. A change to what is stored adds a record and bumps the format; the reader of
//! each older format stays.
//!
//! Format 1 (sessions up to 12): the struct itself, with a dead per-pair output vector.
//! Format 2: the same without it. Format 3: the settings gain the rolling model (formats 1
//! and 2 read as EDEM's own-spin model, the only one they had). Format 4: sleeping particles
//! (settings and state; formats 1–3 read as without them). Format 5: each particle's rolling
//! limit, the implicit rolling model's (formats 1–4 read as zero, right for the explicit
//! models they had). Format 6: the tangential model (formats 1–5 read as EDEM's). Format 7:
//! without sleeping particles, which this build does not have (a file of formats 4–6 in which
//! particles slept is refused; with none asleep, the only case any preset wrote, it reads).

use super::{Scratch, Simulation, WallSlot};
use crate::dem::checkpoint;
use crate::dem::contact::mindlin::TangentialModel;
use crate::dem::contact::rolling::RollingModel;
use crate::dem::material::MaterialSet;
use crate::dem::mesh::Vec3;
use crate::dem::neighbor::NeighborList;
use crate::dem::particles::Particles;
use crate::dem::simulation::{SimConfig, WALL_SLOTS};
use crate::dem::surface::{MovingMesh, PlaneWall};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Format 7 (the newest), as written (borrowing the state: a bed is large).
#[derive(Serialize)]
struct RecordRef<'a> {
    config: &'a SimConfig,
    materials: &'a MaterialSet,
    particles: &'a Particles,
    walls: &'a [PlaneWall],
    meshes: &'a [MovingMesh],
    time: f64,
    step_count: u64,
    neighbors: &'a NeighborList,
    slot_count: &'a [u8],
    slots: &'a [[WallSlot; WALL_SLOTS]],
    forces_valid: bool,
    rolling_limit: &'a [f64],
    /// Beside the config, whose serialised form leaves it out (see `SimConfig`).
    tangential_model: TangentialModel,
}

/// The settings as formats 1 and 2 stored them.
#[derive(Deserialize)]
struct SimConfigV2 {
    time_step: f64,
    gravity: Vec3,
    skin: f64,
    domain_min: Vec3,
    domain_max: Vec3,
    max_overlap_fraction: f64,
}

impl From<SimConfigV2> for SimConfig {
    fn from(c: SimConfigV2) -> Self {
        SimConfig {
            time_step: c.time_step,
            gravity: c.gravity,
            skin: c.skin,
            domain_min: c.domain_min,
            domain_max: c.domain_max,
            max_overlap_fraction: c.max_overlap_fraction,
            rolling_model: RollingModel::OwnSpin,
            tangential_model: Default::default(),
        }
    }
}

/// Format 2, as read.
#[derive(Deserialize)]
struct RecordV2 {
    config: SimConfigV2,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
}

impl From<RecordV2> for RecordV3 {
    fn from(r: RecordV2) -> Self {
        RecordV3 {
            config: r.config.into(),
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
        }
    }
}

/// Format 3, as read.
#[derive(Deserialize)]
struct RecordV3 {
    config: SimConfig,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
}

impl From<RecordV3> for RecordV4 {
    fn from(r: RecordV3) -> Self {
        RecordV4 {
            config: r.config,
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
            _sleep: None,
        }
    }
}

/// Format 4, as read.
#[derive(Deserialize)]
struct RecordV4 {
    config: SimConfig,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
    #[serde(rename = "sleep")]
    _sleep: Option<NoSleep>,
}

impl From<RecordV4> for RecordV5 {
    fn from(r: RecordV4) -> Self {
        let n = r.particles.len();
        RecordV5 {
            config: r.config,
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
            _sleep: None,
            rolling_limit: vec![0.0; n],
        }
    }
}

/// Format 5, as read: format 6 without the tangential model (a restored run took EDEM's).
#[derive(Deserialize)]
struct RecordV5 {
    config: SimConfig,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
    #[serde(rename = "sleep")]
    _sleep: Option<NoSleep>,
    rolling_limit: Vec<f64>,
}

impl From<RecordV5> for RecordV6 {
    fn from(r: RecordV5) -> Self {
        RecordV6 {
            config: r.config,
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
            _sleep: None,
            rolling_limit: r.rolling_limit,
            tangential_model: TangentialModel::Edem,
        }
    }
}

/// Format 6, as read: format 7 with sleeping particles.
#[derive(Deserialize)]
struct RecordV6 {
    config: SimConfig,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
    #[serde(rename = "sleep")]
    _sleep: Option<NoSleep>,
    rolling_limit: Vec<f64>,
    tangential_model: TangentialModel,
}

impl From<RecordV6> for Record {
    fn from(r: RecordV6) -> Self {
        Record {
            config: r.config,
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
            rolling_limit: r.rolling_limit,
            tangential_model: r.tangential_model,
        }
    }
}

/// The sleeping particles of formats 4–6: absent (`None`) reads; present, the file is refused,
/// for this build cannot continue a run in which particles slept.
struct NoSleep;

impl<'de> Deserialize<'de> for NoSleep {
    fn deserialize<D: Deserializer<'de>>(_: D) -> Result<Self, D::Error> {
        let why = "the state has sleeping particles, which this build does not support: \
                   prepare the bed or run the pass again";
        checkpoint::refuse(why);
        Err(serde::de::Error::custom(why))
    }
}

/// Format 7 (the newest), as read.
#[derive(Deserialize)]
struct Record {
    config: SimConfig,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    forces_valid: bool,
    rolling_limit: Vec<f64>,
    tangential_model: TangentialModel,
}

/// Format 1: format 2 with `pair_out`, a per-pair output kept empty since format 1 was
/// frozen (read and dropped).
#[derive(Deserialize)]
struct RecordV1 {
    config: SimConfigV2,
    materials: MaterialSet,
    particles: Particles,
    walls: Vec<PlaneWall>,
    meshes: Vec<MovingMesh>,
    time: f64,
    step_count: u64,
    neighbors: NeighborList,
    slot_count: Vec<u8>,
    slots: Vec<[WallSlot; WALL_SLOTS]>,
    #[allow(dead_code)]
    pair_out: Vec<PairOutV1>,
    forces_valid: bool,
}

/// An entry of format 1's `pair_out`.
#[derive(Deserialize)]
#[allow(dead_code)]
struct PairOutV1 {
    force: Vec3,
    torque_i: Vec3,
    torque_j: Vec3,
}

impl From<RecordV1> for RecordV2 {
    fn from(r: RecordV1) -> Self {
        RecordV2 {
            config: r.config,
            materials: r.materials,
            particles: r.particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
        }
    }
}

impl From<Record> for Simulation {
    fn from(r: Record) -> Self {
        let mut particles = r.particles;
        // Stored beside the particles (their serialised form has no such column).
        particles.rolling_limit = r.rolling_limit;
        particles.rolling_limit.resize(particles.len(), 0.0);
        let mut config = r.config;
        config.tangential_model = r.tangential_model;
        Simulation {
            config,
            materials: r.materials,
            particles,
            walls: r.walls,
            meshes: r.meshes,
            time: r.time,
            step_count: r.step_count,
            neighbors: r.neighbors,
            slot_count: r.slot_count,
            slots: r.slots,
            forces_valid: r.forces_valid,
            vector_units: Default::default(),
            scratch: Scratch::default(),
        }
    }
}

impl Serialize for Simulation {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        RecordRef {
            config: &self.config,
            materials: &self.materials,
            particles: &self.particles,
            walls: &self.walls,
            meshes: &self.meshes,
            time: self.time,
            step_count: self.step_count,
            neighbors: &self.neighbors,
            slot_count: &self.slot_count,
            slots: &self.slots,
            forces_valid: self.forces_valid,
            rolling_limit: &self.particles.rolling_limit,
            tangential_model: self.config.tangential_model,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Simulation {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let record = match checkpoint::reading_version() {
            // Each older record converts to the next: a new format adds one conversion.
            1 => {
                let v3 = RecordV3::from(RecordV2::from(RecordV1::deserialize(d)?));
                RecordV6::from(RecordV5::from(RecordV4::from(v3))).into()
            }
            2 => {
                let v3 = RecordV3::from(RecordV2::deserialize(d)?);
                RecordV6::from(RecordV5::from(RecordV4::from(v3))).into()
            }
            3 => RecordV6::from(RecordV5::from(RecordV4::from(RecordV3::deserialize(d)?))).into(),
            4 => RecordV6::from(RecordV5::from(RecordV4::deserialize(d)?)).into(),
            5 => RecordV6::from(RecordV5::deserialize(d)?).into(),
            6 => RecordV6::deserialize(d)?.into(),
            _ => Record::deserialize(d)?,
        };
        Ok(record.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::PairCoefficients;

    /// The settings as formats 1 and 2 wrote them.
    #[derive(Serialize)]
    struct ConfigV2 {
        time_step: f64,
        gravity: Vec3,
        skin: f64,
        domain_min: Vec3,
        domain_max: Vec3,
        max_overlap_fraction: f64,
    }

    /// Format 1 as it was written (the struct itself, `pair_out` empty).
    #[derive(Serialize)]
    struct WriteV1<'a> {
        config: ConfigV2,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        pair_out: Vec<(Vec3, Vec3, Vec3)>,
        forces_valid: bool,
    }

    /// Format 2 as it was written (format 1 without `pair_out`).
    #[derive(Serialize)]
    struct WriteV2<'a> {
        config: ConfigV2,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        forces_valid: bool,
    }

    /// Format 3 as it was written (format 2 with the rolling model in the settings).
    #[derive(Serialize)]
    struct WriteV3<'a> {
        config: &'a SimConfig,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        forces_valid: bool,
    }

    /// Format 4 as it was written (format 3 with sleeping particles).
    #[derive(Serialize)]
    struct WriteV4<'a> {
        config: &'a SimConfig,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        forces_valid: bool,
        /// Sleeping particles: `None`, or anything for a file in which particles slept.
        sleep: Option<u8>,
    }

    /// Format 5 as it was written (format 4 with the rolling limits).
    #[derive(Serialize)]
    struct WriteV5<'a> {
        config: &'a SimConfig,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        forces_valid: bool,
        sleep: Option<u8>,
        rolling_limit: &'a [f64],
    }

    /// Format 6 as it was written (format 5 with the tangential model).
    #[derive(Serialize)]
    struct WriteV6<'a> {
        config: &'a SimConfig,
        materials: &'a MaterialSet,
        particles: &'a Particles,
        walls: &'a [PlaneWall],
        meshes: &'a [MovingMesh],
        time: f64,
        step_count: u64,
        neighbors: &'a NeighborList,
        slot_count: &'a [u8],
        slots: &'a [[WallSlot; WALL_SLOTS]],
        forces_valid: bool,
        sleep: Option<u8>,
        rolling_limit: &'a [f64],
        tangential_model: TangentialModel,
    }

    fn small_system() -> Simulation {
        small_system_with(RollingModel::OwnSpin, 0.0051)
    }

    /// Eight grains `spacing` apart (m; radius 2.5 mm) above a floor, 50 steps on.
    fn small_system_with(rolling_model: RollingModel, spacing: f64) -> Simulation {
        let set = crate::dem::material::test_soil(PairCoefficients {
            restitution: 0.5,
            static_friction: 0.5,
            rolling_friction: 0.05,
            surface_energy: 0.5,
        });
        let config = SimConfig::new(
            2e-6,
            1e-3,
            Vec3::new(-0.1, -0.1, -0.1),
            Vec3::new(0.1, 0.1, 0.1),
        );
        let config = SimConfig {
            rolling_model,
            ..config
        };
        let mut sim = Simulation::new(config, set).unwrap();
        for k in 0..8 {
            let x = Vec3::new(
                spacing * (k % 2) as f64,
                spacing * (k / 2 % 2) as f64,
                spacing * (k / 4) as f64,
            );
            sim.add_particle(x, 0.0025, 0, k).unwrap();
        }
        sim.add_wall(PlaneWall::new(Vec3::new(0.0, 0.0, -0.003), Vec3::z(), 0));
        sim.run(50).unwrap();
        sim
    }

    #[test]
    fn files_of_every_format_read_back_and_run_on_bit_for_bit() {
        let sim = small_system();
        let dir = std::env::temp_dir().join(format!("subsoil-stored-{}", std::process::id()));
        let [v1, v2, v3, v4, v5, v6, v7, slept] =
            ["v1", "v2", "v3", "v4", "v5", "v6", "v7", "slept"]
                .map(|v| dir.join(format!("{v}.state")));
        let c = &sim.config;
        let config = || ConfigV2 {
            time_step: c.time_step,
            gravity: c.gravity,
            skin: c.skin,
            domain_min: c.domain_min,
            domain_max: c.domain_max,
            max_overlap_fraction: c.max_overlap_fraction,
        };
        let second = WriteV2 {
            config: config(),
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            forces_valid: sim.forces_valid,
        };
        checkpoint::save_state_as(&second, &v2, 2).unwrap();
        let old = WriteV1 {
            config: config(),
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            pair_out: Vec::new(),
            forces_valid: sim.forces_valid,
        };
        checkpoint::save_state_as(&old, &v1, 1).unwrap();
        let third = WriteV3 {
            config: &sim.config,
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            forces_valid: sim.forces_valid,
        };
        checkpoint::save_state_as(&third, &v3, 3).unwrap();
        let fourth = WriteV4 {
            config: &sim.config,
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            forces_valid: sim.forces_valid,
            sleep: None,
        };
        checkpoint::save_state_as(&fourth, &v4, 4).unwrap();
        let fifth = WriteV5 {
            config: &sim.config,
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            forces_valid: sim.forces_valid,
            sleep: None,
            rolling_limit: &sim.particles.rolling_limit,
        };
        checkpoint::save_state_as(&fifth, &v5, 5).unwrap();
        let mut sixth = WriteV6 {
            config: &sim.config,
            materials: &sim.materials,
            particles: &sim.particles,
            walls: &sim.walls,
            meshes: &sim.meshes,
            time: sim.time,
            step_count: sim.step_count,
            neighbors: &sim.neighbors,
            slot_count: &sim.slot_count,
            slots: &sim.slots,
            forces_valid: sim.forces_valid,
            sleep: None,
            rolling_limit: &sim.particles.rolling_limit,
            tangential_model: sim.config.tangential_model,
        };
        checkpoint::save_state_as(&sixth, &v6, 6).unwrap();
        // A file in which particles slept is refused, saying why.
        sixth.sleep = Some(1);
        checkpoint::save_state_as(&sixth, &slept, 6).unwrap();
        let refused = Simulation::load_checkpoint(&slept).unwrap_err().to_string();
        assert!(refused.contains("sleeping particles"), "{refused}");
        sim.save_checkpoint(&v7).unwrap();
        let mut runs: Vec<Simulation> = [&v1, &v2, &v3, &v4, &v5, &v6, &v7]
            .iter()
            .map(|p| Simulation::load_checkpoint(p).unwrap())
            .collect();
        let mut reference = sim.clone();
        reference.run(50).unwrap();
        for (k, s) in runs.iter_mut().enumerate() {
            assert_eq!(s.state_hash(), sim.state_hash(), "format {} read", k + 1);
            assert_eq!(s.config().rolling_model, RollingModel::OwnSpin);
            assert_eq!(s.config().tangential_model, TangentialModel::Edem);
            s.run(50).unwrap();
            assert_eq!(
                s.state_hash(),
                reference.state_hash(),
                "format {} restart",
                k + 1
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_restored_run_keeps_its_tangential_model() {
        let mut sim = small_system();
        sim.config.tangential_model = TangentialModel::LiggghtsHistory;
        let path =
            std::env::temp_dir().join(format!("subsoil-tangential-{}.state", std::process::id()));
        sim.save_checkpoint(&path).unwrap();
        let mut restored = Simulation::load_checkpoint(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(
            restored.config().tangential_model,
            TangentialModel::LiggghtsHistory
        );
        let mut reference = sim.clone();
        reference.run(50).unwrap();
        restored.run(50).unwrap();
        assert_eq!(restored.state_hash(), reference.state_hash());
    }

    #[test]
    fn implicit_rolling_restarts_bit_for_bit_with_its_limits_stored() {
        // Touching grains (4.99 mm apart), so that the contacts give limits.
        let sim = small_system_with(RollingModel::OwnSpinImplicit, 0.00499);
        assert!(
            sim.particles.rolling_limit.iter().any(|&l| l > 0.0),
            "the touching grains have rolling limits"
        );
        let path =
            std::env::temp_dir().join(format!("subsoil-implicit-{}.state", std::process::id()));
        sim.save_checkpoint(&path).unwrap();
        let mut restored = Simulation::load_checkpoint(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(
            restored.particles.rolling_limit,
            sim.particles.rolling_limit
        );
        assert_eq!(restored.state_hash(), sim.state_hash());
        let mut reference = sim.clone();
        reference.run(50).unwrap();
        restored.run(50).unwrap();
        assert_eq!(restored.state_hash(), reference.state_hash());
    }
}
