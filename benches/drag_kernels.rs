//! The drag step per grain (`saltus_drag_laws::integrate`), on its fast path (saltation:
//! x = dt/τ_p ~ 10⁻⁵), for 1 024 independent grains: the cost that the coupled grain pass adds
//! to a DEM step. `cargo bench --bench drag_kernels`.

use criterion::{Bencher, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec2;
use saltus_drag_laws::integrate::{
    BLOCK, GrainConstants, LaneSteps, Lanes, drag_step_in_profile, drag_steps_fast,
    drag_steps_fast_dispatch,
};
use saltus_drag_laws::{DragLaw, Fluid, Grain, Spherical};
use std::hint::black_box;

fn kernels(c: &mut Criterion) {
    // terrestrial aeolian saltation in internal units (d = g̃ = ρp = 1): s = 2000, Ga = 10
    let s = 2000.0f64;
    let fluid = Fluid {
        density: 1.0 / s,
        viscosity: s.sqrt() / 10.0,
    };
    let law = Spherical::default();
    let n = 1024;
    let consts: Vec<GrainConstants> = (0..n)
        .map(|i| {
            law.grain_constants(
                fluid,
                Grain {
                    diameter: 0.9 + 0.2 * (i as f64 / n as f64),
                    density: 1.0,
                },
            )
        })
        .collect();
    // grains from rest in the bed to 10 √(g̃d) hops
    let vel: Vec<DVec2> = (0..n)
        .map(|i| {
            let t = i as f64 / n as f64;
            DVec2::new(10.0 * t * t, 2.0 * (t - 0.5))
        })
        .collect();
    let acc: Vec<DVec2> = (0..n)
        .map(|i| DVec2::new(0.0, -1.0 + (i % 7) as f64))
        .collect();
    let dt = 1.28e-4;
    let mut g = c.benchmark_group("drag");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_with_input(BenchmarkId::new("fast_path_step", n), &n, |b, _| {
        b.iter(|| {
            let mut sum = DVec2::ZERO;
            for i in 0..n {
                let u = 8.0 * (i as f64 / n as f64);
                let st = drag_step_in_profile(&law, &consts[i], vel[i], acc[i], dt, u, |_| u);
                sum += st.dv + st.dv_mean;
            }
            black_box(sum)
        })
    });
    // the grain pass's way: lanes filled per block of BLOCK grains, then one kernel call per block
    let blocks = |b: &mut Bencher<'_>, kernel: &dyn Fn(&Lanes, usize, &mut LaneSteps)| {
        let mut lanes = Lanes::default();
        let mut out = LaneSteps::default();
        b.iter(|| {
            let mut sum = DVec2::ZERO;
            for lo in (0..n).step_by(BLOCK) {
                let m = BLOCK.min(n - lo);
                for k in 0..m {
                    let i = lo + k;
                    lanes.set(k, vel[i], acc[i], 8.0 * (i as f64 / n as f64), &consts[i]);
                }
                kernel(&lanes, m, &mut out);
                for k in 0..m {
                    let st = out.get(k);
                    sum += st.dv + st.dv_mean;
                }
            }
            black_box(sum)
        })
    };
    g.bench_with_input(BenchmarkId::new("fast_path_blocks", n), &n, |b, _| {
        blocks(b, &|l, m, o| {
            drag_steps_fast(&law, l.refs(), m, dt, o.refs_mut())
        })
    });
    g.bench_with_input(
        BenchmarkId::new("fast_path_blocks_dispatch", n),
        &n,
        |b, _| {
            blocks(b, &|l, m, o| {
                drag_steps_fast_dispatch(&law, l.refs(), m, dt, o.refs_mut())
            })
        },
    );
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
