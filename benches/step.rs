//! Benchmarks of the fluid step on a 3D block of about 30 000 fluid particles in a tank, of the porous step with
//! the lower half of that block a saturated porous body (same space, 38 000 particles of both phases), and of the
//! reference porous scene, capillary seepage into a dry porous block standing in water (about 30 000 particles of
//! each phase, `capillary_seepage_3d_*`), with its pressure and coupled-CG iterations on their own.
//!
//! The paper's scenes (`scene::paper`: Climb and Seep at r = 0.02 m, 9 660 + 11 616 and 13 824 + 13 824 fluid +
//! elastic solid particles; Float at its own 0.025 m) are timed after 130 steps, when the water is entering the
//! bodies: the full step and the coupled CG with the elastic rows (`paper_<scene>_*`).
//!
//! Throughput is in particles (per step, or per solver iteration for the `*_10_iterations` benches: 10 × N
//! particle-iterations). Run with `cargo bench --bench step`; `--threads`-like control comes from
//! `RAYON_NUM_THREADS`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use porous_sph::scene::{paper, Scene};
use porous_sph::solver::Simulation;
use std::hint::black_box;

/// The simulation of `scene` after a few steps, so that the state (pressures, warm starts) is that of a running
/// simulation.
fn warmed_up(scene: &Scene) -> Simulation<3> {
    let mut sim = Simulation::<3>::from_scene(scene).unwrap();
    for _ in 0..5 {
        sim.step().unwrap();
    }
    sim
}

/// A 0.6 × 0.6 × 0.68 m block (r = 1 cm: 30 × 30 × 34 = 30 600 particles) in a tank twice as long.
fn block() -> Simulation<3> {
    let scene = Scene::from_json(
        r#"{
        "dim": 3, "particle_radius": 0.01, "end_time": 10.0, "time_step": {"fixed": 0.001},
        "fluid": {"rest_density": 1000.0, "viscosity": 0.01},
        "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.6, 0.6, 0.68]}],
        "boundaries": [{"tank": {"min": [0.0, 0.0, 0.0], "max": [1.2, 0.6, 1.0], "open_top": true}}]
    }"#,
    )
    .unwrap();
    warmed_up(&scene)
}

/// The same block with its lower half a fixed saturated porous body (φ = 0.5, μ_por = 10 Pa·s, α₀ = 1000):
/// 15 300 solid particles, 7 650 pore-water and 15 300 free-water particles.
fn porous_block() -> Simulation<3> {
    let scene = Scene::from_json(
        r#"{
        "dim": 3, "particle_radius": 0.01, "end_time": 10.0, "time_step": {"fixed": 0.001},
        "fluid": {"rest_density": 1000.0, "viscosity": 0.01},
        "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.6, 0.6, 0.68]}],
        "porous_bodies": [{"shape": {"box": {"min": [0.0, 0.0, 0.0], "max": [0.6, 0.6, 0.34]}},
            "porosity": 0.5, "solid_density": 1500.0, "drag": 10.0, "adhesion": 1000.0,
            "adhesion_falloff": 0.5, "saturated": true}],
        "boundaries": [{"tank": {"min": [0.0, 0.0, 0.0], "max": [1.2, 0.6, 1.0], "open_top": true}}]
    }"#,
    )
    .unwrap();
    warmed_up(&scene)
}

fn porous_benches(c: &mut Criterion) {
    let mut sim = porous_block();
    let n = (sim.fluid().len() + sim.solid().len()) as u64;
    let dt = 1e-3;
    let mut g = c.benchmark_group(format!("porous_block_3d_{n}"));
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    g.bench_function("neighbor_search", |b| {
        b.iter(|| black_box(&mut sim).update_neighbors())
    });
    g.bench_function("density_and_saturation", |b| {
        b.iter(|| black_box(&mut sim).update_densities())
    });
    g.bench_function("velocity_solve_with_coupling", |b| {
        b.iter(|| black_box(sim.solve_velocities(dt)))
    });
    g.bench_function("full_step", |b| b.iter(|| black_box(sim.step().unwrap())));
    g.finish();
}

/// Capillary seepage (the reference porous scene): a dry porous block 0.3 × 0.3 × 0.32 m (φ = 0.6, μ_por = 5 Pa·s,
/// α₀ = 500 N/m, β_cap = 0.5; 28 800 solid particles at r = 5 mm) on the floor of a 0.6 × 0.6 m tank of water
/// 0.12 m deep (32 400 fluid particles), Δt = 1 ms.
fn capillary_seepage() -> Simulation<3> {
    let scene = Scene::from_json(
        r#"{
        "dim": 3, "particle_radius": 0.005, "end_time": 10.0, "time_step": {"fixed": 0.001},
        "fluid": {"rest_density": 1000.0, "viscosity": 0.01},
        "fluid_blocks": [{"min": [0.0, 0.0, 0.0], "max": [0.6, 0.6, 0.12]}],
        "porous_bodies": [{"shape": {"box": {"min": [0.15, 0.15, 0.0], "max": [0.45, 0.45, 0.32]}},
            "porosity": 0.6, "solid_density": 1500.0, "drag": 5.0, "adhesion": 500.0,
            "adhesion_falloff": 0.5}],
        "boundaries": [{"tank": {"min": [0.0, 0.0, 0.0], "max": [0.6, 0.6, 0.4], "open_top": true}}]
    }"#,
    )
    .unwrap();
    warmed_up(&scene)
}

/// Solver iterations of `sim`'s current step, exactly `iters` of each (tolerances out of reach), in `g`.
fn iteration_benches(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    sim: &mut Simulation<3>,
    n: u64,
    velocity_name: &str,
) {
    let dt = 1e-3;
    sim.update_neighbors();
    sim.update_densities();
    for iters in [1usize, 10] {
        g.throughput(Throughput::Elements(n * iters as u64));
        let s = sim.settings_mut();
        s.pressure.min_iterations = iters;
        s.pressure.max_iterations = iters;
        s.pressure.tolerance = 0.0;
        s.velocity.max_iterations = iters;
        s.velocity.tolerance = 0.0;
        sim.solve_velocities(dt);
        g.bench_function(format!("pressure_solve_{iters}_iterations"), |b| {
            b.iter(|| black_box(sim.solve_pressure(dt)))
        });
        g.bench_function(format!("{velocity_name}_{iters}_iterations"), |b| {
            b.iter(|| black_box(sim.solve_velocities(dt)))
        });
    }
}

fn seepage_benches(c: &mut Criterion) {
    let mut sim = capillary_seepage();
    let n = (sim.fluid().len() + sim.solid().len()) as u64;
    let mut g = c.benchmark_group(format!(
        "capillary_seepage_3d_{}_{}",
        sim.fluid().len(),
        sim.solid().len()
    ));
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    g.bench_function("full_step", |b| b.iter(|| black_box(sim.step().unwrap())));
    iteration_benches(&mut g, &mut sim, n, "coupled_cg");
    g.finish();
}

/// One of the paper's scenes at radius `r` after `warmup` steps.
fn paper_scene(scene: paper::PaperScene, r: f64, warmup: usize) -> Simulation<3> {
    let mut sim = Simulation::<3>::from_scene(&scene.scene(r, 10.0, true)).unwrap();
    for _ in 0..warmup {
        sim.step().unwrap();
    }
    sim
}

fn paper_benches(c: &mut Criterion) {
    for (name, scene, r) in [
        ("climb", paper::climb(), 0.02),
        ("seep", paper::seep(), 0.02),
        ("float", paper::float(), 0.025),
    ] {
        let mut sim = paper_scene(scene, r, 130);
        let n = (sim.fluid().len() + sim.solid().len()) as u64;
        let mut g = c.benchmark_group(format!(
            "paper_{name}_{}_{}",
            sim.fluid().len(),
            sim.solid().len()
        ));
        g.sample_size(10);
        g.throughput(Throughput::Elements(n));
        g.bench_function("full_step", |b| b.iter(|| black_box(sim.step().unwrap())));
        iteration_benches(&mut g, &mut sim, n, "coupled_cg_elastic");
        g.finish();
    }
}

fn benches(c: &mut Criterion) {
    let mut sim = block();
    let n = sim.fluid().len() as u64;
    let mut g = c.benchmark_group(format!("fluid_block_3d_{n}"));
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    g.bench_function("neighbor_search", |b| {
        b.iter(|| black_box(&mut sim).update_neighbors())
    });
    g.bench_function("density", |b| {
        b.iter(|| black_box(&mut sim).update_densities())
    });
    g.bench_function("full_step", |b| b.iter(|| black_box(sim.step().unwrap())));

    iteration_benches(&mut g, &mut sim, n, "viscosity_solve");
    g.finish();
}

criterion_group!(
    step,
    benches,
    porous_benches,
    seepage_benches,
    paper_benches
);
criterion_main!(step);
