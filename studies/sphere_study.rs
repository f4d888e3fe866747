//! `sphere_study` (the paper's Fig. 8): porous rigid spheres dropped into a tank of water, against Archimedes.
//!
//! Each sphere of `spheres` (`solid_density`, `porosity`, `radius`) starts dry, at rest, `release_gap` above the
//! water surface, and moves as a rigid body (`kind: rigid`) under gravity and the fluid's pressure and drag. Its
//! pores fill as it sinks in. Archimedes (MODEL.md): a porous body floats iff `ρ_s⁰ < ρ_f⁰`, whatever its
//! porosity, and a floater whose pores below the waterline are full is submerged to the fraction `ρ_s⁰/ρ_f⁰`; among
//! sinkers the larger net weight `(1 − φ)(ρ_s⁰ − ρ_f⁰)` per volume lands first.
//!
//! Measured per sphere: whether it floats at the end (its top above the water surface) or has landed (its lowest
//! point within 1.5 spacings of the floor; the first such time is its landing time); for floaters the submerged
//! fraction averaged over the last `settle_window` seconds, from the centre height, the sphere's sampled radius
//! (`(3 V / 4π)^{1/3}` of its particles' volume) and the water surface measured away from the spheres (top fluid
//! particle per column of width 2·2r whose centre is more than a radius plus the kernel support `H` from every
//! sphere's axis, plus r, averaged over the columns). The surface is checked against the level that volume
//! conservation gives (`A L = V_fluid + Σ (1 − φ) V_below(L)` over the tank's floor area `A`), within a particle
//! spacing: the measured waterline is where the fluid's volume says it must be.
//!
//! Checks: floats iff `solid_density < ρ_f⁰`; a floater's submerged fraction within 0.04 of `solid_density/ρ_f⁰`
//! (capillarity is off); every sinker lands, in the order of its net weight. Writes `spheres.csv`
//! (`sphere,solid_density,porosity,floats_expected,floats_measured,submerged_fraction,expected_submerged_fraction,
//! landing_time`), `trajectories.csv` (`time,sphere,center_height,vertical_velocity,submerged_fraction,
//! saturation_mean`, every 0.05 s) and the report; the recording shows the spheres coloured by saturation.

use polars::prelude::Column;
use porous_sph::math::Real;
use porous_sph::run::Observer;
use porous_sph::scene::{
    BodyKind, Boundary, FluidBlock, FluidMaterial, PorousBody, PressureSolverSettings, Scene,
    Shape, TankShape, TimeStep,
};
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{
    require_dim, require_fraction, require_non_negative, require_positive, Study, StudyConfig,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

const RHO_F: Real = 1000.0;
/// Simulated seconds between rows of `trajectories.csv`.
const TRAJECTORY_INTERVAL: Real = 0.05;

/// One sphere of the study.
#[derive(Serialize, Deserialize, Debug, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct SphereSpec {
    /// `ρ_s⁰` of the solid material in kg/m³.
    solid_density: Real,
    /// Porosity φ in (0, 1).
    porosity: Real,
    /// Radius in metres.
    radius: Real,
}

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Space dimension (3: spheres; 2: discs, where the same Archimedes criterion holds).
    dim: usize,
    /// Particle radius in metres.
    particle_radius: Real,
    /// The spheres, placed side by side along x.
    spheres: Vec<SphereSpec>,
    /// Tank length (x) in metres.
    tank_length: Real,
    /// Tank width (y, 3D only) in metres.
    tank_width: Real,
    /// Water depth in metres.
    water_depth: Real,
    /// Gap between each sphere's lowest point and the water surface at release, metres.
    release_gap: Real,
    /// Drag viscosity μ_por of the spheres in Pa·s (sets how fast the pores fill).
    porous_viscosity: Real,
    /// Fluid viscosity in Pa·s.
    viscosity: Real,
    /// Simulated seconds.
    end_time: Real,
    /// The floaters' submerged fraction is averaged over this many final seconds.
    settle_window: Real,
    /// Pressure solver tolerance.
    pressure_tolerance: Real,
    /// Largest time step in seconds (CFL 0.4 below it).
    max_dt: Real,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            dim: 3,
            particle_radius: 0.0075,
            spheres: vec![
                SphereSpec {
                    solid_density: 888.9,
                    porosity: 0.55,
                    radius: 0.12,
                },
                SphereSpec {
                    solid_density: 1142.9,
                    porosity: 0.65,
                    radius: 0.12,
                },
                SphereSpec {
                    solid_density: 1553.6,
                    porosity: 0.55,
                    radius: 0.12,
                },
            ],
            tank_length: 1.4,
            tank_width: 0.4,
            water_depth: 0.45,
            release_gap: 0.02,
            porous_viscosity: 0.5,
            viscosity: 0.01,
            end_time: 12.0,
            settle_window: 2.0,
            pressure_tolerance: 5e-4,
            max_dt: 0.002,
        }
    }
}

impl StudyConfig for Config {
    /// Discs in 2D at r = 5 mm (24 spacings across a disc). The floater's submerged fraction converges at first
    /// order in `r / radius` (2D, radius 8 cm: 0.859 at r = 1 cm, 0.877 at 5 mm, against 0.889), so a 3D quick
    /// case small enough for CI (r = 15 mm, 5 spacings across a sphere) cannot show Archimedes to 0.04.
    fn quick() -> Self {
        Self {
            dim: 2,
            particle_radius: 0.005,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_dim(self.dim)?;
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("tank_length", self.tank_length),
            ("tank_width", self.tank_width),
            ("water_depth", self.water_depth),
            ("release_gap", self.release_gap),
            ("porous_viscosity", self.porous_viscosity),
            ("end_time", self.end_time),
            ("settle_window", self.settle_window),
            ("pressure_tolerance", self.pressure_tolerance),
            ("max_dt", self.max_dt),
        ])?;
        if self.spheres.is_empty() {
            return Err("config field `spheres` needs at least one sphere".into());
        }
        for (k, s) in self.spheres.iter().enumerate() {
            require_positive(&[
                (&format!("spheres[{k}].solid_density"), s.solid_density),
                (&format!("spheres[{k}].radius"), s.radius),
            ])?;
            require_fraction(&[(&format!("spheres[{k}].porosity"), s.porosity)])?;
            if 2.0 * s.radius >= self.water_depth
                || (self.dim == 3 && 2.0 * s.radius >= self.tank_width)
            {
                return Err(format!(
                    "config field `spheres[{k}].radius` must leave room: diameter below `water_depth` and `tank_width`"
                ));
            }
        }
        let width: Real = self.spheres.iter().map(|s| 2.0 * s.radius).sum();
        if width >= self.tank_length {
            return Err(
                "config field `tank_length` must exceed the spheres' diameters laid side by side"
                    .into(),
            );
        }
        require_non_negative(&[("viscosity", self.viscosity)])?;
        Ok(())
    }
}

/// Centres of the spheres at release.
fn centers(c: &Config) -> Vec<Vec<Real>> {
    let n = c.spheres.len() as Real;
    c.spheres
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let x = c.tank_length * (k as Real + 1.0) / (n + 1.0);
            let z = c.water_depth + c.release_gap + s.radius;
            if c.dim == 2 {
                vec![x, z]
            } else {
                vec![x, 0.5 * c.tank_width, z]
            }
        })
        .collect()
}

fn scene(c: &Config) -> Scene {
    let d = c.dim;
    let top = c.water_depth + 2.0 * c.spheres.iter().map(|s| s.radius).fold(0.0, Real::max) + 0.2;
    let corner = |x: Real, y: Real, z: Real| if d == 2 { vec![x, z] } else { vec![x, y, z] };
    Scene {
        time_step: TimeStep::Cfl {
            number: 0.4,
            min_dt: 1e-5,
            max_dt: c.max_dt,
        },
        fluid: FluidMaterial {
            rest_density: RHO_F,
            viscosity: c.viscosity,
        },
        pressure_solver: PressureSolverSettings {
            tolerance: c.pressure_tolerance,
            max_iterations: 200,
            ..Default::default()
        },
        fluid_blocks: vec![FluidBlock {
            min: corner(0.0, 0.0, 0.0),
            max: corner(c.tank_length, c.tank_width, c.water_depth),
            velocity: None,
            ..Default::default()
        }],
        boundaries: vec![Boundary::Tank(TankShape {
            min: corner(0.0, 0.0, 0.0),
            max: corner(c.tank_length, c.tank_width, top),
            open_top: true,
        })],
        porous_bodies: c
            .spheres
            .iter()
            .zip(centers(c))
            .map(|(s, center)| PorousBody {
                kind: BodyKind::Rigid,
                drag: c.porous_viscosity,

                ..PorousBody::new(
                    Shape::Sphere {
                        center,
                        radius: s.radius,
                    },
                    s.porosity,
                    s.solid_density,
                )
            })
            .collect(),
        ..Scene::new(d, c.particle_radius, c.end_time)
    }
}

/// Submerged fraction of a sphere (disc in 2D) of radius `r` whose lowest point is `depth` below the surface.
fn submerged_fraction(dim: usize, r: Real, depth: Real) -> Real {
    let d = depth.clamp(0.0, 2.0 * r);
    if dim == 3 {
        d * d * (3.0 * r - d) / (4.0 * r * r * r)
    } else {
        let theta = 2.0 * ((r - d) / r).clamp(-1.0, 1.0).acos();
        (theta - theta.sin()) / (2.0 * PI)
    }
}

/// Follows the spheres: landing times and, over the settle window, the water surface and submerged fractions.
struct SphereProbe {
    radius: Vec<Real>,
    spacing: Real,
    settle_from: Real,
    landed: Vec<Option<Real>>,
    fraction_sum: Vec<Real>,
    samples: usize,
    last_center: Vec<Vec<Real>>,
    last_surface: Real,
    /// Sum over the settle window of the measured surface and of the volume-conservation level.
    surface_sum: Real,
    level_sum: Real,
    /// Fluid volume at rest density `Σ m / ρ⁰`, and the tank's floor area (length in 2D).
    fluid_volume: Real,
    floor_area: Real,
    /// Skeleton fraction `1 − φ` of each sphere.
    skeleton: Vec<Real>,
    /// Rows of `trajectories.csv`: time, sphere, centre height, vertical velocity, submerged fraction, saturation,
    /// measured surface, volume-conservation level.
    trajectory: Vec<[Real; 8]>,
    next_row: Real,
}

impl SphereProbe {
    fn surface<const D: usize>(&self, sim: &Simulation<D>, centers: &[Vec<Real>]) -> Real {
        let w = 2.0 * self.spacing;
        let support = 2.0 * self.spacing;
        let mut tops: std::collections::BTreeMap<(i64, i64), Real> = Default::default();
        for x in &sim.fluid().position {
            let far = centers.iter().zip(&self.radius).all(|(c, &r)| {
                let h2: Real = (0..D - 1).map(|d| (x[d] - c[d]).powi(2)).sum();
                h2 > (r + support).powi(2)
            });
            if !far {
                continue;
            }
            let key = (
                (x[0] / w).floor() as i64,
                if D == 3 { (x[1] / w).floor() as i64 } else { 0 },
            );
            let top = tops.entry(key).or_insert(Real::NEG_INFINITY);
            *top = top.max(x[D - 1]);
        }
        if tops.is_empty() {
            return Real::NAN;
        }
        tops.values().sum::<Real>() / tops.len() as Real + 0.5 * self.spacing
    }

    /// The level `L` at which the tank holds the fluid's rest volume plus the spheres' skeleton volume below `L`
    /// (bisection; the pores below `L` are counted as fluid, the fluid volume includes the pore water).
    fn volume_level(&self, heights: &[Real], dim: usize) -> Real {
        let held = |l: Real| {
            let solid: Real = heights
                .iter()
                .zip(&self.radius)
                .zip(&self.skeleton)
                .map(|((&z, &r), &s)| {
                    let v = if dim == 3 {
                        4.0 / 3.0 * PI * r.powi(3)
                    } else {
                        PI * r * r
                    };
                    s * v * submerged_fraction(dim, r, l - (z - r))
                })
                .sum();
            self.floor_area * l - solid - self.fluid_volume
        };
        let (mut lo, mut hi) = (0.0, 2.0 * self.fluid_volume / self.floor_area + 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if held(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

impl<const D: usize> Observer<D> for SphereProbe {
    /// The sampled radius of each sphere, from its particles' volume (pores included).
    fn start(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        self.radius = sim
            .bodies()
            .iter()
            .map(|b| {
                if D == 3 {
                    (3.0 * b.volume / (4.0 * PI)).cbrt()
                } else {
                    (b.volume / PI).sqrt()
                }
            })
            .collect();
        self.skeleton = sim.bodies().iter().map(|b| 1.0 - b.porosity).collect();
        self.fluid_volume = sim.fluid().mass.iter().sum::<Real>() / RHO_F;
        Ok(())
    }

    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        let centers: Vec<Vec<Real>> = stats.bodies.iter().map(|b| b.center.clone()).collect();
        for (k, c) in centers.iter().enumerate() {
            if self.landed[k].is_none() && c[D - 1] - self.radius[k] <= 1.5 * self.spacing {
                self.landed[k] = Some(stats.time);
            }
        }
        let settling = stats.time >= self.settle_from;
        if settling || stats.time >= self.next_row {
            let surface = self.surface(sim, &centers);
            let heights: Vec<Real> = centers.iter().map(|c| c[D - 1]).collect();
            let level = self.volume_level(&heights, D);
            for (k, c) in centers.iter().enumerate() {
                let depth = surface - (c[D - 1] - self.radius[k]);
                let fraction = submerged_fraction(D, self.radius[k], depth);
                if settling {
                    self.fraction_sum[k] += fraction;
                }
                if stats.time >= self.next_row {
                    let b = &stats.bodies[k];
                    self.trajectory.push([
                        stats.time,
                        k as Real,
                        c[D - 1],
                        b.velocity[D - 1],
                        fraction,
                        b.saturation_mean,
                        surface,
                        level,
                    ]);
                }
            }
            if settling {
                self.samples += 1;
                self.last_surface = surface;
                self.surface_sum += surface;
                self.level_sum += level;
            }
            if stats.time >= self.next_row {
                self.next_row += TRAJECTORY_INTERVAL;
            }
        }
        self.last_center = centers;
        Ok(())
    }
}

fn run<const D: usize>(study: &mut Study, c: &Config) {
    let scene = scene(c);
    let spacing = 2.0 * c.particle_radius;
    let n = c.spheres.len();
    let mut probe = SphereProbe {
        radius: Vec::new(),
        spacing,
        settle_from: c.end_time - c.settle_window,
        landed: vec![None; n],
        fraction_sum: vec![0.0; n],
        samples: 0,
        last_center: Vec::new(),
        last_surface: Real::NAN,
        surface_sum: 0.0,
        level_sum: 0.0,
        fluid_volume: 0.0,
        floor_area: if D == 3 {
            c.tank_length * c.tank_width
        } else {
            c.tank_length
        },
        skeleton: Vec::new(),
        trajectory: Vec::new(),
        next_row: 0.0,
    };
    if study
        .simulate::<D>("spheres", &scene, &mut [&mut probe])
        .is_none()
    {
        return;
    }
    write_trajectories(study, &probe.trajectory);
    let mut floats_measured = Vec::new();
    let mut fractions = Vec::new();
    for (k, s) in c.spheres.iter().enumerate() {
        let case = format!("sphere_{k}");
        let expected = s.solid_density < RHO_F;
        let top = probe.last_center[k][D - 1] + probe.radius[k];
        let floats = top > probe.last_surface && probe.landed[k].is_none();
        study.check(
            &case,
            "floats iff solid_density < rho_f (1 = floats)",
            floats as u8 as Real,
            expected as u8 as Real,
            0.0,
            "bool",
            floats == expected,
        );
        let fraction = probe.fraction_sum[k] / probe.samples.max(1) as Real;
        if expected {
            study.check_close(
                &case,
                "submerged fraction at rest",
                fraction,
                s.solid_density / RHO_F,
                0.04,
                "1",
            );
        } else {
            study.check(
                &case,
                "sinker reaches the floor (landing time, s)",
                probe.landed[k].unwrap_or(Real::NAN),
                c.end_time,
                0.0,
                "s",
                probe.landed[k].is_some(),
            );
        }
        floats_measured.push(floats);
        fractions.push(fraction);
    }
    let samples = probe.samples.max(1) as Real;
    study.check_close(
        "surface",
        "far-field surface vs volume-conservation level (m)",
        probe.surface_sum / samples,
        probe.level_sum / samples,
        spacing,
        "m",
    );
    // Among sinkers, the larger net weight (1 − φ)(ρ_s − ρ_f) lands first.
    let sinkers: Vec<usize> = (0..n)
        .filter(|&k| c.spheres[k].solid_density >= RHO_F)
        .collect();
    if sinkers.len() >= 2 {
        let net = |k: usize| (1.0 - c.spheres[k].porosity) * (c.spheres[k].solid_density - RHO_F);
        let mut ordered = true;
        for &a in &sinkers {
            for &b in &sinkers {
                if net(a) > net(b) {
                    ordered &= match (probe.landed[a], probe.landed[b]) {
                        (Some(ta), Some(tb)) => ta < tb,
                        (Some(_), None) => true,
                        _ => false,
                    };
                }
            }
        }
        study.check(
            "sinkers",
            "larger net weight lands first (1 = in order)",
            ordered as u8 as Real,
            1.0,
            0.0,
            "bool",
            ordered,
        );
    }
    let col = |f: &dyn Fn(usize) -> Real| (0..n).map(f).collect::<Vec<Real>>();
    study.write_table(
        "spheres.csv",
        vec![
            Column::new("sphere".into(), (0..n as u32).collect::<Vec<_>>()),
            Column::new("solid_density".into(), col(&|k| c.spheres[k].solid_density)),
            Column::new("porosity".into(), col(&|k| c.spheres[k].porosity)),
            Column::new(
                "floats_expected".into(),
                (0..n)
                    .map(|k| c.spheres[k].solid_density < RHO_F)
                    .collect::<Vec<_>>(),
            ),
            Column::new("floats_measured".into(), floats_measured),
            Column::new("submerged_fraction".into(), fractions),
            Column::new(
                "expected_submerged_fraction".into(),
                col(&|k| (c.spheres[k].solid_density / RHO_F).min(1.0)),
            ),
            Column::new(
                "landing_time".into(),
                col(&|k| probe.landed[k].unwrap_or(Real::NAN)),
            ),
        ],
    );
}

fn write_trajectories(study: &Study, rows: &[[Real; 8]]) {
    let names = [
        "time",
        "sphere",
        "center_height",
        "vertical_velocity",
        "submerged_fraction",
        "saturation_mean",
        "surface",
        "volume_level",
    ];
    study.write_table(
        "trajectories.csv",
        names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                Column::new(
                    (*name).into(),
                    rows.iter().map(|r| r[j]).collect::<Vec<_>>(),
                )
            })
            .collect(),
    );
}

fn main() {
    let (mut study, config) = Study::start::<Config>("sphere_study");
    if config.dim == 2 {
        run::<2>(&mut study, &config);
    } else {
        run::<3>(&mut study, &config);
    }
    study.finish();
}
