//! `porous`: run or check a scene.
//!
//! ```text
//! porous run SCENE.json [--out DIR] [--resume DIR] [--until SECONDS] [--no-rrd] [--connect [ADDR]] [--threads N] [--max-memory SIZE]
//! porous check SCENE.json [--max-memory SIZE]
//! ```
//! Exit codes: 0 ok, 1 output error, 2 bad input, 3 the simulation became unstable (outputs flushed), 130 stopped
//! by SIGINT, SIGTERM or SIGHUP (outputs flushed).

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use porous_sph::checkpoint::{self, Checkpointer, OutputClocks};
use porous_sph::interrupt::{StopRequest, EXIT_INTERRUPTED};
use porous_sph::model::elasticity::DEFAULT_HOURGLASS_CONTROL;
use porous_sph::output::{Recorder, RrdTarget, TableWriter};
use porous_sph::run::{run, Observer, Outcome, RunError};
use porous_sph::scene::{available_memory, parse_memory, peak_resident_memory, Footprint, Scene};
use porous_sph::solver::{Simulation, StepStats};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "porous",
    version,
    about = "Implicit incompressible porous flow with SPH"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene, writing the recording and tables.
    Run {
        /// The scene file (JSON).
        scene: PathBuf,
        /// Output directory (default out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in this output directory from its last checkpoint (`output.checkpoint_interval`),
        /// appending to its tables; the recording continues in `<scene>-from-step-<N>.rrd`.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// Stop at this simulated time instead of the scene's end_time.
        #[arg(long)]
        until: Option<f64>,
        /// Do not write a Rerun recording.
        #[arg(long)]
        no_rrd: bool,
        /// Stream the recording live to a running Rerun viewer (optional gRPC address) instead of a file.
        #[arg(long, num_args = 0..=1, default_missing_value = "")]
        connect: Option<String>,
        /// Number of threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Refuse a scene whose estimated memory exceeds this (e.g. 8G; default: the machine's available memory).
        #[arg(long, value_name = "SIZE")]
        max_memory: Option<String>,
    },
    /// Validate a scene and print a summary.
    Check {
        /// The scene file (JSON).
        scene: PathBuf,
        /// Refuse a scene whose estimated memory exceeds this (e.g. 8G; default: the machine's available memory).
        #[arg(long, value_name = "SIZE")]
        max_memory: Option<String>,
    },
}

const EXIT_OUTPUT: u8 = 1;
const EXIT_BAD_INPUT: u8 = 2;
const EXIT_UNSTABLE: u8 = 3;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { scene, max_memory } => check(&scene, max_memory.as_deref()),
        Command::Run {
            scene,
            out,
            resume,
            until,
            no_rrd,
            connect,
            threads,
            max_memory,
        } => {
            if let Some(n) = threads {
                if n == 0 {
                    eprintln!("error: --threads must be at least 1");
                    return ExitCode::from(EXIT_BAD_INPUT);
                }
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .expect("first thread-pool setup");
            }
            if let Some(t) = until {
                if !(t.is_finite() && t > 0.0) {
                    eprintln!("error: --until must be a positive number of seconds (got {t})");
                    return ExitCode::from(EXIT_BAD_INPUT);
                }
            }
            let parsed = match Scene::from_file(&scene) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {}: {e}", scene.display());
                    return ExitCode::from(EXIT_BAD_INPUT);
                }
            };
            let footprint = match memory_guard(&parsed, max_memory.as_deref()) {
                Ok(f) => f,
                Err(e) => {
                    eprintln!("error: {}: {e}", scene.display());
                    return ExitCode::from(EXIT_BAD_INPUT);
                }
            };
            let stem = scene
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scene".into());
            let resume = match (&out, resume) {
                (Some(o), Some(r)) if o != &r => {
                    eprintln!(
                        "error: --out {} and --resume {} name different directories (a resumed run continues in its own)",
                        o.display(),
                        r.display()
                    );
                    return ExitCode::from(EXIT_BAD_INPUT);
                }
                (_, r) => r,
            };
            let out = resume
                .clone()
                .or(out)
                .unwrap_or_else(|| PathBuf::from("out").join(&stem));
            let resume_header = match &resume {
                None => None,
                Some(dir) => match resume_header(dir, &parsed) {
                    Ok(h) => Some(h),
                    Err(e) => {
                        eprintln!("error: --resume: {e:#}");
                        return ExitCode::from(EXIT_BAD_INPUT);
                    }
                },
            };
            let target = match (no_rrd, connect) {
                (true, _) => RrdTarget::None,
                (false, Some(addr)) => RrdTarget::Connect((!addr.is_empty()).then_some(addr)),
                (false, None) => RrdTarget::File(out.join(match &resume_header {
                    None => format!("{stem}.rrd"),
                    Some(h) => format!("{stem}-from-step-{}.rrd", h.step),
                })),
            };
            let end = until.unwrap_or(parsed.end_time);
            let code = match parsed.dim {
                2 => run_scene::<2>(&parsed, &out, target, end, &stem, resume_header.is_some()),
                _ => run_scene::<3>(&parsed, &out, target, end, &stem, resume_header.is_some()),
            };
            if let Some(peak) = peak_resident_memory() {
                const MIB: f64 = 1024.0 * 1024.0;
                println!(
                    "porous: peak memory {:.1} MiB (estimated {:.1} MiB)",
                    peak / MIB,
                    footprint.bytes(parsed.dim) / MIB
                );
            }
            code
        }
    }
}

/// The scene's estimated memory ([`Footprint`]), printed, and refused if above `--max-memory` or, without it, the
/// machine's available memory.
fn memory_guard(scene: &Scene, max_memory: Option<&str>) -> Result<Footprint, String> {
    const GIB: f64 = 1024.0 * 1024.0 * 1024.0;
    let footprint = Footprint::of(scene);
    let need = footprint.bytes(scene.dim);
    let (limit, source) = match max_memory {
        Some(text) => (
            parse_memory(text).map_err(|e| format!("--max-memory: {e}"))?,
            "--max-memory",
        ),
        None => match available_memory() {
            Some(bytes) => (bytes, "the machine's available memory (MemAvailable)"),
            None => (f64::INFINITY, "no limit known"),
        },
    };
    println!(
        "porous: memory estimate {:.2} GiB for about {:.3e} particles ({:.3e} fluid, {:.3e} solid, {:.3e} elastic, \
         {:.3e} boundary); limit {:.2} GiB ({source})",
        need / GIB,
        footprint.particles(),
        footprint.fluid,
        footprint.solid,
        footprint.elastic,
        footprint.boundary,
        limit / GIB,
    );
    if need > limit {
        return Err(format!(
            "the scene needs about {:.2} GiB ({:.3e} particles at `particle_radius` {} m), more than {:.2} GiB ({source}); \
             use a larger particle_radius, a smaller scene or a larger --max-memory",
            need / GIB,
            footprint.particles(),
            scene.particle_radius,
            limit / GIB
        ));
    }
    Ok(footprint)
}

fn check(path: &std::path::Path, max_memory: Option<&str>) -> ExitCode {
    let scene = match Scene::from_file(path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    if let Err(e) = memory_guard(&scene, max_memory) {
        eprintln!("error: {}: {e}", path.display());
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    fn summary<const D: usize>(scene: &Scene) -> Result<(), porous_sph::scene::SceneError> {
        let sim = Simulation::<D>::from_scene(scene)?;
        println!(
            "scene ok: {}D, particle radius {} m, end time {} s",
            D, scene.particle_radius, scene.end_time
        );
        println!("  fluid particles:    {}", sim.fluid().len());
        println!("  solid particles:    {}", sim.solid().len());
        for (k, b) in sim.bodies().iter().enumerate() {
            println!(
                "    porous_bodies[{k}]: {} particles, porosity {}, solid density {} kg/m³, drag {} Pa·s, adhesion {} (falloff {}), volume {:.4e}",
                b.particles, b.porosity, b.solid_density, b.drag, b.adhesion, b.adhesion_falloff, b.volume
            );
            let spec = &scene.porous_bodies[k];
            if let Some(e) = spec.youngs_modulus {
                let pinned = sim.elastic().map_or(0, |el| {
                    el.index
                        .iter()
                        .zip(&el.held)
                        .filter(|(&s, &h)| h && sim.solid().body[s] as usize == k)
                        .count()
                });
                println!(
                    "      elastic: E {e:.4e} Pa, ν {}, {pinned} pinned particles, bloating {}, ζ_λ {}, ζ_μ {}, \
                     hourglass control {}, {} pores",
                    spec.poisson_ratio.unwrap_or(0.3),
                    spec.bloating,
                    spec.stiffness_change_lambda,
                    spec.stiffness_change_mu,
                    spec.hourglass_control.unwrap_or(DEFAULT_HOURGLASS_CONTROL),
                    if spec.compressible_pores.unwrap_or(true) {
                        "compressible"
                    } else {
                        "incompressible"
                    },
                );
            }
        }
        println!("  boundary particles: {}", sim.boundary().len());
        for w in sim.moving_walls() {
            println!(
                "    boundaries[{}]: moving box, {} samples",
                w.wall,
                w.range.len()
            );
        }
        println!(
            "  particle data:      {:.1} MiB (fields and neighbour lists after set-up)",
            sim.memory_bytes() as f64 / (1024.0 * 1024.0)
        );
        println!("  lattice:            {:?}", scene.lattice);
        println!("  time step:          {:?}", scene.time_step);
        if let Some(settle) = &scene.settle {
            println!(
                "  settling:           {} s at viscosity {} Pa·s before t = 0 (not recorded)",
                settle.time, settle.viscosity
            );
        }
        for w in sim.warnings() {
            println!("  warning: {w}");
        }
        Ok(())
    }
    let result = if scene.dim == 2 {
        summary::<2>(&scene)
    } else {
        summary::<3>(&scene)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

/// The header of the checkpoint in `dir`, checked against `scene`.
fn resume_header(dir: &std::path::Path, scene: &Scene) -> anyhow::Result<checkpoint::Header> {
    let path = dir.join(checkpoint::FILE);
    anyhow::ensure!(
        path.exists(),
        "no checkpoint in {} (a run writes {} when its scene sets `output.checkpoint_interval`)",
        dir.display(),
        checkpoint::FILE
    );
    let header = checkpoint::read_header(&path)?;
    header
        .check_matches(scene)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(header)
}

/// The run's outputs: tables, recording and checkpoints, as one observer (a checkpoint holds the others' clocks).
struct Outputs {
    tables: TableWriter,
    rec: Recorder,
    checkpoints: Option<Checkpointer>,
    /// The clocks of the checkpoint a resumed run continues from.
    resumed: Option<OutputClocks>,
}

impl Outputs {
    fn clocks(&self) -> OutputClocks {
        OutputClocks {
            snapshots: self.tables.snapshot_clock(),
            frames: self.rec.frame_clock(),
            recording_id: self.rec.recording_id(),
            checkpoints: None,
        }
    }

    /// The last checkpoint, of the state where the run stopped (if the scene writes checkpoints).
    fn write_final<const D: usize>(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        let clocks = self.clocks();
        match self.checkpoints.as_mut() {
            Some(c) => c.write_final(sim, clocks),
            None => Ok(()),
        }
    }

    fn close(&mut self) -> anyhow::Result<()> {
        self.tables.close().and(self.rec.close())
    }
}

impl<const D: usize> Observer<D> for Outputs {
    fn start(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        self.tables.start(sim)?;
        self.rec.start(sim)?;
        if let Some(c) = &self.resumed {
            self.rec.set_frame_clock(c.frames);
        }
        Ok(())
    }

    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        self.tables.observe(sim, stats)?;
        self.rec.observe(sim, stats)?;
        let clocks = self.clocks();
        if let Some(c) = self.checkpoints.as_mut() {
            c.after_step(sim, stats.dt, || clocks)?;
        }
        Ok(())
    }

    fn finish(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        let tables = Observer::<D>::finish(&mut self.tables, sim);
        let rec = Observer::<D>::finish(&mut self.rec, sim);
        tables.and(rec)
    }
}

/// The progress bar: simulated time, steps per second and solver iterations.
struct Progress {
    bar: ProgressBar,
    started: Instant,
}

impl<const D: usize> Observer<D> for Progress {
    fn observe(&mut self, _sim: &Simulation<D>, s: &StepStats) -> anyhow::Result<()> {
        self.bar.set_position((s.time * 1e3) as u64);
        if s.step % 10 == 0 {
            let rate = s.step as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            let cg = s.velocity.as_ref().map_or(0, |c| c.iterations);
            let divergence = s.divergence.as_ref().map_or(String::new(), |d| {
                format!(", divergence {} it", d.iterations)
            });
            self.bar.set_message(format!(
                "{rate:.1} steps/s, dt {:.2e} s, pressure {} it (err {:.1e}){divergence}, cg {cg} it",
                s.dt, s.pressure.iterations, s.pressure.density_error_avg
            ));
        }
        Ok(())
    }
    fn finish(&mut self, _sim: &Simulation<D>) -> anyhow::Result<()> {
        self.bar.abandon();
        Ok(())
    }
}

fn run_scene<const D: usize>(
    scene: &Scene,
    out: &PathBuf,
    target: RrdTarget,
    end: f64,
    name: &str,
    resume: bool,
) -> ExitCode {
    let (mut sim, resumed) = if resume {
        match checkpoint::read::<D>(&out.join(checkpoint::FILE), scene) {
            Ok((header, sim)) => {
                println!(
                    "porous: resuming from the checkpoint at t = {:.4} s (step {})",
                    header.time, header.step
                );
                (sim, Some(header))
            }
            Err(e) => {
                eprintln!("error: --resume: {e:#}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        }
    } else {
        match Simulation::<D>::from_scene(scene) {
            Ok(s) => (s, None),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        }
    };
    let setup = || -> anyhow::Result<Outputs> {
        std::fs::create_dir_all(out)?;
        let clocks = resumed.as_ref().map(|h| h.outputs.clone());
        let id = clocks.as_ref().and_then(|c| c.recording_id.as_deref());
        let mut rec = Recorder::with_recording_id(&format!("porous/{name}"), &target, id)?;
        rec.set_case("", scene.output.frame_interval);
        let tables = match &resumed {
            None => {
                let mut t = TableWriter::create(out, scene.output.snapshot_interval)?;
                t.set_case(name);
                t
            }
            Some(h) => {
                let (t, warnings) = TableWriter::resume(
                    out,
                    scene.output.snapshot_interval,
                    name,
                    h.step,
                    h.outputs.snapshots,
                )?;
                for w in warnings {
                    eprintln!("porous: warning: {w}");
                }
                t
            }
        };
        let checkpoints = scene.output.checkpoint_interval.map(|dt| {
            Checkpointer::new(out, scene, dt, clocks.as_ref().and_then(|c| c.checkpoints))
        });
        Ok(Outputs {
            tables,
            rec,
            checkpoints,
            resumed: clocks,
        })
    };
    let mut outputs = match setup() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: cannot set up outputs in {}: {e:#}", out.display());
            return ExitCode::from(EXIT_OUTPUT);
        }
    };
    let stop = match StopRequest::on_signals("porous") {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: cannot install the signal handler: {e}");
            return ExitCode::from(EXIT_OUTPUT);
        }
    };
    let bar = ProgressBar::new((end * 1e3).ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos:>7}/{len} ms simulated [{elapsed_precise}] {msg}",
        )
        .expect("static template"),
    );
    let mut progress = Progress {
        bar,
        started: Instant::now(),
    };
    println!(
        "porous: {}D scene {name}: {} fluid, {} solid, {} boundary particles; writing to {}",
        D,
        sim.fluid().len(),
        sim.solid().len(),
        sim.boundary().len(),
        out.display()
    );
    for w in sim.warnings() {
        eprintln!("porous: warning: {w}");
    }
    if let Some(settle) = &scene.settle {
        eprintln!(
            "porous: settling the initial state for {} s at viscosity {} Pa·s before t = 0 (not recorded) ...",
            settle.time, settle.viscosity
        );
    }
    let outcome = run(
        &mut sim,
        end,
        &mut [&mut progress, &mut outputs],
        &[stop.flag()],
    );
    let last_checkpoint = match &outcome {
        Ok(Outcome::Completed | Outcome::Interrupted) => outputs.write_final(&sim),
        _ => Ok(()),
    };
    let closed = last_checkpoint.and(outputs.close());
    let code = match outcome {
        Ok(Outcome::Completed) => {
            println!(
                "porous: reached t = {:.4} s after {} steps",
                sim.time(),
                sim.step_count()
            );
            ExitCode::SUCCESS
        }
        Ok(Outcome::Interrupted) => {
            println!(
                "porous: interrupted at t = {:.4} s (step {}); outputs flushed",
                sim.time(),
                sim.step_count()
            );
            ExitCode::from(EXIT_INTERRUPTED)
        }
        Ok(Outcome::InterruptedSettling) => {
            println!(
                "porous: interrupted while settling the initial state ({:.4} s of it, step {}), before t = 0: \
                 no state recorded; outputs closed",
                sim.time(),
                sim.step_count()
            );
            ExitCode::from(EXIT_INTERRUPTED)
        }
        Err(RunError::Unstable(e)) => {
            eprintln!(
                "error: {e}; outputs up to this step are flushed to {}",
                out.display()
            );
            ExitCode::from(EXIT_UNSTABLE)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_OUTPUT)
        }
    };
    if let Err(e) = closed {
        eprintln!("error: closing outputs: {e:#}");
        return ExitCode::from(EXIT_OUTPUT);
    }
    code
}
