//! `seepage_study` (the paper's Fig. 5 and Fig. 10): flow through fixed porous solids against Darcy's law, and
//! implicit against explicit coupling.
//!
//! (a) **Darcy column.** A saturated porous column fills a 2D channel from wall to wall above an empty sump and
//!     drains under gravity. With the pressure near zero inside (free surfaces above and below) the water moves
//!     at the terminal interstitial speed `u_∞ = φ ρ g / (C_d μ_por)` of MODEL.md (`C_d ≈ 39.5/H²` in 2D,
//!     `37.0/H²` in 3D). Measured: the mean downward speed of the water in the column's interior (2H away from its
//!     ends), averaged over `[measure_from, drain_time]`. Checks: within 15 % of `u_∞` for every `μ_por` of
//!     `drag_viscosities`; `speed × μ_por` constant within 5 % (max/min − 1); the speed independent of the time
//!     step within 5 % for `time_steps` (at the middle `μ_por`).
//! (b) **Jet against a porous wall.** A block of water moving at `jet_speed` (no gravity) hits a fixed porous
//!     slab, at Δt = 1 ms, for `wall_drag_viscosities` (10 and 100 Pa·s), with implicit and explicit coupling.
//!     Checks: the implicit runs are stable with bounded energy (largest kinetic energy ≤ 1.05 × the initial one:
//!     without gravity drag, viscosity and pressure can only take energy out) and slow the water at the slab
//!     (mean speed of the water within H of its face and inside it, after the jet arrived, ≤ half the jet speed). The explicit runs are recorded as they are; the check is
//!     that at the largest `μ_por` the explicit run is measurably worse: unstable, or a largest kinetic energy
//!     above the implicit one by more than 5 %, or faster water in the slab.
//!
//! (c) **Physical parameters.** The column again with `permeability` (m²) instead of `μ_por`, at `particle_radius`
//!     and at half of it, and with the smallest raw `μ_por` at both radii. Checks: with the permeability the speed at
//!     r/2 is within 10 % of the speed at r; with the raw `μ_por` it is not (`C_d ∝ 1/H²`: a quarter is expected).
//!     Writes `resolution.csv` (`particle_radius,raw_speed,permeability_speed`).
//!
//! Writes `darcy.csv` (`drag_viscosity,dt,porosity,speed,expected_speed,speed_times_drag`) and `wall.csv`
//! (`drag_viscosity,coupling,stable,max_kinetic_energy_ratio,mean_speed_in_wall,steps,message`).

use polars::prelude::Column;
use porous_sph::math::Real;
use porous_sph::model::drag::darcy_coefficient;
use porous_sph::run::Observer;
use porous_sph::scene::{
    Boundary, BoxShape, Coupling, FluidBlock, FluidMaterial, PorousBody, PressureSolverSettings,
    Scene, Shape, TankShape, TimeStep, VelocitySolverSettings,
};
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{
    require_dim, require_fraction, require_parts, require_positive, Study, StudyConfig,
};
use serde::{Deserialize, Serialize};

const STUDY: &str = "seepage_study";

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Space dimension (2 or 3).
    dim: usize,
    /// Particle radius in metres.
    particle_radius: Real,
    /// Porosity of the column and the slab.
    porosity: Real,
    /// Channel width in metres (and depth in 3D).
    channel_width: Real,
    /// Column height in metres.
    column_height: Real,
    /// Drag viscosities `μ_por` of the Darcy column in Pa·s (the spread check needs at least two).
    drag_viscosities: Vec<Real>,
    /// Time steps of the Δt-independence check in seconds (run at the middle drag viscosity).
    time_steps: Vec<Real>,
    /// Time step of the other runs in seconds.
    dt: Real,
    /// The column speed is averaged from this time on (seconds) ...
    measure_from: Real,
    /// ... to the end of the run (seconds).
    drain_time: Real,
    /// Intrinsic permeability in m² of the resolution check (c); the default matches the middle `μ_por` at the
    /// quick radius 5 mm (`μ_por = φ² μ / (C_d k)`).
    permeability: Real,
    /// Drag viscosities of the jet runs in Pa·s.
    wall_drag_viscosities: Vec<Real>,
    /// Porosity of the slab the jet hits.
    wall_porosity: Real,
    /// Height of the jet channel in metres (the jet is 1.5 × as long; the slab as thick as the channel is high).
    wall_height: Real,
    /// Speed of the jet in m/s.
    jet_speed: Real,
    /// Simulated seconds of each jet run.
    jet_time: Real,
    /// Fluid viscosity in Pa·s.
    viscosity: Real,
    /// Pressure solver tolerance. The velocity noise a solve leaves is about `tolerance · L / Δt` (see
    /// `water_column_study`); the drainage speeds here are mm/s, so the default is 1e-5 (at 5e-4 the run at
    /// Δt = 0.5 ms drained 43 % too fast).
    pressure_tolerance: Real,
    /// Relative residual at which the coupled velocity solve (CG) stops.
    cg_tolerance: Real,
    /// Which parts run: `darcy` (a), `resolution` (c, physical parameters) and `wall` (the jet).
    parts: Vec<String>,
}

/// The parts of the study, in the order they run.
const PARTS: [&str; 3] = ["darcy", "resolution", "wall"];

impl Default for Config {
    fn default() -> Self {
        Self {
            dim: 2,
            particle_radius: 0.0025,
            porosity: 0.6,
            channel_width: 0.1,
            column_height: 0.4,
            drag_viscosities: vec![5.0, 10.0, 20.0],
            time_steps: vec![0.0005, 0.001, 0.002],
            dt: 0.001,
            measure_from: 0.3,
            drain_time: 1.0,
            permeability: 3.6e-9,
            wall_drag_viscosities: vec![10.0, 100.0],
            wall_porosity: 0.8,
            wall_height: 0.2,
            jet_speed: 2.0,
            jet_time: 0.3,
            viscosity: 0.01,
            pressure_tolerance: 1e-5,
            cg_tolerance: 1e-4,
            parts: PARTS.iter().map(|p| p.to_string()).collect(),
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
        require_dim(self.dim)?;
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("wall_height", self.wall_height),
            ("channel_width", self.channel_width),
            ("column_height", self.column_height),
            ("dt", self.dt),
            ("measure_from", self.measure_from),
            ("drain_time", self.drain_time),
            ("jet_speed", self.jet_speed),
            ("jet_time", self.jet_time),
            ("pressure_tolerance", self.pressure_tolerance),
            ("permeability", self.permeability),
            ("cg_tolerance", self.cg_tolerance),
        ])?;
        require_parts(&self.parts, &PARTS)?;
        require_fraction(&[
            ("porosity", self.porosity),
            ("wall_porosity", self.wall_porosity),
        ])?;
        if self.measure_from >= self.drain_time {
            return Err("config field `measure_from` must be less than `drain_time`".into());
        }
        if self.drag_viscosities.is_empty() {
            return Err("config field `drag_viscosities` needs at least one value".into());
        }
        for (name, list) in [
            ("drag_viscosities", &self.drag_viscosities),
            ("time_steps", &self.time_steps),
            ("wall_drag_viscosities", &self.wall_drag_viscosities),
        ] {
            if let Some(v) = list.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(format!(
                    "config field `{name}` must hold numbers > 0 (got {v})"
                ));
            }
        }
        Ok(())
    }
}

/// A vector of `dim` components, `horizontal` on the first axes and `vertical` on the last.
fn point(dim: usize, horizontal: Real, vertical: Real) -> Vec<Real> {
    let mut v = vec![horizontal; dim];
    v[dim - 1] = vertical;
    v
}

fn base_scene(c: &Config, dt: Real, end_time: Real) -> Scene {
    Scene {
        time_step: TimeStep::Fixed(dt),
        fluid: FluidMaterial {
            rest_density: 1000.0,
            viscosity: c.viscosity,
        },
        pressure_solver: PressureSolverSettings {
            tolerance: c.pressure_tolerance,
            max_iterations: 200,
            ..Default::default()
        },
        velocity_solver: VelocitySolverSettings {
            tolerance: c.cg_tolerance,
            ..Default::default()
        },
        coupling: Coupling::Implicit,
        ..Scene::new(c.dim, c.particle_radius, end_time)
    }
}

fn porous_box(
    porosity: Real,
    min: Vec<Real>,
    max: Vec<Real>,
    drag: Real,
    saturated: bool,
) -> PorousBody {
    PorousBody {
        drag,
        saturated,
        ..PorousBody::new(Shape::Box(BoxShape { min, max }), porosity, 1500.0)
    }
}

/// The channel: a column `[sump, sump + column_height]` above an empty sump of the same height.
fn column_scene(c: &Config, drag: Real, dt: Real) -> (Scene, Real, Real) {
    let d = c.dim;
    let (w, hc) = (c.channel_width, c.column_height);
    let (bottom, top) = (hc, 2.0 * hc);
    let mut s = base_scene(c, dt, c.drain_time);
    s.boundaries = vec![Boundary::Tank(TankShape {
        min: vec![0.0; d],
        max: point(d, w, top + 0.25 * hc),
        open_top: true,
    })];
    s.porous_bodies = vec![porous_box(
        c.porosity,
        point(d, 0.0, bottom),
        point(d, w, top),
        drag,
        true,
    )];
    // A thin film of water on the floor of the sump (a scene needs fluid outside the body's pores too).
    s.fluid_blocks = vec![FluidBlock {
        min: vec![0.0; d],
        max: point(d, w, 2.0 * c.particle_radius),
        velocity: None,
        ..Default::default()
    }];
    (s, bottom, top)
}

/// Mean downward speed of the water in the column's interior, per step.
struct ColumnProbe {
    lo: Real,
    hi: Real,
    from: Real,
    speeds: Vec<Real>,
}

impl<const D: usize> Observer<D> for ColumnProbe {
    fn observe(&mut self, sim: &Simulation<D>, s: &StepStats) -> anyhow::Result<()> {
        if s.time < self.from {
            return Ok(());
        }
        let f = sim.fluid();
        let (sum, n) = f
            .position
            .iter()
            .zip(&f.velocity)
            .filter(|(x, _)| x[D - 1] > self.lo && x[D - 1] < self.hi)
            .fold((0.0, 0usize), |(a, n), (_, v)| (a - v[D - 1], n + 1));
        if n > 0 {
            self.speeds.push(sum / n as Real);
        }
        Ok(())
    }
}

struct DarcyRow {
    drag: Real,
    dt: Real,
    speed: Real,
    expected: Real,
}

/// Runs the draining column as `case` and returns the mean interstitial speed of its interior.
fn column_speed<const D: usize>(
    study: &mut Study,
    c: &Config,
    case: &str,
    scene: &Scene,
) -> Option<Real> {
    let (bottom, top) = (c.column_height, 2.0 * c.column_height);
    let h = 4.0 * scene.particle_radius;
    let mut probe = ColumnProbe {
        lo: bottom + 2.0 * h,
        hi: top - 2.0 * h,
        from: c.measure_from,
        speeds: Vec::new(),
    };
    study.simulate::<D>(case, scene, &mut [&mut probe])?;
    Some(probe.speeds.iter().sum::<Real>() / probe.speeds.len().max(1) as Real)
}

fn darcy_run<const D: usize>(
    study: &mut Study,
    c: &Config,
    drag: Real,
    dt: Real,
) -> Option<DarcyRow> {
    let case = format!("darcy_mu{drag}_dt{}ms", dt * 1e3);
    let (scene, _, _) = column_scene(c, drag, dt);
    let h = 4.0 * c.particle_radius;
    let speed = column_speed::<D>(study, c, &case, &scene)?;
    let expected = c.porosity * 1000.0 * 9.81 / (darcy_coefficient(D, h) * drag);
    Some(DarcyRow {
        drag,
        dt,
        speed,
        expected,
    })
}

fn darcy<const D: usize>(study: &mut Study, c: &Config) {
    let mut rows = Vec::new();
    for &mu in &c.drag_viscosities {
        if let Some(r) = darcy_run::<D>(study, c, mu, c.dt) {
            let case = format!("darcy_mu{mu}");
            study.check_close(
                &case,
                "interstitial speed / u_inf",
                r.speed / r.expected,
                1.0,
                0.15,
                "1",
            );
            rows.push(r);
        }
    }
    let products: Vec<Real> = rows.iter().map(|r| r.speed * r.drag).collect();
    if products.len() == c.drag_viscosities.len() && products.len() >= 2 {
        let (lo, hi) = products
            .iter()
            .fold((Real::INFINITY, 0.0 as Real), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        study.check_at_most(
            "darcy",
            "speed x mu_por spread (max/min - 1)",
            hi / lo - 1.0,
            0.05,
            "1",
        );
    }
    let mid = c.drag_viscosities[c.drag_viscosities.len() / 2];
    let mut by_dt = Vec::new();
    for &dt in &c.time_steps {
        let found = rows
            .iter()
            .find(|r| r.drag == mid && (r.dt - dt).abs() < 1e-12)
            .map(|r| r.speed);
        let speed = match found {
            Some(s) => Some(s),
            None => darcy_run::<D>(study, c, mid, dt).map(|r| {
                let s = r.speed;
                rows.push(r);
                s
            }),
        };
        if let Some(s) = speed {
            by_dt.push(s);
        }
    }
    if by_dt.len() == c.time_steps.len() && by_dt.len() >= 2 {
        let (lo, hi) = by_dt
            .iter()
            .fold((Real::INFINITY, 0.0 as Real), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        study.check_at_most(
            &format!("darcy_mu{mid}"),
            "speed spread over time steps (max/min - 1)",
            hi / lo - 1.0,
            0.05,
            "1",
        );
    }
    let col = |f: fn(&DarcyRow) -> Real| -> Vec<Real> { rows.iter().map(f).collect() };
    let porosity = vec![c.porosity; rows.len()];
    study.write_table(
        "darcy.csv",
        vec![
            Column::new("drag_viscosity".into(), col(|r| r.drag)),
            Column::new("dt".into(), col(|r| r.dt)),
            Column::new("porosity".into(), porosity),
            Column::new("speed".into(), col(|r| r.speed)),
            Column::new("expected_speed".into(), col(|r| r.expected)),
            Column::new("speed_times_drag".into(), col(|r| r.speed * r.drag)),
        ],
    );
}

/// (c) Physical parameters: the column with `permeability` instead of `μ_por`, at `particle_radius` and at half of
/// it, against the raw `μ_por` (the smallest of `drag_viscosities`) at the same two radii. (The middle one, 10 Pa·s,
/// blew up at r/2 = 2.5 mm in step 5 of the saturated start, at 64 m/s: `C_d μ_por` is four times larger there; a
/// stability finding recorded for the stability study.)
fn resolution<const D: usize>(study: &mut Study, c: &Config) {
    let mid = c.drag_viscosities[0];
    let half = Config {
        particle_radius: 0.5 * c.particle_radius,
        ..c.clone()
    };
    // Per radius: (radius, raw speed, permeability speed); NaN where a run did not finish.
    let mut radius = Vec::new();
    let mut raw_speed = Vec::new();
    let mut physical_speed = Vec::new();
    for (label, cfg) in [("r", c), ("r_half", &half)] {
        let (raw, _, _) = column_scene(cfg, mid, cfg.dt);
        let (mut physical, _, _) = column_scene(cfg, 0.0, cfg.dt);
        physical.porous_bodies[0].permeability = Some(c.permeability);
        let nan = Real::NAN;
        radius.push(cfg.particle_radius);
        raw_speed.push(
            column_speed::<D>(study, cfg, &format!("raw_mu{mid}_{label}"), &raw).unwrap_or(nan),
        );
        physical_speed.push(
            column_speed::<D>(study, cfg, &format!("permeability_{label}"), &physical)
                .unwrap_or(nan),
        );
    }
    let (physical, raw) = (
        physical_speed[1] / physical_speed[0],
        raw_speed[1] / raw_speed[0],
    );
    study.check_close(
        "resolution",
        "speed(r/2)/speed(r) with permeability",
        physical,
        1.0,
        0.10,
        "1",
    );
    // C_d ∝ 1/H²: at fixed μ_por the speed falls to a quarter when r halves.
    study.check(
        "resolution",
        "speed(r/2)/speed(r) with raw mu_por (changes: |ratio - 1| > 0.1)",
        raw,
        0.25,
        0.0,
        "1",
        (raw - 1.0).abs() > 0.10,
    );
    study.write_table(
        "resolution.csv",
        vec![
            Column::new("particle_radius".into(), radius),
            Column::new("raw_speed".into(), raw_speed),
            Column::new("permeability_speed".into(), physical_speed),
        ],
    );
}

/// Largest kinetic energy, and the mean speed of the water at and inside the slab once the jet has reached it.
struct WallProbe {
    slab: (Real, Real),
    from: Real,
    max_kinetic_energy: Real,
    speeds: Vec<Real>,
}

impl<const D: usize> Observer<D> for WallProbe {
    fn observe(&mut self, sim: &Simulation<D>, s: &StepStats) -> anyhow::Result<()> {
        self.max_kinetic_energy = self.max_kinetic_energy.max(s.kinetic_energy);
        if s.time < self.from {
            return Ok(());
        }
        let f = sim.fluid();
        let (sum, n) = f
            .position
            .iter()
            .zip(&f.velocity)
            .filter(|(x, _)| x[0] > self.slab.0 && x[0] < self.slab.1)
            .fold((0.0, 0usize), |(a, n), (_, v)| (a + v.norm(), n + 1));
        if n > 0 {
            self.speeds.push(sum / n as Real);
        }
        Ok(())
    }
}

struct WallRow {
    drag: Real,
    coupling: &'static str,
    stable: bool,
    energy_ratio: Real,
    speed_in_wall: Real,
    steps: u64,
    message: String,
}

fn jet<const D: usize>(study: &mut Study, c: &Config, drag: Real, coupling: Coupling) -> WallRow {
    let d = D;
    let name = if coupling == Coupling::Implicit {
        "implicit"
    } else {
        "explicit"
    };
    let case = format!("wall_mu{drag}_{name}");
    let w = c.wall_height;
    let r = c.particle_radius;
    // Channel [0, 6w] along x; the jet block [0.5w, 2w]; the slab [3w, 4w]; height w (depth w in 3D).
    let mut s = base_scene(c, 1e-3, c.jet_time);
    s.gravity = Some(vec![0.0; d]);
    s.coupling = coupling;
    let mut tank_max = vec![w; d];
    tank_max[0] = 6.0 * w;
    s.boundaries = vec![Boundary::Tank(TankShape {
        min: vec![0.0; d],
        max: tank_max,
        open_top: false,
    })];
    let mut block_min = vec![0.0; d];
    block_min[0] = 0.5 * w;
    let mut block_max = vec![w; d];
    block_max[0] = 2.0 * w;
    let mut velocity = vec![0.0; d];
    velocity[0] = c.jet_speed;
    s.fluid_blocks = vec![FluidBlock {
        min: block_min,
        max: block_max,
        velocity: Some(velocity),
        ..Default::default()
    }];
    let mut slab_min = vec![0.0; d];
    slab_min[0] = 3.0 * w;
    let mut slab_max = vec![w; d];
    slab_max[0] = 4.0 * w;
    s.porous_bodies = vec![porous_box(c.wall_porosity, slab_min, slab_max, drag, false)];
    // The water at the slab's face (within H of it) and inside it, once the jet's front has arrived.
    let mut probe = WallProbe {
        slab: (3.0 * w - 4.0 * r, 4.0 * w - r),
        from: w / c.jet_speed + 0.02,
        max_kinetic_energy: 0.0,
        speeds: Vec::new(),
    };
    let initial = {
        let n: f64 = (0..d)
            .map(|k| if k == 0 { 1.5 * w } else { w })
            .product::<f64>();
        0.5 * 1000.0 * n * c.jet_speed * c.jet_speed
    };
    let result = study.try_simulate::<D>(&case, &s, &mut [&mut probe]);
    let (stable, steps, message) = match &result {
        Ok(sim) => (true, sim.step_count(), String::new()),
        Err(m) => (false, 0, m.clone()),
    };
    if !stable {
        println!("{STUDY}: case {case}: {message}");
    }
    let speed = if probe.speeds.is_empty() {
        0.0
    } else {
        probe.speeds.iter().sum::<Real>() / probe.speeds.len() as Real
    };
    WallRow {
        drag,
        coupling: name,
        stable,
        energy_ratio: probe.max_kinetic_energy / initial,
        speed_in_wall: speed,
        steps,
        message,
    }
}

fn wall<const D: usize>(study: &mut Study, c: &Config) {
    let mut rows = Vec::new();
    for &mu in &c.wall_drag_viscosities {
        let imp = jet::<D>(study, c, mu, Coupling::Implicit);
        let exp = jet::<D>(study, c, mu, Coupling::Explicit);
        let case = format!("wall_mu{mu}");
        study.check(
            &case,
            "implicit run stable",
            imp.stable as u8 as Real,
            1.0,
            0.0,
            "bool",
            imp.stable,
        );
        study.check_at_most(
            &case,
            "implicit max kinetic energy / initial",
            imp.energy_ratio,
            1.05,
            "1",
        );
        study.check_at_most(
            &case,
            "implicit mean speed at and in the wall / jet speed",
            imp.speed_in_wall / c.jet_speed,
            0.5,
            "1",
        );
        study.check(
            &case,
            "explicit run stable, reported",
            exp.stable as u8 as Real,
            1.0,
            0.0,
            "bool",
            true,
        );
        study.check(
            &case,
            "explicit max kinetic energy / initial, reported",
            exp.energy_ratio,
            imp.energy_ratio,
            0.0,
            "1",
            true,
        );
        rows.push(imp);
        rows.push(exp);
    }
    let strongest = c.wall_drag_viscosities.iter().cloned().fold(0.0, Real::max);
    let pick = |coupling: &str| {
        rows.iter()
            .find(|r| r.drag == strongest && r.coupling == coupling)
    };
    if let (Some(imp), Some(exp)) = (pick("implicit"), pick("explicit")) {
        let worse = !exp.stable
            || exp.energy_ratio > 1.05 * imp.energy_ratio
            || exp.speed_in_wall > 1.05 * imp.speed_in_wall;
        study.check(
            &format!("wall_mu{strongest}"),
            "explicit measurably worse than implicit (unstable, energy or speed in the wall)",
            worse as u8 as Real,
            1.0,
            0.0,
            "bool",
            worse,
        );
    }
    study.write_table(
        "wall.csv",
        vec![
            Column::new(
                "drag_viscosity".into(),
                rows.iter().map(|r| r.drag).collect::<Vec<_>>(),
            ),
            Column::new(
                "coupling".into(),
                rows.iter().map(|r| r.coupling).collect::<Vec<_>>(),
            ),
            Column::new(
                "stable".into(),
                rows.iter().map(|r| r.stable).collect::<Vec<_>>(),
            ),
            Column::new(
                "max_kinetic_energy_ratio".into(),
                rows.iter().map(|r| r.energy_ratio).collect::<Vec<_>>(),
            ),
            Column::new(
                "mean_speed_in_wall".into(),
                rows.iter().map(|r| r.speed_in_wall).collect::<Vec<_>>(),
            ),
            Column::new(
                "steps".into(),
                rows.iter().map(|r| r.steps).collect::<Vec<_>>(),
            ),
            Column::new(
                "message".into(),
                rows.iter().map(|r| r.message.as_str()).collect::<Vec<_>>(),
            ),
        ],
    );
}

/// Runs the configured parts in their order.
fn run_parts<const D: usize>(study: &mut Study, c: &Config) {
    let runs = |part: &str| c.parts.iter().any(|p| p == part);
    if runs("darcy") {
        darcy::<D>(study, c);
    }
    if runs("resolution") {
        resolution::<D>(study, c);
    }
    if runs("wall") {
        wall::<D>(study, c);
    }
}

fn main() {
    let (mut study, config) = Study::start::<Config>(STUDY);
    if config.dim == 2 {
        run_parts::<2>(&mut study, &config);
    } else {
        run_parts::<3>(&mut study, &config);
    }
    study.finish();
}
