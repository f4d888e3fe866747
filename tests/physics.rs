//! Conservation, rest, determinism and wall tightness of the fluid core.

use porous_sph::math::{Real, Vector};
use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;

fn dam_break_2d(r: Real) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": 1.0,
        "time_step": {{"cfl": {{"number": 0.4, "min_dt": 1e-6, "max_dt": 0.002}}}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.2, 0.4]}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.6, 0.5], "open_top": true}}}}]
    }}"#
    ))
    .unwrap()
}

#[test]
fn mass_and_particles_are_conserved_exactly() {
    let scene = dam_break_2d(0.01);
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    let total = |s: &Simulation<2>| s.fluid().mass.iter().sum::<Real>();
    let m0 = total(&sim);
    let n0 = sim.fluid().len();
    for _ in 0..200 {
        sim.step().unwrap();
    }
    assert_eq!(sim.fluid().len(), n0);
    let mut ids = sim.fluid().id.clone();
    ids.sort();
    assert_eq!(
        ids,
        (0..n0 as u32).collect::<Vec<_>>(),
        "ids must survive re-sorting"
    );
    // Masses are never changed, only permuted: the sum in id order is bit-identical.
    let mut by_id = vec![0.0; n0];
    for (k, &id) in sim.fluid().id.iter().enumerate() {
        by_id[id as usize] = sim.fluid().mass[k];
    }
    assert_eq!(by_id.iter().sum::<Real>().to_bits(), m0.to_bits());
}

#[test]
fn fluid_never_leaks_through_the_tank_walls() {
    let scene = dam_break_2d(0.01);
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    // Wall faces: the tank's box, moved outwards by the sampling offset δ (scene::wall_offset).
    let delta = porous_sph::scene::wall_offset(sim.kernel(), 0.01);
    // The surge hits the far wall at about t = 0.25 s; run past the splash.
    while sim.time() < 0.8 {
        sim.step().unwrap();
        for x in &sim.fluid().position {
            // The tank is open: spray above the walls' top (y = 0.5) may pass over them; below it, a particle
            // beyond a face has gone through the wall.
            let inside_walls = x[0] > -delta && x[0] < 0.6 + delta && x[1] > -delta;
            assert!(
                inside_walls || x[1] > 0.5,
                "particle at {x:?} left the tank at t = {}",
                sim.time()
            );
        }
    }
}

/// Settling time of the resting boxes at the settling viscosity (1 Pa·s, the default), per dimension: long enough
/// for the packing to find a stable arrangement (measured, see the comment above the tests).
fn settle_time(dim: usize) -> Real {
    if dim == 2 {
        12.0
    } else {
        40.0
    }
}

/// Pressure tolerance of the resting boxes. A solve stopped at tolerance `ε` leaves a velocity error of about
/// `ε L / Δt` (the `water_column_study` derivation), so staying within `1e-3 √(g L)` needs
/// `ε ≲ 1e-3 √(g L) Δt / L`: 1.1e-5 for the 2D box (L = 0.3 m, Δt ≤ 2 ms), 1.3e-5 in 3D. 1e-6 keeps a factor 10.
const REST_TOLERANCE: Real = 1e-6;

/// A box of water of side `size` in an open tank, water's default viscosity (0.01 Pa·s), settled first.
fn rest_scene<const D: usize>(r: Real, size: Real) -> Scene {
    let v = |x: Real| vec![x; D];
    let mut tank_max = v(size);
    tank_max[D - 1] = 1.5 * size;
    let text = serde_json::json!({
        "dim": D, "particle_radius": r, "end_time": 1.0,
        "time_step": {"cfl": {"number": 0.4, "min_dt": 1e-6, "max_dt": 0.002}},
        "pressure_solver": {"tolerance": REST_TOLERANCE, "max_iterations": 2000},
        "settle": {"time": settle_time(D)},
        "fluid_blocks": [{"min": v(0.0), "max": v(size)}],
        "boundaries": [{"tank": {"min": v(0.0), "max": tank_max, "open_top": true}}]
    });
    Scene::from_json(&text.to_string()).unwrap()
}

/// Settles the box, then runs it for `time` seconds at water's viscosity: the largest speed over the whole window
/// must stay below `1e-3 √(g L)`, every pressure solve must converge, and the centre of mass must not drift further
/// than water at that speed limit would carry it.
fn stays_at_rest<const D: usize>(r: Real, size: Real, time: Real) {
    let mut sim = Simulation::<D>::from_scene(&rest_scene::<D>(r, size)).unwrap();
    let settled = sim.settle().unwrap().expect("the scene settles");
    assert_eq!((sim.time(), sim.step_count()), (0.0, 0));
    assert_eq!(
        sim.settings().viscosity,
        0.01,
        "settling restores the viscosity"
    );
    let centre = |sim: &Simulation<D>| {
        let x = &sim.fluid().position;
        x.iter().fold(Vector::<D>::zeros(), |a, p| a + p) / x.len() as Real
    };
    let start = centre(&sim);
    let limit = 1e-3 * (9.81 * size).sqrt();
    let mut fastest: Real = 0.0;
    while sim.time() < time {
        let s = sim.step().unwrap();
        fastest = fastest.max(s.max_speed);
        assert!(
            s.pressure.converged && s.pressure.density_error_avg <= REST_TOLERANCE,
            "pressure solve at t = {} did not reach the tolerance",
            s.time
        );
    }
    eprintln!(
        "{D}D box at rest: {} m/s after settling ({} steps, peak kinetic energy {:.3e}), largest {fastest:.3e} m/s over {time} s (limit {limit:.3e})",
        settled.max_speed, settled.steps, settled.peak_kinetic_energy
    );
    assert!(
        fastest < limit,
        "{D}D water at rest moves at up to {fastest} m/s (limit {limit}; {} m/s after settling)",
        settled.max_speed
    );
    let drift = (centre(&sim) - start).norm();
    assert!(
        drift < limit * time,
        "{D}D water at rest drifts {drift} m in {time} s (limit {})",
        limit * time
    );
}

// A box of water sampled on the square lattice and released is not at rest: for the cubic spline at H = 4r the
// compressed square lattice is an unstable equilibrium. Linearised at uniform pressure p, the symmetric pressure
// force gives a particle displaced by δ e^{ik·x} the stiffness −(2 p m/ρ²) Σ_j (1 − cos k·x_j) ∇∇W(x_j) on the
// displacements that keep the density (the pressure removes the others). For the mode k = (π/Δx, 0), alternate
// columns sliding vertically against each other, the tangential term W'/r < 0 of the left and right neighbours
// outweighs the diagonals: −0.21 σ/h⁴ (W = σ w(r/h), h = Δx), a growth rate of about 38 /s at the bottom of a 0.3 m
// column (e-fold 26 ms; measured: the kinetic energy doubles every ~30 ms and saturates at ~0.1 J/m by 0.3 s). The
// same analysis over the whole Brillouin zone (`tests/lattice_stability.rs`, at the sampling density, smallest
// eigenvalue of the stiffness on density-keeping displacements in units of W(0)/Δx²): square −0.213, simple cubic
// −0.426, body-centred cubic −0.337, face-centred cubic −0.041, all unstable; only the 2D hexagonal lattice is
// stable (≥ 0), and it does not meet flat walls sampled on the square lattice without defects (a hexagonal start
// releases more energy than the square one). Two things then keep released water moving: at water's viscosity the
// rearrangement's energy takes hundreds of seconds to dissipate, and a pressure solve stopped at tolerance ε
// leaves a velocity error of about ε L/Δt (the default 5e-4 gives 0.1-0.2 m/s in these boxes, also with the
// Wendland C2 kernel, whose square lattice is stable, and from the hexagonal lattice).
// So "at rest" here means what it does physically: the box first settles into its own packing (the scene's
// `settle` phase at 1 Pa·s: 12 s in 2D, 40 s in 3D), and the solver runs at the tolerance the speed limit asks for
// (1e-6, see `REST_TOLERANCE`). Measured on this scene: 2D largest speed over the window
// at 0.01 Pa·s 5.6e-4 and 7.6e-4 m/s (1 s and 3 s; limit 1.7e-3), boxes of 0.28 and 0.32 m 4.9e-4 and 5.8e-4.
// Shorter or damped settling stops in packings that are still unstable: 8 s gave 3.0e-3 m/s over the window, a
// velocity friction of 20 /s in place of the viscosity (12 s) 2.8e-3 m/s (a friction slows the descent into a
// stable packing as much as the motion), and lowering the viscosity towards 0.01 Pa·s during the phase left
// 1-2e-2 m/s.
#[test]
fn a_box_of_water_at_rest_stays_at_rest_2d() {
    stays_at_rest::<2>(0.01, 0.3, 1.0);
}

// In 3D the rearrangement takes longer (the simple cubic lattice is more unstable than the square one, −0.426
// against −0.213): after 12-20 s at 1 Pa·s the largest speed was still 1.4e-3 to 9e-3 m/s in 4 of 6 runs (boxes of
// 0.24 and 0.26 m; 0.3-3 Pa·s), and those packings then moved at 2.1e-3 to 1.7e-2 m/s over 0.5 s (limit 1.5e-3).
// After 40 s: 3.7e-4 (0.24 m, over 0.5 s and 1 s), 4.4e-4 (0.22 m, 1 s), 6.0e-4 (0.26 m), 4.7e-4 (0.28 m),
// against limits of 1.5-1.7e-3; 30 s at 0.5 Pa·s gave 8.0e-4 and 7.7e-4.
#[test]
fn a_box_of_water_at_rest_stays_at_rest_3d() {
    stays_at_rest::<3>(0.02, 0.24, 0.5);
}

fn final_state(threads: usize) -> Vec<u64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::<2>::from_scene(&dam_break_2d(0.01)).unwrap();
        for _ in 0..60 {
            sim.step().unwrap();
        }
        let f = sim.fluid();
        f.id.iter()
            .map(|&i| i as u64)
            .chain(
                f.position
                    .iter()
                    .flat_map(|x| x.iter().map(|c| c.to_bits())),
            )
            .chain(
                f.velocity
                    .iter()
                    .flat_map(|x| x.iter().map(|c| c.to_bits())),
            )
            .chain(f.pressure.iter().map(|p| p.to_bits()))
            .collect()
    })
}

#[test]
fn results_are_identical_run_to_run_and_across_thread_counts() {
    let a = final_state(2);
    let b = final_state(2);
    assert!(a == b, "two runs with 2 threads differ");
    let c = final_state(1);
    assert!(a == c, "1 and 2 threads differ");
}

/// Predicted relative density change `Δt Σ_j m_j (v_i − v_j)·∇W_ij / ρ⁰` of each fluid particle of a scene without
/// walls, computed here from the velocities and the cached kernel gradients.
fn density_change(sim: &Simulation<2>, dt: Real) -> Vec<Real> {
    let f = sim.fluid();
    let list = sim.fluid_neighbors();
    let rho0 = sim.settings().rest_density;
    (0..f.len())
        .map(|i| {
            let div: Real = list
                .gradients(i)
                .map(|(j, g)| f.mass[j] * (f.velocity[i] - f.velocity[j]).dot(&g))
                .sum();
            dt * div / rho0
        })
        .collect()
}

#[test]
fn the_divergence_free_solve_removes_compression_and_conserves_momentum() {
    // A free blob of water (no walls, no gravity) with random velocities of ±0.5 m/s.
    let tolerance = 1e-5;
    let text = serde_json::json!({
        "dim": 2, "particle_radius": 0.01, "end_time": 1.0, "time_step": {"fixed": 0.001},
        "gravity": [0.0, 0.0],
        "pressure_solver": {"divergence_tolerance": tolerance, "max_iterations": 2000},
        "fluid_blocks": [{"min": [0.0, 0.0], "max": [0.3, 0.3], "velocity_noise": 0.5}],
    });
    let scene = Scene::from_json(&text.to_string()).unwrap();
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    let dt = 1e-3;
    sim.update_neighbors();
    sim.update_densities();
    let momentum = |sim: &Simulation<2>| {
        let f = sim.fluid();
        f.velocity
            .iter()
            .zip(&f.mass)
            .fold(Vector::<2>::zeros(), |p, (v, m)| p + v * *m)
    };
    // Compression counts wherever it happens; expansion only where the solve has a pressure to pull with
    // (pressures are clamped at 0, so a particle with p = 0 may keep expanding: the free surface).
    let error = |sim: &Simulation<2>| {
        let d = density_change(sim, dt);
        let p = &sim.fluid().divergence_pressure;
        d.iter()
            .zip(p)
            .map(|(d, p)| if *p > 0.0 { d.abs() } else { d.max(0.0) })
            .sum::<Real>()
            / d.len() as Real
    };
    let before = error(&sim);
    let p0 = momentum(&sim);
    let stats = sim
        .solve_divergence(dt)
        .expect("the scene enables the solve");
    let after = error(&sim);
    let p1 = momentum(&sim);
    assert!(stats.converged, "{stats:?}");
    // The noise compresses the blob at about 0.5 m/s over a spacing: far above the tolerance before the solve.
    assert!(
        before > 100.0 * tolerance,
        "the test needs compression to remove: {before:e}"
    );
    assert!(
        after <= tolerance * (1.0 + 1e-9),
        "average density change after the solve {after:e} > tolerance {tolerance:e} (before {before:e})"
    );
    // Antisymmetric pair forces: the total momentum does not change (rounding only).
    let scale: Real = sim.fluid().mass.iter().sum::<Real>() * 0.5;
    assert!(
        (p1 - p0).norm() <= 1e-12 * scale,
        "momentum changed by {} (scale {scale})",
        (p1 - p0).norm()
    );
}
