//! Scalar and vector types shared by every module.
//!
//! The solver works in `f64` throughout (DESIGN.md, "Precision"); `f32` appears only when writing recordings.
//! Every physics routine is generic over the space dimension `D` (2 or 3) through nalgebra's const-generic
//! `SVector`/`SMatrix`, so 2D and 3D share one code path.

use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;

/// The floating-point type of the solver state.
pub type Real = f64;
/// A position, velocity or force in `D` dimensions.
pub type Vector<const D: usize> = SVector<Real, D>;
/// A `D × D` block (diagonal blocks of the implicit velocity system, elasticity tensors).
pub type Matrix<const D: usize> = SMatrix<Real, D, D>;

/// Fixed chunk length for parallel reductions. Because the chunking does not depend on the number of threads and the
/// chunk sums are added in order, every reduction gives bit-identical results run to run and for any thread count.
pub const REDUCTION_CHUNK: usize = 4096;

/// Shortest run of particles a parallel loop hands to one thread: below it rayon's scheduling costs more than the
/// work (measured: a 200-particle elastic column spent 150 µs per CG iteration, most of it in thread
/// wake-ups, and 25 µs once loops over small sets stayed on one thread).
pub const MIN_PARALLEL_LEN: usize = 512;

/// Deterministic parallel sum of `f(i)` for `i in 0..n`.
pub fn sum_deterministic(n: usize, f: impl Fn(usize) -> Real + Sync + Send) -> Real {
    let chunks = n.div_ceil(REDUCTION_CHUNK);
    let partial: Vec<Real> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let end = ((c + 1) * REDUCTION_CHUNK).min(n);
            (c * REDUCTION_CHUNK..end).map(&f).sum()
        })
        .collect();
    partial.iter().sum()
}

/// Deterministic parallel maximum of `f(i)` for `i in 0..n` (0 for an empty range; NaN propagates).
pub fn max_deterministic(n: usize, f: impl Fn(usize) -> Real + Sync + Send) -> Real {
    (0..n).into_par_iter().map(f).reduce(
        || 0.0,
        |a, b| {
            if a.is_nan() || b.is_nan() {
                Real::NAN
            } else {
                a.max(b)
            }
        },
    )
}

/// Largest component `axis` over `points` (−∞ for no points): the top of a fluid, the front of a surge.
pub fn max_along<const D: usize>(points: &[Vector<D>], axis: usize) -> Real {
    points
        .iter()
        .map(|x| x[axis])
        .fold(Real::NEG_INFINITY, Real::max)
}

/// The unit vector along the last axis: "up" (y in 2D, z in 3D). Gravity points along its negative.
pub fn up<const D: usize>() -> Vector<D> {
    let mut e = Vector::<D>::zeros();
    e[D - 1] = 1.0;
    e
}

/// Converts a slice of `f64` (from a scene file) into a vector, if it has exactly `D` components.
pub fn vector_from_slice<const D: usize>(v: &[Real]) -> Option<Vector<D>> {
    (v.len() == D).then(|| Vector::<D>::from_column_slice(v))
}

/// Wall-clock milliseconds since `start` (the step statistics' timings).
pub fn ms_since(start: std::time::Instant) -> Real {
    start.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_sum_matches_sequential_order_independent_of_threads() {
        let n = 3 * REDUCTION_CHUNK + 17;
        let f = |i: usize| ((i as Real) * 0.37).sin() * 1e-3 + 1.0;
        let a = sum_deterministic(n, f);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| sum_deterministic(n, f));
        assert_eq!(a.to_bits(), b.to_bits());
        let seq: Real = (0..n).map(f).sum();
        assert!((a - seq).abs() < 1e-9 * seq);
    }

    #[test]
    fn max_propagates_nan() {
        assert!(max_deterministic(10, |i| if i == 7 { Real::NAN } else { 1.0 }).is_nan());
        assert_eq!(max_deterministic(10, |i| i as Real), 9.0);
    }
}
