//! Friction of an elastic porous skeleton, as two optional terms of the implicit velocity system (Eq. 23):
//! **internal damping** of the skeleton's deformation and **viscous friction against the walls**.
//!
//! The paper's equations have neither, but its elastic scenes need both: the authors' scenes give the solid
//! material a viscosity inside the body and against the container, and without them an elastic block slides freely
//! on the floor and rings for the whole run. Both are the Weiler et al. (2018) form of Eq. 18 over other pairs:
//!
//! ```text
//! skeleton:  f_k = 2(d+2) ν_s Σ_l (m_k m_l / ρ_kl) (v_kl · x_kl) / (‖x_kl‖² + 0.01 H²) ∇W_kl   (same body)
//! walls:     f_k = 2(d+2) ν_w m_k Σ_b V_b (v_kb · x_kb) / (‖x_kb‖² + 0.01 H²) ∇W_kb         (boundary samples b)
//! ```
//! with kinematic viscosities `ν_s` and `ν_w` (m²/s) and `ρ_kl = (m_k/V_k + m_l/V_l)/2` the pair's mean rest bulk
//! density, so that `m_l/ρ_kl = V_l` in a uniform body: the sum integrates over the body's whole volume, pores
//! included, like the elastic stress (the elasticity coefficients describe the porous body as a whole, Sec. 3.4.2).
//! In the continuum limit the skeleton term is `ν_s (∇²v + 2 ∇(∇·v))` per unit mass (the Weiler form's response to
//! compression is three times its response to shear): a mode of wavenumber `κ` loses energy at the rate
//! `ν_s κ²` in shear and `3 ν_s κ²` in compression. It vanishes for every rigid motion (`v_kl ⊥ x_kl` for a
//! rotation), so it damps deformation only, and the pair force is antisymmetric: momentum is conserved. The wall
//! term acts on the relative velocity `v_k − v_b` (moving walls drag the body along) and its reaction on the wall is
//! not needed (walls are kinematic). Both are symmetric negative semi-definite, so `M − Δt F` stays positive
//! definite; the walls' known velocities go to the right-hand side.

use super::coupling::SolidUnknowns;
use super::implicit::VelocityTerm;
use crate::math::{Matrix, Real, Vector};
use crate::neighbors::NeighborList;
use rayon::prelude::*;

/// `2(d+2) / (‖x‖² + 0.01 H²)` times the radial kernel-gradient factor of slot `p`: the pair's `(v·x) x`
/// coefficient per unit of `ν m m/ρ`.
fn pair_factor<const D: usize>(list: &NeighborList<D>, p: usize, x: &Vector<D>, eps: Real) -> Real {
    2.0 * (D as Real + 2.0) * list.radial_grad_factor(p, x) / (x.norm_squared() + eps)
}

/// Internal viscous damping of elastic bodies, over the solid–solid pairs of the same body (`ν_s` is 0 for the
/// particles of fixed and rigid bodies, whose pairs are skipped).
pub struct SkeletonViscosity<'a, const D: usize> {
    neighbors: &'a NeighborList<D>,
    position: &'a [Vector<D>],
    unknowns: SolidUnknowns<'a, D>,
    /// Per solid–solid slot, `c_kl` with the pair force `c_kl (v_kl·x_kl) x_kl` (0 for pairs the term skips).
    pair: Vec<Real>,
}

impl<'a, const D: usize> SkeletonViscosity<'a, D> {
    /// From the solid–solid lists (kernel cached), the solid positions, masses, sampling volumes, bodies, the
    /// kinematic viscosity `ν_s` of each solid particle's body and the elastic unknowns.
    #[allow(clippy::too_many_arguments)] // per-particle arrays of distinct meaning
    pub fn new(
        support: Real,
        neighbors: &'a NeighborList<D>,
        position: &'a [Vector<D>],
        mass: &[Real],
        volume: &[Real],
        body: &[u32],
        viscosity: &[Real],
        unknowns: SolidUnknowns<'a, D>,
    ) -> Self {
        let eps = 0.01 * support * support;
        let pair = (0..position.len())
            .into_par_iter()
            .flat_map_iter(|k| {
                neighbors.range(k).map(move |p| {
                    let l = neighbors.index(p);
                    if body[l] != body[k] || viscosity[k] == 0.0 {
                        return 0.0;
                    }
                    let x = position[k] - position[l];
                    let nu = 0.5 * (viscosity[k] + viscosity[l]);
                    let rho = 0.5 * (mass[k] / volume[k] + mass[l] / volume[l]);
                    nu * mass[k] * mass[l] / rho * pair_factor(neighbors, p, &x, eps)
                })
            })
            .collect();
        Self {
            neighbors,
            position,
            unknowns,
            pair,
        }
    }
}

impl<const D: usize> VelocityTerm<D> for SkeletonViscosity<'_, D> {
    fn name(&self) -> &'static str {
        "skeleton_viscosity"
    }

    /// `Σ_l c_kl ((v_k − v_l)·x_kl) x_kl` in the row of each solid unknown `k`; pinned neighbours have `v_l = 0`.
    fn add_product(&self, v: &[Vector<D>], out: &mut [Vector<D>]) {
        let u = &self.unknowns;
        u.for_each_row(out, |k, j, o| {
            let mut f = Vector::<D>::zeros();
            for p in self.neighbors.range(k) {
                let c = self.pair[p];
                if c == 0.0 {
                    continue;
                }
                let l = self.neighbors.index(p);
                let vl = u.unknown(l).map_or(Vector::<D>::zeros(), |i| v[i]);
                let x = self.position[k] - self.position[l];
                f += x * (c * (v[j] - vl).dot(&x));
            }
            *o += f;
        });
    }

    fn add_diagonal(&self, diag: &mut [Matrix<D>]) {
        let u = &self.unknowns;
        u.for_each_row(diag, |k, _, d| {
            for p in self.neighbors.range(k) {
                let x = self.position[k] - self.position[self.neighbors.index(p)];
                *d += x * x.transpose() * self.pair[p];
            }
        });
    }
}

/// Viscous friction of elastic particles against the wall samples.
pub struct WallFriction<'a, const D: usize> {
    /// Solid–boundary lists (kernel cached).
    neighbors: &'a NeighborList<D>,
    solid_position: &'a [Vector<D>],
    wall_position: &'a [Vector<D>],
    wall_velocity: &'a [Vector<D>],
    unknowns: SolidUnknowns<'a, D>,
    /// Per solid–boundary slot, `c_kb` with the force `c_kb ((v_k − v_b)·x_kb) x_kb` on `k`.
    pair: Vec<Real>,
}

impl<'a, const D: usize> WallFriction<'a, D> {
    /// From the solid–boundary lists (kernel cached), positions, the walls' volumes and velocities, the solid
    /// masses, the kinematic wall friction `ν_w` of each solid particle's body and the elastic unknowns.
    #[allow(clippy::too_many_arguments)] // per-particle arrays of distinct meaning
    pub fn new(
        support: Real,
        neighbors: &'a NeighborList<D>,
        solid_position: &'a [Vector<D>],
        wall_position: &'a [Vector<D>],
        wall_volume: &[Real],
        wall_velocity: &'a [Vector<D>],
        mass: &[Real],
        friction: &[Real],
        unknowns: SolidUnknowns<'a, D>,
    ) -> Self {
        let eps = 0.01 * support * support;
        let pair = (0..solid_position.len())
            .into_par_iter()
            .flat_map_iter(|k| {
                let active = unknowns.unknown(k).is_some() && friction[k] > 0.0;
                neighbors.range(k).map(move |p| {
                    if !active {
                        return 0.0;
                    }
                    let b = neighbors.index(p);
                    let x = solid_position[k] - wall_position[b];
                    friction[k] * mass[k] * wall_volume[b] * pair_factor(neighbors, p, &x, eps)
                })
            })
            .collect();
        Self {
            neighbors,
            solid_position,
            wall_position,
            wall_velocity,
            unknowns,
            pair,
        }
    }

    fn x(&self, k: usize, p: usize) -> Vector<D> {
        self.solid_position[k] - self.wall_position[self.neighbors.index(p)]
    }
}

impl<const D: usize> VelocityTerm<D> for WallFriction<'_, D> {
    fn name(&self) -> &'static str {
        "wall_friction"
    }

    fn add_product(&self, v: &[Vector<D>], out: &mut [Vector<D>]) {
        let u = &self.unknowns;
        u.for_each_row(out, |k, j, o| {
            for p in self.neighbors.range(k) {
                let x = self.x(k, p);
                *o += x * (self.pair[p] * v[j].dot(&x));
            }
        });
    }

    fn add_diagonal(&self, diag: &mut [Matrix<D>]) {
        let u = &self.unknowns;
        u.for_each_row(diag, |k, _, d| {
            for p in self.neighbors.range(k) {
                let x = self.x(k, p);
                *d += x * x.transpose() * self.pair[p];
            }
        });
    }

    /// `−Σ_b c_kb (v_b·x_kb) x_kb`: the known wall velocities.
    fn add_rhs(&self, rhs: &mut [Vector<D>]) {
        let u = &self.unknowns;
        u.for_each_row(rhs, |k, _, b| {
            for p in self.neighbors.range(k) {
                let x = self.x(k, p);
                let vb = self.wall_velocity[self.neighbors.index(p)];
                *b -= x * (self.pair[p] * vb.dot(&x));
            }
        });
    }
}
