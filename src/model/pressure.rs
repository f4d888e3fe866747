//! Implicit incompressible SPH (Ihmsen et al. 2014): the pressure Poisson equation of Eq. 5,
//! `Δt² ∇²p = ρ⁰ − ρ*`, solved with relaxed Jacobi and pressure clamped at zero (only compression acts).
//!
//! **Walls are part of the pressure system.** Each wall sample `b` is a particle of mass `m_b = ρ⁰ V_b` (Akinci
//! volume; the fluid's volume on the hexagonal lattice, `scene::sampling`) and density `ρ⁰` that never moves, with its own unknown pressure `p_b ≥ 0` and its own row: the fluid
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
//!
//! **Porous skeletons (Eq. 5–7, 17).** A fixed porous body enters like a boundary of volume `(1 − φ_k) V_k` per
//! solid particle: it adds `ρ_f⁰ Σ_k (1 − φ_k) V_k v_ik·∇W_ik` to the fluid's density change (Eq. 6) and its part
//! to `g_i` and the diagonal. **Reading of Eq. 7 (our choice):** the paper's one-sided skeleton term
//! `−Σ_k ρ_f⁰ (1 − φ_k) V_k (p_i/ρ̃_i²) ∇W_ik` conserves momentum but its continuum limit is wrong inside a porous
//! body: with fluid fraction `f` it gives the pore water the acceleration `−∇(f p)/ρ⁰`, so at rest the pore
//! pressure must rise `1/f` times faster than hydrostatic (measured: 1.37–1.42 × ρ g depth in a submerged block of
//! φ = 0.8) and the buoyancy depends on the pore pressure profile. We use the symmetric pair form instead,
//! `−Σ_k ρ_f⁰ (1 − φ_k) V_k (p_i/ρ̃_i² + p_k/ρ_f⁰²) ∇W_ik`, with the **pore pressure** `p_k` of a saturated skeleton
//! sample the Shepard average of the fluid pressures around it (`p_k = 0` while its pores are not full, so a dry
//! body takes up water freely). Its continuum limit is `−∇p/ρ⁰` for the pore water and `−(1 − φ) V ∇p` on the
//! skeleton (Archimedes), and the pair force is antisymmetric, so the skeleton's force (Eq. 17 with the `p_k` term)
//! is the exact reaction. Measured in a submerged 2D block (φ = 0.8, r = 1 cm, tolerance 1e-6): pore pressure
//! equal to the surrounding water's within 2 %, buoyancy 0.96 × `ρ⁰ g Σ (1 − φ) V` (1.03 × with the pore water
//! sampled as a random subset of the lattice, see `scene::sampling`). Making `p_k` an unknown with a
//! row of its own (like the walls) was tried and gave 1.25–1.9 × (the extra constraints over-determine the pore
//! water).
//!
//! **Divergence-free solve (our addition, not in the paper; optional).** [`Target::Divergence`] solves the same
//! system with the source `−Δt Dρ/Dt` of the velocities alone, without `ρ⁰ − ρ_i` (the divergence-free solver of
//! DFSPH, Bender & Koschier 2015), on the start-of-step velocities (`Simulation::solve_divergence`). Stopped at
//! its tolerance, a density solve leaves up to that much compression, which the next one turns into velocity; the
//! divergence solve takes that velocity out again. Same pair forces, so it conserves momentum too.
//!
//! **Compression correction limit (our addition, not in the paper).** The source's existing-error part `ρ⁰ − ρ_i` is
//! bounded below by `−κ ρ⁰` (`PressureSolverSettings::max_correction`, default κ = 0.02): a particle that starts a
//! step compressed by δ > κ has κ of it removed in this step and the rest over the next ones. Without the bound
//! the projection removes any compression in one step and gives the particles a velocity of about `δ · 2r / Δt`,
//! which grows as Δt shrinks and has no physical origin (the incompressible model stores no energy in
//! compression). Measured in `stability_study`'s overlap case (fluid sampled inside a φ = 0.5 block, δ ≈ 1):
//! without the bound the first step's kinetic energy is 135 J against the 47 J the scene can supply; κ = 0.2 gives
//! 61 J at step 2, κ = 0.1 pushes a particle through the floor at step 6, κ = 0.05 throws water over the tank's
//! rim, κ = 0.02 stays below 2.8 J and κ = 0.01 below 1.5 J. In running flows single particles start a step 1–6 %
//! compressed now and then (a particle landing on the surface or entering a pore; dam study, 2D), so the bound
//! does act there too, gently: with κ = 0.02 the quick studies' figures move within their scatter (dam line RMS
//! 4.05 / 3.35 → 3.87 / 3.52 % of H, water column per-particle RMS 4.81 → 4.93 %, porosity and Darcy figures in
//! the fourth digit). κ = 0.01 was rejected: the water column's RMS rose to 5.9 % (its initial settling is slower).

use crate::math::{max_deterministic, sum_deterministic, Real, Vector};
use crate::neighbors::NeighborList;
use crate::scene::PressureSolverSettings;
use rayon::prelude::*;

/// Wall samples whose Jacobi diagonal is below this fraction of the strongest wall diagonal of the step are not
/// unknowns (their pressure stays 0). Measured on the quick water-column study (r = 1 cm): 0 diverges in 3D,
/// 0.1 gives pressure RMS 5.3 % and rest speed 4.8e-3 √(gL), 0.3 gives 4.8 % and 1.6e-3 √(gL). The same rule
/// applies to the skeleton samples, against the strongest skeleton diagonal.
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

/// Source, Jacobi diagonal and error of the rows of one set of static samples.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct SampleRows {
    source: Vec<Real>,
    diagonal: Vec<Real>,
    error: Vec<Real>,
    active: usize,
}

/// Reusable per-particle buffers of the pressure solve.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PressureWorkspace<const D: usize> {
    source: Vec<Real>,
    diagonal: Vec<Real>,
    accel: Vec<Vector<D>>,
    error: Vec<Real>,
    p_over_rho2: Vec<Real>,
    boundary_grad: Vec<Vector<D>>,
    /// `G_i = Σ_j m_j ∇W_ij + Σ_b ρ⁰ V_b ∇W_ib` over fluid, walls and skeletons, fixed over the solve.
    total_grad: Vec<Vector<D>>,
    /// `m_i a_i` of the current iterate.
    mass_accel: Vec<Vector<D>>,
    walls: SampleRows,
    /// `h_i = Σ_b (V_b/ρ⁰) ‖∇W_ib‖` over the walls per fluid particle, for the wall rows' diagonal bound.
    sample_gradient_norm: Vec<Real>,
    /// `Σ_i V_i W_ki` per skeleton sample: the Shepard denominator of the pore pressure.
    pore_weight: Vec<Real>,
}

/// Samples that carry a pressure of their own but do not move during the solve: wall samples (volumes `V_b`)
/// or the skeleton of fixed porous bodies (volumes `(1 − φ_k) V_k`). The fluid feels each as a particle of mass
/// `ρ⁰ V` and density `ρ⁰`.
#[derive(Clone, Copy)]
pub struct StaticSamples<'a, const D: usize> {
    /// Fluid → sample neighbours with cached kernel values, one list per fluid particle.
    pub from_fluid: &'a NeighborList<D>,
    /// Sample → fluid neighbours (the transpose).
    pub to_fluid: &'a NeighborList<D>,
    /// Volumes `V`.
    pub volume: &'a [Real],
    /// Velocities (`None`: at rest).
    pub velocity: Option<&'a [Vector<D>]>,
    /// Which samples carry a pressure (`None`: all). A skeleton sample only when its pores are full.
    pub eligible: Option<&'a [bool]>,
}

impl<const D: usize> StaticSamples<'_, D> {
    fn len(&self) -> usize {
        self.volume.len()
    }

    fn velocity(&self, b: usize) -> Vector<D> {
        self.velocity.map_or(Vector::<D>::zeros(), |v| v[b])
    }
}

/// Fluid, wall and skeleton state the pressure solve reads.
pub struct FluidView<'a, const D: usize> {
    /// Fluid masses.
    pub mass: &'a [Real],
    /// Fluid densities of this step (Eq. 4; Eq. 1 without solids).
    pub density: &'a [Real],
    /// Fluid velocities after all non-pressure forces, `v*`.
    pub velocity: &'a [Vector<D>],
    /// Fluid–fluid neighbours with cached kernel values.
    pub fluid: &'a NeighborList<D>,
    /// Wall samples.
    pub walls: StaticSamples<'a, D>,
    /// Skeleton samples of fixed porous bodies (empty lists without porous bodies).
    pub solids: StaticSamples<'a, D>,
    /// `ρ_f⁰`.
    pub rest_density: Real,
}

impl<const D: usize> FluidView<'_, D> {
    /// `Σ_b ρ⁰ V_b ∇W_ib` over the walls and skeletons around fluid particle `i` (the part of `g_i` whose samples
    /// do not accelerate in the solve).
    fn static_gradient(&self, i: usize) -> Vector<D> {
        let mut gb = Vector::<D>::zeros();
        for set in [&self.walls, &self.solids] {
            let list = set.from_fluid;
            for (b, grad) in list.gradients(i) {
                gb += grad * (self.rest_density * set.volume[b]);
            }
        }
        gb
    }

    /// [`accelerations`](Self::accelerations) for fluid pressures `p`, filling the scratch buffer `p_over_rho2`.
    fn accelerations_of(
        &self,
        p: &[Real],
        wall_p: &[Real],
        solid_p: &[Real],
        boundary_grad: &[Vector<D>],
        p_over_rho2: &mut [Real],
        out: &mut [Vector<D>],
    ) {
        p_over_rho2
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, q)| *q = p[i] / (self.density[i] * self.density[i]));
        self.accelerations(p_over_rho2, wall_p, solid_p, boundary_grad, out);
    }

    /// Pressure accelerations of the fluid for `p_over_rho2 = p/ρ²` (fluid) and sample pressures `wall_p`,
    /// `solid_p`, with `boundary_grad_i = Σ_b ρ⁰ V_b ∇W_ib` over both sample sets precomputed for the step.
    fn accelerations(
        &self,
        p_over_rho2: &[Real],
        wall_p: &[Real],
        solid_p: &[Real],
        boundary_grad: &[Vector<D>],
        out: &mut [Vector<D>],
    ) {
        let inv_rho0 = 1.0 / self.rest_density;
        out.par_iter_mut().enumerate().for_each(|(i, a)| {
            let pi = p_over_rho2[i];
            let mut acc = boundary_grad[i] * (-pi);
            for (j, grad) in self.fluid.gradients(i) {
                acc -= grad * (self.mass[j] * (pi + p_over_rho2[j]));
            }
            for (set, pressure) in [(&self.walls, wall_p), (&self.solids, solid_p)] {
                let list = set.from_fluid;
                for (b, grad) in list.gradients(i) {
                    let pb = pressure[b];
                    if pb > 0.0 {
                        // m_b p_b / ρ⁰² with m_b = ρ⁰ V_b.
                        acc -= grad * (set.volume[b] * pb * inv_rho0);
                    }
                }
            }
            *a = acc;
        });
    }
}

/// The pressure accelerations of the fluid for given fluid, wall and skeleton pressures (the force law of
/// [`solve`], Eq. 7 with the sample pressures), written into `out`.
pub fn pressure_accelerations<const D: usize>(
    fluid: &FluidView<'_, D>,
    p: &[Real],
    wall_p: &[Real],
    solid_p: &[Real],
    out: &mut [Vector<D>],
) {
    let boundary_grad: Vec<Vector<D>> = (0..p.len())
        .into_par_iter()
        .map(|i| fluid.static_gradient(i))
        .collect();
    let mut p_over_rho2 = vec![0.0; p.len()];
    fluid.accelerations_of(p, wall_p, solid_p, &boundary_grad, &mut p_over_rho2, out);
}

/// Sources, diagonal bounds and eligibility of the rows of one sample set (see [`solve`]).
fn setup_rows<const D: usize>(
    fluid: &FluidView<'_, D>,
    set: &StaticSamples<'_, D>,
    h: &[Real],
    dt: Real,
    rows: &mut SampleRows,
) {
    let n = set.len();
    rows.source.resize(n, 0.0);
    rows.diagonal.resize(n, 0.0);
    rows.error.resize(n, 0.0);
    let v = fluid.velocity;
    let dt2 = dt * dt;
    let list = set.to_fluid;
    rows.source
        .par_iter_mut()
        .zip(rows.diagonal.par_iter_mut())
        .enumerate()
        .for_each(|(b, (s, a_bb))| {
            if set.eligible.is_some_and(|e| !e[b]) {
                *s = 0.0;
                *a_bb = 0.0;
                return;
            }
            let vb = set.velocity(b);
            let mut div = 0.0;
            let mut bound = 0.0;
            for k in list.range(b) {
                let i = list.index(k);
                div += fluid.mass[i] * (vb - v[i]).dot(&list.grad_w(k));
                bound += fluid.mass[i] * list.grad_w(k).norm() * h[i];
            }
            *s = -dt * div;
            *a_bb = -dt2 * bound;
        });
    // Samples that barely touch the fluid (second wall layer, edges of the support) have rows with a tiny
    // diagonal: their pressure hardly changes any density, so Jacobi lets it grow without bound across steps
    // (10⁸ Pa after 60 steps of a 3D dam break). Only samples coupled to the fluid with at least
    // `WALL_COUPLING_FRACTION` of this step's strongest coupling in their set are unknowns; the others keep 0.
    let strongest = rows
        .diagonal
        .iter()
        .fold(0.0 as Real, |m, d| m.max(d.abs()));
    rows.diagonal.par_iter_mut().for_each(|d| {
        if d.abs() < WALL_COUPLING_FRACTION * strongest {
            *d = 0.0;
        }
    });
    let min_diag = min_diagonal(dt, fluid.rest_density);
    rows.active = rows.diagonal.iter().filter(|d| d.abs() > min_diag).count();
}

fn min_diagonal(dt: Real, rho0: Real) -> Real {
    1e-12 * dt * dt / rho0
}

/// One relaxed Jacobi sweep over the rows of a sample set; returns the average error of its active rows.
fn sweep_rows<const D: usize>(
    fluid: &FluidView<'_, D>,
    set: &StaticSamples<'_, D>,
    rows: &mut SampleRows,
    mass_accel: &[Vector<D>],
    dt: Real,
    omega: Real,
    pressure: &mut [Real],
) -> Real {
    let rho0 = fluid.rest_density;
    let min_diag = min_diagonal(dt, rho0);
    let dt2 = dt * dt;
    let list = set.to_fluid;
    let (source, diagonal) = (&rows.source, &rows.diagonal);
    pressure
        .par_iter_mut()
        .zip(rows.error.par_iter_mut())
        .enumerate()
        .for_each(|(b, (pb, err))| {
            if diagonal[b].abs() <= min_diag {
                *pb = 0.0;
                *err = 0.0;
                return;
            }
            let mut ap = 0.0;
            for (i, grad) in list.gradients(b) {
                ap -= mass_accel[i].dot(&grad);
            }
            ap *= dt2;
            let e = (ap - source[b]) / rho0;
            *err = if *pb > 0.0 { e } else { e.max(0.0) };
            *pb = (*pb + omega * (source[b] - ap) / diagonal[b]).max(0.0);
        });
    let error = &rows.error;
    sum_deterministic(error.len(), |b| error[b].abs()) / rows.active.max(1) as Real
}

/// Pore pressure of each saturated skeleton sample: the Shepard average `Σ_i V_i p_i W_ki / Σ_i V_i W_ki` of the
/// fluid pressures around it (`V_i = m_i/ρ̃_i`); 0 where the pores are not full.
fn interpolate_pore_pressure<const D: usize>(
    fluid: &FluidView<'_, D>,
    p: &[Real],
    solid_p: &mut [Real],
) {
    let set = &fluid.solids;
    let list = set.to_fluid;
    solid_p.par_iter_mut().enumerate().for_each(|(k, pk)| {
        if set.eligible.is_some_and(|e| !e[k]) {
            *pk = 0.0;
            return;
        }
        let (mut num, mut den) = (0.0, 0.0);
        for (i, w_ki) in list.kernels(k) {
            let w = fluid.mass[i] / fluid.density[i] * w_ki;
            num += w * p[i];
            den += w;
        }
        *pk = if den > 0.0 { num / den } else { 0.0 };
    });
}

/// Weights of the pore-pressure path in the fluid rows' Jacobi diagonal (see [`add_pore_pressure_diagonal`]): the
/// full bound where the pore water is under-resolved (local fluid fraction below `(2/3)^D`, pore spacing beyond
/// 0.75 H, as in `Simulation::warnings`), a quarter of it elsewhere. Measured with one weight everywhere: 0.05
/// already stops the first-step divergence of sparse pore water; 2 over-damps Jacobi so that the solve meets the
/// average tolerance with pores still under-compressed (porosity study, 3D φ = 0.4: mean Eq. 4 density 1.2e-3 below
/// ρ⁰; 0.5 gives 8e-5 below), but 0.5 and 1 let a 2D φ = 0.3 block (under-resolved) blow up at step 13 and 17.
pub const PORE_PRESSURE_DIAGONAL: (Real, Real) = (2.0, 0.5);

/// Adds to each fluid row's Jacobi diagonal a bound on how much its own pressure changes its density through the
/// pore pressures `p_k` it takes part in (the Shepard average of [`interpolate_pore_pressure`], so
/// `∂p_k/∂p_i = θ_ki = V_i W_ki / Σ_i' V_i' W_ki'`). The plain IISPH diagonal misses this path. For sparse pore
/// water (3D φ ≤ 0.3, 2D φ ≤ 0.4: pore particles barely within each other's support) it is the dominant coupling
/// and Jacobi diverged in the first step (measured: the average error grew ×1.07 per iteration in 3D at φ = 0.3,
/// ×3.7 in 2D). The bound, `2 Δt² t_i u_i` with `t_i = Σ_k (V_k/ρ⁰) θ_ki ‖∇W_ik‖` (how fast `a_i` moves with `p_i`
/// through the `p_k`) and `u_i = Σ_j m_j ‖∇W_ij‖ + Σ_k ρ⁰ V_k ‖∇W_ik‖` (how fast the densities of `i` and its
/// neighbours move with an acceleration), the factor 2 for the own and the neighbours' accelerations, follows the
/// same rule as the wall rows' bound in [`solve`]: a larger Jacobi diagonal slows convergence but cannot diverge.
fn add_pore_pressure_diagonal<const D: usize>(
    fluid: &FluidView<'_, D>,
    dt: Real,
    pore_weight: &mut Vec<Real>,
    diagonal: &mut [Real],
) {
    let set = &fluid.solids;
    let to_fluid = set.to_fluid;
    pore_weight.resize(set.len(), 0.0);
    pore_weight.par_iter_mut().enumerate().for_each(|(k, den)| {
        *den = if set.eligible.is_some_and(|e| !e[k]) {
            0.0
        } else {
            to_fluid
                .range(k)
                .map(|q| {
                    let i = to_fluid.index(q);
                    fluid.mass[i] / fluid.density[i] * to_fluid.w(q)
                })
                .sum()
        };
    });
    let inv_rho0 = 1.0 / fluid.rest_density;
    let from_fluid = set.from_fluid;
    let den = &*pore_weight;
    diagonal.par_iter_mut().enumerate().for_each(|(i, a_ii)| {
        let v_i = fluid.mass[i] / fluid.density[i];
        let (mut t, mut u, mut skeleton) = (0.0, 0.0, 0.0);
        for q in from_fluid.range(i) {
            let k = from_fluid.index(q);
            skeleton += set.volume[k] * from_fluid.w(q);
            let g = from_fluid.grad_w(q).norm();
            u += fluid.rest_density * set.volume[k] * g;
            if den[k] > 0.0 {
                t += set.volume[k] * inv_rho0 * (v_i * from_fluid.w(q) / den[k]) * g;
            }
        }
        if t == 0.0 {
            return;
        }
        for q in fluid.fluid.range(i) {
            u += fluid.mass[fluid.fluid.index(q)] * fluid.fluid.grad_w(q).norm();
        }
        let sparse = 1.0 - skeleton < (2.0 as Real / 3.0).powi(D as i32);
        let (under_resolved, resolved) = PORE_PRESSURE_DIAGONAL;
        let weight = if sparse { under_resolved } else { resolved };
        *a_ii -= weight * dt * dt * t * u;
    });
}

/// What a pressure solve makes zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// The predicted density error `ρ* − ρ⁰` after the step (Eq. 5, IISPH): source `ρ⁰ − ρ_i − Δt Σ_j m_j v*_ij·∇W_ij`,
    /// stopping at `PressureSolverSettings::tolerance`.
    Density,
    /// The density change rate `Dρ/Dt` of the velocities alone (the divergence-free solve of DFSPH, Bender &
    /// Koschier 2015): source `−Δt Σ_j m_j v_ij·∇W_ij` without the existing error `ρ⁰ − ρ_i`, stopping when the
    /// average `Δt |Dρ/Dt| / ρ⁰` is at most `tolerance`.
    Divergence {
        /// Average relative density change per step at which the solve stops.
        tolerance: Real,
    },
}

/// Replaces the warm start of the fluid and wall pressures by its Shepard average, `p_i ← Σ_j V_j W_ij p_j /
/// Σ_j V_j W_ij` over the fluid and wall samples around each (self included; a wall sample averages itself and
/// the fluid around it). Our addition, not in the paper; `PressureSolverSettings::smooth_warm_start`.
///
/// **Why.** Pressures that alternate from particle to particle (row by row, or in a checkerboard) are in the
/// null space of the symmetric pressure gradient on a regular lattice: by the mirror symmetry of each
/// neighbourhood they exert no force, so they are in the null space of `A = D·G` too, and relaxed Jacobi, whose
/// update is the residual divided by a diagonal that is not uniform (it is smaller at walls and at the free
/// surface), adds to them in every solve and never takes them out; the warm start carries them from step to step.
/// They do not move the water but they are what a per-particle pressure shows: in the quick water column on the
/// hexagonal lattice (tolerance 1e-6), after 0.06 s, row-alternating pressures of ±2–6 % of `ρ g L` growing with
/// depth (RMS 3.5 % against 2.0 % with the smoothed start), after 8 s of settling and 1 s at rest 6.3 % against
/// 1.5 %. The Shepard average damps these modes and keeps smooth fields (it is exact for a constant and, in the
/// bulk of a regular lattice, for a linear field); the solve then rebuilds whatever the density constraint does
/// need, so the converged pressure still meets the tolerance, and from a better start: at tolerance 1e-7 the
/// same column takes 304 Jacobi iterations a step against 1294 (RMS 1.4 % against 2.0 %). On a disordered
/// packing the alternating modes are only nearly null and carry the forces the packing needs, so the solve has to
/// rebuild them every step: the column started on the square lattice takes 1249 iterations a step against 181,
/// for 5.4 % against 5.6 %. Hence off by default, for scenes that keep their lattice. The skeletons' pore
/// pressures are left as they are.
pub fn smooth_warm_start<const D: usize>(
    fluid: &FluidView<'_, D>,
    w_zero: Real,
    p: &mut [Real],
    wall_p: &mut [Real],
) {
    let volume = |i: usize| fluid.mass[i] / fluid.density[i];
    let walls = &fluid.walls;
    let smooth_fluid: Vec<Real> = (0..p.len())
        .into_par_iter()
        .map(|i| {
            let (mut sum, mut weight) = (volume(i) * w_zero * p[i], volume(i) * w_zero);
            for (j, w) in fluid.fluid.kernels(i) {
                sum += volume(j) * w * p[j];
                weight += volume(j) * w;
            }
            for (b, w) in walls.from_fluid.kernels(i) {
                sum += walls.volume[b] * w * wall_p[b];
                weight += walls.volume[b] * w;
            }
            sum / weight
        })
        .collect();
    let smooth_walls: Vec<Real> = (0..wall_p.len())
        .into_par_iter()
        .map(|b| {
            let (mut sum, mut weight) = (
                walls.volume[b] * w_zero * wall_p[b],
                walls.volume[b] * w_zero,
            );
            for (i, w) in walls.to_fluid.kernels(b) {
                sum += volume(i) * w * p[i];
                weight += volume(i) * w;
            }
            sum / weight
        })
        .collect();
    p.copy_from_slice(&smooth_fluid);
    wall_p.copy_from_slice(&smooth_walls);
}

/// Solves for the fluid pressures `p`, wall pressures `wall_p` and skeleton pore pressures `solid_p` (warm starts
/// on entry) that make `target` zero and writes the fluid's pressure accelerations into `accel_out`.
#[allow(clippy::too_many_arguments)] // three pressure sets and their outputs; bundling them would hide which is which
pub fn solve<const D: usize>(
    fluid: &FluidView<'_, D>,
    dt: Real,
    settings: &PressureSolverSettings,
    target: Target,
    work: &mut PressureWorkspace<D>,
    p: &mut [Real],
    wall_p: &mut [Real],
    solid_p: &mut [Real],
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
    work.total_grad.resize(n, Vector::<D>::zeros());
    work.mass_accel.resize(n, Vector::<D>::zeros());
    let dt2 = dt * dt;
    let v = fluid.velocity;

    // Fluid rows: source ρ⁰ − ρ*, diagonal a_ii and g_b = Σ_b ρ⁰ V_b ∇W_ib over walls and skeletons (Eq. 6:
    // the skeleton enters the fluid's density change like a boundary of volume (1 − φ_k) V_k).
    work.source
        .par_iter_mut()
        .zip(work.diagonal.par_iter_mut())
        .zip(work.boundary_grad.par_iter_mut())
        .zip(work.total_grad.par_iter_mut())
        .enumerate()
        .for_each(|(i, (((s, a_ii), bg), tg))| {
            let mut div = 0.0;
            let mut g = Vector::<D>::zeros();
            let mut g2 = 0.0;
            for (j, gw) in fluid.fluid.gradients(i) {
                div += fluid.mass[j] * (v[i] - v[j]).dot(&gw);
                g += gw * fluid.mass[j];
                g2 += fluid.mass[j] * gw.norm_squared();
            }
            let gb = fluid.static_gradient(i);
            div += v[i].dot(&gb);
            // Moving samples (rigid skeletons) take their own velocity out of the relative velocity.
            for set in [&fluid.walls, &fluid.solids] {
                if set.velocity.is_some() {
                    let list = set.from_fluid;
                    for k in list.range(i) {
                        let b = list.index(k);
                        div -= set.velocity(b).dot(&list.grad_w(k)) * (rho0 * set.volume[b]);
                    }
                }
            }
            *bg = gb;
            *tg = g + gb;
            let rho = fluid.density[i];
            let existing = match target {
                Target::Density => (rho0 - rho).max(-settings.max_correction * rho0),
                Target::Divergence { .. } => 0.0,
            };
            *s = existing - dt * div;
            *a_ii = -dt2 / (rho * rho) * (tg.norm_squared() + fluid.mass[i] * g2);
        });
    if fluid.solids.eligible.is_some_and(|e| e.iter().any(|&x| x)) {
        add_pore_pressure_diagonal(fluid, dt, &mut work.pore_weight, &mut work.diagonal);
    }
    // Sample rows: source −Δt Dρ_b/Dt and a Jacobi diagonal. Neighbouring samples share their fluid neighbours
    // and are coupled about as strongly as each is to itself, so the plain diagonal `a_bb` lets Jacobi diverge.
    // The rows use the bound `R_b = Δt² Σ_i m_i ‖∇W_bi‖ h_i ≥ Σ_b' |A_bb'|` instead, with
    // `h_i = Σ_b' (m_b'/ρ⁰²) ‖∇W_ib'‖`, which makes the wall block diagonally dominant.
    work.sample_gradient_norm.resize(n, 0.0);
    work.sample_gradient_norm
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, hi)| {
            let list = fluid.walls.from_fluid;
            *hi = list
                .range(i)
                .map(|k| fluid.walls.volume[list.index(k)] * list.grad_w(k).norm())
                .sum::<Real>()
                / rho0;
        });
    setup_rows(
        fluid,
        &fluid.walls,
        &work.sample_gradient_norm,
        dt,
        &mut work.walls,
    );

    let tolerance = match target {
        Target::Density => settings.tolerance,
        Target::Divergence { tolerance } => tolerance,
    };
    let mut stats = PressureStats::default();
    let min_diag = min_diagonal(dt, rho0);
    loop {
        fluid.accelerations_of(
            p,
            wall_p,
            solid_p,
            &work.boundary_grad,
            &mut work.p_over_rho2,
            &mut work.accel,
        );
        let accel = &work.accel;
        work.mass_accel
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, ma)| *ma = accel[i] * fluid.mass[i]);
        let mass_accel = &work.mass_accel;
        let (source, diagonal, total_grad) = (&work.source, &work.diagonal, &work.total_grad);
        // `Σ_j m_j (a_i − a_j)·∇W_ij + a_i·Σ_b ρ⁰ V_b ∇W_ib = a_i·G_i − Σ_j m_j a_j·∇W_ij`: one gathered vector
        // per pair.
        p.par_iter_mut()
            .zip(work.error.par_iter_mut())
            .enumerate()
            .for_each(|(i, (pi, err))| {
                let mut ap = accel[i].dot(&total_grad[i]);
                for (j, grad) in fluid.fluid.gradients(i) {
                    ap -= mass_accel[j].dot(&grad);
                }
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
        let wall_avg = sweep_rows(
            fluid,
            &fluid.walls,
            &mut work.walls,
            mass_accel,
            dt,
            settings.omega,
            wall_p,
        );
        interpolate_pore_pressure(fluid, p, solid_p);
        stats.iterations += 1;
        let error = &work.error;
        let avg = sum_deterministic(n, |i| error[i].abs()) / n.max(1) as Real;
        stats.history.push(avg);
        stats.density_error_avg = avg;
        stats.wall_error_avg = wall_avg;
        if stats.iterations >= settings.min_iterations && avg <= tolerance && wall_avg <= tolerance
        {
            stats.converged = true;
            break;
        }
        if stats.iterations >= settings.max_iterations {
            break;
        }
    }
    stats.density_error_max = max_deterministic(n, |i| work.error[i].max(0.0));
    interpolate_pore_pressure(fluid, p, solid_p);
    fluid.accelerations_of(
        p,
        wall_p,
        solid_p,
        &work.boundary_grad,
        &mut work.p_over_rho2,
        accel_out,
    );
    stats
}

/// Eq. 17, extended by the pore pressure: the pressure force of the fluid on each skeleton sample,
/// `f_k = Σ_i m_i ρ⁰ V_k^s (p_i/ρ̃_i² + p_k/ρ⁰²) ∇W_ik` with `V_k^s = (1 − φ_k) V_k`, the exact reaction of the
/// skeleton term of the fluid's pressure acceleration (so the pair forces cancel), written into `out`.
pub fn skeleton_forces<const D: usize>(
    fluid: &FluidView<'_, D>,
    pressure: &[Real],
    solid_pressure: &[Real],
    out: &mut [Vector<D>],
) {
    let rho0 = fluid.rest_density;
    let set = &fluid.solids;
    // Per skeleton sample over its fluid neighbours (the transposed lists hold ∇W_ki = −∇W_ik).
    let list = set.to_fluid;
    out.par_iter_mut().enumerate().for_each(|(k, f)| {
        let pk = solid_pressure[k] / (rho0 * rho0);
        let mut sum = Vector::<D>::zeros();
        for p in list.range(k) {
            let i = list.index(p);
            let q = pressure[i] / (fluid.density[i] * fluid.density[i]);
            sum -= list.grad_w(p) * (fluid.mass[i] * (q + pk));
        }
        *f = sum * (rho0 * set.volume[k]);
    });
}
