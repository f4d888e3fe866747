//! The study harness: the contract every validation study follows (DESIGN.md, "The study contract").
//!
//! A study binary calls [`Study::start`] with its name and gets its effective configuration (defaults, or the quick
//! CI defaults with `--quick`, overridden field by field by `--config`), a [`Recorder`] and a [`TableWriter`] in
//! the output directory. It runs its cases, records each comparison with [`Study::check`], and ends with
//! [`Study::finish`], which writes `report.csv`, prints the checks and exits 0 if and only if every check passed.
//!
//! **Sweeps** (studies made of many independent runs, such as `tradeoff_study`) go through [`Study::sweep`]:
//! `--list-cases` prints the cases, `--case K` runs case `K` alone and writes its rows to `cases/<name>.csv` in
//! the output directory, and `--merge DIR...` joins the `cases/*.csv` of earlier runs into the study's report
//! without simulating, so a sweep spreads over a cluster with any scheduler (a Slurm job array, GNU parallel).
//! Without these flags a sweep runs every case and writes the same per-case files as it goes.
//!
//! Exit codes: 0 all checks passed, 1 a check failed, 2 bad arguments or configuration, 3 a simulation became
//! unstable (its outputs are flushed and the failure is in the report), 130 stopped by SIGINT, SIGTERM or SIGHUP
//! (the running case ends after its current step; tables, recording and the report of the checks made so far are
//! written).

use crate::interrupt::{StopRequest, EXIT_INTERRUPTED};
use crate::math::Real;
use crate::output::{read_csv, write_csv, Recorder, RrdTarget, TableWriter};
use crate::run::{run, Observer, RunError};
use crate::scene::Scene;
use crate::solver::Simulation;
use anyhow::Context;
use clap::Parser;
use polars::prelude::{Column, DataFrame, DataType};
use serde::{de::DeserializeOwned, Serialize};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// Checks the config field `dim` (2 or 3).
pub fn require_dim(dim: usize) -> Result<(), String> {
    if dim == 2 || dim == 3 {
        Ok(())
    } else {
        Err(format!("config field `dim` must be 2 or 3 (got {dim})"))
    }
}

/// Checks that every `(name, value)` is a finite number > 0, naming the first config field that is not.
pub fn require_positive(fields: &[(&str, Real)]) -> Result<(), String> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        Some((name, v)) => Err(format!(
            "config field `{name}` must be a finite number > 0 (got {v})"
        )),
        None => Ok(()),
    }
}

/// Checks that every `(name, value)` is a finite number ≥ 0, naming the first config field that is not.
pub fn require_non_negative(fields: &[(&str, Real)]) -> Result<(), String> {
    match fields.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((name, v)) => Err(format!(
            "config field `{name}` must be a finite number >= 0 (got {v})"
        )),
        None => Ok(()),
    }
}

/// Checks that every `(name, value)` is a porosity-like fraction in `(0, 1)`, naming the first config field that is
/// not.
pub fn require_fraction(fields: &[(&str, Real)]) -> Result<(), String> {
    match fields
        .iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0 && *v < 1.0))
    {
        Some((name, v)) => Err(format!("config field `{name}` must be in (0, 1) (got {v})")),
        None => Ok(()),
    }
}

/// Checks a `parts` list: every entry one of `known`, none twice, at least one.
pub fn require_parts(parts: &[String], known: &[&str]) -> Result<(), String> {
    if parts.is_empty() {
        return Err(format!(
            "config field `parts` needs at least one of {known:?}"
        ));
    }
    for (k, p) in parts.iter().enumerate() {
        if !known.contains(&p.as_str()) {
            return Err(format!(
                "config field `parts[{k}]` is `{p}`; allowed: {known:?}"
            ));
        }
        if parts[..k].contains(p) {
            return Err(format!("config field `parts` names `{p}` twice"));
        }
    }
    Ok(())
}

/// Command-line flags shared by every study.
#[derive(Parser, Debug, Clone)]
pub struct StudyArgs {
    /// CI size: coarse and short.
    #[arg(long)]
    pub quick: bool,
    /// Output directory (default target/studies/<study>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// JSON file (or an inline JSON object) whose fields override the study's defaults.
    #[arg(long)]
    pub config: Option<String>,
    /// Print the full effective configuration as JSON and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Do not write the Rerun recording.
    #[arg(long)]
    pub no_rrd: bool,
    /// Number of rayon threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Sweep studies: print the cases (index and name) and exit.
    #[arg(long)]
    pub list_cases: bool,
    /// Sweep studies: run only case K (its index or name), writing its rows to `<out>/cases/<name>.csv`.
    #[arg(long, value_name = "K", conflicts_with = "merge")]
    pub case: Option<String>,
    /// Sweep studies: join the `cases/*.csv` found in these output directories into the report, without
    /// simulating.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    pub merge: Vec<PathBuf>,
}

/// A study's configuration: full defaults via `Default`, CI defaults via [`StudyConfig::quick`].
pub trait StudyConfig: Serialize + DeserializeOwned + Default {
    /// Whether the study is a sweep ([`Study::sweep`]): only sweeps take `--list-cases`, `--case` and `--merge`.
    const SWEEP: bool = false;
    /// The configuration of `--quick`.
    fn quick() -> Self;
    /// Checks values beyond what serde checks (ranges); the message names the field.
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
}

/// One row of `report.csv`.
#[derive(Clone, Debug)]
pub struct Check {
    /// Case within the study.
    pub case: String,
    /// What is compared.
    pub check: String,
    /// The measured value.
    pub measured: Real,
    /// The value physics predicts (or the limit).
    pub expected: Real,
    /// Allowed deviation (or the limit for one-sided checks).
    pub tolerance: Real,
    /// Unit of `measured`.
    pub unit: String,
    /// Whether it passed.
    pub passed: bool,
}

/// A running study.
pub struct Study {
    name: String,
    /// Parsed flags.
    pub args: StudyArgs,
    /// Output directory.
    pub out_dir: PathBuf,
    /// The recording (`<study>.rrd`), shared by all cases.
    pub recorder: Recorder,
    /// `steps.csv` and friends, shared by all cases.
    pub tables: TableWriter,
    checks: Vec<Check>,
    unstable: bool,
    runs: Vec<RunRecord>,
    /// Scene warnings already printed (each is printed once per study, at the first case that has it).
    warned: std::collections::HashSet<String>,
    /// Set by SIGINT, SIGTERM or SIGHUP: the running case ends after its current step, the study writes what it
    /// has and exits with [`EXIT_INTERRUPTED`].
    stop: StopRequest,
}

/// One row of `runs.csv`: what a case's simulation cost (the study's own timing table).
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// The case.
    pub case: String,
    /// Particle counts per phase at the start.
    pub fluid: usize,
    /// Solid (porous body) particles.
    pub solid: usize,
    /// Boundary samples.
    pub boundary: usize,
    /// Steps taken.
    pub steps: usize,
    /// Simulated seconds.
    pub sim_time: Real,
    /// Wall seconds of the run (the time loop with its observers and outputs, not the set-up).
    pub wall_s: Real,
    /// Whether it ran to its end (or was stopped by an observer) without becoming unstable.
    pub stable: bool,
}

/// Merges `overrides` into `defaults`, rejecting keys the defaults do not have.
pub fn merge_config<C: StudyConfig>(defaults: C, overrides: Option<&str>) -> Result<C, String> {
    let mut value = serde_json::to_value(&defaults).map_err(|e| e.to_string())?;
    if let Some(text) = overrides {
        let text = text.trim();
        let body = if text.starts_with('{') {
            text.to_string()
        } else {
            std::fs::read_to_string(text)
                .map_err(|e| format!("cannot read config file {text}: {e}"))?
        };
        let parsed: serde_json::Value =
            serde_json::from_str(&body).map_err(|e| format!("malformed config JSON: {e}"))?;
        let serde_json::Value::Object(fields) = parsed else {
            return Err("config must be a JSON object of fields to override".into());
        };
        let target = value.as_object_mut().expect("configs serialise to objects");
        for (k, v) in fields {
            if !target.contains_key(&k) {
                let known: Vec<&String> = target.keys().collect();
                return Err(format!(
                    "unknown config field `{k}`; known fields: {known:?}"
                ));
            }
            target.insert(k, v);
        }
    }
    let config: C = serde_json::from_value(value).map_err(|e| format!("invalid config: {e}"))?;
    config.validate()?;
    Ok(config)
}

impl Study {
    /// Parses the flags, sets up threads and outputs, and returns the study with its configuration.
    /// Exits with code 2 on bad arguments or configuration, and with 0 after `--print-config`.
    pub fn start<C: StudyConfig>(name: &str) -> (Study, C) {
        let args = StudyArgs::parse();
        match Self::setup::<C>(name, args) {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{name}: {e:#}");
                std::process::exit(2);
            }
        }
    }

    fn setup<C: StudyConfig>(name: &str, args: StudyArgs) -> anyhow::Result<(Study, C)> {
        if !C::SWEEP {
            let given: Vec<&str> = [
                ("--list-cases", args.list_cases),
                ("--case", args.case.is_some()),
                ("--merge", !args.merge.is_empty()),
            ]
            .into_iter()
            .filter_map(|(flag, given)| given.then_some(flag))
            .collect();
            anyhow::ensure!(
                given.is_empty(),
                "{} only apply to sweep studies (tradeoff_study, stability_study); {name} runs its cases in one \
                 process",
                given.join(", ")
            );
        }
        let defaults = if args.quick { C::quick() } else { C::default() };
        let config = merge_config(defaults, args.config.as_deref()).map_err(anyhow::Error::msg)?;
        if args.print_config {
            println!("{}", serde_json::to_string_pretty(&config)?);
            std::process::exit(0);
        }
        if let Some(n) = args.threads {
            anyhow::ensure!(n >= 1, "--threads must be at least 1");
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .context("setting up threads")?;
        }
        let out_dir = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("target/studies").join(name));
        std::fs::create_dir_all(&out_dir)
            .with_context(|| format!("creating {}", out_dir.display()))?;
        std::fs::write(
            out_dir.join("config.json"),
            serde_json::to_string_pretty(&config)?,
        )?;
        let target = if args.no_rrd {
            RrdTarget::None
        } else {
            RrdTarget::File(out_dir.join(format!("{name}.rrd")))
        };
        let recorder = Recorder::new(name, &target)?;
        let tables = TableWriter::create(&out_dir, None)?;
        let stop = StopRequest::on_signals(name).context("installing the signal handler")?;
        Ok((
            Study {
                name: name.to_string(),
                args,
                out_dir,
                recorder,
                tables,
                checks: Vec::new(),
                unstable: false,
                runs: Vec::new(),
                warned: Default::default(),
                stop,
            },
            config,
        ))
    }

    /// Runs a sweep over `cases` (names, unique) as the flags say (see the module docs): every case, one case
    /// (`--case`: then the process ends here, exit 0, or 3 if the case became unstable), or none (`--merge`).
    /// `run(study, k)` simulates case `k` and returns its rows; each case's rows are written to
    /// `cases/<name>.csv`. Returns all rows, every non-text column as `f64`, in case order. Bad flags (an unknown
    /// case, a merge that misses or repeats a case) end the process with exit code 2 and a message.
    pub fn sweep(
        &mut self,
        cases: &[String],
        mut run: impl FnMut(&mut Study, usize) -> DataFrame,
    ) -> DataFrame {
        if self.args.list_cases {
            for (k, name) in cases.iter().enumerate() {
                println!("{k}\t{name}");
            }
            std::process::exit(0);
        }
        match self.sweep_rows(cases, &mut run) {
            Ok(df) => df,
            Err(e) => {
                eprintln!("{}: {e:#}", self.name);
                std::process::exit(2);
            }
        }
    }

    fn sweep_rows(
        &mut self,
        cases: &[String],
        run: &mut dyn FnMut(&mut Study, usize) -> DataFrame,
    ) -> anyhow::Result<DataFrame> {
        let dir = self.out_dir.join("cases");
        if !self.args.merge.is_empty() {
            return merge_cases(cases, &self.args.merge.clone());
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let selected: Vec<usize> = match self.args.case.clone() {
            Some(k) => vec![cases
                .iter()
                .position(|c| *c == k)
                .or_else(|| k.parse::<usize>().ok().filter(|&i| i < cases.len()))
                .with_context(|| {
                    format!(
                        "--case {k}: no such case; give an index 0..{} or a name (see --list-cases)",
                        cases.len()
                    )
                })?],
            None => (0..cases.len()).collect(),
        };
        let mut frames = Vec::new();
        for &k in &selected {
            let mut df = run(self, k);
            write_csv(&mut df, &dir.join(format!("{}.csv", cases[k])))?;
            frames.push(df);
        }
        if self.args.case.is_some() {
            println!(
                "{}: case {} written to {}; join the cases with --merge",
                self.name,
                cases[selected[0]],
                dir.display()
            );
            let code = if self.unstable || self.runs.iter().any(|r| !r.stable) {
                3
            } else {
                0
            };
            if let Err(e) = self.tables.close().and(self.recorder.close()) {
                eprintln!("{}: closing outputs failed: {e:#}", self.name);
                std::process::exit(1);
            }
            std::process::exit(code);
        }
        concat_as_f64(frames)
    }

    /// Whether `--quick` was given.
    pub fn quick(&self) -> bool {
        self.args.quick
    }

    /// Records a comparison.
    #[allow(clippy::too_many_arguments)]
    pub fn check(
        &mut self,
        case: &str,
        check: &str,
        measured: Real,
        expected: Real,
        tolerance: Real,
        unit: &str,
        passed: bool,
    ) {
        self.checks.push(Check {
            case: case.into(),
            check: check.into(),
            measured,
            expected,
            tolerance,
            unit: unit.into(),
            passed: passed && measured.is_finite(),
        });
    }

    /// Two-sided check `|measured − expected| ≤ tolerance`.
    pub fn check_close(
        &mut self,
        case: &str,
        check: &str,
        measured: Real,
        expected: Real,
        tolerance: Real,
        unit: &str,
    ) {
        let ok = (measured - expected).abs() <= tolerance;
        self.check(case, check, measured, expected, tolerance, unit, ok);
    }

    /// One-sided check `measured ≤ limit` (reported with expected 0 and tolerance = limit).
    pub fn check_at_most(
        &mut self,
        case: &str,
        check: &str,
        measured: Real,
        limit: Real,
        unit: &str,
    ) {
        self.check(case, check, measured, 0.0, limit, unit, measured <= limit);
    }

    /// Records the outcome of a study's analysis step (reading back and evaluating its tables): nothing if it
    /// succeeded, else the error on stderr and a failed check `"<what> analysed"` in case `analysis`.
    pub fn check_analysis(&mut self, what: &str, result: anyhow::Result<()>) {
        if let Err(e) = result {
            eprintln!("{}: analysis failed: {e:#}", self.name);
            self.check(
                "analysis",
                &format!("{what} analysed"),
                0.0,
                1.0,
                0.0,
                "bool",
                false,
            );
        }
    }

    /// Marks the last simulated run as unstable although the solver did not stop it (a study's own criterion,
    /// such as energy growth or escaping particles, ended it), in `runs.csv` and for `--case`'s exit code 3.
    pub fn mark_last_run_unstable(&mut self) {
        if let Some(r) = self.runs.last_mut() {
            r.stable = false;
        }
        self.write_runs();
    }

    /// Records that a case's simulation became unstable (a failed check; the study exits with code 3).
    pub fn record_unstable(&mut self, case: &str, message: &str) {
        eprintln!("{}: case {case}: {message}", self.name);
        self.unstable = true;
        self.check(case, "simulation stable", 0.0, 1.0, 0.0, "bool", false);
    }

    /// Logs an expected and a measured curve side by side under `analysis/<name>_expected` (grey) and
    /// `analysis/<name>_measured` (blue) of the current case; a recording error is reported, not fatal.
    pub fn log_comparison(
        &self,
        name: &str,
        sim_time: Real,
        expected: &[[Real; 2]],
        measured: &[[Real; 2]],
    ) {
        for (suffix, points, color) in [
            ("expected", expected, [40, 40, 40]),
            ("measured", measured, [30, 90, 200]),
        ] {
            let path = format!("analysis/{name}_{suffix}");
            if let Err(e) = self.recorder.log_line(&path, sim_time, points, color) {
                eprintln!("{}: could not record {path}: {e:#}", self.name);
            }
        }
    }

    /// Builds and runs the simulation of `scene` as case `case` to its end time, with the study's tables and
    /// recording and the study's own `observers`. Returns the final state, or `None` after recording why the case
    /// could not run (a scene error or an instability: a failed check, the outputs flushed).
    pub fn simulate<const D: usize>(
        &mut self,
        case: &str,
        scene: &Scene,
        observers: &mut [&mut dyn Observer<D>],
    ) -> Option<Simulation<D>> {
        match self.try_simulate(case, scene, observers) {
            Ok(sim) => Some(sim),
            Err(message) => {
                self.record_unstable(case, &message);
                None
            }
        }
    }

    /// [`simulate`](Self::simulate) for a case that is allowed to fail (a method shown to be unstable): the
    /// reason comes back as the error, and nothing is recorded as a failed check.
    pub fn try_simulate<const D: usize>(
        &mut self,
        case: &str,
        scene: &Scene,
        observers: &mut [&mut dyn Observer<D>],
    ) -> Result<Simulation<D>, String> {
        self.try_simulate_until(case, scene, observers, None)
    }

    /// [`try_simulate`](Self::try_simulate) that also ends when an observer sets `stop` (a study that detects a
    /// steady state, for example); the scene's end time is then the upper limit.
    pub fn try_simulate_until<const D: usize>(
        &mut self,
        case: &str,
        scene: &Scene,
        observers: &mut [&mut dyn Observer<D>],
        stop: Option<&AtomicBool>,
    ) -> Result<Simulation<D>, String> {
        let mut sim =
            Simulation::<D>::from_scene(scene).map_err(|e| format!("scene error: {e}"))?;
        println!(
            "{}: case {case}: {} fluid, {} solid, {} boundary particles",
            self.name,
            sim.fluid().len(),
            sim.solid().len(),
            sim.boundary().len()
        );
        for w in sim.warnings() {
            if self.warned.insert(w.clone()) {
                println!("{}: case {case}: warning: {w}", self.name);
            }
        }
        self.recorder.set_case(case, 1.0 / 30.0);
        self.tables.set_case(case);
        let started = std::time::Instant::now();
        let result = {
            let mut all: Vec<&mut dyn Observer<D>> = Vec::with_capacity(observers.len() + 2);
            for o in observers.iter_mut() {
                all.push(&mut **o);
            }
            all.push(&mut self.tables);
            all.push(&mut self.recorder);
            let mut flags = vec![self.stop.flag()];
            flags.extend(stop);
            run(&mut sim, scene.end_time, &mut all, &flags)
        };
        let wall_s = started.elapsed().as_secs_f64();
        println!(
            "{}: case {case}: {} steps in {wall_s:.1} s wall",
            self.name,
            sim.step_count(),
        );
        self.runs.push(RunRecord {
            case: case.to_string(),
            fluid: sim.fluid().len(),
            solid: sim.solid().len(),
            boundary: sim.boundary().len(),
            steps: sim.step_count() as usize,
            sim_time: sim.time(),
            wall_s,
            stable: result.is_ok(),
        });
        self.write_runs();
        self.exit_if_interrupted();
        match result {
            Ok(_) => Ok(sim),
            Err(RunError::Unstable(e)) => Err(e.to_string()),
            Err(e) => Err(format!("output failed: {e}")),
        }
    }

    /// Writes a study-specific table `name` (CSV) into the output directory; a failure is reported, not fatal.
    pub fn write_table(&self, name: &str, columns: Vec<Column>) {
        let result = DataFrame::new_infer_height(columns)
            .map_err(anyhow::Error::from)
            .and_then(|mut df| write_csv(&mut df, &self.out_dir.join(name)));
        if let Err(e) = result {
            eprintln!("{}: cannot write {name}: {e:#}", self.name);
        }
    }

    /// Rewrites `runs.csv` (`case,fluid_particles,solid_particles,boundary_particles,steps,sim_time,wall_s,
    /// stable`), one row per simulated case so far; a failure is reported, not fatal.
    fn write_runs(&self) {
        let r = &self.runs;
        let col = |name: &str, f: &dyn Fn(&RunRecord) -> u64| {
            Column::new(name.into(), r.iter().map(f).collect::<Vec<_>>())
        };
        self.write_table(
            "runs.csv",
            vec![
                Column::new(
                    "case".into(),
                    r.iter().map(|x| x.case.clone()).collect::<Vec<_>>(),
                ),
                col("fluid_particles", &|x| x.fluid as u64),
                col("solid_particles", &|x| x.solid as u64),
                col("boundary_particles", &|x| x.boundary as u64),
                col("steps", &|x| x.steps as u64),
                Column::new(
                    "sim_time".into(),
                    r.iter().map(|x| x.sim_time).collect::<Vec<_>>(),
                ),
                Column::new(
                    "wall_s".into(),
                    r.iter().map(|x| x.wall_s).collect::<Vec<_>>(),
                ),
                Column::new(
                    "stable".into(),
                    r.iter().map(|x| x.stable).collect::<Vec<_>>(),
                ),
            ],
        );
    }

    /// Simulated cases so far and what they cost.
    pub fn runs(&self) -> &[RunRecord] {
        &self.runs
    }

    /// Checks recorded so far.
    pub fn checks(&self) -> &[Check] {
        &self.checks
    }

    /// The study's stop request (set by SIGINT, SIGTERM or SIGHUP), for loops that step a simulation themselves.
    pub fn stop_request(&self) -> &StopRequest {
        &self.stop
    }

    /// If a stop was requested: writes `report.csv` with the checks so far, closes the outputs and exits with
    /// [`EXIT_INTERRUPTED`]. Called after every case; loops that step a simulation themselves call it when they
    /// see [`stop_request`](Self::stop_request) set.
    pub fn exit_if_interrupted(&mut self) {
        if !self.stop.is_requested() {
            return;
        }
        eprintln!(
            "{}: stopped on request after {} case(s); the report holds the {} check(s) made so far",
            self.name,
            self.runs.len(),
            self.checks.len()
        );
        if let Err(e) = self.write_report() {
            eprintln!("{}: writing outputs failed: {e:#}", self.name);
        }
        std::process::exit(i32::from(EXIT_INTERRUPTED));
    }

    /// Writes `report.csv`, prints the checks, closes the outputs and exits (0 iff every check passed).
    pub fn finish(mut self) -> ! {
        self.exit_if_interrupted();
        let code = match self.write_report() {
            Ok(all_passed) => {
                if self.unstable {
                    3
                } else if all_passed {
                    0
                } else {
                    1
                }
            }
            Err(e) => {
                eprintln!("{}: writing outputs failed: {e:#}", self.name);
                1
            }
        };
        drop(self);
        std::process::exit(code);
    }

    fn write_report(&mut self) -> anyhow::Result<bool> {
        self.tables.close()?;
        self.recorder.close()?;
        let c = &self.checks;
        let mut df = DataFrame::new_infer_height(vec![
            Column::new("study".into(), vec![self.name.clone(); c.len()]),
            Column::new(
                "case".into(),
                c.iter().map(|x| x.case.clone()).collect::<Vec<_>>(),
            ),
            Column::new(
                "check".into(),
                c.iter().map(|x| x.check.clone()).collect::<Vec<_>>(),
            ),
            Column::new(
                "measured".into(),
                c.iter().map(|x| x.measured).collect::<Vec<_>>(),
            ),
            Column::new(
                "expected".into(),
                c.iter().map(|x| x.expected).collect::<Vec<_>>(),
            ),
            Column::new(
                "tolerance".into(),
                c.iter().map(|x| x.tolerance).collect::<Vec<_>>(),
            ),
            Column::new(
                "unit".into(),
                c.iter().map(|x| x.unit.clone()).collect::<Vec<_>>(),
            ),
            Column::new(
                "passed".into(),
                c.iter().map(|x| x.passed).collect::<Vec<_>>(),
            ),
        ])?;
        write_csv(&mut df, &self.out_dir.join("report.csv"))?;
        println!(
            "\n{} — {} checks, written to {}",
            self.name,
            c.len(),
            self.out_dir.display()
        );
        println!(
            "{:<14} {:<46} {:>13} {:>13} {:>11} {:<8} result",
            "case", "check", "measured", "expected", "tolerance", "unit"
        );
        for x in c {
            println!(
                "{:<14} {:<46} {:>13.5e} {:>13.5e} {:>11.3e} {:<8} {}",
                x.case,
                x.check,
                x.measured,
                x.expected,
                x.tolerance,
                x.unit,
                if x.passed { "pass" } else { "FAIL" }
            );
        }
        let all = c.iter().all(|x| x.passed) && !c.is_empty();
        println!(
            "{}: {}",
            self.name,
            if all {
                "all checks passed"
            } else {
                "SOME CHECKS FAILED"
            }
        );
        Ok(all)
    }
}

/// Reads the per-case CSVs of a sweep from `dirs` (each an output directory holding `cases/`, or a `cases/`
/// folder itself) and returns them in case order; every case must appear exactly once.
pub fn merge_cases(cases: &[String], dirs: &[PathBuf]) -> anyhow::Result<DataFrame> {
    let mut found: Vec<Option<PathBuf>> = vec![None; cases.len()];
    for dir in dirs {
        let folder = if dir.join("cases").is_dir() {
            dir.join("cases")
        } else {
            dir.clone()
        };
        let entries = std::fs::read_dir(&folder)
            .with_context(|| format!("--merge: cannot read {}", folder.display()))?;
        for entry in entries {
            let path = entry?.path();
            let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else {
                continue;
            };
            if path.extension().is_none_or(|e| e != "csv") {
                continue;
            }
            let k = cases.iter().position(|c| c == stem).with_context(|| {
                format!("--merge: {} is not a case of this sweep", path.display())
            })?;
            if let Some(first) = &found[k] {
                anyhow::bail!(
                    "--merge: case {stem} found twice ({} and {})",
                    first.display(),
                    path.display()
                );
            }
            found[k] = Some(path);
        }
    }
    let missing: Vec<&str> = cases
        .iter()
        .zip(&found)
        .filter(|(_, f)| f.is_none())
        .map(|(c, _)| c.as_str())
        .collect();
    anyhow::ensure!(
        missing.is_empty(),
        "--merge: {} of {} cases missing: {missing:?} (run them with --case)",
        missing.len(),
        cases.len()
    );
    let frames = found
        .into_iter()
        .flatten()
        .map(|path| read_csv(&path).context("--merge"))
        .collect::<anyhow::Result<Vec<_>>>()?;
    concat_as_f64(frames)
}

/// Stacks frames of the same columns, casting every column that is not text to `f64` first (a CSV read back
/// infers integers where the writer had whole floats).
fn concat_as_f64(frames: Vec<DataFrame>) -> anyhow::Result<DataFrame> {
    let mut all: Option<DataFrame> = None;
    for df in frames {
        let columns = df
            .columns()
            .iter()
            .map(|c| match c.dtype() {
                DataType::String => Ok(c.clone()),
                _ => c.cast(&DataType::Float64),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let df = DataFrame::new_infer_height(columns)?;
        match &mut all {
            None => all = Some(df),
            Some(a) => {
                a.vstack_mut(&df)
                    .context("the cases' rows have different columns")?;
            }
        }
    }
    all.context("the sweep has no cases")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Cfg {
        dim: usize,
        particle_radius: f64,
    }
    impl Default for Cfg {
        fn default() -> Self {
            Cfg {
                dim: 2,
                particle_radius: 0.01,
            }
        }
    }
    impl StudyConfig for Cfg {
        fn quick() -> Self {
            Cfg {
                dim: 2,
                particle_radius: 0.02,
            }
        }
        fn validate(&self) -> Result<(), String> {
            (self.particle_radius > 0.0)
                .then_some(())
                .ok_or("particle_radius must be > 0".into())
        }
    }

    #[test]
    fn config_overrides_merge_and_unknown_fields_are_rejected() {
        assert_eq!(merge_config(Cfg::quick(), None).unwrap(), Cfg::quick());
        let c = merge_config(Cfg::default(), Some(r#"{"dim": 3}"#)).unwrap();
        assert_eq!(
            c,
            Cfg {
                dim: 3,
                particle_radius: 0.01
            }
        );
        let e = merge_config(Cfg::default(), Some(r#"{"dimm": 3}"#)).unwrap_err();
        assert!(e.contains("dimm"), "{e}");
        let e = merge_config(Cfg::default(), Some(r#"{"dim": "three"}"#)).unwrap_err();
        assert!(e.contains("invalid"), "{e}");
        let e = merge_config(Cfg::default(), Some(r#"{"particle_radius": -1}"#)).unwrap_err();
        assert!(e.contains("particle_radius"), "{e}");
        assert!(merge_config(Cfg::default(), Some("{not json")).is_err());
    }

    #[test]
    fn merge_joins_cases_in_order_and_names_missing_repeated_and_foreign_ones() {
        let root = std::env::temp_dir().join(format!("porous_sph_merge_{}", std::process::id()));
        let (a, b) = (root.join("a"), root.join("b/cases"));
        std::fs::create_dir_all(a.join("cases")).unwrap();
        std::fs::create_dir_all(&b).unwrap();
        let frame = |name: &str, x: i64| {
            DataFrame::new_infer_height(vec![
                Column::new("case".into(), [name]),
                Column::new("x".into(), [x]),
            ])
            .unwrap()
        };
        write_csv(&mut frame("one", 1), &a.join("cases/one.csv")).unwrap();
        write_csv(&mut frame("two", 2), &b.join("two.csv")).unwrap();
        let cases = ["two".to_string(), "one".to_string()];
        let df = merge_cases(&cases, &[a.clone(), root.join("b")]).unwrap();
        let x: Vec<f64> = df
            .column("x")
            .unwrap()
            .f64()
            .unwrap()
            .into_no_null_iter()
            .collect();
        assert_eq!(x, [2.0, 1.0], "case order, integers read back as f64");
        let three = ["one".to_string(), "two".to_string(), "three".to_string()];
        let e = merge_cases(&three, &[a.clone(), b.clone()]).unwrap_err();
        assert!(format!("{e:#}").contains("three"), "{e:#}");
        let e = merge_cases(&cases, &[a.clone(), b.clone(), b.clone()]).unwrap_err();
        assert!(format!("{e:#}").contains("twice"), "{e:#}");
        let e = merge_cases(&cases[..1], &[a.clone(), b.clone()]).unwrap_err();
        assert!(format!("{e:#}").contains("not a case"), "{e:#}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
