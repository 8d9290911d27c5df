//! The `saltus` command-line program.

use clap::{Parser, Subcommand};

use saltus_cli::{analyze, bench, fit, predict, run, sweep};

/// saltus: DEM-RANS sediment transport on any planet.
#[derive(Debug, Parser)]
#[command(name = "saltus", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The seed paper's scaling laws: threshold, regime and transport rate for any planet.
    Predict(Box<predict::PredictArgs>),
    /// Extrapolate (u*, Q) data to the cessation threshold (the seed's recommended fit).
    Fit(fit::FitArgs),
    /// Benchmarks: `saltus bench dem` runs the DEM next to LAMMPS.
    Bench(bench::BenchArgs),
    /// Run a scene (default: the embedded terrestrial saltation scene).
    Run(run::RunArgs),
    /// Print the default scene with a comment on every field.
    Scene,
    /// Run a campaign (locally or as a Slurm job array); `saltus sweep status DIR` reports it.
    Sweep(Box<sweep::SweepArgs>),
    /// Thresholds, regimes, tables and figures of a campaign directory or records file.
    Analyze(analyze::AnalyzeArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Predict(a) => predict::run(a).map(|()| 0),
        Command::Fit(a) => fit::run(a).map(|()| 0),
        Command::Bench(a) => bench::run(a).map(|()| 0),
        // 0 finished, 3 unstable, 4 interrupted (resumable); errors are 1
        Command::Run(a) => run::run(a),
        Command::Scene => run::print_scene().map(|()| 0),
        // 0 all done, 1 runs failed or unstable (or bad input), 4 interrupted / runs left
        Command::Sweep(a) => sweep::run(a),
        Command::Analyze(a) => analyze::run(a).map(|()| 0),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(run::EXIT_FAILED);
        }
    }
}
