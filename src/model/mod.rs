//! The physics of the paper, one concept per module, each citing its equations in MODEL.md.
//!
//! - [`density`]: SPH densities, Eq. 1, and Akinci boundary volumes.
//! - [`pressure`]: the IISPH pressure solve (Ihmsen et al. 2014), Eq. 5 with clamping `p ≥ 0`.
//! - [`viscosity`]: implicit viscosity (Weiler et al. 2018), Eq. 18, the first term of Eq. 23.
//! - [`implicit`]: the strongly coupled matrix-free velocity operator of Eq. 23 and its preconditioned CG.
//! - [`drag`] (Eq. 16), [`capillary`] (Eq. 11–15), [`coupling`]: the fluid–solid coupling terms of Eq. 23.
//! - [`elasticity`]: corotated linear SPH elasticity, Eq. 19–20, as a term of Eq. 23.
//! - [`skeleton_pressure`]: the pressure of a deforming skeleton, Eq. 5, 6 and 8 for the solid phase (compressible
//!   or incompressible pores).
//! - [`solid_friction`]: internal damping of elastic skeletons and their viscous friction against walls, as terms
//!   of Eq. 23.

pub mod capillary;
pub mod corotation;
pub mod coupling;
pub mod density;
pub mod drag;
pub mod elasticity;
pub mod implicit;
pub mod pressure;
pub mod skeleton_pressure;
pub mod solid_friction;
pub mod viscosity;
