//! The grain pass hands the velocity-dependent force its grains in blocks of columns
//! (`ExternalForce::flow_lanes`): every mobile grain gets its own flow back, glued grains
//! none, however the grains fall into blocks; and an implementation that evaluates a block
//! its own way (here: in reverse order, filling glued lanes with garbage) gives bitwise the
//! same run as the per-grain default.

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

/// 150 grains (blocks of 32, a tail of 22) with glued grains interleaved (every fifth) and a
/// run of 40 glued grains (a block with no mobile grain), spread out so that few touch.
fn dem() -> Dem<saltus_dem_core::contact::Linear> {
    let mut g = Grains::default();
    for k in 0..150usize {
        let glued = k % 5 == 0 || (60..100).contains(&k);
        let d = 0.8 + 0.4 * k as f64 / 150.0;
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
        height: 20.0,
        ..Default::default()
    };
    Dem::new(LinearSpringDashpot::default().model().unwrap(), params, g).unwrap()
}

#[test]
fn every_mobile_grain_gets_its_own_flow_and_glued_grains_none() {
    let mut d = dem();
    let dt = d.dt();
    d.run(1, &Tagged).unwrap();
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
    assert_eq!((mobile, glued), (150 - 30 - 32, 62), "grains by kind");
}

#[test]
fn a_block_evaluation_of_its_own_gives_bitwise_the_per_grain_run() {
    let (mut a, mut b) = (dem(), dem());
    a.run(300, &Tagged).unwrap();
    b.run(300, &TaggedReversed).unwrap();
    assert_eq!(a.state_hash(), b.state_hash());
    assert_eq!(a.take_external_accumulator(), b.take_external_accumulator());
}
