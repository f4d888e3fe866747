//! `capillary_study` (the paper's Figs. 4, 6, 11): capillary rise in a fixed porous block standing in shallow water.
//!
//! A fixed porous block (`porosity`, `block_width` × `block_height`, drag `porous_viscosity`) stands on the floor of
//! a 2D tank between two pools of depth `water_level`, and starts dry. For each adhesion `α₀` of `adhesions` and
//! fall-off `β_cap` of `falloffs` (α₀ = 0 once) the run goes on until the wet and the saturated height both
//! changed by less than `settle_spacings` (0.25) particle spacings over the last second (or `max_time`). Measured in the block's interior (2H away from its sides), per
//! lattice row of solid particles: the **wet height** (going up from the floor, where the rows' mean saturation,
//! Eq. 12, first falls to 0.1, interpolated between row centres), the **saturated height** (the same for 0.9) and
//! the **outer water level** (mean top fluid particle plus r over the pools, 2H away from the block and the walls).
//!
//! The model's prediction (MODEL.md): the wet region climbs `Z* ≈ α₀ M₂/(d ρ g V_f)` above the outer level, linear
//! in α₀ and independent of β_cap; the saturated zone reaches about `(1 − β_cap) Z*`.
//!
//! Checks: with α₀ = 0 the wet height stays within 2H of the outer level; for each β_cap the rise above the level
//! grows strictly with α₀, linearly (R² ≥ 0.95 over the α₀ whose wet region stays below the block's top) with a
//! slope within ±50 % of `Z*/α₀`; for each α₀ > 0 the final wet height does not depend on β_cap (within 10 %) and
//! the saturated height is higher for the smaller β_cap. Writes `rise.csv`
//! (`adhesion,falloff,water_level,wet_height,saturated_height,predicted_rise`) and the report; the recording logs the
//! wet and saturated heights over time (`front/wet_height`, `front/saturated_height`), also written as `front.csv`
//! (`adhesion,falloff,time,wet_height,saturated_height,water_level`, one row per sample).

use polars::prelude::Column;
use porous_sph::fit::Line;
use porous_sph::kernel::CubicSpline;
use porous_sph::math::{Real, Vector};
use porous_sph::model::capillary::{adhesion_for_rise, kernel_second_moment};
use porous_sph::run::Observer;
use porous_sph::scene::{
    lattice_volume, Boundary, BoxShape, FluidBlock, FluidMaterial, PorousBody,
    PressureSolverSettings, Scene, Shape, TankShape, TimeStep,
};
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{
    require_fraction, require_non_negative, require_positive, Study, StudyConfig,
};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

const RHO_F: Real = 1000.0;
const G: Real = 9.81;

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Particle radius in metres (the study is 2D).
    particle_radius: Real,
    /// Adhesions α₀ (Eq. 13) to sweep, N/m.
    adhesions: Vec<Real>,
    /// Fall-offs β_cap (Eq. 13) to sweep, in [0, 1].
    falloffs: Vec<Real>,
    /// Depth of the two pools in metres.
    water_level: Real,
    /// Block height in metres.
    block_height: Real,
    /// Block width in metres.
    block_width: Real,
    /// Width of each pool in metres.
    pool_width: Real,
    /// Porosity of the block.
    porosity: Real,
    /// Drag viscosity μ_por of the block, Pa·s.
    porous_viscosity: Real,
    /// Fluid viscosity, Pa·s.
    viscosity: Real,
    /// Simulated seconds after which a run stops even if the front still moves.
    max_time: Real,
    /// A run ends when the wet and the saturated height both moved less than this many particle spacings in the
    /// last second (the issue asks for the wet height to move at most 1; a quarter lets the slow final creep
    /// finish, and the saturated zone fills in from below for seconds after the wet front has stopped).
    settle_spacings: Real,
    /// Simulated seconds between samples of the front.
    sample_interval: Real,
    /// Pressure solver tolerance.
    pressure_tolerance: Real,
    /// The 3D resolution runs of the physical parameter `capillary_rise` (null skips them; `--quick` does).
    slab: Option<Slab>,
}

/// The 3D resolution runs: a slab of a smaller block between two tank walls (second axis; z is up), at a coarse
/// particle radius and at half of it, with `capillary_rise` and with the raw `α₀` it maps to at the coarse radius.
/// In 3D the model's rise at a fixed `α₀` grows like `1/s` (`V_f = s³`); the physical parameter should remove that.
/// (In 2D it does not exist: `M₂ ∝ H²` and `V_f = s²`, which is why the sweep above cannot show it.)
#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Slab {
    /// Particle radius of the coarse runs in metres (the fine runs use half).
    particle_radius: Real,
    /// The physical capillary rise `Z*` in metres (scene field `capillary_rise`).
    rise: Real,
    /// Slab depth between the walls, metres.
    depth: Real,
    /// Block width, metres.
    block_width: Real,
    /// Block height, metres.
    block_height: Real,
    /// Width of each pool, metres.
    pool_width: Real,
    /// Depth of the pools, metres.
    water_level: Real,
}

impl Default for Slab {
    fn default() -> Self {
        Self {
            particle_radius: 0.0025,
            rise: 0.015,
            depth: 0.04,
            block_width: 0.06,
            block_height: 0.08,
            pool_width: 0.04,
            water_level: 0.03,
        }
    }
}

impl Slab {
    fn layout(&self, particle_radius: Real) -> Layout {
        Layout {
            particle_radius,
            pool_width: self.pool_width,
            block_width: self.block_width,
            block_height: self.block_height,
            water_level: self.water_level,
            depth: Some(self.depth),
            margin: 1.0,
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_positive(&[
            ("slab.particle_radius", self.particle_radius),
            ("slab.rise", self.rise),
            ("slab.depth", self.depth),
            ("slab.block_width", self.block_width),
            ("slab.block_height", self.block_height),
            ("slab.pool_width", self.pool_width),
            ("slab.water_level", self.water_level),
        ])?;
        let h = 4.0 * self.particle_radius;
        for (name, size) in [
            ("slab.depth", self.depth),
            ("slab.block_width", self.block_width),
            ("slab.pool_width", self.pool_width),
        ] {
            if size < 2.0 * h + 4.0 * self.particle_radius {
                return Err(format!(
                    "config field `{name}` must be at least 2H + 2 spacings = {} m at slab.particle_radius {} \
                     (the front is measured at least H from the walls and sides)",
                    2.0 * h + 4.0 * self.particle_radius,
                    self.particle_radius
                ));
            }
        }
        if self.water_level + self.rise >= self.block_height {
            return Err(
                "config fields `slab.water_level` + `slab.rise` must stay below `slab.block_height`".into(),
            );
        }
        Ok(())
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            particle_radius: 0.00125,
            adhesions: vec![0.0, 250.0, 500.0, 1000.0],
            falloffs: vec![0.5, 1.0],
            water_level: 0.04,
            block_height: 0.15,
            block_width: 0.1,
            pool_width: 0.1,
            porosity: 0.6,
            porous_viscosity: 0.2,
            viscosity: 0.01,
            max_time: 10.0,
            settle_spacings: 0.25,
            sample_interval: 0.1,
            pressure_tolerance: 5e-4,
            slab: Some(Slab::default()),
        }
    }
}

impl StudyConfig for Config {
    fn quick() -> Self {
        Self {
            particle_radius: 0.0025,
            slab: None,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("water_level", self.water_level),
            ("block_height", self.block_height),
            ("block_width", self.block_width),
            ("pool_width", self.pool_width),
            ("porous_viscosity", self.porous_viscosity),
            ("max_time", self.max_time),
            ("settle_spacings", self.settle_spacings),
            ("sample_interval", self.sample_interval),
            ("pressure_tolerance", self.pressure_tolerance),
        ])?;
        require_fraction(&[("porosity", self.porosity)])?;
        if self.water_level >= self.block_height {
            return Err("config field `water_level` must be below `block_height`".into());
        }
        if self.adhesions.len() < 3 || self.adhesions.iter().any(|a| !(a.is_finite() && *a >= 0.0))
        {
            return Err(
                "config field `adhesions` needs at least three values >= 0 (0 among them)".into(),
            );
        }
        if !self.adhesions.contains(&0.0) {
            return Err("config field `adhesions` must contain 0 (the reference run)".into());
        }
        if self.falloffs.len() < 2 || self.falloffs.iter().any(|b| !(0.0..=1.0).contains(b)) {
            return Err("config field `falloffs` needs at least two values in [0, 1]".into());
        }
        require_non_negative(&[("viscosity", self.viscosity)])?;
        self.slab.as_ref().map_or(Ok(()), Slab::validate)
    }
}

/// The pools-and-block layout of a run: the 2D sweep's, or the 3D slab's of the resolution runs.
#[derive(Clone, Copy, Debug)]
struct Layout {
    particle_radius: Real,
    pool_width: Real,
    block_width: Real,
    block_height: Real,
    water_level: Real,
    /// Depth of the 3D slab (the second axis, between tank walls); `None` for the 2D sweep.
    depth: Option<Real>,
    /// Distance of the measured interior from the block's sides, the pools' ends and the slab's walls, in kernel
    /// supports H.
    margin: Real,
}

impl Layout {
    /// The 2D sweep's layout.
    fn sweep(c: &Config) -> Self {
        Self {
            particle_radius: c.particle_radius,
            pool_width: c.pool_width,
            block_width: c.block_width,
            block_height: c.block_height,
            water_level: c.water_level,
            depth: None,
            margin: 2.0,
        }
    }

    /// x range of the block.
    fn block(&self) -> (Real, Real) {
        (self.pool_width, self.pool_width + self.block_width)
    }

    fn dim(&self) -> usize {
        if self.depth.is_some() {
            3
        } else {
            2
        }
    }

    /// Corners of the box `[x0, x1] × [z0, z1]` (× `[0, depth]` along the second axis in 3D).
    fn span(&self, x0: Real, x1: Real, z0: Real, z1: Real) -> (Vec<Real>, Vec<Real>) {
        match self.depth {
            Some(d) => (vec![x0, 0.0, z0], vec![x1, d, z1]),
            None => (vec![x0, z0], vec![x1, z1]),
        }
    }
}

/// How the block attracts water: the raw `α₀` of Eq. 13 (N/m) or the physical `capillary_rise` (m).
#[derive(Clone, Copy, Debug)]
enum Attraction {
    Adhesion(Real),
    Rise(Real),
}

fn scene(c: &Config, layout: &Layout, attraction: Attraction, falloff: Real) -> Scene {
    let (b0, b1) = layout.block();
    let length = b1 + layout.pool_width;
    let block = |x0: Real, x1: Real| {
        let (min, max) = layout.span(x0, x1, 0.0, layout.water_level);
        FluidBlock {
            min,
            max,
            velocity: None,
            ..Default::default()
        }
    };
    let (tank_min, tank_max) = layout.span(0.0, length, 0.0, layout.block_height + 0.05);
    let (body_min, body_max) = layout.span(b0, b1, 0.0, layout.block_height);
    let (adhesion, capillary_rise) = match attraction {
        Attraction::Adhesion(a) => (a, None),
        Attraction::Rise(z) => (0.0, Some(z)),
    };
    Scene {
        time_step: TimeStep::Fixed(1e-3),
        fluid: FluidMaterial {
            rest_density: RHO_F,
            viscosity: c.viscosity,
        },
        pressure_solver: PressureSolverSettings {
            tolerance: c.pressure_tolerance,
            max_iterations: 200,
            ..Default::default()
        },
        fluid_blocks: vec![block(0.0, b0), block(b1, length)],
        boundaries: vec![Boundary::Tank(TankShape {
            min: tank_min,
            max: tank_max,
            open_top: true,
        })],
        porous_bodies: vec![PorousBody {
            drag: c.porous_viscosity,
            adhesion,
            capillary_rise,
            adhesion_falloff: falloff,
            ..PorousBody::new(
                Shape::Box(BoxShape {
                    min: body_min,
                    max: body_max,
                }),
                c.porosity,
                1500.0,
            )
        }],
        ..Scene::new(layout.dim(), layout.particle_radius, c.max_time)
    }
}

/// One sample of the front: (time, wet height, saturated height, outer water level).
type FrontSample = (Real, Real, Real, Real);

/// The front now: (wet height, saturated height, outer water level).
fn front<const D: usize>(sim: &Simulation<D>, l: &Layout) -> (Real, Real, Real) {
    let (b0, b1) = l.block();
    let h = 4.0 * l.particle_radius;
    let s = 2.0 * l.particle_radius;
    let m = l.margin * h;
    let up = D - 1;
    // In the slab, only particles at least `m` from its two walls.
    let inside = |x: &Vector<D>| l.depth.is_none_or(|d| x[1] > m && x[1] < d - m);
    let rows = (l.block_height / s).ceil() as usize + 1;
    let (mut sum, mut count) = (vec![0.0; rows], vec![0u32; rows]);
    let solid = sim.solid();
    for (x, &sat) in solid.position.iter().zip(&solid.saturation) {
        if x[0] > b0 + m && x[0] < b1 - m && inside(x) {
            let j = ((x[up] - 0.5 * s) / s).round().max(0.0) as usize;
            if j < rows {
                sum[j] += sat;
                count[j] += 1;
            }
        }
    }
    // Where the row-mean saturation, going up from the floor, first falls to `threshold` (interpolated between
    // the row centres); the block's top if it never does, 0 if the lowest row is below it.
    let mean = |j: usize| sum[j] / count[j].max(1) as Real;
    let top = |threshold: Real| {
        let centre = |j: usize| (j as Real + 0.5) * s;
        match (0..rows).find(|&j| count[j] == 0 || mean(j) <= threshold) {
            Some(0) => 0.0,
            Some(j) if count[j] > 0 => {
                let (a, b) = (mean(j - 1), mean(j));
                centre(j - 1) + (a - threshold) / (a - b) * s
            }
            Some(j) => centre(j - 1) + 0.5 * s,
            None => l.block_height,
        }
    };
    let length = b1 + l.pool_width;
    let (mut tops, mut n) = (0.0, 0);
    let w = 2.0 * s;
    let mut columns: std::collections::BTreeMap<i64, Real> = Default::default();
    for x in &sim.fluid().position {
        let in_pool = (x[0] > m && x[0] < b0 - m) || (x[0] > b1 + m && x[0] < length - m);
        if in_pool && inside(x) && x[up] < l.water_level + 4.0 * h {
            let e = columns.entry((x[0] / w).floor() as i64).or_insert(0.0);
            *e = e.max(x[up]);
        }
    }
    for v in columns.values() {
        tops += v;
        n += 1;
    }
    let level = if n > 0 {
        tops / n as Real + 0.5 * s
    } else {
        Real::NAN
    };
    (top(0.1), top(0.9), level)
}

/// Samples the front, logs it, and stops the run once the wet and saturated heights settle (`settle_spacings`).
struct FrontProbe<'a> {
    config: &'a Config,
    layout: Layout,
    next: Real,
    history: Vec<FrontSample>,
    stop: &'a AtomicBool,
}

impl<const D: usize> Observer<D> for FrontProbe<'_> {
    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        if stats.time + 1e-12 < self.next {
            return Ok(());
        }
        self.next += self.config.sample_interval;
        let (wet, saturated, level) = front(sim, &self.layout);
        self.history.push((stats.time, wet, saturated, level));
        let window = (1.0 / self.config.sample_interval).round() as usize;
        if self.history.len() > window && stats.time > 1.0 {
            let then = self.history[self.history.len() - 1 - window];
            let moved = (wet - then.1).abs().max((saturated - then.2).abs());
            if moved < self.config.settle_spacings * 2.0 * self.layout.particle_radius {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
        Ok(())
    }
}

struct Rise {
    /// The sampled front: (time, wet height, saturated height, outer level).
    history: Vec<FrontSample>,
    adhesion: Real,
    falloff: Real,
    level: Real,
    wet: Real,
    saturated: Real,
    predicted: Real,
}

/// Runs case `case` of `layout` in `D` dimensions and logs its front under `entity` (`<entity>/wet_height`,
/// `<entity>/saturated_height`).
fn run_case<const D: usize>(
    study: &mut Study,
    c: &Config,
    layout: &Layout,
    (case, entity): (&str, &str),
    attraction: Attraction,
    falloff: Real,
) -> Option<Rise> {
    let stop = AtomicBool::new(false);
    let mut probe = FrontProbe {
        config: c,
        layout: *layout,
        next: c.sample_interval,
        history: Vec::new(),
        stop: &stop,
    };
    let scene = scene(c, layout, attraction, falloff);
    if let Err(e) = study.try_simulate_until::<D>(case, &scene, &mut [&mut probe], Some(&stop)) {
        study.record_unstable(case, &e);
        return None;
    }
    for &(t, wet, saturated, _) in &probe.history {
        let _ = study
            .recorder
            .log_scalar(&format!("{entity}/wet_height"), t, 0, wet);
        let _ = study
            .recorder
            .log_scalar(&format!("{entity}/saturated_height"), t, 0, saturated);
    }
    let &(t, wet, saturated, level) = probe.history.last()?;
    println!("capillary_study: case {case}: wet {wet:.4} m, saturated {saturated:.4} m, level {level:.4} m at {t:.2} s");
    let per = rise_per_adhesion(D, layout.particle_radius);
    let adhesion = match attraction {
        Attraction::Adhesion(a) => a,
        Attraction::Rise(z) => adhesion_for(D, layout.particle_radius, z),
    };
    let predicted = adhesion * per;
    Some(Rise {
        history: probe.history,
        adhesion,
        falloff,
        level,
        wet,
        saturated,
        predicted,
    })
}

/// The model's `Z*/α₀ = M₂/(d ρ g V_f)` at particle radius `r` in `dim` dimensions (MODEL.md, capillary rise).
fn rise_per_adhesion(dim: usize, r: Real) -> Real {
    kernel_second_moment(dim, 4.0 * r) / (RHO_F * G * fluid_volume(dim, r))
}

/// The `α₀` the solver maps a `capillary_rise` of `rise` metres to at particle radius `r` (the same call).
fn adhesion_for(dim: usize, r: Real, rise: Real) -> Real {
    adhesion_for_rise(dim, 4.0 * r, fluid_volume(dim, r), RHO_F, G, rise)
}

/// The fluid particle volume `V_f` at particle radius `r` in `dim` dimensions (the solver's lattice volume).
fn fluid_volume(dim: usize, r: Real) -> Real {
    if dim == 2 {
        lattice_volume(&CubicSpline::<2>::for_particle_radius(r), r)
    } else {
        lattice_volume(&CubicSpline::<3>::for_particle_radius(r), r)
    }
}

/// The 3D resolution runs of [`Slab`]: the coarse run (its `capillary_rise` is the raw `α₀` of both raw runs), and
/// at half the radius the raw `α₀` and the same `capillary_rise`. Checks: with `capillary_rise` the rise above the
/// pools changes by at most 10 % when the radius halves; with the raw `α₀` it changes by more than 10 % (the model
/// predicts 2×). Writes `slab.csv`.
fn slab_runs(study: &mut Study, c: &Config, slab: &Slab) {
    let (coarse, fine) = (slab.particle_radius, 0.5 * slab.particle_radius);
    let falloff = c.falloffs[0];
    let raw = adhesion_for(3, coarse, slab.rise);
    let runs = [
        (
            "slab_coarse",
            coarse,
            Attraction::Rise(slab.rise),
            "capillary_rise",
        ),
        (
            "slab_fine_rise",
            fine,
            Attraction::Rise(slab.rise),
            "capillary_rise",
        ),
        ("slab_fine_raw", fine, Attraction::Adhesion(raw), "adhesion"),
    ];
    let mut done = Vec::new();
    for (case, radius, attraction, parameter) in runs {
        let layout = slab.layout(radius);
        if let Some(r) = run_case::<3>(study, c, &layout, (case, case), attraction, falloff) {
            done.push((radius, parameter, r));
        }
    }
    let rise = |r: &Rise| r.wet - r.level;
    if let [(_, _, c0), (_, _, physical), (_, _, raw_fine)] = &done[..] {
        study.check_close(
            "slab",
            "rise(r/2)/rise(r) with capillary_rise",
            rise(physical) / rise(c0),
            1.0,
            0.1,
            "1",
        );
        let ratio = rise(raw_fine) / rise(c0);
        study.check(
            "slab",
            "rise(r/2)/rise(r) with raw alpha0 (changes: |ratio - 1| > 0.1)",
            ratio,
            2.0,
            0.0,
            "1",
            (ratio - 1.0).abs() > 0.1,
        );
    } else {
        study.check(
            "slab",
            "slab runs that ended without instability",
            done.len() as Real,
            3.0,
            0.0,
            "runs",
            false,
        );
    }
    study.write_table(
        "slab.csv",
        vec![
            Column::new(
                "particle_radius".into(),
                done.iter().map(|d| d.0).collect::<Vec<Real>>(),
            ),
            Column::new(
                "parameter".into(),
                done.iter().map(|d| d.1).collect::<Vec<&str>>(),
            ),
            Column::new(
                "adhesion".into(),
                done.iter().map(|d| d.2.adhesion).collect::<Vec<Real>>(),
            ),
            Column::new(
                "water_level".into(),
                done.iter().map(|d| d.2.level).collect::<Vec<Real>>(),
            ),
            Column::new(
                "wet_height".into(),
                done.iter().map(|d| d.2.wet).collect::<Vec<Real>>(),
            ),
            Column::new(
                "rise".into(),
                done.iter().map(|d| rise(&d.2)).collect::<Vec<Real>>(),
            ),
            Column::new(
                "predicted_rise".into(),
                done.iter().map(|d| d.2.predicted).collect::<Vec<Real>>(),
            ),
        ],
    );
}

fn main() {
    let (mut study, c) = Study::start::<Config>("capillary_study");
    let h = 4.0 * c.particle_radius;
    let mut rises = Vec::new();
    let sweep = Layout::sweep(&c);
    let sweep_case = |alpha: Real, beta: Real| format!("a{alpha}_b{beta}");
    if let Some(r) = run_case::<2>(
        &mut study,
        &c,
        &sweep,
        (&sweep_case(0.0, c.falloffs[0]), "front"),
        Attraction::Adhesion(0.0),
        c.falloffs[0],
    ) {
        study.check_at_most(
            "a0",
            "wet height above the water level without adhesion (m)",
            r.wet - r.level,
            2.0 * h,
            "m",
        );
        rises.push(r);
    }
    let reference = rises.first().map(|r| r.wet - r.level);
    for &beta in &c.falloffs {
        let mut points: Vec<(Real, Real)> = reference.map(|z| vec![(0.0, z)]).unwrap_or_default();
        for &alpha in c.adhesions.iter().filter(|a| **a > 0.0) {
            if let Some(r) = run_case::<2>(
                &mut study,
                &c,
                &sweep,
                (&sweep_case(alpha, beta), "front"),
                Attraction::Adhesion(alpha),
                beta,
            ) {
                points.push((alpha, r.wet - r.level));
                rises.push(r);
            }
        }
        let case = format!("b{beta}");
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        let strictly = points.windows(2).all(|w| w[1].1 > w[0].1);
        study.check(
            &case,
            "rise grows strictly with adhesion (1 = yes)",
            strictly as u8 as Real,
            1.0,
            0.0,
            "bool",
            strictly,
        );
        // The linear part: runs whose wet region stayed below the block's top by H.
        let below: Vec<(Real, Real)> = points
            .iter()
            .copied()
            .filter(|p| p.1 < c.block_height - c.water_level - h)
            .collect();
        if below.len() >= 3 {
            let (x, y): (Vec<Real>, Vec<Real>) = below.iter().copied().unzip();
            let Line {
                slope,
                r_squared: r2,
                ..
            } = Line::fit(&x, &y);
            let predicted = rise_per_adhesion(2, c.particle_radius);
            study.check(
                &case,
                "R^2 of rise against adhesion",
                r2,
                1.0,
                0.05,
                "1",
                r2 >= 0.95,
            );
            study.check_close(
                &case,
                "slope of rise / predicted Z*/alpha0",
                slope / predicted,
                1.0,
                0.5,
                "1",
            );
        } else {
            study.check(
                &case,
                "runs below the block top for the linear fit",
                below.len() as Real,
                3.0,
                0.0,
                "1",
                false,
            );
        }
    }
    // β_cap: the wet height does not depend on it; the saturated height rises as it falls.
    for &alpha in c.adhesions.iter().filter(|a| **a > 0.0) {
        let by_beta: Vec<&Rise> = rises.iter().filter(|r| r.adhesion == alpha).collect();
        if by_beta.len() < 2 {
            continue;
        }
        let case = format!("a{alpha}");
        let wet: Vec<Real> = by_beta.iter().map(|r| r.wet).collect();
        let (lo, hi) = wet
            .iter()
            .fold((Real::INFINITY, 0.0 as Real), |(a, b), &w| {
                (a.min(w), b.max(w))
            });
        study.check_at_most(
            &case,
            "wet height spread over falloffs (max/min - 1)",
            hi / lo - 1.0,
            0.10,
            "1",
        );
        let mut sorted = by_beta.clone();
        sorted.sort_by(|a, b| a.falloff.total_cmp(&b.falloff));
        let falls = sorted.windows(2).all(|w| w[0].saturated > w[1].saturated);
        study.check(
            &case,
            "saturated height higher for smaller falloff (1 = yes)",
            falls as u8 as Real,
            1.0,
            0.0,
            "bool",
            falls,
        );
    }
    let col = |f: fn(&Rise) -> Real| rises.iter().map(f).collect::<Vec<Real>>();
    study.write_table(
        "rise.csv",
        vec![
            Column::new("adhesion".into(), col(|r| r.adhesion)),
            Column::new("falloff".into(), col(|r| r.falloff)),
            Column::new("water_level".into(), col(|r| r.level)),
            Column::new("wet_height".into(), col(|r| r.wet)),
            Column::new("saturated_height".into(), col(|r| r.saturated)),
            Column::new("predicted_rise".into(), col(|r| r.predicted)),
        ],
    );
    if let Some(slab) = &c.slab {
        slab_runs(&mut study, &c, slab);
    }
    let rows = |f: &dyn Fn(&Rise, &FrontSample) -> Real| {
        rises
            .iter()
            .flat_map(|r| r.history.iter().map(move |h| f(r, h)))
            .collect::<Vec<Real>>()
    };
    study.write_table(
        "front.csv",
        vec![
            Column::new("adhesion".into(), rows(&|r, _| r.adhesion)),
            Column::new("falloff".into(), rows(&|r, _| r.falloff)),
            Column::new("time".into(), rows(&|_, h| h.0)),
            Column::new("wet_height".into(), rows(&|_, h| h.1)),
            Column::new("saturated_height".into(), rows(&|_, h| h.2)),
            Column::new("water_level".into(), rows(&|_, h| h.3)),
        ],
    );
    study.finish();
}
