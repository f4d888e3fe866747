//! `porous run --resume`: a run stopped by SIGTERM (or killed outright) and resumed from its checkpoint writes the
//! same tables as the run that was never stopped — every `steps.csv` row equal to the last digit in every column
//! but the timings, `residuals.parquet` and `particles.parquet` (every snapshot, the final state included) equal —
//! in 2D and 3D, with fluid, an elastic porous body and a rigid porous body; the recording continues in a second
//! complete file.

mod common;

use common::{
    assert_rrd_complete, lines, parquet, signal_and_wait, spawn, temp_dir, wait_until, SCENE_2D,
    SCENE_3D,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// `porous run` on `scene` with `args`, waited for; returns the exit code.
fn porous(scene: &Path, args: &[&str], log: &Path) -> i32 {
    let mut all = vec!["run", scene.to_str().unwrap(), "--threads", "1"];
    all.extend_from_slice(args);
    let status = Command::new(env!("CARGO_BIN_EXE_porous"))
        .args(&all)
        .stdout(std::fs::File::create(log.with_extension("out")).unwrap())
        .stderr(std::fs::File::create(log.with_extension("err")).unwrap())
        .status()
        .expect("run porous");
    status.code().unwrap_or(-1)
}

/// `steps.csv` without its timing columns (`*_ms`), row by row as text.
fn step_rows(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    let mut rows = text.lines().map(|l| l.split(',').collect::<Vec<_>>());
    let header = rows.next().expect("a header");
    let keep: Vec<usize> = (0..header.len())
        .filter(|&k| !header[k].ends_with("_ms"))
        .collect();
    std::iter::once(header)
        .chain(rows)
        .map(|r| keep.iter().map(|&k| r[k]).collect::<Vec<_>>().join(","))
        .collect()
}

/// The step rows of both runs are equal; with `closed` (the stopped run closed its tables) the Parquet tables too.
fn assert_same_tables(reference: &Path, resumed: &Path, what: &str, closed: bool) {
    let (a, b) = (step_rows(reference), step_rows(resumed));
    assert_eq!(a.len(), b.len(), "{what}: steps.csv rows");
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "{what}: steps.csv row {k}");
    }
    let tables: &[&str] = if closed {
        &["steps.parquet", "residuals.parquet", "particles.parquet"]
    } else {
        &["steps.parquet"]
    };
    for &table in tables {
        let untimed = |df: polars::prelude::DataFrame| {
            let timings: Vec<String> = df
                .get_column_names()
                .iter()
                .filter(|c| c.ends_with("_ms"))
                .map(|c| c.to_string())
                .collect();
            df.drop_many(timings)
        };
        let (x, y) = (
            untimed(parquet(&reference.join(table))),
            untimed(parquet(&resumed.join(table))),
        );
        assert!(x.height() > 0, "{what}: {table} is empty");
        assert!(x.equals_missing(&y), "{what}: {table} differs");
    }
}

/// Runs `scene` to `until` seconds once without a stop, and once stopped by `signal` after `stop_after` steps
/// and resumed; compares the tables.
fn stopped_and_resumed(name: &str, json: &str, until: f64, stop_after: usize, signal: &str) {
    let dir = temp_dir(&format!("resume_{name}"));
    let scene = dir.join("scene.json");
    std::fs::write(&scene, json).unwrap();
    let until = until.to_string();
    let reference: PathBuf = dir.join("reference");
    let code = porous(
        &scene,
        &["--out", reference.to_str().unwrap(), "--until", &until],
        &dir.join("reference"),
    );
    assert_eq!(code, 0, "{name}: the uninterrupted run");

    let out = dir.join("out");
    let mut child = spawn(
        env!("CARGO_BIN_EXE_porous"),
        &[
            "run",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ],
        &dir.join("stopped"),
    );
    let steps_csv = out.join("steps.csv");
    wait_until(
        &mut child,
        Duration::from_secs(300),
        "the steps before the stop",
        || lines(&steps_csv) > stop_after,
    );
    let code = signal_and_wait(&mut child, signal);
    let expected = if signal == "KILL" { -1 } else { 130 };
    assert_eq!(code, expected, "{name}: exit code after SIG{signal}");
    let stopped_at = lines(&steps_csv) - 1;
    assert!(
        stopped_at < (until.parse::<f64>().unwrap() * 1e3) as usize,
        "{name}: stopped at step {stopped_at}, after the end of the comparison"
    );

    let code = porous(
        &scene,
        &["--resume", out.to_str().unwrap(), "--until", &until],
        &dir.join("resumed"),
    );
    let stdout = std::fs::read_to_string(dir.join("resumed.out")).unwrap();
    assert_eq!(code, 0, "{name}: the resumed run\n{stdout}");
    assert!(stdout.contains("resuming from the checkpoint"), "{stdout}");
    assert_same_tables(&reference, &out, name, signal != "KILL");
    if signal != "KILL" {
        assert_rrd_complete(&out.join("scene.rrd"));
    }
    let continued: Vec<PathBuf> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("scene-from-step-"))
        })
        .collect();
    assert_eq!(continued.len(), 1, "{name}: one continued recording");
    assert_rrd_complete(&continued[0]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_2d_run_stopped_by_sigterm_resumes_bit_for_bit() {
    stopped_and_resumed("2d_term", SCENE_2D, 0.4, 120, "TERM");
}

#[test]
fn a_3d_run_stopped_by_sigterm_resumes_bit_for_bit() {
    stopped_and_resumed("3d_term", SCENE_3D, 0.2, 60, "TERM");
}

/// Killed outright, the run leaves no closed tables: the resumed run starts from the last periodic checkpoint,
/// takes the step rows from `steps.csv` and drops the rows after the checkpoint (the residuals and particle
/// snapshots before it, never closed, are lost).
#[test]
fn a_killed_2d_run_resumes_from_its_last_checkpoint_bit_for_bit() {
    stopped_and_resumed("2d_kill", SCENE_2D, 0.4, 120, "KILL");
}

#[test]
fn resume_without_a_checkpoint_or_with_another_scene_is_bad_input() {
    let dir = temp_dir("resume_bad");
    let scene = dir.join("scene.json");
    std::fs::write(&scene, SCENE_2D).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let code = porous(
        &scene,
        &["--resume", out.to_str().unwrap()],
        &dir.join("none"),
    );
    let err = std::fs::read_to_string(dir.join("none.err")).unwrap();
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no checkpoint"), "{err}");

    assert_eq!(
        porous(
            &scene,
            &["--out", out.to_str().unwrap(), "--until", "0.01"],
            &dir.join("short")
        ),
        0
    );
    let other = dir.join("other.json");
    std::fs::write(
        &other,
        SCENE_2D.replace("\"porosity\": 0.6", "\"porosity\": 0.7"),
    )
    .unwrap();
    let code = porous(
        &other,
        &["--resume", out.to_str().unwrap()],
        &dir.join("other"),
    );
    let err = std::fs::read_to_string(dir.join("other.err")).unwrap();
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("`porous_bodies`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
