//! Criterion benchmarks of the DEM kernels (issue 3): neighbour search, contact forces and
//! integration at 10³, 10⁴ and 10⁵ grains, plus 100 full steps.
//!
//! `cargo bench --bench dem_kernels`. In CI, `cargo test --benches` would run each once;
//! timings are never asserted (the machines are shared).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use saltus::dem::bed::{Polydispersity, Uniform, glued_layer};
use saltus::dem::contact::Linear;
use saltus::dem::neighbor::{self, ListGeometry};
use saltus::dem::{DVec2, Dem, DemParams, Gravity, LinearSpringDashpot, Tangential};

/// A dense 10-layer bed of `n` grains on a slightly compressed staggered lattice (about two
/// contacts per grain, like a settled bed) over a glued layer, with small random velocities.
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
        grp.bench_with_input(BenchmarkId::new("contact_forces", n), &n, |b, _| {
            b.iter(|| black_box(dem.bench_force_kernel(&g)))
        });
        grp.bench_with_input(BenchmarkId::new("integration", n), &n, |b, _| {
            b.iter(|| dem.bench_integrate_kernel(&g))
        });
        grp.finish();
        let mut run = c.benchmark_group("dem_steps");
        run.throughput(Throughput::Elements((grains * 100) as u64));
        run.sample_size(10);
        run.bench_with_input(BenchmarkId::new("100_steps", n), &n, |b, _| {
            b.iter(|| dem.run(100, &g).expect("run"))
        });
        run.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
