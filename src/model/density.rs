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
