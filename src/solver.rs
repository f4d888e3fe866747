//! The time step of MODEL.md Sec. 3.5: fluid, porous solids (fixed or rigid) and static walls.
//!
//! 1. neighbour search (fluid–fluid, fluid–wall, fluid–solid, and wall–fluid and solid–fluid as their transposes)
//!    and kernel caches; the solid grid is rebuilt only when a rigid body moves;
//! 2. densities: Eq. 1 (fluid phase), Eq. 4 (fluid in and around pores), saturation Eq. 12;
//! 3. gravity;
//! 4. the implicit velocity system (Eq. 23) with the terms the scene needs: viscosity (Eq. 18), drag (Eq. 16),
//!    capillary adhesion (Eq. 11–15); with coupling terms it starts from the last pressure force (see
//!    [`Simulation::solve_velocities`]);
//! 5. the IISPH pressure solve (Eq. 5–7) on the predicted velocities, walls as pressure unknowns and saturated
//!    skeleton samples with a pore pressure, and the pressure accelerations; the skeleton's reaction (Eq. 17);
//! 6. symplectic Euler for the fluid, then the rigid bodies under gravity and the fluid's forces
//!    ([`crate::bodies`]).
//!
//! A term the scene does not need is not evaluated (no solids: no porous list or term; zero viscosity, drag and
//! adhesion: no velocity solve), and the per-step [`StepStats`] report the time of each part (`porous_ms` for the
//! porous parts), so the saving is visible. The solver knows nothing of outputs: observers read [`Simulation`]'s
//! state through its accessors and the returned statistics.

use crate::bodies::{
    self, resolve_body_contacts, ContactShape, ContactWall, ElasticBodies, RigidBody,
};
use crate::kernel::CubicSpline;
use crate::kinematic::MovingWall;
use crate::math::{
    max_along, max_deterministic, ms_since, sum_deterministic, vector_from_slice, Matrix, Real,
    Vector,
};
use crate::model::elasticity::{Lame, SaturationResponse, DEFAULT_HOURGLASS_CONTROL};
use crate::model::skeleton_pressure::SkeletonStats;
use crate::model::{
    capillary, coupling, density, drag, elasticity, implicit, pressure, solid_friction, viscosity,
};
use crate::neighbors::{Grid, NeighborList, VerletLists};
use crate::particles::{BoundaryParticles, FluidParticles, SolidParticles};
use crate::scene::{
    self, BodyKind, Boundary, BoxShape, Coupling, Lattice, PressureSolverSettings, Scene,
    SceneError, Settle, Shape, TimeStep, VelocitySolverSettings,
};
use crate::sources::Sources;
use std::time::Instant;

/// Runs `f` on a worker thread of the current rayon pool. Each parallel loop started from outside a pool (the main
/// thread of a program) hands its work to the pool and puts the caller to sleep until the loop is done: a context
/// switch per loop, and a step has about a hundred loops (17 % of a ten-iteration pressure solve on one thread,
/// `benches/step.rs`). From a worker (nested calls, `ThreadPool::install`) `f` runs in place.
fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

/// Saturation (Eq. 12) from which a skeleton sample carries a pore pressure of its own (see `model::pressure`).
/// Below it the pores still take up fluid freely.
pub const SATURATED: Real = 0.99;

/// Steps between re-sorting the fluid particles by grid cell for memory locality.
pub const RESORT_INTERVAL: u64 = 16;

/// Statistics of one time step.
#[derive(Clone, Debug, Default)]
pub struct StepStats {
    /// Step number, starting at 1.
    pub step: u64,
    /// Simulated time at the end of the step.
    pub time: Real,
    /// Time step used.
    pub dt: Real,
    /// Pressure solve.
    pub pressure: pressure::PressureStats,
    /// Divergence-free solve (`None` unless the scene sets `pressure_solver.divergence_tolerance`).
    pub divergence: Option<pressure::PressureStats>,
    /// Implicit velocity solve (`None` when the scene has no implicit term).
    pub velocity: Option<implicit::CgStats>,
    /// `Σ ½ m v²` of the fluid and the rigid bodies after the step.
    pub kinetic_energy: Real,
    /// Largest particle speed (fluid and solid) after the step.
    pub max_speed: Real,
    /// Fluid volume (at rest density) inside porous bodies, m³ (m² in 2D); 0 without solids.
    pub absorbed_volume: Real,
    /// Mean saturation (Eq. 12) over all solid particles; 0 without solids.
    pub saturation_mean: Real,
    /// Number of fluid particles after the step (changes only with inflows and drains).
    pub fluid_particles: usize,
    /// Fluid volume at rest density added by inflows since the start, m³ (m² in 2D).
    pub inflow_volume: Real,
    /// Fluid volume at rest density removed by drains since the start, m³ (m² in 2D).
    pub drained_volume: Real,
    /// Per porous body, in scene order.
    pub bodies: Vec<BodyStats>,
    /// The skeleton pressure solve of the elastic bodies (`None` without elastic bodies).
    pub skeleton: Option<SkeletonStats>,
    /// Wall-clock milliseconds of the parts of the step.
    pub timing: StepTiming,
}

/// What the fluid does to one porous body in a step.
#[derive(Clone, Debug, Default)]
pub struct BodyStats {
    /// Fluid volume at rest density inside the body's shape (elastic bodies: inside the deformed shape, see
    /// [`Simulation::body_stats`]).
    pub absorbed_volume: Real,
    /// The body's current volume, pores included (`Σ_k V_k det F_k` for elastic bodies; the sampled volume
    /// otherwise).
    pub solid_volume: Real,
    /// The current pore volume: with compressible pores (a sponge: the skeleton keeps its volume
    /// `(1 − φ_k) V_k`, the pores take the whole change) `Σ_k max(det F_k − (1 − φ_k), 0) V_k` for elastic
    /// bodies; `φ` times the volume otherwise.
    pub pore_volume: Real,
    /// Mean saturation of its particles.
    pub saturation_mean: Real,
    /// Pressure force of the fluid on the skeleton (Eq. 17), N (N/m in 2D), `D` components.
    pub buoyancy: Vec<Real>,
    /// Drag force of the fluid on the skeleton (reaction of Eq. 16), `D` components.
    pub drag: Vec<Real>,
    /// Capillary force of the fluid on the skeleton (Eq. 14), `D` components.
    pub adhesion: Vec<Real>,
    /// Centre of mass (fixed bodies: the centroid of their particles), `D` components.
    pub center: Vec<Real>,
    /// Velocity of the centre of mass, `D` components.
    pub velocity: Vec<Real>,
}

/// Wall-clock milliseconds per part of the step.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepTiming {
    /// Neighbour search, re-sorting and kernel caches.
    pub neighbors_ms: Real,
    /// Densities.
    pub density_ms: Real,
    /// Implicit velocity solve (viscosity and coupling).
    pub velocity_ms: Real,
    /// The skeleton pressure solve of the elastic bodies (Eq. 5, 6, 8; 0 without them).
    pub skeleton_ms: Real,
    /// Pressure solves: the density solve and, if enabled, the divergence-free solve.
    pub pressure_ms: Real,
    /// Integration and statistics.
    pub integrate_ms: Real,
    /// The porous parts included in the above: fluid–solid neighbours, Eq. 4 and 12, the drag term and the body
    /// forces (0 without porous bodies).
    pub porous_ms: Real,
    /// The elastic bodies' own work: rotations, stresses and forces at the step's start (part of `velocity_ms`)
    /// and their motion and contact at its end (part of `integrate_ms`); their share of the coupled solve is in
    /// `velocity_ms`.
    pub elastic_ms: Real,
    /// The whole step.
    pub total_ms: Real,
}

/// A simulation that cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// NaN or runaway speed.
    #[error("simulation became unstable at step {step}, t = {time:.6} s: {reason} (particle id {id} at {position:?})")]
    Unstable {
        /// Step at which it was detected.
        step: u64,
        /// Simulated time.
        time: Real,
        /// What went wrong.
        reason: String,
        /// The first offending particle.
        id: u32,
        /// Its position.
        position: Vec<Real>,
    },
}

/// Solver settings taken from a scene.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Settings<const D: usize> {
    /// Particle radius `r`.
    pub particle_radius: Real,
    /// Gravity.
    pub gravity: Vector<D>,
    /// Time step policy.
    pub time_step: TimeStep,
    /// `ρ_f⁰`.
    pub rest_density: Real,
    /// Dynamic viscosity `μ` of Eq. 18.
    pub viscosity: Real,
    /// IISPH settings.
    pub pressure: PressureSolverSettings,
    /// CG settings.
    pub velocity: VelocitySolverSettings,
    /// Speed above which the run is unstable.
    pub runaway_speed: Real,
    /// Implicit or explicit coupling forces.
    pub coupling: Coupling,
    /// The settling phase still to run before `t = 0` ([`Simulation::settle`]); `None` once it ran.
    pub settle: Option<Settle>,
}

/// What a settling phase ([`Simulation::settle`]) did.
#[derive(Clone, Debug)]
pub struct SettleReport {
    /// The phase that ran.
    pub settle: Settle,
    /// Steps taken.
    pub steps: u64,
    /// Largest fluid speed at the end of the phase.
    pub max_speed: Real,
    /// Kinetic energy of the fluid at the end of the phase (J; J/m in 2D).
    pub kinetic_energy: Real,
    /// Largest kinetic energy during the phase (what the rearrangement released).
    pub peak_kinetic_energy: Real,
    /// False if a stop request ended the phase early (the clock is then left at the settling time reached).
    pub completed: bool,
}

/// A porous body's fixed properties.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Body {
    /// The region it fills.
    pub shape: Shape,
    /// `φ`.
    pub porosity: Real,
    /// `ρ_s⁰`.
    pub solid_density: Real,
    /// `μ_por` of Eq. 16.
    pub drag: Real,
    /// `α₀` of Eq. 13.
    pub adhesion: Real,
    /// `β_cap` of Eq. 13.
    pub adhesion_falloff: Real,
    /// Number of its solid particles.
    pub particles: usize,
    /// Its sampled volume `Σ_k V_k`, pores included.
    pub volume: Real,
    /// Whether its pores started full (`saturated` in the scene).
    #[serde(default)]
    pub saturated: bool,
}

/// A running simulation in `D` dimensions. Its whole state serializes (see [`crate::checkpoint`]).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Simulation<const D: usize> {
    settings: Settings<D>,
    kernel: CubicSpline<D>,
    fluid: FluidParticles<D>,
    boundary: BoundaryParticles<D>,
    boundary_grid: Grid<D>,
    fluid_fluid: NeighborList<D>,
    fluid_boundary: NeighborList<D>,
    boundary_fluid: NeighborList<D>,
    solid: SolidParticles<D>,
    bodies: Vec<Body>,
    fluid_solid: NeighborList<D>,
    solid_fluid: NeighborList<D>,
    /// Solid–solid lists of deforming bodies (empty without elastic bodies).
    solid_solid: NeighborList<D>,
    /// The candidates behind the lists that are searched only when the particles have moved far enough
    /// (fluid–fluid, fluid–wall, fluid–solid, and solid–solid of deforming bodies).
    fluid_fluid_cache: VerletLists<D>,
    fluid_boundary_cache: VerletLists<D>,
    fluid_solid_cache: VerletLists<D>,
    solid_solid_cache: VerletLists<D>,
    /// Solid–wall lists of elastic bodies with wall friction (empty otherwise).
    solid_boundary: NeighborList<D>,
    /// Kinematic skeleton viscosity `ν_s` per solid particle (0 outside elastic bodies).
    solid_skeleton_viscosity: Vec<Real>,
    /// Kinematic wall friction `ν_w` per solid particle (0 outside elastic bodies).
    solid_wall_friction: Vec<Real>,
    /// For each slot of `solid_fluid`, the slot of the same pair in `fluid_solid`.
    solid_fluid_origin: Vec<u32>,
    /// `Σ_l V_l W_kl` per solid particle (fixed bodies: computed once).
    solid_volume_sum: Vec<Real>,
    /// `μ_por` per solid particle.
    solid_drag: Vec<Real>,
    /// Skeleton volumes `(1 − φ_k) V_k` per solid particle.
    skeleton_volume: Vec<Real>,
    /// Solid particles whose pores are full (saturation ≥ [`SATURATED`]): only these carry a pore pressure.
    solid_saturated: Vec<bool>,
    /// Bulk fluid densities of Eq. 1 (fluid and wall mass per total volume) when solids exist; `fluid.density` holds
    /// the fluid-phase density ρ̃ of Eq. 4.
    bulk_density: Vec<Real>,
    /// The self-term weight of Eq. 4 per local fluid fraction (see [`density::PorePacking`]).
    pore_packing: density::PorePacking,
    /// Drag and capillary forces of the fluid on each solid particle from the last velocity solve, and the
    /// pressure force (Eq. 17) from the last pressure solve.
    solid_drag_force: Vec<Vector<D>>,
    solid_adhesion_force: Vec<Vector<D>>,
    solid_pressure_force: Vec<Vector<D>>,
    /// `a_k` of the velocity-dependent coupling forces per solid particle (see `RigidBody::step`).
    solid_damping: Vec<Real>,
    /// The rigid bodies, with the index of their scene body.
    rigid: Vec<(usize, RigidBody<D>)>,
    /// The elastic bodies' particles (`None` without elastic bodies: no elasticity solve).
    elastic: Option<ElasticBodies<D>>,
    /// The scene's walls (for the contact of rigid and elastic bodies).
    walls: Vec<Boundary>,
    /// The boxes of the fixed porous bodies when some body moves: rigid and elastic bodies meet them as obstacles
    /// (the same frictionless contact as with the walls), so a dropped body lands on a porous floor.
    fixed_body_boxes: Vec<BoxShape>,
    /// Fixed porous bodies that are not boxes while some body moves: moving bodies pass through them (warned).
    passable_bodies: Vec<usize>,
    /// The walls that move along a path (kinematic boundaries), their samples in `boundary`.
    moving_walls: Vec<MovingWall<D>>,
    /// `α₀` and `β_cap` per solid particle.
    solid_adhesion: Vec<Real>,
    solid_falloff: Vec<Real>,
    /// Milliseconds spent on porous parts in the current step (timing only: not part of a checkpoint).
    #[serde(skip)]
    porous_ms: Real,
    /// Pressure accelerations of the last pressures at the start of the step (see `solve_velocities`).
    pressure_guess: Vec<Vector<D>>,
    /// Buoyancy (Eq. 17) of the last pressures on the solid particles at the start of the step (elastic bodies).
    solid_buoyancy: Vec<Vector<D>>,
    /// Masses of the unknowns of the coupled velocity system (fluid, then elastic particles).
    velocity_mass: Vec<Real>,
    /// Milliseconds spent on the elastic bodies' own work in the current step (timing only: not checkpointed).
    #[serde(skip)]
    elastic_ms: Real,
    /// Inflows and drains.
    sources: Sources<D>,
    /// What sampling the scene revealed that a user may not expect ([`scene::fluid_block_gaps`]).
    scene_warnings: Vec<String>,
    /// The id the next fluid particle added by an inflow gets.
    next_fluid_id: u32,
    time: Real,
    step: u64,
    v_star: Vec<Vector<D>>,
    /// Solution buffer of the implicit velocity solve (swapped with `v_star`, kept to avoid an allocation a step).
    v_implicit: Vec<Vector<D>>,
    accel: Vec<Vector<D>>,
    cg_work: implicit::CgWorkspace<D>,
    pressure_work: pressure::PressureWorkspace<D>,
    /// Wall and skeleton pressures of the last divergence-free solve (its warm start).
    divergence_wall_pressure: Vec<Real>,
    divergence_solid_pressure: Vec<Real>,
}

impl<const D: usize> Simulation<D> {
    /// Builds the simulation of a validated scene. The scene's `dim` must equal `D`.
    pub fn from_scene(scene: &Scene) -> Result<Self, SceneError> {
        scene.validate()?;
        if scene.dim != D {
            return Err(SceneError::invalid(
                "dim",
                format!("is {}, but a {D}D simulation was requested", scene.dim),
            ));
        }
        let r = scene.particle_radius;
        let kernel = CubicSpline::<D>::for_particle_radius(r);
        let gravity = vector_from_slice::<D>(&scene.gravity_components()).expect("validated");
        let rest_density = scene.fluid.rest_density;

        let (boundary_position, wall_ranges) =
            scene::sample_boundaries::<D>(scene, scene::wall_offset(&kernel, r));
        // Fluid volume 1/Σ_lattice W, so that the sampled blocks start at rest density (scene::sampling docs).
        let v_f = scene::fluid_volume(scene.lattice, &kernel, r);
        let boundary_volume = match scene.lattice {
            Lattice::Square => density::boundary_volumes(&boundary_position, &kernel),
            // Walls that continue the fluid's lattice: the fluid's volume (scene::sampling docs).
            Lattice::Hexagonal => vec![v_f; boundary_position.len()],
        };
        let moving_walls: Vec<MovingWall<D>> = scene
            .boundaries
            .iter()
            .zip(wall_ranges)
            .enumerate()
            .filter_map(|(k, (wall, range))| match wall {
                Boundary::MovingBox(m) => {
                    Some(MovingWall::new(k, m.clone(), range, &boundary_position))
                }
                _ => None,
            })
            .collect();
        let boundary = BoundaryParticles {
            pressure: vec![0.0; boundary_position.len()],
            velocity: vec![Vector::<D>::zeros(); boundary_position.len()],
            position: boundary_position,
            volume: boundary_volume,
        };

        let sample = scene::sample_fluid::<D>(scene);
        if sample.position.is_empty() && !scene.fluid_blocks.is_empty() {
            return Err(SceneError::invalid(
                "fluid_blocks",
                "the blocks hold no fluid particle",
            ));
        }
        // Initial pressures: hydrostatic below the top of each particle's column of fluid (a warm start only).
        let top = max_along(&sample.position, D - 1) + r;
        let g = gravity.norm();
        let mass = rest_density * v_f;
        let mut fluid = FluidParticles::default();
        for (k, (x, v)) in sample.position.iter().zip(&sample.velocity).enumerate() {
            let depth = if gravity[D - 1] < 0.0 {
                (top - x[D - 1]).max(0.0)
            } else {
                0.0
            };
            fluid.push(
                k as u32,
                *x,
                *v,
                mass,
                rest_density,
                rest_density * g * depth,
            );
        }

        // Default runaway speed: 20 √(|g| L), L the extent of the scene along the last axis.
        let (lo, hi) = fluid
            .position
            .iter()
            .chain(&boundary.position)
            .fold((Real::INFINITY, Real::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x[D - 1]), hi.max(x[D - 1]))
            });
        let extent = (hi - lo).max(4.0 * r);
        let speed_scale = (g.max(1.0) * extent).sqrt();
        let max_start_speed = sample
            .velocity
            .iter()
            .map(|v| v.norm())
            .fold(0.0, Real::max);
        let runaway_speed = scene
            .stability
            .runaway_speed
            .unwrap_or(20.0 * speed_scale + 10.0 * max_start_speed);

        let boundary_grid = Grid::build(&boundary.position, kernel.support());

        // Porous solids: sampled on the fluid lattice with volumes V_f (Σ_l V_l W_kl = 1 inside a body).
        let solid_sample = scene::sample_solids::<D>(scene);
        scene::overlapping_bodies(&solid_sample.position, &solid_sample.body, r)?;
        let v_s = v_f;
        let mut bodies: Vec<Body> = scene
            .porous_bodies
            .iter()
            .map(|b| Body {
                shape: b.shape.clone(),
                saturated: b.saturated,
                porosity: b.porosity,
                solid_density: b.solid_density,
                drag: match b.permeability {
                    Some(k) => drag::drag_for_permeability(
                        D,
                        kernel.support(),
                        b.porosity,
                        scene.fluid.viscosity,
                        k,
                    ),
                    None => b.drag,
                },
                adhesion: match b.capillary_rise {
                    Some(z) => {
                        capillary::adhesion_for_rise(D, kernel.support(), v_f, rest_density, g, z)
                    }
                    None => b.adhesion,
                },
                adhesion_falloff: b.adhesion_falloff,
                particles: 0,
                volume: 0.0,
            })
            .collect();
        let mut solid = SolidParticles::default();
        for (k, (x, &b)) in solid_sample
            .position
            .iter()
            .zip(&solid_sample.body)
            .enumerate()
        {
            let body = &mut bodies[b as usize];
            body.particles += 1;
            body.volume += v_s;
            solid.id.push(k as u32);
            solid.body.push(b);
            solid.position.push(*x);
            solid.velocity.push(Vector::<D>::zeros());
            solid.volume.push(v_s);
            solid.porosity.push(body.porosity);
            solid
                .mass
                .push((1.0 - body.porosity) * body.solid_density * v_s);
            solid.saturation.push(0.0);
            solid.pressure.push(0.0);
        }
        if let Some(k) = bodies.iter().position(|b| b.particles == 0) {
            return Err(SceneError::invalid(
                format!("porous_bodies[{k}].shape"),
                format!("holds no particle at particle radius {r}: make it at least one spacing 2r wide"),
            ));
        }
        let h = kernel.support();
        let solid_grid = Grid::build(&solid.position, h);
        // Σ_l V_l W_kl is fixed for fixed and rigid bodies (a rigid body does not deform): one solid–solid search.
        let mut solid_solid =
            NeighborList::build(&solid.position, &solid.position, &solid_grid, h, true);
        solid_solid.cache_kernel(&solid.position, &solid.position, &kernel);
        let mut solid_volume_sum = vec![0.0; solid.len()];
        density::solid_volume_sum(
            &solid.volume,
            &solid_solid,
            kernel.w_zero(),
            &mut solid_volume_sum,
        );
        solid.density = vec![0.0; solid.len()];
        density::solid_density(
            &solid.mass,
            &solid.volume,
            &solid_volume_sum,
            &mut solid.density,
        );
        let solid_drag = solid
            .body
            .iter()
            .map(|&b| bodies[b as usize].drag)
            .collect();
        let skeleton_volume = (0..solid.len()).map(|k| solid.skeleton_volume(k)).collect();
        let solid_skeleton_viscosity =
            per_elastic_particle(scene, &solid, |b| b.skeleton_viscosity);
        let solid_wall_friction = per_elastic_particle(scene, &solid, |b| b.wall_friction);
        // Particles of a body are contiguous (sampled in body order).
        let rigid: Vec<(usize, RigidBody<D>)> = scene
            .porous_bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.kind == BodyKind::Rigid)
            .map(|(b, _)| {
                let first = solid
                    .body
                    .iter()
                    .position(|&k| k as usize == b)
                    .unwrap_or(0);
                let n = bodies[b].particles;
                let range = first..first + n;
                (
                    b,
                    RigidBody::new(first, &solid.position[range.clone()], &solid.mass[range]),
                )
            })
            .collect();
        let elastic = elastic_bodies(scene, &solid, &kernel);
        let some_body_moves = scene
            .porous_bodies
            .iter()
            .any(|b| b.kind != BodyKind::Fixed);
        let passable_bodies: Vec<usize> = scene
            .porous_bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| {
                some_body_moves && b.kind == BodyKind::Fixed && !matches!(b.shape, Shape::Box(_))
            })
            .map(|(k, _)| k)
            .collect();
        let fixed_body_boxes = scene
            .porous_bodies
            .iter()
            .filter(|b| some_body_moves && b.kind == BodyKind::Fixed)
            .filter_map(|b| match &b.shape {
                Shape::Box(b) => Some(b.clone()),
                _ => None,
            })
            .collect();
        Ok(Self {
            settings: Settings {
                particle_radius: r,
                gravity,
                time_step: scene.time_step.clone(),
                rest_density,
                viscosity: scene.fluid.viscosity,
                pressure: scene.pressure_solver.clone(),
                velocity: scene.velocity_solver.clone(),
                runaway_speed,
                coupling: scene.coupling,
                settle: scene.settle.clone(),
            },
            kernel,
            fluid,
            boundary,
            boundary_grid,
            fluid_fluid: NeighborList::default(),
            fluid_boundary: NeighborList::default(),
            boundary_fluid: NeighborList::default(),
            solid_drag_force: vec![Vector::<D>::zeros(); solid.len()],
            solid_adhesion_force: vec![Vector::<D>::zeros(); solid.len()],
            solid_pressure_force: vec![Vector::<D>::zeros(); solid.len()],
            solid_damping: vec![0.0; solid.len()],
            rigid,
            elastic,
            walls: scene.boundaries.clone(),
            fixed_body_boxes,
            passable_bodies,
            moving_walls,
            solid_adhesion: solid
                .body
                .iter()
                .map(|&b| bodies[b as usize].adhesion)
                .collect(),
            solid_falloff: solid
                .body
                .iter()
                .map(|&b| bodies[b as usize].adhesion_falloff)
                .collect(),
            porous_ms: 0.0,
            pressure_guess: Vec::new(),
            solid_buoyancy: Vec::new(),
            velocity_mass: Vec::new(),
            elastic_ms: 0.0,
            solid,
            bodies,
            fluid_fluid_cache: VerletLists::default(),
            fluid_boundary_cache: VerletLists::default(),
            fluid_solid_cache: VerletLists::default(),
            solid_solid_cache: VerletLists::default(),
            fluid_solid: NeighborList::default(),
            solid_fluid: NeighborList::default(),
            solid_solid: NeighborList::default(),
            solid_boundary: NeighborList::default(),
            solid_skeleton_viscosity,
            solid_wall_friction,
            solid_fluid_origin: Vec::new(),
            solid_volume_sum,
            solid_drag,
            skeleton_volume,
            solid_saturated: Vec::new(),
            bulk_density: Vec::new(),
            pore_packing: density::PorePacking::new(&kernel, r),
            sources: Sources::new(scene, mass),
            scene_warnings: scene::fluid_block_gaps(scene)
                .into_iter()
                .chain(scene::unsupported(scene))
                .collect(),
            next_fluid_id: sample.position.len() as u32,
            time: 0.0,
            step: 0,
            v_star: Vec::new(),
            v_implicit: Vec::new(),
            accel: Vec::new(),
            cg_work: Default::default(),
            pressure_work: Default::default(),
            divergence_wall_pressure: Vec::new(),
            divergence_solid_pressure: Vec::new(),
        })
    }

    /// Solver settings.
    pub fn settings(&self) -> &Settings<D> {
        &self.settings
    }

    /// Mutable solver settings (benchmarks and studies change tolerances between steps).
    pub fn settings_mut(&mut self) -> &mut Settings<D> {
        &mut self.settings
    }

    /// The kernel.
    pub fn kernel(&self) -> &CubicSpline<D> {
        &self.kernel
    }

    /// Fluid particles (read-only).
    pub fn fluid(&self) -> &FluidParticles<D> {
        &self.fluid
    }

    /// Porous solid particles (read-only).
    pub fn solid(&self) -> &SolidParticles<D> {
        &self.solid
    }

    /// The porous bodies of the scene.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Things in the scene that will not behave as a user may expect, one sentence each (empty if none).
    ///
    /// A fluid block whose extent is not a whole number of spacings leaves a gap ([`scene::fluid_block_gaps`]).
    /// A porous body with `φ < (2r / 0.75 H)^D` (0.444 in 2D, 0.296 in 3D at H = 4r) has under-resolved pore
    /// water (see the comment below).
    pub fn warnings(&self) -> Vec<String> {
        // Pore water of fraction φ sits at a spacing 2r φ^{-1/D}; beyond 0.75 H the kernel hardly connects pore
        // particles, Eq. 4 barely changes with their number (see `density::PorePacking`) and the pores hold their
        // water loosely: measured in a still 2D tank, a saturated block of φ = 0.3 lost a third of its water in
        // 1 s, one of φ = 0.4 had water moving at 0.3–1 m/s (φ = 0.8: 0.15–0.2 m/s, the solver tolerance's noise).
        let h = self.kernel.support();
        let r = self.settings.particle_radius;
        let limit = (2.0 * r / (0.75 * h)).powi(D as i32);
        let passable = self.passable_bodies.iter().map(|k| {
            format!(
                "porous_bodies[{k}]: a fixed body that is not a box: rigid and elastic bodies do not meet it by \
                 contact (only box-shaped fixed bodies are obstacles) and pass through its skeleton"
            )
        });
        self.bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.porosity > 0.0 && b.porosity < limit)
            .map(|(k, b)| {
                format!(
                    "porous_bodies[{k}]: porosity {} is below {limit:.3} ({D}D): the pore water's spacing \
                     2r φ^(-1/{D}) = {:.2} r exceeds 0.75 H = {:.1} r, so the kernel hardly connects pore particles and \
                     the pores hold their water loosely{}; use a higher porosity or 3D",
                    b.porosity,
                    2.0 * b.porosity.powf(-1.0 / D as Real),
                    0.75 * h / r,
                    if b.saturated {
                        " (a body that starts saturated can have pore water blown out at tens of m/s, which the \
                         stability guard stops)"
                    } else {
                        ""
                    },
                )
            })
            .chain(passable)
            .chain(self.scene_warnings.iter().cloned())
            .collect()
    }

    /// True if the scene has porous solids (otherwise every porous term is skipped).
    pub fn has_solids(&self) -> bool {
        !self.solid.is_empty()
    }

    /// Bulk fluid densities of Eq. 1 (equal to [`FluidParticles::density`], the fluid-phase density ρ̃ of Eq. 4,
    /// without solids).
    pub fn fluid_bulk_density(&self) -> &[Real] {
        if self.has_solids() {
            &self.bulk_density
        } else {
            &self.fluid.density
        }
    }

    /// Boundary samples (read-only).
    pub fn boundary(&self) -> &BoundaryParticles<D> {
        &self.boundary
    }

    /// The walls that move along a prescribed path (empty if all walls are static).
    pub fn moving_walls(&self) -> &[MovingWall<D>] {
        &self.moving_walls
    }

    /// Places the moving walls' samples for the step `[t, t + dt]` (see [`crate::kinematic`]) and rebuilds the
    /// wall grid; nothing without moving walls.
    fn move_walls(&mut self, dt: Real) {
        if self.moving_walls.is_empty() {
            return;
        }
        for wall in &self.moving_walls {
            wall.place(
                self.time,
                dt,
                &mut self.boundary.position,
                &mut self.boundary.velocity,
            );
        }
        self.boundary_grid = Grid::build(&self.boundary.position, self.kernel.support());
    }

    /// Simulated time.
    pub fn time(&self) -> Real {
        self.time
    }

    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Fluid–fluid neighbour lists of the last step.
    pub fn fluid_neighbors(&self) -> &NeighborList<D> {
        &self.fluid_fluid
    }

    /// Bytes held by particles and neighbour lists (after the first step; estimated before it).
    pub fn memory_bytes(&self) -> usize {
        let pairs_estimate = if self.fluid_fluid.is_empty() {
            self.fluid.len() * (4 + 8 + 8 * D) * if D == 2 { 16 } else { 40 }
        } else {
            self.fluid_fluid.heap_bytes()
                + self.fluid_boundary.heap_bytes()
                + self.boundary_fluid.heap_bytes()
        };
        self.fluid.heap_bytes()
            + self.solid.heap_bytes()
            + self.fluid_solid.heap_bytes()
            + self.solid_fluid.heap_bytes()
            + self.boundary.len() * (8 * D + 8)
            + pairs_estimate
            + self.fluid.len() * 8 * D * 8
    }

    /// The time step the policy gives for the current velocities.
    pub fn next_dt(&self) -> Real {
        match self.settings.time_step {
            TimeStep::Fixed(dt) => dt,
            TimeStep::Cfl {
                number,
                min_dt,
                max_dt,
            } => {
                let v = &self.fluid.velocity;
                let sv = &self.solid.velocity;
                let vmax = max_deterministic(v.len(), |i| v[i].norm())
                    .max(max_deterministic(sv.len(), |k| sv[k].norm()));
                let dt = if vmax > 0.0 {
                    number * 2.0 * self.settings.particle_radius / vmax
                } else {
                    max_dt
                };
                dt.clamp(min_dt, max_dt)
            }
        }
    }

    /// Part 1 of the step: re-sort (every [`RESORT_INTERVAL`] steps), neighbour lists and kernel caches.
    pub fn update_neighbors(&mut self) {
        on_pool(|| self.update_neighbors_on_pool())
    }

    fn update_neighbors_on_pool(&mut self) {
        let h = self.kernel.support();
        if self.step % RESORT_INTERVAL == 0 {
            let order = Grid::build(&self.fluid.position, h).sorted_order().to_vec();
            self.fluid.permute(&order);
        }
        let x = &self.fluid.position;
        // Every list is rebuilt into its own buffers: between two searches a step allocates nothing here.
        self.fluid_fluid_cache
            .update_into(x, x, h, true, &self.kernel, &mut self.fluid_fluid);
        self.fluid_boundary_cache.update_into(
            x,
            &self.boundary.position,
            h,
            false,
            &self.kernel,
            &mut self.fluid_boundary,
        );
        // Wall–fluid lists are the transpose of the fluid–wall lists (no second spatial query).
        self.fluid_boundary
            .transpose_into(self.boundary.len(), &mut self.boundary_fluid, None);
        if self.has_solids() {
            let t = Instant::now();
            if self.elastic.is_some() {
                // Deforming bodies: Σ_l V_l W_kl and Eq. 3 change with the positions.
                let s = &self.solid.position;
                self.solid_solid_cache.update_into(
                    s,
                    s,
                    h,
                    true,
                    &self.kernel,
                    &mut self.solid_solid,
                );
                density::solid_volume_sum(
                    &self.solid.volume,
                    &self.solid_solid,
                    self.kernel.w_zero(),
                    &mut self.solid_volume_sum,
                );
                density::solid_density(
                    &self.solid.mass,
                    &self.solid.volume,
                    &self.solid_volume_sum,
                    &mut self.solid.density,
                );
                if self.solid_wall_friction.iter().any(|&f| f > 0.0) {
                    let b = &self.boundary.position;
                    self.solid_boundary = NeighborList::build(s, b, &self.boundary_grid, h, false);
                    self.solid_boundary.cache_kernel(s, b, &self.kernel);
                }
            }
            let s = &self.solid.position;
            self.fluid_solid_cache
                .update_into(x, s, h, false, &self.kernel, &mut self.fluid_solid);
            self.fluid_solid.transpose_into(
                self.solid.len(),
                &mut self.solid_fluid,
                Some(&mut self.solid_fluid_origin),
            );
            self.porous_ms += ms_since(t);
        } else if self.fluid_solid.len() != self.fluid.len() {
            self.fluid_solid = NeighborList::empty(self.fluid.len());
        }
    }

    /// Part 2 of the step: densities of Eq. 1 (after [`update_neighbors`](Self::update_neighbors)).
    pub fn update_densities(&mut self) {
        on_pool(|| self.update_densities_on_pool())
    }

    fn update_densities_on_pool(&mut self) {
        let rho0 = self.settings.rest_density;
        let solids = self.has_solids();
        let out = if solids {
            self.bulk_density.resize(self.fluid.len(), 0.0);
            &mut self.bulk_density
        } else {
            &mut self.fluid.density
        };
        density::fluid_density(
            &self.fluid.mass,
            &self.fluid_fluid,
            &self.fluid_boundary,
            &self.boundary.volume,
            rho0,
            self.kernel.w_zero(),
            out,
        );
        if solids {
            let t = Instant::now();
            density::mixture_density(
                &self.bulk_density,
                &self.fluid.mass,
                &self.fluid_solid,
                &self.skeleton_volume,
                rho0,
                self.kernel.w_zero(),
                &self.pore_packing,
                &mut self.fluid.density,
            );
            density::saturation(
                &self.fluid.mass,
                &self.solid_fluid,
                &self.solid.porosity,
                &self.solid_volume_sum,
                rho0,
                &mut self.solid.saturation,
            );
            self.solid_saturated.clear();
            self.solid_saturated
                .extend(self.solid.saturation.iter().map(|&s| s >= SATURATED));
            self.porous_ms += ms_since(t);
        }
    }

    /// Parts 3–4: gravity and the implicit velocity system; returns the CG statistics if a term was active.
    /// Leaves `v*` in the velocity buffer used by the pressure solve.
    ///
    /// Terms: viscosity (Eq. 18) if `μ > 0`; drag (Eq. 16) if a porous body has `μ_por > 0` and touches fluid;
    /// adhesion (Eq. 15) if a body has `α₀ > 0` and touches fluid; elasticity (Eq. 19) if the scene has elastic
    /// bodies, whose free particles' velocities are then unknowns of the same system (strong coupling, see
    /// [`ElasticBodies`]): their new velocities are in `solid.velocity` afterwards. With
    /// `coupling: explicit` the drag and adhesion are evaluated with `v^n` and added as forces before the solve
    /// instead (and their reactions reach the elastic bodies in [`ElasticBodies::finish`]).
    pub fn solve_velocities(&mut self, dt: Real) -> Option<implicit::CgStats> {
        on_pool(|| self.solve_velocities_on_pool(dt))
    }

    fn solve_velocities_on_pool(&mut self, dt: Real) -> Option<implicit::CgStats> {
        let g = self.settings.gravity;
        self.v_star.clear();
        self.v_star
            .extend(self.fluid.velocity.iter().map(|v| v + g * dt));
        let need_drag =
            self.solid_drag.iter().any(|&m| m > 0.0) && self.fluid_solid.pair_count() > 0;
        let need_visc = self.settings.viscosity > 0.0;
        let need_capillary =
            self.solid_adhesion.iter().any(|&a| a > 0.0) && self.fluid_solid.pair_count() > 0;
        let explicit = self.settings.coupling == Coupling::Explicit;
        // The implicit forces act on the velocity the step will end with, so the pressure force is part of it:
        // the solve starts from v^n + Δt (g + a_p(p^n)), the pressure accelerations of the last pressures in
        // the current configuration, and the pressure solve afterwards adds only the change
        // a_p(p^{n+1}) − a_p(p^n). Without it, drag and viscosity would resist the gravity kick `g Δt` that the
        // pressure then removes: a fixed porous body in still water would feel a drag of order
        // `C_d μ_por Δt / (φ ρ)` times the pore water's weight (1.2× at μ_por = 20 Pa·s, Δt = 2 ms, r = 1 cm),
        // and the pore water would circulate upwards. At rest the started velocity is zero and so is the drag.
        // (Measured there: kinetic energy 4e-2 → 5e-4 J/m.) Fluid-only scenes skip it: a uniform kick is in the
        // null space of the viscosity operator, and the quick hydrostatic column measured a per-particle pressure
        // RMS of 4.8 % of ρgL without it and 6.1 % with it (layer means 2.1 % and 1.6 %). Elastic bodies get the
        // buoyancy of the last pressures (Eq. 17) in their right-hand side and keep it (see `ElasticBodies`).
        let mut guess = std::mem::take(&mut self.pressure_guess);
        guess.clear();
        if need_drag || need_capillary {
            guess.resize(self.fluid.len(), Vector::<D>::zeros());
            pressure::pressure_accelerations(
                &self.pressure_view(&self.fluid.velocity),
                &self.fluid.pressure,
                &self.boundary.pressure,
                &self.solid.pressure,
                &mut guess,
            );
            for (v, a) in self.v_star.iter_mut().zip(&guess) {
                *v += a * dt;
            }
        }
        self.pressure_guess = guess;
        let nf = self.fluid.len();
        // Time of building each term, reported beside its products in the CG statistics.
        let mut assembly: Vec<(&'static str, Real)> = Vec::new();
        if self.elastic.is_some() {
            let t = Instant::now();
            let mut buoyancy = std::mem::take(&mut self.solid_buoyancy);
            buoyancy.clear();
            buoyancy.resize(self.solid.len(), Vector::<D>::zeros());
            pressure::skeleton_forces(
                &self.pressure_view(&self.fluid.velocity),
                &self.fluid.pressure,
                &self.solid.pressure,
                &mut buoyancy,
            );
            if let Some(elastic) = self.elastic.as_mut() {
                elastic.begin_step(&self.solid, &g, &buoyancy, dt);
                self.velocity_mass.clear();
                self.velocity_mass.extend_from_slice(&self.fluid.mass);
                self.velocity_mass.extend_from_slice(elastic.mass());
                self.v_star.extend_from_slice(elastic.v_star());
            }
            self.solid_buoyancy = buoyancy;
            self.elastic_ms += ms_since(t);
            assembly.push(("elasticity", ms_since(t)));
        }
        let bulk_density = if self.has_solids() {
            &self.bulk_density
        } else {
            &self.fluid.density
        };
        let t = Instant::now();
        let state = coupling::CouplingState {
            fluid_position: &self.fluid.position,
            fluid_mass: &self.fluid.mass,
            fluid_bulk_density: bulk_density,
            fluid_density: &self.fluid.density,
            solid_position: &self.solid.position,
            solid_velocity: &self.solid.velocity,
            solid_mass: &self.solid.mass,
            solid_volume: &self.solid.volume,
            solid_density: &self.solid.density,
            saturation: &self.solid.saturation,
        };
        // The free elastic particles' velocities are unknowns after the fluid's: of the solid friction always, and
        // of drag and adhesion with strong coupling.
        let solid_unknowns = self.elastic.as_ref().map(|e| coupling::SolidUnknowns {
            offset: nf,
            solid_of: &e.index,
            unknown_of: e.unknown_index(),
            to_fluid: &self.solid_fluid,
            origin: &self.solid_fluid_origin,
        });
        let unknowns = solid_unknowns.filter(|_| !explicit);
        let drag = assembled(&mut assembly, || {
            need_drag.then(|| {
                let d = drag::Drag::new(
                    self.kernel.support(),
                    &self.fluid_solid,
                    &state,
                    &self.solid_drag,
                );
                match unknowns {
                    Some(u) => d.with_unknowns(u),
                    None => d,
                }
            })
        });
        let capillary = assembled(&mut assembly, || {
            need_capillary.then(|| {
                let c = capillary::Capillary::new(
                    &self.fluid_solid,
                    &state,
                    &self.solid_adhesion,
                    &self.solid_falloff,
                    dt,
                );
                match unknowns {
                    Some(u) => c.with_unknowns(u),
                    None => c,
                }
            })
        });
        if self.has_solids() {
            self.porous_ms += ms_since(t);
        }
        let visc = assembled(&mut assembly, || {
            need_visc.then(|| {
                viscosity::Viscosity::new(
                    self.settings.viscosity,
                    self.kernel.support(),
                    &self.fluid_fluid,
                    &self.fluid.position,
                    &self.fluid.mass,
                    // Eq. 18 weights pairs with the fluid-phase density ρ̃ of Eq. 4.
                    &self.fluid.density,
                )
            })
        });
        let elastic_term = self.elastic.as_ref().map(|e| e.term(nf, dt));
        // Friction of the elastic skeletons (internal damping, walls): their velocities are unknowns also with
        // explicit coupling.
        let t = Instant::now();
        let skeleton_viscosity = assembled(&mut assembly, || {
            solid_unknowns
                .filter(|_| self.solid_skeleton_viscosity.iter().any(|&nu| nu > 0.0))
                .map(|u| {
                    solid_friction::SkeletonViscosity::new(
                        self.kernel.support(),
                        &self.solid_solid,
                        &self.solid.position,
                        &self.solid.mass,
                        &self.solid.volume,
                        &self.solid.body,
                        &self.solid_skeleton_viscosity,
                        u,
                    )
                })
        });
        let wall_friction = assembled(&mut assembly, || {
            solid_unknowns
                .filter(|_| self.solid_boundary.pair_count() > 0)
                .map(|u| {
                    solid_friction::WallFriction::new(
                        self.kernel.support(),
                        &self.solid_boundary,
                        &self.solid.position,
                        &self.boundary.position,
                        &self.boundary.volume,
                        &self.boundary.velocity,
                        &self.solid.mass,
                        &self.solid_wall_friction,
                        u,
                    )
                })
        });
        if self.elastic.is_some() {
            self.elastic_ms += ms_since(t);
        }
        if explicit && (drag.is_some() || capillary.is_some()) {
            // Explicit coupling (Fig. 5): drag of v^n and adhesion at x^n as forces.
            let mut total = vec![Vector::<D>::zeros(); nf];
            let mut f = vec![Vector::<D>::zeros(); nf];
            if let Some(d) = &drag {
                d.forces(&self.fluid.velocity, &mut f);
                total.iter_mut().zip(&f).for_each(|(t, f)| *t += f);
            }
            if let Some(c) = &capillary {
                c.forces(&mut f);
                total.iter_mut().zip(&f).for_each(|(t, f)| *t += f);
            }
            for ((v, f), m) in self.v_star.iter_mut().zip(&total).zip(&self.fluid.mass) {
                *v += f * (dt / m);
            }
        }
        let mut terms: Vec<&dyn implicit::VelocityTerm<D>> = Vec::new();
        if let Some(v) = &visc {
            terms.push(v);
        }
        if let (Some(d), false) = (&drag, explicit) {
            terms.push(d);
        }
        if let (Some(c), false) = (&capillary, explicit) {
            terms.push(c);
        }
        if let Some(e) = &elastic_term {
            terms.push(e);
        }
        if let Some(f) = &skeleton_viscosity {
            terms.push(f);
        }
        if let Some(f) = &wall_friction {
            terms.push(f);
        }
        let stats = if terms.is_empty() {
            None
        } else {
            // Warm start v* + Δv of the previous step.
            let v = &mut self.v_implicit;
            v.clear();
            v.extend(
                self.v_star
                    .iter()
                    .zip(&self.fluid.implicit_dv)
                    .map(|(a, b)| a + b),
            );
            let (mass, phases) = match &self.elastic {
                Some(e) => {
                    v.extend(e.warm_start());
                    (&self.velocity_mass[..], vec![0..nf, nf..v.len()])
                }
                None => (&self.fluid.mass[..], Vec::new()),
            };
            let mut stats = implicit::solve(
                mass,
                &self.v_star,
                dt,
                &terms,
                &phases,
                self.settings.velocity.tolerance,
                self.settings.velocity.max_iterations,
                &mut self.cg_work,
                v,
            );
            for ((dv, new), old) in self
                .fluid
                .implicit_dv
                .iter_mut()
                .zip(v.iter())
                .zip(&self.v_star)
            {
                *dv = new - old;
            }
            stats.timing.assembly = assembly;
            Some(stats)
        };
        // The drag the solids feel: the reaction to the fluid's drag at the velocities the step used.
        let used = if stats.is_some() && !explicit {
            &self.v_implicit
        } else {
            &self.fluid.velocity
        };
        let ns = self.solid.len();
        self.solid_drag_force.resize(ns, Vector::<D>::zeros());
        self.solid_adhesion_force.resize(ns, Vector::<D>::zeros());
        match &drag {
            Some(d) => d.reactions(
                &self.solid_fluid,
                &self.solid_fluid_origin,
                used,
                &mut self.solid_drag_force,
            ),
            None => self.solid_drag_force.fill(Vector::<D>::zeros()),
        }
        self.solid_damping.clear();
        self.solid_damping.resize(ns, 0.0);
        if !self.rigid.is_empty() {
            if let Some(d) = &drag {
                d.add_solid_damping(&mut self.solid_damping);
            }
            if let (Some(c), false) = (&capillary, explicit) {
                c.add_solid_damping(&mut self.solid_damping);
            }
        }
        match &capillary {
            Some(c) => c.reactions(
                &self.solid_fluid,
                &self.solid_fluid_origin,
                used,
                !explicit,
                &mut self.solid_adhesion_force,
            ),
            None => self.solid_adhesion_force.fill(Vector::<D>::zeros()),
        }
        drop(terms);
        drop(visc);
        drop(drag);
        drop(capillary);
        if let Some(e) = self.elastic.as_mut() {
            let t = Instant::now();
            e.take_solution(&mut self.solid, &self.v_implicit[nf..]);
            self.elastic_ms += ms_since(t);
        }
        if stats.is_some() {
            std::mem::swap(&mut self.v_star, &mut self.v_implicit);
        }
        self.v_star.truncate(nf);
        // The pressure solve predicts densities from the velocity without the last step's pressure force.
        for (v, a) in self.v_star.iter_mut().zip(&self.pressure_guess) {
            *v -= a * dt;
        }
        stats
    }

    /// Part 5: the pressure solve on `v*`; leaves the pressure accelerations for integration.
    pub fn solve_pressure(&mut self, dt: Real) -> pressure::PressureStats {
        on_pool(|| self.solve_pressure_on_pool(dt))
    }

    /// Part 2b, if the scene sets `pressure_solver.divergence_tolerance`: the divergence-free solve of DFSPH
    /// (Bender & Koschier 2015) on the start-of-step velocities, `v ← v + Δt a_v` with the pressure accelerations
    /// `a_v` (the force law of Eq. 5–7) that make `Dρ/Dt = 0` (see [`pressure::Target::Divergence`]). The density
    /// solve of part 5 (MODEL.md Sec. 3.5) then corrects only the density error itself. It takes out the velocity
    /// noise that a density solve stopped at its tolerance leaves behind: each such solve leaves up to the
    /// tolerance of compression, which the next one turns into velocity, and without this solve nothing removes
    /// that velocity again. It conserves momentum (the same antisymmetric pair forces as the density solve).
    pub fn solve_divergence(&mut self, dt: Real) -> Option<pressure::PressureStats> {
        on_pool(|| self.solve_divergence_on_pool(dt))
    }

    fn solve_divergence_on_pool(&mut self, dt: Real) -> Option<pressure::PressureStats> {
        use rayon::prelude::*;
        let tolerance = self.settings.pressure.divergence_tolerance?;
        let mut wall_p = std::mem::take(&mut self.divergence_wall_pressure);
        wall_p.resize(self.boundary.len(), 0.0);
        let mut solid_p = std::mem::take(&mut self.divergence_solid_pressure);
        solid_p.resize(self.solid.len(), 0.0);
        let sets = [
            std::mem::take(&mut self.fluid.divergence_pressure),
            wall_p,
            solid_p,
        ];
        let target = pressure::Target::Divergence { tolerance };
        let (stats, [p, wall_p, solid_p]) = self.run_pressure_solve(dt, target, sets);
        let accel = &self.accel;
        self.fluid
            .velocity
            .par_iter_mut()
            .zip(accel)
            .for_each(|(v, a)| *v += *a * dt);
        self.fluid.divergence_pressure = p;
        self.divergence_wall_pressure = wall_p;
        self.divergence_solid_pressure = solid_p;
        Some(stats)
    }

    fn solve_pressure_on_pool(&mut self, dt: Real) -> pressure::PressureStats {
        let mut sets = [
            std::mem::take(&mut self.fluid.pressure),
            std::mem::take(&mut self.boundary.pressure),
            std::mem::take(&mut self.solid.pressure),
        ];
        if self.settings.pressure.smooth_warm_start {
            let [p, wall_p, _] = &mut sets;
            let view = self.pressure_view(&self.v_star);
            pressure::smooth_warm_start(&view, self.kernel.w_zero(), p, wall_p);
        }
        let (stats, [p, wall_p, solid_p]) =
            self.run_pressure_solve(dt, pressure::Target::Density, sets);
        self.fluid.pressure = p;
        self.boundary.pressure = wall_p;
        self.solid.pressure = solid_p;
        stats
    }

    /// One pressure solve for `target` with the pressure sets `[fluid, walls, skeletons]` (warm starts, moved out
    /// of the state because the solve writes them while it reads the rest), on the velocities `v*` (density solve)
    /// or `v` (divergence solve). Leaves the fluid's pressure accelerations in `self.accel` and returns the
    /// solved sets.
    fn run_pressure_solve(
        &mut self,
        dt: Real,
        target: pressure::Target,
        mut sets: [Vec<Real>; 3],
    ) -> (pressure::PressureStats, [Vec<Real>; 3]) {
        let mut work = std::mem::take(&mut self.pressure_work);
        let mut accel = std::mem::take(&mut self.accel);
        accel.resize(self.fluid.len(), Vector::<D>::zeros());
        let velocity = match target {
            pressure::Target::Density => &self.v_star,
            pressure::Target::Divergence { .. } => &self.fluid.velocity,
        };
        let [p, wall_p, solid_p] = &mut sets;
        let stats = pressure::solve(
            &self.pressure_view(velocity),
            dt,
            &self.settings.pressure,
            target,
            &mut work,
            p,
            wall_p,
            solid_p,
            &mut accel,
        );
        self.pressure_work = work;
        self.accel = accel;
        (stats, sets)
    }

    /// What the fluid does to each porous body after the pressure solve: absorbed volume, saturation, Eq. 17
    /// buoyancy and the drag and adhesion of the velocity solve.
    ///
    /// A fluid particle is inside a rigid body if it lies in the body's shape moved with it; inside an elastic
    /// body if the point it maps to in the rest configuration, `X_k + F_k⁻¹ (x − x_k)` through its nearest elastic
    /// particle `k` of that body within `H`, lies in the body's shape.
    fn body_stats(&self) -> Vec<BodyStats> {
        let n = self.bodies.len();
        let body = &self.solid.body;
        let buoyancy = bodies::sum_per_body(&self.solid_pressure_force, body, n);
        let drag = bodies::sum_per_body(&self.solid_drag_force, body, n);
        let adhesion = bodies::sum_per_body(&self.solid_adhesion_force, body, n);
        let rho0 = self.settings.rest_density;
        let components = |v: &Vector<D>| v.iter().copied().collect::<Vec<Real>>();
        // Elastic bodies: per elastic particle F⁻¹ and det F.
        let deformation: Option<(Vec<Matrix<D>>, Vec<Real>)> = self.elastic.as_ref().map(|e| {
            let f = e.deformation_gradients(&self.solid);
            let j = f.iter().map(elasticity::determinant).collect();
            let inv = f
                .iter()
                .map(|f| f.try_inverse().unwrap_or(Matrix::<D>::identity()))
                .collect();
            (inv, j)
        });
        self.bodies
            .iter()
            .enumerate()
            .map(|(b, shape_body)| {
                let rigid = self.rigid.iter().find(|(k, _)| *k == b).map(|(_, r)| r);
                let elastic = self
                    .elastic
                    .as_ref()
                    .zip(deformation.as_ref())
                    .filter(|(e, _)| e.index.iter().any(|&k| body[k] as usize == b));
                let inside = |i: usize| -> bool {
                    let x = self.fluid.position[i];
                    match elastic {
                        Some((e, (inv, _))) => {
                            let nearest = self
                                .fluid_solid
                                .of(i)
                                .iter()
                                .map(|&k| k as usize)
                                .filter(|&k| body[k] as usize == b)
                                .min_by(|&k, &l| {
                                    let (a, c) = (&self.solid.position[k], &self.solid.position[l]);
                                    (x - a).norm_squared().total_cmp(&(x - c).norm_squared())
                                });
                            nearest.is_some_and(|k| {
                                let ei = e.elastic_index(k).expect("a particle of an elastic body");
                                let rest =
                                    e.rest_position(ei) + inv[ei] * (x - self.solid.position[k]);
                                shape_body.shape.contains(&rest)
                            })
                        }
                        None => shape_body
                            .shape
                            .contains(&rigid.map_or(x, |r| r.to_initial_frame(&x))),
                    }
                };
                // A deterministic sum: the absorbed volume is the same to the last digit run to run.
                let absorbed = sum_deterministic(self.fluid.len(), |i| {
                    if inside(i) {
                        self.fluid.mass[i] / rho0
                    } else {
                        0.0
                    }
                });
                let (solid_volume, pore_volume) = match elastic {
                    Some((e, (_, j))) => (0..self.solid.len())
                        .filter(|&k| body[k] as usize == b)
                        .fold((0.0, 0.0), |(s, p), k| {
                            let jk = j[e.elastic_index(k).expect("elastic")];
                            let v = self.solid.volume[k];
                            let skeleton = 1.0 - self.solid.porosity[k];
                            (s + jk * v, p + (jk - skeleton).max(0.0) * v)
                        }),
                    None => (shape_body.volume, shape_body.porosity * shape_body.volume),
                };
                let (sum, count) = body
                    .iter()
                    .zip(&self.solid.saturation)
                    .filter(|(&k, _)| k as usize == b)
                    .fold((0.0, 0usize), |(s, n), (_, &x)| (s + x, n + 1));
                let (center, velocity) = match rigid {
                    Some(r) => (r.center, r.velocity),
                    None => {
                        let x: Vec<&Vector<D>> = body
                            .iter()
                            .zip(&self.solid.position)
                            .filter(|(&k, _)| k as usize == b)
                            .map(|(_, x)| x)
                            .collect();
                        let c = x.iter().copied().sum::<Vector<D>>() / x.len().max(1) as Real;
                        (c, Vector::<D>::zeros())
                    }
                };
                BodyStats {
                    absorbed_volume: absorbed,
                    solid_volume,
                    pore_volume,
                    saturation_mean: sum / count.max(1) as Real,
                    buoyancy: components(&buoyancy[b]),
                    drag: components(&drag[b]),
                    adhesion: components(&adhesion[b]),
                    center: components(&center),
                    velocity: components(&velocity),
                }
            })
            .collect()
    }

    /// Moves the rigid bodies by one step under gravity and the fluid's forces on their particles, resolves their
    /// contact with the walls and with each other, and writes their particles' positions and velocities (see
    /// [`crate::bodies`]).
    fn move_rigid_bodies(&mut self, walls: &[ContactWall<D>], dt: Real) {
        let g = self.settings.gravity;
        let r = self.settings.particle_radius;
        for (_, body) in &mut self.rigid {
            let range = body.first..body.first + body.len();
            let forces: Vec<Vector<D>> = range
                .clone()
                .map(|k| {
                    self.solid_pressure_force[k]
                        + self.solid_drag_force[k]
                        + self.solid_adhesion_force[k]
                })
                .collect();
            let total = forces.iter().sum::<Vector<D>>() + g * body.mass;
            body.step(
                total,
                &self.solid.position[range.clone()],
                &forces,
                &self.solid_damping[range.clone()],
                walls,
                r,
                dt,
            );
        }
        if self.rigid.len() > 1 {
            let mut bodies: Vec<&mut RigidBody<D>> =
                self.rigid.iter_mut().map(|(_, b)| b).collect();
            resolve_body_contacts(&mut bodies, walls, r);
        }
        for (_, body) in &self.rigid {
            let range = body.first..body.first + body.len();
            let (x, v) = (
                &mut self.solid.position[range.clone()],
                &mut self.solid.velocity[range],
            );
            body.place(x, v);
        }
    }

    /// Ends the elastic bodies' step (see [`ElasticBodies::finish`]), with drag and adhesion as forces when the
    /// coupling is explicit (implicit coupling has them in the system).
    fn move_elastic_bodies(&mut self, walls: &[ContactWall<D>], dt: Real) {
        let Some(elastic) = self.elastic.as_mut() else {
            return;
        };
        let explicit = (self.settings.coupling == Coupling::Explicit).then(|| {
            (0..self.solid.len())
                .map(|k| self.solid_drag_force[k] + self.solid_adhesion_force[k])
                .collect::<Vec<_>>()
        });
        elastic.finish(
            &mut self.solid,
            explicit.as_deref(),
            walls,
            self.settings.particle_radius,
            dt,
        );
    }

    /// True if some porous body moves (rigid or elastic): the solid grid follows it every step.
    fn solids_move(&self) -> bool {
        !self.rigid.is_empty() || self.elastic.is_some()
    }

    /// The elastic bodies, if any.
    pub fn elastic(&self) -> Option<&ElasticBodies<D>> {
        self.elastic.as_ref()
    }

    /// The fluid state the pressure solve reads, with fluid velocities `velocity`.
    fn pressure_view<'a>(&'a self, velocity: &'a [Vector<D>]) -> pressure::FluidView<'a, D> {
        pressure::FluidView {
            mass: &self.fluid.mass,
            density: &self.fluid.density,
            velocity,
            fluid: &self.fluid_fluid,
            walls: pressure::StaticSamples {
                from_fluid: &self.fluid_boundary,
                to_fluid: &self.boundary_fluid,
                volume: &self.boundary.volume,
                velocity: (!self.moving_walls.is_empty()).then_some(&self.boundary.velocity[..]),
                eligible: None,
            },
            solids: pressure::StaticSamples {
                from_fluid: &self.fluid_solid,
                to_fluid: &self.solid_fluid,
                volume: &self.skeleton_volume,
                velocity: Some(&self.solid.velocity),
                eligible: Some(&self.solid_saturated),
            },
            rest_density: self.settings.rest_density,
        }
    }

    /// Part 6: symplectic Euler.
    fn integrate(&mut self, dt: Real) {
        use rayon::prelude::*;
        let (v_star, accel) = (&self.v_star, &self.accel);
        self.fluid
            .velocity
            .par_iter_mut()
            .zip(self.fluid.position.par_iter_mut())
            .enumerate()
            .for_each(|(i, (v, x))| {
                *v = v_star[i] + accel[i] * dt;
                *x += *v * dt;
            });
    }

    /// Whether the clock has reached `end` (within half a step: the step after would overshoot it more).
    pub fn reached(&self, end: Real) -> bool {
        self.time >= end - 0.5 * self.next_dt()
    }

    /// Runs the scene's settling phase ([`Settle`]) if it has one and it has not run yet: steps for `settle.time`
    /// seconds with the fluid viscosity `settle.viscosity`, then restores the scene's viscosity and resets the
    /// clock and the step count to zero. Everything else carries over (positions, velocities, pressures as warm
    /// starts). Run by [`crate::run::run`] before the observers start; `Ok(None)` when there is nothing to settle.
    pub fn settle(&mut self) -> Result<Option<SettleReport>, SimError> {
        self.settle_unless(|| false)
    }

    /// [`settle`](Self::settle) that checks `stop` before every step and ends the phase early when it says so
    /// (the report's `completed` is then false).
    pub fn settle_unless(
        &mut self,
        stop: impl Fn() -> bool,
    ) -> Result<Option<SettleReport>, SimError> {
        let Some(settle) = self.settings.settle.take() else {
            return Ok(None);
        };
        let viscosity = std::mem::replace(&mut self.settings.viscosity, settle.viscosity);
        let mut peak: Real = 0.0;
        let mut last = None;
        let mut completed = true;
        let result = loop {
            if self.reached(settle.time) {
                break Ok(());
            }
            if stop() {
                completed = false;
                break Ok(());
            }
            match self.step() {
                Ok(stats) => {
                    peak = peak.max(stats.kinetic_energy);
                    last = Some(stats);
                }
                Err(mut e) => {
                    let SimError::Unstable { reason, .. } = &mut e;
                    reason.push_str(", while settling (before t = 0)");
                    break Err(e);
                }
            }
        };
        self.settings.viscosity = viscosity;
        result?;
        let report = SettleReport {
            settle,
            steps: self.step,
            max_speed: last.as_ref().map_or(0.0, |s| s.max_speed),
            kinetic_energy: last.as_ref().map_or(0.0, |s| s.kinetic_energy),
            peak_kinetic_energy: peak,
            completed,
        };
        if completed {
            self.time = 0.0;
            self.step = 0;
        }
        Ok(Some(report))
    }

    /// Advances the simulation by one time step.
    pub fn step(&mut self) -> Result<StepStats, SimError> {
        on_pool(|| self.step_on_pool())
    }

    fn step_on_pool(&mut self) -> Result<StepStats, SimError> {
        let t0 = Instant::now();
        self.porous_ms = 0.0;
        self.elastic_ms = 0.0;
        let dt = self.next_dt();
        self.move_walls(dt);
        self.update_neighbors();
        let t1 = Instant::now();
        self.update_densities();
        let t2 = Instant::now();
        let divergence = self.solve_divergence(dt);
        let t2v = Instant::now();
        let velocity = self.solve_velocities(dt);
        let t3s = Instant::now();
        let skeleton = self.elastic.as_mut().map(|e| {
            e.solve_skeleton_pressure(
                &mut self.solid,
                &self.solid_solid,
                self.kernel.w_zero(),
                &self.settings.pressure,
                dt,
            )
        });
        let t3 = Instant::now();
        let pressure = self.solve_pressure(dt);
        let t4 = Instant::now();
        let bodies = if self.has_solids() {
            let mut forces = std::mem::take(&mut self.solid_pressure_force);
            forces.resize(self.solid.len(), Vector::<D>::zeros());
            pressure::skeleton_forces(
                &self.pressure_view(&self.fluid.velocity),
                &self.fluid.pressure,
                &self.solid.pressure,
                &mut forces,
            );
            self.solid_pressure_force = forces;
            let b = self.body_stats();
            self.porous_ms += ms_since(t4);
            b
        } else {
            Vec::new()
        };
        self.integrate(dt);
        if self.solids_move() {
            let mut walls = ContactWall::at_end_of_step(&self.walls, self.time, dt);
            walls.extend(self.fixed_body_boxes.iter().map(|b| ContactWall {
                shape: ContactShape::Obstacle(b.clone()),
                velocity: Vector::<D>::zeros(),
            }));
            if !self.rigid.is_empty() {
                self.move_rigid_bodies(&walls, dt);
            }
            let t = Instant::now();
            self.move_elastic_bodies(&walls, dt);
            self.elastic_ms += ms_since(t);
        }
        if !self.sources.is_empty() {
            self.sources.drain(&mut self.fluid);
            self.sources
                .refill(&mut self.fluid, &mut self.next_fluid_id);
        }
        self.step += 1;
        self.time += dt;
        let (v, m) = (&self.fluid.velocity, &self.fluid.mass);
        let kinetic_energy = sum_deterministic(v.len(), |i| 0.5 * m[i] * v[i].norm_squared())
            + self
                .rigid
                .iter()
                .map(|(_, b)| b.kinetic_energy())
                .sum::<Real>()
            + self
                .elastic
                .as_ref()
                .map_or(0.0, |e| e.kinetic_energy(&self.solid));
        let sv = &self.solid.velocity;
        let max_speed = max_deterministic(v.len(), |i| v[i].norm())
            .max(max_deterministic(sv.len(), |k| sv[k].norm()));
        self.check_stability(max_speed)?;
        self.check_finite(kinetic_energy, &pressure, velocity.as_ref())?;
        let t5 = Instant::now();
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        Ok(StepStats {
            step: self.step,
            time: self.time,
            dt,
            pressure,
            divergence,
            velocity,
            kinetic_energy,
            max_speed,
            absorbed_volume: bodies.iter().map(|b| b.absorbed_volume).sum(),
            saturation_mean: if self.solid.is_empty() {
                0.0
            } else {
                sum_deterministic(self.solid.len(), |k| self.solid.saturation[k])
                    / self.solid.len() as Real
            },
            bodies,
            skeleton,
            fluid_particles: self.fluid.len(),
            inflow_volume: self.sources.added_volume,
            drained_volume: self.sources.drained_volume,
            timing: StepTiming {
                neighbors_ms: ms(t0, t1),
                density_ms: ms(t1, t2),
                velocity_ms: ms(t2v, t3s),
                skeleton_ms: ms(t3s, t3),
                pressure_ms: ms(t2, t2v) + ms(t3, t4),
                integrate_ms: ms(t4, t5),
                porous_ms: self.porous_ms,
                elastic_ms: self.elastic_ms,
                total_ms: ms(t0, t5),
            },
        })
    }

    /// Ends the run on the first NaN or infinity in a particle field or a solver residual (the speed check does
    /// not see NaN: `max` skips it). Each field's sum is one cheap pass; only when a sum is not finite is the first
    /// offending particle searched for, to name it.
    fn check_finite(
        &self,
        kinetic_energy: Real,
        pressure: &pressure::PressureStats,
        velocity: Option<&implicit::CgStats>,
    ) -> Result<(), SimError> {
        let (f, s) = (&self.fluid, &self.solid);
        let vector_ok = |x: &Vector<D>| x.iter().all(|c| c.is_finite());
        // (quantity, whether it is a fluid field, particle count, whether particle i's value is finite)
        type Field<'a> = (&'static str, bool, usize, &'a dyn Fn(usize) -> bool);
        let fields: [Field; 8] = [
            ("fluid position", true, f.len(), &|i| {
                vector_ok(&f.position[i])
            }),
            ("fluid velocity", true, f.len(), &|i| {
                vector_ok(&f.velocity[i])
            }),
            ("fluid density", true, f.len(), &|i| {
                f.density[i].is_finite()
            }),
            ("fluid pressure", true, f.len(), &|i| {
                f.pressure[i].is_finite()
            }),
            ("solid position", false, s.len(), &|k| {
                vector_ok(&s.position[k])
            }),
            ("solid velocity", false, s.len(), &|k| {
                vector_ok(&s.velocity[k])
            }),
            ("solid saturation", false, s.len(), &|k| {
                s.saturation[k].is_finite()
            }),
            ("skeleton pressure", false, s.len(), &|k| {
                s.pressure[k].is_finite()
            }),
        ];
        let cheap = kinetic_energy.is_finite()
            && sum_deterministic(f.len(), |i| f.density[i] + f.pressure[i]).is_finite()
            && sum_deterministic(s.len(), |k| {
                s.position[k].sum() + s.saturation[k] + s.pressure[k]
            })
            .is_finite()
            && sum_deterministic(f.len(), |i| f.position[i].sum()).is_finite();
        if !cheap {
            for (what, fluid, n, ok) in fields {
                if let Some(i) = (0..n).find(|&i| !ok(i)) {
                    let (id, x) = if fluid {
                        (f.id[i], f.position[i])
                    } else {
                        (s.id[i], s.position[i])
                    };
                    return Err(SimError::Unstable {
                        step: self.step,
                        time: self.time,
                        reason: format!("non-finite {what} (NaN or infinity)"),
                        id,
                        position: x.iter().copied().collect(),
                    });
                }
            }
        }
        let residuals = [
            ("pressure solve's density error", pressure.density_error_avg),
            (
                "pressure solve's wall density error",
                pressure.wall_error_avg,
            ),
            (
                "implicit velocity solve's residual",
                velocity.map_or(0.0, |c| c.residual),
            ),
        ];
        if let Some((what, value)) = residuals.into_iter().find(|(_, r)| !r.is_finite()) {
            return Err(SimError::Unstable {
                step: self.step,
                time: self.time,
                reason: format!("non-finite {what} ({value})"),
                id: f.id.first().or(s.id.first()).copied().unwrap_or(0),
                position: Vec::new(),
            });
        }
        Ok(())
    }

    fn check_stability(&self, max_speed: Real) -> Result<(), SimError> {
        if max_speed.is_finite() && max_speed <= self.settings.runaway_speed {
            return Ok(());
        }
        let limit = self.settings.runaway_speed;
        let bad = |x: &Vector<D>, v: &Vector<D>| {
            !x.iter().all(|c| c.is_finite()) || !v.iter().all(|c| c.is_finite()) || v.norm() > limit
        };
        let (f, s) = (&self.fluid, &self.solid);
        let (what, id, x, v) = match (0..f.len()).find(|&i| bad(&f.position[i], &f.velocity[i])) {
            Some(i) => ("", f.id[i], f.position[i], f.velocity[i]),
            None => match (0..s.len()).find(|&k| bad(&s.position[k], &s.velocity[k])) {
                Some(k) => ("solid ", s.id[k], s.position[k], s.velocity[k]),
                None => (
                    "",
                    f.id.first().copied().unwrap_or(0),
                    Vector::<D>::zeros(),
                    Vector::<D>::zeros(),
                ),
            },
        };
        let speed = v.norm();
        let reason = if speed.is_finite() && x.iter().all(|c| c.is_finite()) {
            format!("{what}speed {speed:.3e} m/s exceeds the runaway limit {limit:.3e} m/s")
        } else {
            format!("non-finite {what}position or velocity (NaN/inf)")
        };
        Err(SimError::Unstable {
            step: self.step,
            time: self.time,
            reason,
            id,
            position: x.iter().copied().collect(),
        })
    }
}

/// The term `build` gives (`None` if the scene does not need it), its building time noted in `log` under its name.
fn assembled<const D: usize, T: implicit::VelocityTerm<D>>(
    log: &mut Vec<(&'static str, Real)>,
    build: impl FnOnce() -> Option<T>,
) -> Option<T> {
    let start = Instant::now();
    let term = build();
    if let Some(t) = &term {
        log.push((t.name(), ms_since(start)));
    }
    term
}

/// `value` of each solid particle's body if the body is elastic, else 0.
fn per_elastic_particle<const D: usize>(
    scene: &Scene,
    solid: &SolidParticles<D>,
    value: impl Fn(&scene::PorousBody) -> Real,
) -> Vec<Real> {
    solid
        .body
        .iter()
        .map(|&b| {
            let body = &scene.porous_bodies[b as usize];
            if body.kind == BodyKind::Elastic {
                value(body)
            } else {
                0.0
            }
        })
        .collect()
}

/// The elastic bodies of `scene` (`None` if it has none): Lamé parameters from `youngs_modulus` and
/// `poisson_ratio` (default 0.3), pinned particles inside each body's `pinned` box.
fn elastic_bodies<const D: usize>(
    scene: &Scene,
    solid: &SolidParticles<D>,
    kernel: &CubicSpline<D>,
) -> Option<ElasticBodies<D>> {
    let mut index = Vec::new();
    let mut lame = Vec::new();
    let mut held = Vec::new();
    let mut response = Vec::new();
    let mut hourglass = Vec::new();
    let mut rest_density = Vec::new();
    for (k, &b) in solid.body.iter().enumerate() {
        let body = &scene.porous_bodies[b as usize];
        if body.kind != BodyKind::Elastic {
            continue;
        }
        index.push(k);
        response.push(SaturationResponse {
            bloating: body.bloating,
            stiffness_change_lambda: body.stiffness_change_lambda,
            stiffness_change_mu: body.stiffness_change_mu,
        });
        hourglass.push(body.hourglass_control.unwrap_or(DEFAULT_HOURGLASS_CONTROL));
        // Compressible pores: the skeleton material's own density ρ_s⁰ is the limit; incompressible pores: the
        // rest bulk density (1 − φ) ρ_s⁰ = m/V.
        rest_density.push(if body.compressible_pores.unwrap_or(true) {
            body.solid_density
        } else {
            solid.mass[k] / solid.volume[k]
        });
        lame.push(Lame::from_young_poisson(
            body.youngs_modulus.unwrap_or(0.0),
            body.poisson_ratio.unwrap_or(0.3),
        ));
        let x = solid.position[k];
        held.push(
            body.pinned.as_ref().is_some_and(|p| {
                (0..D).all(|d| x[d] >= p.min[d] - 1e-9 && x[d] <= p.max[d] + 1e-9)
            }),
        );
    }
    (!index.is_empty()).then(|| {
        let mut e = ElasticBodies::new(solid, index, &lame, held, rest_density, kernel);
        e.set_response(response);
        e.set_hourglass(hourglass);
        e
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    const SCENE: &str = r#"{"dim":2,"particle_radius":0.02,"end_time":0.1,
        "fluid_blocks":[{"min":[0,0],"max":[0.2,0.2]}],
        "boundaries":[{"tank":{"min":[0,0],"max":[0.4,0.4],"open_top":true}}]}"#;

    fn poisoned(poison: impl Fn(&mut Simulation<2>)) -> String {
        let mut sim = Simulation::<2>::from_scene(&Scene::from_json(SCENE).unwrap()).unwrap();
        sim.step().unwrap();
        poison(&mut sim);
        match sim.step() {
            Ok(s) => panic!("a NaN went unnoticed: kinetic energy {}", s.kinetic_energy),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_nan_anywhere_ends_the_step_with_the_quantity_named() {
        let message = poisoned(|sim| sim.fluid.velocity[5].x = Real::NAN);
        assert!(message.contains("non-finite"), "{message}");
        let message = poisoned(|sim| sim.fluid.mass[7] = Real::NAN);
        assert!(message.contains("non-finite fluid"), "{message}");
        let message = poisoned(|sim| sim.fluid.position[2].y = Real::INFINITY);
        assert!(message.contains("non-finite"), "{message}");
    }
}
