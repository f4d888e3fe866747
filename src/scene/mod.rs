//! The JSON scene format: what a user writes to describe a simulation.
//!
//! Every struct denies unknown fields, so a misspelt key is an error naming the key rather than a silently ignored
//! setting. [`Scene::from_json`] parses and validates; [`Scene::validate`] checks every value against its allowed
//! range and reports the first violation with the field's path (for example `fluid_blocks[1].max`).
//!
//! ```
//! let scene = porous_sph::scene::Scene::from_json(r#"{
//!     "dim": 2, "particle_radius": 0.01, "end_time": 0.1,
//!     "fluid_blocks": [{"min": [0.0, 0.0], "max": [0.2, 0.2]}],
//!     "boundaries": [{"tank": {"min": [0.0, 0.0], "max": [0.5, 0.4]}}]
//! }"#).unwrap();
//! assert_eq!(scene.dim, 2);
//! ```

mod footprint;
pub mod paper;
mod placement;
mod sampling;
mod validate;

pub use footprint::{available_memory, parse_memory, peak_resident_memory, Footprint, BASE_BYTES};
pub use placement::{overlapping_bodies, unsupported};
pub use sampling::{
    fluid_block_gaps, fluid_volume, hexagonal_sites, hexagonal_spacing, lattice_count,
    lattice_volume, pore_lattice_sum, sample_boundaries, sample_fluid, sample_solids, wall_offset,
    FluidSample, SolidSample, BOUNDARY_LAYERS,
};

use crate::math::Real;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors in a scene: unreadable, malformed, or a value outside its allowed range.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Malformed JSON, a missing or unknown field, or a value of the wrong type, at `path` (e.g.
    /// `porous_bodies[0].kind`; `.` for the whole document).
    #[error("malformed scene at `{path}`: {source}")]
    Parse {
        /// Where in the document.
        path: String,
        /// The cause.
        source: serde_json::Error,
    },
    /// A value outside its allowed range.
    #[error("scene field `{field}`: {message}")]
    Invalid {
        /// Path of the field, e.g. `fluid_blocks[0].min`.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

impl SceneError {
    pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// A complete simulation description.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Space dimension, 2 or 3.
    pub dim: usize,
    /// Particle radius `r` in metres; spacing is `2r`, kernel support `H = 4r`.
    pub particle_radius: Real,
    /// Gravity in m/s², `dim` components. Default: −9.81 along the last axis.
    #[serde(default)]
    pub gravity: Option<Vec<Real>>,
    /// Simulated time at which the run ends, in seconds.
    pub end_time: Real,
    /// Fixed or CFL-adaptive time step.
    #[serde(default)]
    pub time_step: TimeStep,
    /// Fluid material.
    #[serde(default)]
    pub fluid: FluidMaterial,
    /// Pressure solver (IISPH) settings.
    #[serde(default)]
    pub pressure_solver: PressureSolverSettings,
    /// Implicit velocity (viscosity and coupling) solver settings.
    #[serde(default)]
    pub velocity_solver: VelocitySolverSettings,
    /// The lattice fluid blocks and walls are sampled on: `square` (the default; cubic in 3D) or `hexagonal` (2D).
    #[serde(default)]
    pub lattice: Lattice,
    /// Rectangular blocks filled with fluid particles.
    #[serde(default)]
    pub fluid_blocks: Vec<FluidBlock>,
    /// Static walls and containers.
    #[serde(default)]
    pub boundaries: Vec<Boundary>,
    /// Porous solid bodies (MODEL.md Sec. 3.1), overlapping with the fluid; none means a fluid-only scene.
    #[serde(default)]
    pub porous_bodies: Vec<PorousBody>,
    /// How the fluid–solid coupling forces (drag, adhesion) enter the step.
    #[serde(default)]
    pub coupling: Coupling,
    /// Regions kept filled with fluid up to a free-surface height: constant-head reservoirs (see `sources`).
    #[serde(default)]
    pub inflows: Vec<Inflow>,
    /// Boxes where fluid leaves the scene: drains (see `sources`).
    #[serde(default)]
    pub drains: Vec<BoxShape>,
    /// A settling phase at a high viscosity that brings the sampled state to rest before `t = 0` (default none).
    #[serde(default)]
    pub settle: Option<Settle>,
    /// Stability guard.
    #[serde(default)]
    pub stability: StabilitySettings,
    /// What is written and how often.
    #[serde(default)]
    pub output: OutputSettings,
}

/// The sampling lattice of fluid blocks and walls (`scene::sampling`).
///
/// **Why a choice.** For the cubic spline at `H = 4r` the square and cubic lattices are unstable equilibria of
/// water under pressure and the 2D hexagonal lattice is stable (`tests/lattice_stability.rs`): water sampled on a
/// square lattice rearranges into a disordered packing under its own weight, and on a disordered packing each
/// particle's pressure differs from the hydrostatic law by a few percent of `ρ g L` (the symmetric pressure
/// gradient is not zeroth-order consistent there, so each particle needs its own pressure to balance). Water
/// sampled on the hexagonal lattice keeps its lattice below the free surface: measured in the quick
/// `water_column_study` (r = 1 cm, 8 s of settling, 1 s at rest, tolerance 1e-7), per-particle pressure RMS
/// 2.0 % of `ρ g L` (1.4 % with `pressure_solver.smooth_warm_start`) against 5.6 % (5.4 %) from the square lattice.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Lattice {
    /// Spacing `2r` along every axis, starting `r` inside each shape; walls with Akinci volumes (the default).
    #[default]
    Square,
    /// 2D only: rows `2r (√3/2)^{1/2}` apart, `2r (2/√3)^{1/2}` between neighbours in a row (the square lattice's
    /// area per particle), alternate rows offset by half a spacing; one lattice fixed in space for the fluid and the
    /// walls, whose samples get the fluid's volume (see `scene::sampling`). Not yet for porous bodies or inflows.
    Hexagonal,
}

/// A settling phase before the run (our addition, not in the paper). The sampling lattice is not where water
/// rests: for the cubic spline at `H = 4r` the compressed square lattice is an unstable equilibrium (the analysis
/// is in `tests/lattice_stability.rs`), so under its weight the fluid rearranges into a packing of its own, and at
/// water's viscosity the energy this releases takes hundreds of seconds to dissipate. With `settle` the simulation first
/// runs `time` seconds with the fluid viscosity `viscosity` in place of the scene's, then restores it and resets
/// the clock to `t = 0`: outputs start at the settled state, with its pressures as the first solve's warm start.
/// A strong viscosity damps the grid-scale rearrangement as fast as it grows (for `μ = 1 Pa·s` at `r = 1 cm`,
/// `ν (π/2r)² ≈ 25 /s` against a growth rate of about 38 /s at the bottom of a 0.3 m column) and lets the
/// packing find a stable arrangement; measured in `tests/physics.rs`, a box settled at 1 Pa·s for 12 s (2D) or
/// 40 s (3D, where the rearrangement takes longer) then stays at rest at 0.01 Pa·s. Only the fluid relaxes, so
/// scenes whose walls, bodies or sources move or change with time are rejected (`Scene::validate`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Settle {
    /// Seconds of settling (> 0).
    pub time: Real,
    /// Dynamic viscosity in Pa·s during settling (> 0, default 1).
    #[serde(default = "Settle::default_viscosity")]
    pub viscosity: Real,
}

impl Settle {
    fn default_viscosity() -> Real {
        1.0
    }
}

/// How the time step is chosen.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TimeStep {
    /// A fixed step in seconds: `{"fixed": 0.001}`.
    Fixed(Real),
    /// `Δt = number · 2r / v_max`, clamped to `[min_dt, max_dt]`: `{"cfl": {"number": 0.4, ...}}`.
    Cfl {
        /// CFL number, in (0, 1].
        number: Real,
        /// Smallest allowed step in seconds.
        min_dt: Real,
        /// Largest allowed step in seconds.
        max_dt: Real,
    },
}

impl Default for TimeStep {
    fn default() -> Self {
        TimeStep::Fixed(1e-3)
    }
}

/// Fluid material parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FluidMaterial {
    /// Rest density `ρ_f⁰` in kg/m³.
    pub rest_density: Real,
    /// Dynamic viscosity `μ` in Pa·s (Eq. 18); 0 switches the viscosity term off.
    pub viscosity: Real,
}

impl Default for FluidMaterial {
    fn default() -> Self {
        Self {
            rest_density: 1000.0,
            viscosity: 0.01,
        }
    }
}

/// IISPH settings (Ihmsen et al. 2014, MODEL.md Sec. 3.2).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PressureSolverSettings {
    /// Average relative density error at which the solve stops (default 0.05 %).
    pub tolerance: Real,
    /// Minimum number of Jacobi iterations.
    pub min_iterations: usize,
    /// Maximum number of Jacobi iterations.
    pub max_iterations: usize,
    /// Jacobi relaxation factor ω.
    pub omega: Real,
    /// Largest compression, as a fraction of the rest density, that one solve removes from a particle's current
    /// density (default 2 %; see `model::pressure`): a particle that starts a step compressed by more (an overlap
    /// at the start, an inflow's new particle) is relaxed over several steps instead of being pushed out at
    /// `δ · 2r / Δt` in one.
    pub max_correction: Real,
    /// Average relative density change per step, `Δt |Dρ/Dt| / ρ⁰`, at which the divergence-free solve stops
    /// (DFSPH, Bender & Koschier 2015; see `Simulation::solve_divergence`). Absent (the default): no divergence
    /// solve. It keeps resting water quiet at the default density tolerance; it costs more Jacobi iterations.
    pub divergence_tolerance: Option<Real>,
    /// Start each density solve from the Shepard average of the last step's pressures instead of the pressures
    /// themselves (default off; see `model::pressure::smooth_warm_start`). It keeps the pressure field free of
    /// the particle-to-particle alternation that relaxed Jacobi accumulates on regular lattices, and there it
    /// saves iterations; on a disordered packing it costs iterations (the solve rebuilds what it takes out).
    pub smooth_warm_start: bool,
}

impl Default for PressureSolverSettings {
    fn default() -> Self {
        Self {
            tolerance: 5e-4,
            min_iterations: 2,
            max_iterations: 100,
            omega: 0.5,
            max_correction: 0.02,
            divergence_tolerance: None,
            smooth_warm_start: false,
        }
    }
}

/// Conjugate-gradient settings of the implicit velocity system (Eq. 23).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VelocitySolverSettings {
    /// Relative residual `‖r‖ / ‖b‖` at which CG stops.
    pub tolerance: Real,
    /// Maximum number of CG iterations.
    pub max_iterations: usize,
}

impl Default for VelocitySolverSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-4,
            max_iterations: 100,
        }
    }
}

/// An axis-aligned block of fluid, sampled on a lattice of spacing `2r` starting `r` inside `min`.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    /// Lower corner in metres.
    pub min: Vec<Real>,
    /// Upper corner in metres.
    pub max: Vec<Real>,
    /// Initial velocity in m/s (default at rest).
    #[serde(default)]
    pub velocity: Option<Vec<Real>>,
    /// Random perturbation of the initial velocity in m/s (default none): every component of every particle's
    /// velocity gets an independent uniform value in `[−a, a]`, from a generator seeded by the block's index, so
    /// the same scene always starts the same way. A stress test of the solver (`stability_study`).
    #[serde(default)]
    pub velocity_noise: Option<Real>,
    /// Keep the block's particles that lie inside porous bodies (by default they are left out). The fluid then
    /// starts overlapping the solid, its pores overfilled about `1/φ` times: a stress test of the start-up.
    #[serde(default)]
    pub overlap_bodies: bool,
}

/// A static wall shape, sampled as [`BOUNDARY_LAYERS`] layers of boundary particles.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Boundary {
    /// A container whose inner faces are the box `[min, max]`; the walls lie outside it.
    Tank(TankShape),
    /// A solid obstacle filling `[min, max]` (walls sampled inside it); fluid stays outside.
    Box(BoxShape),
    /// A solid obstacle like `box` that moves along a prescribed path (a kinematic boundary, e.g. a plate that
    /// squeezes a sponge): it fills `[min + o(t), max + o(t)]` with the offset `o(t)` of its path.
    MovingBox(MovingBox),
}

impl Boundary {
    /// The region a solid obstacle fills at time `t` (`None` for tanks): a `box`, or a `moving_box` at its
    /// path's offset.
    pub fn obstacle_at(&self, t: Real) -> Option<BoxShape> {
        match self {
            Boundary::Tank(_) => None,
            Boundary::Box(b) => Some(b.clone()),
            Boundary::MovingBox(m) => Some(m.at(t)),
        }
    }
}

/// A box obstacle moving along `path` (see [`Boundary::MovingBox`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MovingBox {
    /// Lower corner at offset zero.
    pub min: Vec<Real>,
    /// Upper corner at offset zero.
    pub max: Vec<Real>,
    /// Keyframes of the offset, in increasing time (at least one). The offset is linear between keyframes and
    /// held before the first and after the last, so a constant velocity `v` from `t₀` to `t₁` is
    /// `[{"time": t₀, "offset": [0, …]}, {"time": t₁, "offset": v (t₁ − t₀)}]`.
    pub path: Vec<Keyframe>,
}

impl MovingBox {
    /// The offset of the path at time `t`, `D = min.len()` components.
    pub fn offset(&self, t: Real) -> Vec<Real> {
        let dim = self.min.len();
        let p = &self.path;
        let Some(first) = p.first() else {
            return vec![0.0; dim];
        };
        if t <= first.time {
            return first.offset.clone();
        }
        for w in p.windows(2) {
            if t <= w[1].time {
                let s = (t - w[0].time) / (w[1].time - w[0].time);
                return (0..dim)
                    .map(|d| w[0].offset[d] + s * (w[1].offset[d] - w[0].offset[d]))
                    .collect();
            }
        }
        p[p.len() - 1].offset.clone()
    }

    /// The box it fills at time `t`.
    pub fn at(&self, t: Real) -> BoxShape {
        let o = self.offset(t);
        BoxShape {
            min: self.min.iter().zip(&o).map(|(a, b)| a + b).collect(),
            max: self.max.iter().zip(&o).map(|(a, b)| a + b).collect(),
        }
    }
}

/// A point of a [`MovingBox`]'s path.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Time in seconds.
    pub time: Real,
    /// Offset of the box from its `min`/`max` at this time, in metres.
    pub offset: Vec<Real>,
}

/// A constant-head inflow: fluid is added in the box `[min, max]` whenever its free surface there is below `level`
/// (see `sources`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Inflow {
    /// Lower corner of the region in metres.
    pub min: Vec<Real>,
    /// Upper corner of the region in metres.
    pub max: Vec<Real>,
    /// Height of the free surface to keep, in metres along the last axis (within `[min, max]`).
    pub level: Real,
}

/// A container.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TankShape {
    /// Inner lower corner.
    pub min: Vec<Real>,
    /// Inner upper corner.
    pub max: Vec<Real>,
    /// Leave the top (the face at `max` along the last axis) open.
    #[serde(default)]
    pub open_top: bool,
}

/// A solid obstacle.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Lower corner.
    pub min: Vec<Real>,
    /// Upper corner.
    pub max: Vec<Real>,
}

/// A region of space: the shape of a porous body.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// The axis-aligned box `[min, max]`.
    Box(BoxShape),
    /// A ball (a disc in 2D).
    Sphere {
        /// Centre in metres.
        center: Vec<Real>,
        /// Radius in metres.
        radius: Real,
    },
    /// A simple polygon in the plane of the first and the last axis (x–y in 2D, x–z in 3D), for example a dam's
    /// cross-section; in 3D a prism extruded over `extent` along the second axis.
    Polygon {
        /// Corners `[x, height]` in order (either orientation), at least 3.
        vertices: Vec<[Real; 2]>,
        /// 3D only: the range `[min, max]` along the second axis.
        #[serde(default)]
        extent: Option<[Real; 2]>,
    },
}

/// How a porous body moves.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BodyKind {
    /// Never moves (a dam, a filter): no solid velocities, no solid pressure solve.
    #[default]
    Fixed,
    /// Moves as one rigid body under gravity, the fluid's pressure, drag and adhesion forces, and contact with the
    /// container (see `bodies`).
    Rigid,
    /// Deforms under gravity and the fluid's forces by corotated linear elasticity (`model::elasticity`,
    /// Eq. 19–20) with `youngs_modulus` and `poisson_ratio`; particles inside `pinned` are held in place.
    Elastic,
}

/// A porous solid body (MODEL.md "Sampling and masses", Sec. 3.1–3.3).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PorousBody {
    /// The region the body fills; sampled on the fluid lattice (spacing `2r`).
    pub shape: Shape,
    /// Porosity `φ` in `[0, 1)`: the pore fraction of the body's volume.
    pub porosity: Real,
    /// Rest density `ρ_s⁰` of the solid material itself (without pores) in kg/m³.
    pub solid_density: Real,
    /// How the body moves.
    #[serde(default)]
    pub kind: BodyKind,
    /// Drag viscosity `μ_por` of Eq. 16 in Pa·s; 0 switches the drag term off.
    #[serde(default)]
    pub drag: Real,
    /// Capillary adhesion `α₀` of Eq. 13 (N/m per unit of `m W / ρ`, i.e. a stiffness per kernel weight); 0 switches
    /// the capillary term off.
    #[serde(default)]
    pub adhesion: Real,
    /// `β_cap` of Eq. 13 in [0, 1]: how much a saturated skeleton stops attracting (1: not at all when full).
    #[serde(default)]
    pub adhesion_falloff: Real,
    /// Start with the pores full of fluid at rest density (the pore fluid is sampled with the body).
    #[serde(default)]
    pub saturated: bool,
    /// Intrinsic permeability `k` in m², instead of `drag`: the solver picks the `μ_por` that gives Darcy's
    /// seepage for this `k` and the fluid's viscosity at the scene's resolution (`model::drag::drag_for_permeability`).
    #[serde(default)]
    pub permeability: Option<Real>,
    /// Capillary rise `Z*` in metres above the outer water level, instead of `adhesion`: the solver picks the `α₀`
    /// that gives it at the scene's resolution (`model::capillary::adhesion_for_rise`).
    #[serde(default)]
    pub capillary_rise: Option<Real>,
    /// Elastic bodies: Young's modulus `E` in Pa of the porous material as a whole (the skeleton with its pores).
    #[serde(default)]
    pub youngs_modulus: Option<Real>,
    /// Elastic bodies: Poisson's ratio `ν` in [0, 0.5) (default 0.3; in 2D the plane-strain value).
    #[serde(default)]
    pub poisson_ratio: Option<Real>,
    /// Elastic bodies: the body's particles inside this box are held in place (a clamp).
    #[serde(default)]
    pub pinned: Option<BoxShape>,
    /// Elastic bodies: `β_bloat` of Eq. 21, the linear swelling strain of the free body when saturated (0: none).
    #[serde(default)]
    pub bloating: Real,
    /// Elastic bodies: `ζ_λ` of Eq. 22, `λ(S) = (1 + ζ_λ S) λ` (clamped to ≥ 10⁻³ λ).
    #[serde(default)]
    pub stiffness_change_lambda: Real,
    /// Elastic bodies: `ζ_μ` of Eq. 22, `μ(S) = (1 + ζ_μ S) μ` (clamped to ≥ 10⁻³ μ).
    #[serde(default)]
    pub stiffness_change_mu: Real,
    /// Elastic bodies: hourglass control strength `α` in [0, 100] (default
    /// [`DEFAULT_HOURGLASS_CONTROL`](crate::model::elasticity::DEFAULT_HOURGLASS_CONTROL); 0 turns it off), the
    /// penalty on the non-affine part of the motion that keeps zero-energy modes out (`model::elasticity`).
    #[serde(default)]
    pub hourglass_control: Option<Real>,
    /// Elastic bodies: whether the pores may close under compression (a sponge, default `true`: the body's
    /// volume may fall to `(1 − φ)` of its rest volume, the skeleton material's own) or not (`false`: wood,
    /// compact soil; the body keeps its volume). Enforced by the skeleton pressure (Eq. 5 and 8,
    /// `model::skeleton_pressure`).
    #[serde(default)]
    pub compressible_pores: Option<bool>,
    /// Elastic bodies: kinematic viscosity `ν_s` of the skeleton in m²/s (default 0: none), internal damping of
    /// the body's deformation (`model::solid_friction`); rigid motions are not damped.
    #[serde(default)]
    pub skeleton_viscosity: Real,
    /// Elastic bodies: kinematic viscosity `ν_w` of the body's friction against the walls in m²/s (default 0:
    /// frictionless walls), viscous friction with the boundary samples within the kernel support
    /// (`model::solid_friction`).
    #[serde(default)]
    pub wall_friction: Real,
}

impl PorousBody {
    /// A fixed, dry body of `shape` with no drag, adhesion or elasticity: the defaults of every optional field.
    pub fn new(shape: Shape, porosity: Real, solid_density: Real) -> Self {
        Self {
            shape,
            porosity,
            solid_density,
            kind: BodyKind::Fixed,
            drag: 0.0,
            adhesion: 0.0,
            adhesion_falloff: 0.0,
            saturated: false,
            permeability: None,
            capillary_rise: None,
            youngs_modulus: None,
            poisson_ratio: None,
            pinned: None,
            bloating: 0.0,
            stiffness_change_lambda: 0.0,
            stiffness_change_mu: 0.0,
            hourglass_control: None,
            skeleton_viscosity: 0.0,
            wall_friction: 0.0,
            compressible_pores: None,
        }
    }
}

/// The treatment of the coupling forces (MODEL.md Sec. 3.3, Fig. 5).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Coupling {
    /// In the implicit velocity system of Eq. 23, with `v^{n+1}` (the paper's method).
    #[default]
    Implicit,
    /// Evaluated with `v^n` and added as an explicit force (kept for comparison; unstable for strong drag).
    Explicit,
}

/// When a run counts as unstable.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct StabilitySettings {
    /// Speed in m/s above which the run stops as unstable. Default: `20 √(|g| L)` with `L` the extent of the scene
    /// along gravity (free fall over the whole scene reaches only `√(2 |g| L)`).
    pub runaway_speed: Option<Real>,
}

/// Output settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSettings {
    /// Simulated seconds between particle frames in the recording.
    pub frame_interval: Real,
    /// Simulated seconds between particle snapshots in `particles.parquet`; `null` writes none.
    pub snapshot_interval: Option<Real>,
    /// Simulated seconds between checkpoints (`checkpoint.msgpack`, from which `porous run --resume` continues);
    /// `null` (the default) writes none.
    pub checkpoint_interval: Option<Real>,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            frame_interval: 1.0 / 60.0,
            snapshot_interval: Some(0.1),
            checkpoint_interval: None,
        }
    }
}

impl Scene {
    /// A scene of `dim` dimensions at `particle_radius` that runs to `end_time`, every other field at the default
    /// a JSON scene gets when it leaves the field out (gravity along the last axis, default solver settings, no
    /// fluid, walls or bodies yet). Fill in the rest with struct update syntax: `Scene { fluid_blocks, ..Scene::new(2,
    /// 0.005, 1.0) }`.
    pub fn new(dim: usize, particle_radius: Real, end_time: Real) -> Self {
        Self {
            dim,
            particle_radius,
            gravity: None,
            end_time,
            time_step: Default::default(),
            fluid: Default::default(),
            pressure_solver: Default::default(),
            velocity_solver: Default::default(),
            lattice: Lattice::default(),
            fluid_blocks: Vec::new(),
            boundaries: Vec::new(),
            porous_bodies: Vec::new(),
            settle: None,
            coupling: Default::default(),
            inflows: Vec::new(),
            drains: Vec::new(),
            stability: Default::default(),
            output: Default::default(),
        }
    }

    /// Parses a scene from JSON and validates it.
    pub fn from_json(text: &str) -> Result<Self, SceneError> {
        let mut document = serde_json::Deserializer::from_str(text);
        let scene: Scene =
            serde_path_to_error::deserialize(&mut document).map_err(|e| SceneError::Parse {
                path: e.path().to_string(),
                source: e.into_inner(),
            })?;
        document.end().map_err(|source| SceneError::Parse {
            path: ".".into(),
            source,
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Reads, parses and validates a scene file.
    pub fn from_file(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text)
    }

    /// The gravity vector as given, or −9.81 m/s² along the last axis.
    pub fn gravity_components(&self) -> Vec<Real> {
        self.gravity.clone().unwrap_or_else(|| {
            let mut g = vec![0.0; self.dim];
            if let Some(last) = g.last_mut() {
                *last = -9.81;
            }
            g
        })
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), SceneError> {
        validate::validate(self)?;
        placement::overlapping_fluid_blocks(self)
    }
}
