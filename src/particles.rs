//! Structure-of-arrays particle storage, one struct per phase, with stable ids.
//!
//! Particles are re-sorted by grid cell every few steps for memory locality ([`FluidParticles::permute`]); the
//! `id` array keeps each particle's identity across re-sorting, and every output keys particles by id.

use crate::math::{Real, Vector};

/// The phases a scene may contain. Porous solids join in the porous model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The liquid (water).
    Fluid,
    /// Porous solid particles.
    Solid,
    /// Static wall samples.
    Boundary,
}

impl Phase {
    /// Lower-case name used in outputs (`fluid`, `solid`, `boundary`).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Fluid => "fluid",
            Phase::Solid => "solid",
            Phase::Boundary => "boundary",
        }
    }
}

/// Fluid particles. Volumes are `V_f = 1/Σ_lattice W ≈ (2r)^D` over the scene's sampling lattice and masses
/// `ρ_f⁰ V_f` (see `scene::fluid_volume`).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FluidParticles<const D: usize> {
    /// Stable particle ids.
    pub id: Vec<u32>,
    /// Positions `x_i`.
    pub position: Vec<Vector<D>>,
    /// Velocities `v_i`.
    pub velocity: Vec<Vector<D>>,
    /// Masses `m_i`.
    pub mass: Vec<Real>,
    /// SPH densities of Eq. 1 (Eq. 4 once solids overlap), computed at the start of each step.
    pub density: Vec<Real>,
    /// Pressures from the last pressure solve (the warm start of the next one).
    pub pressure: Vec<Real>,
    /// Pressures of the last divergence-free solve (its warm start; zero unless the scene enables it).
    pub divergence_pressure: Vec<Real>,
    /// Velocity change of the last implicit velocity solve (its warm start `v^n + Δv^{n−1}`, MODEL.md step 4).
    pub implicit_dv: Vec<Vector<D>>,
}

impl<const D: usize> FluidParticles<D> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True if there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Appends one particle at rest with the given initial pressure (a warm start for the first solve).
    pub fn push(
        &mut self,
        id: u32,
        x: Vector<D>,
        v: Vector<D>,
        mass: Real,
        rest_density: Real,
        pressure: Real,
    ) {
        self.id.push(id);
        self.position.push(x);
        self.velocity.push(v);
        self.mass.push(mass);
        self.density.push(rest_density);
        self.pressure.push(pressure);
        self.divergence_pressure.push(0.0);
        self.implicit_dv.push(Vector::<D>::zeros());
    }

    /// Reorders every array so that new index `k` holds the particle that was at `order[k]`.
    pub fn permute(&mut self, order: &[u32]) {
        assert_eq!(order.len(), self.len());
        self.select(order);
    }

    /// Replaces every array by its entries at `order` (a permutation or a subset of the indices).
    fn select(&mut self, order: &[u32]) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
            let new: Vec<T> = order.iter().map(|&i| v[i as usize]).collect();
            *v = new;
        }
        apply(&mut self.id, order);
        apply(&mut self.position, order);
        apply(&mut self.velocity, order);
        apply(&mut self.mass, order);
        apply(&mut self.density, order);
        apply(&mut self.pressure, order);
        apply(&mut self.divergence_pressure, order);
        apply(&mut self.implicit_dv, order);
    }

    /// Keeps the particles `i` with `keep[i]`, in order.
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len());
        let order: Vec<u32> = (0..self.len() as u32)
            .filter(|&i| keep[i as usize])
            .collect();
        self.select(&order);
    }

    /// Bytes held by the particle arrays.
    pub fn heap_bytes(&self) -> usize {
        self.len() * (4 + 3 * std::mem::size_of::<Vector<D>>() + 4 * 8)
    }
}

/// Porous solid particles (MODEL.md "Sampling and masses"). Each samples a volume `V_k` of its body *including*
/// the pores; its skeleton occupies `(1 − φ_k) V_k` and its mass is `m_k = (1 − φ_k) ρ_s⁰ V_k`.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct SolidParticles<const D: usize> {
    /// Stable particle ids (numbered separately from the fluid's).
    pub id: Vec<u32>,
    /// Index of the body each particle belongs to.
    pub body: Vec<u32>,
    /// Positions `x_k`.
    pub position: Vec<Vector<D>>,
    /// Velocities `v_k` (zero for fixed bodies).
    pub velocity: Vec<Vector<D>>,
    /// Sampling volumes `V_k`, pores included.
    pub volume: Vec<Real>,
    /// Porosities `φ_k`.
    pub porosity: Vec<Real>,
    /// Masses `(1 − φ_k) ρ_s⁰ V_k`.
    pub mass: Vec<Real>,
    /// Solid densities of Eq. 3, `(1 − φ_k) ρ_s⁰ Σ_l V_l W_kl`.
    pub density: Vec<Real>,
    /// Saturations of Eq. 12, in [0, 1].
    pub saturation: Vec<Real>,
    /// Pore pressures from the last pressure solve (see `model::pressure`).
    pub pressure: Vec<Real>,
}

impl<const D: usize> SolidParticles<D> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True if there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Skeleton volume `(1 − φ_k) V_k` of particle `k`.
    pub fn skeleton_volume(&self, k: usize) -> Real {
        (1.0 - self.porosity[k]) * self.volume[k]
    }

    /// Bytes held by the particle arrays.
    pub fn heap_bytes(&self) -> usize {
        self.len() * (8 + 2 * std::mem::size_of::<Vector<D>>() + 6 * 8)
    }
}

/// Wall samples (static, or moving with a kinematic wall) with Akinci et al. 2012 volumes `V_b = 1 / Σ_b' W_bb'`
/// on the square lattice, and the fluid's volume on the hexagonal one, whose walls continue the fluid's lattice
/// (`scene::sampling`).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BoundaryParticles<const D: usize> {
    /// Positions of the wall samples.
    pub position: Vec<Vector<D>>,
    /// Volumes (Akinci, or the fluid's on the hexagonal lattice).
    pub volume: Vec<Real>,
    /// Wall pressures from the last pressure solve (the walls are part of the pressure system).
    pub pressure: Vec<Real>,
    /// Velocities (zero except for the samples of moving walls, see [`crate::kinematic`]).
    pub velocity: Vec<Vector<D>>,
}

impl<const D: usize> BoundaryParticles<D> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permute_keeps_ids_with_their_data() {
        let mut f = FluidParticles::<2>::default();
        for k in 0..5u32 {
            let x = Vector::<2>::new(k as Real, 0.0);
            f.push(k + 10, x, x * 2.0, 1.0 + k as Real, 1000.0, k as Real);
        }
        f.permute(&[4, 2, 0, 1, 3]);
        assert_eq!(f.id, vec![14, 12, 10, 11, 13]);
        for k in 0..5 {
            let original = (f.id[k] - 10) as Real;
            assert_eq!(f.position[k][0], original);
            assert_eq!(f.velocity[k][0], 2.0 * original);
            assert_eq!(f.mass[k], 1.0 + original);
            assert_eq!(f.pressure[k], original);
        }
    }
}
