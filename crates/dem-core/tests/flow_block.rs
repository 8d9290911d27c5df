//! The grain pass hands the velocity-dependent force its grains in blocks of columns
//! (`ExternalForce::flow_lanes`): every mobile grain gets its own flow back, glued grains
//! none, however the grains fall into blocks; and an implementation that evaluates a block
//! its own way (here: in reverse order, filling glued lanes with garbage) gives bitwise the
//! same run as the per-grain default.

use std::sync::atomic::{AtomicUsize, Ordering};

use saltus_dem_core::{
    DVec2, Dem, DemParams, ExternalForce, FLOW_BLOCK, Flow, FlowLanes, FlowOut, GrainRef, Grains,
    LinearSpringDashpot,
};

/// A drag-like force whose velocity change names the grain: (tag · 10⁻⁹, r · 10⁻⁹) with the
/// tag in the grain's `ext` column, plus a linear damping so that the run's state depends on it.
#[derive(Clone, Copy)]
struct Tagged;

fn tagged_flow(g: GrainRef, dt: f64) -> Flow {
    let dv = DVec2::new(g.ext[0] * 1e-9, g.radius * 1e-9) - 0.3 * dt * g.vel;
    Flow {
        dv,
        dv_mean: 0.5 * dv,
    }
}

impl ExternalForce for Tagged {
    const DRAG: bool = true;
    const RECORD: bool = true;
    fn body_acceleration(&self) -> DVec2 {
        DVec2::new(0.0, -1.0)
    }
    fn flow(&self, g: GrainRef, _a: DVec2, dt: f64) -> Flow {
        tagged_flow(g, dt)
    }
}

/// The same force with a block evaluation of its own (reverse order).
#[derive(Clone, Copy)]
struct TaggedReversed;

impl ExternalForce for TaggedReversed {
    const DRAG: bool = true;
    const RECORD: bool = true;
    fn body_acceleration(&self) -> DVec2 {
        DVec2::new(0.0, -1.0)
    }
    fn flow(&self, g: GrainRef, _a: DVec2, dt: f64) -> Flow {
        tagged_flow(g, dt)
    }
    fn flow_lanes(&self, lanes: &FlowLanes, n: usize, dt: f64, out: &mut FlowOut) {
        assert!(n <= FLOW_BLOCK);
        for k in (0..n).rev() {
            let f = if lanes.mobile[k] {
                tagged_flow(lanes.grain(k), dt)
            } else {
                // never read by the grain pass
                Flow {
                    dv: DVec2::splat(f64::NAN),
                    dv_mean: DVec2::splat(1e300),
                }
            };
            out.set(k, f);
        }
    }
}

/// Grains of [`dem`]: two blocks of [`FLOW_BLOCK`] and a tail.
const N: usize = 2 * FLOW_BLOCK + 22;

/// A run of glued grains that covers the second block (a block with no mobile grain).
const GLUED_RUN: std::ops::Range<usize> = FLOW_BLOCK - 4..2 * FLOW_BLOCK + 2;

/// [`N`] grains with glued grains interleaved (every fifth) and the run [`GLUED_RUN`],
/// spread out so that few touch.
fn dem() -> Dem<saltus_dem_core::contact::Linear> {
    dem_of(N, false)
}

/// `n` grains laid out as in [`dem`] (rows of 60), with the tag k + 1 in `ext[0]`; `sorted`:
/// with the default spatial re-sort (at the first list build, then every few), else none
/// (the blocks are then those of the layout).
fn dem_of(n: usize, sorted: bool) -> Dem<saltus_dem_core::contact::Linear> {
    let mut g = Grains::default();
    for k in 0..n {
        let glued = k % 5 == 0 || GLUED_RUN.contains(&k);
        let d = 0.8 + 0.4 * k as f64 / n as f64;
        g.push(
            k as u32,
            DVec2::new(1.5 * (k % 60) as f64 + 0.5, 1.0 + 1.6 * (k / 60) as f64),
            DVec2::new(0.01 * k as f64, -0.02),
            0.0,
            d,
            glued,
        );
        g.ext[k] = [k as f64 + 1.0, 0.0, 0.0, 0.0];
    }
    let params = DemParams {
        length: 90.0,
        height: 4.0 + 1.6 * (n / 60) as f64,
        sort_every: if sorted {
            DemParams::default().sort_every
        } else {
            0
        },
        ..Default::default()
    };
    Dem::new(LinearSpringDashpot::default().model().unwrap(), params, g).unwrap()
}

/// After one step with `force`, every mobile grain has received exactly its own flow and
/// every glued grain none.
fn check_own_flows<E: ExternalForce>(force: &E) {
    let mut d = dem();
    let dt = d.dt();
    d.run(1, force).unwrap();
    let acc = d.take_external_accumulator();
    let g = d.grains();
    let (mut mobile, mut glued) = (0, 0);
    for i in 0..g.len() {
        if g.inv_mass[i] > 0.0 {
            mobile += 1;
            // exactly the grain's own flow, from its velocity at the step start
            let own = tagged_flow(
                GrainRef {
                    index: i,
                    pos: DVec2::ZERO,
                    vel: DVec2::new(0.01 * g.id[i] as f64, -0.02),
                    radius: g.radius[i],
                    ext: g.ext[i],
                },
                dt,
            );
            assert_eq!(acc[i], own.dv, "grain {}", g.id[i]);
        } else {
            glued += 1;
            assert_eq!(acc[i], DVec2::ZERO, "glued grain {} got a flow", g.id[i]);
        }
    }
    let expected_glued = (0..N)
        .filter(|&k| k % 5 == 0 || GLUED_RUN.contains(&k))
        .count();
    assert_eq!(
        (mobile, glued),
        (N - expected_glued, expected_glued),
        "grains by kind"
    );
    // the layout has what this test is for: a block without mobile grains, mixed blocks
    // and a tail
    let glued_at = |i: usize| g.inv_mass[i] == 0.0;
    assert!(
        (FLOW_BLOCK..2 * FLOW_BLOCK).all(glued_at),
        "an all-glued block"
    );
    assert!(
        (0..FLOW_BLOCK).any(glued_at) && !(0..FLOW_BLOCK).all(glued_at),
        "a mixed block"
    );
    let tail = N - N % FLOW_BLOCK..N;
    assert!(
        !tail.is_empty() && tail.clone().any(glued_at) && !tail.clone().all(glued_at),
        "a mixed tail"
    );
}

#[test]
fn every_mobile_grain_gets_its_own_flow_and_glued_grains_none() {
    // the per-grain default, and a block evaluation that fills the glued lanes with NaN and
    // 1e300 (a read of a glued lane would show in the accumulator or stop the run)
    check_own_flows(&Tagged);
    check_own_flows(&TaggedReversed);
}

/// Checks, for every grain handed over, that the lane's index and its constants belong to
/// one grain: `tags[index]` is the `ext[0]` captured before the step.
struct IndexCheck {
    tags: Vec<f64>,
    calls: AtomicUsize,
    wrong: AtomicUsize,
}

impl ExternalForce for IndexCheck {
    const DRAG: bool = true;
    const RECORD: bool = true;
    fn body_acceleration(&self) -> DVec2 {
        DVec2::new(0.0, -1.0)
    }
    fn flow(&self, g: GrainRef, _a: DVec2, dt: f64) -> Flow {
        self.calls.fetch_add(1, Ordering::Relaxed);
        if self.tags.get(g.index) != Some(&g.ext[0]) {
            self.wrong.fetch_add(1, Ordering::Relaxed);
        }
        tagged_flow(g, dt)
    }
}

/// Across grain chunks (1 100 grains: chunks of 512 start at grains 0, 512 and 1 024) and
/// threads, each block's lanes carry the indices of their own grains.
#[test]
fn lanes_carry_their_grains_indices_in_every_chunk() {
    for threads in [1, 2] {
        let mut d = dem_of(1100, true).with_threads(threads).unwrap();
        // a first step builds the neighbour list, which re-sorts the grains (so that a lane
        // carrying a grain's id or its place in the layout instead of its index would show);
        // the checked step keeps their order (nothing moves out of its allowance in one step)
        d.run(1, &Tagged).unwrap();
        let tags: Vec<f64> = d.grains().ext.iter().map(|e| e[0]).collect();
        let ids = d.grains().id.clone();
        assert!(
            ids.iter().enumerate().any(|(k, &id)| id as usize != k),
            "the first step re-sorted the grains"
        );
        let mobile = d.grains().inv_mass.iter().filter(|&&m| m > 0.0).count();
        let force = IndexCheck {
            tags,
            calls: AtomicUsize::new(0),
            wrong: AtomicUsize::new(0),
        };
        d.run(1, &force).unwrap();
        assert_eq!(
            force.calls.load(Ordering::Relaxed),
            mobile,
            "one call per mobile grain ({threads} threads)"
        );
        assert_eq!(
            force.wrong.load(Ordering::Relaxed),
            0,
            "lanes whose index is not their grain's ({threads} threads)"
        );
        assert_eq!(
            d.grains().id,
            ids,
            "the grains were re-sorted in the checked step"
        );
    }
}

/// Over 300 steps, in the layout's blocks and with the grains re-sorted every few list
/// builds.
#[test]
fn a_block_evaluation_of_its_own_gives_bitwise_the_per_grain_run() {
    for sorted in [false, true] {
        let (mut a, mut b) = (dem_of(N, sorted), dem_of(N, sorted));
        a.run(300, &Tagged).unwrap();
        b.run(300, &TaggedReversed).unwrap();
        assert_eq!(a.state_hash(), b.state_hash(), "sorted: {sorted}");
        assert_eq!(
            a.take_external_accumulator(),
            b.take_external_accumulator(),
            "sorted: {sorted}"
        );
    }
}
