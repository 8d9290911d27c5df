//! Where the time of a coupled step goes: DEM with gravity only, DEM with fluid drag, and
//! the full coupled advance (drag + exchange + fluid solve).
//!
//! `cargo run --release -p saltus-coupling --example cost_split`
use std::time::Instant;

use saltus_coupling::{Scene, Simulation};
use saltus_dem_core::Gravity;
use saltus_drag_laws::Spherical;
use saltus_fluid_rans::MixingLengthDamped;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = Scene::default_scene();
    let saltus_dem_core::ContactChoice::Linear(p) = scene.contact else {
        return Err("the default scene uses the linear contact model".into());
    };
    let contact = p.model()?;
    let mut sim = Simulation::new(
        scene,
        Spherical::default(),
        contact,
        MixingLengthDamped::default(),
        std::path::Path::new("."),
        None,
        |_, _| {},
    )?;
    let n = 5000u64;
    let grains = sim.dem.grains().len();
    let t = Instant::now();
    sim.dem.run(n, &Gravity::default())?;
    let g = t.elapsed().as_secs_f64();
    let f = sim.fluid.as_ref().ok_or("the default scene has a flow")?;
    let ext = saltus_coupling::forces::FluidForce {
        law: &f.law,
        fluid: f.fluid,
        u: f.column.velocity(),
        grid: f.column.grid(),
    };
    let t = Instant::now();
    sim.dem.run(n, &ext)?;
    let d = t.elapsed().as_secs_f64();
    println!(
        "{grains} grains: gravity only {:.1} us/step, with drag {:.1} us/step",
        g * 1e6 / n as f64,
        d * 1e6 / n as f64
    );
    sim.clock.t_end = sim.dem.time() + 5000.0 * sim.dem.dt();
    let steps0 = sim.dem.step_count();
    let t = Instant::now();
    let _ = sim.run(&mut ());
    let c = t.elapsed().as_secs_f64();
    println!(
        "full coupled loop: {:.1} us/step",
        c * 1e6 / (sim.dem.step_count() - steps0) as f64
    );
    Ok(())
}
