//! The memory estimate `porous run` prints before it allocates (`scene::Footprint`) against the peak resident
//! memory the same run reaches (`VmHWM`) over its first 0.2 s, when the peak has levelled, on three 3D scenes:
//! water alone at two sizes and water with a porous sponge. The estimate's stated accuracy is 20 %
//! (`docs/memory.md`: its per-phase figures are measured, and the peak moves with how the neighbour lists grow).

use std::path::{Path, PathBuf};
use std::process::Command;

fn scene(name: &str, r: f64) -> PathBuf {
    let source =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("studies/scenes/{name}.json"));
    let mut value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(source).unwrap()).unwrap();
    value["particle_radius"] = serde_json::json!(r);
    let dir = std::env::temp_dir().join(format!("porous_sph_memory_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}_{r}.json"));
    std::fs::write(&path, value.to_string()).unwrap();
    path
}

/// `(peak, estimate)` in MiB from `porous run`'s last line.
fn peak_and_estimate(path: &Path) -> (f64, f64) {
    let out_dir = path.with_extension("out");
    let out = Command::new(env!("CARGO_BIN_EXE_porous"))
        .args([
            "run",
            path.to_str().unwrap(),
            "--until",
            "0.2",
            "--threads",
            "1",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .expect("run porous");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}: {text}{}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("porous: peak memory"))
        .unwrap_or_else(|| panic!("no peak memory line: {text}"));
    let numbers: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|t| t.parse().ok())
        .collect();
    (numbers[0], numbers[1])
}

#[test]
fn the_memory_estimate_is_within_20_percent_of_the_peak() {
    for (name, r) in [
        ("dam_break_3d", 0.01),
        ("dam_break_3d", 0.007),
        ("sponge_soak_3d", 0.006),
    ] {
        let (peak, estimate) = peak_and_estimate(&scene(name, r));
        let error = estimate / peak - 1.0;
        println!(
            "{name} r {r}: peak {peak:.1} MiB, estimated {estimate:.1} MiB ({:+.1} %)",
            100.0 * error
        );
        assert!(
            error.abs() <= 0.2,
            "{name} at r = {r}: estimated {estimate:.1} MiB against a peak of {peak:.1} MiB"
        );
    }
}
