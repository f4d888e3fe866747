//! Drives a [`Simulation`] to an end time and hands each step to observers (recording, tables, progress bar,
//! study probes). Observers only read; the solver never sees them.
//!
//! On every way out (end time, a stop request such as Ctrl-C or SIGTERM, an unstable step, an observer's error)
//! every observer is finished, so everything recorded up to that point is on disk. Stop requests are seen between
//! steps, in the settling phase as in the run.

use crate::math::Real;
use crate::solver::{SimError, Simulation, StepStats};
use std::sync::atomic::{AtomicBool, Ordering};

/// Something that watches a run.
pub trait Observer<const D: usize> {
    /// Called once before the first step with the initial state.
    fn start(&mut self, _sim: &Simulation<D>) -> anyhow::Result<()> {
        Ok(())
    }
    /// Called after every step.
    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()>;
    /// Called once at the end of the run, whatever the outcome: flush and close files here.
    fn finish(&mut self, _sim: &Simulation<D>) -> anyhow::Result<()> {
        Ok(())
    }
}

/// How a run ended.
#[derive(Debug)]
pub enum Outcome {
    /// Reached the end time.
    Completed,
    /// Stopped on request (a stop flag was set) after the last step observed.
    Interrupted,
    /// Stopped on request while settling, before t = 0: the observers saw no state.
    InterruptedSettling,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulation became unstable (outputs were flushed).
    #[error(transparent)]
    Unstable(#[from] SimError),
    /// An observer failed (for example a disk error).
    #[error("output error: {0:#}")]
    Output(anyhow::Error),
}

/// Runs `sim` until `end_time` (or until one of the `stop` flags is set), passing every step to `observers`. A
/// scene's settling phase ([`Simulation::settle_unless`]) runs first, before the observers see the initial state.
///
/// Non-convergence of a solver is recorded in every step's statistics and warned about once on stderr.
pub fn run<const D: usize>(
    sim: &mut Simulation<D>,
    end_time: Real,
    observers: &mut [&mut dyn Observer<D>],
    stop: &[&AtomicBool],
) -> Result<Outcome, RunError> {
    let result = run_inner(sim, end_time, observers, stop);
    let mut finish_error = None;
    for o in observers.iter_mut() {
        if let Err(e) = o.finish(sim) {
            finish_error.get_or_insert(e);
        }
    }
    match (result, finish_error) {
        (Err(e), _) => Err(e),
        (Ok(_), Some(e)) => Err(RunError::Output(e)),
        (Ok(o), None) => Ok(o),
    }
}

fn run_inner<const D: usize>(
    sim: &mut Simulation<D>,
    end_time: Real,
    observers: &mut [&mut dyn Observer<D>],
    stop: &[&AtomicBool],
) -> Result<Outcome, RunError> {
    let stopped = || stop.iter().any(|s| s.load(Ordering::Relaxed));
    if let Some(s) = sim.settle_unless(stopped)? {
        if !s.completed {
            return Ok(Outcome::InterruptedSettling);
        }
        let unit = if D == 2 { "J/m" } else { "J" };
        eprintln!(
            "settled the initial state for {} s at viscosity {} Pa·s ({} steps): largest speed {:.3e} m/s, kinetic energy {:.3e} {unit} (peak {:.3e} {unit}); the run starts at t = 0 from there",
            s.settle.time, s.settle.viscosity, s.steps, s.max_speed, s.kinetic_energy, s.peak_kinetic_energy
        );
    }
    for o in observers.iter_mut() {
        o.start(sim).map_err(RunError::Output)?;
    }
    let mut warned_pressure = false;
    let mut warned_cg = false;
    while !sim.reached(end_time) {
        if stopped() {
            return Ok(Outcome::Interrupted);
        }
        let stats = sim.step()?;
        if !stats.pressure.converged && !warned_pressure {
            warned_pressure = true;
            eprintln!(
                "warning: pressure solve did not converge at step {} (t = {:.4} s): average density error {:.3e} (fluid), {:.3e} (wall rows) after {} iterations (tolerance {:.1e}); later steps are in the step table",
                stats.step, stats.time, stats.pressure.density_error_avg, stats.pressure.wall_error_avg, stats.pressure.iterations, sim.settings().pressure.tolerance
            );
        }
        if let Some(cg) = stats.velocity.as_ref().filter(|c| !c.converged) {
            if !warned_cg {
                warned_cg = true;
                eprintln!(
                    "warning: implicit velocity solve did not converge at step {} (t = {:.4} s): residual {:.3e} after {} iterations; later steps are in the step table",
                    stats.step, stats.time, cg.residual, cg.iterations
                );
            }
        }
        for o in observers.iter_mut() {
            o.observe(sim, &stats).map_err(RunError::Output)?;
        }
    }
    Ok(Outcome::Completed)
}
