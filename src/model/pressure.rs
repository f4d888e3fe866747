//! Implicit incompressible SPH (Ihmsen et al. 2014): the pressure Poisson equation of Eq. 5,
//! `Δt² ∇²p = ρ⁰ − ρ*`, solved with relaxed Jacobi and pressure clamped at zero (only compression acts).
//!
//! **Walls are part of the pressure system.** Each wall sample `b` is a particle of mass `m_b = ρ⁰ V_b` (Akinci
//! volume) and density `ρ⁰` that never moves, with its own unknown pressure `p_b ≥ 0` and its own row: the fluid
//! may not change the wall's density (impermeability, `Dρ_b/Dt = 0`). The fluid feels the wall through the same
//! symmetric pair force as another fluid particle. Written in the pressure-acceleration form:
//! ```text
//! a_i  = −Σ_j m_j (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij − Σ_b m_b (p_i/ρ_i² + p_b/ρ⁰²) ∇W_ib
//! Ap_i = Δt² [ Σ_j m_j (a_i − a_j)·∇W_ij + Σ_b m_b a_i·∇W_ib ]        (fluid density change the pressures cause)
//! Ap_b = −Δt² Σ_i m_i a_i·∇W_bi                                        (wall density change, a_b = 0)
//! p ← max(0, p + ω (s − Ap) / a_diag)
//! ```
//! with sources `s_i = ρ⁰ − ρ_i − Δt [Σ_j m_j v*_ij·∇W_ij + Σ_b m_b v*_i·∇W_ib]` and `s_b = Δt Σ_i m_i v*_i·∇W_bi`,
//! and diagonals `a_ii = −(Δt²/ρ_i²)(‖g_i‖² + m_i Σ_j m_j ‖∇W_ij‖²)` (`g_i = Σ_j m_j ∇W_ij + Σ_b m_b ∇W_ib`),
//! and for the walls the diagonally dominant bound `−Δt² Σ_i m_i ‖∇W_bi‖ Σ_b' (m_b'/ρ⁰²) ‖∇W_ib'‖` in place of the
//! exact `a_bb = −(Δt² m_b/ρ⁰²) Σ_i m_i ‖∇W_bi‖²` (see `solve`).
//!
//! Why: with the wall pressure a sample of its own, a uniform pressure exerts no net force on a fluid particle next
//! to a wall (the neighbourhood looks like fluid to it), so the hydrostatic state is a discrete equilibrium; and the
//! pressure gradient is the negative adjoint of the divergence, walls included, so the pressure does no work on
//! the flow the solve makes incompressible. The two common shortcuts each break one of these (measured here):
//! mirroring `p_b = p_i` with factor 1 (Akinci 2012, SPlisHSPlasH) pushes wall-adjacent fluid into the wall with
//! `p/ρ ‖g‖` at uniform pressure (about 10 g at the bottom of a 0.3 m column), and factor 2 is not adjoint and
//! pumps energy into a resting column. All pair forces are antisymmetric, so momentum is conserved (the walls take
//! the reaction). Measured on the quick water-column study against factor 1: pressure RMS 10.6 % → 4.8 % of ρgL,
//! residual speed 4.9e-3 → 1.6e-3 √(gL); the cost is about twice the iterations (3D dam break: 9.6 vs 4.5).

use crate::math::{max_deterministic, sum_deterministic, Real, Vector};
use crate::neighbors::NeighborList;
use crate::scene::PressureSolverSettings;
use rayon::prelude::*;

/// Wall samples whose Jacobi diagonal is below this fraction of the strongest wall diagonal of the step are not
/// unknowns (their pressure stays 0). Measured on the quick water-column study (r = 1 cm): 0 diverges in 3D,
/// 0.1 gives pressure RMS 5.3 % and rest speed 4.8e-3 √(gL), 0.3 gives 4.8 % and 1.6e-3 √(gL).
pub const WALL_COUPLING_FRACTION: Real = 0.3;

/// Result of one pressure solve.
#[derive(Clone, Debug, Default)]
pub struct PressureStats {
    /// Jacobi iterations.
    pub iterations: usize,
    /// Average predicted relative density error of the fluid after the last iteration.
    pub density_error_avg: Real,
    /// Largest predicted relative compression of any fluid particle after the last iteration.
    pub density_error_max: Real,
    /// Average relative density change of the active wall samples (the impermeability residual).
    pub wall_error_avg: Real,
    /// Whether the fluid and wall errors both reached the tolerance.
    pub converged: bool,
    /// Average fluid error after each iteration.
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
    wall_source: Vec<Real>,
    wall_diagonal: Vec<Real>,
    wall_error: Vec<Real>,
    /// `h_i = Σ_b (m_b/ρ⁰²) ‖∇W_ib‖` per fluid particle (times ρ⁰), for the wall rows' diagonal bound.
    wall_gradient_norm: Vec<Real>,
}

/// Fluid and wall state the pressure solve reads.
pub struct FluidView<'a, const D: usize> {
    /// Fluid masses.
    pub mass: &'a [Real],
    /// Fluid densities of this step (Eq. 1).
    pub density: &'a [Real],
    /// Fluid velocities after all non-pressure forces, `v*`.
    pub velocity: &'a [Vector<D>],
    /// Fluid–fluid neighbours with cached kernel values.
    pub fluid: &'a NeighborList<D>,
    /// Fluid–wall neighbours with cached kernel values.
    pub boundary: &'a NeighborList<D>,
    /// Wall–fluid neighbours with cached kernel values.
    pub boundary_fluid: &'a NeighborList<D>,
    /// Akinci wall volumes.
    pub boundary_volume: &'a [Real],
    /// Fluid–solid neighbours with cached kernel values (empty lists without porous bodies).
    pub solid: &'a NeighborList<D>,
    /// Skeleton volumes `(1 − φ_k) V_k` of the solid particles.
    pub skeleton_volume: &'a [Real],
    /// Solid velocities (fixed during the fluid's pressure solve).
    pub solid_velocity: &'a [Vector<D>],
    /// `ρ_f⁰`.
    pub rest_density: Real,
}

impl<const D: usize> FluidView<'_, D> {
    /// Pressure accelerations of the fluid for `p_over_rho2 = p/ρ²` (fluid) and wall pressures `wall_p`, with
    /// `boundary_grad_i = Σ_b m_b ∇W_ib + Σ_k ρ_f⁰ (1 − φ_k) V_k ∇W_ik` precomputed for the step.
    fn accelerations(
        &self,
        p_over_rho2: &[Real],
        wall_p: &[Real],
        boundary_grad: &[Vector<D>],
        out: &mut [Vector<D>],
    ) {
        let inv_rho0_2 = 1.0 / (self.rest_density * self.rest_density);
        out.par_iter_mut().enumerate().for_each(|(i, a)| {
            let pi = p_over_rho2[i];
            let mut acc = boundary_grad[i] * (-pi);
            for k in self.fluid.range(i) {
                let j = self.fluid.index(k);
                acc -= self.fluid.grad_w(k) * (self.mass[j] * (pi + p_over_rho2[j]));
            }
            for k in self.boundary.range(i) {
                let b = self.boundary.index(k);
                let pb = wall_p[b];
                if pb > 0.0 {
                    acc -= self.boundary.grad_w(k)
                        * (self.rest_density * self.boundary_volume[b] * pb * inv_rho0_2);
                }
            }
            *a = acc;
        });
    }
}

/// Solves for the fluid pressures `p` and wall pressures `wall_p` (warm starts on entry) and writes the fluid's
/// pressure accelerations into `accel_out`.
pub fn solve<const D: usize>(
    fluid: &FluidView<'_, D>,
    dt: Real,
    settings: &PressureSolverSettings,
    work: &mut PressureWorkspace<D>,
    p: &mut [Real],
    wall_p: &mut [Real],
    accel_out: &mut [Vector<D>],
) -> PressureStats {
    let n = p.len();
    let nb = wall_p.len();
    let rho0 = fluid.rest_density;
    work.source.resize(n, 0.0);
    work.diagonal.resize(n, 0.0);
    work.accel.resize(n, Vector::<D>::zeros());
    work.error.resize(n, 0.0);
    work.p_over_rho2.resize(n, 0.0);
    work.boundary_grad.resize(n, Vector::<D>::zeros());
    work.wall_source.resize(nb, 0.0);
    work.wall_diagonal.resize(nb, 0.0);
    work.wall_error.resize(nb, 0.0);
    let dt2 = dt * dt;
    let v = fluid.velocity;

    // Fluid rows: source ρ⁰ − ρ*, diagonal a_ii and g_b = Σ_b m_b ∇W_ib.
    work.source
        .par_iter_mut()
        .zip(work.diagonal.par_iter_mut())
        .zip(work.boundary_grad.par_iter_mut())
        .enumerate()
        .for_each(|(i, ((s, a_ii), bg))| {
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
            // Porous skeleton, Eq. 6 and Eq. 7: treated like boundary samples of mass ρ_f⁰ (1 − φ_k) V_k with the
            // one-sided (factor 1) pressure term; it joins g_i, so the diagonal and `Ap` include it unchanged.
            for p in fluid.solid.range(i) {
                let k = fluid.solid.index(p);
                let gs = fluid.solid.grad_w(p) * (rho0 * fluid.skeleton_volume[k]);
                div += (v[i] - fluid.solid_velocity[k]).dot(&gs);
                gb += gs;
            }
            *bg = gb;
            let rho = fluid.density[i];
            *s = rho0 - (rho + dt * div);
            *a_ii = -dt2 / (rho * rho) * ((g + gb).norm_squared() + fluid.mass[i] * g2);
        });
    // Wall rows: source −Δt Dρ_b/Dt and a Jacobi diagonal. Neighbouring wall samples share their fluid neighbours
    // and are coupled about as strongly as each is to itself, so the plain diagonal `a_bb` lets Jacobi diverge.
    // The wall rows use the bound `R_b = Δt² Σ_i m_i ‖∇W_bi‖ h_i ≥ Σ_b' |A_bb'|` instead, with
    // `h_i = Σ_b' (m_b'/ρ⁰²) ‖∇W_ib'‖`, which makes the wall block diagonally dominant.
    let bf = fluid.boundary_fluid;
    work.wall_gradient_norm.resize(n, 0.0);
    work.wall_gradient_norm
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, hi)| {
            let b = &fluid.boundary;
            *hi = b
                .range(i)
                .map(|k| fluid.boundary_volume[b.index(k)] * b.grad_w(k).norm())
                .sum::<Real>()
                / rho0;
        });
    let h = &work.wall_gradient_norm;
    work.wall_source
        .par_iter_mut()
        .zip(work.wall_diagonal.par_iter_mut())
        .enumerate()
        .for_each(|(b, (s, a_bb))| {
            let mut div = 0.0;
            let mut bound = 0.0;
            for k in bf.range(b) {
                let i = bf.index(k);
                div -= fluid.mass[i] * v[i].dot(bf.grad_w(k));
                bound += fluid.mass[i] * bf.grad_w(k).norm() * h[i];
            }
            *s = -dt * div;
            *a_bb = -dt2 * bound;
        });

    // Wall samples that barely touch the fluid (second layer, edges of the support) have rows with a tiny
    // diagonal: their pressure hardly changes any density, so Jacobi lets it grow without bound across steps
    // (10⁸ Pa after 60 steps of a 3D dam break). Only samples coupled to the fluid with at least
    // `WALL_COUPLING_FRACTION` of this step's strongest coupling are unknowns; the others keep p_b = 0.
    let wall_frac = WALL_COUPLING_FRACTION;
    let strongest = work
        .wall_diagonal
        .iter()
        .fold(0.0 as Real, |m, d| m.max(d.abs()));
    work.wall_diagonal.par_iter_mut().for_each(|d| {
        if d.abs() < wall_frac * strongest {
            *d = 0.0;
        }
    });
    let mut stats = PressureStats::default();
    let min_diag = 1e-12 * dt2 / rho0;
    let density = fluid.density;
    let active_walls = work
        .wall_diagonal
        .iter()
        .filter(|d| d.abs() > min_diag)
        .count();
    loop {
        work.p_over_rho2
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, q)| *q = p[i] / (density[i] * density[i]));
        fluid.accelerations(
            &work.p_over_rho2,
            wall_p,
            &work.boundary_grad,
            &mut work.accel,
        );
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
        let (wall_source, wall_diagonal) = (&work.wall_source, &work.wall_diagonal);
        wall_p
            .par_iter_mut()
            .zip(work.wall_error.par_iter_mut())
            .enumerate()
            .for_each(|(b, (pb, err))| {
                if wall_diagonal[b].abs() <= min_diag {
                    *pb = 0.0;
                    *err = 0.0;
                    return;
                }
                let mut ap = 0.0;
                for k in bf.range(b) {
                    ap -= fluid.mass[bf.index(k)] * accel[bf.index(k)].dot(bf.grad_w(k));
                }
                ap *= dt2;
                let e = (ap - wall_source[b]) / rho0;
                *err = if *pb > 0.0 { e } else { e.max(0.0) };
                *pb = (*pb + settings.omega * (wall_source[b] - ap) / wall_diagonal[b]).max(0.0);
            });
        stats.iterations += 1;
        let error = &work.error;
        let avg = sum_deterministic(n, |i| error[i].abs()) / n.max(1) as Real;
        let wall_error = &work.wall_error;
        let wall_avg = sum_deterministic(nb, |b| wall_error[b].abs()) / active_walls.max(1) as Real;
        stats.history.push(avg);
        stats.density_error_avg = avg;
        stats.wall_error_avg = wall_avg;
        if stats.iterations >= settings.min_iterations
            && avg <= settings.tolerance
            && wall_avg <= settings.tolerance
        {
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
    fluid.accelerations(&work.p_over_rho2, wall_p, &work.boundary_grad, accel_out);
    stats
}

/// Eq. 17: the pressure force of the fluid on each solid particle, `f_k = −(1 − φ_k) V_k Σ_i m_i (p_i ρ_f⁰/ρ̃_i²)
/// ∇W_ki`, the exact reaction of the skeleton term of Eq. 7 (so the pair forces cancel). Summed per body.
pub fn buoyancy_per_body<const D: usize>(
    fluid: &FluidView<'_, D>,
    pressure: &[Real],
    body: &[u32],
    bodies: usize,
) -> Vec<Vector<D>> {
    let mut out = vec![Vector::<D>::zeros(); bodies];
    let rho0 = fluid.rest_density;
    for (i, pi) in pressure.iter().enumerate() {
        let q = fluid.mass[i] * pi * rho0 / (fluid.density[i] * fluid.density[i]);
        if q == 0.0 {
            continue;
        }
        for p in fluid.solid.range(i) {
            let k = fluid.solid.index(p);
            // ∇W_ki = −∇W_ik.
            out[body[k] as usize] += fluid.solid.grad_w(p) * (fluid.skeleton_volume[k] * q);
        }
    }
    out
}
