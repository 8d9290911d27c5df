//! When and how the neighbour list is rebuilt.
//!
//! The list holds every pair within r_i + r_j + skin at its build. A pair that is not in it
//! can only come into contact once the two grains together have moved more than the skin, so
//! the list stays valid while the two largest displacements since the build sum to less than
//! the skin. The displacements are measured from the positions at the build ([`Dem::x_ref`]),
//! not bounded by the largest speed: a few fast saltating grains no longer force a rebuild
//! every few steps, and the reference positions are part of the state, so a resumed run
//! rebuilds at the same steps as an uninterrupted one.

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

    /// Whether the list must be rebuilt before the next force evaluation, given the two
    /// largest squared displacements since the last build.
    #[inline]
    pub(super) fn rebuild_due(&self, disp2: (u64, u64)) -> bool {
        f64::from_bits(disp2.0).sqrt() + f64::from_bits(disp2.1).sqrt() > self.params.skin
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
    /// peaks at their next committed pass.
    pub(super) fn forget_touching(&mut self) {
        for s in &mut self.scratch {
            s.forget_touching();
        }
    }
}
