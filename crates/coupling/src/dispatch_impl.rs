//! Matching the scene's closed choices once, and a type-erased handle on the result.

use std::path::Path;

use saltus_dem_core::{ContactChoice, ContactModel, Fnv, Grains};
use saltus_drag_laws::{DragLaw, DragModel, Spherical};
use saltus_fluid_rans::{ClosureModel, TurbulenceClosure};

use crate::output::RunReport;
use crate::sim::{Control, Simulation, StopReason};
use crate::{CouplingError, Observer, Scene};

/// A generic operation over the plugin types chosen by a scene.
pub trait Visit {
    /// Result.
    type Out;
    /// Called once with the concrete plugins.
    fn visit<D, C, T>(self, drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static;
}

/// Matches the scene's drag law, contact model and closure once and calls `v` with them.
/// DEM-only scenes get placeholder fluid plugins that are never used.
pub fn dispatch<V: Visit>(scene: &Scene, v: V) -> Result<V::Out, CouplingError> {
    let resolved = scene.resolve()?;
    // the contact model with a stiffness the scene leaves to the condition filled in
    let contact = resolved.contact;
    macro_rules! with_contact {
        ($d:expr, $t:expr) => {
            match contact {
                ContactChoice::Linear(p) => Ok(v.visit($d, p.model()?, $t)),
                ContactChoice::HertzMindlin(p) => Ok(v.visit($d, p.model()?, $t)),
            }
        };
    }
    let closure = scene
        .flow
        .as_ref()
        .map_or(ClosureModel::MixingLengthDamped(Default::default()), |f| {
            f.closure
        });
    macro_rules! with_closure {
        ($d:expr) => {
            match closure {
                ClosureModel::MixingLengthDamped(c) => with_contact!($d, c),
                ClosureModel::Prandtl(p) => with_contact!($d, p),
            }
        };
    }
    match resolved
        .drag
        .unwrap_or(DragModel::Spherical(Spherical::default()))
    {
        DragModel::Spherical(d) => with_closure!(d),
        DragModel::StokesOnly(d) => with_closure!(d),
        DragModel::RarefiedKnudsen(d) => with_closure!(d),
    }
}

/// Replaces the scene's drag law by a user's own (library use: custom physics without
/// touching saltus): `dispatch(&scene, WithDrag { law, inner })` calls `inner` with `law` and
/// the scene's contact model and closure.
pub struct WithDrag<L, V> {
    /// The user's drag law.
    pub law: L,
    /// The operation to run with it.
    pub inner: V,
}

impl<L: DragLaw + 'static, V: Visit> Visit for WithDrag<L, V> {
    type Out = V::Out;
    fn visit<D, C, T>(self, _scene_drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        self.inner.visit(self.law, contact, closure)
    }
}

/// Replaces the scene's contact model by a user's own; see [`WithDrag`].
pub struct WithContact<M, V> {
    /// The user's contact model.
    pub model: M,
    /// The operation to run with it.
    pub inner: V,
}

impl<M: ContactModel + Copy + 'static, V: Visit> Visit for WithContact<M, V> {
    type Out = V::Out;
    fn visit<D, C, T>(self, drag: D, _scene_contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        self.inner.visit(drag, self.model, closure)
    }
}

/// A running or finished simulation, whatever its plugins.
pub trait Runnable {
    /// Runs to a stop condition.
    fn run(&mut self, ctl: &mut dyn Control) -> StopReason;
    /// Everything needed to write outputs.
    fn report(&self) -> RunReport;
    /// The complete state as checkpoint bytes.
    fn checkpoint_bytes(&self) -> Vec<u8>;
    /// The grains.
    fn grains(&self) -> &Grains;
    /// Adds a user observer.
    fn add_observer(&mut self, o: Box<dyn Observer>);
    /// Hash of the DEM state, fluid velocity and statistics sums (bitwise comparisons).
    fn state_hash(&self) -> u64;
    /// Advances exactly `steps` DEM steps without statistics or outputs
    /// ([`Simulation::step`]).
    fn step(&mut self, steps: u64) -> Result<(), CouplingError>;
    /// Counts the wall clock from `start` ([`Simulation::set_wall_start`]).
    fn set_wall_start(&mut self, start: std::time::Instant);
    /// The fluid's phase in its update cadence: DEM steps since the last fluid update
    /// (0 at an update boundary; `None` without a flow).
    fn steps_since_fluid_update(&self) -> Option<u64>;
}

impl<D: DragLaw + 'static, C: ContactModel + Copy + 'static, T: TurbulenceClosure + 'static>
    Runnable for Simulation<D, C, T>
{
    fn run(&mut self, ctl: &mut dyn Control) -> StopReason {
        Simulation::run(self, ctl)
    }
    fn report(&self) -> RunReport {
        RunReport::of(self)
    }
    fn checkpoint_bytes(&self) -> Vec<u8> {
        crate::checkpoint::write(self)
    }
    fn grains(&self) -> &Grains {
        self.dem.grains()
    }
    fn add_observer(&mut self, o: Box<dyn Observer>) {
        self.observers.push(o);
    }
    fn step(&mut self, steps: u64) -> Result<(), CouplingError> {
        Simulation::step(self, steps)
    }
    fn set_wall_start(&mut self, start: std::time::Instant) {
        Simulation::set_wall_start(self, start)
    }
    fn steps_since_fluid_update(&self) -> Option<u64> {
        self.fluid.as_ref().map(|f| f.steps_since_update as u64)
    }
    fn state_hash(&self) -> u64 {
        let mut h = Fnv(self.dem.state_hash());
        if let Some(f) = &self.fluid {
            for v in f.column.velocity() {
                h.u64(v.to_bits());
            }
        }
        for b in &self.stats.blocks {
            let p = &b.profile;
            for col in [&p.m, &p.mvx, &p.max] {
                for v in col.iter() {
                    h.u64(v.to_bits());
                }
            }
        }
        for v in &self.stats.q {
            h.u64(v.to_bits());
        }
        h.0
    }
}

struct Build<'a, F: FnMut(f64, f64)> {
    scene: Scene,
    base: &'a Path,
    threads: Option<usize>,
    progress: F,
}

impl<F: FnMut(f64, f64)> Visit for Build<'_, F> {
    type Out = Result<Box<dyn Runnable>, CouplingError>;
    fn visit<D, C, T>(self, drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        Ok(Box::new(Simulation::new(
            self.scene,
            drag,
            contact,
            closure,
            self.base,
            self.threads,
            self.progress,
        )?))
    }
}

struct Resume<'a> {
    scene: Scene,
    bytes: &'a [u8],
    threads: Option<usize>,
    /// The checkpoint's scene may have a shorter duration ([`Simulation::resume_extended`]).
    extended: bool,
}

impl Visit for Resume<'_> {
    type Out = Result<Box<dyn Runnable>, CouplingError>;
    fn visit<D, C, T>(self, drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        let resume = if self.extended {
            Simulation::resume_extended
        } else {
            Simulation::resume
        };
        Ok(Box::new(resume(
            self.scene,
            drag,
            contact,
            closure,
            self.bytes,
            self.threads,
        )?))
    }
}

impl<'a, F: FnMut(f64, f64)> Build<'a, F> {
    fn new(scene: &Scene, base: &'a Path, threads: Option<usize>, progress: F) -> Self {
        Build {
            scene: scene.clone(),
            base,
            threads,
            progress,
        }
    }
}

/// Builds the simulation a scene describes (bed preparation reports through `progress`).
/// `base` resolves relative paths in the scene; `threads` pins the thread count.
pub fn build(
    scene: Scene,
    base: &Path,
    threads: Option<usize>,
    progress: impl FnMut(f64, f64),
) -> Result<Box<dyn Runnable>, CouplingError> {
    dispatch(&scene, Build::new(&scene, base, threads, progress))?
}

/// Like [`build`], with the user's drag law in place of the scene's `flow.drag` (the scene's
/// drag line is then only validated, not used).
pub fn build_with_drag<L: DragLaw + 'static>(
    scene: Scene,
    law: L,
    base: &Path,
    threads: Option<usize>,
    progress: impl FnMut(f64, f64),
) -> Result<Box<dyn Runnable>, CouplingError> {
    let inner = Build::new(&scene, base, threads, progress);
    dispatch(&scene, WithDrag { law, inner })?
}

/// Like [`build`], with the user's contact model in place of the scene's `contact`.
pub fn build_with_contact<M: ContactModel + Copy + 'static>(
    scene: Scene,
    model: M,
    base: &Path,
    threads: Option<usize>,
    progress: impl FnMut(f64, f64),
) -> Result<Box<dyn Runnable>, CouplingError> {
    let inner = Build::new(&scene, base, threads, progress);
    dispatch(&scene, WithContact { model, inner })?
}

/// Resumes a scene's run from checkpoint bytes.
pub fn resume(
    scene: Scene,
    bytes: &[u8],
    threads: Option<usize>,
) -> Result<Box<dyn Runnable>, CouplingError> {
    resume_with(scene, bytes, threads, false)
}

/// Resumes a scene's run from checkpoint bytes of the same scene with a shorter averaging
/// duration, continuing it to `scene.time.duration` ([`Simulation::resume_extended`]).
pub fn resume_extended(
    scene: Scene,
    bytes: &[u8],
    threads: Option<usize>,
) -> Result<Box<dyn Runnable>, CouplingError> {
    resume_with(scene, bytes, threads, true)
}

fn resume_with(
    scene: Scene,
    bytes: &[u8],
    threads: Option<usize>,
    extended: bool,
) -> Result<Box<dyn Runnable>, CouplingError> {
    let s = scene.clone();
    dispatch(
        &s,
        Resume {
            scene,
            bytes,
            threads,
            extended,
        },
    )?
}
