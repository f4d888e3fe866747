//! A run or study stopped by SIGINT, SIGTERM or SIGHUP exits with code 130 and leaves every output complete: the
//! Parquet tables read back with Polars, `steps.csv` holds a row per step of `steps.parquet`, and the Rerun
//! recording ends with its footer (checked the way `rerun rrd verify` finds it: the stream footer's fourcc,
//! identifier and entry count at the end of the file, pointing at a footer payload whose xxh32 matches).

use polars::prelude::{CsvReadOptions, DataFrame, ParquetReader, SerReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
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

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("porous_sph_signals_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// Waits until `ready()` holds (or panics after `limit`), checking that the child is still running.
fn wait_until(child: &mut Child, limit: Duration, what: &str, ready: impl Fn() -> bool) {
    let start = Instant::now();
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the child ended ({status}) before {what}");
        }
        assert!(start.elapsed() < limit, "{what}: not after {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Sends `signal` (a name such as `TERM`) and returns the exit code, waiting at most a minute.
fn signal_and_wait(child: &mut Child, signal: &str) -> i32 {
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill -{signal} failed");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code().unwrap_or(-1);
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("no exit within 60 s of SIG{signal}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn parquet(path: &Path) -> DataFrame {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetReader::new(file)
        .finish()
        .unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()))
}

fn csv(path: &Path) -> DataFrame {
    CsvReadOptions::default()
        .with_has_header(true)
        .try_into_reader_with_file_path(Some(path.to_path_buf()))
        .and_then(|r| r.finish())
        .unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()))
}

/// Checks the RRD stream footer at the end of `path` and the xxh32 of the footer payload it points at.
fn assert_rrd_complete(path: &Path) {
    const FOOTER: usize = 32;
    const CRC_SEED: u32 = 7_850_921;
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > FOOTER && bytes.starts_with(b"RRF2"),
        "{}: not an RRD stream",
        path.display()
    );
    let tail = &bytes[bytes.len() - FOOTER..];
    assert_eq!(
        &tail[20..28],
        b"RRF2FOOT",
        "{}: no RRD footer",
        path.display()
    );
    assert_eq!(u32::from_le_bytes(tail[28..32].try_into().unwrap()), 1);
    let start = u64::from_le_bytes(tail[0..8].try_into().unwrap()) as usize;
    let len = u64::from_le_bytes(tail[8..16].try_into().unwrap()) as usize;
    let crc = u32::from_le_bytes(tail[16..20].try_into().unwrap());
    assert!(
        start + len <= bytes.len() - FOOTER,
        "footer span outside the file"
    );
    assert_eq!(
        xxhash_rust::xxh32::xxh32(&bytes[start..start + len], CRC_SEED),
        crc,
        "{}: footer payload checksum",
        path.display()
    );
}

fn spawn(program: &str, args: &[&str], log: &Path) -> Child {
    Command::new(program)
        .args(args)
        .stdout(Stdio::from(
            std::fs::File::create(log.with_extension("out")).unwrap(),
        ))
        .stderr(Stdio::from(
            std::fs::File::create(log.with_extension("err")).unwrap(),
        ))
        .spawn()
        .expect("start the child")
}

/// Writes `text` as `<stem>.json` in a fresh directory `name` and starts `porous run` on it (one thread, outputs in
/// `out/`, stdout and stderr in `log.out`, `log.err`). Returns the directory, the output directory and the child.
fn start_porous_run(name: &str, stem: &str, text: &str) -> (PathBuf, PathBuf, Child) {
    let dir = temp_dir(name);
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
    let dir = temp_dir("study");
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
