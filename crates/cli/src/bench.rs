//! `saltus bench dem`: the DEM benchmark next to LAMMPS, in one invocation.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use saltus_dem_core::io::read_lammps_data;
use saltus_dem_core::{Dem, DemParams, Gravity, LinearSpringDashpot, Tangential};

/// Arguments of `saltus bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// The DEM on the LAMMPS benchmark bed (10 000 grains), 1 and 2 threads, next to LAMMPS.
    Dem(DemBenchArgs),
    /// A DEM-only scene (no flow) through the coupling layer next to the bare dem-core loop,
    /// on the same bed: the cost of the scene machinery when a scene needs no fluid.
    Scene(SceneBenchArgs),
    /// The cost of the flow: a coupled scene stepped with its fluid and, from the same
    /// spun-up state, as a DEM with gravity only (same grains, contacts and time step).
    Coupled(CoupledBenchArgs),
}

/// Arguments of `saltus bench coupled`.
#[derive(Debug, Args)]
pub struct CoupledBenchArgs {
    /// Scene file (default: the embedded default scene).
    scene: Option<PathBuf>,
    /// Override the domain length L (d), e.g. 1000 for a paper-scale box.
    #[arg(long)]
    length: Option<f64>,
    /// Override the bed layers.
    #[arg(long)]
    bed_layers: Option<f64>,
    /// Override the Shields number Θ (dimensionless scenes only).
    #[arg(long)]
    theta: Option<f64>,
    /// Spin-up before timing (√(d/g̃)), to time a transporting state.
    #[arg(long, default_value_t = 20.0)]
    warmup: f64,
    /// Steps per timed run.
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Interleaved rounds; medians are compared.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Threads (default: the run's default for its size).
    #[arg(long)]
    threads: Option<usize>,
}

/// Arguments of `saltus bench scene`.
#[derive(Debug, Args)]
pub struct SceneBenchArgs {
    /// Folder with the LAMMPS benchmark bed (bed_launched.data).
    #[arg(long, default_value = "../shared/bench/lammps")]
    lammps_dir: PathBuf,
    /// Time steps per timed run.
    #[arg(long, default_value_t = 5_000)]
    steps: u64,
    /// Interleaved rounds; medians are compared.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
}

/// Arguments of `saltus bench dem`.
#[derive(Debug, Args)]
pub struct DemBenchArgs {
    /// Folder with the LAMMPS benchmark (bed_launched.data, run.sh).
    #[arg(long, default_value = "../shared/bench/lammps")]
    lammps_dir: PathBuf,
    /// Time steps per timed run (LAMMPS default 20000).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Rounds; each round runs saltus (1 and 2 threads) then LAMMPS (1 and 2 ranks),
    /// interleaved so that machine noise hits both; medians are compared.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Skip running LAMMPS (saltus numbers only).
    #[arg(long)]
    no_lammps: bool,
}

/// Runs `saltus bench ...`.
pub fn run(args: &BenchArgs) -> Result<()> {
    match &args.what {
        BenchWhat::Dem(a) => dem(a),
        BenchWhat::Scene(a) => scene(a),
        BenchWhat::Coupled(a) => coupled(a),
    }
}

/// The LAMMPS law of bench/lammps/params.in: kn = 2e5 m0 g/d, kt = 2/7 kn,
/// gamma_t = gamma_n/2, mu = 0.5, e = 0.9.
fn bench_contact() -> LinearSpringDashpot {
    LinearSpringDashpot {
        stiffness: Some(2e5),
        restitution: 0.9,
        friction: 0.5,
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
    }
}

fn saltus_run(a: &DemBenchArgs, threads: usize) -> Result<(f64, usize, f64)> {
    let data = read_lammps_data(&a.lammps_dir.join("bed_launched.data"))?;
    let n = data.grains.len();
    // dt = 1e-4, skin 0.2 as in LAMMPS
    let model = bench_contact().model()?;
    let params = DemParams {
        length: data.x_range.1 - data.x_range.0,
        height: data.y_range.1 - data.y_range.0,
        dt: Some(1e-4),
        skin: 0.2,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, data.grains)?.with_threads(threads)?;
    let g = Gravity::default();
    dem.evaluate_forces(&g); // setup, like LAMMPS' untimed first neighbour build
    let t0 = Instant::now();
    dem.run(a.steps, &g)?;
    let wall = t0.elapsed().as_secs_f64();
    let d = dem.diagnostics();
    Ok((
        n as f64 * a.steps as f64 / wall,
        n,
        d.kinetic_translational + d.kinetic_rotational,
    ))
}

fn lammps_run(a: &DemBenchArgs) -> Result<[f64; 2]> {
    let out = Command::new("bash")
        .arg(a.lammps_dir.join("run.sh"))
        .env("STEPS", a.steps.to_string())
        .output()
        .context("running LAMMPS run.sh")?;
    if !out.status.success() {
        eprintln!("{}", String::from_utf8_lossy(&out.stderr));
        bail!("LAMMPS run.sh failed (install with: apt-get install lammps)");
    }
    let mut rates = [f64::NAN; 2];
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        eprintln!("# {line}");
        let rate = line
            .split_whitespace()
            .find_map(|w| w.strip_prefix("particle_steps_per_s="))
            .and_then(|v| v.parse::<f64>().ok());
        if let Some(r) = rate {
            if line.contains("serial_1rank") {
                rates[0] = r;
            } else if line.contains("2ranks") {
                rates[1] = r;
            }
        }
    }
    Ok(rates)
}

/// CPU time counters of the whole machine (`/proc/stat`, in clock ticks): all of it and the
/// part a hypervisor gave to other guests ("steal"). On a shared virtual machine steal is
/// what makes timings swing; the benchmarks print it next to their ratios.
#[derive(Debug, Clone, Copy)]
struct CpuTicks {
    total: u64,
    steal: u64,
}

impl CpuTicks {
    /// The counters now (`None` where `/proc/stat` is missing or not as expected, e.g. not
    /// Linux).
    fn now() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// The counters in the text of `/proc/stat` (its aggregate `cpu ` line).
    fn parse(text: &str) -> Option<Self> {
        let line = text.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(|x| x.parse().ok())
            .collect::<Option<_>>()?;
        // user nice system idle iowait irq softirq steal [guest guest_nice, already counted in
        // user and nice]
        let steal = *v.get(7)?;
        Some(Self {
            total: v.iter().take(8).sum(),
            steal,
        })
    }

    /// Stolen share of the machine's CPU time since `self` (%), if measurable.
    fn steal_percent_since(self) -> Option<f64> {
        let now = Self::now()?;
        let total = now.total.checked_sub(self.total)?;
        (total > 0).then(|| 100.0 * now.steal.saturating_sub(self.steal) as f64 / total as f64)
    }
}

/// The `# steal` line of a benchmark: how much CPU time the hypervisor took away while it
/// ran.
fn steal_line(start: Option<CpuTicks>) -> String {
    match start.and_then(CpuTicks::steal_percent_since) {
        Some(p) => format!(
            "# hypervisor steal during this benchmark: {p:.1} % of CPU time (/proc/stat; above ~1 % the ratios carry that noise, and contention for shared caches does not show here)"
        ),
        None => "# hypervisor steal: not measurable here (no readable /proc/stat)".to_string(),
    }
}

/// Largest over smallest of the finite positive values (NaN with fewer than two).
fn spread(v: &[f64]) -> f64 {
    let ok: Vec<f64> = v
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if ok.len() < 2 {
        return f64::NAN;
    }
    let max = ok.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = ok.iter().copied().fold(f64::INFINITY, f64::min);
    max / min
}

/// Above this max/min across rounds, a benchmark's medians are flagged as unreadable.
const SPREAD_LIMIT: f64 = 1.2;

/// The per-round range of a measured quantity, with a warning when the rounds disagree by
/// more than [`SPREAD_LIMIT`] (the machine's speed changed during the benchmark: steal
/// does not show contention for shared caches and memory bandwidth).
fn spread_line(what: &str, v: &[f64]) -> String {
    let s = spread(v);
    let (lo, hi) = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if s > SPREAD_LIMIT {
        format!(
            "# warning: {what} ranged {lo:.4} to {hi:.4} over the rounds ({s:.2}x > {SPREAD_LIMIT}): the machine's speed changed during the benchmark; do not read the medians as a measurement, rerun on a quiet machine"
        )
    } else if s.is_finite() {
        format!("# {what} per round: {lo:.4} to {hi:.4} ({s:.2}x)")
    } else {
        format!("# {what}: one round, no spread (use --repeat 3 or more)")
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn dem(a: &DemBenchArgs) -> Result<()> {
    if !a.lammps_dir.join("bed_launched.data").exists() {
        bail!(
            "{}: bed_launched.data not found (give --lammps-dir, the folder of shared/bench/lammps)",
            a.lammps_dir.display()
        );
    }
    let rounds = a.repeat.max(1);
    let (mut s1, mut s2, mut l1, mut l2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut n = 0;
    let mut ke = 0.0;
    let ticks = CpuTicks::now();
    for round in 1..=rounds {
        for threads in [1usize, 2] {
            let (rate, grains, e) = saltus_run(a, threads)?;
            eprintln!("# round {round}: saltus {threads} thread(s): {rate:.4e} particle-steps/s");
            if threads == 1 {
                s1.push(rate)
            } else {
                s2.push(rate)
            }
            n = grains;
            ke = e;
        }
        if !a.no_lammps {
            let [r1, r2] = lammps_run(a)?;
            l1.push(r1);
            l2.push(r2);
        }
    }
    // the targets' ratios round by round (interleaving makes each round's pair comparable)
    let per_round =
        |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x / y).collect() };
    let spreads = [
        spread_line("saltus_1_thread/lammps_1_rank", &per_round(&s1, &l1)),
        spread_line("saltus_2_threads/saltus_1_thread", &per_round(&s2, &s1)),
        spread_line("saltus 1-thread rate", &s1),
        spread_line("lammps 1-rank rate", &l1),
    ];
    let (s1, s2, l1, l2) = (median(s1), median(s2), median(l1), median(l2));
    crate::outln!(
        "# medians over {rounds} interleaved round(s) of {} steps, {n} grains",
        a.steps
    );
    crate::outln!(
        "saltus threads_1 particles={n} steps={} particle_steps_per_s={s1:.4e}",
        a.steps
    );
    crate::outln!(
        "saltus threads_2 particles={n} steps={} particle_steps_per_s={s2:.4e}",
        a.steps
    );
    crate::outln!(
        "lammps serial_1rank particles={n} steps={} particle_steps_per_s={l1:.4e}",
        a.steps
    );
    crate::outln!(
        "lammps mpi_2ranks particles={n} steps={} particle_steps_per_s={l2:.4e}",
        a.steps
    );
    crate::outln!(
        "ratio saltus_1_thread/lammps_1_rank = {:.2} (target >= 4)",
        s1 / l1
    );
    crate::outln!(
        "ratio saltus_2_threads/saltus_1_thread = {:.2} (target >= 1.8)",
        s2 / s1
    );
    crate::outln!("ratio saltus_2_threads/lammps_2_ranks = {:.2}", s2 / l2);
    for line in &spreads {
        // without LAMMPS (--no-lammps) its lines have nothing to say
        if !(a.no_lammps && line.contains("lammps")) {
            crate::outln!("{line}");
        }
    }
    crate::outln!("{}", steal_line(ticks));
    crate::outln!("# saltus final kinetic energy {ke:.2} (LAMMPS prints ~280-340 over its run)");
    crate::outln!(
        "# same bed, contact law, dt, skin and steps as LAMMPS; saltus computes each pair's dashpot for e = 0.9 exactly and never lets the normal force turn attractive, LAMMPS uses one gamma_n (e = 0.86-0.93 by pair)"
    );
    Ok(())
}

/// `saltus bench scene`: the same bed stepped (a) by the bare dem-core loop with gravity and
/// (b) by a DEM-only scene through the coupling layer (`Simulation::step`), interleaved, at
/// 1 and 2 threads. Both use the default neighbour skin and dt = 1e-4 √(d/g̃).
fn scene(a: &SceneBenchArgs) -> Result<()> {
    use saltus_coupling::{BedSource, Scene};
    use saltus_dem_core::ContactChoice;
    let path = a.lammps_dir.join("bed_launched.data");
    if !path.exists() {
        bail!(
            "{}: bed_launched.data not found (give --lammps-dir, the folder of shared/bench/lammps)",
            a.lammps_dir.display()
        );
    }
    let data = read_lammps_data(&path)?;
    let n = data.grains.len();
    let length = data.x_range.1 - data.x_range.0;
    let height = data.y_range.1 - data.y_range.0;
    let dir = std::env::temp_dir().join(format!("saltus-bench-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    saltus_dem_core::io::save_bed(&dir.join("bed.bin"), &data.grains, length, height)?;
    let mut scene = Scene::default_scene();
    scene.name = "bench: DEM only".into();
    scene.flow = None;
    scene.contact = ContactChoice::Linear(bench_contact());
    scene.domain.length = length;
    scene.domain.height = height;
    scene.domain.bed = BedSource::File("bed.bin".into());
    scene.time.dt = Some(1e-4);
    scene.time.launch = None;
    scene.time.max_wall_seconds = None;
    let model = bench_contact().model()?;
    let params = DemParams {
        length,
        height,
        dt: Some(1e-4),
        ..Default::default()
    };
    let rounds = a.repeat.max(1);
    let mut rates = [[Vec::new(), Vec::new()], [Vec::new(), Vec::new()]];
    let ticks = CpuTicks::now();
    for round in 1..=rounds {
        for (ti, threads) in [1usize, 2].into_iter().enumerate() {
            let mut dem = Dem::new(model, params, data.grains.clone())?.with_threads(threads)?;
            let g = Gravity::default();
            dem.evaluate_forces(&g);
            let t0 = Instant::now();
            dem.run(a.steps, &g)?;
            let bare = n as f64 * a.steps as f64 / t0.elapsed().as_secs_f64();
            let mut sim = saltus_coupling::build(scene.clone(), &dir, Some(threads), |_, _| {})?;
            sim.step(1)?; // setup, like the bare loop's first force evaluation
            let t0 = Instant::now();
            sim.step(a.steps)?;
            let via = n as f64 * a.steps as f64 / t0.elapsed().as_secs_f64();
            eprintln!(
                "# round {round}, {threads} thread(s): bare dem-core {bare:.4e}, DEM-only scene {via:.4e} particle-steps/s"
            );
            rates[0][ti].push(bare);
            rates[1][ti].push(via);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    crate::outln!(
        "# medians over {rounds} interleaved round(s) of {} steps, {n} grains",
        a.steps
    );
    for (ti, threads) in [1usize, 2].into_iter().enumerate() {
        let bare = median(rates[0][ti].clone());
        let via = median(rates[1][ti].clone());
        crate::outln!(
            "threads_{threads} bare_dem_core={bare:.4e} dem_only_scene={via:.4e} ratio scene/bare = {:.3}",
            via / bare
        );
    }
    crate::outln!("{}", steal_line(ticks));
    Ok(())
}

/// `saltus bench coupled`: the cost ratio of a coupled step to a DEM-only step (target
/// ≤ 1.25).
fn coupled(a: &CoupledBenchArgs) -> Result<()> {
    use saltus_coupling::{EnvironmentSpec, Scene};
    let mut scene = match &a.scene {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Scene::parse(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => Scene::default_scene(),
    };
    if let Some(l) = a.length {
        scene.domain.length = l;
    }
    if let Some(b) = a.bed_layers {
        scene.domain.bed_layers = b;
    }
    if let Some(t) = a.theta {
        match &mut scene.environment {
            EnvironmentSpec::Dimensionless { theta, .. } => *theta = t,
            _ => bail!("--theta needs a Dimensionless scene"),
        }
    }
    scene.time.max_wall_seconds = None;
    scene.validate()?;
    let base = a
        .scene
        .as_ref()
        .and_then(|p| p.parent().map(std::path::Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    eprintln!(
        "# preparing {} (L = {} d, {} layers) and spinning up {} sqrt(d/g~) ...",
        scene.name, scene.domain.length, scene.domain.bed_layers, a.warmup
    );
    // (the spin-up is inside; its steal counts too, which only errs on the side of caution)
    let ticks = CpuTicks::now();
    let t = saltus_coupling::bench::coupled_cost(
        &scene,
        &base,
        a.threads,
        a.warmup,
        a.steps,
        a.repeat.max(1),
    )?;
    for (k, (c, d)) in t.coupled.iter().zip(&t.dem_only).enumerate() {
        eprintln!(
            "# round {}: coupled {:.3} s, DEM only {:.3} s ({:.2})",
            k + 1,
            c,
            d,
            c / d
        );
    }
    let (mc, md) = (median(t.coupled.clone()), median(t.dem_only.clone()));
    let ns = |secs: f64| secs * 1e9 / (t.grains as f64 * t.steps as f64);
    crate::outln!(
        "# medians over {} interleaved round(s) of {} steps, {} grains ({} in flight), dt = {:.3e} sqrt(d/g~)",
        t.coupled.len(),
        t.steps,
        t.grains,
        t.in_flight,
        t.dt
    );
    let (nc, nd) = (ns(mc), ns(md));
    crate::outln!(
        "coupled ns_per_grain_step={:.2} dem_only ns_per_grain_step={:.2} list_builds_per_1000_steps coupled={:.2} dem_only={:.2}",
        nc,
        nd,
        1000.0 * t.builds_per_step.0,
        1000.0 * t.builds_per_step.1
    );
    crate::outln!("ratio coupled/dem_only = {:.3} (target <= 1.25)", mc / md);
    let ratios: Vec<f64> = t
        .coupled
        .iter()
        .zip(&t.dem_only)
        .map(|(c, d)| c / d)
        .collect();
    crate::outln!("{}", spread_line("coupled/dem_only", &ratios));
    crate::outln!("{}", spread_line("DEM-only time", &t.dem_only));
    // the flow's cost in absolute terms, and what these costs mean for a production run
    // (docs/performance.md, "What the missed targets would take")
    crate::outln!(
        "flow_cost ns_per_grain_step={:.2} (coupled minus DEM only; a ratio of 1.25 allows {:.2})",
        nc - nd,
        0.25 * nd
    );
    // (the grains and dt are those of the medians line above)
    crate::outln!(
        "wall per 1000 sqrt(d/g~) of this scene at these costs: coupled {:.1} min, DEM only {:.1} min (these threads, this machine)",
        wall_minutes(nc, t.grains, t.dt, 1000.0),
        wall_minutes(nd, t.grains, t.dt, 1000.0)
    );
    crate::outln!("{}", steal_line(ticks));
    Ok(())
}

/// Wall minutes for `duration` √(d/g̃) of `grains` grains at time step `dt` √(d/g̃) and a
/// cost of `ns_per_grain_step` ns of wall per grain and step.
fn wall_minutes(ns_per_grain_step: f64, grains: usize, dt: f64, duration: f64) -> f64 {
    ns_per_grain_step * 1e-9 * grains as f64 * (duration / dt) / 60.0
}

#[cfg(test)]
mod tests {
    use super::{CpuTicks, spread, spread_line, wall_minutes};

    /// The projection is grain-steps times the cost: 1 000 grains for 60 √(d/g̃) at
    /// dt = 10⁻³ are 6·10⁷ grain-steps, 0.06 s at 1 ns each (10⁻³ min); it scales linearly in
    /// the cost, the grains and the duration, and inversely in dt.
    #[test]
    fn spread_is_max_over_min_and_flags_rounds_that_disagree() {
        assert_eq!(spread(&[2.0, 3.0, 2.5]), 1.5);
        assert!(spread(&[2.0]).is_nan());
        // NaN, zero and negative rates (a failed round) are left out
        assert_eq!(spread(&[f64::NAN, 4.0, 0.0, -1.0, 5.0]), 1.25);
        let w = spread_line("x", &[1.0, 1.3]);
        assert!(
            w.starts_with("# warning: x ranged 1.0000 to 1.3000") && w.contains("1.30x"),
            "{w}"
        );
        let ok = spread_line("x", &[1.0, 1.1, 1.05]);
        assert_eq!(ok, "# x per round: 1.0000 to 1.1000 (1.10x)");
        assert!(spread_line("x", &[1.0]).contains("one round"));
    }

    #[test]
    fn wall_minutes_is_grain_steps_times_cost() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(wall_minutes(1.0, 1000, 1e-3, 60.0), 1e-3));
        assert!(close(wall_minutes(3.0, 1000, 1e-3, 60.0), 3e-3));
        assert!(close(wall_minutes(1.0, 4000, 1e-3, 60.0), 4e-3));
        assert!(close(wall_minutes(1.0, 1000, 2e-3, 60.0), 0.5e-3));
        assert!(close(wall_minutes(1.0, 1000, 1e-3, 600.0), 1e-2));
    }

    /// The aggregate line of `/proc/stat` (proc(5): user nice system idle iowait irq softirq
    /// steal guest guest_nice): the total is the first eight fields (guest time is already in
    /// user and nice), steal the eighth; per-CPU lines are not taken for the aggregate.
    #[test]
    fn proc_stat_aggregate_line_gives_total_and_steal() {
        let text = "cpu0 1 1 1 1 1 1 1 1 0 0\ncpu  100 2 30 800 5 0 3 60 40 0\nintr 5\n";
        let t = CpuTicks::parse(text).unwrap();
        assert_eq!((t.total, t.steal), (100 + 2 + 30 + 800 + 5 + 3 + 60, 60));
        // older kernels without the guest fields
        let t = CpuTicks::parse("cpu  10 0 10 70 0 0 0 10\n").unwrap();
        assert_eq!((t.total, t.steal), (100, 10));
    }

    /// Anything else is "not measurable", not a panic or a made-up zero.
    #[test]
    fn proc_stat_without_steal_or_with_garbage_is_none() {
        assert!(CpuTicks::parse("").is_none());
        assert!(CpuTicks::parse("cpu  10 0 10 70\n").is_none());
        assert!(CpuTicks::parse("cpu  10 x 10 70 0 0 0 10\n").is_none());
        assert!(CpuTicks::parse("cpu0 10 0 10 70 0 0 0 10\n").is_none());
    }
}
