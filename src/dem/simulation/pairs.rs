//! Stage: the pair kernel over the neighbour list (`crate::dem::kernel`), with the law table
//! of the material pairs and the overlap guard.

use super::Simulation;
use crate::dem::contact::{LawConstants, PairFactors, mindlin::TangentialModel};
use crate::dem::kernel::{PairKernel, PairToJ, RowOutputs};
use crate::error::{Error, Result};

impl Simulation {
    /// Chooses the tangential contact model of the coming steps (EDEM's by default; see
    /// [`TangentialModel`]). It is not stored in checkpoints yet: a restored run takes EDEM's.
    pub fn set_tangential_model(&mut self, model: TangentialModel) {
        self.config.tangential_model = model;
        self.forces_valid = false;
    }

    /// The pair kernel's forces into the particles (gravity first, then each row's pairs in
    /// list order) and the shares of block-crossing pairs into the scratch, for the state in
    /// the packed records; `dt_history` and `gap` as in [`Simulation::compute_forces`].
    pub(super) fn pair_forces(&mut self, dt_history: f64, gap: f64) -> Result<()> {
        let p = &self.particles;
        let one_material = *self.scratch.one_material.get_or_insert_with(|| {
            let (&first, rest) = p.material.split_first()?;
            rest.iter().all(|&m| m == first).then_some(first)
        });
        let materials = &self.materials;
        let rolling_model = self.config.rolling_model;
        let tangential_model = self.config.tangential_model;
        let n_mat = materials.len();
        let scratch = &mut self.scratch;
        scratch.laws.clear();
        scratch.laws.extend((0..n_mat * n_mat).map(|k| {
            let c = materials.constants(k / n_mat, k % n_mat);
            LawConstants {
                rolling: rolling_model,
                tangential: tangential_model,
                ..LawConstants::new(c, &PairFactors::new(c))
            }
        }));
        let p = &self.particles;
        let nl = &mut self.neighbors;
        nl.ensure_cross(p.len());
        scratch.shares.resize(nl.cross_count(), PairToJ::default());

        // 1. Pair kernel over blocks of rows, each block's pairs as one stream in list order:
        // a particle's force and torque are summed in a fixed order (gravity first, then its
        // pairs in list order) and the share of a block-crossing pair's second particle is
        // left in `shares`. Blocks are split recursively into disjoint slices, so there is no
        // sharing and no allocation.
        let mut out_force = std::mem::take(&mut self.particles.force);
        let mut out_torque = std::mem::take(&mut self.particles.torque);
        // Rolling limits per particle only under implicit rolling (zeros otherwise, untouched).
        let mut out_rolling = std::mem::take(&mut self.particles.rolling_limit);
        let implicit = rolling_model.is_implicit();
        let p = &self.particles;
        let view = nl.kernel_view();
        let ctx = PairKernel {
            laws: &scratch.laws,
            n_mat,
            sphere: &scratch.sphere,
            motion: &scratch.motion,
            material: &p.material,
            row_start: view.row_start,
            pair_i: view.pair_i,
            pair_j: view.pair_j,
            cross_slot: view.cross_slot,
            block_slot_start: view.block_slot_start,
            one_law: one_material.map(|m| (m as usize * (n_mat + 1)) as u32),
            gap,
            dt: dt_history,
            gravity: self.config.gravity,
            watch: self.config.max_overlap_fraction * (1.0 - 1e-9),
            avx2: self.vector_units.avx2(),
        };
        let n = p.len();
        let outputs = RowOutputs {
            history: view.history,
            shares: &mut scratch.shares,
            force: &mut out_force,
            torque: &mut out_torque,
            rolling: if implicit { &mut out_rolling } else { &mut [] },
        };
        let worst = ctx.rows(0, n, outputs);
        self.particles.force = out_force;
        self.particles.torque = out_torque;
        self.particles.rolling_limit = out_rolling;
        let p = &self.particles;
        if worst.0 > self.config.max_overlap_fraction {
            let (i, j) = (nl.pair_i[worst.1] as usize, nl.pair_j[worst.1] as usize);
            let x = self.scratch.sphere[i].x;
            return Err(Error::Simulation {
                step: self.step_count,
                time_s: self.time,
                message: format!(
                    "particles {} and {} overlap by {:.1} % of a radius near ({:.4}, {:.4}, {:.4}) m (limit {:.0} %): \
                     the time step is too large for the stiffness, or particles were created overlapping",
                    p.id[i],
                    p.id[j],
                    100.0 * worst.0,
                    x.x,
                    x.y,
                    x.z,
                    100.0 * self.config.max_overlap_fraction
                ),
            });
        }
        Ok(())
    }
}
