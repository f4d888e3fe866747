//! Helpers of the tests that run the programs as child processes and read their outputs back.
#![allow(dead_code)]

use polars::prelude::{CsvReadOptions, DataFrame, ParquetReader, SerReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A fresh directory `porous_sph_<name>_<pid>` in the system's temporary directory.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("porous_sph_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// Waits until `ready()` holds (or panics after `limit`), checking that the child is still running.
pub fn wait_until(child: &mut Child, limit: Duration, what: &str, ready: impl Fn() -> bool) {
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
pub fn signal_and_wait(child: &mut Child, signal: &str) -> i32 {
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

pub fn parquet(path: &Path) -> DataFrame {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetReader::new(file)
        .finish()
        .unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()))
}

pub fn csv(path: &Path) -> DataFrame {
    CsvReadOptions::default()
        .with_has_header(true)
        .try_into_reader_with_file_path(Some(path.to_path_buf()))
        .and_then(|r| r.finish())
        .unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()))
}

/// Checks the RRD stream footer at the end of `path` and the xxh32 of the footer payload it points at.
pub fn assert_rrd_complete(path: &Path) {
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

pub fn spawn(program: &str, args: &[&str], log: &Path) -> Child {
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

/// Scenes with every kind of state a run carries: water, an elastic porous block with adhesion and solid friction,
/// a rigid porous body; 2D (a floating box) and 3D (a sphere). They end late: the tests stop them with `--until`.
pub const SCENE_2D: &str = r#"{
  "dim": 2, "particle_radius": 0.005, "end_time": 100.0,
  "time_step": { "fixed": 0.001 },
  "fluid": { "rest_density": 1000.0, "viscosity": 0.01 },
  "fluid_blocks": [ { "min": [0.0, 0.0], "max": [0.6, 0.12] } ],
  "boundaries": [ { "tank": { "min": [0.0, 0.0], "max": [0.6, 0.5], "open_top": true } } ],
  "porous_bodies": [
    { "shape": { "box": { "min": [0.05, 0.0], "max": [0.2, 0.2] } }, "porosity": 0.6, "solid_density": 1500.0,
      "kind": "elastic", "youngs_modulus": 3e4, "poisson_ratio": 0.3, "drag": 5.0, "adhesion": 200.0,
      "adhesion_falloff": 0.5, "skeleton_viscosity": 0.01, "wall_friction": 0.1 },
    { "shape": { "box": { "min": [0.35, 0.15], "max": [0.5, 0.25] } }, "porosity": 0.5, "solid_density": 600.0,
      "kind": "rigid", "drag": 10.0 }
  ],
  "output": { "frame_interval": 0.01, "snapshot_interval": 0.02, "checkpoint_interval": 0.05 }
}"#;

/// 3D: the same bodies, a rigid porous sphere.
pub const SCENE_3D: &str = r#"{
  "dim": 3, "particle_radius": 0.02, "end_time": 100.0,
  "time_step": { "fixed": 0.001 },
  "fluid": { "rest_density": 1000.0, "viscosity": 0.01 },
  "fluid_blocks": [ { "min": [0.0, 0.0, 0.0], "max": [0.48, 0.32, 0.16] } ],
  "boundaries": [ { "tank": { "min": [0.0, 0.0, 0.0], "max": [0.48, 0.32, 0.5], "open_top": true } } ],
  "porous_bodies": [
    { "shape": { "box": { "min": [0.04, 0.04, 0.0], "max": [0.2, 0.2, 0.24] } }, "porosity": 0.6,
      "solid_density": 1500.0, "kind": "elastic", "youngs_modulus": 5e4, "poisson_ratio": 0.3, "drag": 5.0,
      "adhesion": 300.0, "adhesion_falloff": 0.5, "skeleton_viscosity": 0.01, "wall_friction": 0.1 },
    { "shape": { "sphere": { "center": [0.34, 0.16, 0.26], "radius": 0.08 } }, "porosity": 0.5,
      "solid_density": 700.0, "kind": "rigid", "drag": 10.0 }
  ],
  "output": { "frame_interval": 0.01, "snapshot_interval": 0.02, "checkpoint_interval": 0.05 }
}"#;
