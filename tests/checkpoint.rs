//! A run continued from a checkpoint is the uninterrupted run, bit for bit: in 2D and 3D, with fluid, an elastic
//! porous body (adhesion, skeleton viscosity, wall friction) and a rigid porous body, under CFL time stepping.
//!
//! In process: the state after the resumed steps is compared byte for byte with the uninterrupted run's (both
//! serialized the way a checkpoint stores them), and every step's statistics (all but the timings) are equal.
//! `porous run --resume` after a SIGTERM is tested in `tests/resume.rs`.

mod common;

use common::{temp_dir, SCENE_2D, SCENE_3D};
use porous_sph::checkpoint::{self, OutputClocks};
use porous_sph::scene::Scene;
use porous_sph::solver::{Simulation, StepStats};

/// The scenes of the resume test, under CFL time stepping (the step length is part of the state).
fn scene(json: &str) -> Scene {
    let cfl = r#""time_step": { "cfl": { "number": 0.4, "min_dt": 1e-6, "max_dt": 0.002 } }"#;
    let text = json.replace(r#""time_step": { "fixed": 0.001 }"#, cfl);
    assert!(text.contains("cfl"));
    Scene::from_json(&text).unwrap()
}

/// What of a step's statistics must repeat exactly: everything but the wall-clock timings.
fn comparable(s: &StepStats) -> String {
    let mut s = s.clone();
    s.timing = Default::default();
    if let Some(cg) = s.velocity.as_mut() {
        cg.timing = Default::default();
    }
    format!("{s:?}")
}

fn state_bytes<const D: usize>(sim: &Simulation<D>) -> Vec<u8> {
    rmp_serde::to_vec(sim).expect("serialize")
}

fn steps<const D: usize>(sim: &mut Simulation<D>, n: usize) -> Vec<String> {
    (0..n)
        .map(|_| comparable(&sim.step().expect("stable")))
        .collect()
}

fn resume_is_bit_identical<const D: usize>(name: &str, json: &str, before: usize, after: usize) {
    let scene = scene(json);
    let dir = temp_dir(&format!("checkpoint_{name}"));
    let mut sim = Simulation::<D>::from_scene(&scene).unwrap();
    assert!(
        sim.elastic().is_some(),
        "{name}: the scene has an elastic body"
    );
    steps(&mut sim, before);
    let clocks = OutputClocks::default();
    let path = checkpoint::write(&dir, &scene, &sim, &clocks).unwrap();
    assert!(!dir.join(format!("{}.partial", checkpoint::FILE)).exists());
    let uninterrupted = steps(&mut sim, after);

    let (header, mut resumed) = checkpoint::read::<D>(&path, &scene).unwrap();
    assert_eq!(header.step, before as u64);
    assert_eq!(header.outputs, clocks);
    let continued = steps(&mut resumed, after);
    for (k, (a, b)) in uninterrupted.iter().zip(&continued).enumerate() {
        assert_eq!(a, b, "{name}: step {} after the checkpoint differs", k + 1);
    }
    assert!(
        state_bytes(&sim) == state_bytes(&resumed),
        "{name}: the final states differ"
    );
    assert!(
        sim.time() > 0.0 && resumed.step_count() == (before + after) as u64,
        "{name}: ran"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_is_bit_identical_in_2d() {
    resume_is_bit_identical::<2>("2d", SCENE_2D, 40, 40);
}

#[test]
fn resume_is_bit_identical_in_3d() {
    resume_is_bit_identical::<3>("3d", SCENE_3D, 25, 25);
}

#[test]
fn a_checkpoint_of_another_scene_is_refused_with_the_field_named() {
    let scene = scene(SCENE_2D);
    let dir = temp_dir("checkpoint_other");
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    steps(&mut sim, 2);
    let path = checkpoint::write(&dir, &scene, &sim, &OutputClocks::default()).unwrap();
    let longer = Scene {
        end_time: 5.0,
        ..scene.clone()
    };
    assert!(
        checkpoint::read::<2>(&path, &longer).is_ok(),
        "end_time may change"
    );
    let finer = Scene {
        particle_radius: 0.008,
        ..scene.clone()
    };
    let err = format!("{:#}", checkpoint::read::<2>(&path, &finer).err().unwrap());
    assert!(err.contains("`particle_radius`"), "{err}");
    let err = format!("{:#}", checkpoint::read::<3>(&path, &scene).err().unwrap());
    assert!(err.contains("2D run"), "{err}");
    std::fs::write(&path, b"not a checkpoint").unwrap();
    let err = format!("{:#}", checkpoint::read::<2>(&path, &scene).err().unwrap());
    assert!(err.contains("not a readable checkpoint"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
