//! `perf_study`: what a step costs, per particle, at one and two threads, how the cost
//! grows with the particle count, and what each optional term of the model costs in the same scene.
//!
//! Scenes (each run from the same start for `warmup + steps` steps; the timings are the steps after the warm-up,
//! the wall time of `Simulation::step` only, no recording):
//! - `fluid_3d`: a block of water collapsing in a tank (viscosity 0.01 Pa·s): the fluid core alone;
//! - `seepage_3d`: the paper's kind of scene, a porous block (φ = 0.6, μ_por = 5 Pa·s, α₀ = 500 N/m) standing in
//!   a pool that it soaks up by capillarity, fluid and solid both present, Δt = 1 ms;
//! - `seepage_3d-water_only`: its twin with the block's region full of water, about as many particles, all
//!   fluid: the porous step against the fluid-only step at the same particle count;
//! - `sponge_2d`: an elastic sponge squeezed by a moving plate in water (elasticity in the coupled system).
//!
//! The skipping rows (`<scene>-no_<term>`) run the same scene without one optional term: capillary adhesion,
//! drag, viscosity, elasticity (the sponge fixed), and the skeleton pressure's cost is shown by the sponge with
//! incompressible pores (`sponge_2d-incompressible`), which must solve it every step. Two series show how the cost
//! grows with the particle count, both at the largest thread count:
//! - refinement (`seepage_3d-n<k>`): `seepage_3d` at the radii of `scaling_radii`. The time step stays 1 ms, so the
//!   finer the particles, the more of them a particle moves past per step and the more pressure iterations the
//!   solve needs (Jacobi's convergence rate falls with resolution): this series measures the solver and the scene
//!   together;
//! - tiling (`seepage_3d-tiles<k>`): `k × k` copies of the `seepage_3d` pool side by side in one tank, at the
//!   radius `tiling_radius` (the same physics per column, so the same work per particle): this series measures the
//!   implementation's cost per particle alone, which should not grow with N.
//!
//! Writes `perf.csv`
//! (`scene,dim,fluid_particles,solid_particles,threads,ms_per_step,ns_per_particle_step,pressure_iterations,cg_iterations`;
//! iterations are means per step) and prints the cost growth exponent between the smallest and the largest
//! scaling run. Checks (never on timings, which depend on the machine): a scene runs only the solves it needs —
//! no velocity solve for inviscid water without porous bodies, no porous work without porous bodies, no
//! elasticity work for a fixed sponge, no skeleton pressure iteration while compressible pores are short of
//! closing and some with incompressible ones — and every run stays stable.

use polars::prelude::Column;
use porous_sph::interrupt::StopRequest;
use porous_sph::math::Real;
use porous_sph::scene::paper;
use porous_sph::scene::Scene;
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{require_parts, require_positive, Study, StudyConfig};
use serde::{Deserialize, Serialize};

const STUDY: &str = "perf_study";
const PAPER_SCENES: [&str; 3] = ["climb", "float", "seep"];

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Particle radius of the 3D scenes in metres.
    particle_radius: Real,
    /// Particle radius of the 2D sponge in metres.
    sponge_radius: Real,
    /// Steps run before timing.
    warmup: usize,
    /// Steps timed.
    steps: usize,
    /// Radii of the scaling runs of `seepage_3d` (2 threads). The default spans 10 k to 200 k
    /// particles (fluid + solid scale as `r⁻³`: 5 239 at 7.5 mm and 160 000 at 2.5 mm were measured).
    scaling_radii: Vec<Real>,
    /// Tile counts `k` of the tiling runs (`k × k` pools, 2 threads).
    tiles: Vec<usize>,
    /// Particle radius of the tiling runs in metres.
    tiling_radius: Real,
    /// Thread counts of the base scenes.
    threads: Vec<usize>,
    /// The paper's scenes (`scene::paper`) to time, of `climb`, `float`, `seep`.
    paper_scenes: Vec<String>,
    /// Particle radius of Climb and Seep, m (the fork's own: 0.01; Float runs at its own 0.025).
    paper_radius: Real,
    /// Steps run before timing the paper's scenes (Seep's water meets the block after 124 steps).
    paper_warmup: usize,
    /// Steps timed on the paper's scenes.
    paper_steps: usize,
    /// Radii of Climb's refinement series (largest thread count), m.
    paper_scaling_radii: Vec<Real>,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            particle_radius: 0.004,
            sponge_radius: 0.0025,
            warmup: 10,
            steps: 40,
            scaling_radii: vec![0.006, 0.0042, 0.003, 0.0023],
            tiles: vec![1, 2, 3, 4],
            tiling_radius: 0.006,
            threads: vec![1, 2],
            paper_scenes: PAPER_SCENES.iter().map(|s| s.to_string()).collect(),
            paper_radius: 0.01,
            paper_warmup: 150,
            paper_steps: 50,
            paper_scaling_radii: vec![0.02, 0.014, 0.01],
        }
    }
}

impl StudyConfig for Config {
    fn quick() -> Self {
        Self {
            particle_radius: 0.006,
            sponge_radius: 0.005,
            warmup: 5,
            steps: 20,
            scaling_radii: vec![0.01, 0.0075, 0.005],
            tiles: vec![1, 2],
            tiling_radius: 0.01,
            threads: vec![1, 2],
            paper_radius: 0.02,
            paper_warmup: 130,
            paper_steps: 30,
            paper_scaling_radii: vec![0.03, 0.02],
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_parts(&self.paper_scenes, &PAPER_SCENES)?;
        if !(0.008..=0.05).contains(&self.paper_radius) {
            return Err(format!(
                "config field `paper_radius` must be in [0.008, 0.05] m (got {})",
                self.paper_radius
            ));
        }
        if self
            .paper_scaling_radii
            .iter()
            .any(|r| !(0.008..=0.05).contains(r))
        {
            return Err("config field `paper_scaling_radii` needs radii in [0.008, 0.05] m".into());
        }
        if self.paper_steps == 0 {
            return Err("config field `paper_steps` must be at least 1".into());
        }
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("sponge_radius", self.sponge_radius),
            ("tiling_radius", self.tiling_radius),
        ])?;
        if self.tiles.len() < 2 || self.tiles.iter().any(|&k| k == 0 || k > 16) {
            return Err("config field `tiles` needs at least two tile counts in [1, 16]".into());
        }
        if self.particle_radius > 0.02 || self.sponge_radius > 0.01 || self.tiling_radius > 0.02 {
            return Err(format!(
                "config fields `particle_radius` (got {}), `tiling_radius` (got {}) and `sponge_radius` (got {}) \
                 must be at most 0.02, 0.02 and 0.01 m (the scenes are 0.4 m and 0.1 m across)",
                self.particle_radius, self.tiling_radius, self.sponge_radius
            ));
        }
        if self.steps == 0 {
            return Err("config field `steps` must be at least 1".into());
        }
        if self.threads.is_empty() || self.threads.iter().any(|&t| t == 0 || t > 256) {
            return Err("config field `threads` needs thread counts in [1, 256]".into());
        }
        if self.scaling_radii.len() < 2
            || self
                .scaling_radii
                .iter()
                .any(|&r| !(r.is_finite() && r > 0.0 && r <= 0.02))
        {
            return Err(
                "config field `scaling_radii` needs at least two radii in (0, 0.02] m".into(),
            );
        }
        Ok(())
    }
}

/// Water `[0, 0.2] × [0, 0.2] × [0, 0.2]` collapsing in a tank `0.4 × 0.2 × 0.4`, viscosity `viscosity`.
fn fluid_scene(r: Real, viscosity: Real) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 3, "particle_radius": {r}, "end_time": 10.0,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": {viscosity}}},
        "fluid_blocks": [{{"min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.2]}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0, 0.0], "max": [0.4, 0.2, 0.4], "open_top": true}}}}]
    }}"#
    ))
    .expect("the study's fluid scene is valid")
}

/// A pool `0.4 × 0.4 × 0.1` with a dry porous block `[0.1, 0.3]² × [0, 0.2]` standing in it (φ = 0.6,
/// ρ_s = 2000, μ_por `drag`, α₀ `adhesion`, β_cap 0.5), fluid viscosity `viscosity`.
fn seepage_scene(r: Real, drag: Real, adhesion: Real, viscosity: Real) -> Scene {
    tiled_seepage_scene(r, drag, adhesion, viscosity, 1)
}

/// [`seepage_scene`] repeated `k × k` times side by side: one tank `0.4k × 0.4k` of water 0.1 m deep with a block
/// in the middle of every `0.4 × 0.4` tile.
fn tiled_seepage_scene(r: Real, drag: Real, adhesion: Real, viscosity: Real, k: usize) -> Scene {
    let side = 0.4 * k as Real;
    let blocks = (0..k * k)
        .map(|t| {
            let (x, y) = (0.4 * (t % k) as Real, 0.4 * (t / k) as Real);
            format!(
                r#"{{"shape": {{"box": {{"min": [{}, {}, 0.0], "max": [{}, {}, 0.2]}}}},
            "porosity": 0.6, "solid_density": 2000.0, "drag": {drag}, "adhesion": {adhesion},
            "adhesion_falloff": 0.5}}"#,
                x + 0.1,
                y + 0.1,
                x + 0.3,
                y + 0.3
            )
        })
        .collect::<Vec<_>>()
        .join(",\n");
    Scene::from_json(&format!(
        r#"{{
        "dim": 3, "particle_radius": {r}, "end_time": 10.0,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": {viscosity}}},
        "fluid_blocks": [{{"min": [0.0, 0.0, 0.0], "max": [{side}, {side}, 0.1]}}],
        "porous_bodies": [{blocks}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0, 0.0], "max": [{side}, {side}, 0.4], "open_top": true}}}}]
    }}"#
    ))
    .expect("the study's seepage scene is valid")
}

/// The water-only twin of [`seepage_scene`]: the same pool with the block's region `[0.1, 0.3]² × [0, 0.2]`
/// filled with water instead of the porous solid, so that it has about as many particles (all fluid) and shows
/// the porous step's cost against the fluid-only step at the same count.
fn seepage_twin_scene(r: Real) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 3, "particle_radius": {r}, "end_time": 10.0,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [
            {{"min": [0.1, 0.1, 0.0], "max": [0.3, 0.3, 0.2]}},
            {{"min": [0.0, 0.0, 0.0], "max": [0.1, 0.4, 0.1]}},
            {{"min": [0.3, 0.0, 0.0], "max": [0.4, 0.4, 0.1]}},
            {{"min": [0.1, 0.0, 0.0], "max": [0.3, 0.1, 0.1]}},
            {{"min": [0.1, 0.3, 0.0], "max": [0.3, 0.4, 0.1]}}
        ],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0, 0.0], "max": [0.4, 0.4, 0.4], "open_top": true}}}}]
    }}"#
    ))
    .expect("the study's water-only seepage twin is valid")
}

/// The wet sponge of `sponge_study` squeezed 30 % in 2 s from t = 0 (elastic, `compressible` pores), or held
/// fixed under a plate at rest.
fn sponge_scene(r: Real, elastic: bool, compressible: bool) -> Scene {
    let (kind, dy) = if elastic {
        (
            format!(
                r#""elastic", "youngs_modulus": 2e4, "poisson_ratio": 0.2, "compressible_pores": {compressible}"#
            ),
            -0.03,
        )
    } else {
        (r#""fixed""#.to_string(), 0.0)
    };
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": 10.0,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.5, 0.1]}}],
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.2, 0.0], "max": [0.3, 0.1]}}}},
            "porosity": 0.7, "solid_density": 1500.0, "kind": {kind}, "drag": 5.0, "saturated": true}}],
        "boundaries": [
            {{"tank": {{"min": [0.0, 0.0], "max": [0.5, 0.4], "open_top": true}}}},
            {{"moving_box": {{"min": [0.15, 0.1], "max": [0.35, 0.13], "path": [
                {{"time": 0.0, "offset": [0.0, 0.0]}}, {{"time": 2.0, "offset": [0.0, {dy}]}}]}}}}
        ]
    }}"#
    ))
    .expect("the study's sponge scene is valid")
}

/// Means over the timed steps of one run.
#[derive(Clone, Debug, Default)]
struct Timing {
    scene: String,
    dim: usize,
    fluid: usize,
    solid: usize,
    threads: usize,
    ms_per_step: Real,
    pressure_iterations: Real,
    cg_iterations: Real,
    /// Whether any timed step ran a velocity solve, porous work, elastic work and skeleton pressure iterations.
    velocity_solve: bool,
    porous_ms: Real,
    elastic_ms: Real,
    skeleton_iterations: usize,
    /// CPU time of the process (all threads) per step.
    cpu_ms_per_step: Real,
    /// The parts of the step, ms per step: neighbour search, building the velocity terms, the solve's set-up
    /// (right-hand side, preconditioner), its CG iterations (of which the elastic rows' products), the pressure
    /// solves, the skeleton pressure solve, and the rest (densities, integration, contact, statistics).
    neighbors_ms: Real,
    assembly_ms: Real,
    setup_ms: Real,
    cg_ms: Real,
    cg_elastic_ms: Real,
    pressure_ms: Real,
    skeleton_ms: Real,
    /// Unknowns of the velocity system times CG iterations, per step.
    unknown_iterations: Real,
    /// Per velocity term: its name, ms per step building it and ms per step in its products.
    terms: Vec<(&'static str, Real, Real)>,
}

impl Timing {
    fn ns_per_particle_step(&self) -> Real {
        self.ms_per_step * 1e6 / (self.fluid + self.solid).max(1) as Real
    }

    fn cpu_ns_per_particle_step(&self) -> Real {
        self.cpu_ms_per_step * 1e6 / (self.fluid + self.solid).max(1) as Real
    }

    /// Wall time of one CG iteration per unknown, ns (0 without iterations).
    fn cg_ns_per_unknown(&self) -> Real {
        if self.unknown_iterations > 0.0 {
            self.cg_ms * 1e6 / self.unknown_iterations
        } else {
            0.0
        }
    }

    fn other_ms(&self) -> Real {
        self.ms_per_step
            - self.neighbors_ms
            - self.assembly_ms
            - self.setup_ms
            - self.cg_ms
            - self.pressure_ms
            - self.skeleton_ms
    }
}

/// CPU time (user + system, all threads) of this process so far, ms, from `/proc/self/stat` (in clock ticks of
/// 10 ms, Linux's `USER_HZ` of 100); `None` where that file is not readable.
fn process_cpu_ms() -> Option<Real> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15 of the whole line.
    let rest = &stat[stat.rfind(')')? + 2..];
    let mut fields = rest.split_whitespace().skip(11);
    let utime: Real = fields.next()?.parse().ok()?;
    let stime: Real = fields.next()?.parse().ok()?;
    Some((utime + stime) * 10.0)
}

/// Runs `scene` on `threads` threads: `warmup` steps, then `steps` timed ones. `Err` with the reason if it goes
/// unstable; `Ok(None)` if `stop` was requested first.
fn measure<const D: usize>(
    name: &str,
    scene: &Scene,
    threads: usize,
    (warmup, steps): (usize, usize),
    stop: &StopRequest,
) -> Result<Option<Timing>, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| format!("thread pool: {e}"))?;
    pool.install(|| {
        let mut sim = Simulation::<D>::from_scene(scene).map_err(|e| e.to_string())?;
        for _ in 0..warmup {
            if stop.is_requested() {
                return Ok(None);
            }
            sim.step().map_err(|e| e.to_string())?;
        }
        let mut t = Timing {
            scene: name.to_string(),
            dim: D,
            threads,
            ..Timing::default()
        };
        let (mut fluid, mut solid) = (0, 0);
        let cpu_start = process_cpu_ms();
        for _ in 0..steps {
            if stop.is_requested() {
                return Ok(None);
            }
            let s: StepStats = sim.step().map_err(|e| e.to_string())?;
            t.ms_per_step += s.timing.total_ms;
            t.neighbors_ms += s.timing.neighbors_ms;
            t.pressure_ms += s.timing.pressure_ms;
            t.skeleton_ms += s.timing.skeleton_ms;
            if let Some(cg) = &s.velocity {
                t.assembly_ms += cg.timing.total_assembly_ms();
                t.setup_ms += cg.timing.setup_ms;
                t.cg_ms += cg.timing.iterations_ms;
                t.cg_elastic_ms += cg.timing.product_ms("elasticity");
                t.unknown_iterations += (cg.unknowns * cg.iterations) as Real;
                for &(name, ms) in &cg.timing.products {
                    let assembly = cg.timing.assembly_ms(name);
                    match t.terms.iter_mut().find(|(n, _, _)| *n == name) {
                        Some(e) => {
                            e.1 += assembly;
                            e.2 += ms;
                        }
                        None => t.terms.push((name, assembly, ms)),
                    }
                }
            }
            t.pressure_iterations += s.pressure.iterations as Real;
            if let Some(cg) = &s.velocity {
                t.cg_iterations += cg.iterations as Real;
                t.velocity_solve = true;
            }
            t.porous_ms += s.timing.porous_ms;
            t.elastic_ms += s.timing.elastic_ms;
            t.skeleton_iterations += s.skeleton.as_ref().map_or(0, |k| k.iterations);
            fluid += s.fluid_particles;
            solid += sim.solid().len();
        }
        let n = steps as Real;
        t.cpu_ms_per_step = match (cpu_start, process_cpu_ms()) {
            (Some(a), Some(b)) => (b - a) / n,
            _ => Real::NAN,
        };
        for x in [
            &mut t.ms_per_step,
            &mut t.pressure_iterations,
            &mut t.cg_iterations,
            &mut t.neighbors_ms,
            &mut t.assembly_ms,
            &mut t.setup_ms,
            &mut t.cg_ms,
            &mut t.cg_elastic_ms,
            &mut t.pressure_ms,
            &mut t.skeleton_ms,
            &mut t.unknown_iterations,
        ] {
            *x /= n;
        }
        for (_, assembly, product) in &mut t.terms {
            *assembly /= n;
            *product /= n;
        }
        t.fluid = fluid / steps;
        t.solid = solid / steps;
        Ok(Some(t))
    })
}

/// Prints how the cost per step grows between the smallest and the largest run of a scaling series: the exponent of
/// `N`, the cost per particle-step and the pressure iterations per step at both ends.
fn print_growth(series: &str, runs: &[Timing], threads: usize) {
    if let (Some(a), Some(b)) = (runs.first(), runs.last()) {
        let (na, nb) = ((a.fluid + a.solid) as Real, (b.fluid + b.solid) as Real);
        println!(
            "{STUDY}: {series} from {na} to {nb} particles: cost per step grows as N^{:.2} ({:.0} -> \
             {:.0} ns per particle-step, {:.2} -> {:.2} pressure iterations, {threads} threads)",
            (b.ms_per_step / a.ms_per_step).ln() / (nb / na).ln(),
            a.ns_per_particle_step(),
            b.ns_per_particle_step(),
            a.pressure_iterations,
            b.pressure_iterations
        );
    }
}

/// Runs one case (`window`: warm-up and timed steps) and records instability as a failed check.
fn run<const D: usize>(
    study: &mut Study,
    rows: &mut Vec<Timing>,
    name: &str,
    scene: &Scene,
    threads: usize,
    window: (usize, usize),
) -> Option<Timing> {
    let measured = measure::<D>(name, scene, threads, window, study.stop_request());
    if let Ok(None) = measured {
        study.exit_if_interrupted();
    }
    match measured {
        Ok(None) => None,
        Ok(Some(t)) => {
            println!(
                "{STUDY}: {name:<28} {threads} thread(s): {:>6} fluid + {:>6} solid, {:8.2} ms/step ({:8.2} ms CPU), \
                 {:7.0} ns per particle-step, {:.2} pressure and {:.2} CG iterations",
                t.fluid,
                t.solid,
                t.ms_per_step,
                t.cpu_ms_per_step,
                t.ns_per_particle_step(),
                t.pressure_iterations,
                t.cg_iterations
            );
            println!(
                "{STUDY}: {:<28} split, ms per step: neighbours {:.2}, assembly {:.2}, set-up {:.2}, CG {:.2} \
                 (elastic rows {:.2}; {:.0} ns per unknown and iteration), pressure {:.2}, skeleton {:.2}, rest {:.2}",
                "",
                t.neighbors_ms,
                t.assembly_ms,
                t.setup_ms,
                t.cg_ms,
                t.cg_elastic_ms,
                t.cg_ns_per_unknown(),
                t.pressure_ms,
                t.skeleton_ms,
                t.other_ms()
            );
            if !t.terms.is_empty() {
                let terms: Vec<String> = t
                    .terms
                    .iter()
                    .map(|(name, a, p)| format!("{name} {a:.2} + {p:.2}"))
                    .collect();
                println!(
                    "{STUDY}: {:<28} velocity terms, ms per step building + in products: {}",
                    "",
                    terms.join(", ")
                );
            }
            rows.push(t.clone());
            Some(t)
        }
        Err(message) => {
            study.record_unstable(name, &message);
            None
        }
    }
}

fn main() {
    let (mut study, c) = Study::start::<Config>(STUDY);
    let mut rows = Vec::new();
    let r = c.particle_radius;
    let two = *c.threads.iter().max().expect("validated: not empty");
    let window = (c.warmup, c.steps);

    // Base scenes at every thread count.
    for &threads in &c.threads {
        run::<3>(
            &mut study,
            &mut rows,
            "fluid_3d",
            &fluid_scene(r, 0.01),
            threads,
            window,
        );
        run::<3>(
            &mut study,
            &mut rows,
            "seepage_3d",
            &seepage_scene(r, 5.0, 500.0, 0.01),
            threads,
            window,
        );
        run::<3>(
            &mut study,
            &mut rows,
            "seepage_3d-water_only",
            &seepage_twin_scene(r),
            threads,
            window,
        );
        run::<2>(
            &mut study,
            &mut rows,
            "sponge_2d",
            &sponge_scene(c.sponge_radius, true, true),
            threads,
            window,
        );
    }

    // The paper's scenes (elastic bodies, 20 Pa·s fluid, adhesion in Climb), and Climb with its block replaced by
    // water: the porous step against the fluid-only step at about the same particle count.
    let paper_window = (c.paper_warmup, c.paper_steps);
    let paper_scene = |name: &str| match name {
        "climb" => (paper::climb(), c.paper_radius),
        "float" => (paper::float(), 0.025),
        _ => (paper::seep(), c.paper_radius),
    };
    for &threads in &c.threads {
        for name in &c.paper_scenes {
            let (p, radius) = paper_scene(name);
            let scene = p.scene(radius, 10.0, true);
            let case = format!("paper_{name}");
            run::<3>(&mut study, &mut rows, &case, &scene, threads, paper_window);
            if name == "climb" {
                let twin = p.water_only(radius, 10.0);
                let case = "paper_climb-water_only";
                run::<3>(&mut study, &mut rows, case, &twin, threads, paper_window);
            }
        }
    }

    // Skipping: the same scenes without one optional term each.
    let inviscid = run::<3>(
        &mut study,
        &mut rows,
        "fluid_3d-no_viscosity",
        &fluid_scene(r, 0.0),
        two,
        window,
    );
    for (name, scene) in [
        ("seepage_3d-no_capillary", seepage_scene(r, 5.0, 0.0, 0.01)),
        ("seepage_3d-no_drag", seepage_scene(r, 0.0, 500.0, 0.01)),
        ("seepage_3d-no_viscosity", seepage_scene(r, 5.0, 500.0, 0.0)),
    ] {
        run::<3>(&mut study, &mut rows, name, &scene, two, window);
    }
    let fixed = run::<2>(
        &mut study,
        &mut rows,
        "sponge_2d-no_elasticity",
        &sponge_scene(c.sponge_radius, false, true),
        two,
        window,
    );
    let incompressible = run::<2>(
        &mut study,
        &mut rows,
        "sponge_2d-incompressible",
        &sponge_scene(c.sponge_radius, true, false),
        two,
        window,
    );

    // Cost growth with the particle count.
    let mut scaling = Vec::new();
    for (k, &radius) in c.scaling_radii.iter().enumerate() {
        let name = format!("seepage_3d-n{k}");
        if let Some(t) = run::<3>(
            &mut study,
            &mut rows,
            &name,
            &seepage_scene(radius, 5.0, 500.0, 0.01),
            two,
            window,
        ) {
            scaling.push(t);
        }
    }
    let mut tiling = Vec::new();
    for &k in &c.tiles {
        let name = format!("seepage_3d-tiles{k}");
        let scene = tiled_seepage_scene(c.tiling_radius, 5.0, 500.0, 0.01, k);
        if let Some(t) = run::<3>(&mut study, &mut rows, &name, &scene, two, window) {
            tiling.push(t);
        }
    }
    let mut paper_scaling = Vec::new();
    if c.paper_scenes.iter().any(|p| p == "climb") {
        for &radius in &c.paper_scaling_radii {
            let name = format!("paper_climb-r{radius}");
            let scene = paper::climb().scene(radius, 10.0, true);
            if let Some(t) = run::<3>(&mut study, &mut rows, &name, &scene, two, paper_window) {
                paper_scaling.push(t);
            }
        }
    }
    for (series, runs) in [
        ("refinement, seepage_3d", &scaling),
        ("tiling, seepage_3d", &tiling),
        ("refinement, paper_climb", &paper_scaling),
    ] {
        print_growth(series, runs, two);
    }

    for &threads in &c.threads {
        let find = |name: &str| {
            rows.iter()
                .find(|t| t.scene == name && t.threads == threads)
        };
        for (porous, water) in [
            ("seepage_3d", "seepage_3d-water_only"),
            ("paper_climb", "paper_climb-water_only"),
        ] {
            let (Some(p), Some(w)) = (find(porous), find(water)) else {
                continue;
            };
            println!(
                "{STUDY}: porous step against the fluid-only step, {} against {}, {threads} thread(s): {:.2} vs {:.2} ms per step \
                 ({} vs {} particles), {:.0} vs {:.0} ns per particle-step (x{:.2})",
                porous,
                water,
                p.ms_per_step,
                w.ms_per_step,
                p.fluid + p.solid,
                w.fluid + w.solid,
                p.ns_per_particle_step(),
                w.ns_per_particle_step(),
                p.ns_per_particle_step() / w.ns_per_particle_step()
            );
        }
    }
    let one = *c.threads.iter().min().expect("validated: not empty");
    if one < two {
        for t1 in rows
            .iter()
            .filter(|t| t.threads == one && t.scene.starts_with("paper_"))
        {
            if let Some(t2) = rows
                .iter()
                .find(|t| t.threads == two && t.scene == t1.scene)
            {
                println!(
                    "{STUDY}: {} on {two} threads against {one}: wall {:.2} -> {:.2} ms per step (speed-up x{:.2}), \
                     CPU {:.2} -> {:.2} ms per step",
                    t1.scene,
                    t1.ms_per_step,
                    t2.ms_per_step,
                    t1.ms_per_step / t2.ms_per_step,
                    t1.cpu_ms_per_step,
                    t2.cpu_ms_per_step
                );
            }
        }
    }
    let base = |name: &str| rows.iter().find(|t| t.scene == name && t.threads == two);
    if let Some(t) = &inviscid {
        study.check(
            "fluid_3d-no_viscosity",
            "velocity solve skipped: inviscid water without porous bodies (steps with a solve)",
            t.velocity_solve as u8 as Real,
            0.0,
            0.0,
            "1",
            !t.velocity_solve,
        );
    }
    if let Some(t) = base("fluid_3d") {
        study.check(
            "fluid_3d",
            "porous work skipped without porous bodies (porous ms per step)",
            t.porous_ms,
            0.0,
            0.0,
            "ms",
            t.porous_ms == 0.0 && t.solid == 0,
        );
    }
    if let Some(t) = &fixed {
        study.check(
            "sponge_2d-no_elasticity",
            "elasticity skipped for a fixed sponge (elastic ms, skeleton iterations)",
            t.elastic_ms + t.skeleton_iterations as Real,
            0.0,
            0.0,
            "1",
            t.elastic_ms == 0.0 && t.skeleton_iterations == 0,
        );
    }
    if let Some(t) = base("sponge_2d") {
        study.check(
            "sponge_2d",
            "skeleton pressure skipped while compressible pores are far from closing (iterations)",
            t.skeleton_iterations as Real,
            0.0,
            0.0,
            "1",
            t.skeleton_iterations == 0,
        );
    }
    if let Some(t) = &incompressible {
        study.check(
            "sponge_2d-incompressible",
            "skeleton pressure solved every step with incompressible pores (iterations per step, at least 1)",
            t.skeleton_iterations as Real / c.steps as Real,
            1.0,
            0.0,
            "1",
            t.skeleton_iterations >= c.steps,
        );
    }

    let col = |f: &dyn Fn(&Timing) -> Real| rows.iter().map(f).collect::<Vec<Real>>();
    study.write_table(
        "perf.csv",
        vec![
            Column::new(
                "scene".into(),
                rows.iter().map(|t| t.scene.clone()).collect::<Vec<_>>(),
            ),
            Column::new(
                "dim".into(),
                rows.iter().map(|t| t.dim as u32).collect::<Vec<_>>(),
            ),
            Column::new(
                "fluid_particles".into(),
                rows.iter().map(|t| t.fluid as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "solid_particles".into(),
                rows.iter().map(|t| t.solid as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "threads".into(),
                rows.iter().map(|t| t.threads as u32).collect::<Vec<_>>(),
            ),
            Column::new("ms_per_step".into(), col(&|t| t.ms_per_step)),
            Column::new(
                "ns_per_particle_step".into(),
                col(&|t| t.ns_per_particle_step()),
            ),
            Column::new(
                "pressure_iterations".into(),
                col(&|t| t.pressure_iterations),
            ),
            Column::new("cg_iterations".into(), col(&|t| t.cg_iterations)),
            Column::new("cpu_ms_per_step".into(), col(&|t| t.cpu_ms_per_step)),
            Column::new(
                "cpu_ns_per_particle_step".into(),
                col(&|t| t.cpu_ns_per_particle_step()),
            ),
            Column::new("neighbors_ms".into(), col(&|t| t.neighbors_ms)),
            Column::new("assembly_ms".into(), col(&|t| t.assembly_ms)),
            Column::new("setup_ms".into(), col(&|t| t.setup_ms)),
            Column::new("cg_ms".into(), col(&|t| t.cg_ms)),
            Column::new("cg_elastic_ms".into(), col(&|t| t.cg_elastic_ms)),
            Column::new("cg_ns_per_unknown".into(), col(&|t| t.cg_ns_per_unknown())),
            Column::new("pressure_ms".into(), col(&|t| t.pressure_ms)),
            Column::new("skeleton_ms".into(), col(&|t| t.skeleton_ms)),
            Column::new("other_ms".into(), col(&|t| t.other_ms())),
        ],
    );
    study.finish();
}
