//! Coupled DEM–RANS runs: checkpoint/restart, the clear-water limit, stiff and extreme
//! conditions, and instability reports. Small domains: these run in CI.

use std::path::{Path, PathBuf};

use saltus::coupling::output::RunReport;
use saltus::coupling::{
    Control, CouplingError, Scene, StopReason, build, extension_is_exact, resume, resume_extended,
};
use saltus::dem::{ContactChoice, Tangential};
use saltus::fluid::{LawOfTheWall, MixingLengthDamped};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

fn scene_file(name: &str) -> Scene {
    Scene::parse(&std::fs::read_to_string(scenes_dir().join(name)).unwrap()).unwrap()
}

/// Keeps every checkpoint with its simulated time; with `always_due`, asks for a wall-clock
/// checkpoint at every check of the run loop.
#[derive(Default)]
struct Keep {
    kept: Vec<(f64, Vec<u8>)>,
    always_due: bool,
}

impl Control for Keep {
    fn checkpoint_due(&mut self, _wall: f64) -> bool {
        self.always_due
    }
    fn checkpoint(&mut self, bytes: &[u8], r: &RunReport) -> Result<(), CouplingError> {
        self.kept.push((r.time, bytes.to_vec()));
        Ok(())
    }
}

/// A small two-way saltation scene with the tangential-spring contact model (so that the
/// checkpoint must carry per-contact history) and statistics running across the cut.
fn small_saltation() -> Scene {
    let mut s = Scene::default_scene();
    s.domain.length = 30.0;
    s.domain.height = 40.0;
    s.domain.bed_layers = 4.0;
    if let ContactChoice::Linear(p) = &mut s.contact {
        p.tangential = Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        };
    }
    s.flow.as_mut().unwrap().fluid_every = 7; // not a divisor of the steps between events
    s.time.spin_up = 0.5;
    s.time.duration = 3.0;
    s.time.max_wall_seconds = None;
    s.outputs.checkpoint_every_time = Some(1.6);
    s
}

#[test]
fn resumed_run_is_bitwise_identical_to_an_uninterrupted_one() {
    let scene = small_saltation();
    let here = Path::new(".");
    let mut a = build(scene.clone(), here, Some(2), |_, _| {}).unwrap();
    let mut keep = Keep::default();
    assert_eq!(a.run(&mut keep), StopReason::Duration);
    let bytes = keep
        .kept
        .first()
        .expect("a checkpoint was written at t0 + 1.6")
        .1
        .clone();
    // the cut lies inside the averaging window: statistics must continue exactly too
    let ra = a.report();
    assert!(ra.series[0].len() > 10);
    // the exchange conserves momentum (the raw balance is not meaningful in a 3-unit run)
    let (res, z) = ra.residual.unwrap();
    // what remains is the Newton linearisation of the turbulent stress in the implicit
    // step, second order in the velocity change per update (measured 4.8e-6 here)
    eprintln!("momentum residual {res:.2e} at z = {z:.2}");
    assert!(res < 1e-4, "momentum residual {res} at z = {z}");
    // resume on a different thread count
    let mut b = resume(scene.clone(), &bytes, Some(1)).unwrap();
    assert!(b.report().time < ra.time - 1.0);
    let mut kept_b = Keep::default();
    assert_eq!(b.run(&mut kept_b), StopReason::Duration);
    // the resumed run writes the next checkpoint 1.6 later, not the one it resumed from
    // again (which it did one step after resuming while the clock advanced only after the
    // write)
    let resumed_at = keep.kept[0].0;
    let b_times: Vec<f64> = kept_b.kept.iter().map(|k| k.0).collect();
    let a_times: Vec<f64> = keep.kept[1..].iter().map(|k| k.0).collect();
    assert_eq!(b_times, a_times, "resumed at t = {resumed_at}");
    assert_eq!(a.state_hash(), b.state_hash());
    let rb = b.report();
    assert_eq!(ra.steps, rb.steps);
    assert_eq!(ra.series, rb.series);
    assert_eq!(
        ra.fluid.as_ref().unwrap().u_final,
        rb.fluid.as_ref().unwrap().u_final
    );
    // and an uninterrupted run without any checkpoint gives the same state
    let mut plain = scene.clone();
    plain.outputs.checkpoint_every_time = None;
    let mut c = build(plain, here, Some(1), |_, _| {}).unwrap();
    c.run(&mut ());
    assert_eq!(a.state_hash(), c.state_hash());
    // a checkpoint of a different scene is refused with a clear error
    let mut other = scene;
    other.seed += 1;
    let e = resume(other, &bytes, None).err().expect("scene mismatch");
    assert!(e.to_string().contains("scene"), "{e}");
}

/// A finished run extended to a longer averaging duration (`resume_extended`, what
/// `saltus run --resume DIR --duration D` does) continues exactly as the run started with
/// that duration: the same state, samples and statistics blocks, from the checkpoint
/// written when the run ended as from one written before. The old end falls on a report,
/// where a run that goes on opens a new statistics block and one that ends does not: the
/// extension must open it (the state hash covers every block's sums).
#[test]
fn a_finished_run_extended_is_bitwise_the_longer_run() {
    let mut short = small_saltation();
    short.outputs.report_every = 0.5; // the end, t0 + 0.5 + 3.0, falls on a report
    // and on the second simulated-time checkpoint: written in the loop at the last step
    short.outputs.checkpoint_every_time = Some(1.75);
    let mut long = short.clone();
    long.time.duration = 4.5;
    let here = Path::new(".");
    let mut a = build(short.clone(), here, Some(1), |_, _| {}).unwrap();
    let mut kept = Keep::default();
    assert_eq!(a.run(&mut kept), StopReason::Duration);
    let ra = a.report();
    let end = ra.time;
    let last = ra.records.last().expect("reports during averaging");
    assert_eq!(last.time, end, "the short run ends on a report");
    let finished = a.checkpoint_bytes();
    assert_eq!(
        kept.kept.len(),
        2,
        "checkpoints at t0 + 1.75 and at the end"
    );
    let (t_last, at_end) = kept.kept[1].clone();
    assert_eq!(t_last, end);
    // resumed from the loop's checkpoint at the end, the run ends at once, as from the
    // final one (the end is decided before that checkpoint is written)
    let mut e = resume(short.clone(), &at_end, None).unwrap();
    assert_eq!(e.run(&mut ()), StopReason::Duration);
    assert_eq!(e.report().steps, ra.steps);
    assert_eq!(e.state_hash(), a.state_hash());
    let mut straight = build(long.clone(), here, Some(1), |_, _| {}).unwrap();
    assert_eq!(straight.run(&mut ()), StopReason::Duration);
    let rs = straight.report();
    assert!(rs.time > end + 1.4, "{} vs {end}", rs.time);
    // from the final checkpoint (on another thread count), from the loop's at the end and
    // from one inside the window
    let mid = kept.kept[0].1.clone();
    for (what, bytes) in [
        ("final", &finished),
        ("the loop's at the end", &at_end),
        ("mid-run", &mid),
    ] {
        let mut b = resume_extended(long.clone(), bytes, Some(2)).unwrap();
        assert_eq!(b.run(&mut ()), StopReason::Duration, "{what}");
        let rb = b.report();
        assert_eq!(b.state_hash(), straight.state_hash(), "{what}");
        assert_eq!(rb.steps, rs.steps, "{what}");
        assert_eq!(rb.series, rs.series, "{what}");
        let times = |r: &RunReport| r.records.iter().map(|x| x.time).collect::<Vec<_>>();
        assert_eq!(times(&rb), times(&rs), "{what}");
    }
    // with the same duration it is a plain resume: the finished run stays finished
    let mut c = resume_extended(short.clone(), &finished, None).unwrap();
    assert_eq!(c.run(&mut ()), StopReason::Duration);
    assert_eq!(c.state_hash(), a.state_hash());
    // refused: shorter, a target error, another scene; a plain resume refuses the longer one
    let mut shorter = short.clone();
    shorter.time.duration = 2.0;
    let e = resume_extended(shorter, &finished, None)
        .err()
        .expect("shorter");
    assert!(e.to_string().contains("time.duration = 2"), "{e}");
    // a run with a target error (too small to stop this one)
    let mut short_target = short.clone();
    short_target.time.target_error = Some(1e-12);
    let mut t = build(short_target.clone(), here, Some(1), |_, _| {}).unwrap();
    assert_eq!(t.run(&mut ()), StopReason::Duration);
    let mut long_target = short_target;
    long_target.time.duration = 4.5;
    let e = resume_extended(long_target, &t.checkpoint_bytes(), None)
        .err()
        .expect("target");
    assert!(e.to_string().contains("time.target_error"), "{e}");
    let mut other = long.clone();
    other.seed += 1;
    let e = resume_extended(other, &finished, None)
        .err()
        .expect("other");
    assert!(e.to_string().contains("different scene"), "{e}");
    let e = resume(long, &finished, None).err().expect("plain resume");
    assert!(e.to_string().contains("different scene"), "{e}");
}

/// A run that stops at its target error writes a checkpoint due at that step only after
/// deciding to stop, so the checkpoint carries the ended phase: resumed from it, the run
/// stops at once with the same state (before, it took a step more and tested the target
/// again only at the next report). `extension_is_exact` says when extending a finished
/// run is bitwise: its old duration a whole number of sampling intervals.
#[test]
fn a_checkpoint_at_the_target_error_stop_resumes_stopped() {
    let mut scene = small_saltation();
    scene.time.sample_every = 0.02;
    scene.time.duration = 12.0;
    scene.outputs.report_every = 0.25;
    scene.outputs.checkpoint_every_time = None;
    scene.time.target_error = Some(10.0);
    let here = Path::new(".");
    let mut a = build(scene.clone(), here, Some(1), |_, _| {}).unwrap();
    let mut always = Keep {
        always_due: true,
        ..Keep::default()
    };
    assert_eq!(a.run(&mut always), StopReason::TargetError);
    let ra = a.report();
    assert!(
        ra.time < ra.t_average + scene.time.duration - 0.5,
        "{}",
        ra.time
    );
    let (t, last) = always.kept.last().unwrap().clone();
    assert_eq!(t, ra.time);
    let mut b = resume(scene.clone(), &last, None).unwrap();
    assert_eq!(b.run(&mut ()), StopReason::TargetError);
    assert_eq!(b.report().steps, ra.steps);
    assert_eq!(b.state_hash(), a.state_hash());
    let mut t = scene.time.clone();
    t.sample_every = 0.25;
    assert!(extension_is_exact(&t, 300.0) && extension_is_exact(&t, 3.0));
    assert!(!extension_is_exact(&t, 3.1) && !extension_is_exact(&t, 300.0 - 1e-4));
}

/// A checkpoint the caller fails to write (a full disk) stops the run with
/// `StopReason::OutputFailed`, not as an instability: the state is intact, and a
/// checkpoint of it resumes to the uninterrupted run's state. (Before, the I/O error
/// became `Unstable`, and `saltus run --resume` refuses unstable runs.)
#[test]
fn a_failed_checkpoint_write_is_an_output_failure_and_the_run_resumes() {
    struct DiskFull;
    impl Control for DiskFull {
        fn checkpoint(&mut self, _bytes: &[u8], _r: &RunReport) -> Result<(), CouplingError> {
            Err(CouplingError::Io {
                path: "checkpoint.bin".into(),
                reason: "No space left on device (os error 28)".into(),
            })
        }
    }
    let scene = small_saltation();
    let here = Path::new(".");
    let mut a = build(scene.clone(), here, Some(1), |_, _| {}).unwrap();
    let stop = a.run(&mut DiskFull);
    let StopReason::OutputFailed(what) = &stop else {
        panic!("expected an output failure, got {stop:?}");
    };
    assert!(
        what.starts_with("writing a checkpoint failed at t = ") && what.contains("os error 28"),
        "{what}"
    );
    // it stopped at the first simulated-time checkpoint, t0 + 1.6, well before the end
    let (t_stop, t_avg) = (a.report().time, a.report().t_average);
    assert!(t_stop < t_avg + 3.0 - 1.0, "{t_stop}");
    let mut b = resume(scene.clone(), &a.checkpoint_bytes(), Some(2)).unwrap();
    assert_eq!(b.run(&mut ()), StopReason::Duration);
    let mut c = build(scene, here, Some(1), |_, _| {}).unwrap();
    assert_eq!(c.run(&mut ()), StopReason::Duration);
    assert_eq!(b.state_hash(), c.state_hash());
    assert_eq!(b.report().series, c.report().series);
}

/// A wall-clock checkpoint that is due is written at the next check of the run loop (every
/// event, here every statistics sample), not only when that check happens to fall on a
/// fluid update. Before, the loop waited for an update boundary: with 50 steps per update,
/// checks land on one about once in 50, and a paper-scale run with
/// `checkpoint_every: 300` s went at least 19.6 min without a checkpoint or a status update
/// (2026-12-24). A checkpoint from between two updates (the grains carrying a partly
/// accumulated drag impulse) resumes bitwise identically.
#[test]
fn due_checkpoints_are_written_between_fluid_updates_and_resume_exactly() {
    let mut scene = small_saltation();
    scene.flow.as_mut().unwrap().fluid_every = 50;
    scene.outputs.checkpoint_every_time = None;
    let sample = scene.time.sample_every;
    let here = Path::new(".");
    let mut a = build(scene.clone(), here, Some(1), |_, _| {}).unwrap();
    let mut always = Keep {
        always_due: true,
        ..Keep::default()
    };
    assert_eq!(a.run(&mut always), StopReason::Duration);
    let (dt, t_average) = (a.report().dt, a.report().t_average);
    let times: Vec<f64> = always.kept.iter().map(|k| k.0).collect();
    let averaging: Vec<f64> = times
        .iter()
        .copied()
        .filter(|&t| t > t_average + sample)
        .collect();
    assert!(averaging.len() >= 8, "checkpoints at {times:?}");
    for w in averaging.windows(2) {
        assert!(
            w[1] - w[0] <= sample + 2.0 * dt,
            "no checkpoint between t = {} and {} (samples every {sample})",
            w[0],
            w[1]
        );
    }
    // resume from the first checkpoint of the window's second half that lies between two
    // fluid updates
    let mut b = always.kept[always.kept.len() / 2..]
        .iter()
        .map(|(t, bytes)| (*t, resume(scene.clone(), bytes, Some(2)).unwrap()))
        .find(|(_, b)| b.steps_since_fluid_update().is_some_and(|k| k != 0))
        .map(|(t, b)| {
            assert!((b.report().time - t).abs() < 1e-9);
            b
        })
        .expect("a checkpoint between two fluid updates");
    assert_eq!(b.run(&mut ()), StopReason::Duration);
    assert_eq!(a.state_hash(), b.state_hash());
    let (ra, rb) = (a.report(), b.report());
    assert_eq!(ra.steps, rb.steps);
    assert_eq!(ra.series, rb.series);
    assert_eq!(
        ra.fluid.as_ref().unwrap().u_final,
        rb.fluid.as_ref().unwrap().u_final
    );
}

/// The contact diagnostics are the run's, not the bed preparation's: grains rained onto the
/// bed while it settled hit the glued layer and overlap more than the run's impacts do, and
/// used to fill the run maximum (in the contact-law sensitivity runs every run of a campaign
/// reported the same maximum overlap, from an early step of the settling).
#[test]
fn contact_diagnostics_start_with_the_run() {
    let sim = build(small_saltation(), Path::new("."), Some(1), |_, _| {}).unwrap();
    let c = sim.report().contact;
    assert_eq!(c.impacts, 0, "impacts before the run: {c:?}");
    assert_eq!(c.glued_impacts, 0);
    assert_eq!(c.run_max_overlap, 0.0);
}

/// Bitwise identical coupled runs on 1 and 2 threads with enough grains (> 4 chunks of 512,
/// and more than one 1 024-grain projection chunk) that the DEM passes, the drag path and
/// the projection all split across threads.
#[test]
fn coupled_run_is_identical_on_one_and_two_threads() {
    let mut s = Scene::default_scene();
    s.domain.length = 330.0;
    s.domain.height = 60.0;
    s.domain.bed_layers = 7.0;
    s.flow.as_mut().unwrap().fluid_every = 7;
    s.time.spin_up = 0.2;
    s.time.duration = 0.6;
    s.time.max_wall_seconds = None;
    let here = Path::new(".");
    let mut hashes = Vec::new();
    let mut grains = 0;
    for threads in [1, 2] {
        let mut sim = build(s.clone(), here, Some(threads), |_, _| {}).unwrap();
        assert_eq!(sim.run(&mut ()), StopReason::Duration);
        grains = sim.report().grains.0;
        hashes.push((sim.state_hash(), sim.report().series.clone()));
    }
    assert!(grains > 4 * 512, "{grains} grains: too few to split");
    assert_eq!(hashes[0].0, hashes[1].0, "state after 1 and 2 threads");
    assert_eq!(
        hashes[0].1, hashes[1].1,
        "time series after 1 and 2 threads"
    );
}

/// Below the cessation threshold no grain moves and the fluid above the bed is the
/// clear-water law of the wall the closure implies, u/u* = f_u((z − z_d) u*/ν), with z_d the
/// height of the effective wall (the bed's displacement height, fitted once). Subaqueous
/// (s = 2.65, Ga = 20) at Θ = 0.003, far below the seed's threshold (Θ_t = 0.114 from
/// (Utgeneral) with (16, 1.6); these simulations still transport at Θ = 0.08, and at
/// Θ ≈ 0.01 single exposed surface grains still roll), in a column
/// 60 d high so that the profile spans viscous sublayer, buffer layer and log layer
/// (X = z u*/ν up to ≈ 60).
#[test]
fn below_threshold_the_fluid_is_the_clear_water_law_of_the_wall() {
    let mut s = scene_file("subaqueous_bedload.ron");
    s.environment = saltus::coupling::EnvironmentSpec::Dimensionless {
        s: 2.65,
        ga: 20.0,
        theta: 0.003,
        knudsen: None,
    };
    s.domain.length = 30.0;
    s.domain.height = 60.0;
    // static friction (tangential spring): with the viscous-Coulomb law a bed has no static
    // equilibrium and keeps creeping and compacting under gravity alone (measured: mean
    // |v_x| ~ 0.01 sqrt(g~ d) after settling, total energy still falling), which is motion
    // the fluid has nothing to do with
    if let ContactChoice::Linear(p) = &mut s.contact {
        p.tangential = Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        };
    }
    s.domain.bed_layers = 5.0;
    s.time.launch = None;
    s.time.spin_up = 5.0;
    s.time.duration = 5.0;
    let mut sim = build(s.clone(), Path::new("."), None, |_, _| {}).unwrap();
    assert_eq!(sim.run(&mut ()), StopReason::Duration);
    let r = sim.report();
    let res = s.resolve().unwrap();
    let (ustar, nu) = (res.ustar(), res.nu());
    // no transport: the mean grain speed is negligible against u*
    let q = r.last.q.0;
    let m_bed = r.grains.0 as f64 * std::f64::consts::PI / 6.0 / s.domain.length;
    let f = r.fluid.as_ref().unwrap();
    let wall = LawOfTheWall::mixing_length_damped(&MixingLengthDamped::default());
    // the top of the bed: the mean top (z + r) of the highest tenth of the mobile grains
    // (the p_g d<v_x>/dz criterion is undefined for a bed at rest)
    let g = sim.grains();
    let mut tops: Vec<f64> = (0..g.len())
        .filter(|&i| !g.is_glued(i))
        .map(|i| g.pos[i].y + g.radius[i])
        .collect();
    tops.sort_by(f64::total_cmp);
    let k = tops.len() - tops.len() / 10;
    let bed_top = tops[k..].iter().sum::<f64>() / (tops.len() - k) as f64;
    let above: Vec<(f64, f64)> =
        f.z.iter()
            .zip(&f.u)
            .filter(|(z, _)| **z > bed_top && **z < s.domain.height - 1.0)
            .map(|(z, u)| (*z, *u))
            .collect();
    assert!(above.len() > 100);
    // relative deviation at heights at least 2 d above the effective wall
    let dev = |zd: f64| {
        above
            .iter()
            .filter(|(z, _)| *z > zd + 2.0)
            .map(|(z, u)| (u / (ustar * wall.f_u((z - zd) * ustar / nu)) - 1.0).abs())
            .fold(0.0f64, f64::max)
    };
    let (mut best, mut zd) = (f64::INFINITY, 0.0);
    for k in 0..=6000 {
        let z = bed_top - 3.0 + 4.0 * k as f64 / 6000.0;
        let d = dev(z);
        if d < best {
            (best, zd) = (d, z);
        }
    }
    eprintln!(
        "Q = {q:.3e}, bed top {bed_top:.3} d, displacement height {zd:.3} d, max deviation {best:.2e}, balance {:?}",
        r.balance
    );
    assert!(q.abs() < 1e-4 * ustar * m_bed, "Q = {q}");
    // the effective wall lies within the top grain layer
    assert!(
        zd > bed_top - 1.2 && zd < bed_top,
        "z_d = {zd}, bed top {bed_top}"
    );
    assert!(
        best < 0.01,
        "max relative deviation from the law of the wall {best}"
    );
    // with grains at rest the stress balance is exact: τ_f + τ_g = τ
    let (bal, _) = r.balance.unwrap();
    assert!(bal < 0.01, "momentum balance {bal}");
}

/// The seed's most viscous subaqueous case (s = 2.65, Ga = 0.1: dt/τ_p ≈ 0.09), a stiff
/// creeping-bedload case (Ga = 0.004: dt/τ_p = 1.5–3.4 for every grain, the drag integrator's
/// adaptive path) and the seed's extreme case (s = 10⁷, Ga = 0.2: u* = 100 √(g̃d)) run without
/// instability, and the momentum the grains receive is exactly what the fluid loses; the long
/// versions (hundreds of √(d/g̃)) are the scenes in `scenes/`, run by
/// `cargo test --release -- --ignored long_` (see README).
#[test]
fn stiff_and_extreme_cases_stay_stable_short() {
    for (file, duration) in [
        ("stiff_viscous_bedload.ron", 10.0),
        ("stiff_creeping_bedload.ron", 4.0),
        ("extreme_pluto.ron", 2.0),
    ] {
        let mut s = scene_file(file);
        s.domain.length = 30.0;
        s.time.spin_up = 0.5 * duration;
        s.time.duration = 0.5 * duration;
        let mut sim = build(s, Path::new("."), None, |_, _| {}).unwrap();
        let stop = sim.run(&mut ());
        assert_eq!(stop, StopReason::Duration, "{file}: {stop:?}");
        let r = sim.report();
        // the run maximum over every contact and step (not the last step's value)
        let ov = r.contact.run_max_overlap;
        assert!(ov < 0.05, "{file}: run-maximum overlap {ov}");
        assert!(r.last.q.0.is_finite(), "{file}");
        // two-way exchange is momentum-conservative: with the fluid's own acceleration
        // added back, τ_f + τ_g = τ to the Newton linearisation of the stress
        let (res, z) = r.residual.unwrap();
        eprintln!(
            "{file}: momentum residual {res:.2e} at z = {z:.2}, raw balance {:?}",
            r.balance
        );
        // measured 2.5e-14 (stiff) and 5.3e-12 (extreme): the exchange is exact to rounding,
        // and these slowly varying flows leave the stress linearisation nothing to miss
        assert!(res < 1e-9, "{file}: residual {res} at z = {z}");
        let f = r.fluid.unwrap();
        let umin = f.u_final.iter().copied().fold(f64::INFINITY, f64::min);
        let utop = *f.u_final.last().unwrap();
        eprintln!(
            "{file}: Q = {:.3e}, u_top = {utop:.3}, u_min = {umin:.3e}, overlap {:.3e}",
            r.last.q.0, r.contact.run_max_overlap
        );
        assert!(f.u_final.iter().all(|u| u.is_finite()), "{file}");
        // the flow is forward: the fluid above the bed moves downstream
        assert!(utop > 0.0, "{file}: u_top = {utop}");
    }
}

/// A time step far above the contact time makes grains interpenetrate: the run stops with
/// a report naming what, and when, instead of producing NaNs.
#[test]
fn an_unstable_run_stops_with_a_report() {
    // a settled bed, saved; then the same bed stepped with dt = 5 contact times
    let s = small_saltation();
    let good = build(s.clone(), Path::new("."), None, |_, _| {}).unwrap();
    let dir = std::env::temp_dir().join(format!("saltus-unstable-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (length, height) = (s.domain.length, s.domain.height);
    saltus::dem::io::save_bed(&dir.join("bed.bin"), good.grains(), length, height).unwrap();
    let tc = good.report().contact_time;
    drop(good);
    let mut bad = s;
    bad.domain.bed = saltus::coupling::BedSource::File("bed.bin".into());
    bad.time.dt = Some(5.0 * tc);
    bad.time.spin_up = 0.0;
    bad.time.duration = 50.0;
    let mut sim = build(bad, &dir, None, |_, _| {}).unwrap();
    match sim.run(&mut ()) {
        StopReason::Unstable(msg) => {
            eprintln!("{msg}");
            assert!(msg.contains("t = ") && msg.contains("step"), "{msg}");
        }
        other => panic!("expected an instability, got {other:?}"),
    }
    // the state so far is still available for outputs
    let r = sim.report();
    assert!(r.steps > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Long validation runs (not in CI): the shipped stiff and extreme scenes for their full
/// durations, recording the numbers quoted in the closing notes.
#[test]
#[ignore = "long run (minutes); cargo test --release -- --ignored long_"]
fn long_stiff_and_extreme_cases() {
    for file in [
        "stiff_viscous_bedload.ron",
        "stiff_creeping_bedload.ron",
        "extreme_pluto.ron",
    ] {
        let s = scene_file(file);
        let t = s.time.spin_up + s.time.duration;
        let mut sim = build(s, Path::new("."), None, |_, _| {}).unwrap();
        let stop = sim.run(&mut ());
        let r = sim.report();
        eprintln!(
            "{file}: {stop:?} after {:.1} of {t} sqrt(d/g~), {:.0} s wall, Q = {:.4e} +- {:.1e}, max overlap {:.3e} d, balance {:?}",
            r.time, r.wall, r.last.q.0, r.last.q.1, r.contact.run_max_overlap, r.balance
        );
        assert_eq!(stop, StopReason::Duration, "{file}");
        // the run maximum over every contact and step (not the last step's value)
        let ov = r.contact.run_max_overlap;
        assert!(ov < 0.05, "{file}: run-maximum overlap {ov}");
        let (res, _) = r.residual.unwrap();
        assert!(res < 1e-9, "{file}: residual {res}");
    }
}

/// In steady transport the time-averaged momentum balance τ_f + τ_g = τ holds within 2 %
/// at all heights (issue 4): the default scene (terrestrial saltation) with a spin-up long
/// enough for the fluid column (momentum ~3 ρp √(g̃d), relaxation ~60 √(d/g̃)) to forget the
/// launch overshoot, and a long averaging window.
#[test]
#[ignore = "long run (about 10 minutes); cargo test --release -- --ignored long_"]
fn long_default_scene_momentum_balance() {
    let mut s = Scene::default_scene();
    s.time.max_wall_seconds = None;
    s.time.spin_up = 300.0;
    s.time.duration = 600.0;
    let mut sim = build(s, Path::new("."), None, |_, _| {}).unwrap();
    assert_eq!(sim.run(&mut ()), StopReason::Duration);
    let r = sim.report();
    let (bal, z) = r.balance.unwrap();
    let (res, _) = r.residual.unwrap();
    let q = r.quantities.unwrap();
    eprintln!(
        "Q = {:.4e} +- {:.1e} (profiles {:.4e}), balance {bal:.2e} at z = {z:.2}, residual {res:.2e}, wall {:.0} s",
        r.last.q.0, r.last.q.1, q.q, r.wall
    );
    assert!(res < 1e-4, "residual {res} (measured 5.4e-6)");
    assert!(
        bal < 0.02,
        "max |tau_f + tau_g - tau|/tau = {bal} at z = {z}"
    );
}

/// The raw steady momentum balance τ_f(z) + τ_g(z) = τ (physics notes §7.7: within 1 % in a
/// steady state), with nothing added back: on a case that becomes steady within the window,
/// the stiff creeping-bedload scene (laminar Couette flow over a creeping bed; the fluid's
/// viscous time over the column is ~1 √(d/g̃)). With nothing added back, this checks that the
/// time-averaged statistics close: the fluid stress and the grain-borne stress built from
/// the grains' accelerations add up to the applied stress. It is a consistency check of the
/// averages on a laminar, slowly creeping case, not a test of turbulent saltation; the exchange
/// itself (the fluid gets exactly minus the grains' drag momentum) is checked directly in
/// `saltus_coupling::forces` (`projection_gives_the_fluid_exactly_the_grains_momentum`).
#[test]
fn raw_momentum_balance_closes_in_a_steady_bedload_case() {
    let mut s = scene_file("stiff_creeping_bedload.ron");
    s.domain.length = 30.0;
    s.time.spin_up = 2.0;
    s.time.duration = 4.0;
    let mut sim = build(s, Path::new("."), None, |_, _| {}).unwrap();
    assert_eq!(sim.run(&mut ()), StopReason::Duration);
    let r = sim.report();
    let (bal, z) = r.balance.unwrap();
    eprintln!(
        "raw balance {bal:.2e} at z = {z:.2} d; solver residual {:?}",
        r.residual
    );
    assert!(bal < 0.01, "raw momentum balance {bal:.3e} at z = {z:.2} d");
}
