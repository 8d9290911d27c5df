//! When and how the neighbour list is rebuilt.
//!
//! The list holds every pair within r_i + r_j + skin at its build (and, while at most
//! `neighbor::FAST_SHARE_MAX` of the mobile grains are fast, a pair with a grain faster than
//! `neighbor::ALLOWANCE_FAST` up to `neighbor::FAST_REACH` farther per fast grain). It stays
//! valid while every
//! grain's true displacement since the build is within its allowance (half the skin for a
//! slow grain with a pair; for a grain in flight or a fast one, the bound its neighbours
//! outside the list leave it: `neighbor::allowances`). The displacements are measured from
//! the positions at the build, not bounded by the largest speed, so a few fast saltating
//! grains high above the bed do not force a rebuild every few steps; the reference positions
//! and allowances are part of the state, so a resumed run rebuilds at the same steps as an
//! uninterrupted one.

use super::Dem;
use crate::contact::ContactModel;
use crate::neighbor::{self, ListGeometry, wrap_x};

impl<M: ContactModel> Dem<M> {
    pub(super) fn geometry(&self) -> ListGeometry {
        ListGeometry {
            length: self.params.length,
            skin: self.params.skin,
            max_radius: self.grains.max_radius(),
        }
    }

    /// Wraps positions, optionally re-sorts the grains spatially, and rebuilds the list
    /// (carrying contact histories and episode diagnostics); the current positions become the
    /// reference of the displacement trigger.
    pub(super) fn rebuild(&mut self) {
        let length = self.params.length;
        for p in &mut self.grains.pos {
            p.x = wrap_x(p.x, length);
        }
        let geo = self.geometry();
        let builds = self.list.builds;
        let sort = self.params.sort_every > 0 && builds.is_multiple_of(self.params.sort_every);
        let old = std::mem::take(&mut self.list);
        let carried = if sort {
            let order = neighbor::spatial_order(&self.grains.pos, &geo);
            let mut new_of_old = vec![0usize; order.len()];
            for (k, &o) in order.iter().enumerate() {
                new_of_old[o] = k;
            }
            self.grains.permute(&order);
            let wp = std::mem::take(&mut self.wall_pair);
            self.wall_pair = order.iter().map(|&k| wp[k]).collect();
            let wh = std::mem::take(&mut self.wall_hist);
            self.wall_hist = order.iter().map(|&k| wh[k]).collect();
            neighbor::remap_history(&old, &new_of_old)
        } else {
            old
        };
        let model = &self.model;
        let grains = &self.grains;
        self.list = self.install(|| neighbor::build(model, grains, &geo, Some(&carried)));
        self.x_ref.clone_from(&self.grains.pos);
        self.forget_touching();
    }

    /// The pair indices changed: the kernels recover the last touching set from the episode
    /// peaks at their next committed pass. The per-chunk bottom-wall states are dropped too
    /// (grains may have been permuted or replaced): every chunk's wall loop runs at the next
    /// force pass.
    pub(super) fn forget_touching(&mut self) {
        for s in &mut self.scratch {
            s.forget_touching();
        }
        self.wall.clear();
    }
}
