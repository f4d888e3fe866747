//! `porosity_study` (the paper's Fig. 9): water seeping down into a dry porous block until it is saturated.
//!
//! A fixed porous block fills the floor of a tank from wall to wall, with water above it: `excess` times the
//! block's pore volume, so that the block ends saturated under a layer of free water. Gravity pulls the water
//! into the pores against the drag of Eq. 16. After `soak_time`, for each porosity φ of `porosities`:
//! - the water inside the block (counted at rest density) must be `φ` times the block's volume, within 0.03
//!   (MODEL.md "Porosity": a saturated body holds φ times its volume of water);
//! - the fluid inside the block (below its top layer of depth `2H`) must be at the rest density: the mean
//!   relative deviation of Eq. 4's density within the pressure solver's tolerance;
//! - over all porosities the absorbed fraction must be linear in φ (least-squares fit, R² ≥ 0.99).
//!
//! The drag viscosity is set per porosity from the Darcy prediction of MODEL.md, `μ_por = φ ρ g / (C_d u)` with
//! `C_d ≈ 39.5/H²` (2D) or `37.0/H²` (3D), so that the water drains through the pores at about `drainage_speed`
//! whatever φ and the resolution; the absorbed volume does not depend on it (only the time to get there does).
//! Writes `absorption.csv` with columns `porosity,absorbed_fraction,expected_fraction,saturation_mean`.

use polars::prelude::Column;
use porous_sph::fit::Line;
use porous_sph::math::Real;
use porous_sph::model::drag::darcy_coefficient;
use porous_sph::scene::{
    Boundary, BoxShape, FluidBlock, FluidMaterial, PorousBody, PressureSolverSettings, Scene,
    Shape, TankShape, TimeStep,
};
use porous_sph::solver::Simulation;
use porous_sph::study::{require_dim, require_positive, Study, StudyConfig};
use serde::{Deserialize, Serialize};

const STUDY: &str = "porosity_study";

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Space dimension (2 or 3).
    dim: usize,
    /// Particle radius in metres.
    particle_radius: Real,
    /// Porosities to soak, each in (0, 1).
    porosities: Vec<Real>,
    /// Block (and tank) width in metres; in 3D also its depth.
    block_width: Real,
    /// Block height in metres.
    block_height: Real,
    /// Water volume over the block's pore volume (> 1 leaves free water on top of the saturated block).
    excess: Real,
    /// Rest density of the solid material in kg/m³ (fixed block: it does not enter the result).
    solid_density: Real,
    /// Speed in m/s at which the water drains through the pores under gravity; sets μ_por (see the module docs).
    drainage_speed: Real,
    /// Simulated seconds of soaking before the block is measured.
    soak_time: Real,
    /// Fluid viscosity in Pa·s.
    viscosity: Real,
    /// Pressure solver tolerance (average relative density error).
    pressure_tolerance: Real,
    /// CFL number of the adaptive time step.
    cfl: Real,
    /// Largest time step in seconds.
    max_dt: Real,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            dim: 3,
            particle_radius: 0.005,
            porosities: vec![0.4, 0.6, 0.8],
            block_width: 0.3,
            block_height: 0.2,
            excess: 1.5,
            solid_density: 1500.0,
            drainage_speed: 0.1,
            soak_time: 6.0,
            viscosity: 0.01,
            pressure_tolerance: 5e-4,
            cfl: 0.4,
            max_dt: 2e-3,
        }
    }
}

impl StudyConfig for Config {
    fn quick() -> Self {
        Self {
            particle_radius: 0.01,
            soak_time: 5.0,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_dim(self.dim)?;
        require_positive(&[
            ("particle_radius", self.particle_radius),
            ("block_width", self.block_width),
            ("block_height", self.block_height),
            ("solid_density", self.solid_density),
            ("drainage_speed", self.drainage_speed),
            ("soak_time", self.soak_time),
            ("pressure_tolerance", self.pressure_tolerance),
            ("cfl", self.cfl),
            ("max_dt", self.max_dt),
        ])?;
        if !(self.viscosity.is_finite() && self.viscosity >= 0.0) {
            return Err(format!(
                "config field `viscosity` must be ≥ 0 (got {})",
                self.viscosity
            ));
        }
        if !(self.excess.is_finite() && self.excess >= 1.0) {
            return Err(format!(
                "config field `excess` must be ≥ 1 so that the block can saturate (got {})",
                self.excess
            ));
        }
        if self.porosities.is_empty() {
            return Err("config field `porosities` must list at least one porosity".into());
        }
        if let Some(p) = self
            .porosities
            .iter()
            .find(|p| !(p.is_finite() && **p > 0.0 && **p < 1.0))
        {
            return Err(format!(
                "config field `porosities` must hold values in (0, 1) (got {p})"
            ));
        }
        Ok(())
    }
}

fn scene(c: &Config, porosity: Real) -> Scene {
    let d = c.dim;
    let h = 4.0 * c.particle_radius;
    let rho0 = 1000.0;
    let g = 9.81;
    let water_height = c.excess * porosity * c.block_height;
    let mut block_max = vec![c.block_width; d];
    block_max[d - 1] = c.block_height;
    let mut fluid_min = vec![0.0; d];
    fluid_min[d - 1] = c.block_height;
    let mut fluid_max = vec![c.block_width; d];
    // Round the water layer to whole particle layers.
    let s = 2.0 * c.particle_radius;
    fluid_max[d - 1] = c.block_height + (water_height / s).round().max(1.0) * s;
    let mut tank_max = vec![c.block_width; d];
    tank_max[d - 1] = fluid_max[d - 1] + 0.5 * c.block_height;
    Scene {
        time_step: TimeStep::Cfl {
            number: c.cfl,
            min_dt: 1e-6,
            max_dt: c.max_dt,
        },
        fluid: FluidMaterial {
            rest_density: rho0,
            viscosity: c.viscosity,
        },
        pressure_solver: PressureSolverSettings {
            tolerance: c.pressure_tolerance,
            max_iterations: 500,
            ..Default::default()
        },
        fluid_blocks: vec![FluidBlock {
            min: fluid_min,
            max: fluid_max,
            velocity: None,
            ..Default::default()
        }],
        boundaries: vec![Boundary::Tank(TankShape {
            min: vec![0.0; d],
            max: tank_max,
            open_top: true,
        })],
        porous_bodies: vec![PorousBody {
            drag: porosity * rho0 * g / (darcy_coefficient(d, h) * c.drainage_speed),

            ..PorousBody::new(
                Shape::Box(BoxShape {
                    min: vec![0.0; d],
                    max: block_max,
                }),
                porosity,
                c.solid_density,
            )
        }],
        ..Scene::new(d, c.particle_radius, c.soak_time)
    }
}

/// One porosity's measured state.
struct Soaked {
    porosity: Real,
    absorbed_fraction: Real,
    saturation_mean: Real,
}

fn soak<const D: usize>(study: &mut Study, c: &Config, porosity: Real) -> Option<Soaked> {
    let case = format!("phi_{porosity}");
    let scene = scene(c, porosity);
    let sim: Simulation<D> = study.simulate::<D>(&case, &scene, &mut [])?;
    let body = &sim.bodies()[0];
    let block_volume: Real = {
        let (lo, hi) = body.shape.bounds(D);
        (0..D).map(|d| hi[d] - lo[d]).product()
    };
    let f = sim.fluid();
    let rho0 = sim.settings().rest_density;
    let absorbed: Real = (0..f.len())
        .filter(|&i| body.shape.contains(&f.position[i]))
        .map(|i| f.mass[i] / rho0)
        .sum();
    let absorbed_fraction = absorbed / block_volume;
    let s = sim.solid();
    let saturation_mean = s.saturation.iter().sum::<Real>() / s.len() as Real;
    study.check_close(
        &case,
        "absorbed water / block volume",
        absorbed_fraction,
        porosity,
        0.03,
        "1",
    );
    // Fluid density inside the block, below its top layer of depth 2H (there the pores meet the free water).
    let h = sim.kernel().support();
    let top = c.block_height - 2.0 * h;
    let inside: Vec<Real> = (0..f.len())
        .filter(|&i| body.shape.contains(&f.position[i]) && f.position[i][D - 1] < top)
        .map(|i| f.density[i] / rho0 - 1.0)
        .collect();
    let mean_deviation = if inside.is_empty() {
        Real::NAN
    } else {
        inside.iter().sum::<Real>() / inside.len() as Real
    };
    study.check_close(
        &case,
        "mean fluid density in the block / rho0 - 1 (Eq. 4)",
        mean_deviation,
        0.0,
        c.pressure_tolerance,
        "1",
    );
    study.check(
        &case,
        "mean saturation (Eq. 12), reported",
        saturation_mean,
        1.0,
        0.0,
        "1",
        true,
    );
    Some(Soaked {
        porosity,
        absorbed_fraction,
        saturation_mean,
    })
}

fn run_all<const D: usize>(study: &mut Study, c: &Config) {
    let results: Vec<Soaked> = c
        .porosities
        .clone()
        .into_iter()
        .filter_map(|p| soak::<D>(study, c, p))
        .collect();
    let col = |f: fn(&Soaked) -> Real| -> Vec<Real> { results.iter().map(f).collect() };
    study.write_table(
        "absorption.csv",
        vec![
            Column::new("porosity".into(), col(|s| s.porosity)),
            Column::new("absorbed_fraction".into(), col(|s| s.absorbed_fraction)),
            Column::new("expected_fraction".into(), col(|s| s.porosity)),
            Column::new("saturation_mean".into(), col(|s| s.saturation_mean)),
        ],
    );
    let expected: Vec<[Real; 2]> = results.iter().map(|s| [s.porosity, s.porosity]).collect();
    let measured: Vec<[Real; 2]> = results
        .iter()
        .map(|s| [s.porosity, s.absorbed_fraction])
        .collect();
    study.log_comparison("absorption", c.soak_time, &expected, &measured);
    if results.len() >= 3 {
        let Line {
            intercept,
            slope,
            r_squared: r2,
        } = Line::fit(&col(|s| s.porosity), &col(|s| s.absorbed_fraction));
        println!("{STUDY}: absorbed fraction ≈ {intercept:.4} + {slope:.4} φ");
        study.check(
            "all",
            "linear fit of absorbed fraction vs porosity, R^2",
            r2,
            1.0,
            0.01,
            "1",
            r2 >= 0.99,
        );
    }
}

fn main() {
    let (mut study, config) = Study::start::<Config>(STUDY);
    if config.dim == 2 {
        run_all::<2>(&mut study, &config);
    } else {
        run_all::<3>(&mut study, &config);
    }
    study.finish();
}
