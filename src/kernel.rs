//! The cubic spline kernel (Monaghan 1992) with support radius `H = 4 r` (DESIGN.md, "Kernel").
//!
//! `W(x, H) = σ_d · w(q)`, `q = |x| / H`, with `w(q) = 6q³ − 6q² + 1` for `q ≤ 1/2`, `2(1 − q)³` for `q ≤ 1` and 0
//! beyond, and `σ_2 = 40 / (7π H²)`, `σ_3 = 8 / (π H³)`, so that `∫ W dV = 1` in both dimensions. This is the same
//! normalisation as SPlisHSPlasH's `CubicKernel`, with `H` the full support (not the smoothing length `H/2`).

use crate::math::{Real, Vector};
use std::f64::consts::PI;

/// Cubic spline kernel with precomputed normalisation for dimension `D`.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct CubicSpline<const D: usize> {
    support: Real,
    inv_support: Real,
    /// `σ_d`: `W(0) = σ_d`.
    sigma: Real,
    /// `6 σ_d / H`: scale of the derivative `dW/d|x|`.
    grad_scale: Real,
}

impl<const D: usize> CubicSpline<D> {
    /// Kernel with support radius `support` (= 4 × particle radius).
    pub fn new(support: Real) -> Self {
        assert!(
            D == 2 || D == 3,
            "the cubic spline is normalised for 2D and 3D only"
        );
        assert!(support > 0.0 && support.is_finite());
        let sigma = match D {
            2 => 40.0 / (7.0 * PI * support * support),
            _ => 8.0 / (PI * support * support * support),
        };
        Self {
            support,
            inv_support: 1.0 / support,
            sigma,
            grad_scale: 6.0 * sigma / support,
        }
    }

    /// Kernel for particles of radius `r` (support `4 r`).
    pub fn for_particle_radius(r: Real) -> Self {
        Self::new(4.0 * r)
    }

    /// The support radius `H`.
    pub fn support(&self) -> Real {
        self.support
    }

    /// `W(0)`, the self contribution of a particle to its own density.
    pub fn w_zero(&self) -> Real {
        self.sigma
    }

    /// `W(x, H)`.
    #[inline]
    pub fn w(&self, x: &Vector<D>) -> Real {
        self.w_of_distance(x.norm())
    }

    /// `W` as a function of the distance `|x|`.
    #[inline]
    pub fn w_of_distance(&self, r: Real) -> Real {
        let q = r * self.inv_support;
        if q <= 0.5 {
            self.sigma * (6.0 * q * q * (q - 1.0) + 1.0)
        } else if q < 1.0 {
            let t = 1.0 - q;
            self.sigma * 2.0 * t * t * t
        } else {
            0.0
        }
    }

    /// `(W(x, H), ∇_x W(x, H))` with one distance: the same values as [`w`](Self::w) and
    /// [`grad_w`](Self::grad_w).
    #[inline]
    pub fn w_and_grad(&self, x: &Vector<D>) -> (Real, Vector<D>) {
        let r = x.norm();
        (self.w_of_distance(r), self.grad_of_distance(x, r))
    }

    /// `∇_x W(x, H)`, pointing from the neighbour towards `x` scaled by `dW/d|x|` (which is ≤ 0).
    #[inline]
    pub fn grad_w(&self, x: &Vector<D>) -> Vector<D> {
        self.grad_of_distance(x, x.norm())
    }

    #[inline]
    fn grad_of_distance(&self, x: &Vector<D>, r: Real) -> Vector<D> {
        let q = r * self.inv_support;
        if r <= 1e-9 * self.support || q >= 1.0 {
            return Vector::<D>::zeros();
        }
        let dw_dq = if q <= 0.5 {
            q * (3.0 * q - 2.0)
        } else {
            -(1.0 - q) * (1.0 - q)
        };
        x * (self.grad_scale * dw_dq / r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vector;

    /// Sum of `f` over a regular lattice of spacing `s` covering the support, centred at `offset`.
    fn lattice_sum<const D: usize>(
        s: Real,
        h: Real,
        offset: Vector<D>,
        f: impl Fn(&Vector<D>) -> Real,
    ) -> Real {
        let n = (h / s).ceil() as i64 + 1;
        let mut sum = 0.0;
        let mut idx = [-n; 3];
        loop {
            let mut x = offset;
            for d in 0..D {
                x[d] += idx[d] as Real * s;
            }
            sum += f(&x);
            let mut d = 0;
            loop {
                idx[d] += 1;
                if idx[d] <= n {
                    break;
                }
                idx[d] = -n;
                d += 1;
                if d == D {
                    return sum;
                }
            }
        }
    }

    fn check_normalisation<const D: usize>() {
        let r = 0.01;
        let k = CubicSpline::<D>::for_particle_radius(r);
        // Integral by a fine midpoint rule (lattice spacing H/80): must be 1 to quadrature accuracy.
        let fine = k.support() / 80.0;
        let integral = lattice_sum::<D>(fine, k.support(), Vector::<D>::repeat(0.5 * fine), |x| {
            k.w(x)
        }) * fine.powi(D as i32);
        assert!((integral - 1.0).abs() < 1e-3, "integral {integral}");
        // Lattice sum at the particle spacing 2r, the discrete partition of unity the solver relies on at rest.
        let s = 2.0 * r;
        let sum =
            lattice_sum::<D>(s, k.support(), Vector::<D>::zeros(), |x| k.w(x)) * s.powi(D as i32);
        assert!((sum - 1.0).abs() < 0.03, "lattice sum {sum} in {D}D");
    }

    #[test]
    fn normalised_in_2d_and_3d() {
        check_normalisation::<2>();
        check_normalisation::<3>();
    }

    fn check_gradient<const D: usize>() {
        let k = CubicSpline::<D>::new(1.0);
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as Real / (1u64 << 53) as Real * 2.0 - 1.0
        };
        for _ in 0..200 {
            let x = Vector::<D>::from_fn(|_, _| rand());
            // Antisymmetry ∇W(−x) = −∇W(x).
            assert!((k.grad_w(&x) + k.grad_w(&-x)).norm() < 1e-14);
            // Central finite difference of W.
            let eps = 1e-6;
            for d in 0..D {
                let mut e = Vector::<D>::zeros();
                e[d] = eps;
                let fd = (k.w(&(x + e)) - k.w(&(x - e))) / (2.0 * eps);
                assert!(
                    (fd - k.grad_w(&x)[d]).abs() < 1e-6,
                    "gradient component {d} at {x:?}"
                );
            }
        }
        // W and ∇W vanish on and beyond the support.
        let mut far = Vector::<D>::zeros();
        far[0] = 1.0;
        assert_eq!(k.w(&far), 0.0);
        assert_eq!(k.grad_w(&far), Vector::<D>::zeros());
        far[0] = 1.5;
        assert_eq!(k.w(&far), 0.0);
        // Continuous at q = 1/2 and at the origin equal to σ.
        assert!((k.w_of_distance(0.5 - 1e-12) - k.w_of_distance(0.5 + 1e-12)).abs() < 1e-9);
        assert_eq!(k.w_of_distance(0.0), k.w_zero());
    }

    #[test]
    fn gradient_is_antisymmetric_and_matches_finite_differences() {
        check_gradient::<2>();
        check_gradient::<3>();
    }
}
