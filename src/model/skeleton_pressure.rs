//! The pressure of a deforming porous skeleton, Eq. 5, 6 and 8 of MODEL.md for the solid phase: what keeps an
//! elastic body's pores from collapsing below their limit.
//!
//! ```text
//! ρ_k = b_k Σ_l V_l W_kl                                   (Eq. 3, b_k = m_k/V_k = (1 − φ_k) ρ_s⁰ the bulk density)
//! ρ*_k = ρ_k + Δt b_k Σ_l V_l (v*_k − v*_l)·∇W_kl          (Eq. 6)
//! a_k = −Σ_l m_l (p_k/ρ_k² + p_l/ρ_l²) ∇W_kl                (Eq. 8, solid neighbours only)
//! Δt² b_k Σ_l V_l (a_k − a_l)·∇W_kl = ρ⁰_k − ρ*_k,  p_k ≥ 0  (Eq. 5 with clamping: only compression acts)
//! ```
//! with the rest density `ρ⁰_k = ρ_s⁰ = b_k/(1 − φ_k)` for **compressible pores** (a sponge: the pores may close, the
//! skeleton material itself not, so the body's volume may fall to `(1 − φ)` of its rest volume and no further)
//! and `ρ⁰_k = b_k` for **incompressible pores** (wood, compact soil: the body keeps its volume, the pores cannot
//! shrink). It is solved with relaxed Jacobi like the fluid's (IISPH diagonal, warm start from the last step's
//! pressures), over the free particles of each elastic body with their neighbours in the same body; pinned
//! particles take part in the density but do not move. The pair force is antisymmetric, so momentum is conserved.
//! The density is summed here over the same pairs as the forces, not taken from `solid.density` (Eq. 3 over all
//! solid neighbours): where two bodies touch, the other body's particles would raise the density without any
//! pair force able to relieve it.
//!
//! **When it runs (our reading of the step, Sec. 3.5):** after the coupled velocity solve and before the fluid's
//! pressure solve, which then sees the corrected solid velocities; the skeleton is far stiffer than the pore
//! water's coupling to it, so solving it first is the natural Gauss–Seidel order. A body whose predicted density
//! nowhere exceeds its rest density needs no pressure (`p = 0` solves the clamped system exactly): the solve is
//! skipped, which is the usual case for compressible pores short of collapse.

use crate::math::{Real, Vector};
use crate::neighbors::NeighborList;
use crate::scene::PressureSolverSettings;
use rayon::prelude::*;

/// The solid particles the skeleton pressure acts on, and their state.
pub struct SkeletonView<'a, const D: usize> {
    /// Solid particle of each elastic particle (the rows).
    pub index: &'a [usize],
    /// Elastic index of each solid particle (`u32::MAX` if not elastic).
    pub elastic_index: &'a [u32],
    /// Pinned elastic particles (velocity prescribed).
    pub held: &'a [bool],
    /// Solid–solid neighbour lists with the kernel cached (self left out).
    pub neighbors: &'a NeighborList<D>,
    /// `W(0)`, the self term of Eq. 3.
    pub w_zero: Real,
    /// Body of each solid particle.
    pub body: &'a [u32],
    /// Solid masses `m_k = b_k V_k`.
    pub mass: &'a [Real],
    /// Solid sampling volumes `V_k` (pores included).
    pub volume: &'a [Real],
}

impl<const D: usize> SkeletonView<'_, D> {
    /// The neighbour slots of solid particle `k` that belong to the skeleton system: elastic particles of the
    /// same body.
    fn pairs(&self, k: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        let body = self.body[k];
        self.neighbors
            .range(k)
            .map(|p| (p, self.neighbors.index(p)))
            .filter(move |&(_, l)| self.elastic_index[l] != u32::MAX && self.body[l] == body)
    }
}

/// Result of one skeleton pressure solve.
#[derive(Clone, Debug, Default)]
pub struct SkeletonStats {
    /// Jacobi iterations (0 when no particle was compressed beyond its rest density).
    pub iterations: usize,
    /// Average predicted relative compression `(ρ − ρ⁰)/ρ⁰` of the compressed particles after the solve.
    pub density_error_avg: Real,
    /// Largest predicted relative compression of any particle after the solve.
    pub density_error_max: Real,
    /// Particles with a positive pressure.
    pub active: usize,
    /// Whether the tolerance was reached (true when skipped).
    pub converged: bool,
}

/// Pressures and buffers of the skeleton pressure solve of all elastic bodies.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SkeletonPressure<const D: usize> {
    /// `ρ⁰_k` per elastic particle.
    rest_density: Vec<Real>,
    /// `p_k` per elastic particle (the warm start of the next solve).
    pressure: Vec<Real>,
    density: Vec<Real>,
    source: Vec<Real>,
    diagonal: Vec<Real>,
    accel: Vec<Vector<D>>,
    residual: Vec<Real>,
}

impl<const D: usize> SkeletonPressure<D> {
    /// For elastic particles with rest densities `rest_density` (see the module docs for the choice).
    pub fn new(rest_density: Vec<Real>) -> Self {
        let n = rest_density.len();
        Self {
            rest_density,
            pressure: vec![0.0; n],
            density: vec![0.0; n],
            source: vec![0.0; n],
            diagonal: vec![0.0; n],
            accel: vec![Vector::<D>::zeros(); n],
            residual: vec![0.0; n],
        }
    }

    /// The pressures of the last solve, per elastic particle.
    pub fn pressure(&self) -> &[Real] {
        &self.pressure
    }

    /// Solves Eq. 5 for the skeleton with the solid velocities `velocity` (per solid particle, the coupled
    /// solve's `v*`) and adds `Δt a_k` (Eq. 8) to the free elastic particles' velocities.
    pub fn solve(
        &mut self,
        view: &SkeletonView<'_, D>,
        velocity: &mut [Vector<D>],
        settings: &PressureSolverSettings,
        dt: Real,
    ) -> SkeletonStats {
        let dt2 = dt * dt;
        let v: &[Vector<D>] = velocity;
        // Densities (Eq. 3), sources (Eq. 5–6) and Jacobi diagonals.
        let rows = self
            .density
            .par_iter_mut()
            .zip(self.source.par_iter_mut())
            .zip(self.diagonal.par_iter_mut())
            .enumerate();
        let rest = &self.rest_density;
        rows.for_each(|(e, ((rho, s), diag))| {
            let k = view.index[e];
            let bulk = view.mass[k] / view.volume[k];
            let (mut sum_w, mut div) = (view.volume[k] * view.w_zero, 0.0);
            let (mut g, mut vg) = (Vector::<D>::zeros(), Vector::<D>::zeros());
            let mut own = 0.0;
            for (p, l) in view.pairs(k) {
                let grad = view.neighbors.grad_w(p);
                sum_w += view.volume[l] * view.neighbors.w(p);
                div += view.volume[l] * (v[k] - v[l]).dot(&grad);
                g += grad * view.mass[l];
                vg += grad * view.volume[l];
                if !view.held[view.elastic_index[l] as usize] {
                    own += view.volume[l] * grad.norm_squared();
                }
            }
            *rho = bulk * sum_w;
            *s = rest[e] - (*rho + dt * bulk * div);
            // ∂(Δt² b_k Σ_l V_l (a_k − a_l)·∇W_kl)/∂p_k with ∂a_k/∂p_k = −g_k/ρ_k², ∂a_l/∂p_k = m_k ∇W_kl/ρ_k².
            *diag = if view.held[e] || *rho <= 0.0 {
                0.0
            } else {
                -dt2 * bulk / (*rho * *rho) * (g.dot(&vg) + view.mass[k] * own)
            };
        });
        if self.source.iter().all(|&s| s >= 0.0) {
            self.pressure.fill(0.0);
            return SkeletonStats {
                converged: true,
                ..SkeletonStats::default()
            };
        }
        let mut stats = SkeletonStats::default();
        let omega = settings.omega;
        loop {
            accelerations(view, &self.pressure, &self.density, &mut self.accel);
            // Density change the pressures cause, and the Jacobi update.
            let (accel, source, diagonal) = (&self.accel, &self.source, &self.diagonal);
            self.pressure
                .par_iter_mut()
                .zip(self.residual.par_iter_mut())
                .enumerate()
                .for_each(|(e, (p, res))| {
                    let k = view.index[e];
                    let bulk = view.mass[k] / view.volume[k];
                    let ap: Real = view
                        .pairs(k)
                        .map(|(q, l)| {
                            let al = accel[view.elastic_index[l] as usize];
                            view.volume[l] * (accel[e] - al).dot(&view.neighbors.grad_w(q))
                        })
                        .sum::<Real>()
                        * dt2
                        * bulk;
                    // Predicted compression after this iterate's pressures, relative to the rest density.
                    *res = (ap - source[e]) / rest[e];
                    *p = if diagonal[e] < 0.0 {
                        (*p + omega * (source[e] - ap) / diagonal[e]).max(0.0)
                    } else {
                        0.0
                    };
                });
            stats.iterations += 1;
            let (sum, count, max) = self
                .residual
                .iter()
                .zip(&self.pressure)
                .filter(|(r, p)| **r > 0.0 || **p > 0.0)
                .fold((0.0, 0usize, 0.0 as Real), |(s, c, m), (r, _)| {
                    (s + r.max(0.0), c + 1, m.max(*r))
                });
            stats.density_error_avg = sum / count.max(1) as Real;
            stats.density_error_max = max;
            stats.converged = stats.density_error_avg <= settings.tolerance;
            if (stats.converged && stats.iterations >= settings.min_iterations)
                || stats.iterations >= settings.max_iterations
            {
                break;
            }
        }
        accelerations(view, &self.pressure, &self.density, &mut self.accel);
        stats.active = self.pressure.iter().filter(|&&p| p > 0.0).count();
        for (e, &k) in view.index.iter().enumerate() {
            if !view.held[e] {
                velocity[k] += self.accel[e] * dt;
            }
        }
        stats
    }
}

/// `a_k` of Eq. 8 for the pressures `pressure` and densities `density` per elastic particle (zero for pinned
/// particles), written into `accel`.
fn accelerations<const D: usize>(
    view: &SkeletonView<'_, D>,
    pressure: &[Real],
    density: &[Real],
    accel: &mut [Vector<D>],
) {
    accel.par_iter_mut().enumerate().for_each(|(e, a)| {
        *a = Vector::<D>::zeros();
        if view.held[e] {
            return;
        }
        let k = view.index[e];
        let own = pressure[e] / (density[e] * density[e]);
        for (p, l) in view.pairs(k) {
            let f = view.elastic_index[l] as usize;
            let other = pressure[f] / (density[f] * density[f]);
            *a -= view.neighbors.grad_w(p) * (view.mass[l] * (own + other));
        }
    });
}
