//! The grain → fluid projection (`saltus_coupling::forces::project_exchange`): every grain's
//! volume, drag force and exchange coefficient spread over the fluid cells it overlaps, once
//! per fluid update. On the default scene's grid (uniform cells of 0.05 d, ~20 per grain)
//! and as many grains as its bed: 1 079 grains of 0.8–1.2 d scattered over 0.5–7.5 d, 72 of
//! them 8–18 d up, one in eight glued (anywhere: the kernel does not care where).
//! `cargo bench --bench exchange_kernels`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec2;
use saltus_coupling::forces::{ExchangeBuffers, project_exchange};
use saltus_dem_core::Grains;
use saltus_drag_laws::{Fluid, Spherical};
use saltus_fluid_rans::GridSpec;
use std::hint::black_box;

fn kernels(c: &mut Criterion) {
    // the default scene's grid (scene.rs `FluidGrid::default`) in a 60 d column
    let grid = GridSpec {
        dz: 0.05,
        uniform_height: 20.0,
        stretch: 1.05,
        height: 60.0,
    }
    .build()
    .expect("grid");
    let (n, length) = (1079usize, 120.0);
    // a deterministic scatter (a linear congruential sequence): a bed 7 d deep and 72 grains
    // up to 10 d above it
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut scatter: Vec<(f64, f64, f64, bool)> = (0..n)
        .map(|i| {
            let d = 0.8 + 0.4 * next();
            let x = length * next();
            let z = if i % 15 == 0 {
                8.0 + 10.0 * next()
            } else {
                0.5 + 7.0 * next()
            };
            (x, z, d, i % 8 == 0)
        })
        .collect();
    // in the DEM's spatial order (neighbor.rs `spatial_order`): by x cell, then z cell, of
    // the list's cell size (2 max radii + skin ≈ 1.4 d)
    let cell = |v: f64| (v / 1.4).floor() as i64;
    scatter.sort_by_key(|&(x, z, _, _)| (cell(x), cell(z)));
    let mut g = Grains::default();
    let mut dv = Vec::new();
    for (i, &(x, z, d, glued)) in scatter.iter().enumerate() {
        g.push(
            i as u32,
            DVec2::new(x, z),
            DVec2::new(3.0 * next(), next() - 0.5),
            0.0,
            d,
            glued,
        );
        dv.push(DVec2::new(1e-3 * next(), 1e-4 * next()));
    }
    let u: Vec<f64> = grid
        .centres()
        .iter()
        .map(|z| 2.5 * (1.0 + z).ln())
        .collect();
    let law = Spherical::default();
    let fluid = Fluid {
        density: 1.0 / 2000.0,
        viscosity: 2000f64.sqrt() / 10.0,
    };
    let interval = 10.0 * 1.28e-4;
    let mut out = ExchangeBuffers::new(grid.len());
    // on a one-thread pool, as in a one-thread run (`Dem::install`): the kernel's cost,
    // without rayon's hand-offs between threads
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut group = c.benchmark_group("exchange");
    group.throughput(Throughput::Elements(n as u64));
    group.bench_with_input(BenchmarkId::new("project", n), &n, |b, _| {
        pool.install(|| {
            b.iter(|| {
                project_exchange(&g, &dv, &law, fluid, &u, &grid, interval, length, &mut out);
                black_box(out.force[10])
            })
        })
    });
    group.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
