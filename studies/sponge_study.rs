//! `sponge_study` (the paper's Figs. 1 and 12): a wet elastic sponge squeezed by a plate, a soaking block that
//! swells (Eq. 21), and a wet column that softens (Eq. 22).
//!
//! **Squeeze.** A saturated elastic sponge (compressible pores: the skeleton keeps its volume `(1 − φ) V`, the
//! pores take every change) lies on the floor of a tank filled with water to its top. A frictionless plate
//! (`moving_box`) touching its top presses it down by `squeeze` of its height at constant speed, then holds.
//! Every step writes `squeeze.csv` (`time,plate_position,solid_volume,pore_volume,absorbed_volume`, m² in 2D and
//! m³ in 3D; `plate_position` is the height of the plate's lower face). Checks:
//! - the water inside the sponge never exceeds its current pore volume (the fluid is incompressible: what does
//!   not fit is expelled);
//! - while the plate moves, the absorbed volume decreases: no rise above its running minimum;
//!
//! both up to the volume of pore water in a surface layer `surface_layer` particle radii thick (the count of
//! particle centres inside the deformed shape is uncertain there: measured, the excess falls from 6.7 % of the
//! initial pore volume at r = 5 mm to 3.0 % at r = 2.5 mm, about a quarter of a radius of surface);
//! - after the squeeze the sponge has given up at least half of the water its pores lost room for;
//! - the fluid's mass is conserved exactly (no inflow or drain: the same particles, the same masses);
//! - the coupled fluid + solid velocity solve converges in every step. Its CG iterations per step are printed
//!   beside those of the same scene with the sponge fixed and the plate at rest (`squeeze_fixed`: no elastic
//!   rows in the system): 5.7 against 1.0 at r = 5 mm, 10.3 against 2.0 at r = 2.5 mm.
//!
//! **Swell.** A saturated free block with `bloating = β` in water: its volume grows to `(1 + β S)^D` of the rest
//! volume at mean saturation `S` (Eq. 21, `β` the free linear swelling strain), within 20 %.
//!
//! **Soften.** A saturated column pinned at its foot, under water, sinks under its submerged weight; with
//! `stiffness_change_lambda = stiffness_change_mu = ζ` it sinks `1 / (1 + ζ S)` times as much as without (Eq. 22),
//! within 25 %.

use polars::prelude::Column;
use porous_sph::math::Real;
use porous_sph::run::Observer;
use porous_sph::scene::Scene;
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{require_fraction, require_positive, Study, StudyConfig};
use serde::{Deserialize, Serialize};

const STUDY: &str = "sponge_study";

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Particle radius in metres (2D).
    particle_radius: Real,
    /// The sponge's Young's modulus in Pa.
    youngs_modulus: Real,
    /// Its Poisson ratio.
    poisson_ratio: Real,
    /// Its porosity.
    porosity: Real,
    /// Drag `μ_por` of Eq. 16 in Pa·s.
    drag: Real,
    /// Fraction of the sponge's height the plate presses it down by.
    squeeze: Real,
    /// Seconds the plate takes for it.
    squeeze_time: Real,
    /// Seconds the plate holds afterwards.
    hold_time: Real,
    /// Thickness, in particle radii, of the surface layer of pore water whose particles the count of absorbed
    /// water may place inside or outside the sponge: the tolerance of both squeeze checks is this layer's volume
    /// over the sponge's rest surface, `surface_layer × r × perimeter × φ`.
    surface_layer: Real,
    /// Bloating `β` of the swelling case.
    bloating: Real,
    /// `ζ` of the softening case.
    stiffness_change: Real,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            particle_radius: 0.0025,
            youngs_modulus: 2e4,
            poisson_ratio: 0.2,
            porosity: 0.7,
            drag: 5.0,
            squeeze: 0.3,
            squeeze_time: 2.0,
            hold_time: 0.5,
            surface_layer: 0.5,
            bloating: 0.05,
            stiffness_change: -0.5,
        }
    }
}

impl StudyConfig for Config {
    fn quick() -> Self {
        Self {
            particle_radius: 0.005,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("youngs_modulus", self.youngs_modulus),
            ("drag", self.drag),
            ("squeeze_time", self.squeeze_time),
            ("surface_layer", self.surface_layer),
            ("bloating", self.bloating),
        ])?;
        require_fraction(&[("porosity", self.porosity), ("squeeze", self.squeeze)])?;
        if !(0.0..0.5).contains(&self.poisson_ratio) {
            return Err(format!(
                "config field `poisson_ratio` must be in [0, 0.5) (got {})",
                self.poisson_ratio
            ));
        }
        if self.squeeze >= self.porosity {
            return Err(format!(
                "config field `squeeze` must stay below the porosity {} (the skeleton cannot be compressed)",
                self.porosity
            ));
        }
        if !(self.hold_time.is_finite() && self.hold_time >= 0.0) {
            return Err(format!(
                "config field `hold_time` must be ≥ 0 (got {})",
                self.hold_time
            ));
        }
        if !(self.stiffness_change > -1.0 && self.stiffness_change < 0.0) {
            return Err(format!(
                "config field `stiffness_change` must be in (-1, 0) (got {})",
                self.stiffness_change
            ));
        }
        Ok(())
    }
}

/// Sponge `[0.2, 0.3] × [0, 0.1]`, water to its top in a tank 0.5 m wide, the plate `[0.15, 0.35] × [0.1, 0.13]`
/// moving down by `squeeze × 0.1` from t = 0.2 s for `squeeze_time`. With `elastic = false` the same scene with
/// a fixed sponge and a plate that stays put (no elasticity in the coupled system), run for `end` seconds.
fn squeeze_scene(c: &Config, elastic: bool, end: Option<Real>) -> Scene {
    let (t0, t1) = (0.2, 0.2 + c.squeeze_time);
    let (kind, dy) = if elastic {
        ("elastic", -c.squeeze * 0.1)
    } else {
        ("fixed", 0.0)
    };
    let elasticity = if elastic {
        format!(
            r#", "youngs_modulus": {}, "poisson_ratio": {}"#,
            c.youngs_modulus, c.poisson_ratio
        )
    } else {
        String::new()
    };
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": {end},
        "time_step": {{"cfl": {{"number": 0.4, "min_dt": 1e-5, "max_dt": 0.001}}}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.5, 0.1]}}],
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.2, 0.0], "max": [0.3, 0.1]}}}},
            "porosity": {phi}, "solid_density": 1500.0, "kind": "{kind}"{elasticity},
            "drag": {drag}, "saturated": true}}],
        "boundaries": [
            {{"tank": {{"min": [0.0, 0.0], "max": [0.5, 0.4], "open_top": true}}}},
            {{"moving_box": {{"min": [0.15, 0.1], "max": [0.35, 0.13], "path": [
                {{"time": {t0}, "offset": [0.0, 0.0]}}, {{"time": {t1}, "offset": [0.0, {dy}]}}]}}}}
        ]
    }}"#,
        r = c.particle_radius,
        end = end.unwrap_or(t1 + c.hold_time),
        phi = c.porosity,
        drag = c.drag,
    ))
    .expect("the study's squeeze scene is valid")
}

/// Rows of `squeeze.csv`.
#[derive(Default)]
struct SqueezeLog {
    time: Vec<Real>,
    plate: Vec<Real>,
    solid: Vec<Real>,
    pore: Vec<Real>,
    absorbed: Vec<Real>,
}

/// Per-step means of the solvers' work: the coupled velocity solve's CG iterations (and how many steps it
/// converged in), the pressure iterations and the wall time.
#[derive(Default)]
struct SolverWork {
    steps: usize,
    cg_iterations: usize,
    cg_converged: usize,
    pressure_iterations: usize,
    wall_ms: Real,
}

impl SolverWork {
    fn per_step(&self, total: Real) -> Real {
        total / self.steps.max(1) as Real
    }

    fn summary(&self) -> String {
        format!(
            "{:.2} coupled CG and {:.2} pressure iterations per step, {:.2} ms per step ({} steps)",
            self.per_step(self.cg_iterations as Real),
            self.per_step(self.pressure_iterations as Real),
            self.per_step(self.wall_ms),
            self.steps
        )
    }
}

impl Observer<2> for SolverWork {
    fn observe(&mut self, _sim: &Simulation<2>, stats: &StepStats) -> anyhow::Result<()> {
        self.steps += 1;
        if let Some(cg) = &stats.velocity {
            self.cg_iterations += cg.iterations;
            self.cg_converged += cg.converged as usize;
        }
        self.pressure_iterations += stats.pressure.iterations;
        self.wall_ms += stats.timing.total_ms;
        Ok(())
    }
}

impl Observer<2> for SqueezeLog {
    fn observe(&mut self, sim: &Simulation<2>, stats: &StepStats) -> anyhow::Result<()> {
        let b = &stats.bodies[0];
        self.time.push(stats.time);
        self.plate
            .push(0.1 + sim.moving_walls()[0].offset(stats.time)[1]);
        self.solid.push(b.solid_volume);
        self.pore.push(b.pore_volume);
        self.absorbed.push(b.absorbed_volume);
        Ok(())
    }
}

fn squeeze_case(study: &mut Study, c: &Config) {
    let case = "squeeze";
    let scene = squeeze_scene(c, true, None);
    let start = Simulation::<2>::from_scene(&scene).expect("valid scene");
    let (mass0, count0) = (start.fluid().mass.iter().sum::<Real>(), start.fluid().len());
    let pore0 = c.porosity * 0.1 * 0.1;
    let layer = c.surface_layer * c.particle_radius * 0.4 * c.porosity / pore0;
    let mut log = SqueezeLog::default();
    let mut work = SolverWork::default();
    let sim = study.simulate::<2>(case, &scene, &mut [&mut log, &mut work]);
    // Written also when the run went unstable: every step up to it is in the table.
    study.write_table(
        "squeeze.csv",
        vec![
            Column::new("time".into(), &log.time),
            Column::new("plate_position".into(), &log.plate),
            Column::new("solid_volume".into(), &log.solid),
            Column::new("pore_volume".into(), &log.pore),
            Column::new("absorbed_volume".into(), &log.absorbed),
        ],
    );
    let Some(sim) = sim else {
        return;
    };
    println!(
        "{STUDY}: squeeze (elastic sponge, moving plate): {}",
        work.summary()
    );
    study.check(
        case,
        "steps whose coupled fluid + solid velocity solve converged / steps",
        work.cg_converged as Real / work.steps.max(1) as Real,
        1.0,
        0.0,
        "1",
        work.cg_converged == work.steps,
    );
    // The same scene without elasticity (fixed sponge, plate at rest) for the solver's cost of the elastic rows.
    let mut rigid = SolverWork::default();
    let fixed = squeeze_scene(c, false, Some(if study.quick() { 0.5 } else { 1.0 }));
    if study
        .simulate::<2>("squeeze_fixed", &fixed, &mut [&mut rigid])
        .is_some()
    {
        println!(
            "{STUDY}: squeeze_fixed (fixed sponge, plate at rest): {}",
            rigid.summary()
        );
    }
    let excess = log
        .absorbed
        .iter()
        .zip(&log.pore)
        .map(|(a, p)| (a - p) / pore0)
        .fold(Real::NEG_INFINITY, Real::max);
    study.check_at_most(
        case,
        "largest (absorbed - pore volume) / initial pore volume",
        excess,
        layer,
        "1",
    );
    // While the plate moves (from its first to its last change of position).
    let (t0, t1) = (0.2, 0.2 + c.squeeze_time);
    let mut lowest = Real::INFINITY;
    let mut rise: Real = 0.0;
    for (t, a) in log.time.iter().zip(&log.absorbed) {
        if *t >= t0 && *t <= t1 {
            lowest = lowest.min(*a);
            rise = rise.max(a - lowest);
        }
    }
    study.check_at_most(
        case,
        "largest rise of the absorbed volume while squeezed / initial pore volume",
        rise / pore0,
        layer,
        "1",
    );
    let first = |v: &[Real]| v.first().copied().unwrap_or(Real::NAN);
    let last = |v: &[Real]| v.last().copied().unwrap_or(Real::NAN);
    let lost_room = first(&log.pore) - last(&log.pore);
    let expelled = first(&log.absorbed) - last(&log.absorbed);
    println!(
        "{STUDY}: squeeze: solid volume {:.5} -> {:.5}, pore volume {:.5} -> {:.5}, absorbed {:.5} -> {:.5} (m^2)",
        first(&log.solid),
        last(&log.solid),
        first(&log.pore),
        last(&log.pore),
        first(&log.absorbed),
        last(&log.absorbed)
    );
    study.check(
        case,
        "water expelled / pore volume lost (at least 0.5)",
        expelled / lost_room,
        1.0,
        0.5,
        "1",
        expelled >= 0.5 * lost_room && lost_room > 0.0,
    );
    let mass: Real = sim.fluid().mass.iter().sum();
    study.check(
        case,
        "fluid mass after / before (exact)",
        mass / mass0,
        1.0,
        0.0,
        "1",
        mass == mass0 && sim.fluid().len() == count0,
    );
}

/// A saturated free block `[0.15, 0.25] × [0, 0.1]` (φ = 0.6, E = 1e5 Pa, ν = 0.25) in water, soaking for 1 s.
fn swell_case(study: &mut Study, c: &Config) {
    let case = "swell";
    let scene = Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": 1.0,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.4, 0.3]}}],
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.15, 0.0], "max": [0.25, 0.1]}}}},
            "porosity": 0.6, "solid_density": 1500.0, "kind": "elastic", "youngs_modulus": 1e5,
            "poisson_ratio": 0.25, "drag": 5.0, "saturated": true, "bloating": {beta}}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.4, 0.5], "open_top": true}}}}]
    }}"#,
        r = c.particle_radius,
        beta = c.bloating,
    ))
    .expect("the study's swelling scene is valid");
    let mut late = LateMean::after(0.75);
    let Some(_) = study.simulate::<2>(case, &scene, &mut [&mut late]) else {
        return;
    };
    let (area, saturation) = late.means();
    let measured = area - 1.0;
    let expected = (1.0 + c.bloating * saturation).powi(2) - 1.0;
    study.check_close(
        case,
        "relative area growth / (1 + beta S)^2 - 1 (Eq. 21)",
        measured / expected,
        1.0,
        0.2,
        "1",
    );
}

/// Means over the steps after `from` of the elastic bodies' volume ratio and the first body's saturation, and
/// of the sinking of the particles that start above `top` (when set).
struct LateMean {
    from: Real,
    top: Option<(Real, Vec<usize>, Vec<Real>)>,
    sums: [Real; 3],
    n: usize,
}

impl LateMean {
    fn after(from: Real) -> Self {
        Self {
            from,
            top: None,
            sums: [0.0; 3],
            n: 0,
        }
    }

    fn means(&self) -> (Real, Real) {
        let n = self.n.max(1) as Real;
        (self.sums[0] / n, self.sums[1] / n)
    }

    fn sinking(&self) -> Real {
        self.sums[2] / self.n.max(1) as Real
    }
}

impl Observer<2> for LateMean {
    fn start(&mut self, sim: &Simulation<2>) -> anyhow::Result<()> {
        if let Some((top, index, y0)) = &mut self.top {
            let x = &sim.solid().position;
            *index = (0..x.len()).filter(|&k| x[k][1] > *top).collect();
            *y0 = index.iter().map(|&k| x[k][1]).collect();
        }
        Ok(())
    }

    fn observe(&mut self, sim: &Simulation<2>, stats: &StepStats) -> anyhow::Result<()> {
        if stats.time <= self.from {
            return Ok(());
        }
        let e = sim.elastic().expect("an elastic body");
        self.sums[0] += e.volume_ratio(sim.solid());
        self.sums[1] += stats.bodies[0].saturation_mean;
        if let Some((_, index, y0)) = &self.top {
            let x = &sim.solid().position;
            self.sums[2] += index
                .iter()
                .zip(y0)
                .map(|(&k, y)| y - x[k][1])
                .sum::<Real>()
                / index.len().max(1) as Real;
        }
        self.n += 1;
        Ok(())
    }
}

/// A saturated column `[0.15, 0.25] × [0, 0.2]` (φ = 0.5, ρ_s = 3000, E = 1e5 Pa, ν = 0) pinned at its foot,
/// under water, wet moduli scaled by `1 + ζ S`: mean sinking of its top row over the last 0.5 s, and S.
fn wet_column(study: &mut Study, c: &Config, zeta: Real, case: &str) -> Option<(Real, Real)> {
    let scene = Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": 1.5,
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.4, 0.3]}}],
        "velocity_solver": {{"tolerance": 1e-6, "max_iterations": 500}},
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.15, 0.0], "max": [0.25, 0.2]}}}},
            "porosity": 0.5, "solid_density": 3000.0, "kind": "elastic", "youngs_modulus": 1e5,
            "poisson_ratio": 0.0, "drag": 5.0, "saturated": true,
            "stiffness_change_lambda": {zeta}, "stiffness_change_mu": {zeta},
            "pinned": {{"min": [0.15, 0.0], "max": [0.25, {pin}]}}}}],
        "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.4, 0.5], "open_top": true}}}}]
    }}"#,
        r = c.particle_radius,
        pin = 4.0 * c.particle_radius,
    ))
    .expect("the study's column scene is valid");
    let mut late = LateMean::after(1.0);
    late.top = Some((0.2 - 2.0 * c.particle_radius, Vec::new(), Vec::new()));
    study.simulate::<2>(case, &scene, &mut [&mut late])?;
    Some((late.sinking(), late.means().1))
}

fn soften_case(study: &mut Study, c: &Config) {
    let Some((stiff, _)) = wet_column(study, c, 0.0, "column_wet_stiff") else {
        return;
    };
    let Some((soft, saturation)) = wet_column(study, c, c.stiffness_change, "column_wet_soft")
    else {
        return;
    };
    let expected = 1.0 / (1.0 + c.stiffness_change * saturation);
    println!(
        "{STUDY}: soften: top sank {:.3} mm (stiff) and {:.3} mm (softened) at S = {saturation:.3}",
        stiff * 1e3,
        soft * 1e3
    );
    study.check_close(
        "soften",
        "softened / stiff sinking over 1 / (1 + zeta S) (Eq. 22)",
        (soft / stiff) / expected,
        1.0,
        0.25,
        "1",
    );
}

fn main() {
    let (mut study, config) = Study::start::<Config>(STUDY);
    squeeze_case(&mut study, &config);
    swell_case(&mut study, &config);
    soften_case(&mut study, &config);
    study.finish();
}
