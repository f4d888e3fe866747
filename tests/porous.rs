//! The porous model: sampling and masses, Eq. 3/4/12, momentum balance of the coupling forces, buoyancy.

use porous_sph::math::{Real, Vector};
use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;

/// A 2D tank `[0, 0.4] × [0, 0.6]` with water up to `water` and one porous box.
fn submerged_block_2d(r: Real, porosity: Real, saturated: bool, water: Real, end: Real) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": {end},
        "time_step": {{"cfl": {{"number": 0.4, "min_dt": 1e-6, "max_dt": 0.002}}}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.5}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.4, {water}]}}],
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.1, 0.1], "max": [0.3, 0.3]}}}},
            "porosity": {porosity}, "solid_density": 2000.0, "drag": 20.0, "saturated": {saturated}}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.4, 0.6], "open_top": true}}}}]
    }}"#
    ))
    .unwrap()
}

#[test]
fn solid_masses_and_volumes_follow_the_sampling_rules() {
    let scene = submerged_block_2d(0.01, 0.3, false, 0.05, 0.1);
    let sim = Simulation::<2>::from_scene(&scene).unwrap();
    let s = sim.solid();
    let body = &sim.bodies()[0];
    // 10 × 10 lattice points in the 0.2 m box; volume (pores included) = the box area to the lattice-sum factor.
    assert_eq!(s.len(), 100);
    assert!(
        (body.volume - 0.04).abs() < 0.002 * 0.04,
        "volume {}",
        body.volume
    );
    for k in 0..s.len() {
        assert_eq!(s.mass[k], (1.0 - 0.3) * 2000.0 * s.volume[k]);
    }
    // Eq. 3 at an interior particle: the bulk density (1 − φ) ρ_s⁰ (Σ_l V_l W_kl = 1 inside).
    let centre = (0..s.len())
        .min_by(|&a, &b| {
            let d = |k: usize| (s.position[k] - Vector::<2>::new(0.2, 0.2)).norm();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    assert!((s.density[centre] / (0.7 * 2000.0) - 1.0).abs() < 1e-9);
    // No fluid is sampled inside a dry body: the block's points are left out of the fluid block.
    let inside = sim
        .fluid()
        .position
        .iter()
        .filter(|x| body.shape.contains(*x))
        .count();
    assert_eq!(inside, 0);
}

#[test]
fn saturation_is_zero_dry_and_one_when_the_pores_are_full() {
    // Dry: water only below the block.
    let mut sim =
        Simulation::<2>::from_scene(&submerged_block_2d(0.01, 0.8, false, 0.05, 0.1)).unwrap();
    sim.update_neighbors();
    sim.update_densities();
    assert!(sim.solid().saturation.iter().all(|&s| s == 0.0));
    // Saturated and submerged: after the water settles the pores are full.
    let mut sim =
        Simulation::<2>::from_scene(&submerged_block_2d(0.01, 0.8, true, 0.45, 0.5)).unwrap();
    while sim.time() < 0.5 {
        sim.step().unwrap();
    }
    let s = &sim.solid().saturation;
    let full = s.iter().filter(|&&x| x >= 0.99).count();
    assert!(
        full as Real >= 0.95 * s.len() as Real,
        "{full} of {} saturated",
        s.len()
    );
}

#[test]
fn fluid_in_a_saturated_block_is_at_rest_density_and_no_particle_is_lost() {
    for porosity in [0.5, 0.8] {
        let mut sim =
            Simulation::<2>::from_scene(&submerged_block_2d(0.01, porosity, true, 0.45, 1.0))
                .unwrap();
        let n0 = sim.fluid().len();
        let m0: Real = sim.fluid().mass.iter().sum();
        while sim.time() < 1.0 {
            sim.step().unwrap();
        }
        let f = sim.fluid();
        assert_eq!(f.len(), n0);
        let mut ids = f.id.clone();
        ids.sort();
        assert_eq!(ids, (0..n0 as u32).collect::<Vec<_>>());
        assert_eq!(f.mass.iter().sum::<Real>(), m0);
        // Eq. 4 inside the block, away from its surface (2H): the pressure solve holds it at ρ_f⁰.
        let h = sim.kernel().support();
        let deep: Vec<Real> = (0..f.len())
            .filter(|&i| (0..2).all(|d| (f.position[i][d] - 0.2).abs() < 0.1 - h))
            .map(|i| f.density[i] / 1000.0 - 1.0)
            .collect();
        assert!(!deep.is_empty());
        let mean = deep.iter().sum::<Real>() / deep.len() as Real;
        assert!(
            mean.abs() < 5e-3,
            "φ = {porosity}: mean Eq. 4 deviation {mean}"
        );
    }
}

#[test]
fn a_fixed_saturated_submerged_block_feels_archimedes_buoyancy() {
    // Still water needs a tight pressure tolerance (velocity noise ≈ tolerance · L / Δt, see water_column_study).
    let porosity = 0.8;
    let mut scene = submerged_block_2d(0.01, porosity, true, 0.45, 4.0);
    scene.pressure_solver.tolerance = 1e-6;
    scene.pressure_solver.max_iterations = 2000;
    scene.fluid.viscosity = 1.0;
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    let expected: Real = 1000.0
        * 9.81
        * (0..sim.solid().len())
            .map(|k| sim.solid().skeleton_volume(k))
            .sum::<Real>();
    let (mut lift, mut drag) = (Vec::new(), Vec::new());
    while sim.time() < 4.0 {
        let st = sim.step().unwrap();
        if sim.time() > 3.0 {
            lift.push(st.bodies[0].buoyancy[1]);
            drag.push(st.bodies[0].drag[1]);
        }
    }
    let mean = |v: &[Real]| v.iter().sum::<Real>() / v.len() as Real;
    let (lift, drag) = (mean(&lift), mean(&drag));
    // Eq. 17: the pressure force on the skeleton is Archimedes' ρ_f⁰ g Σ (1 − φ) V.
    assert!(
        (lift / expected - 1.0).abs() < 0.05,
        "buoyancy {lift:.4} N/m, Archimedes {expected:.4} N/m (ratio {:.4})",
        lift / expected
    );
    // Still water drags nothing: the residual drag is a small fraction of the buoyancy.
    assert!(drag.abs() < 0.05 * expected, "drag {drag:.4} N/m at rest");
}
