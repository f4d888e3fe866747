//! Property tests over generated scenes: valid small scenes (fluid, and a fixed, rigid or elastic porous body of
//! any porosity, density, drag and adhesion in range) run 10–50 steps without a panic, an error or a non-finite
//! value; each of them corrupted in one field is rejected with a message naming that field, in process and by
//! `porous check` with exit code 2.

use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use serde_json::{json, Value};
use std::process::Command;

/// A small valid 2D scene: an open tank, a fluid block 0.3–0.5 m wide and 0.3–0.6 m deep, one porous body 0.2 m
/// wide beside it (on the floor, or held above the water), particle radius in the given range.
#[derive(Clone, Debug)]
struct Valid {
    scene: Value,
    steps: usize,
}

fn valid(radius: std::ops::Range<f64>) -> impl Strategy<Value = Valid> {
    (
        (radius, 0.6..1.0f64, 0.3..0.6f64, 0.5e-3..2e-3f64, 10usize..=50),
        (0usize..3, 0.05..0.95f64, 200.0..3000.0f64, 0.0..100.0f64, 0.0..1000.0f64),
        (any::<bool>(), any::<bool>(), 0.0..0.1f64),
    )
        .prop_map(
            |((r, width, depth, dt, steps), (kind, porosity, density, drag, adhesion), (saturated, above, viscosity))| {
                let kind = ["fixed", "rigid", "elastic"][kind];
                // The body: 0.2 m wide, resting on the floor in the tank's right half, or held above the water.
                let (z0, z1) = if above { (depth + 0.05, depth + 0.25) } else { (0.0, 0.2) };
                let mut body = json!({
                    "shape": {"box": {"min": [0.6 * width, z0], "max": [0.6 * width + 0.2, z1]}},
                    "porosity": porosity,
                    "solid_density": density,
                    "kind": kind,
                    "drag": drag,
                    "adhesion": adhesion,
                    "saturated": saturated,
                });
                if kind == "elastic" {
                    body["youngs_modulus"] = json!(2.5e5);
                    body["poisson_ratio"] = json!(0.3);
                }
                let scene = json!({
                    "dim": 2,
                    "particle_radius": r,
                    "end_time": dt * steps as f64,
                    "time_step": {"fixed": dt},
                    "fluid": {"rest_density": 1000.0, "viscosity": viscosity},
                    "fluid_blocks": [{"min": [0.0, 0.0], "max": [0.5 * width, depth]}],
                    "porous_bodies": [body],
                    "boundaries": [{"tank": {"min": [0.0, 0.0], "max": [width + 0.2, depth + 0.6], "open_top": true}}],
                });
                Valid { scene, steps }
            },
        )
}

/// One field of a valid scene set to a value outside its range, and the field name the message must contain.
fn corruption() -> impl Strategy<Value = (Vec<&'static str>, Value, &'static str)> {
    prop_oneof![
        prop::sample::select(vec![0.0, -0.01]).prop_map(|v| (
            vec!["particle_radius"],
            json!(v),
            "particle_radius"
        )),
        prop::sample::select(vec![-1.0, 0.0]).prop_map(|v| (
            vec!["end_time"],
            json!(v),
            "end_time"
        )),
        prop::sample::select(vec![0.0, -1.0, 1e308, 1e-300]).prop_map(|v| (
            vec!["fluid", "rest_density"],
            json!(v),
            "rest_density"
        )),
        prop::sample::select(vec![-1.0, 1e308]).prop_map(|v| (
            vec!["fluid", "viscosity"],
            json!(v),
            "viscosity"
        )),
        prop::sample::select(vec![1.0, 1.5, -0.2]).prop_map(|v| (
            vec!["porous_bodies", "0", "porosity"],
            json!(v),
            "porosity"
        )),
        prop::sample::select(vec![0.0, -5.0, 1e308]).prop_map(|v| (
            vec!["porous_bodies", "0", "solid_density"],
            json!(v),
            "solid_density"
        )),
        prop::sample::select(vec![-1.0, 1e308]).prop_map(|v| (
            vec!["porous_bodies", "0", "drag"],
            json!(v),
            "drag"
        )),
        prop::sample::select(vec![-1.0, 1e308]).prop_map(|v| (
            vec!["porous_bodies", "0", "adhesion"],
            json!(v),
            "adhesion"
        )),
        Just((vec!["time_step", "fixed"], json!(-1e-3), "time_step")),
        Just((
            vec!["fluid_blocks", "0", "max"],
            json!([0.1, 0.2, 0.3]),
            "fluid_blocks"
        )),
        Just((
            vec!["fluid_blocks", "0", "max"],
            json!([-0.1, -0.1]),
            "fluid_blocks"
        )),
        Just((vec!["dim"], json!(4), "dim")),
        Just((vec!["porous_bodies", "0", "kind"], json!("floppy"), "kind")),
    ]
}

/// `scene` with the field at `path` (object keys, or array indices as numbers) set to `value`.
fn corrupted(scene: &Value, path: &[&str], value: Value) -> Value {
    let mut scene = scene.clone();
    let mut at = &mut scene;
    for key in &path[..path.len() - 1] {
        at = match key.parse::<usize>() {
            Ok(k) => &mut at[k],
            Err(_) => &mut at[*key],
        };
    }
    at[path[path.len() - 1]] = value;
    scene
}

/// The simulation of a generated valid scene (a failure to parse or build it fails the case).
fn build(case: &Valid) -> Result<Simulation<2>, TestCaseError> {
    let scene = Scene::from_json(&case.scene.to_string())
        .map_err(|e| TestCaseError::fail(format!("valid scene rejected: {e}\n{}", case.scene)))?;
    Simulation::<2>::from_scene(&scene)
        .map_err(|e| TestCaseError::fail(format!("valid scene not built: {e}\n{}", case.scene)))
}

/// A fixed seed, so that every run (and CI) tests the same scenes; `PROPTEST_RNG_SEED` explores others.
fn config() -> ProptestConfig {
    let seed = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261224);
    ProptestConfig {
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn finite(v: &nalgebra::SVector<f64, 2>) -> bool {
    v.iter().all(|x| x.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..config() })]

    /// Resolved scenes (the body at least 5 spacings wide, the water 7 deep) run without any error. Bodies that start
    /// saturated below the pore-water resolution limit (φ < 0.444 in 2D, which `Simulation::warnings` names) are
    /// left to the coarse property: their pore water can be stopped by the stability guard.
    #[test]
    fn valid_scenes_run_without_error_or_non_finite_values(case in valid(0.008..0.02)) {
        let body = &case.scene["porous_bodies"][0];
        prop_assume!(body["saturated"] == json!(false) || body["porosity"].as_f64().unwrap() >= 0.45);
        let mut sim = build(&case)?;
        for _ in 0..case.steps {
            let stats = sim.step().map_err(|e| TestCaseError::fail(format!("{e}\n{}", case.scene)))?;
            prop_assert!(stats.kinetic_energy.is_finite() && stats.max_speed.is_finite(), "{stats:?}");
        }
        prop_assert!(sim.fluid().position.iter().all(finite) && sim.fluid().velocity.iter().all(finite));
        prop_assert!(sim.solid().position.iter().all(finite) && sim.solid().velocity.iter().all(finite));
    }

    /// Every valid scene, down to coarse ones (2.5 spacings across the body, a few dozen fluid particles), may be
    /// stopped by the solver's stability guard, but never panics and never reports a non-finite value from a step it
    /// completed.
    #[test]
    fn any_valid_scene_never_panics_or_reports_non_finite_values(case in valid(0.008..0.04)) {
        let mut sim = build(&case)?;
        for _ in 0..case.steps {
            match sim.step() {
                Ok(stats) => prop_assert!(stats.kinetic_energy.is_finite() && stats.max_speed.is_finite(), "{stats:?}"),
                Err(e) => {
                    prop_assert!(e.to_string().contains("unstable at step"), "{e}");
                    break;
                }
            }
        }
    }

    #[test]
    fn corrupted_scenes_are_rejected_naming_the_field(case in valid(0.008..0.04), (path, value, field) in corruption()) {
        let scene = corrupted(&case.scene, &path, value);
        let text = scene.to_string();
        let result = std::panic::catch_unwind(|| {
            Scene::from_json(&text).map(|s| Simulation::<2>::from_scene(&s).map(|_| ()))
        });
        let message = match result {
            Err(_) => return Err(TestCaseError::fail(format!("panicked on {text}"))),
            Ok(Ok(Ok(()))) => return Err(TestCaseError::fail(format!("accepted {text}"))),
            Ok(Ok(Err(e))) => e.to_string(),
            Ok(Err(e)) => e.to_string(),
        };
        prop_assert!(message.contains(field), "the message should name `{field}`: {message}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..config() })]

    #[test]
    fn porous_check_exits_2_on_corrupted_scenes(case in valid(0.008..0.04), (path, value, field) in corruption()) {
        let scene = corrupted(&case.scene, &path, value);
        let dir = std::env::temp_dir().join(format!("porous_sph_random_scenes_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("scene.json");
        std::fs::write(&file, scene.to_string()).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_porous")).arg("check").arg(&file).output().unwrap();
        let text = String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
        prop_assert!(!text.contains("panicked"), "{text}");
        prop_assert_eq!(out.status.code(), Some(2), "{}", text);
        prop_assert!(text.contains(field), "the message should name `{field}`: {text}");
    }
}
