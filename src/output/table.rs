//! Tables of a run, built with Polars: per-step statistics, solver residual histories and particle snapshots.
//!
//! [`TableWriter`] writes into one directory:
//!
//! - `steps.csv`: one row per step, appended (and handed to the operating system) after every step, so a crash
//!   loses at most the step in flight. Columns, in this order: [`STEP_COLUMNS`]. The `cg_*` columns are
//!   `0`, `0.0`, `true` when the scene has no implicit velocity solve, the `divergence_*` columns `0`, `0.0`
//!   when it has no divergence-free solve; `pressure_ms` holds both pressure solves; `wall_ms` is the whole
//!   step's wall time. `velocity_assembly_ms`, `velocity_setup_ms` and `cg_ms` split `velocity_ms`: building the
//!   terms (the elastic rows' rotations and stresses included), the right-hand side and preconditioner, and the
//!   CG iterations (0 without a velocity solve); `skeleton_ms` is the elastic bodies' skeleton pressure solve.
//! - `steps.parquet`: the same rows, rewritten at every `finish` and at `close`.
//! - `residuals.parquet`: `case,step,solver,iteration,residual`, one row per entry of each solver's convergence
//!   history; `solver` is `pressure`, `divergence` or `cg`, `iteration` is the number of iterations done when the residual was
//!   measured (pressure: 1, 2, …; CG: 0 for the warm start, then 1, 2, …). The pressure residual is the average
//!   predicted relative density error, the CG residual the relative residual norm. Rewritten like `steps.parquet`.
//! - `particles.parquet` (only with a snapshot interval): snapshots at the start of each case and then every
//!   snapshot interval of simulated time, columns `case,step,time,phase,id,x,y,z,vx,vy,vz,density,pressure`
//!   (SI units; `z` and `vz` are 0 in 2D; particles keyed by their stable `id`). Snapshots are streamed into
//!   `particles.parquet.partial` with Polars' batched Parquet writer and the finished file replaces
//!   `particles.parquet` at `finish`, so `particles.parquet` is complete after every `finish` (a later case
//!   copies the earlier snapshots into its new file first).
//!
//! Parquet files are written to a temporary name and renamed, so a reader never sees half a file.

use crate::checkpoint::Clock;
use crate::math::Real;
use crate::run::Observer;
use crate::solver::{Simulation, StepStats};
use anyhow::Context as _;
use polars::prelude::{
    ChunkCompareIneq, ChunkFull, Column, CsvReadOptions, CsvWriter, DataFrame, DataType,
    Float64Chunked, IntoColumn, ParquetReader, ParquetWriter, PolarsResult, SerReader, SerWriter,
    StringChunked, UInt64Chunked,
};
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The columns of `steps.csv` and `steps.parquet`, in order.
pub const STEP_COLUMNS: [&str; 34] = [
    "case",
    "step",
    "time",
    "dt",
    "pressure_iterations",
    "density_error_avg",
    "density_error_max",
    "pressure_converged",
    "cg_iterations",
    "cg_residual",
    "cg_converged",
    "kinetic_energy",
    "max_speed",
    "absorbed_volume",
    "saturation_mean",
    "fluid_particles",
    "inflow_volume",
    "drained_volume",
    "skeleton_iterations",
    "skeleton_density_error_max",
    "divergence_iterations",
    "divergence_error_avg",
    "neighbors_ms",
    "density_ms",
    "velocity_ms",
    "pressure_ms",
    "integrate_ms",
    "porous_ms",
    "elastic_ms",
    "wall_ms",
    "velocity_assembly_ms",
    "velocity_setup_ms",
    "cg_ms",
    "skeleton_ms",
];

/// The columns of `residuals.parquet`.
pub const RESIDUAL_COLUMNS: [&str; 5] = ["case", "step", "solver", "iteration", "residual"];

/// The columns of `particles.parquet`.
pub const PARTICLE_COLUMNS: [&str; 14] = [
    "case",
    "step",
    "time",
    "phase",
    "id",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "density",
    "pressure",
    "saturation",
];

/// Reads a CSV with a header (the column types inferred) from `path`.
pub fn read_csv(path: &Path) -> anyhow::Result<DataFrame> {
    CsvReadOptions::default()
        .with_has_header(true)
        .try_into_reader_with_file_path(Some(path.to_path_buf()))
        .and_then(|r| r.finish())
        .with_context(|| format!("reading {}", path.display()))
}

/// The column `name` of `df` as `f64` values (cast from any numeric type; nulls skipped).
pub fn f64_column(df: &DataFrame, name: &str) -> anyhow::Result<Vec<f64>> {
    let c = df.column(name)?.cast(&polars::prelude::DataType::Float64)?;
    Ok(c.f64()?.into_no_null_iter().collect())
}

/// The text column `name` of `df` (a null reads as the empty string).
pub fn text_column(df: &DataFrame, name: &str) -> anyhow::Result<Vec<String>> {
    let c = df.column(name)?.str()?;
    Ok((0..c.len())
        .map(|k| c.get(k).unwrap_or_default().to_string())
        .collect())
}

/// Writes `df` as CSV with a header to `path` (replacing it).
pub fn write_csv(df: &mut DataFrame, path: &Path) -> anyhow::Result<()> {
    let mut file =
        File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    CsvWriter::new(&mut file)
        .include_header(true)
        .finish(df)
        .with_context(|| format!("writing {}", path.display()))?;
    file.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes `df` as Parquet (zstd-compressed) to `path`, through a temporary file renamed into place so that
/// `path` is never half written.
pub fn write_parquet(df: &mut DataFrame, path: &Path) -> anyhow::Result<()> {
    let tmp = partial_path(path);
    let result = (|| -> anyhow::Result<()> {
        let file =
            File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        ParquetWriter::new(file)
            .finish(df)
            .with_context(|| format!("writing {}", path.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `name.partial` next to `path`.
fn partial_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".partial");
    path.with_file_name(name)
}

/// `df` with the columns of `template`, in its order and of its types (a table read back from CSV has inferred
/// types).
fn conform(df: &DataFrame, template: &DataFrame) -> anyhow::Result<DataFrame> {
    let columns = template
        .columns()
        .iter()
        .map(|t| {
            let c = df
                .column(t.name())
                .with_context(|| format!("the table has no column `{}`", t.name()))?;
            Ok(c.cast(t.dtype())?)
        })
        .collect::<anyhow::Result<Vec<Column>>>()?;
    Ok(DataFrame::new_infer_height(columns)?)
}

/// Per-step statistics, column by column.
#[derive(Default)]
struct StepRows {
    case: Vec<String>,
    step: Vec<u64>,
    time: Vec<Real>,
    dt: Vec<Real>,
    pressure_iterations: Vec<u32>,
    density_error_avg: Vec<Real>,
    density_error_max: Vec<Real>,
    pressure_converged: Vec<bool>,
    cg_iterations: Vec<u32>,
    cg_residual: Vec<Real>,
    cg_converged: Vec<bool>,
    kinetic_energy: Vec<Real>,
    max_speed: Vec<Real>,
    absorbed_volume: Vec<Real>,
    saturation_mean: Vec<Real>,
    fluid_particles: Vec<u64>,
    inflow_volume: Vec<Real>,
    drained_volume: Vec<Real>,
    skeleton_iterations: Vec<u32>,
    skeleton_density_error_max: Vec<Real>,
    divergence_iterations: Vec<u32>,
    divergence_error_avg: Vec<Real>,
    neighbors_ms: Vec<Real>,
    density_ms: Vec<Real>,
    velocity_ms: Vec<Real>,
    pressure_ms: Vec<Real>,
    integrate_ms: Vec<Real>,
    porous_ms: Vec<Real>,
    elastic_ms: Vec<Real>,
    wall_ms: Vec<Real>,
    velocity_assembly_ms: Vec<Real>,
    velocity_setup_ms: Vec<Real>,
    cg_ms: Vec<Real>,
    skeleton_ms: Vec<Real>,
}

impl StepRows {
    fn len(&self) -> usize {
        self.step.len()
    }

    fn push(&mut self, case: &str, s: &StepStats) {
        self.case.push(case.to_string());
        self.step.push(s.step);
        self.time.push(s.time);
        self.dt.push(s.dt);
        self.pressure_iterations.push(s.pressure.iterations as u32);
        self.density_error_avg.push(s.pressure.density_error_avg);
        self.density_error_max.push(s.pressure.density_error_max);
        self.pressure_converged.push(s.pressure.converged);
        let (cg_iterations, cg_residual, cg_converged) =
            s.velocity.as_ref().map_or((0, 0.0, true), |cg| {
                (cg.iterations as u32, cg.residual, cg.converged)
            });
        self.cg_iterations.push(cg_iterations);
        self.cg_residual.push(cg_residual);
        self.cg_converged.push(cg_converged);
        self.kinetic_energy.push(s.kinetic_energy);
        self.max_speed.push(s.max_speed);
        self.absorbed_volume.push(s.absorbed_volume);
        self.saturation_mean.push(s.saturation_mean);
        self.fluid_particles.push(s.fluid_particles as u64);
        self.inflow_volume.push(s.inflow_volume);
        self.drained_volume.push(s.drained_volume);
        let (iterations, error) = s
            .skeleton
            .as_ref()
            .map_or((0, 0.0), |k| (k.iterations as u32, k.density_error_max));
        self.skeleton_iterations.push(iterations);
        self.skeleton_density_error_max.push(error);
        let (iterations, error) = s
            .divergence
            .as_ref()
            .map_or((0, 0.0), |d| (d.iterations as u32, d.density_error_avg));
        self.divergence_iterations.push(iterations);
        self.divergence_error_avg.push(error);
        let t = &s.timing;
        self.neighbors_ms.push(t.neighbors_ms);
        self.density_ms.push(t.density_ms);
        self.velocity_ms.push(t.velocity_ms);
        self.pressure_ms.push(t.pressure_ms);
        self.integrate_ms.push(t.integrate_ms);
        self.porous_ms.push(t.porous_ms);
        self.elastic_ms.push(t.elastic_ms);
        self.wall_ms.push(t.total_ms);
        let cg = s.velocity.as_ref().map(|v| &v.timing);
        self.velocity_assembly_ms
            .push(cg.map_or(0.0, |c| c.total_assembly_ms()));
        self.velocity_setup_ms.push(cg.map_or(0.0, |c| c.setup_ms));
        self.cg_ms.push(cg.map_or(0.0, |c| c.iterations_ms));
        self.skeleton_ms.push(t.skeleton_ms);
    }

    /// Rows `from..` as a data frame with the columns of [`STEP_COLUMNS`].
    fn frame(&self, from: usize) -> PolarsResult<DataFrame> {
        let c = STEP_COLUMNS;
        DataFrame::new_infer_height(vec![
            Column::new(c[0].into(), &self.case[from..]),
            Column::new(c[1].into(), &self.step[from..]),
            Column::new(c[2].into(), &self.time[from..]),
            Column::new(c[3].into(), &self.dt[from..]),
            Column::new(c[4].into(), &self.pressure_iterations[from..]),
            Column::new(c[5].into(), &self.density_error_avg[from..]),
            Column::new(c[6].into(), &self.density_error_max[from..]),
            Column::new(c[7].into(), &self.pressure_converged[from..]),
            Column::new(c[8].into(), &self.cg_iterations[from..]),
            Column::new(c[9].into(), &self.cg_residual[from..]),
            Column::new(c[10].into(), &self.cg_converged[from..]),
            Column::new(c[11].into(), &self.kinetic_energy[from..]),
            Column::new(c[12].into(), &self.max_speed[from..]),
            Column::new(c[13].into(), &self.absorbed_volume[from..]),
            Column::new(c[14].into(), &self.saturation_mean[from..]),
            Column::new(c[15].into(), &self.fluid_particles[from..]),
            Column::new(c[16].into(), &self.inflow_volume[from..]),
            Column::new(c[17].into(), &self.drained_volume[from..]),
            Column::new(c[18].into(), &self.skeleton_iterations[from..]),
            Column::new(c[19].into(), &self.skeleton_density_error_max[from..]),
            Column::new(c[20].into(), &self.divergence_iterations[from..]),
            Column::new(c[21].into(), &self.divergence_error_avg[from..]),
            Column::new(c[22].into(), &self.neighbors_ms[from..]),
            Column::new(c[23].into(), &self.density_ms[from..]),
            Column::new(c[24].into(), &self.velocity_ms[from..]),
            Column::new(c[25].into(), &self.pressure_ms[from..]),
            Column::new(c[26].into(), &self.integrate_ms[from..]),
            Column::new(c[27].into(), &self.porous_ms[from..]),
            Column::new(c[28].into(), &self.elastic_ms[from..]),
            Column::new(c[29].into(), &self.wall_ms[from..]),
            Column::new(c[30].into(), &self.velocity_assembly_ms[from..]),
            Column::new(c[31].into(), &self.velocity_setup_ms[from..]),
            Column::new(c[32].into(), &self.cg_ms[from..]),
            Column::new(c[33].into(), &self.skeleton_ms[from..]),
        ])
    }
}

/// Solver convergence histories, one row per recorded residual.
#[derive(Default)]
struct ResidualRows {
    case: Vec<String>,
    step: Vec<u64>,
    solver: Vec<String>,
    iteration: Vec<u32>,
    residual: Vec<Real>,
}

impl ResidualRows {
    /// Appends a history whose entry `k` was measured after `k + first_iteration` iterations.
    fn push(
        &mut self,
        case: &str,
        step: u64,
        solver: &str,
        history: &[Real],
        first_iteration: u32,
    ) {
        for (k, &r) in history.iter().enumerate() {
            self.case.push(case.to_string());
            self.step.push(step);
            self.solver.push(solver.to_string());
            self.iteration.push(k as u32 + first_iteration);
            self.residual.push(r);
        }
    }

    fn frame(&self) -> PolarsResult<DataFrame> {
        let c = RESIDUAL_COLUMNS;
        DataFrame::new_infer_height(vec![
            Column::new(c[0].into(), &self.case),
            Column::new(c[1].into(), &self.step),
            Column::new(c[2].into(), &self.solver),
            Column::new(c[3].into(), &self.iteration),
            Column::new(c[4].into(), &self.residual),
        ])
    }
}

/// The particle snapshot of `sim` as a data frame with the columns of [`PARTICLE_COLUMNS`]: fluid rows (density of
/// Eq. 4, saturation null), then solid rows (density of Eq. 3, pore pressure, saturation of Eq. 12).
fn particle_frame<const D: usize>(case: &str, sim: &Simulation<D>) -> PolarsResult<DataFrame> {
    let f = sim.fluid();
    let s = sim.solid();
    let n = f.len() + s.len();
    let component =
        |a: &[crate::math::Vector<D>], b: &[crate::math::Vector<D>], k: usize| -> Vec<Real> {
            if k < D {
                a.iter().chain(b).map(|x| x[k]).collect()
            } else {
                vec![0.0; n]
            }
        };
    let join = |a: &[Real], b: &[Real]| -> Vec<Real> { a.iter().chain(b).copied().collect() };
    let phase: Vec<&str> = std::iter::repeat_n(crate::particles::Phase::Fluid.name(), f.len())
        .chain(std::iter::repeat_n(
            crate::particles::Phase::Solid.name(),
            s.len(),
        ))
        .collect();
    let id: Vec<u32> = f.id.iter().chain(&s.id).copied().collect();
    let saturation: Vec<Option<Real>> = std::iter::repeat_n(None, f.len())
        .chain(s.saturation.iter().map(|&x| Some(x)))
        .collect();
    let c = PARTICLE_COLUMNS;
    DataFrame::new_infer_height(vec![
        StringChunked::full(c[0].into(), case, n).into_column(),
        UInt64Chunked::full(c[1].into(), sim.step_count(), n).into_column(),
        Float64Chunked::full(c[2].into(), sim.time(), n).into_column(),
        Column::new(c[3].into(), phase),
        Column::new(c[4].into(), id),
        Column::new(c[5].into(), component(&f.position, &s.position, 0)),
        Column::new(c[6].into(), component(&f.position, &s.position, 1)),
        Column::new(c[7].into(), component(&f.position, &s.position, 2)),
        Column::new(c[8].into(), component(&f.velocity, &s.velocity, 0)),
        Column::new(c[9].into(), component(&f.velocity, &s.velocity, 1)),
        Column::new(c[10].into(), component(&f.velocity, &s.velocity, 2)),
        Column::new(c[11].into(), join(&f.density, &s.density)),
        Column::new(c[12].into(), join(&f.pressure, &s.pressure)),
        Column::new(c[13].into(), saturation),
    ])
}

/// `particles.parquet.partial` being written.
struct OpenParticleFile {
    writer: polars::io::parquet::write::BatchedWriter<File>,
    partial: PathBuf,
}

/// Writes the step, residual and particle tables of one or more cases into a directory (see the module docs).
///
/// An [`Observer`]: `start` takes the first particle snapshot, `observe` appends a step row (and a snapshot
/// when one is due), `finish` leaves every file complete on disk. The writer stays usable for another case after
/// [`TableWriter::set_case`]; [`TableWriter::close`] (or dropping the writer) writes the final files.
pub struct TableWriter {
    dir: PathBuf,
    case: String,
    snapshot_interval: Option<Real>,
    /// The particle-snapshot clock: snapshots are due at `origin + k · interval`.
    clock: Option<Clock>,
    /// `steps.csv`, open for appending; `None` once closed.
    csv: Option<File>,
    steps: StepRows,
    residuals: ResidualRows,
    /// Rows of the run this one resumes (up to its checkpoint), written before `steps` and `residuals`.
    earlier_steps: Option<DataFrame>,
    earlier_residuals: Option<DataFrame>,
    particles: Option<OpenParticleFile>,
    /// `particles.parquet` holds finished snapshots of earlier cases (or of earlier parts of this one).
    particles_on_disk: bool,
    closed: bool,
    /// Continues a resumed run: the next `start` keeps the snapshot clock and takes no snapshot.
    resumed: bool,
}

impl TableWriter {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Creates `dir` (and parents), starts `steps.csv` afresh with its header, and removes Parquet tables a
    /// previous run left there. `snapshot_interval`: simulated seconds between particle snapshots
    /// (`None`: no `particles.parquet`).
    pub fn create(dir: &Path, snapshot_interval: Option<f64>) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        if let Some(dt) = snapshot_interval {
            anyhow::ensure!(dt > 0.0, "snapshot interval must be positive (got {dt})");
        }
        for stale in [
            "steps.parquet",
            "residuals.parquet",
            "particles.parquet",
            "particles.parquet.partial",
        ] {
            let path = dir.join(stale);
            if path.exists() {
                std::fs::remove_file(&path)
                    .with_context(|| format!("cannot remove stale {}", path.display()))?;
            }
        }
        let csv_path = dir.join("steps.csv");
        let mut csv = File::create(&csv_path)
            .with_context(|| format!("cannot create {}", csv_path.display()))?;
        let steps = StepRows::default();
        CsvWriter::new(&mut csv)
            .include_header(true)
            .finish(&mut steps.frame(0)?)
            .with_context(|| format!("writing {}", csv_path.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            case: String::new(),
            snapshot_interval,
            clock: None,
            csv: Some(csv),
            steps,
            residuals: ResidualRows::default(),
            earlier_steps: None,
            earlier_residuals: None,
            particles: None,
            particles_on_disk: false,
            closed: false,
            resumed: false,
        })
    }

    /// Continues the tables in `dir` of a run resumed from its checkpoint at `step`: the rows of steps up to
    /// `step` are kept (from `steps.parquet`, `residuals.parquet` and `particles.parquet`, as the stopped run left
    /// them complete; `steps.csv` stands in for `steps.parquet` if that is missing), later ones dropped, since the
    /// resumed run writes them again. `steps.csv` is rewritten with the kept rows and appended to as usual.
    /// `clock` is the particle-snapshot clock at the checkpoint; the writer takes no snapshot at `start`, so the
    /// snapshots fall where the uninterrupted run takes them. Returns the writer and what could not be kept.
    pub fn resume(
        dir: &Path,
        snapshot_interval: Option<f64>,
        case: &str,
        step: u64,
        clock: Option<Clock>,
    ) -> anyhow::Result<(Self, Vec<String>)> {
        let mut warnings = Vec::new();
        let read_parquet = |name: &str| -> anyhow::Result<Option<DataFrame>> {
            let path = dir.join(name);
            if !path.exists() {
                return Ok(None);
            }
            let file =
                File::open(&path).with_context(|| format!("cannot open {}", path.display()))?;
            let df = ParquetReader::new(file)
                .finish()
                .with_context(|| format!("reading {}", path.display()))?;
            Ok(Some(df))
        };
        let up_to_step = |df: DataFrame| -> anyhow::Result<DataFrame> {
            let steps = df.column("step")?.cast(&DataType::UInt64)?;
            let mask = steps.as_materialized_series().u64()?.lt_eq(step);
            Ok(df.filter(&mask)?)
        };
        let template = StepRows::default().frame(0)?;
        let steps = match read_parquet("steps.parquet")? {
            Some(df) => Some(df),
            None if dir.join("steps.csv").exists() => {
                warnings.push(
                    "steps.parquet is missing (the run did not close its tables): the step rows come from steps.csv, \
                     residuals and particle snapshots before the checkpoint only as far as they were closed"
                        .to_string(),
                );
                Some(read_csv(&dir.join("steps.csv"))?)
            }
            None => None,
        };
        let earlier_steps = match steps {
            Some(df) => {
                let df = up_to_step(conform(&df, &template)?)?;
                anyhow::ensure!(
                    df.height() > 0 || step == 0,
                    "{} has no rows up to the checkpoint's step {step}",
                    dir.display()
                );
                Some(df)
            }
            None => None,
        };
        let earlier_residuals = match read_parquet("residuals.parquet")? {
            Some(df) => Some(up_to_step(conform(
                &df,
                &ResidualRows::default().frame()?,
            )?)?),
            None => None,
        };
        let mut particles_on_disk = false;
        if snapshot_interval.is_some() {
            let partial = dir.join("particles.parquet.partial");
            if partial.exists() {
                warnings.push(format!(
                    "{} was never finished (the run did not close its tables) and is dropped",
                    partial.display()
                ));
                std::fs::remove_file(&partial)
                    .with_context(|| format!("cannot remove {}", partial.display()))?;
            }
            if let Some(df) = read_parquet("particles.parquet")? {
                let mut kept = up_to_step(df)?;
                write_parquet(&mut kept, &dir.join("particles.parquet"))?;
                particles_on_disk = true;
            }
        }
        let csv_path = dir.join("steps.csv");
        let mut csv = File::create(&csv_path)
            .with_context(|| format!("cannot create {}", csv_path.display()))?;
        let mut head = earlier_steps.clone().unwrap_or(template);
        CsvWriter::new(&mut csv)
            .include_header(true)
            .finish(&mut head)
            .with_context(|| format!("writing {}", csv_path.display()))?;
        let writer = Self {
            dir: dir.to_path_buf(),
            case: case.to_string(),
            snapshot_interval,
            clock,
            csv: Some(csv),
            steps: StepRows::default(),
            residuals: ResidualRows::default(),
            earlier_steps,
            earlier_residuals,
            particles: None,
            particles_on_disk,
            closed: false,
            resumed: true,
        };
        Ok((writer, warnings))
    }

    /// The particle-snapshot clock (`None` before the first snapshot of a case, or without snapshots), for a
    /// checkpoint.
    pub fn snapshot_clock(&self) -> Option<Clock> {
        self.clock
    }

    /// Sets the `case` column of the rows that follow and resets the snapshot clock (the next `start` or
    /// `observe` takes a snapshot).
    pub fn set_case(&mut self, case: &str) {
        self.case = case.to_string();
        self.clock = None;
        self.resumed = false;
    }

    /// Writes the final files (see [`TableWriter::finish_files`]) and closes `steps.csv`. Later calls do nothing.
    pub fn close(&mut self) -> anyhow::Result<()> {
        if self.closed {
            return Ok(());
        }
        self.closed = true;
        let result = self.finish_files();
        self.csv = None;
        result
    }

    /// Leaves every file complete on disk: flushes `steps.csv`, rewrites `steps.parquet` and `residuals.parquet`,
    /// finishes the particle snapshot file.
    fn finish_files(&mut self) -> anyhow::Result<()> {
        let mut first_error: Option<anyhow::Error> = None;
        let mut keep = |r: anyhow::Result<()>| {
            if let Err(e) = r {
                first_error.get_or_insert(e);
            }
        };
        if let Some(csv) = self.csv.as_mut() {
            keep(csv.flush().context("flushing steps.csv"));
        }
        let after = |earlier: &Option<DataFrame>, df: DataFrame| -> PolarsResult<DataFrame> {
            match earlier {
                Some(e) => e.vstack(&df),
                None => Ok(df),
            }
        };
        keep(
            self.steps
                .frame(0)
                .and_then(|df| after(&self.earlier_steps, df))
                .map_err(Into::into)
                .and_then(|mut df| write_parquet(&mut df, &self.path("steps.parquet"))),
        );
        keep(
            self.residuals
                .frame()
                .and_then(|df| after(&self.earlier_residuals, df))
                .map_err(Into::into)
                .and_then(|mut df| write_parquet(&mut df, &self.path("residuals.parquet"))),
        );
        keep(self.finish_particles());
        match first_error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Finishes `particles.parquet.partial` and moves it to `particles.parquet`.
    fn finish_particles(&mut self) -> anyhow::Result<()> {
        let Some(open) = self.particles.take() else {
            return Ok(());
        };
        let target = self.path("particles.parquet");
        open.writer
            .finish()
            .context("finishing particles.parquet")?;
        drop(open.writer);
        std::fs::rename(&open.partial, &target).with_context(|| {
            format!(
                "cannot move {} to {}",
                open.partial.display(),
                target.display()
            )
        })?;
        self.particles_on_disk = true;
        Ok(())
    }

    /// Appends the particle snapshot of `sim` to the open snapshot file, opening it (with the earlier snapshots
    /// copied in) if needed.
    fn snapshot<const D: usize>(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        let mut df = particle_frame(&self.case, sim)?;
        if self.particles.is_none() {
            let partial = self.path("particles.parquet.partial");
            let file = File::create(&partial)
                .with_context(|| format!("cannot create {}", partial.display()))?;
            let mut writer = ParquetWriter::new(file)
                .batched(df.schema())
                .context("starting particles.parquet")?;
            if self.particles_on_disk {
                let done = self.path("particles.parquet");
                let file =
                    File::open(&done).with_context(|| format!("cannot open {}", done.display()))?;
                let mut earlier = ParquetReader::new(file)
                    .finish()
                    .with_context(|| format!("reading {}", done.display()))?;
                earlier.align_chunks();
                writer
                    .write_batch(&earlier)
                    .context("copying earlier snapshots")?;
            }
            self.particles = Some(OpenParticleFile { writer, partial });
        }
        df.align_chunks();
        let open = self.particles.as_mut().expect("opened above");
        open.writer
            .write_batch(&df)
            .context("writing a particle snapshot")
    }

    /// Takes a snapshot if one is due at the end of a step of length `dt` (within half a step), or if the clock
    /// was reset.
    fn snapshot_if_due<const D: usize>(
        &mut self,
        sim: &Simulation<D>,
        dt: Real,
    ) -> anyhow::Result<()> {
        let Some(interval) = self.snapshot_interval else {
            return Ok(());
        };
        let t = sim.time() + 0.5 * dt;
        let clock = match self.clock {
            None => Clock {
                origin: sim.time(),
                next: 1,
            },
            Some(c) if t >= c.origin + c.next as Real * interval => Clock {
                origin: c.origin,
                next: ((t - c.origin) / interval).floor() as u64 + 1,
            },
            Some(_) => return Ok(()),
        };
        self.snapshot(sim)?;
        self.clock = Some(clock);
        Ok(())
    }
}

impl Drop for TableWriter {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

impl<const D: usize> Observer<D> for TableWriter {
    fn start(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        anyhow::ensure!(
            !self.closed,
            "the table writer of {} is closed",
            self.dir.display()
        );
        if std::mem::take(&mut self.resumed) {
            return Ok(());
        }
        self.clock = None;
        self.snapshot_if_due(sim, 0.0)
    }

    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        let Some(csv) = self.csv.as_mut() else {
            anyhow::bail!("the table writer of {} is closed", self.dir.display());
        };
        self.steps.push(&self.case, stats);
        let mut row = self.steps.frame(self.steps.len() - 1)?;
        // Unbuffered file: the row reaches the operating system now.
        CsvWriter::new(&mut *csv)
            .include_header(false)
            .n_threads(1)
            .finish(&mut row)
            .context("appending to steps.csv")?;
        self.residuals.push(
            &self.case,
            stats.step,
            "pressure",
            &stats.pressure.history,
            1,
        );
        if let Some(d) = &stats.divergence {
            self.residuals
                .push(&self.case, stats.step, "divergence", &d.history, 1);
        }
        if let Some(cg) = &stats.velocity {
            self.residuals
                .push(&self.case, stats.step, "cg", &cg.history, 0);
        }
        self.snapshot_if_due(sim, stats.dt)
    }

    fn finish(&mut self, _sim: &Simulation<D>) -> anyhow::Result<()> {
        if self.closed {
            return Ok(());
        }
        self.finish_files()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use polars::prelude::CsvReadOptions;

    const SCENE: &str = r#"{"dim":2,"particle_radius":0.02,"end_time":0.01,
        "fluid_blocks":[{"min":[0,0],"max":[0.2,0.2]}],
        "boundaries":[{"tank":{"min":[0,0],"max":[0.4,0.4],"open_top":true}}]}"#;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("porous_sph_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn read_parquet(path: &Path) -> DataFrame {
        ParquetReader::new(File::open(path).unwrap())
            .finish()
            .unwrap()
    }

    fn csv_lines(dir: &Path) -> Vec<String> {
        std::fs::read_to_string(dir.join("steps.csv"))
            .unwrap()
            .lines()
            .map(str::to_string)
            .collect()
    }

    #[test]
    fn writes_steps_residuals_and_snapshots_for_two_cases() {
        let dir = temp_dir("tables");
        let scene = Scene::from_json(SCENE).unwrap();
        let mut tables = TableWriter::create(&dir, Some(1e-3)).unwrap();
        assert_eq!(csv_lines(&dir), vec![STEP_COLUMNS.join(",")]);

        let mut residual_rows = 0;
        let mut steps = 0;
        let mut particles = 0;
        for (case, n) in [("first", 4), ("second", 3)] {
            let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
            particles = sim.fluid().len();
            tables.set_case(case);
            Observer::<2>::start(&mut tables, &sim).unwrap();
            for _ in 0..n {
                let stats = sim.step().unwrap();
                residual_rows += stats.pressure.history.len()
                    + stats.velocity.as_ref().map_or(0, |c| c.history.len());
                tables.observe(&sim, &stats).unwrap();
                steps += 1;
                // Appended while running: header plus one line per step so far.
                assert_eq!(csv_lines(&dir).len(), 1 + steps);
            }
            Observer::<2>::finish(&mut tables, &sim).unwrap();

            // Complete and readable after every finish.
            let lines = csv_lines(&dir);
            assert_eq!(lines[0], STEP_COLUMNS.join(","));
            assert_eq!(lines.len(), 1 + steps);
            assert!(lines.last().unwrap().starts_with(&format!("{case},{n},")));
            let df = read_parquet(&dir.join("steps.parquet"));
            assert_eq!(df.height(), steps);
            let names: Vec<&str> = df
                .get_column_names()
                .into_iter()
                .map(|s| s.as_str())
                .collect();
            assert_eq!(names, STEP_COLUMNS);
            let res = read_parquet(&dir.join("residuals.parquet"));
            assert_eq!(res.height(), residual_rows);
            let names: Vec<&str> = res
                .get_column_names()
                .into_iter()
                .map(|s| s.as_str())
                .collect();
            assert_eq!(names, RESIDUAL_COLUMNS);
            assert!(dir.join("particles.parquet").exists());
            assert!(!dir.join("particles.parquet.partial").exists());
        }
        tables.close().unwrap();
        tables.close().unwrap(); // idempotent

        // CSV read back with Polars: right shape and types.
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(dir.join("steps.csv")))
            .unwrap()
            .finish()
            .unwrap();
        assert_eq!(df.height(), steps);
        assert_eq!(df.width(), STEP_COLUMNS.len());
        let step: Vec<i64> = df
            .column("step")
            .unwrap()
            .i64()
            .unwrap()
            .into_no_null_iter()
            .collect();
        assert_eq!(step, vec![1, 2, 3, 4, 1, 2, 3]);

        // Snapshots: at the start of each case and then every 1 ms of simulated time.
        let p = read_parquet(&dir.join("particles.parquet"));
        let names: Vec<&str> = p
            .get_column_names()
            .into_iter()
            .map(|s| s.as_str())
            .collect();
        assert_eq!(names, PARTICLE_COLUMNS);
        assert_eq!(p.height() % particles, 0);
        let cases = p.column("case").unwrap().str().unwrap();
        let first = cases.iter().filter(|c| *c == Some("first")).count();
        let second = cases.iter().filter(|c| *c == Some("second")).count();
        assert!(
            first >= particles && second >= particles,
            "{first} {second}"
        );
        let z = p.column("z").unwrap().f64().unwrap();
        assert!(z.into_no_null_iter().all(|v| v == 0.0));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn no_snapshots_without_interval_and_report_helpers() {
        let dir = temp_dir("tables_plain");
        let scene = Scene::from_json(SCENE).unwrap();
        let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
        {
            let mut tables = TableWriter::create(&dir, None).unwrap();
            tables.set_case("only");
            Observer::<2>::start(&mut tables, &sim).unwrap();
            for _ in 0..2 {
                let stats = sim.step().unwrap();
                tables.observe(&sim, &stats).unwrap();
            }
            // Dropped without finish or close: Drop writes the files.
        }
        assert_eq!(csv_lines(&dir).len(), 3);
        assert_eq!(read_parquet(&dir.join("steps.parquet")).height(), 2);
        assert!(!dir.join("particles.parquet").exists());

        let mut df = DataFrame::new_infer_height(vec![
            Column::new("check".into(), &["a".to_string(), "b".to_string()]),
            Column::new("passed".into(), &[true, false]),
        ])
        .unwrap();
        write_csv(&mut df, &dir.join("report.csv")).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("report.csv")).unwrap(),
            "check,passed\na,true\nb,false\n"
        );
        write_parquet(&mut df, &dir.join("report.parquet")).unwrap();
        assert_eq!(read_parquet(&dir.join("report.parquet")).height(), 2);
        std::fs::remove_dir_all(&dir).ok();
    }
}
