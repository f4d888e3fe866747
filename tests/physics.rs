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

fn rest_scene<const D: usize>(r: Real, size: Real) -> Scene {
    let v = |x: Real| vec![x; D];
    let mut tank_max = v(size);
    tank_max[D - 1] = 1.5 * size;
    let text = serde_json::json!({
        "dim": D, "particle_radius": r, "end_time": 1.0, "time_step": {"fixed": 0.001},
        "fluid_blocks": [{"min": v(0.0), "max": v(size)}],
        "boundaries": [{"tank": {"min": v(0.0), "max": tank_max, "open_top": true}}]
    });
    Scene::from_json(&text.to_string()).unwrap()
}

fn stays_at_rest<const D: usize>(r: Real, size: Real, time: Real) {
    let mut sim = Simulation::<D>::from_scene(&rest_scene::<D>(r, size)).unwrap();
    let mut last = None;
    while sim.time() < time {
        last = Some(sim.step().unwrap());
    }
    let s = last.unwrap();
    let limit = 1e-3 * (9.81 * size).sqrt();
    assert!(
        s.max_speed < limit,
        "{D}D water at rest moves at {} m/s (limit {limit})",
        s.max_speed
    );
    assert!(
        s.pressure.converged && s.pressure.density_error_avg <= sim.settings().pressure.tolerance
    );
}

// Known failure, tracked in issue 2: at default settings resting water keeps 0.1-0.2 m/s of noise (2D 0.171 m/s
// at 1 s, 3D 0.109 m/s at 0.5 s on the session-10 code; re-run with `--ignored` on the session-11 code: 0.1705 and
// 0.1085 m/s, against 1e-3 √(gL) ≈ 1.7e-3 / 1.5e-3 m/s). Kept as the acceptance
// test of the fix. Diagnosis (session 11, scratch runs of this 2D scene):
// - The compressed square lattice is linearly unstable in this discretisation. Linearised at uniform pressure p,
//   the symmetric pressure force gives a particle displaced by δ e^{ik·x} the stiffness
//   −(2 p m/ρ²) Σ_j (1 − cos k·x_j) ∇∇W(x_j). The density constraint does not see the mode k = (π/Δx, 0), in
//   which alternate columns slide vertically against each other, and for the cubic spline at H = 2Δx the
//   tangential term W'/r < 0 of the left and right neighbours outweighs the diagonals: −0.21 σ/h⁴ (W = σ w(r/h),
//   h = Δx), a growth rate of about 38 /s at the bottom of this 0.3 m column (e-fold 26 ms). Measured: the kinetic energy doubles every ~30 ms from 1.6e-4 J/m and saturates at
//   ~0.1 J/m by 0.3 s, seeded at the bottom corners, the same with pressure tolerance 1e-5 or 1e-6, without the
//   density-error part of the source, without viscosity and in a closed, full box (no free surface).
// - Velocities zeroed after every step keep the lattice (7e-5 m drift in 1 s): it is an equilibrium, an unstable
//   one; released, it goes unstable within 0.2 s.
// - The hexagonal lattice is linearly stable (smallest stiffness ≥ 0 over the Brillouin zone), but a hexagonal
//   block against square-sampled walls starts out of equilibrium (0.6 J/m released at once). Naive particle
//   shifting (δx = −A Δx² ∇C after the position update, A = 0.01) made it worse (8 J/m in a closed box): the shift
//   becomes a density error that the next pressure solve turns into velocity.
// - The energy released stays as noise: at this spacing water's own viscosity damps it over ~400 s.
// - The default tolerance alone gives the same noise: settled for 4 s with μ = 1 Pa·s and tolerance 1e-6 (largest
//   speed 1e-2 m/s), then run on with the defaults (μ = 0.01 Pa·s, 5e-4), this box is back at 0.2 J/m and
//   0.16-0.19 m/s within 0.5 s: each solve leaves ~4e-4 average compression that the next turns into velocity,
//   and nothing dissipates it. So resting water at default settings needs a velocity-noise remedy (a
//   divergence-free solve as in DFSPH, or a much smaller default tolerance) as well as a stable lattice (the
//   Wendland C2 kernel at H = 4r makes the square lattice linearly stable; in a closed box at tolerance 1e-6 it
//   kept the lattice within 1 % of a spacing over 0.3 s, 2.4e-3 J/m, against 25 % and 0.1 J/m with the cubic
//   spline, but the issue fixes the cubic spline).
// - Session 12: the divergence-free solve (`pressure_solver.divergence_tolerance`, off by default) takes out the
//   tolerance noise: this 2D scene at 1 s with 1e-6 gives 0.083 m/s (0.066 J/m against 0.22), and settled first,
//   then run on at the defaults, 0.038-0.046 m/s (0.2 → 7-8e-3 J/m). The rest is the packing's own motion at
//   μ = 0.01 Pa·s: a 50 times tighter density tolerance gives the same (6.9e-3 J/m, 0.044 m/s), μ = 0.1 Pa·s
//   5.2e-3 J/m. These tests stay at the defaults and ignored until the lattice is stable.
#[test]
#[ignore = "known failure (issue 2): resting water keeps 0.1-0.2 m/s noise at default settings (see comment)"]
fn a_box_of_water_at_rest_stays_at_rest_2d() {
    stays_at_rest::<2>(0.01, 0.3, 1.0);
}

#[test]
#[ignore = "known failure (issue 2): resting water keeps 0.1-0.2 m/s noise at default settings (see comment)"]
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
