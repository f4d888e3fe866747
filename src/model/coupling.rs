//! The fluid and solid state the fluid–solid coupling terms (drag Eq. 16, capillary adhesion Eq. 11–15) read.

use crate::math::{Real, Vector};

/// Per-particle fluid and solid state of one step, shared by the coupling terms.
#[derive(Clone, Copy)]
pub struct CouplingState<'a, const D: usize> {
    /// Fluid positions.
    pub fluid_position: &'a [Vector<D>],
    /// Fluid masses.
    pub fluid_mass: &'a [Real],
    /// Fluid-phase densities of Eq. 1 (fluid and walls).
    pub fluid_phase_density: &'a [Real],
    /// Fluid densities of Eq. 4 (with the skeleton).
    pub fluid_density: &'a [Real],
    /// Solid positions.
    pub solid_position: &'a [Vector<D>],
    /// Solid velocities (known: the solids are not unknowns of the velocity system).
    pub solid_velocity: &'a [Vector<D>],
    /// Solid masses `(1 − φ) ρ_s⁰ V`.
    pub solid_mass: &'a [Real],
    /// Solid sampling volumes `V` (pores included); `m/V` is the rest bulk density `(1 − φ) ρ_s⁰`.
    pub solid_volume: &'a [Real],
    /// Solid densities of Eq. 3.
    pub solid_density: &'a [Real],
    /// Saturations of Eq. 12.
    pub saturation: &'a [Real],
}
