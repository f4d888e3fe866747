//! `stability_study`: where the solver stays stable, over time step, porous viscosity,
//! porosity and adhesion, with implicit and explicit coupling, and under stress.
//!
//! **Grid.** Two 2D scenes, each run for every Δt of `time_steps` × μ_por of `drag_viscosities` × φ of `porosities`
//! × α₀ of `adhesions` × coupling (implicit, explicit):
//! - `jet`: a block of water at `jet_speed` (no gravity) hits a fixed porous slab (`seepage_study`'s wall case, the
//!   paper's Fig. 5): channel `[0, 6w] × [0, w]` closed, water `[0.5w, 2w]`, slab `[3w, 4w]`, `w = jet_height`;
//! - `block`: a dry fixed porous block between two shallow pools under gravity (`capillary_study`'s scene): water
//!   soaks in and climbs by adhesion.
//!
//! **Stress cases** (implicit, Δt = `stress_dt`, μ_por `stress_drag`, φ `stress_porosity`, α₀ `stress_adhesion`
//! unless the case changes it): `noise` (the block scene with every fluid velocity component perturbed uniformly
//! in ±`noise_speed`), `overlap` (the block scene with the pools' water also sampled inside the block: the fluid
//! starts overlapping the solid, its pores overfilled ≈ 1/φ times), `drop` (a rigid porous disc dropped from
//! `drop_height` above the water onto a saturated porous floor under a shallow layer of water; moving bodies meet
//! box-shaped fixed bodies by contact), `mu1000` (μ_por = 1000 Pa·s), `phi0.05` and `phi0.95`, the last three on both scenes; and `noise_divergence`,
//! `overlap_divergence`, `drop_divergence`: the first three with the divergence-free solve
//! (`divergence_tolerance`).
//!
//! **Rigid-body grid** (`rigid_dims` × box, sphere × φ of `rigid_porosities` × ρ_s of `rigid_densities` × dry,
//! saturated × alone, several; implicit, Δt = `reference_dt`, the scene's default time stepping; μ_por
//! `rigid_drag`; `rigid_time` seconds): rigid porous bodies of size `rigid_size` (box edge, sphere diameter)
//! dropped from two spacings above water `2.5 a` deep in an open tank `5 a` long (`2 a` wide in 3D). `several`
//! puts a floater (ρ_s 300 kg/m³) beside the body, touching it, and a sinker (ρ_s 2000 kg/m³) resting on both, so
//! that bodies meet: the sinker pushes down on the floater, and bodies come to rest against each other.
//!
//! **Verdict of a run.** Unstable if the solver stopped it (NaN, runaway speed: `SimError`), if a fluid particle
//! escaped (more than 2r outside the tank; above an open top by more than the tank's height), or if the kinetic
//! energy grew beyond what the scene can supply: `E_kin > 1.05 · (E_kin(0) + g L Σ m + e_cap M_f)`, with `L` the
//! tank height, `Σ m` all fluid and solid mass, and `e_cap = α₀ M₂/(d ρ V_f)` the adhesion's work per unit fluid mass
//! (MODEL.md's capillary rise `Z*` times g: the potential a wetting particle falls through). Drag, viscosity and
//! pressure only take energy out (the bound is MODEL.md's energy balance, with gravity's and adhesion's work at most
//! their full potential). Such a run is stopped at once and marked unstable in `runs.csv`.
//!
//! **Checks.** Every rigid-body cell is stable, per dimension; every implicit grid cell at Δt = `reference_dt`
//! (1 ms, the paper's step) is stable, per scene (the
//! grid spans the paper's parameter ranges: μ_por up to 100 Pa·s in Fig. 5, α₀ up to 2500 N/m in Fig. 11); every
//! stress case is stable; at Δt = `reference_dt`, no cell is stable with explicit coupling but not with implicit,
//! and at least one is stable with implicit coupling only (the paper's Fig. 5: the explicit coupling "blows up at
//! 100 Pa·s", the implicit one handles both); and an unstable case run alone (`--case`, a child process of this binary) ends
//! with exit code 3, a message naming the step, and its outputs flushed: `steps.csv` holds every step before the
//! failing one, and the recording exists.
//!
//! Writes `stability.csv` (`case,scene,dim,stress,coupling,dt,drag_viscosity,porosity,adhesion,solid_density,stable,reason,
//! max_density_error,final_kinetic_energy,max_kinetic_energy,energy_bound,steps,fluid_particles,solid_particles`;
//! `solid_density` is that of the scene's first porous body; `max_density_error` is the largest predicted compression
//! after the pressure solve over the run) and prints the
//! stability map (per scene and coupling, the stable cells of Δt × μ_por over φ × α₀). A sweep: `--list-cases`,
//! `--case K`, `--merge DIR...`.

use polars::prelude::{Column, DataFrame};
use porous_sph::kernel::CubicSpline;
use porous_sph::math::Real;
use porous_sph::model::capillary::kernel_second_moment;
use porous_sph::output::{f64_column, read_csv, text_column};
use porous_sph::run::Observer;
use porous_sph::scene::{
    lattice_volume, sample_fluid, sample_solids, BodyKind, Boundary, BoxShape, Coupling,
    FluidBlock, FluidMaterial, PorousBody, PressureSolverSettings, Scene, Shape, TankShape,
    TimeStep, VelocitySolverSettings,
};
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{
    require_fraction, require_non_negative, require_positive, Study, StudyConfig,
};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

const STUDY: &str = "stability_study";
const RHO_F: Real = 1000.0;
const G: Real = 9.81;
/// Allowed growth of the kinetic energy over the scene's energy bound.
const ENERGY_MARGIN: Real = 1.05;

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Particle radius of the jet scene in metres.
    jet_radius: Real,
    /// Particle radius of the block and drop scenes in metres.
    block_radius: Real,
    /// Time steps of the grid in seconds.
    time_steps: Vec<Real>,
    /// The time step at which every implicit cell must be stable (the paper's 1 ms).
    reference_dt: Real,
    /// Porous viscosities μ_por of the grid in Pa·s.
    drag_viscosities: Vec<Real>,
    /// Porosities of the grid.
    porosities: Vec<Real>,
    /// Adhesions α₀ of the grid in N/m.
    adhesions: Vec<Real>,
    /// Jet channel height `w` in metres.
    jet_height: Real,
    /// Jet speed in m/s.
    jet_speed: Real,
    /// Simulated seconds of a jet run.
    jet_time: Real,
    /// Simulated seconds of a block run.
    block_time: Real,
    /// Block width and height, pool width and depth in metres (the block scene).
    block_width: Real,
    block_height: Real,
    pool_width: Real,
    water_level: Real,
    /// Fluid viscosity in Pa·s.
    viscosity: Real,
    /// Stress cases: time step, μ_por, porosity and adhesion unless the case changes them.
    stress_dt: Real,
    stress_drag: Real,
    stress_porosity: Real,
    stress_adhesion: Real,
    /// `noise` case: amplitude of the velocity perturbation in m/s.
    noise_speed: Real,
    /// `drop` case: the disc's radius, solid density and fall height above the water (metres, kg/m³), and the
    /// simulated seconds.
    drop_radius: Real,
    drop_density: Real,
    drop_height: Real,
    drop_time: Real,
    /// Rigid-body grid: dimensions, particle radius per dimension (2D, 3D), the bodies' size (box edge, sphere
    /// diameter), porosities, solid densities, μ_por, and the simulated seconds of a run.
    rigid_dims: Vec<usize>,
    rigid_radius: [Real; 2],
    rigid_size: Real,
    rigid_porosities: Vec<Real>,
    rigid_densities: Vec<Real>,
    rigid_drag: Real,
    rigid_time: Real,
    /// Pressure solver tolerance (average relative density error).
    pressure_tolerance: Real,
    /// `*_divergence` stress cases: the divergence-free solve's tolerance (`pressure_solver.divergence_tolerance`).
    divergence_tolerance: Real,
    /// CG tolerance of the implicit velocity solve.
    cg_tolerance: Real,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            jet_radius: 0.005,
            block_radius: 0.0025,
            time_steps: vec![0.0005, 0.001, 0.002, 0.004],
            reference_dt: 0.001,
            drag_viscosities: vec![1.0, 10.0, 100.0, 1000.0],
            porosities: vec![0.2, 0.5, 0.8],
            adhesions: vec![0.0, 500.0, 2500.0],
            jet_height: 0.2,
            jet_speed: 2.0,
            jet_time: 0.3,
            block_time: 0.5,
            block_width: 0.1,
            block_height: 0.15,
            pool_width: 0.1,
            water_level: 0.04,
            viscosity: 0.01,
            stress_dt: 0.001,
            stress_drag: 10.0,
            stress_porosity: 0.5,
            stress_adhesion: 500.0,
            noise_speed: 1.0,
            drop_radius: 0.04,
            drop_density: 1500.0,
            drop_height: 0.3,
            drop_time: 1.0,
            rigid_dims: vec![2, 3],
            rigid_radius: [0.004, 0.01],
            rigid_size: 0.08,
            rigid_porosities: vec![0.1, 0.4, 0.9],
            rigid_densities: vec![300.0, 900.0, 1200.0, 2000.0],
            rigid_drag: 0.5,
            rigid_time: 1.5,
            pressure_tolerance: 1e-4,
            divergence_tolerance: 1e-5,
            cg_tolerance: 1e-4,
        }
    }
}

impl StudyConfig for Config {
    const SWEEP: bool = true;

    fn quick() -> Self {
        Self {
            time_steps: vec![0.001, 0.002],
            drag_viscosities: vec![10.0, 100.0],
            porosities: vec![0.3, 0.8],
            adhesions: vec![0.0, 1000.0],
            rigid_porosities: vec![0.1, 0.9],
            rigid_densities: vec![300.0, 2000.0],
            rigid_time: 1.0,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_positive(&[
            ("jet_radius", self.jet_radius),
            ("block_radius", self.block_radius),
            ("reference_dt", self.reference_dt),
            ("jet_height", self.jet_height),
            ("jet_speed", self.jet_speed),
            ("jet_time", self.jet_time),
            ("block_time", self.block_time),
            ("block_width", self.block_width),
            ("block_height", self.block_height),
            ("pool_width", self.pool_width),
            ("water_level", self.water_level),
            ("stress_dt", self.stress_dt),
            ("stress_drag", self.stress_drag),
            ("noise_speed", self.noise_speed),
            ("drop_radius", self.drop_radius),
            ("drop_density", self.drop_density),
            ("drop_height", self.drop_height),
            ("drop_time", self.drop_time),
            ("rigid_radius[0]", self.rigid_radius[0]),
            ("rigid_radius[1]", self.rigid_radius[1]),
            ("rigid_size", self.rigid_size),
            ("rigid_drag", self.rigid_drag),
            ("rigid_time", self.rigid_time),
            ("pressure_tolerance", self.pressure_tolerance),
            ("cg_tolerance", self.cg_tolerance),
        ])?;
        require_non_negative(&[
            ("viscosity", self.viscosity),
            ("stress_adhesion", self.stress_adhesion),
            ("divergence_tolerance", self.divergence_tolerance),
        ])?;
        require_fraction(&[("stress_porosity", self.stress_porosity)])?;
        for (name, list, lo, hi) in [
            ("time_steps", &self.time_steps, 0.0, 1.0),
            ("drag_viscosities", &self.drag_viscosities, 0.0, 1e6),
            ("porosities", &self.porosities, 0.0, 1.0),
            ("rigid_porosities", &self.rigid_porosities, 0.0, 1.0),
            ("rigid_densities", &self.rigid_densities, 0.0, 1e5),
        ] {
            if list.is_empty() || list.iter().any(|v| !(v.is_finite() && *v > lo && *v < hi)) {
                return Err(format!(
                    "config field `{name}` needs at least one value, each in ({lo}, {hi})"
                ));
            }
        }
        if self.adhesions.is_empty() || self.adhesions.iter().any(|a| !(a.is_finite() && *a >= 0.0))
        {
            return Err("config field `adhesions` needs at least one value >= 0".into());
        }
        if self.rigid_dims.iter().any(|d| !(2..=3).contains(d)) {
            return Err(format!(
                "config field `rigid_dims` must hold 2 or 3 (got {:?})",
                self.rigid_dims
            ));
        }
        for (d, r) in [2, 3].into_iter().zip(self.rigid_radius) {
            if self.rigid_size < 4.0 * r {
                return Err(format!(
                    "config field `rigid_size` must be at least 2 spacings (4 rigid_radius = {} m in {d}D; got {})",
                    4.0 * r,
                    self.rigid_size
                ));
            }
        }
        if self.water_level >= self.block_height {
            return Err("config field `water_level` must be below `block_height`".into());
        }
        if 2.0 * self.drop_radius >= self.pool_width * 2.0 + self.block_width {
            return Err("config field `drop_radius` must leave the disc inside the tank".into());
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Jet,
    Block,
    Drop,
    Rigid,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Jet => "jet",
            Kind::Block => "block",
            Kind::Drop => "drop",
            Kind::Rigid => "rigid",
        }
    }
}

/// One run: a scene and its parameters.
#[derive(Clone, Debug)]
struct Cell {
    kind: Kind,
    /// Empty for grid cells, else the stress case's name.
    stress: &'static str,
    coupling: Coupling,
    dt: Real,
    drag: Real,
    porosity: Real,
    adhesion: Real,
    noise: Real,
    overlap: bool,
    /// With the divergence-free solve.
    divergence: bool,
    /// The rigid-body grid's cell (`Kind::Rigid` only).
    rigid: Option<RigidCell>,
}

/// A cell of the rigid-body grid: rigid porous bodies of one shape, porosity (`Cell::porosity`) and solid density
/// dropped onto water, dry or saturated, alone or with two more bodies they touch.
#[derive(Clone, Copy, Debug)]
struct RigidCell {
    dim: usize,
    sphere: bool,
    density: Real,
    saturated: bool,
    /// With a floater (ρ_s 300) beside the body and a sinker (ρ_s 2000) resting on both, all touching.
    several: bool,
}

impl Cell {
    fn coupling_name(&self) -> &'static str {
        match self.coupling {
            Coupling::Implicit => "implicit",
            Coupling::Explicit => "explicit",
        }
    }

    fn dim(&self) -> usize {
        self.rigid.map_or(2, |r| r.dim)
    }

    fn name(&self) -> String {
        if let Some(b) = &self.rigid {
            format!(
                "rigid{}d_{}_phi{}_rho{}_{}_{}",
                b.dim,
                if b.sphere { "sphere" } else { "box" },
                self.porosity,
                b.density,
                if b.saturated { "wet" } else { "dry" },
                if b.several { "several" } else { "alone" }
            )
        } else if self.stress.is_empty() {
            format!(
                "{}_dt{}ms_mu{}_phi{}_a{}_{}",
                self.kind.name(),
                self.dt * 1e3,
                self.drag,
                self.porosity,
                self.adhesion,
                self.coupling_name()
            )
        } else {
            format!("stress_{}_{}", self.stress, self.kind.name())
        }
    }
}

fn cells(c: &Config) -> Vec<Cell> {
    let mut out = Vec::new();
    for kind in [Kind::Jet, Kind::Block] {
        for &dt in &c.time_steps {
            for &drag in &c.drag_viscosities {
                for &porosity in &c.porosities {
                    for &adhesion in &c.adhesions {
                        for coupling in [Coupling::Implicit, Coupling::Explicit] {
                            out.push(Cell {
                                kind,
                                stress: "",
                                coupling,
                                dt,
                                drag,
                                porosity,
                                adhesion,
                                noise: 0.0,
                                overlap: false,
                                divergence: false,
                                rigid: None,
                            });
                        }
                    }
                }
            }
        }
    }
    let stress = |kind, stress| Cell {
        kind,
        stress,
        coupling: Coupling::Implicit,
        dt: c.stress_dt,
        drag: c.stress_drag,
        porosity: c.stress_porosity,
        adhesion: c.stress_adhesion,
        noise: 0.0,
        overlap: false,
        divergence: false,
        rigid: None,
    };
    for divergence in [false, true] {
        let name = |plain, with| if divergence { with } else { plain };
        out.push(Cell {
            noise: c.noise_speed,
            divergence,
            ..stress(Kind::Block, name("noise", "noise_divergence"))
        });
        out.push(Cell {
            overlap: true,
            divergence,
            ..stress(Kind::Block, name("overlap", "overlap_divergence"))
        });
        out.push(Cell {
            divergence,
            ..stress(Kind::Drop, name("drop", "drop_divergence"))
        });
    }
    for kind in [Kind::Jet, Kind::Block] {
        out.push(Cell {
            drag: 1000.0,
            ..stress(kind, "mu1000")
        });
        for porosity in [0.05, 0.95] {
            out.push(Cell {
                porosity,
                ..stress(kind, if porosity < 0.5 { "phi0.05" } else { "phi0.95" })
            });
        }
    }
    for &dim in &c.rigid_dims {
        for sphere in [false, true] {
            for &porosity in &c.rigid_porosities {
                for &density in &c.rigid_densities {
                    for saturated in [false, true] {
                        for several in [false, true] {
                            out.push(Cell {
                                kind: Kind::Rigid,
                                stress: "",
                                dt: c.reference_dt,
                                drag: c.rigid_drag,
                                porosity,
                                adhesion: 0.0,
                                rigid: Some(RigidCell {
                                    dim,
                                    sphere,
                                    density,
                                    saturated,
                                    several,
                                }),
                                ..stress(Kind::Rigid, "")
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

fn point(x: Real, y: Real) -> Vec<Real> {
    vec![x, y]
}

fn base_scene(c: &Config, cell: &Cell, radius: Real, end_time: Real) -> Scene {
    Scene {
        time_step: TimeStep::Fixed(cell.dt),
        fluid: FluidMaterial {
            rest_density: RHO_F,
            viscosity: c.viscosity,
        },
        pressure_solver: PressureSolverSettings {
            tolerance: c.pressure_tolerance,
            max_iterations: 200,
            divergence_tolerance: cell.divergence.then_some(c.divergence_tolerance),
            ..Default::default()
        },
        velocity_solver: VelocitySolverSettings {
            tolerance: c.cg_tolerance,
            ..Default::default()
        },
        coupling: cell.coupling,
        ..Scene::new(cell.dim(), radius, end_time)
    }
}

fn porous(cell: &Cell, min: Vec<Real>, max: Vec<Real>) -> PorousBody {
    PorousBody {
        drag: cell.drag,
        adhesion: cell.adhesion,
        ..PorousBody::new(Shape::Box(BoxShape { min, max }), cell.porosity, 1500.0)
    }
}

/// The cell's scene and its tank.
fn scene(c: &Config, cell: &Cell) -> (Scene, TankShape) {
    match cell.kind {
        Kind::Jet => {
            let w = c.jet_height;
            let mut s = base_scene(c, cell, c.jet_radius, c.jet_time);
            s.gravity = Some(vec![0.0, 0.0]);
            let tank = TankShape {
                min: point(0.0, 0.0),
                max: point(6.0 * w, w),
                open_top: false,
            };
            s.fluid_blocks = vec![FluidBlock {
                min: point(0.5 * w, 0.0),
                max: point(2.0 * w, w),
                velocity: Some(point(c.jet_speed, 0.0)),
                velocity_noise: (cell.noise > 0.0).then_some(cell.noise),
                overlap_bodies: cell.overlap,
            }];
            s.porous_bodies = vec![porous(cell, point(3.0 * w, 0.0), point(4.0 * w, w))];
            s.boundaries = vec![Boundary::Tank(tank.clone())];
            (s, tank)
        }
        Kind::Block => {
            let (b0, b1) = (c.pool_width, c.pool_width + c.block_width);
            let length = b1 + c.pool_width;
            let mut s = base_scene(c, cell, c.block_radius, c.block_time);
            let tank = TankShape {
                min: point(0.0, 0.0),
                max: point(length, c.block_height + 0.05),
                open_top: true,
            };
            // With `overlap` one block spans the tank, so its water inside the porous block is kept.
            let blocks = if cell.overlap {
                vec![(0.0, length)]
            } else {
                vec![(0.0, b0), (b1, length)]
            };
            s.fluid_blocks = blocks
                .into_iter()
                .map(|(x0, x1)| FluidBlock {
                    min: point(x0, 0.0),
                    max: point(x1, c.water_level),
                    velocity: None,
                    velocity_noise: (cell.noise > 0.0).then_some(cell.noise),
                    overlap_bodies: cell.overlap,
                })
                .collect();
            s.porous_bodies = vec![porous(cell, point(b0, 0.0), point(b1, c.block_height))];
            s.boundaries = vec![Boundary::Tank(tank.clone())];
            (s, tank)
        }
        Kind::Drop => {
            // The block scene's tank, a saturated porous floor `floor` high under `water_level` of water, and a
            // rigid porous disc whose bottom is `drop_height` above the water.
            let length = 2.0 * c.pool_width + c.block_width;
            let floor = 0.5 * c.block_height;
            let water = floor + c.water_level;
            let centre = water + c.drop_height + c.drop_radius;
            let mut s = base_scene(c, cell, c.block_radius, c.drop_time);
            let tank = TankShape {
                min: point(0.0, 0.0),
                max: point(length, centre + c.drop_radius + 0.05),
                open_top: true,
            };
            s.fluid_blocks = vec![FluidBlock {
                min: point(0.0, 0.0),
                max: point(length, water),
                ..Default::default()
            }];
            let mut floor_body = porous(cell, point(0.0, 0.0), point(length, floor));
            floor_body.saturated = true;
            let disc = PorousBody {
                drag: cell.drag,
                adhesion: cell.adhesion,
                kind: BodyKind::Rigid,
                ..PorousBody::new(
                    Shape::Sphere {
                        center: point(0.5 * length, centre),
                        radius: c.drop_radius,
                    },
                    cell.porosity,
                    c.drop_density,
                )
            };
            s.porous_bodies = vec![floor_body, disc];
            s.boundaries = vec![Boundary::Tank(tank.clone())];
            (s, tank)
        }
        Kind::Rigid => rigid_scene(c, cell),
    }
}

/// The rigid-body grid's scene: an open tank `5 a` long (and `2 a` wide in 3D) with water `2.5 a` deep, `a` the
/// bodies' size; the body's bottom `2` spacings above the water, in the middle. With `several`, the body sits
/// beside a floater of the same size and porosity (ρ_s 300 kg/m³), both touching, and a sinker (ρ_s 2000 kg/m³)
/// rests on the two.
fn rigid_scene(c: &Config, cell: &Cell) -> (Scene, TankShape) {
    let b = cell.rigid.expect("a rigid cell");
    let (dim, r, a) = (b.dim, c.rigid_radius[b.dim - 2], c.rigid_size);
    let (length, width, depth) = (5.0 * a, 2.0 * a, 2.5 * a);
    let bottom = depth + 4.0 * r;
    // A point at x along the tank, height z, in the middle of the width.
    let at = |x: Real, z: Real| {
        if dim == 2 {
            vec![x, z]
        } else {
            vec![x, 0.5 * width, z]
        }
    };
    let body = |x: Real, z: Real, density: Real| {
        let shape = if b.sphere {
            Shape::Sphere {
                center: at(x, z + 0.5 * a),
                radius: 0.5 * a,
            }
        } else {
            let centre = at(x, z + 0.5 * a);
            Shape::Box(BoxShape {
                min: centre.iter().map(|c| c - 0.5 * a).collect(),
                max: centre.iter().map(|c| c + 0.5 * a).collect(),
            })
        };
        PorousBody {
            drag: cell.drag,
            kind: BodyKind::Rigid,
            saturated: b.saturated,
            ..PorousBody::new(shape, cell.porosity, density)
        }
    };
    let mid = 0.5 * length;
    let (bodies, top) = if b.several {
        (
            vec![
                body(mid - 0.5 * a, bottom, b.density),
                body(mid + 0.5 * a, bottom, 300.0),
                body(mid, bottom + a, 2000.0),
            ],
            bottom + 2.0 * a,
        )
    } else {
        (vec![body(mid, bottom, b.density)], bottom + a)
    };
    let mut s = base_scene(c, cell, r, c.rigid_time);
    let tank = TankShape {
        min: vec![0.0; dim],
        max: if dim == 2 {
            vec![length, top + a]
        } else {
            vec![length, width, top + a]
        },
        open_top: true,
    };
    let mut water = tank.max.clone();
    water[dim - 1] = depth;
    s.fluid_blocks = vec![FluidBlock {
        min: tank.min.clone(),
        max: water,
        ..Default::default()
    }];
    s.porous_bodies = bodies;
    s.boundaries = vec![Boundary::Tank(tank.clone())];
    (s, tank)
}

/// `E_kin(0) + g L Σ m + e_cap M_f` of the module docs: the most kinetic energy the scene can supply.
fn energy_bound<const D: usize>(scene: &Scene, tank: &TankShape) -> Real {
    let r = scene.particle_radius;
    let kernel = CubicSpline::<D>::for_particle_radius(r);
    let v_f = lattice_volume(&kernel, r);
    let fluid = sample_fluid::<D>(scene);
    let m_f = RHO_F * v_f;
    let kinetic: Real = fluid
        .velocity
        .iter()
        .map(|v| 0.5 * m_f * v.norm_squared())
        .sum();
    let fluid_mass = m_f * fluid.position.len() as Real;
    let solids = sample_solids::<D>(scene);
    let solid_mass: Real = solids
        .body
        .iter()
        .map(|&b| {
            let body = &scene.porous_bodies[b as usize];
            (1.0 - body.porosity) * body.solid_density * v_f
        })
        .sum();
    let g = scene
        .gravity
        .as_ref()
        .map_or(G, |g| g.iter().map(|x| x * x).sum::<Real>().sqrt());
    let height = tank.max[D - 1] - tank.min[D - 1];
    let alpha = scene
        .porous_bodies
        .iter()
        .map(|b| b.adhesion)
        .fold(0.0, Real::max);
    let e_cap = alpha * kernel_second_moment(D, kernel.support()) / (RHO_F * v_f);
    kinetic + g * height * (fluid_mass + solid_mass) + e_cap * fluid_mass
}

/// Watches a run: largest kinetic energy and density error, escapes and energy growth (which stop the run).
struct Probe<'a> {
    tank: TankShape,
    radius: Real,
    bound: Real,
    max_kinetic: Real,
    final_kinetic: Real,
    max_density_error: Real,
    reason: Option<String>,
    stop: &'a AtomicBool,
}

impl<const D: usize> Observer<D> for Probe<'_> {
    fn observe(&mut self, sim: &Simulation<D>, s: &StepStats) -> anyhow::Result<()> {
        self.max_kinetic = self.max_kinetic.max(s.kinetic_energy);
        self.final_kinetic = s.kinetic_energy;
        self.max_density_error = self.max_density_error.max(s.pressure.density_error_max);
        if self.reason.is_some() {
            return Ok(());
        }
        let (lo, hi) = (&self.tank.min, &self.tank.max);
        let margin = 2.0 * self.radius;
        let up = D - 1;
        let top = if self.tank.open_top {
            hi[up] + (hi[up] - lo[up])
        } else {
            hi[up] + margin
        };
        let escaped = sim.fluid().position.iter().position(|x| {
            (0..D)
                .any(|d| x[d] < lo[d] - margin || x[d] > if d == up { top } else { hi[d] + margin })
        });
        if let Some(k) = escaped {
            let x = sim.fluid().position[k];
            self.reason = Some(format!(
                "fluid particle escaped the tank at step {}, t = {:.4} s, at {:.3?}",
                s.step,
                s.time,
                x.as_slice()
            ));
        } else if s.kinetic_energy > ENERGY_MARGIN * self.bound {
            self.reason = Some(format!(
                "kinetic energy {:.4e} J exceeds {ENERGY_MARGIN} x the energy the scene can supply ({:.4e} J) \
                 at step {}, t = {:.4} s",
                s.kinetic_energy, self.bound, s.step, s.time
            ));
        }
        if self.reason.is_some() {
            self.stop.store(true, Ordering::Relaxed);
        }
        Ok(())
    }
}

fn run_cell(study: &mut Study, c: &Config, cell: &Cell) -> DataFrame {
    if cell.dim() == 3 {
        run_cell_in::<3>(study, c, cell)
    } else {
        run_cell_in::<2>(study, c, cell)
    }
}

fn run_cell_in<const D: usize>(study: &mut Study, c: &Config, cell: &Cell) -> DataFrame {
    let name = cell.name();
    let (scene, tank) = scene(c, cell);
    let bound = energy_bound::<D>(&scene, &tank);
    let stop = AtomicBool::new(false);
    let mut probe = Probe {
        tank,
        radius: scene.particle_radius,
        bound,
        max_kinetic: 0.0,
        final_kinetic: 0.0,
        max_density_error: 0.0,
        reason: None,
        stop: &stop,
    };
    let result = study.try_simulate_until::<D>(&name, &scene, &mut [&mut probe], Some(&stop));
    let (stable, reason, steps, fluid, solid) = match result {
        Ok(sim) => {
            let n = (sim.step_count(), sim.fluid().len(), sim.solid().len());
            match probe.reason.clone() {
                Some(r) => {
                    study.mark_last_run_unstable();
                    (false, r, n.0, n.1, n.2)
                }
                None => (true, String::new(), n.0, n.1, n.2),
            }
        }
        Err(message) => {
            let last = study.runs().last();
            let n = last.map_or((0, 0, 0), |r| (r.steps as u64, r.fluid, r.solid));
            (false, message, n.0, n.1, n.2)
        }
    };
    println!(
        "{STUDY}: case {name}: {} (max density error {:.2e}, max kinetic energy {:.3e} of bound {:.3e})",
        if stable { "stable".to_string() } else { format!("UNSTABLE: {reason}") },
        probe.max_density_error,
        probe.max_kinetic,
        bound
    );
    let v = |x: Real| [x];
    DataFrame::new_infer_height(vec![
        Column::new("case".into(), [name.as_str()]),
        Column::new("scene".into(), [cell.kind.name()]),
        Column::new("dim".into(), v(D as Real)),
        Column::new("stress".into(), [cell.stress]),
        Column::new("coupling".into(), [cell.coupling_name()]),
        Column::new("dt".into(), v(cell.dt)),
        Column::new("drag_viscosity".into(), v(cell.drag)),
        Column::new("porosity".into(), v(cell.porosity)),
        Column::new("adhesion".into(), v(cell.adhesion)),
        Column::new(
            "solid_density".into(),
            v(scene
                .porous_bodies
                .first()
                .map_or(Real::NAN, |b| b.solid_density)),
        ),
        Column::new("stable".into(), v(stable as u8 as Real)),
        Column::new("reason".into(), [reason.as_str()]),
        Column::new("max_density_error".into(), v(probe.max_density_error)),
        Column::new("final_kinetic_energy".into(), v(probe.final_kinetic)),
        Column::new("max_kinetic_energy".into(), v(probe.max_kinetic)),
        Column::new("energy_bound".into(), v(bound)),
        Column::new("steps".into(), v(steps as Real)),
        Column::new("fluid_particles".into(), v(fluid as Real)),
        Column::new("solid_particles".into(), v(solid as Real)),
    ])
    .expect("columns of one row")
}

/// One row of `stability.csv`, as read back (also from `--merge`).
struct Row {
    case: String,
    scene: String,
    dim: usize,
    stress: String,
    coupling: String,
    dt: Real,
    drag: Real,
    porosity: Real,
    adhesion: Real,
    stable: bool,
    reason: String,
}

impl Row {
    /// One number for the (φ, α₀) pair of a grid cell (φ < 1, so `α₀ + φ` identifies it).
    fn porosity_adhesion_key(&self) -> Real {
        self.adhesion + self.porosity
    }
}

fn rows(df: &DataFrame) -> anyhow::Result<Vec<Row>> {
    let [case, scene, stress, coupling, reason] =
        ["case", "scene", "stress", "coupling", "reason"].map(|n| text_column(df, n));
    let (case, scene, stress, coupling, reason) = (case?, scene?, stress?, coupling?, reason?);
    let [dt, drag, porosity, adhesion, stable, dim] = [
        "dt",
        "drag_viscosity",
        "porosity",
        "adhesion",
        "stable",
        "dim",
    ]
    .map(|n| f64_column(df, n));
    let (dt, drag, porosity, adhesion, stable, dim) =
        (dt?, drag?, porosity?, adhesion?, stable?, dim?);
    Ok((0..df.height())
        .map(|k| Row {
            case: case[k].clone(),
            scene: scene[k].clone(),
            dim: dim[k] as usize,
            stress: stress[k].clone(),
            coupling: coupling[k].clone(),
            dt: dt[k],
            drag: drag[k],
            porosity: porosity[k],
            adhesion: adhesion[k],
            stable: stable[k] > 0.5,
            reason: reason[k].clone(),
        })
        .collect())
}

fn same(a: Real, b: Real) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Prints, per scene and coupling, a table of Δt (rows) × μ_por (columns) with the stable share of the φ × α₀
/// cells, and returns it as text for the README.
fn print_map(c: &Config, rows: &[Row]) {
    for scene in ["jet", "block"] {
        for coupling in ["implicit", "explicit"] {
            println!("{STUDY}: stability map, {scene}, {coupling} (stable cells of phi x alpha0):");
            let mut header = format!("{:>10}", "dt \\ mu");
            for mu in &c.drag_viscosities {
                header += &format!(" {:>9}", format!("{mu} Pa s"));
            }
            println!("{header}");
            for &dt in &c.time_steps {
                let mut line = format!("{:>10}", format!("{} ms", dt * 1e3));
                for &mu in &c.drag_viscosities {
                    let cell: Vec<&Row> = rows
                        .iter()
                        .filter(|r| {
                            r.stress.is_empty()
                                && r.scene == scene
                                && r.coupling == coupling
                                && same(r.dt, dt)
                                && same(r.drag, mu)
                        })
                        .collect();
                    let stable = cell.iter().filter(|r| r.stable).count();
                    line += &format!(" {:>9}", format!("{stable}/{}", cell.len()));
                }
                println!("{line}");
            }
        }
    }
}

fn analyse(study: &mut Study, c: &Config, df: &DataFrame) -> anyhow::Result<()> {
    let rows = rows(df)?;
    print_map(c, &rows);
    for scene in ["jet", "block"] {
        let implicit: Vec<&Row> = rows
            .iter()
            .filter(|r| {
                r.stress.is_empty()
                    && r.scene == scene
                    && r.coupling == "implicit"
                    && same(r.dt, c.reference_dt)
            })
            .collect();
        let stable = implicit.iter().filter(|r| r.stable).count();
        for r in implicit.iter().filter(|r| !r.stable) {
            println!("{STUDY}: implicit cell {} unstable: {}", r.case, r.reason);
        }
        study.check(
            scene,
            &format!(
                "implicit cells stable at dt = {} ms (share)",
                c.reference_dt * 1e3
            ),
            stable as Real / implicit.len().max(1) as Real,
            1.0,
            0.0,
            "1",
            !implicit.is_empty() && stable == implicit.len(),
        );
    }
    // The paper's claim (Fig. 5): at its time step the implicit coupling handles every case the explicit one does,
    // and cases the explicit one does not.
    for scene in ["jet", "block"] {
        let at_reference = |coupling: &str| -> Vec<(Real, Real, bool)> {
            rows.iter()
                .filter(|r| {
                    r.stress.is_empty()
                        && r.scene == scene
                        && r.coupling == coupling
                        && same(r.dt, c.reference_dt)
                })
                .map(|r| (r.drag, r.porosity_adhesion_key(), r.stable))
                .collect()
        };
        let (implicit, explicit) = (at_reference("implicit"), at_reference("explicit"));
        let mut only_explicit = 0;
        let mut only_implicit = 0;
        for &(drag, key, stable) in &explicit {
            if let Some(&(_, _, imp)) = implicit
                .iter()
                .find(|(d, k, _)| same(*d, drag) && same(*k, key))
            {
                only_explicit += (stable && !imp) as usize;
                only_implicit += (imp && !stable) as usize;
            }
        }
        let ms = c.reference_dt * 1e3;
        study.check(
            scene,
            &format!("cells stable with explicit but not implicit coupling at dt = {ms} ms"),
            only_explicit as Real,
            0.0,
            0.0,
            "cells",
            only_explicit == 0,
        );
        study.check(
            scene,
            &format!(
                "cells stable with implicit but not explicit coupling at dt = {ms} ms (at least 1; Fig. 5)"
            ),
            only_implicit as Real,
            1.0,
            0.0,
            "cells",
            only_implicit >= 1,
        );
    }
    // The rigid-body grid: every cell stable at the default time stepping, per dimension.
    let mut dims: Vec<usize> = rows
        .iter()
        .filter(|r| r.scene == "rigid")
        .map(|r| r.dim)
        .collect();
    dims.sort_unstable();
    dims.dedup();
    for dim in dims {
        let cells: Vec<&Row> = rows
            .iter()
            .filter(|r| r.scene == "rigid" && r.dim == dim)
            .collect();
        let stable = cells.iter().filter(|r| r.stable).count();
        println!(
            "{STUDY}: rigid-body grid, {dim}D: {stable} of {} cells stable (shapes x porosity x solid density x \
             dry/saturated x alone/several)",
            cells.len()
        );
        for r in cells.iter().filter(|r| !r.stable) {
            println!("{STUDY}: rigid cell {} unstable: {}", r.case, r.reason);
        }
        study.check(
            &format!("rigid{dim}d"),
            &format!(
                "rigid-body cells stable at dt = {} ms (share)",
                c.reference_dt * 1e3
            ),
            stable as Real / cells.len() as Real,
            1.0,
            0.0,
            "1",
            stable == cells.len(),
        );
    }
    for r in rows.iter().filter(|r| !r.stress.is_empty()) {
        if !r.stable {
            println!("{STUDY}: stress case {} unstable: {}", r.case, r.reason);
        }
        study.check(
            &r.case,
            "stress case stable",
            r.stable as u8 as Real,
            1.0,
            0.0,
            "bool",
            r.stable,
        );
    }
    Ok(())
}

/// Runs the first unstable case again alone (`--case`, this binary as a child) and checks how it ends: exit code
/// 3, a message naming the step, `steps.csv` holding every step before the failing one, the recording on disk.
fn check_unstable_exit(study: &mut Study, rows: &[Row]) -> anyhow::Result<()> {
    let Some(row) = rows
        .iter()
        .find(|r| !r.stable && r.reason.contains("unstable at step"))
    else {
        println!("{STUDY}: no case went unstable in the solver; the exit-code check is skipped");
        return Ok(());
    };
    let dir = study.out_dir.join("unstable_case");
    let mut cmd = std::process::Command::new(std::env::current_exe()?);
    cmd.arg("--case").arg(&row.case).arg("--out").arg(&dir);
    if study.quick() {
        cmd.arg("--quick");
    }
    if let Some(config) = &study.args.config {
        cmd.arg("--config").arg(config);
    }
    let output = cmd.output()?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    std::fs::write(dir.join("output.txt"), &text)?;
    let code = output.status.code().unwrap_or(-1);
    let failing_step = text
        .split("unstable at step ")
        .nth(1)
        .and_then(|t| t.split(|ch: char| !ch.is_ascii_digit()).next())
        .and_then(|n| n.parse::<u64>().ok());
    let steps = read_csv(&dir.join("steps.csv"))?;
    let last_step = f64_column(&steps, "step")?.last().copied().unwrap_or(0.0) as u64;
    let rrd = std::fs::metadata(dir.join(format!("{STUDY}.rrd"))).map_or(0, |m| m.len());
    let case = format!("unstable_exit:{}", row.case);
    study.check(
        &case,
        "exit code of the unstable case run alone",
        code as Real,
        3.0,
        0.0,
        "1",
        code == 3,
    );
    let step = failing_step.unwrap_or(0);
    study.check(
        &case,
        "last step in steps.csv (expected: the failing step - 1)",
        last_step as Real,
        step.saturating_sub(1) as Real,
        0.0,
        "1",
        failing_step.is_some() && last_step + 1 == step,
    );
    study.check(
        &case,
        "recording flushed (bytes)",
        rrd as Real,
        1.0,
        0.0,
        "B",
        rrd > 0,
    );
    Ok(())
}

fn main() {
    let (mut study, config) = Study::start::<Config>(STUDY);
    let cells = cells(&config);
    let names: Vec<String> = cells.iter().map(Cell::name).collect();
    let mut df = study.sweep(&names, |study, k| run_cell(study, &config, &cells[k]));
    if let Err(e) = porous_sph::output::write_csv(&mut df, &study.out_dir.join("stability.csv")) {
        eprintln!("{STUDY}: writing stability.csv failed: {e:#}");
    }
    let merged = !study.args.merge.is_empty();
    let result = analyse(&mut study, &config, &df).and_then(|()| {
        if merged {
            Ok(())
        } else {
            check_unstable_exit(&mut study, &rows(&df)?)
        }
    });
    study.check_analysis("stability table", result);
    study.finish();
}
