//! SPH density summation (Eq. 1) with Akinci et al. 2012 boundary contributions.

use crate::kernel::CubicSpline;
use crate::math::{Real, Vector};
use crate::neighbors::{Grid, NeighborList};
use rayon::prelude::*;

/// Akinci et al. 2012 boundary volumes `V_b = 1 / Σ_b' W_bb'` (self term included), over all boundary samples.
pub fn boundary_volumes<const D: usize>(
    positions: &[Vector<D>],
    kernel: &CubicSpline<D>,
) -> Vec<Real> {
    let grid = Grid::build(positions, kernel.support());
    let list = NeighborList::build(positions, positions, &grid, kernel.support(), true);
    (0..positions.len())
        .into_par_iter()
        .map(|b| {
            let sum: Real = kernel.w_zero()
                + list
                    .of(b)
                    .iter()
                    .map(|&c| kernel.w(&(positions[b] - positions[c as usize])))
                    .sum::<Real>();
            1.0 / sum
        })
        .collect()
}

/// Eq. 1 with boundary: `ρ_i = m_i W(0) + Σ_j m_j W_ij + ρ_f⁰ Σ_b V_b W_ib`, from the cached kernel values.
pub fn fluid_density<const D: usize>(
    mass: &[Real],
    fluid_fluid: &NeighborList<D>,
    fluid_boundary: &NeighborList<D>,
    boundary_volume: &[Real],
    rest_density: Real,
    w_zero: Real,
    out: &mut [Real],
) {
    out.par_iter_mut().enumerate().for_each(|(i, rho)| {
        let mut sum = mass[i] * w_zero;
        for p in fluid_fluid.range(i) {
            sum += mass[fluid_fluid.index(p)] * fluid_fluid.w(p);
        }
        let mut boundary = 0.0;
        for p in fluid_boundary.range(i) {
            boundary += boundary_volume[fluid_boundary.index(p)] * fluid_boundary.w(p);
        }
        *rho = sum + rest_density * boundary;
    });
}

/// Eq. 4: `ρ̃_i = ρ_i + ρ_f⁰ Σ_k (1 − φ_k) V_k W_ik`, the fluid density in and around pores, from the fluid-phase
/// density `ρ_i` of Eq. 1 and the skeleton volumes `(1 − φ_k) V_k` of the solid neighbours. Away from solids the
/// sum is empty and `ρ̃_i = ρ_i`.
pub fn mixture_density<const D: usize>(
    phase_density: &[Real],
    fluid_solid: &NeighborList<D>,
    skeleton_volume: &[Real],
    rest_density: Real,
    out: &mut [Real],
) {
    out.par_iter_mut().enumerate().for_each(|(i, rho)| {
        let skeleton: Real = fluid_solid
            .range(i)
            .map(|p| skeleton_volume[fluid_solid.index(p)] * fluid_solid.w(p))
            .sum();
        *rho = phase_density[i] + rest_density * skeleton;
    });
}

/// `Σ_l V_l W_kl` over the solid particles, self term included: 1 inside a body on its sampling lattice (the
/// volumes are normalised so), less near its surface. The common factor of Eq. 3 and Eq. 12.
pub fn solid_volume_sum<const D: usize>(
    volume: &[Real],
    solid_solid: &NeighborList<D>,
    w_zero: Real,
    out: &mut [Real],
) {
    out.par_iter_mut().enumerate().for_each(|(k, sum)| {
        *sum = volume[k] * w_zero
            + solid_solid
                .range(k)
                .map(|p| volume[solid_solid.index(p)] * solid_solid.w(p))
                .sum::<Real>();
    });
}

/// Eq. 3: `ρ_k = (1 − φ_k) ρ_s⁰ Σ_l V_l W_kl`, the bulk density of the skeleton (`m_k / V_k = (1 − φ_k) ρ_s⁰`).
pub fn solid_density(mass: &[Real], volume: &[Real], volume_sum: &[Real], out: &mut [Real]) {
    out.par_iter_mut()
        .enumerate()
        .for_each(|(k, rho)| *rho = mass[k] / volume[k] * volume_sum[k]);
}

/// Eq. 12: `S_k = clamp(Σ_i (m_i/ρ_f⁰) W_ki / (φ_k Σ_l V_l W_kl), 0, 1)`, the fluid volume near `k` over the pore
/// volume near `k`. A particle without pores (`φ_k = 0`) has nothing to fill: its saturation is 0.
pub fn saturation<const D: usize>(
    fluid_mass: &[Real],
    solid_fluid: &NeighborList<D>,
    porosity: &[Real],
    volume_sum: &[Real],
    rest_density: Real,
    out: &mut [Real],
) {
    out.par_iter_mut().enumerate().for_each(|(k, s)| {
        let pores = porosity[k] * volume_sum[k];
        if pores <= 0.0 {
            *s = 0.0;
            return;
        }
        let fluid: Real = solid_fluid
            .range(k)
            .map(|p| fluid_mass[solid_fluid.index(p)] * solid_fluid.w(p))
            .sum::<Real>()
            / rest_density;
        *s = (fluid / pores).clamp(0.0, 1.0);
    });
}
