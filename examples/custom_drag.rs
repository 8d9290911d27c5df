//! Library use: your own drag law in a coupled run, without touching saltus.
//!
//! Defines the Schiller–Naumann drag coefficient (C_d = 24/Re_p (1 + 0.15 Re_p^0.687) for
//! Re_p < 1000, 0.44 above; Clift, Grace & Weber 1978) as a [`DragLaw`], takes the embedded
//! default scene (terrestrial saltation) in a small domain, swaps the drag law in and runs
//! it. The trait's provided methods (force, settling velocity, the stable velocity update
//! used by the DEM) come for free from `drag_coefficient`.
//!
//! Run: `cargo run --release --example custom_drag`.

use std::path::Path;

use saltus::coupling::{Scene, StopReason, build_with_drag};
use saltus::drag::{DragLaw, Fluid, Grain};

/// Schiller–Naumann drag of a sphere.
#[derive(Debug, Clone, Copy)]
pub struct SchillerNaumann;

impl DragLaw for SchillerNaumann {
    fn name(&self) -> &'static str {
        "Schiller-Naumann"
    }
    fn drag_coefficient(&self, re_p: f64, _diameter: f64) -> f64 {
        if re_p < 1000.0 {
            24.0 / re_p * (1.0 + 0.15 * re_p.powf(0.687))
        } else {
            0.44
        }
    }
}

/// What the example measured.
#[derive(Debug)]
pub struct Outcome {
    /// Why the run stopped.
    pub stop: StopReason,
    /// Settling velocity of a median grain under the law (√(g̃d)).
    pub settling: f64,
    /// Mean transport rate over the averaging window (ρp d √(g̃d)).
    pub q: f64,
    /// Statistics samples taken.
    pub samples: usize,
    /// The fluid of the scene (internal units).
    pub fluid: Fluid,
    /// Hash of the final state (grains, fluid, statistics).
    pub state_hash: u64,
}

/// The default scene in a small domain (a few seconds of running).
pub fn small_scene() -> Scene {
    let mut scene = Scene::default_scene();
    scene.name = "default scene with Schiller-Naumann drag (small domain)".into();
    scene.domain.length = 30.0;
    scene.domain.height = 40.0;
    scene.domain.bed_layers = 4.0;
    scene.time.spin_up = 2.0;
    scene.time.duration = 3.0;
    scene
}

/// Runs the example (a few seconds).
pub fn run() -> Result<Outcome, Box<dyn std::error::Error>> {
    let scene = small_scene();
    let res = scene.resolve()?;
    let fluid = Fluid {
        density: res.rho_f(),
        viscosity: res.nu(),
    };
    let grain = Grain {
        diameter: 1.0,
        density: 1.0,
    };
    let settling = SchillerNaumann.settling_velocity(fluid, grain, 1.0);
    let mut sim = build_with_drag(scene, SchillerNaumann, Path::new("."), None, |_, _| {})?;
    let stop = sim.run(&mut ());
    let r = sim.report();
    Ok(Outcome {
        stop,
        settling,
        q: r.last.q.0,
        samples: r.series[0].len(),
        fluid,
        state_hash: sim.state_hash(),
    })
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let o = run()?;
    println!(
        "Schiller-Naumann: settling velocity {:.4} sqrt(g~ d); {:?} after {} samples, Q = {:.4e} rho_p d sqrt(g~ d)",
        o.settling, o.stop, o.samples, o.q
    );
    Ok(())
}
