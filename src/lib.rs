//! # porous-sph
//!
//! Implicit incompressible porous flow with Smoothed Particle Hydrodynamics, after Böttcher et al.,
//! *Implicit Incompressible Porous Flow using SPH*, ACM Trans. Graph. 44(6), 2025. Equation numbers in the docs
//! refer to the paper (clean notation in `MODEL.md` of the project).
//!
//! Module map:
//! - [`math`], [`kernel`], [`neighbors`], [`particles`]: the SPH core, generic over the dimension `D`;
//! - [`scene`]: the JSON scene format, validation and sampling;
//! - [`model`]: the physics (densities and saturation, porosity-aware IISPH pressure, implicit viscosity, drag and
//!   capillary adhesion, the implicit operator of Eq. 23);
//! - [`bodies`]: rigid and elastic porous bodies; [`kinematic`]: moving walls; [`sources`]: inflows and drains; [`solver`]: the time step; [`run`]: the loop
//!   that feeds observers; [`interrupt`]: stop requests (SIGINT, SIGTERM, SIGHUP);
//! - [`output`]: Rerun recordings and Polars tables; [`study`]: the harness of the validation studies;
//!   [`analytic`]: the closed-form predictions they compare with; [`fit`]: least-squares fits of their series.
//!
//! ```
//! use porous_sph::{scene::Scene, solver::Simulation};
//! let scene = Scene::from_json(r#"{
//!     "dim": 2, "particle_radius": 0.02, "end_time": 0.01,
//!     "fluid_blocks": [{"min": [0.0, 0.0], "max": [0.2, 0.2]}],
//!     "boundaries": [{"tank": {"min": [0.0, 0.0], "max": [0.4, 0.4], "open_top": true}}]
//! }"#).unwrap();
//! let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
//! let stats = sim.step().unwrap();
//! assert!(stats.pressure.converged);
//! ```

pub mod analytic;
pub mod bodies;
pub mod checkpoint;
pub mod fit;
pub mod interrupt;
pub mod kernel;
pub mod kinematic;
pub mod math;
pub mod model;
pub mod neighbors;
pub mod output;
pub mod particles;
pub mod run;
pub mod scene;
pub mod serde_arrays;
pub mod solver;
pub mod sources;
pub mod study;
