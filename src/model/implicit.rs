//! The strongly coupled implicit velocity system of Eq. 23, solved matrix-free with block-Jacobi preconditioned CG.
//!
//! ```text
//! (M − Δt F) v^{n+1} = M v* + Δt b                                        (Eq. 23)
//! ```
//! `v*` is the velocity after external forces, `F` the sum of the implicit parts of all non-pressure forces
//! (viscosity Eq. 18, drag Eq. 16, capillarity Eq. 15, elasticity Eq. 19) and `b` their right-hand sides. The
//! unknowns are the fluid velocities followed by those of the elastic solid particles, so that drag and adhesion
//! between a fluid and a deforming skeleton are implicit on both sides (strong coupling). Every term is a [`VelocityTerm`]: it adds its matrix-vector product `F v`, its `D × D` diagonal blocks
//! and its right-hand side. For pair forces that are equal and opposite and depend on `v_i − v_j`, `F` is
//! symmetric negative semi-definite, so `M − Δt F` is symmetric positive definite and CG applies.

use crate::math::{ms_since, sum_deterministic, Matrix, Real, Vector, MIN_PARALLEL_LEN};
use rayon::prelude::*;
use std::ops::Range;
use std::time::Instant;

/// One force of the implicit system. Unknowns are indexed `0..n` over all dynamic particles.
pub trait VelocityTerm<const D: usize>: Sync {
    /// Short name for statistics.
    fn name(&self) -> &'static str;
    /// `out_i += (F v)_i`: the force on unknown `i` that is linear in the velocities `v`.
    fn add_product(&self, v: &[Vector<D>], out: &mut [Vector<D>]);
    /// `diag_i += F_ii`, the `D × D` diagonal block of `F`.
    fn add_diagonal(&self, diag: &mut [Matrix<D>]);
    /// `rhs_i += b_i`, the force that does not depend on `v^{n+1}` (none for viscosity).
    fn add_rhs(&self, _rhs: &mut [Vector<D>]) {}
}

/// Result of one CG solve.
#[derive(Clone, Debug, Default)]
pub struct CgStats {
    /// Iterations taken.
    pub iterations: usize,
    /// Final relative residual `‖r‖ / ‖M v* + Δt b‖` (with phases, the largest over the phases).
    pub residual: Real,
    /// Whether the tolerance was reached.
    pub converged: bool,
    /// Relative residual after each iteration (index 0 is the warm start).
    pub history: Vec<Real>,
    /// Number of unknowns (velocities) of the system.
    pub unknowns: usize,
    /// Wall-clock milliseconds of the solve's parts.
    pub timing: CgTiming,
}

/// Where the time of one velocity solve went, wall-clock milliseconds.
#[derive(Clone, Debug, Default)]
pub struct CgTiming {
    /// Per term, `(name, ms)` of building it before the solve (pair coefficients, the elastic rows' rotations
    /// and stresses); filled in by the caller, which builds the terms.
    pub assembly: Vec<(&'static str, Real)>,
    /// Right-hand side, block-Jacobi preconditioner and the warm start's residual (one product).
    pub setup_ms: Real,
    /// The CG iterations, their products included.
    pub iterations_ms: Real,
    /// Per term, in the order given: `(name, ms)` of its products `F v`, the warm start's and every iteration's.
    pub products: Vec<(&'static str, Real)>,
}

impl CgTiming {
    /// The time term `name` spent in products, 0 if it was not part of the solve.
    pub fn product_ms(&self, name: &str) -> Real {
        named(&self.products, name)
    }

    /// The time spent building term `name`, 0 if it was not part of the solve.
    pub fn assembly_ms(&self, name: &str) -> Real {
        named(&self.assembly, name)
    }

    /// The time spent building all terms.
    pub fn total_assembly_ms(&self) -> Real {
        self.assembly.iter().map(|(_, ms)| ms).sum()
    }
}

fn named(entries: &[(&'static str, Real)], name: &str) -> Real {
    entries
        .iter()
        .filter(|(n, _)| *n == name)
        .map(|(_, ms)| ms)
        .sum()
}

fn dot<const D: usize>(a: &[Vector<D>], b: &[Vector<D>]) -> Real {
    sum_deterministic(a.len(), |i| a[i].dot(&b[i]))
}

/// Reusable buffers of the CG solve (no allocation in the step loop once warm).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct CgWorkspace<const D: usize> {
    rhs: Vec<Vector<D>>,
    r: Vec<Vector<D>>,
    z: Vec<Vector<D>>,
    p: Vec<Vector<D>>,
    ap: Vec<Vector<D>>,
    inv_diag: Vec<Matrix<D>>,
}

/// Applies `A x = M x − Δt Σ F x` into `out`, adding each term's time to `products` (one entry per term).
fn apply<const D: usize>(
    mass: &[Real],
    dt: Real,
    terms: &[&dyn VelocityTerm<D>],
    x: &[Vector<D>],
    out: &mut [Vector<D>],
    products: &mut [(&'static str, Real)],
) {
    out.par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .for_each(|o| *o = Vector::<D>::zeros());
    for (t, (_, ms)) in terms.iter().zip(products.iter_mut()) {
        let start = Instant::now();
        t.add_product(x, out);
        *ms += ms_since(start);
    }
    out.par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .enumerate()
        .for_each(|(i, o)| *o = x[i] * mass[i] - *o * dt);
}

/// The relative residual of each phase, `‖r_P‖ / ‖b_P‖` (a phase without right-hand side is measured against the
/// whole `‖b‖`), and their maximum: the solve stops when every phase is below the tolerance. `phases` pairs each
/// phase's rows with its `‖b_P‖` (computed once per solve); empty means one phase of all unknowns.
fn phase_residual<const D: usize>(
    r: &[Vector<D>],
    phases: &[(Range<usize>, Real)],
    b_norm: Real,
) -> Real {
    if phases.is_empty() {
        return dot(r, r).sqrt() / b_norm;
    }
    phases
        .iter()
        .map(|(p, b)| {
            let rp = &r[p.clone()];
            dot(rp, rp).sqrt() / if *b > 0.0 { *b } else { b_norm }
        })
        .fold(0.0, Real::max)
}

/// Solves Eq. 23 for `v` (which holds the warm start on entry and the solution on exit).
///
/// `v_star` is the velocity after external forces, `mass` the particle masses. `phases` splits the unknowns into
/// the phases of a coupled system (the fluid, then the elastic solids): each phase must reach the tolerance
/// relative to its own right-hand side, so that a small phase (a sponge next to a tank of water) is solved as
/// accurately as a large one. An empty `phases` is one phase of all unknowns.
#[allow(clippy::too_many_arguments)] // the system's parts are distinct inputs; bundling them would hide which is which
pub fn solve<const D: usize>(
    mass: &[Real],
    v_star: &[Vector<D>],
    dt: Real,
    terms: &[&dyn VelocityTerm<D>],
    phases: &[Range<usize>],
    tolerance: Real,
    max_iterations: usize,
    work: &mut CgWorkspace<D>,
    v: &mut [Vector<D>],
) -> CgStats {
    let start = Instant::now();
    let n = v.len();
    let zero = Vector::<D>::zeros();
    let mut stats = CgStats {
        unknowns: n,
        ..CgStats::default()
    };
    stats.timing.products = terms.iter().map(|t| (t.name(), 0.0)).collect();
    for buf in [
        &mut work.rhs,
        &mut work.r,
        &mut work.z,
        &mut work.p,
        &mut work.ap,
    ] {
        buf.clear();
        buf.resize(n, zero);
    }
    work.inv_diag.clear();
    work.inv_diag.resize(n, Matrix::<D>::zeros());

    // Right-hand side M v* + Δt b.
    for t in terms {
        t.add_rhs(&mut work.rhs);
    }
    work.rhs
        .par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .enumerate()
        .for_each(|(i, b)| *b = v_star[i] * mass[i] + *b * dt);
    // Block-Jacobi preconditioner: (m_i I − Δt F_ii)^{-1}.
    for t in terms {
        t.add_diagonal(&mut work.inv_diag);
    }
    work.inv_diag
        .par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .enumerate()
        .for_each(|(i, d)| {
            let block = Matrix::<D>::identity() * mass[i] - *d * dt;
            *d = block
                .try_inverse()
                .unwrap_or_else(|| Matrix::<D>::identity() / mass[i]);
        });

    let b_norm = dot(&work.rhs, &work.rhs).sqrt();
    let phases: Vec<(Range<usize>, Real)> = phases
        .iter()
        .filter(|p| !p.is_empty())
        .map(|p| {
            let bp = &work.rhs[p.clone()];
            (p.clone(), dot(bp, bp).sqrt())
        })
        .collect();
    if b_norm == 0.0 || !b_norm.is_finite() {
        v.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .for_each(|x| *x = zero);
        stats.converged = b_norm == 0.0;
        stats.residual = if b_norm == 0.0 { 0.0 } else { Real::NAN };
        stats.timing.setup_ms = ms_since(start);
        return stats;
    }
    apply(mass, dt, terms, v, &mut work.ap, &mut stats.timing.products);
    let CgWorkspace {
        rhs,
        r,
        z,
        p,
        ap,
        inv_diag,
    } = work;
    r.par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .enumerate()
        .for_each(|(i, ri)| *ri = rhs[i] - ap[i]);
    let mut residual = phase_residual(r, &phases, b_norm);
    stats.history.push(residual);
    stats.timing.setup_ms = ms_since(start);
    if residual <= tolerance {
        stats.residual = residual;
        stats.converged = true;
        return stats;
    }
    let start = Instant::now();
    z.par_iter_mut()
        .with_min_len(MIN_PARALLEL_LEN)
        .enumerate()
        .for_each(|(i, zi)| *zi = inv_diag[i] * r[i]);
    p.copy_from_slice(z);
    let mut rz = dot(r, z);
    while stats.iterations < max_iterations {
        apply(mass, dt, terms, p, ap, &mut stats.timing.products);
        let pap = dot(p, ap);
        if pap <= 0.0 || !pap.is_finite() {
            break;
        }
        let alpha = rz / pap;
        v.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(i, vi)| *vi += p[i] * alpha);
        r.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(i, ri)| *ri -= ap[i] * alpha);
        stats.iterations += 1;
        residual = phase_residual(r, &phases, b_norm);
        stats.history.push(residual);
        if residual <= tolerance {
            stats.converged = true;
            break;
        }
        z.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(i, zi)| *zi = inv_diag[i] * r[i]);
        let rz_new = dot(r, z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(i, pi)| *pi = z[i] + *pi * beta);
    }
    stats.residual = residual;
    stats.timing.iterations_ms = ms_since(start);
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of springs-dampers between consecutive unknowns: F v = −k (2 v_i − v_{i−1} − v_{i+1}).
    struct Chain {
        k: Real,
    }

    impl VelocityTerm<2> for Chain {
        fn name(&self) -> &'static str {
            "chain"
        }
        fn add_product(&self, v: &[Vector<2>], out: &mut [Vector<2>]) {
            let n = v.len();
            for i in 0..n {
                if i > 0 {
                    out[i] -= (v[i] - v[i - 1]) * self.k;
                }
                if i + 1 < n {
                    out[i] -= (v[i] - v[i + 1]) * self.k;
                }
            }
        }
        fn add_diagonal(&self, diag: &mut [Matrix<2>]) {
            let n = diag.len();
            for (i, d) in diag.iter_mut().enumerate() {
                let c = (i > 0) as u8 + (i + 1 < n) as u8;
                *d -= Matrix::<2>::identity() * (self.k * c as Real);
            }
        }
    }

    #[test]
    fn cg_solves_the_implicit_system_and_conserves_momentum() {
        let n = 50;
        let mass: Vec<Real> = (0..n).map(|i| 1.0 + (i % 3) as Real).collect();
        let v_star: Vec<Vector<2>> = (0..n)
            .map(|i| Vector::<2>::new((i as Real).sin(), (i as Real * 0.3).cos()))
            .collect();
        let term = Chain { k: 50.0 };
        let mut v = v_star.clone();
        let mut work = CgWorkspace::default();
        let stats = solve(
            &mass,
            &v_star,
            0.1,
            &[&term],
            &[],
            1e-10,
            500,
            &mut work,
            &mut v,
        );
        assert!(stats.converged, "{stats:?}");
        // Residual of the true system.
        let mut fv = vec![Vector::<2>::zeros(); n];
        term.add_product(&v, &mut fv);
        for i in 0..n {
            let r = v[i] * mass[i] - fv[i] * 0.1 - v_star[i] * mass[i];
            assert!(r.norm() < 1e-8, "row {i}: {r:?}");
        }
        // Internal forces conserve momentum: Σ m v = Σ m v*.
        let p0: Vector<2> = (0..n).map(|i| v_star[i] * mass[i]).sum();
        let p1: Vector<2> = (0..n).map(|i| v[i] * mass[i]).sum();
        assert!((p0 - p1).norm() < 1e-8 * p0.norm().max(1.0));
    }
}
