//! Implicit incompressible SPH (Ihmsen et al. 2014): the pressure Poisson equation of Eq. 5,
//! `Δt² ∇²p = ρ⁰ − ρ*`, solved with relaxed Jacobi and pressure clamped at zero (only compression acts).
//!
//! Written in the pressure-acceleration form (as SPlisHSPlasH does): each iteration computes
//! ```text
//! a_i  = −Σ_j m_j (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij − Σ_b ρ⁰ V_b (p_i/ρ_i²) ∇W_ib
//! Ap_i = Δt² [ Σ_j m_j (a_i − a_j)·∇W_ij + Σ_b ρ⁰ V_b a_i·∇W_ib ]          (density change the pressures cause)
//! p_i ← max(0, p_i + ω (ρ⁰ − ρ*_i − Ap_i) / a_ii)
//! ```
//! with `ρ*_i = ρ_i + Δt [Σ_j m_j v*_ij·∇W_ij + Σ_b ρ⁰ V_b v*_i·∇W_ib]` and the diagonal
//! `a_ii = −(Δt²/ρ_i²) (‖g_f + g_b‖² + m_i Σ_j m_j ‖∇W_ij‖²)`, `g_f = Σ_j m_j ∇W_ij`, `g_b = ρ⁰ Σ_b V_b ∇W_ib`.
//!
//! **Boundary pressure term: factor 1** (Akinci et al. 2012, as in SPlisHSPlasH). With it the discrete pressure
//! gradient is the negative adjoint of the discrete divergence (boundary included), so the pressure does no work
//! on a velocity field the solve made divergence-free: the projection cannot inject energy. Pressure mirroring
//! with factor 2 gives the right wall force at uniform pressure but breaks that adjointness; measured here, it
//! pumps energy into a resting column (kinetic energy growing without bound), and doubling the boundary term of
//! the divergence as well (a mirror-velocity reading) grew it too. The pair force between fluid particles is
//! symmetric, so pressure conserves momentum within the fluid.

use crate::math::{max_deterministic, sum_deterministic, Real, Vector};
use crate::neighbors::NeighborList;
use crate::scene::PressureSolverSettings;
use rayon::prelude::*;

/// Result of one pressure solve.
#[derive(Clone, Debug, Default)]
pub struct PressureStats {
    /// Jacobi iterations.
    pub iterations: usize,
    /// Average predicted relative density error after the last iteration.
    pub density_error_avg: Real,
    /// Largest predicted relative compression of any particle after the last iteration.
    pub density_error_max: Real,
    /// Whether the average error reached the tolerance.
    pub converged: bool,
    /// Average error after each iteration.
    pub history: Vec<Real>,
}

/// Reusable per-particle buffers of the pressure solve.
#[derive(Clone, Debug, Default)]
pub struct PressureWorkspace<const D: usize> {
    source: Vec<Real>,
    diagonal: Vec<Real>,
    accel: Vec<Vector<D>>,
    error: Vec<Real>,
    p_over_rho2: Vec<Real>,
    boundary_grad: Vec<Vector<D>>,
}

/// Fluid state the pressure solve reads.
pub struct FluidView<'a, const D: usize> {
    /// Masses.
    pub mass: &'a [Real],
    /// Densities of this step (Eq. 1).
    pub density: &'a [Real],
    /// Velocities after all non-pressure forces, `v*`.
    pub velocity: &'a [Vector<D>],
    /// Fluid–fluid neighbours with cached kernel values.
    pub fluid: &'a NeighborList<D>,
    /// Fluid–boundary neighbours with cached kernel values.
    pub boundary: &'a NeighborList<D>,
    /// Akinci boundary volumes.
    pub boundary_volume: &'a [Real],
    /// `ρ_f⁰`.
    pub rest_density: Real,
}

impl<const D: usize> FluidView<'_, D> {
    /// Pressure accelerations `a_i` of Eq. 5's discretisation for the pressures behind `p_over_rho2 = p/ρ²`,
    /// with `boundary_grad_i = ρ⁰ Σ_b V_b ∇W_ib` precomputed for the step.
    fn accelerations(
        &self,
        p_over_rho2: &[Real],
        boundary_grad: &[Vector<D>],
        out: &mut [Vector<D>],
    ) {
        out.par_iter_mut().enumerate().for_each(|(i, a)| {
            let pi = p_over_rho2[i];
            let mut acc = boundary_grad[i] * (-pi);
            for k in self.fluid.range(i) {
                let j = self.fluid.index(k);
                acc -= self.fluid.grad_w(k) * (self.mass[j] * (pi + p_over_rho2[j]));
            }
            *a = acc;
        });
    }
}

/// Solves for the pressures `p` (warm start on entry) and writes the pressure accelerations into `accel_out`.
pub fn solve<const D: usize>(
    fluid: &FluidView<'_, D>,
    dt: Real,
    settings: &PressureSolverSettings,
    work: &mut PressureWorkspace<D>,
    p: &mut [Real],
    accel_out: &mut [Vector<D>],
) -> PressureStats {
    let n = p.len();
    let rho0 = fluid.rest_density;
    work.source.resize(n, 0.0);
    work.diagonal.resize(n, 0.0);
    work.accel.resize(n, Vector::<D>::zeros());
    work.error.resize(n, 0.0);
    work.p_over_rho2.resize(n, 0.0);
    work.boundary_grad.resize(n, Vector::<D>::zeros());
    let dt2 = dt * dt;

    // Source term ρ⁰ − ρ*, diagonal a_ii and the boundary gradient sum ρ⁰ Σ_b V_b ∇W_ib.
    work.source
        .par_iter_mut()
        .zip(work.diagonal.par_iter_mut())
        .zip(work.boundary_grad.par_iter_mut())
        .enumerate()
        .for_each(|(i, ((s, a_ii), bg))| {
            let v = &fluid.velocity;
            let mut div = 0.0;
            let mut g = Vector::<D>::zeros();
            let mut g2 = 0.0;
            for k in fluid.fluid.range(i) {
                let j = fluid.fluid.index(k);
                let gw = fluid.fluid.grad_w(k);
                div += fluid.mass[j] * (v[i] - v[j]).dot(gw);
                g += gw * fluid.mass[j];
                g2 += fluid.mass[j] * gw.norm_squared();
            }
            let mut gb = Vector::<D>::zeros();
            for k in fluid.boundary.range(i) {
                gb += fluid.boundary.grad_w(k)
                    * (rho0 * fluid.boundary_volume[fluid.boundary.index(k)]);
            }
            div += v[i].dot(&gb);
            *bg = gb;
            let rho = fluid.density[i];
            *s = rho0 - (rho + dt * div);
            *a_ii = -dt2 / (rho * rho) * ((g + gb).norm_squared() + fluid.mass[i] * g2);
        });

    let mut stats = PressureStats::default();
    let min_diag = 1e-12 * dt2 / rho0;
    let density = fluid.density;
    loop {
        work.p_over_rho2
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, q)| *q = p[i] / (density[i] * density[i]));
        fluid.accelerations(&work.p_over_rho2, &work.boundary_grad, &mut work.accel);
        let accel = &work.accel;
        let (source, diagonal, boundary_grad) = (&work.source, &work.diagonal, &work.boundary_grad);
        p.par_iter_mut()
            .zip(work.error.par_iter_mut())
            .enumerate()
            .for_each(|(i, (pi, err))| {
                let mut ap = 0.0;
                for k in fluid.fluid.range(i) {
                    let j = fluid.fluid.index(k);
                    ap += fluid.mass[j] * (accel[i] - accel[j]).dot(fluid.fluid.grad_w(k));
                }
                ap += accel[i].dot(&boundary_grad[i]);
                ap *= dt2;
                // Predicted relative density error with the current pressures; rarefaction with p = 0 is no error.
                let e = (ap - source[i]) / rho0;
                *err = if *pi > 0.0 { e } else { e.max(0.0) };
                *pi = if diagonal[i].abs() > min_diag {
                    (*pi + settings.omega * (source[i] - ap) / diagonal[i]).max(0.0)
                } else {
                    0.0
                };
            });
        stats.iterations += 1;
        let error = &work.error;
        let avg = sum_deterministic(n, |i| error[i].abs()) / n.max(1) as Real;
        stats.history.push(avg);
        stats.density_error_avg = avg;
        if stats.iterations >= settings.min_iterations && avg <= settings.tolerance {
            stats.converged = true;
            break;
        }
        if stats.iterations >= settings.max_iterations {
            break;
        }
    }
    stats.density_error_max = max_deterministic(n, |i| work.error[i].max(0.0));
    work.p_over_rho2
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, q)| *q = p[i] / (density[i] * density[i]));
    fluid.accelerations(&work.p_over_rho2, &work.boundary_grad, accel_out);
    stats
}
