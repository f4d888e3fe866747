//! Elastic porous bodies (`kind: "elastic"`, `model::elasticity`): linear-elastic answers and bounded energy.
//! The saturation effects (Eq. 21 swelling, Eq. 22 softening) are checked by `sponge_study` (in CI), the contact
//! with moving plates in `tests/kinematic.rs`.

use porous_sph::math::Real;
use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;

/// A 2D column `[0.1, 0.2] × [0, height]` of dry porous elastic material (bulk density 1000 kg/m³: φ = 0.5,
/// ρ_s = 2000, compressible pores far from closing), ν = 0, whose two lowest rows are pinned, in an open tank
/// without fluid.
fn column_2d(r: Real, height: Real, young: Real, end: Real) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": {end},
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.0}},
        "fluid_blocks": [],
        "velocity_solver": {{"tolerance": 1e-8, "max_iterations": 500}},
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.1, 0.0], "max": [0.2, {height}]}}}},
            "porosity": 0.5, "solid_density": 2000.0, "kind": "elastic", "youngs_modulus": {young},
            "poisson_ratio": 0.0, "pinned": {{"min": [0.1, 0.0], "max": [0.2, {pin}]}}}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.3, {top}], "open_top": true}}}}]
    }}"#,
        pin = 4.0 * r,
        top = height + 0.1,
    ))
    .unwrap()
}

/// Mean vertical displacement of the particles of the top row and the kinetic energy, per step.
fn run_column<const D: usize>(scene: &Scene, height: Real) -> (Vec<Real>, Vec<Real>) {
    let up = D - 1;
    let mut sim = Simulation::<D>::from_scene(scene).unwrap();
    let r = scene.particle_radius;
    let top: Vec<usize> = (0..sim.solid().len())
        .filter(|&k| sim.solid().position[k][up] > height - 2.0 * r)
        .collect();
    let y0: Vec<Real> = top.iter().map(|&k| sim.solid().position[k][up]).collect();
    let (mut drop, mut energy) = (Vec::new(), Vec::new());
    while sim.time() < scene.end_time - 1e-9 {
        let st = sim.step().unwrap();
        let s = sim.solid();
        let mean = top
            .iter()
            .zip(&y0)
            .map(|(&k, y)| y - s.position[k][up])
            .sum::<Real>()
            / top.len() as Real;
        drop.push(mean);
        energy.push(st.kinetic_energy);
    }
    (drop, energy)
}

/// Sinking of the top row (a distance r below the free end) of a bar of density 1000 kg/m³ and modulus `young`
/// clamped at the centre of its top pinned row (y = 3r) under uniaxial stress `ρ g (L − z)`:
/// `u(z) = (ρ g / E)(L z − z²/2)` with `L = height − 3r`, `z = L − r`.
fn own_weight_shortening(young: Real, height: Real, r: Real) -> Real {
    let l = height - 3.0 * r;
    let z = l - r;
    1000.0 * 9.81 / young * (l * z - 0.5 * z * z)
}

#[test]
fn a_pinned_column_shortens_under_its_own_weight_as_linear_elasticity_predicts() {
    let (r, height, young) = (0.005, 0.5, 4.905e5);
    let (drop, _) = run_column::<2>(&column_2d(r, height, young, 2.0), height);
    let tail = &drop[drop.len() - 500..];
    let measured = tail.iter().sum::<Real>() / tail.len() as Real;
    let expected = own_weight_shortening(young, height, r);
    eprintln!("2D column: top row sank {measured:.4e} m, linear elasticity {expected:.4e} m");
    assert!(
        (measured / expected - 1.0).abs() < 0.10,
        "top row sank {measured} m, linear elasticity predicts {expected} m"
    );
}

#[test]
fn a_pinned_3d_column_shortens_under_its_own_weight_as_linear_elasticity_predicts() {
    // The 2D check in 3D: a 0.06 × 0.06 × 0.3 m column (6 × 6 × 30 particles), the two lowest layers pinned.
    let (r, height, young) = (0.005, 0.3, 2e5);
    let scene = Scene::from_json(&format!(
        r#"{{
        "dim": 3, "particle_radius": {r}, "end_time": 1.5,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.0}},
        "fluid_blocks": [],
        "velocity_solver": {{"tolerance": 1e-8, "max_iterations": 500}},
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.1, 0.1, 0.0], "max": [0.16, 0.16, {height}]}}}},
            "porosity": 0.5, "solid_density": 2000.0, "kind": "elastic", "youngs_modulus": {young},
            "poisson_ratio": 0.0, "pinned": {{"min": [0.1, 0.1, 0.0], "max": [0.16, 0.16, 0.02]}}}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.4], "open_top": true}}}}]
    }}"#
    ))
    .unwrap();
    let (drop, _) = run_column::<3>(&scene, height);
    let tail = &drop[drop.len() - 500..];
    let measured = tail.iter().sum::<Real>() / tail.len() as Real;
    let expected = own_weight_shortening(young, height, r);
    eprintln!("3D column: top layer sank {measured:.4e} m, linear elasticity {expected:.4e} m");
    assert!(
        (measured / expected - 1.0).abs() < 0.10,
        "3D top layer sank {measured} m, linear elasticity predicts {expected} m"
    );
}

#[test]
fn a_stiff_column_released_under_gravity_keeps_its_energy_bounded_for_ten_seconds() {
    // E = 5e6 Pa: axial wave speed 71 m/s, period 4L/c = 11 ms, eleven steps of 1 ms. Implicit Euler damps
    // the vibration (it never gains energy); the check is that nothing grows: no window of the last 9 s holds
    // more kinetic energy than the first second, and the column ends at rest at its static shortening.
    let (r, height, young) = (0.005, 0.2, 5e6);
    let mut scene = column_2d(r, height, young, 10.0);
    scene.velocity_solver.tolerance = 1e-6;
    let (drop, energy) = run_column::<2>(&scene, height);
    assert!(energy.iter().all(|e| e.is_finite()));
    let window = |k: usize| {
        energy[k * 1000..(k + 1) * 1000]
            .iter()
            .copied()
            .fold(0.0, Real::max)
    };
    let first = window(0);
    for k in 1..10 {
        assert!(
            window(k) <= first,
            "second {k}: {} J/m against {first} J/m",
            window(k)
        );
    }
    let expected = own_weight_shortening(young, height, r);
    let last = *drop.last().unwrap();
    assert!(
        (last / expected - 1.0).abs() < 0.10,
        "final shortening {last} m against {expected} m"
    );
}
