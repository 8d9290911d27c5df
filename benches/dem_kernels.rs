//! Criterion benchmarks of the DEM kernels (issue 3): neighbour search (a fresh build, and a
//! rebuild carrying the contact histories of the list in use, as runs do), contact forces and
//! integration at 10³, 10⁴ and 10⁵ grains, plus 100 full steps; and the integration pass
//! with fluid drag (the grain pass's drag branch and its blocks, `FluidForce::flow_lanes`:
//! issue 10), whose excess over the plain integration is the drag path's cost per grain: the
//! drag itself and the drag branch's extra grain-pass work (v(dt), the drag impulse, the
//! block hand-over); and 100 full steps with drag, with the DEM's kernels (pair kernel and
//! grain pass) in the build chosen at run time (AVX2 where the CPU has it) and in the
//! baseline build (their ratio, in one process, is what that run-time dispatch buys; the
//! drag's own block kernel is AVX2 in both). Each kernel bench iterates one pass on an
//! evolving state (the drift of a pass without forces), so read them as throughput of the
//! pass, not of a physical state.
//!
//! `cargo bench --bench dem_kernels`. In CI, `cargo test --benches` would run each once;
//! timings are never asserted (the machines are shared).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use saltus::coupling::forces::{FluidForce, drag_constants};
use saltus::dem::bed::{Polydispersity, Uniform, glued_layer};
use saltus::dem::contact::Linear;
use saltus::dem::neighbor::{self, ListGeometry};
use saltus::dem::{DVec2, Dem, DemParams, Gravity, LinearSpringDashpot, Tangential};
use saltus::drag::Spherical;

#[path = "../tests/support/wind.rs"]
mod wind;

/// A dense 10-layer bed of `n` grains on a slightly compressed staggered lattice (about two
/// contacts per grain, like a settled bed) over a glued layer, with small random velocities.
///
/// Not a saltation bed: the compressed lattice springs apart, and after the 50 steps the
/// benches run first, 8 792 of its 9 992 grains at n = 10⁴ (logged once in stop 28; 88 % of
/// all, nearly all of the mobile ones) are faster than `neighbor::ALLOWANCE_FAST`. The
/// `neighbour_*` and `contact_forces` numbers therefore describe a dense collisional
/// regime, in which the wider lists for fast grains are off (more than
/// `neighbor::FAST_SHARE_MAX` of the mobile grains are fast); a saltation run's builds are
/// 0.5–1.2 % fast (the paper-scale scene) and keep them. Kept as it is because earlier
/// stops' numbers refer to this bed.
fn bed(n: usize) -> Dem<Linear> {
    let layers = 10usize;
    let length = (n / (layers + 1)) as f64;
    let poly = Polydispersity::default();
    let mut rng = Uniform::new(1);
    let mut g = glued_layer(length, &poly, &mut rng, 0);
    let n0 = g.len();
    let nx = length as usize;
    for k in 0..nx * layers {
        let (col, row) = (k % nx, k / nx);
        let x = (col as f64 + 0.5 + 0.5 * (row % 2) as f64) % length;
        let z = 1.45 + 0.88 * row as f64;
        g.push(
            (n0 + k) as u32,
            DVec2::new(x, z),
            DVec2::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1)),
            0.0,
            rng.range(0.8, 1.2),
            false,
        );
    }
    let model = LinearSpringDashpot {
        stiffness: Some(2e5),
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
        ..Default::default()
    }
    .model()
    .expect("model");
    let params = DemParams {
        length,
        height: 40.0,
        dt: Some(1e-4),
        ..Default::default()
    };
    Dem::new(model, params, g)
        .expect("bed")
        .with_threads(1)
        .expect("pool")
}

fn kernels(c: &mut Criterion) {
    let g = Gravity::default();
    // a log-law wind from z = 8 (inside the top layers of the bed, whose surface is near
    // z = 10), s = 2000, Ga = 10 in internal units, the default drag law
    let table = wind::log_law(8.0);
    let law = Spherical::default();
    let fluid = wind::fluid();
    let wind = FluidForce {
        law: &law,
        table: &table,
    };
    for n in [1_000usize, 10_000, 100_000] {
        let mut dem = bed(n);
        dem.run(50, &g).expect("run");
        let grains = dem.grains().len();
        let geo = ListGeometry {
            length: dem.params().length,
            skin: 0.2,
            max_radius: 0.6,
        };
        let mut grp = c.benchmark_group("dem");
        grp.throughput(Throughput::Elements(grains as u64));
        grp.bench_with_input(BenchmarkId::new("neighbour_search", n), &n, |b, _| {
            b.iter(|| black_box(neighbor::build(dem.model(), dem.grains(), &geo, None).len()))
        });
        // a rebuild as a run does it: the contact histories carried over from the list in use
        grp.bench_with_input(BenchmarkId::new("neighbour_rebuild", n), &n, |b, _| {
            b.iter(|| {
                let old = Some(dem.neighbor_list());
                black_box(neighbor::build(dem.model(), dem.grains(), &geo, old).len())
            })
        });
        grp.bench_with_input(BenchmarkId::new("contact_forces", n), &n, |b, _| {
            b.iter(|| black_box(dem.bench_force_kernel(&g)))
        });
        grp.bench_with_input(BenchmarkId::new("integration", n), &n, |b, _| {
            b.iter(|| dem.bench_integrate_kernel(&g))
        });
        // the same pass with drag, on a second bed (the plain one keeps its own state)
        let mut windy = bed(n);
        windy.set_external_constants(|r| drag_constants(&law, fluid, r));
        windy.run(50, &wind).expect("run");
        grp.bench_with_input(BenchmarkId::new("integration_with_drag", n), &n, |b, _| {
            b.iter(|| windy.bench_integrate_kernel(&wind))
        });
        grp.finish();
        let mut run = c.benchmark_group("dem_steps");
        run.throughput(Throughput::Elements((grains * 100) as u64));
        run.sample_size(10);
        run.bench_with_input(BenchmarkId::new("100_steps", n), &n, |b, _| {
            b.iter(|| dem.run(100, &g).expect("run"))
        });
        // full steps with drag (the coupled runs' grain pass: wall loop where a grain
        // may touch the wall, force sums and kicks, drag block, drifts), in the build
        // chosen at run time and in the baseline build (`Dem::set_baseline_kernels`), each
        // on its own bed
        // (fresh beds after 50 steps each: `windy` has been through the passes above)
        let windy_bed = |baseline: bool| {
            let mut d = bed(n);
            d.set_external_constants(|r| drag_constants(&law, fluid, r));
            d.set_baseline_kernels(baseline);
            d.run(50, &wind).expect("run");
            d
        };
        let mut windy_run = windy_bed(false);
        run.bench_with_input(BenchmarkId::new("100_steps_with_drag", n), &n, |b, _| {
            b.iter(|| windy_run.run(100, &wind).expect("run"))
        });
        let mut windy_base = windy_bed(true);
        run.bench_with_input(
            BenchmarkId::new("100_steps_with_drag_baseline_build", n),
            &n,
            |b, _| b.iter(|| windy_base.run(100, &wind).expect("run")),
        );
        run.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
