//! Statistics against analytic cases.

use saltus_analysis::stats::{
    GrainSample, ProfileAccumulator, batch_means, batch_means_converged, interpolate_within, regime,
};
use saltus_analysis::vtk::{Snapshot, read_pvd, write_pvd, write_vtp};

/// A synthetic steady state: a packed bed (z < 10, ρ = 0.5, at rest, non-contact
/// acceleration −1 balanced by contacts) under a dilute layer (10 ≤ z < 20, ρ = 0.01) with
/// v_x = 2(z − 10), v_z² = 4, a_x = 0.1, a_z = −1. Analytic: Q = ∫ρ v_x = 0.01·[(z−10)²]
/// = 1.0; τ_g(10) = 0.01·0.1·10 = 0.01; p_g(10) = 0.01·10 = 0.1; M0 = 0.1; v̄_x = 10;
/// v̄_x^q = ∫ρv²/Q = 0.01·(4/3)·1000/1 = 13.333; M_q = Q²/∫ρv² = 0.075; z̄ = 5; hop = 4.
#[test]
fn synthetic_profiles() {
    let (length, dz) = (50.0, 0.05);
    let mut acc = ProfileAccumulator::new(0.0, 30.0, dz, length);
    // place "grains" of mass m at bin centres so the concentrations are exact
    for _ in 0..3 {
        let mut s = Vec::new();
        let nb = (20.0 / dz) as usize;
        for k in 0..nb {
            let z = (k as f64 + 0.5) * dz;
            let (rho, vx, vz2, ax): (f64, f64, f64, f64) = if z < 10.0 {
                (0.5, 0.0, 0.0, 0.0)
            } else {
                (0.01, 2.0 * (z - 10.0), 4.0, 0.1)
            };
            let m = rho * length * dz;
            let vz = vz2.sqrt();
            // two grains per bin with ±v_z so ⟨v_z²⟩ = 4 and ⟨v_z⟩ = 0
            s.push(GrainSample {
                z,
                mass: 0.5 * m,
                vel: [vx, vz],
                acc: [ax, -1.0],
            });
            s.push(GrainSample {
                z,
                mass: 0.5 * m,
                vel: [vx, -vz],
                acc: [ax, -1.0],
            });
        }
        acc.add_sample(s);
    }
    let p = acc.profiles();
    let zs = 10.0;
    let q = p.quantities(zs);
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * b.abs();
    // the linear v_x is sampled at bin centres: midpoint rule exact for linear, O(dz²) for z²
    assert!(close(q.q, 1.0, 1e-9), "Q {}", q.q);
    assert!(close(q.m0, 0.1, 1e-9), "M0 {}", q.m0);
    assert!(close(q.vx_bar, 10.0, 1e-9), "vx_bar {}", q.vx_bar);
    assert!(close(q.vxq_bar, 40.0 / 3.0, 1e-4), "vxq_bar {}", q.vxq_bar);
    assert!(close(q.mq, 0.075, 1e-4), "Mq {}", q.mq);
    assert!(close(q.z_bar, 5.0, 1e-9), "z_bar {}", q.z_bar);
    assert!(close(q.hop_height, 4.0, 1e-9), "hop {}", q.hop_height);
    // τ_g and p_g at the first bin above the surface (centre 10.025): one half bin less
    assert!(
        close(q.tau_g0, 0.01 * 0.1 * (10.0 - 0.5 * dz), 1e-9),
        "tau_g0 {}",
        q.tau_g0
    );
    assert!(
        close(q.p_g0, 0.01 * (10.0 - 0.5 * dz), 1e-9),
        "p_g0 {}",
        q.p_g0
    );
    assert_eq!(regime(q.hop_height), "saltation");
    assert_eq!(regime(0.3), "bedload");
    // the bed surface criterion: max of p_g d<v_x>/dz is at the bed/transport interface
    let s = p.bed_surface();
    assert!((s - 10.0).abs() <= 2.0 * dz, "bed surface {s}");
}

/// Sampling noise in a dilute layer far above the bed (a handful of grains whose ⟨v_x⟩
/// jumps by 50 between adjacent bins, where p_g is still ≈ 9 % of its value at the bed
/// surface, so that p_g d⟨v_x⟩/dz there is 25× its value at the interface) must not
/// move the bed surface there: it stays at the bed/transport interface.
#[test]
fn bed_surface_ignores_noise_in_the_dilute_layer() {
    let (length, dz) = (50.0, 0.05);
    let mut acc = ProfileAccumulator::new(0.0, 50.0, dz, length);
    let mut s = Vec::new();
    let nb = (40.0 / dz) as usize;
    for k in 0..nb {
        let z = (k as f64 + 0.5) * dz;
        let (rho, vx) = if z < 10.0 {
            (0.5, 0.0)
        } else if z < 12.0 {
            (0.05, 2.0 * (z - 10.0))
        } else {
            // dilute layer with alternating bin velocities (noise)
            (0.0005, if k % 2 == 0 { 20.0 } else { 70.0 })
        };
        s.push(GrainSample {
            z,
            mass: rho * length * dz,
            vel: [vx, 0.0],
            acc: [0.0, -1.0],
        });
    }
    acc.add_sample(s);
    let p = acc.profiles();
    let k20 = p.z.iter().position(|&z| z > 20.0).unwrap();
    let k10 = p.z.iter().position(|&z| z > 10.0).unwrap();
    assert!(
        p.p_g[k20] > 0.08 * p.p_g[k10],
        "the noise sits where p_g is sizeable"
    );
    let zs = p.bed_surface();
    assert!((zs - 10.0).abs() <= 2.0 * dz, "bed surface {zs}");
}

/// Batch-means errors of an AR(1) series x_t = φ x_{t−1} + ε_t (unit innovations) have the
/// known asymptotic variance of the mean σ²/(n(1−φ)²): the estimate agrees within 20 %, and
/// the naive i.i.d. error would be (1+φ)/(1−φ) = 19× too optimistic in variance.
#[test]
fn batch_means_on_ar1() {
    let phi = 0.9;
    let n = 200_000;
    let mut x = 0.0;
    let mut state: u64 = 12345;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut series = Vec::with_capacity(n);
    for _ in 0..n {
        let (u1, u2) = (uniform().max(1e-300), uniform());
        let eps = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        x = phi * x + eps;
        series.push(x);
    }
    let exact = (1.0 / (n as f64 * (1.0 - phi) * (1.0 - phi))).sqrt();
    let (_, e1) = batch_means(&series, 20).unwrap();
    let (_, e2) = batch_means_converged(&series).unwrap();
    assert!(
        (e1 / exact - 1.0).abs() < 0.35,
        "batch means error {e1} vs exact {exact}"
    );
    assert!(
        (e2 / exact - 1.0).abs() < 0.2,
        "blocking error {e2} vs exact {exact}"
    );
}

#[test]
fn vtk_files_are_well_formed() {
    let dir = std::env::temp_dir().join(format!("saltus-vtk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = Snapshot {
        id: &[1, 2],
        pos: &[[0.5, 0.5], [1.5, 2.0]],
        vel: &[[0.0, 0.0], [1.0, -2.0]],
        spin: &[0.0, 3.0],
        radius: &[0.5, 0.45],
        glued: &[1, 0],
    };
    let p = dir.join("a.vtp");
    write_vtp(&p, &s).unwrap();
    // read back with an independent VTK reader
    let vtk = vtkio::Vtk::import(&p).unwrap();
    match vtk.data {
        vtkio::model::DataSet::PolyData { pieces, .. } => {
            let piece = match &pieces[0] {
                vtkio::model::Piece::Inline(p) => p.clone(),
                _ => panic!("inline piece expected"),
            };
            assert_eq!(piece.num_points(), 2);
            assert!(piece.data.point.iter().any(|a| a.name() == "velocity"));
        }
        _ => panic!("PolyData expected"),
    }
    let entries = vec![(0.0, "a.vtp".to_string()), (1.25, "snapshots/b.vtp".into())];
    write_pvd(&dir.join("s.pvd"), &entries).unwrap();
    assert!(
        std::fs::read_to_string(dir.join("s.pvd"))
            .unwrap()
            .contains("timestep=\"0\"")
    );
    // a resumed run reads the series back to extend it
    assert_eq!(read_pvd(&dir.join("s.pvd")).unwrap(), entries);
    std::fs::remove_dir_all(&dir).ok();
}

proptest::proptest! {
    /// Linear interpolation reproduces any straight line y = a + b x exactly (to round-off) on
    /// unevenly spaced knots, gives a knot's own value bitwise at the knot, and nothing
    /// outside the knots.
    #[test]
    fn interpolation_within_the_knots(
        steps in proptest::collection::vec(0.01f64..3.0, 2..20),
        a in -5.0f64..5.0,
        b in -5.0f64..5.0,
        t in 0.0f64..1.0,
    ) {
        let mut xs = vec![-1.0];
        for d in &steps {
            xs.push(xs.last().unwrap() + d);
        }
        let ys: Vec<f64> = xs.iter().map(|x| a + b * x).collect();
        let (lo, hi) = (xs[0], *xs.last().unwrap());
        let x = lo + t * (hi - lo);
        let y = interpolate_within(&xs, &ys, x).unwrap();
        let scale = a.abs() + b.abs() * (hi.abs() + 1.0);
        proptest::prop_assert!((y - (a + b * x)).abs() <= 1e-13 * scale, "{y} vs {}", a + b * x);
        for (k, (&xk, &yk)) in xs.iter().zip(&ys).enumerate() {
            proptest::prop_assert_eq!(interpolate_within(&xs, &ys, xk).map(f64::to_bits), Some(yk.to_bits()), "knot {}", k);
        }
        proptest::prop_assert_eq!(interpolate_within(&xs, &ys, lo - 1e-9), None);
        proptest::prop_assert_eq!(interpolate_within(&xs, &ys, hi + 1e-9), None);
        proptest::prop_assert_eq!(interpolate_within(&xs[..1], &ys[..1], lo), None);
    }
}
