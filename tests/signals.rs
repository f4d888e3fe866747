//! A run or study stopped by SIGINT, SIGTERM or SIGHUP exits with code 130 and leaves every output complete: the
//! Parquet tables read back with Polars, `steps.csv` holds a row per step of `steps.parquet`, and the Rerun
//! recording ends with its footer (checked the way `rerun rrd verify` finds it: the stream footer's fourcc,
//! identifier and entry count at the end of the file, pointing at a footer payload whose xxh32 matches).

mod common;

use common::{
    assert_rrd_complete, csv, lines, parquet, signal_and_wait, spawn, temp_dir, wait_until,
};
use std::path::PathBuf;
use std::process::Child;
use std::time::{Duration, Instant};

const SOAK: &str = r#"{
  "dim": 2, "particle_radius": 0.01, "end_time": 20.0,
  "fluid_blocks": [{"min": [0.1, 0.2], "max": [0.4, 0.4]}],
  "porous_bodies": [{"shape": {"box": {"min": [0.1, 0.0], "max": [0.4, 0.2]}},
                     "porosity": 0.5, "solid_density": 1500.0, "drag": 10.0}],
  "boundaries": [{"tank": {"min": [0.0, 0.0], "max": [0.5, 0.6], "open_top": true}}],
  "output": {"frame_interval": 0.02, "snapshot_interval": 0.01}
}"#;

/// The same scene with a settling phase far longer than the test waits.
fn settling_scene() -> String {
    SOAK.replacen(
        r#""end_time": 20.0,"#,
        r#""end_time": 20.0, "settle": {"time": 100.0, "viscosity": 1.0},"#,
        1,
    )
}

/// Writes `text` as `<stem>.json` in a fresh directory `name` and starts `porous run` on it (one thread, outputs in
/// `out/`, stdout and stderr in `log.out`, `log.err`). Returns the directory, the output directory and the child.
fn start_porous_run(name: &str, stem: &str, text: &str) -> (PathBuf, PathBuf, Child) {
    let dir = temp_dir(&format!("signals_{name}"));
    let scene = dir.join(format!("{stem}.json"));
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let child = spawn(
        env!("CARGO_BIN_EXE_porous"),
        &[
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ],
        &dir.join("log"),
    );
    (dir, out, child)
}

/// `porous run` stopped mid-run by `signal`: exit 130 and every table and the recording complete.
fn run_stopped_by(signal: &str) {
    let (dir, out, mut child) = start_porous_run(&format!("run_{signal}"), "soak", SOAK);
    let steps_csv = out.join("steps.csv");
    wait_until(&mut child, Duration::from_secs(120), "20 steps", || {
        lines(&steps_csv) > 20
    });
    let code = signal_and_wait(&mut child, signal);
    let stdout = std::fs::read_to_string(dir.join("log.out")).unwrap();
    assert_eq!(code, 130, "SIG{signal}: exit code; stdout:\n{stdout}");
    assert!(stdout.contains("interrupted at t ="), "{stdout}");
    let steps = parquet(&out.join("steps.parquet"));
    assert!(
        steps.height() > 20,
        "steps.parquet has {} rows",
        steps.height()
    );
    assert_eq!(
        csv(&steps_csv).height(),
        steps.height(),
        "steps.csv and steps.parquet"
    );
    assert!(parquet(&out.join("residuals.parquet")).height() > 0);
    let particles = parquet(&out.join("particles.parquet"));
    assert!(particles.height() > 0);
    assert!(!out.join("particles.parquet.partial").exists());
    assert_rrd_complete(&out.join("soak.rrd"));
}

#[test]
fn sigterm_ends_a_run_with_complete_outputs() {
    run_stopped_by("TERM");
}

#[test]
fn sighup_ends_a_run_with_complete_outputs() {
    run_stopped_by("HUP");
}

#[test]
fn sigint_ends_a_run_with_complete_outputs() {
    run_stopped_by("INT");
}

#[test]
fn sigint_while_settling_is_seen_at_once() {
    let (dir, out, mut child) = start_porous_run("settle", "settle", &settling_scene());
    let err = dir.join("log.err");
    wait_until(&mut child, Duration::from_secs(120), "settling", || {
        std::fs::read_to_string(&err).is_ok_and(|t| t.contains("settling the initial state"))
    });
    std::thread::sleep(Duration::from_millis(500));
    let sent = Instant::now();
    let code = signal_and_wait(&mut child, "INT");
    assert!(
        sent.elapsed() < Duration::from_secs(10),
        "took {:?} to stop",
        sent.elapsed()
    );
    let stdout = std::fs::read_to_string(dir.join("log.out")).unwrap();
    assert_eq!(code, 130, "{stdout}");
    assert!(stdout.contains("interrupted while settling"), "{stdout}");
    assert_eq!(parquet(&out.join("steps.parquet")).height(), 0);
    assert_rrd_complete(&out.join("settle.rrd"));
}

#[test]
fn sigterm_ends_a_study_with_its_report_and_outputs() {
    let dir = temp_dir("signals_study");
    let out = dir.join("out");
    let mut child = spawn(
        env!("CARGO_BIN_EXE_porosity_study"),
        &["--quick", "--out", out.to_str().unwrap(), "--threads", "1"],
        &dir.join("log"),
    );
    let steps_csv = out.join("steps.csv");
    wait_until(&mut child, Duration::from_secs(120), "20 steps", || {
        lines(&steps_csv) > 20
    });
    let code = signal_and_wait(&mut child, "TERM");
    let stderr = std::fs::read_to_string(dir.join("log.err")).unwrap();
    assert_eq!(code, 130, "{stderr}");
    assert!(stderr.contains("stopped on request"), "{stderr}");
    let report = csv(&out.join("report.csv"));
    assert!(report
        .get_column_names()
        .iter()
        .any(|c| c.as_str() == "passed"));
    assert!(csv(&out.join("runs.csv")).height() >= 1);
    let steps = parquet(&out.join("steps.parquet"));
    assert!(steps.height() > 20);
    assert_eq!(csv(&steps_csv).height(), steps.height());
    assert_rrd_complete(&out.join("porosity_study.rrd"));
}
