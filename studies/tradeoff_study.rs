//! `tradeoff_study`: run time against error for three problems, over particle radius, time step
//! and solver tolerances.
//!
//! Problems, each an existing validation study run as a program with its own error measure (the study contract is
//! the interface: the error is a `measured` value of the child's `report.csv`, the cost the child's `runs.csv`):
//! - `water_column`: `water_column_study`, the resting column only; error = per-particle hydrostatic pressure RMS
//!   / (ρ g L);
//! - `darcy_column`: `seepage_study`, one draining column at μ_por = 10 Pa·s; error = |u / u_∞ − 1|;
//! - `dam`: `dam_study`, one run at its `porous_viscosity` to steady state; error = RMS distance of the phreatic
//!   line from Casagrande's over the core / dam height.
//!
//! Cases (one at a time around a base): every radius of `radii` at the base settings, then every time step, pressure
//! tolerance and CG tolerance at the base radius; the base is the first entry of each list. The time step is the
//! child's `max_dt` (CFL-adaptive below it) or its fixed `dt` (the Darcy column). A case's wall time is the sum of
//! the child's simulation wall times (`runs.csv`), its particles the child's particle count; all runs use the same
//! thread count (`--threads`, passed on).
//!
//! Writes `tradeoff.csv` (`case,particle_radius,dt,pressure_tolerance,cg_tolerance,particles,steps,wall_s,error`,
//! then `run,stable,pareto`: `case` is the problem, `run` the sweep case) and `convergence.csv`
//! (`case,order,r_coarse,r_fine,error_coarse,error_fine`: the least-squares slope of log error against log r over the
//! radius sweep). Prints the Pareto front of each problem and the run with the best error per second (the smallest
//! error × wall time on the front). The recording shows, per problem, log10 error against log10 wall seconds: all
//! runs as points and the front as a line. Checks: every run at a problem's base settings (the radius sweep) ends
//! without instability (the runs that vary Δt or a tolerance are reported, and left off the front if they fail),
//! and the dam's error falls as the radius halves (observed order > 0). The water column's order is reported, not
//! checked (its per-particle scatter on the square lattice does not follow the radius), and so is the Darcy column's: its error is at the
//! 0.1–2 % level at every radius (the drag coefficient is computed for the resolution), with no trend to fit.
//!
//! The child programs are the sibling binaries of this one (`cargo build --release --bins` builds them all;
//! `cargo test --release` does too). `--list-cases`, `--case K` and `--merge DIR...` spread the sweep over a cluster.

use polars::prelude::{Column, DataFrame};
use porous_sph::math::Real;
use porous_sph::output::{f64_column, read_csv, text_column};
use porous_sph::study::{Study, StudyConfig};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

const STUDY: &str = "tradeoff_study";

/// The settings swept for one problem. The first entry of each list is the base value.
#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
struct Sweep {
    /// Particle radii in metres (coarse to fine, each half the last for a clean order).
    radii: Vec<Real>,
    /// Time steps in seconds (the child's `max_dt`, or its fixed `dt`).
    time_steps: Vec<Real>,
    /// Pressure solver tolerances (average relative density error).
    pressure_tolerances: Vec<Real>,
    /// CG tolerances of the implicit velocity solve (relative residual).
    cg_tolerances: Vec<Real>,
    /// Further fields of the child study's configuration (a JSON object), e.g. shorter runs.
    overrides: Map<String, Value>,
}

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// The resting water column (`water_column_study`).
    water_column: Sweep,
    /// The draining Darcy column (`seepage_study`).
    darcy_column: Sweep,
    /// The earth dam (`dam_study`).
    dam: Sweep,
}

fn object(v: Value) -> Map<String, Value> {
    match v {
        Value::Object(m) => m,
        _ => Map::new(),
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            water_column: Sweep {
                radii: vec![0.02, 0.01, 0.005],
                time_steps: vec![0.002, 0.001],
                pressure_tolerances: vec![1e-6, 1e-5, 1e-4],
                cg_tolerances: vec![1e-4, 1e-6],
                overrides: object(json!({"settle_time": 8.0})),
            },
            darcy_column: Sweep {
                radii: vec![0.01, 0.005, 0.0025, 0.00125],
                time_steps: vec![0.001, 0.0005, 0.002],
                pressure_tolerances: vec![1e-5, 1e-4, 1e-6],
                cg_tolerances: vec![1e-4, 1e-6],
                overrides: Map::new(),
            },
            dam: Sweep {
                radii: vec![0.04, 0.02, 0.01],
                time_steps: vec![0.002, 0.001],
                pressure_tolerances: vec![5e-4, 1e-4],
                cg_tolerances: vec![1e-4, 1e-6],
                overrides: Map::new(),
            },
        }
    }
}

impl StudyConfig for Config {
    const SWEEP: bool = true;

    /// Short, coarse runs (about three minutes in all on two cores).
    fn quick() -> Self {
        Self {
            water_column: Sweep {
                radii: vec![0.02, 0.01, 0.005],
                time_steps: vec![0.002, 0.001],
                pressure_tolerances: vec![1e-5, 1e-4, 1e-6],
                cg_tolerances: vec![1e-4, 1e-6],
                overrides: object(json!({"settle_time": 2.0})),
            },
            darcy_column: Sweep {
                radii: vec![0.01, 0.005, 0.0025],
                time_steps: vec![0.001, 0.002, 0.0005],
                pressure_tolerances: vec![1e-5, 1e-4, 1e-6],
                cg_tolerances: vec![1e-4, 1e-6],
                overrides: Map::new(),
            },
            dam: Sweep {
                radii: vec![0.04, 0.02],
                time_steps: vec![0.002, 0.001],
                pressure_tolerances: vec![5e-4],
                cg_tolerances: vec![1e-4],
                overrides: Map::new(),
            },
        }
    }

    fn validate(&self) -> Result<(), String> {
        for (name, s) in self.problems() {
            for (field, list) in [
                ("radii", &s.radii),
                ("time_steps", &s.time_steps),
                ("pressure_tolerances", &s.pressure_tolerances),
                ("cg_tolerances", &s.cg_tolerances),
            ] {
                if list.is_empty() {
                    return Err(format!(
                        "config field `{name}.{field}` needs at least one value"
                    ));
                }
                if let Some(v) = list.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                    return Err(format!(
                        "config field `{name}.{field}` must hold numbers > 0 (got {v})"
                    ));
                }
            }
        }
        Ok(())
    }
}

impl Config {
    fn problems(&self) -> [(&'static str, &Sweep); 3] {
        [
            ("water_column", &self.water_column),
            ("darcy_column", &self.darcy_column),
            ("dam", &self.dam),
        ]
    }
}

/// How one problem maps onto its study program.
struct Problem {
    name: &'static str,
    study: &'static str,
    /// Config keys of the child for the time step (all of them are set) and the pressure tolerance.
    dt_keys: &'static [&'static str],
    pressure_key: &'static str,
    /// Fixed overrides that make the child run the one measurement.
    fixed: fn(dt: Real) -> Value,
    /// The `check` of the child's report whose first `measured` value gives the error, and how.
    check: &'static str,
    error: fn(Real) -> Real,
}

const PROBLEMS: [Problem; 3] = [
    Problem {
        name: "water_column",
        study: "water_column_study",
        dt_keys: &["max_dt"],
        pressure_key: "rest_pressure_tolerance",
        fixed: |_| json!({"parts": ["hydrostatic"]}),
        check: "pressure RMS error / (rho g L)",
        error: |m| m,
    },
    Problem {
        name: "darcy_column",
        study: "seepage_study",
        dt_keys: &["dt"],
        pressure_key: "pressure_tolerance",
        fixed: |dt| json!({"parts": ["darcy"], "drag_viscosities": [10.0], "time_steps": [dt]}),
        check: "interstitial speed / u_inf",
        error: |m| (m - 1.0).abs(),
    },
    Problem {
        name: "dam",
        study: "dam_study",
        dt_keys: &["max_dt"],
        pressure_key: "pressure_tolerance",
        fixed: |_| json!({"second_porous_viscosity": null}),
        check: "phreatic line RMS distance over the core / dam_height",
        error: |m| m,
    },
];

/// One run of the sweep.
#[derive(Clone, Debug)]
struct Case {
    problem: usize,
    radius: Real,
    dt: Real,
    pressure_tolerance: Real,
    cg_tolerance: Real,
}

impl Case {
    fn name(&self) -> String {
        format!(
            "{}-r{}-dt{}-p{:e}-cg{:e}",
            PROBLEMS[self.problem].name,
            self.radius,
            self.dt,
            self.pressure_tolerance,
            self.cg_tolerance
        )
    }
}

/// The cases, one setting at a time around each problem's base, without repeats.
fn cases(c: &Config) -> Vec<Case> {
    let mut out: Vec<Case> = Vec::new();
    for (p, (_, s)) in c.problems().iter().enumerate() {
        let base = Case {
            problem: p,
            radius: s.radii[0],
            dt: s.time_steps[0],
            pressure_tolerance: s.pressure_tolerances[0],
            cg_tolerance: s.cg_tolerances[0],
        };
        let mut add = |case: Case| {
            if !out.iter().any(|o| o.name() == case.name()) {
                out.push(case);
            }
        };
        for &radius in &s.radii {
            add(Case {
                radius,
                ..base.clone()
            });
        }
        for &dt in &s.time_steps {
            add(Case { dt, ..base.clone() });
        }
        for &pressure_tolerance in &s.pressure_tolerances {
            add(Case {
                pressure_tolerance,
                ..base.clone()
            });
        }
        for &cg_tolerance in &s.cg_tolerances {
            add(Case {
                cg_tolerance,
                ..base.clone()
            });
        }
    }
    out
}

/// What a finished child run gave.
struct Outcome {
    particles: Real,
    steps: Real,
    wall_s: Real,
    error: Real,
    stable: bool,
}

/// Path of a sibling study program.
fn program(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe.with_file_name(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    anyhow::ensure!(
        path.is_file(),
        "{} not found: tradeoff_study runs the studies as programs, build them first with \
         `cargo build --release --bins`",
        path.display()
    );
    Ok(path)
}

/// Runs the child study of `case` into `dir` and reads its report and timing table.
fn run_child(study: &Study, c: &Config, case: &Case, dir: &Path) -> anyhow::Result<Outcome> {
    let p = &PROBLEMS[case.problem];
    let sweep = c.problems()[case.problem].1;
    let mut config = sweep.overrides.clone();
    config.extend(object((p.fixed)(case.dt)));
    config.insert("particle_radius".into(), json!(case.radius));
    for key in p.dt_keys {
        config.insert((*key).into(), json!(case.dt));
    }
    config.insert(p.pressure_key.into(), json!(case.pressure_tolerance));
    config.insert("cg_tolerance".into(), json!(case.cg_tolerance));
    let mut cmd = std::process::Command::new(program(p.study)?);
    cmd.arg("--out")
        .arg(dir)
        .arg("--no-rrd")
        .arg("--config")
        .arg(Value::Object(config).to_string());
    if study.quick() {
        cmd.arg("--quick");
    }
    if let Some(n) = study.args.threads {
        cmd.arg("--threads").arg(n.to_string());
    }
    let output = cmd.output()?;
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("stdout.txt"), &output.stdout)?;
    std::fs::write(dir.join("stderr.txt"), &output.stderr)?;
    let code = output.status.code().unwrap_or(-1);
    if code == 3 {
        let stdout = String::from_utf8_lossy(&output.stdout);
        if let Some(line) = stdout.lines().find(|l| l.contains("unstable")) {
            println!("{STUDY}: {line}");
        }
    }
    anyhow::ensure!(
        code == 0 || code == 1 || code == 3,
        "{} exited with code {code}: {}",
        p.study,
        String::from_utf8_lossy(&output.stderr).trim()
    );
    let runs = read_csv(&dir.join("runs.csv"))?;
    let report = read_csv(&dir.join("report.csv"))?;
    let measured = f64_column(&report, "measured")?;
    let error = text_column(&report, "check")?
        .iter()
        .position(|name| name == p.check)
        .map_or(Real::NAN, |k| (p.error)(measured[k]));
    let sum = |name: &str| -> anyhow::Result<Real> { Ok(f64_column(&runs, name)?.iter().sum()) };
    let first_run_particles = f64_column(&runs, "fluid_particles")?[0]
        + f64_column(&runs, "solid_particles")?[0]
        + f64_column(&runs, "boundary_particles")?[0];
    Ok(Outcome {
        particles: first_run_particles,
        steps: sum("steps")?,
        wall_s: sum("wall_s")?,
        error,
        stable: code != 3 && f64_column(&runs, "stable")?.iter().all(|&s| s > 0.5),
    })
}

fn case_frame(case: &Case, name: &str, o: &Outcome) -> DataFrame {
    let v = |x: Real| [x];
    DataFrame::new_infer_height(vec![
        Column::new("case".into(), [PROBLEMS[case.problem].name]),
        Column::new("particle_radius".into(), v(case.radius)),
        Column::new("dt".into(), v(case.dt)),
        Column::new("pressure_tolerance".into(), v(case.pressure_tolerance)),
        Column::new("cg_tolerance".into(), v(case.cg_tolerance)),
        Column::new("particles".into(), v(o.particles)),
        Column::new("steps".into(), v(o.steps)),
        Column::new("wall_s".into(), v(o.wall_s)),
        Column::new("error".into(), v(o.error)),
        Column::new("run".into(), [name]),
        Column::new("stable".into(), v(o.stable as u8 as Real)),
    ])
    .expect("columns of one row")
}

/// One row of the merged table.
#[derive(Clone, Debug)]
struct Row {
    problem: String,
    run: String,
    radius: Real,
    dt: Real,
    pressure_tolerance: Real,
    cg_tolerance: Real,
    wall_s: Real,
    error: Real,
    stable: bool,
}

fn rows(df: &DataFrame) -> anyhow::Result<Vec<Row>> {
    let (problem, run) = (text_column(df, "case")?, text_column(df, "run")?);
    let [r, dt, pt, ct, wall, err, stable] = [
        "particle_radius",
        "dt",
        "pressure_tolerance",
        "cg_tolerance",
        "wall_s",
        "error",
        "stable",
    ]
    .map(|n| f64_column(df, n));
    let (r, dt, pt, ct, wall, err, stable) = (r?, dt?, pt?, ct?, wall?, err?, stable?);
    Ok((0..df.height())
        .map(|k| Row {
            problem: problem[k].clone(),
            run: run[k].clone(),
            radius: r[k],
            dt: dt[k],
            pressure_tolerance: pt[k],
            cg_tolerance: ct[k],
            wall_s: wall[k],
            error: err[k],
            stable: stable[k] > 0.5,
        })
        .collect())
}

/// Whether row `k` is on the Pareto front of its problem: no other finished run of the problem is at least as fast
/// and at least as accurate, and better in one of the two.
fn pareto(rows: &[Row]) -> Vec<bool> {
    let ok = |r: &Row| r.stable && r.error.is_finite() && r.wall_s.is_finite();
    rows.iter()
        .map(|a| {
            ok(a)
                && !rows.iter().any(|b| {
                    ok(b)
                        && b.problem == a.problem
                        && b.wall_s <= a.wall_s
                        && b.error <= a.error
                        && (b.wall_s < a.wall_s || b.error < a.error)
                })
        })
        .collect()
}

/// Least-squares slope of `log error` against `log r` over `points` `(r, error)`.
fn order(points: &[(Real, Real)]) -> Real {
    let n = points.len() as Real;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), (r, e)| {
        (a + r.ln() / n, b + e.ln() / n)
    });
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (r, e)| {
        let dx = r.ln() - mx;
        (a + dx * (e.ln() - my), b + dx * dx)
    });
    sxy / sxx
}

fn analyse(study: &mut Study, c: &Config, df: DataFrame) -> anyhow::Result<()> {
    let rows = rows(&df)?;
    let front = pareto(&rows);
    let mut table = df;
    table.with_column(Column::new("pareto".into(), front.clone()))?;
    let cols: Vec<Column> = table.columns().to_vec();
    study.write_table("tradeoff.csv", cols);
    for r in rows.iter().filter(|r| !r.stable) {
        println!(
            "{STUDY}: {} did not run to its end (see runs/{}/stdout.txt); it is left off the front",
            r.run, r.run
        );
    }
    let mut conv = Vec::new();
    for (name, sweep) in c.problems() {
        let base = |r: &Row| {
            r.problem == name
                && r.dt == sweep.time_steps[0]
                && r.pressure_tolerance == sweep.pressure_tolerances[0]
                && r.cg_tolerance == sweep.cg_tolerances[0]
        };
        let base_runs: Vec<&Row> = rows.iter().filter(|r| base(r)).collect();
        let stable = base_runs.iter().filter(|r| r.stable).count();
        study.check(
            name,
            "runs at the base settings that ended without instability",
            stable as Real,
            base_runs.len() as Real,
            0.0,
            "runs",
            stable == base_runs.len(),
        );
        let mut points: Vec<(Real, Real)> = rows
            .iter()
            .filter(|r| base(r) && r.error.is_finite() && r.error > 0.0)
            .map(|r| (r.radius, r.error))
            .collect();
        points.sort_by(|a, b| b.0.total_cmp(&a.0));
        let q = if points.len() >= 2 {
            order(&points)
        } else {
            Real::NAN
        };
        println!(
            "{STUDY}: {name}: observed order in space {q:.2} over r = {:?}",
            points.iter().map(|p| p.0).collect::<Vec<_>>()
        );
        if name == "dam" && sweep.radii.len() >= 2 {
            study.check(
                name,
                "error falls as the radius shrinks (observed order > 0)",
                q,
                0.0,
                0.0,
                "1",
                q > 0.0,
            );
        }
        if let (Some(first), Some(last)) = (points.first(), points.last()) {
            conv.push((name.to_string(), q, first.0, last.0, first.1, last.1));
        }
        // The front, fastest first, and the best error per second on it.
        let mut on_front: Vec<&Row> = rows
            .iter()
            .zip(&front)
            .filter(|(r, &f)| f && r.problem == name)
            .map(|(r, _)| r)
            .collect();
        on_front.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
        println!("{STUDY}: {name}: Pareto front (wall s, error):");
        for r in &on_front {
            println!("    {:>9.2} s  {:.4e}  {}", r.wall_s, r.error, r.run);
        }
        if let Some(best) = on_front
            .iter()
            .min_by(|a, b| (a.error * a.wall_s).total_cmp(&(b.error * b.wall_s)))
        {
            println!(
                "{STUDY}: {name}: best error per second: {} (error {:.3e} in {:.1} s)",
                best.run, best.error, best.wall_s
            );
        }
        let log = |r: &Row| [r.wall_s.log10(), r.error.log10()];
        let all: Vec<[Real; 2]> = rows
            .iter()
            .filter(|r| r.problem == name && r.error > 0.0 && r.stable)
            .map(log)
            .collect();
        let line: Vec<[Real; 2]> = on_front.iter().map(|r| log(r)).collect();
        let _ =
            study
                .recorder
                .log_points(&format!("analysis/{name}_runs"), 0.0, &all, [30, 90, 200]);
        let _ =
            study
                .recorder
                .log_line(&format!("analysis/{name}_pareto"), 0.0, &line, [40, 40, 40]);
    }
    study.write_table(
        "convergence.csv",
        vec![
            Column::new(
                "case".into(),
                conv.iter().map(|c| c.0.clone()).collect::<Vec<_>>(),
            ),
            Column::new("order".into(), conv.iter().map(|c| c.1).collect::<Vec<_>>()),
            Column::new(
                "r_coarse".into(),
                conv.iter().map(|c| c.2).collect::<Vec<_>>(),
            ),
            Column::new(
                "r_fine".into(),
                conv.iter().map(|c| c.3).collect::<Vec<_>>(),
            ),
            Column::new(
                "error_coarse".into(),
                conv.iter().map(|c| c.4).collect::<Vec<_>>(),
            ),
            Column::new(
                "error_fine".into(),
                conv.iter().map(|c| c.5).collect::<Vec<_>>(),
            ),
        ],
    );
    Ok(())
}

fn main() {
    let (mut study, config) = Study::start::<Config>(STUDY);
    let cases = cases(&config);
    let names: Vec<String> = cases.iter().map(Case::name).collect();
    let runs_dir = study.out_dir.join("runs");
    let df = study.sweep(&names, |study, k| {
        let case = &cases[k];
        let dir = runs_dir.join(&names[k]);
        println!("{STUDY}: case {} ...", names[k]);
        let outcome = run_child(study, &config, case, &dir).unwrap_or_else(|e| {
            eprintln!("{STUDY}: case {}: {e:#}", names[k]);
            Outcome {
                particles: Real::NAN,
                steps: Real::NAN,
                wall_s: Real::NAN,
                error: Real::NAN,
                stable: false,
            }
        });
        println!(
            "{STUDY}: case {}: error {:.4e}, {:.1} s wall, {} particles",
            names[k], outcome.error, outcome.wall_s, outcome.particles
        );
        case_frame(case, &names[k], &outcome)
    });
    let result = analyse(&mut study, &config, df);
    study.check_analysis("tradeoff table", result);
    study.finish();
}
