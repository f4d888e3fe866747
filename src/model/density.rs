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

/// The weight of a fluid particle's own term in Eq. 4 as a function of the local fluid fraction
/// `φ^loc = 1 − Σ_k (1 − φ_k) V_k W_ik` (MODEL.md), so that water filling pores at rest has exactly `ρ_f⁰`.
///
/// **Why (our reading of Eq. 4).** Pore water of fraction `φ` is a sparse set of particles, spacing
/// `2r φ^{-1/D}` instead of `2r`, and at `H = 4r` the kernel does not resolve it: the sum `Σ_j m_j W_ij` at a pore
/// particle is `ρ_f⁰ F(φ)` with `F(φ) > φ`, because the particle's own term `m_i W(0)` (0.32 ρ_f⁰ in 3D, 0.45 ρ_f⁰
/// in 2D) stands for a volume `V_f` while the particle actually owns a pore cell of `V_f/φ`
/// ([`crate::scene::pore_lattice_sum`]: 3D `F(0.4) = 0.446`). With the plain Eq. 4 the solve stops filling when
/// `F(fill) = φ`: measured 0.344 instead of 0.4 in 3D, and no water at all for φ < 0.46 in 2D. We lower the self
/// term by exactly the excess, `c(φ) = 1 − (F(φ) − φ)/(V_f W(0))` (`c = 1` for `φ^loc = 1`, so fluid away from
/// solids keeps Eq. 1 unchanged; `c → φ/(V_f W(0))` for very sparse water), which makes Eq. 4 equal `ρ_f⁰` for
/// pore water on its natural lattice. The continuum sum and Eq. 6 are unchanged (the self term has no gradient);
/// the change of `c` as a particle moves is neglected, like the change of `H` in adaptive SPH codes.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PorePacking {
    /// `c` at `φ^loc = k / (len − 1)`.
    table: Vec<Real>,
}

impl PorePacking {
    const SAMPLES: usize = 101;

    /// The table for kernel `kernel` and particle radius `r`.
    pub fn new<const D: usize>(kernel: &CubicSpline<D>, r: Real) -> Self {
        let self_term = crate::scene::lattice_volume(kernel, r) * kernel.w_zero();
        let n = Self::SAMPLES - 1;
        let table = (0..=n)
            .map(|k| {
                let phi = (k as Real / n as Real).max(1e-3);
                let excess = crate::scene::pore_lattice_sum(kernel, r, phi) - phi;
                (1.0 - excess / self_term).clamp(0.0, 1.0)
            })
            .collect();
        Self { table }
    }

    /// The self-term weight `c(φ^loc)`, linear between the tabulated fractions; exactly 1 at `φ^loc ≥ 1`.
    pub fn self_weight(&self, fluid_fraction: Real) -> Real {
        if fluid_fraction >= 1.0 {
            return 1.0;
        }
        let n = (Self::SAMPLES - 1) as Real;
        let x = fluid_fraction.max(0.0) * n;
        let k = (x.floor() as usize).min(Self::SAMPLES - 2);
        let t = x - k as Real;
        self.table[k] * (1.0 - t) + self.table[k + 1] * t
    }
}

/// Eq. 4: `ρ̃_i = ρ_i + ρ_f⁰ Σ_k (1 − φ_k) V_k W_ik`, the fluid-phase density in and around pores, from the
/// bulk density `ρ_i` of Eq. 1 and the skeleton volumes `(1 − φ_k) V_k` of the solid neighbours, with the own term
/// `m_i W(0)` of `ρ_i` weighted by [`PorePacking::self_weight`] of the local fluid fraction. Away from solids the
/// sum is empty and `ρ̃_i = ρ_i`.
#[allow(clippy::too_many_arguments)] // the Eq. 4 inputs, each a different per-particle array
pub fn mixture_density<const D: usize>(
    bulk_density: &[Real],
    mass: &[Real],
    fluid_solid: &NeighborList<D>,
    skeleton_volume: &[Real],
    rest_density: Real,
    w_zero: Real,
    packing: &PorePacking,
    out: &mut [Real],
) {
    out.par_iter_mut().enumerate().for_each(|(i, rho)| {
        if fluid_solid.range(i).is_empty() {
            *rho = bulk_density[i];
            return;
        }
        let skeleton: Real = fluid_solid
            .range(i)
            .map(|p| skeleton_volume[fluid_solid.index(p)] * fluid_solid.w(p))
            .sum();
        let own = mass[i] * w_zero * (1.0 - packing.self_weight(1.0 - skeleton));
        *rho = bulk_density[i] - own + rest_density * skeleton;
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
