//! Malformed scenes give exit code 2 and a message naming the problem, never a panic; the example scenes pass.

use std::path::PathBuf;
use std::process::Command;

const GOOD: &str = r#"{
  "dim": 2, "particle_radius": 0.02, "end_time": 0.01,
  "fluid_blocks": [{"min": [0.0, 0.0], "max": [0.2, 0.2]}],
  "boundaries": [{"tank": {"min": [0.0, 0.0], "max": [0.4, 0.4], "open_top": true}}]
}"#;

fn scene_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("porous_sph_bad_input_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Replaces `from` in the good scene (which must contain it) by `to`.
fn variant(from: &str, to: &str) -> String {
    assert!(GOOD.contains(from), "test setup: {from} not in the scene");
    GOOD.replacen(from, to, 1)
}

fn porous(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_porous"))
        .args(args)
        .output()
        .expect("run porous");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    (out.status.code().unwrap_or(-1), text)
}

fn expect_rejected(name: &str, text: &str, needle: &str) {
    let path = scene_file(name, text);
    let p = path.to_str().unwrap();
    let out_dir = path.with_extension("out");
    for args in [
        vec!["check", p],
        vec!["run", p, "--no-rrd", "--out", out_dir.to_str().unwrap()],
    ] {
        let (code, msg) = porous(&args);
        assert!(!msg.contains("panicked"), "{name}: panic: {msg}");
        assert_eq!(
            code, 2,
            "{name} ({:?}): exit code {code}, output: {msg}",
            args[0]
        );
        assert!(
            msg.contains(needle),
            "{name}: message should name `{needle}`: {msg}"
        );
    }
}

/// `expect_rejected` for each `(name, scene text, needle)`.
fn expect_all_rejected(cases: &[(&str, String, &str)]) {
    for (name, text, needle) in cases {
        expect_rejected(name, text, needle);
    }
}

/// `porous check` accepts the scene `text` (exit code 0).
fn expect_accepted(name: &str, text: &str) {
    let path = scene_file(name, text);
    let (code, msg) = porous(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{name}: {msg}");
}

/// The good scene with the top-level fields `extra` (JSON members, without braces) added.
fn with_fields(extra: &str) -> String {
    variant("\"boundaries\"", &format!("{extra}, \"boundaries\""))
}

#[test]
fn the_good_scene_is_accepted() {
    let path = scene_file("good", GOOD);
    let (code, msg) = porous(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("fluid particles"), "{msg}");
}

#[test]
fn every_example_scene_passes_porous_check() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("studies/scenes");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    names.sort();
    assert!(
        names.len() >= 8,
        "example scenes in {}: {names:?}",
        dir.display()
    );
    for path in &names {
        let (code, msg) = porous(&["check", path.to_str().unwrap()]);
        assert_eq!(code, 0, "{}: exit code {code}: {msg}", path.display());
        assert!(msg.contains("scene ok"), "{}: {msg}", path.display());
    }
}

#[test]
fn malformed_scenes_are_rejected_with_exit_code_2() {
    let cases: Vec<(&str, String, &str)> = vec![
        ("not_json", "{ dim: 2, ".to_string(), "malformed"),
        ("empty_file", String::new(), "malformed"),
        ("unknown_field", variant("\"end_time\"", "\"partcle_radius\": 0.1, \"end_time\""), "partcle_radius"),
        ("unknown_nested_field", variant("\"open_top\"", "\"opentop\": 1, \"open_top\""), "opentop"),
        ("missing_end_time", variant("\"end_time\": 0.01,", ""), "end_time"),
        ("wrong_type", variant("\"dim\": 2", "\"dim\": \"two\""), "malformed"),
        ("dim_4", variant("\"dim\": 2", "\"dim\": 4"), "`dim`"),
        ("negative_radius", variant("0.02", "-0.02"), "particle_radius"),
        ("zero_radius", variant("0.02", "0"), "particle_radius"),
        ("zero_time_step", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"time_step\": {\"fixed\": 0.0},"), "time_step.fixed"),
        (
            "cfl_above_one",
            variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"time_step\": {\"cfl\": {\"number\": 2, \"min_dt\": 1e-5, \"max_dt\": 1e-3}},"),
            "time_step.cfl.number",
        ),
        ("negative_end_time", variant("\"end_time\": 0.01", "\"end_time\": -1"), "end_time"),
        ("zero_rest_density", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"fluid\": {\"rest_density\": 0},"), "fluid.rest_density"),
        ("huge_rest_density", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"fluid\": {\"rest_density\": 1e308},"), "fluid.rest_density"),
        ("tiny_rest_density", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"fluid\": {\"rest_density\": 1e-300},"), "fluid.rest_density"),
        ("huge_gravity", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"gravity\": [0, -1e300],"), "gravity"),
        (
            "min_above_max_iterations",
            variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"pressure_solver\": {\"min_iterations\": 50, \"max_iterations\": 10},"),
            "pressure_solver.min_iterations",
        ),
        (
            "zero_divergence_tolerance",
            variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"pressure_solver\": {\"divergence_tolerance\": 0},"),
            "pressure_solver.divergence_tolerance",
        ),
        ("gravity_wrong_length", variant("\"end_time\": 0.01,", "\"end_time\": 0.01, \"gravity\": [0, 0, -9.81],"), "gravity"),
        ("fluid_outside_tank", variant("\"max\": [0.2, 0.2]", "\"max\": [0.2, 0.6]"), "fluid_blocks[0]"),
        ("inverted_block", variant("\"max\": [0.2, 0.2]", "\"max\": [-0.2, 0.2]"), "fluid_blocks[0].max"),
        ("empty_scene", variant("[{\"min\": [0.0, 0.0], \"max\": [0.2, 0.2]}]", "[]"), "fluid_blocks"),
        (
            "negative_velocity_noise",
            variant("\"max\": [0.2, 0.2]", "\"max\": [0.2, 0.2], \"velocity_noise\": -1"),
            "fluid_blocks[0].velocity_noise",
        ),
        ("block_wrong_dimension", variant("\"max\": [0.2, 0.2]", "\"max\": [0.2, 0.2, 0.2]"), "fluid_blocks[0].max"),
        ("too_many_particles", variant("0.02", "0.00001"), "particle_radius"),
        (
            "fluid_inside_obstacle",
            variant("\"open_top\": true}}", "\"open_top\": true}}, {\"box\": {\"min\": [0.1, 0.0], \"max\": [0.3, 0.1]}}"),
            "boundaries[1].box",
        ),
    ];
    assert!(cases.len() >= 10);
    expect_all_rejected(&cases);
}

/// The good scene with one porous body whose JSON is `body`.
fn with_body(body: &str) -> String {
    with_fields(&format!("\"porous_bodies\": [{body}]"))
}

#[test]
fn malformed_porous_bodies_are_rejected_with_exit_code_2() {
    let good_box = r#"{"shape": {"box": {"min": [0.2, 0.0], "max": [0.4, 0.1]}}, "porosity": 0.5, "solid_density": 900"#;
    let body = |extra: &str| with_body(&format!("{good_box}{extra}}}"));
    let path = scene_file("good_porous", &body(""));
    let (code, msg) = porous(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("porous_bodies[0]: 10 particles"), "{msg}");
    // φ = 0.3 in 2D is below the pore-resolution limit (2/3)² = 0.444: accepted, with a warning naming the body.
    let path = scene_file("narrow_pores", &body("").replace("0.5", "0.3"));
    let (code, msg) = porous(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{msg}");
    assert!(
        msg.contains("warning: porous_bodies[0]: porosity 0.3"),
        "{msg}"
    );
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "porosity_one",
            body("").replace("0.5", "1.0"),
            "porous_bodies[0].porosity",
        ),
        (
            "porosity_negative",
            body("").replace("0.5", "-0.1"),
            "porous_bodies[0].porosity",
        ),
        (
            "solid_density_zero",
            body("").replace("900", "0"),
            "porous_bodies[0].solid_density",
        ),
        (
            "solid_density_huge",
            body("").replace("900", "1e200"),
            "porous_bodies[0].solid_density",
        ),
        (
            "permeability_huge",
            body(", \"permeability\": 1e3"),
            "porous_bodies[0].permeability",
        ),
        (
            "negative_drag",
            body(", \"drag\": -1"),
            "porous_bodies[0].drag",
        ),
        ("unknown_kind", body(", \"kind\": \"wobbly\""), "wobbly"),
        (
            "unknown_body_field",
            body(", \"porousity\": 0.3"),
            "porousity",
        ),
        (
            "missing_porosity",
            with_body(
                r#"{"shape": {"box": {"min": [0.2, 0.0], "max": [0.4, 0.1]}}, "solid_density": 900}"#,
            ),
            "porosity",
        ),
        (
            "body_outside_tank",
            body("").replace("[0.4, 0.1]", "[0.5, 0.1]"),
            "porous_bodies[0].shape",
        ),
        (
            "tiny_sphere",
            with_body(
                r#"{"shape": {"sphere": {"center": [0.3, 0.1], "radius": 0.001}}, "porosity": 0.5, "solid_density": 900}"#,
            ),
            "porous_bodies[0].shape.sphere.radius",
        ),
        (
            "polygon_two_corners",
            with_body(
                r#"{"shape": {"polygon": {"vertices": [[0.2, 0.0], [0.3, 0.1]]}}, "porosity": 0.5, "solid_density": 900}"#,
            ),
            "porous_bodies[0].shape.polygon.vertices",
        ),
        (
            "polygon_extent_in_2d",
            with_body(
                r#"{"shape": {"polygon": {"vertices": [[0.2, 0.0], [0.38, 0.0], [0.3, 0.1]], "extent": [0, 1]}}, "porosity": 0.5, "solid_density": 900}"#,
            ),
            "porous_bodies[0].shape.polygon.extent",
        ),
        (
            "elastic_without_modulus",
            body(", \"kind\": \"elastic\""),
            "porous_bodies[0].youngs_modulus",
        ),
        (
            "elastic_negative_modulus",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": -5"),
            "porous_bodies[0].youngs_modulus",
        ),
        (
            "poisson_ratio_half",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"poisson_ratio\": 0.5"),
            "porous_bodies[0].poisson_ratio",
        ),
        (
            "modulus_on_fixed_body",
            body(", \"youngs_modulus\": 1e5"),
            "porous_bodies[0].youngs_modulus",
        ),
        (
            "bloating_on_fixed_body",
            body(", \"bloating\": 0.1"),
            "porous_bodies[0].bloating",
        ),
        (
            "bloating_too_large",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"bloating\": 2"),
            "porous_bodies[0].bloating",
        ),
        (
            "pinned_box_inverted",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"pinned\": {\"min\": [0.3, 0.0], \"max\": [0.2, 0.1]}"),
            "porous_bodies[0].pinned",
        ),
        (
            "hourglass_control_negative",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"hourglass_control\": -1"),
            "porous_bodies[0].hourglass_control",
        ),
        (
            "hourglass_control_on_fixed_body",
            body(", \"hourglass_control\": 1"),
            "porous_bodies[0].hourglass_control",
        ),
        (
            "skeleton_viscosity_on_fixed_body",
            body(", \"skeleton_viscosity\": 0.01"),
            "porous_bodies[0].skeleton_viscosity",
        ),
        (
            "skeleton_viscosity_negative",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"skeleton_viscosity\": -0.01"),
            "porous_bodies[0].skeleton_viscosity",
        ),
        (
            "wall_friction_on_rigid_body",
            body(", \"kind\": \"rigid\", \"wall_friction\": 0.1"),
            "porous_bodies[0].wall_friction",
        ),
        (
            "wall_friction_too_large",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"wall_friction\": 1e4"),
            "porous_bodies[0].wall_friction",
        ),
        (
            "compressible_pores_on_fixed_body",
            body(", \"compressible_pores\": false"),
            "porous_bodies[0].compressible_pores",
        ),
        (
            "compressible_pores_not_a_bool",
            body(", \"kind\": \"elastic\", \"youngs_modulus\": 1e5, \"compressible_pores\": 1"),
            "compressible_pores",
        ),
        (
            "moving_box_without_path",
            variant(
                "\"boundaries\": [",
                "\"boundaries\": [{\"moving_box\": {\"min\": [0.0, 0.3], \"max\": [0.2, 0.35], \"path\": []}}, ",
            ),
            "boundaries[0].moving_box.path",
        ),
        (
            "moving_box_path_back_in_time",
            variant(
                "\"boundaries\": [",
                "\"boundaries\": [{\"moving_box\": {\"min\": [0.0, 0.3], \"max\": [0.2, 0.35], \"path\": [{\"time\": 1, \"offset\": [0, 0]}, {\"time\": 0.5, \"offset\": [0, -0.1]}]}}, ",
            ),
            "boundaries[0].moving_box.path[1].time",
        ),
        (
            "moving_box_offset_wrong_dimension",
            variant(
                "\"boundaries\": [",
                "\"boundaries\": [{\"moving_box\": {\"min\": [0.0, 0.3], \"max\": [0.2, 0.35], \"path\": [{\"time\": 0, \"offset\": [0, 0, 0]}]}}, ",
            ),
            "boundaries[0].moving_box.path[0].offset",
        ),
        (
            "moving_box_over_the_fluid",
            variant(
                "\"boundaries\": [",
                "\"boundaries\": [{\"moving_box\": {\"min\": [0.0, 0.1], \"max\": [0.2, 0.35], \"path\": [{\"time\": 0, \"offset\": [0, 0]}]}}, ",
            ),
            "fluid_blocks[0]",
        ),
        (
            "drag_and_permeability",
            body(", \"drag\": 5, \"permeability\": 1e-9"),
            "porous_bodies[0].permeability",
        ),
        (
            "negative_permeability",
            body(", \"permeability\": -1e-9"),
            "porous_bodies[0].permeability",
        ),
        (
            "permeability_without_viscosity",
            body(", \"permeability\": 1e-9").replace(
                "\"end_time\": 0.01,",
                "\"end_time\": 0.01, \"fluid\": {\"viscosity\": 0},",
            ),
            "fluid.viscosity",
        ),
        (
            "adhesion_and_capillary_rise",
            body(", \"adhesion\": 100, \"capillary_rise\": 0.05"),
            "porous_bodies[0].capillary_rise",
        ),
        (
            "explicit_typo",
            body("").replace(
                "\"boundaries\"",
                "\"coupling\": \"explicitly\", \"boundaries\"",
            ),
            "explicitly",
        ),
    ];
    expect_all_rejected(&cases);
}

#[test]
fn malformed_inflows_and_drains_are_rejected_with_exit_code_2() {
    let inflow = r#""inflows": [{"min": [0.0, 0.0], "max": [0.1, 0.3], "level": 0.2}]"#;
    expect_accepted("good_inflow", &with_fields(inflow));
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "level_above_region",
            with_fields(&inflow.replace("0.2}", "0.5}")),
            "inflows[0].level",
        ),
        (
            "level_below_one_spacing",
            with_fields(&inflow.replace("0.2}", "0.01}")),
            "inflows[0].level",
        ),
        (
            "missing_level",
            with_fields(&inflow.replace(", \"level\": 0.2", "")),
            "level",
        ),
        (
            "inflow_wrong_dimension",
            with_fields(&inflow.replace("[0.1, 0.3]", "[0.1, 0.3, 0.1]")),
            "inflows[0].max",
        ),
        (
            "inverted_drain",
            with_fields(r#""drains": [{"min": [0.3, 0.0], "max": [0.2, 0.3]}]"#),
            "drains[0].max",
        ),
        (
            "drain_over_inflow",
            with_fields(&format!(
                r#"{inflow}, "drains": [{{"min": [0.05, 0.0], "max": [0.2, 0.3]}}]"#
            )),
            "drains[0]",
        ),
        (
            "unknown_drain_field",
            with_fields(r#""drains": [{"min": [0.3, 0.0], "max": [0.4, 0.3], "rate": 1}]"#),
            "rate",
        ),
    ];
    expect_all_rejected(&cases);
}

#[test]
fn malformed_settling_phases_are_rejected_with_exit_code_2() {
    expect_accepted("good_settle", &with_fields(r#""settle": {"time": 0.01}"#));
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "zero_settle_time",
            with_fields(r#""settle": {"time": 0}"#),
            "settle.time",
        ),
        (
            "missing_settle_time",
            with_fields(r#""settle": {"viscosity": 1}"#),
            "time",
        ),
        (
            "negative_settle_viscosity",
            with_fields(r#""settle": {"time": 1, "viscosity": -1}"#),
            "settle.viscosity",
        ),
        (
            "unknown_settle_field",
            with_fields(r#""settle": {"time": 1, "damping": 20}"#),
            "damping",
        ),
        (
            "settle_with_inflow",
            with_fields(
                r#""settle": {"time": 1}, "inflows": [{"min": [0.0, 0.0], "max": [0.1, 0.3], "level": 0.2}]"#,
            ),
            "`settle`",
        ),
    ];
    expect_all_rejected(&cases);
}

#[test]
fn hexagonal_sampling_outside_its_scope_is_rejected_with_exit_code_2() {
    expect_accepted("good_hexagonal", &with_fields(r#""lattice": "hexagonal""#));
    let body = r#""porous_bodies": [{"shape": {"box": {"min": [0.0, 0.0], "max": [0.1, 0.1]}}, "porosity": 0.5, "solid_density": 1500.0}]"#;
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown_lattice",
            with_fields(r#""lattice": "triangular""#),
            "triangular",
        ),
        (
            "hexagonal_in_3d",
            r#"{"dim": 3, "particle_radius": 0.02, "end_time": 0.01, "lattice": "hexagonal",
                "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.2]}]}"#
                .to_string(),
            "`hexagonal` is a 2D lattice",
        ),
        (
            "hexagonal_with_porous_body",
            with_fields(&format!(r#""lattice": "hexagonal", {body}"#)),
            "`hexagonal` does not cover porous bodies",
        ),
        (
            "hexagonal_with_inflow",
            with_fields(
                r#""lattice": "hexagonal", "inflows": [{"min": [0.0, 0.0], "max": [0.1, 0.3], "level": 0.2}]"#,
            ),
            "`hexagonal` does not cover inflows",
        ),
    ];
    expect_all_rejected(&cases);
}

#[test]
fn missing_file_is_bad_input() {
    let (code, msg) = porous(&["check", "/nonexistent/scene.json"]);
    assert_eq!(code, 2, "{msg}");
    assert!(msg.contains("cannot read"), "{msg}");
}

#[test]
fn bad_cli_values_are_bad_input() {
    let path = scene_file("good_cli", GOOD);
    let (code, msg) = porous(&["run", path.to_str().unwrap(), "--no-rrd", "--until=-1"]);
    assert_eq!(code, 2, "{msg}");
    assert!(msg.contains("--until"), "{msg}");
    let (code, msg) = porous(&["run", path.to_str().unwrap(), "--threads", "zero"]);
    assert_eq!(code, 2, "{msg}");
}

/// Runs a collapsing column whose runaway limit (0.5 m/s) is far below its speeds, with `extra` scene fields, as
/// scene `name`: the exit code, the output and the output directory.
fn run_runaway(name: &str, extra: &str) -> (i32, String, PathBuf) {
    let text = format!(
        r#"{{
      "dim": 2, "particle_radius": 0.02, "end_time": 1.0,
      "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.2, 0.4]}}],
      "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.8, 0.5], "open_top": true}}}}],
      {extra}
      "stability": {{"runaway_speed": 0.5}}
    }}"#
    );
    let path = scene_file(name, &text);
    let out = path.with_extension("out");
    let _ = std::fs::remove_dir_all(&out);
    let (code, msg) = porous(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (code, msg, out)
}

#[test]
fn a_run_unstable_while_settling_exits_with_code_3_and_says_so() {
    // The guard trips before t = 0.
    let (code, msg, out) = run_runaway("runaway_settling", r#""settle": {"time": 2.0},"#);
    assert_eq!(code, 3, "{msg}");
    assert!(
        msg.contains("runaway") && msg.contains("while settling"),
        "{msg}"
    );
    assert!(
        out.join("steps.csv").exists(),
        "steps.csv is written (empty) after an unstable settling phase"
    );
}

#[test]
fn an_unstable_run_exits_with_code_3_and_keeps_its_outputs() {
    // A runaway limit far below the speeds of a collapsing column: the guard must stop the run.
    let (code, msg, out) = run_runaway(
        "runaway",
        r#""output": {"frame_interval": 0.01, "snapshot_interval": 0.01},"#,
    );
    assert_eq!(code, 3, "{msg}");
    assert!(msg.contains("unstable") && msg.contains("runaway"), "{msg}");
    let steps = std::fs::read_to_string(out.join("steps.csv")).expect("steps.csv is flushed");
    // Free fall reaches 0.5 m/s after about 0.05 s: dozens of 1 ms steps must be on disk.
    assert!(
        steps.lines().count() > 20,
        "steps.csv has {} lines",
        steps.lines().count()
    );
    for f in [
        "steps.parquet",
        "residuals.parquet",
        "particles.parquet",
        "runaway.rrd",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{f} missing or empty after an unstable run");
    }
}

#[test]
fn geometry_that_cannot_be_meant_is_an_error_or_a_warning() {
    let good_box = r#"{"shape": {"box": {"min": [0.2, 0.0], "max": [0.4, 0.1]}}, "porosity": 0.5, "solid_density": 900}"#;
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "overlapping_fluid_blocks",
            variant(
                "[{\"min\": [0.0, 0.0], \"max\": [0.2, 0.2]}]",
                "[{\"min\": [0.0, 0.0], \"max\": [0.2, 0.2]}, {\"min\": [0.1, 0.1], \"max\": [0.3, 0.3]}]",
            ),
            "`fluid_blocks[1]`: overlaps fluid_blocks[0]",
        ),
        (
            "overlapping_porous_bodies",
            with_fields(&format!(
                "\"porous_bodies\": [{good_box}, {}]",
                good_box.replace("[0.2, 0.0]", "[0.3, 0.0]").replace("[0.4, 0.1]", "[0.38, 0.1]")
            )),
            "`porous_bodies[1]`: overlaps porous_bodies[0]",
        ),
    ];
    expect_all_rejected(&cases);
    // Blocks and bodies that only meet at a face are fine.
    expect_accepted(
        "touching_fluid_blocks",
        &variant(
            "[{\"min\": [0.0, 0.0], \"max\": [0.2, 0.2]}]",
            "[{\"min\": [0.0, 0.0], \"max\": [0.2, 0.2]}, {\"min\": [0.2, 0.0], \"max\": [0.3, 0.2]}]",
        ),
    );
    expect_accepted(
        "touching_porous_bodies",
        &with_fields(&format!(
            "\"porous_bodies\": [{good_box}, {}]",
            good_box
                .replace("[0.2, 0.0]", "[0.2, 0.1]")
                .replace("[0.4, 0.1]", "[0.4, 0.2]")
        )),
    );
    // Water with no container: accepted with a warning naming the block.
    let path = scene_file(
        "no_container",
        &variant(
            "\"boundaries\": [{\"tank\": {\"min\": [0.0, 0.0], \"max\": [0.4, 0.4], \"open_top\": true}}]",
            "\"boundaries\": []",
        ),
    );
    let (code, msg) = porous(&["check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{msg}");
    assert!(
        msg.contains("warning: fluid_blocks[0]: nothing is under it"),
        "{msg}"
    );
    let (code, msg) = porous(&["check", scene_file("in_tank", GOOD).to_str().unwrap()]);
    assert_eq!(code, 0, "{msg}");
    assert!(!msg.contains("nothing is under it"), "{msg}");
}

#[test]
fn a_scene_too_large_for_memory_is_refused_before_allocating() {
    // 0.8 m³ of water at r = 1.35 mm: about 4e7 particles, below the particle cap.
    let big = r#"{"dim": 3, "particle_radius": 0.00135, "end_time": 0.01,
      "fluid_blocks": [{"min": [0, 0, 0], "max": [1.0, 1.0, 0.8]}],
      "boundaries": [{"tank": {"min": [0, 0, 0], "max": [1.0, 1.0, 1.0], "open_top": true}}]}"#;
    let path = scene_file("forty_million", big);
    let p = path.to_str().unwrap();
    let out = path.with_extension("out");
    for args in [
        vec!["check", p, "--max-memory", "4G"],
        vec![
            "run",
            p,
            "--no-rrd",
            "--out",
            out.to_str().unwrap(),
            "--max-memory",
            "4G",
        ],
    ] {
        let (code, msg) = porous(&args);
        assert_eq!(code, 2, "{args:?}: {msg}");
        assert!(
            !msg.contains("panicked") && !msg.contains("memory allocation"),
            "{msg}"
        );
        assert!(msg.contains("more than 4.00 GiB (--max-memory)"), "{msg}");
        assert!(msg.contains("particle_radius"), "{msg}");
    }
    let (code, msg) = porous(&["check", p, "--max-memory", "a lot"]);
    assert_eq!(code, 2, "{msg}");
    assert!(msg.contains("--max-memory"), "{msg}");
    // The good scene fits in 4 GiB.
    let (code, msg) = porous(&[
        "check",
        scene_file("small", GOOD).to_str().unwrap(),
        "--max-memory",
        "4G",
    ]);
    assert_eq!(code, 0, "{msg}");
    assert!(msg.contains("memory estimate"), "{msg}");
}
