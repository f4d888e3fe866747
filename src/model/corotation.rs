//! The rotation of a deformation gradient: the `R` of the polar decomposition `F = R S` that the corotated
//! elasticity (Eq. 19–20) measures strain in, and `det F`.
//!
//! `R` is the rotation that maximises `tr(Rᵀ F)` (for `det F > 0` the polar factor; for an inverted `F` the
//! rotation closest to it, as in Müller et al. 2016, so that inverted neighbourhoods are pushed back rather than
//! mirrored).
//!
//! - **2D** has a closed form: the angle `atan2(F₁₀ − F₀₁, F₀₀ + F₁₁)`.
//! - **3D** iterates from a guess (the last step's rotation). With `A = Rᵀ F`, `w` the axial vector of
//!   `skew(A)` and `H = tr(A_s) I − A_s` (`A_s = sym(A)`), the rotation `R exp([θ]×)` with `½ H θ = w` makes
//!   `Rᵀ F` symmetric to first order: a Newton step on `tr(Rᵀ F)`, whose Hessian at the maximum is `½ H`. Where
//!   `H` is not positive definite (far from the maximum, or at an inverted `F`) the step falls back to Müller et
//!   al.'s `θ = 2 w / |tr A|`, a gradient step that converges from anywhere but only linearly (each step removes
//!   about two thirds of a small error near `F ≈ R`: some twenty steps to 1e-12, against two or three Newton
//!   steps from a warm start). The step is applied as a Cayley rotation
//!   `I + 2 ([c]× + [c]×²) / (1 + |c|²)`, `c = θ / 2`, which is orthogonal without trigonometry and agrees with
//!   `exp([θ]×)` to third order, so the convergence stays quadratic.

use crate::math::{Matrix, Real};
use nalgebra::{Matrix3, Vector3};

/// Convergence of the 3D iteration: the step's angle, rad.
const ANGLE_TOLERANCE: Real = 1e-12;
/// Iterations of the 3D rotation at most (the fallback needs about twenty for 1e-12 from a poor guess).
const MAX_ITERATIONS: usize = 60;

/// `det m` in 2D or 3D (nalgebra's needs dimension bounds a const-generic `D` cannot state).
pub fn determinant<const D: usize>(m: &Matrix<D>) -> Real {
    match D {
        2 => m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)],
        3 => Matrix3::from_fn(|i, j| m[(i, j)]).determinant(),
        _ => unreachable!("the solver runs in 2D and 3D only"),
    }
}

/// The rotation maximising `tr(Rᵀ f)` (module docs); in 3D the iteration starts from `guess`, which a degenerate
/// `f` (zero, or no unique maximum in 2D) returns unchanged.
pub fn polar_rotation<const D: usize>(f: &Matrix<D>, guess: &Matrix<D>) -> Matrix<D> {
    match D {
        2 => {
            let (s, c) = (f[(1, 0)] - f[(0, 1)], f[(0, 0)] + f[(1, 1)]);
            if s == 0.0 && c == 0.0 {
                return *guess;
            }
            let (sin, cos) = s.atan2(c).sin_cos();
            Matrix::<D>::from_fn(|i, j| match (i, j) {
                (0, 0) | (1, 1) => cos,
                (1, 0) => sin,
                _ => -sin,
            })
        }
        3 => {
            let f = Matrix3::from_fn(|i, j| f[(i, j)]);
            let r = rotation_3d(&f, Matrix3::from_fn(|i, j| guess[(i, j)]));
            Matrix::<D>::from_fn(|i, j| r[(i, j)])
        }
        _ => unreachable!("the solver runs in 2D and 3D only"),
    }
}

fn rotation_3d(f: &Matrix3<Real>, mut r: Matrix3<Real>) -> Matrix3<Real> {
    for _ in 0..MAX_ITERATIONS {
        match rotation_step(f, &r) {
            Some(next) => r = next,
            None => break,
        }
    }
    r
}

/// One step of the 3D iteration from `r`, `None` once the step's angle is below the tolerance.
fn rotation_step(f: &Matrix3<Real>, r: &Matrix3<Real>) -> Option<Matrix3<Real>> {
    let a = r.transpose() * f;
    let w = Vector3::new(
        a[(2, 1)] - a[(1, 2)],
        a[(0, 2)] - a[(2, 0)],
        a[(1, 0)] - a[(0, 1)],
    ) * 0.5;
    let s = (a + a.transpose()) * 0.5;
    let trace = s.trace();
    let h = Matrix3::identity() * trace - s;
    let theta = newton_step(&h, &w).unwrap_or_else(|| w * (2.0 / (trace.abs() + Real::EPSILON)));
    // A NaN step (from a NaN gradient) stops the iteration too.
    let angle = theta.norm();
    if angle <= ANGLE_TOLERANCE || angle.is_nan() {
        return None;
    }
    Some(r * cayley(&(theta * 0.5)))
}

/// `θ = 2 H⁻¹ w` if `H` is positive definite (Sylvester's criterion, each minor above a small fraction of the
/// scale of `H` so that a nearly singular `H` takes the safe step instead), else `None`.
fn newton_step(h: &Matrix3<Real>, w: &Vector3<Real>) -> Option<Vector3<Real>> {
    let scale = h.trace() / 3.0;
    let margin = 1e-3 * scale;
    let m1 = h[(0, 0)];
    let m2 = h[(0, 0)] * h[(1, 1)] - h[(0, 1)] * h[(1, 0)];
    let m3 = h.determinant();
    if !(scale > 0.0 && m1 > margin && m2 > margin * scale && m3 > margin * scale * scale) {
        return None;
    }
    h.try_inverse().map(|inv| inv * w * 2.0)
}

/// The Cayley rotation of `c`: `I + 2 ([c]× + [c]×²) / (1 + |c|²)`, by angle `2 atan |c|` about `c`.
fn cayley(c: &Vector3<Real>) -> Matrix3<Real> {
    let k = c.cross_matrix();
    Matrix3::identity() + (k + k * k) * (2.0 / (1.0 + c.norm_squared()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    fn pseudo_random(k: usize) -> Real {
        ((k as Real * 12.9898).sin() * 43_758.545_3).fract().abs()
    }

    fn random_rotation(seed: usize, max_angle: Real) -> Matrix3<Real> {
        let axis = Vector3::new(
            pseudo_random(seed) - 0.5,
            pseudo_random(seed + 1) - 0.5,
            pseudo_random(seed + 2) - 0.5,
        );
        let angle = max_angle * pseudo_random(seed + 3);
        Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).into_inner()
    }

    /// The rotation of the SVD, `U diag(1, 1, det(U Vᵀ)) Vᵀ`: the reference maximiser of `tr(Rᵀ F)`.
    fn svd_rotation(f: &Matrix3<Real>) -> Matrix3<Real> {
        let svd = f.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let mut sigma = svd.singular_values;
        // Sort so that the smallest singular value is last (nalgebra returns them sorted, but do not rely on it).
        let smallest = (0..3)
            .min_by(|&a, &b| sigma[a].total_cmp(&sigma[b]))
            .unwrap();
        sigma.fill(1.0);
        sigma[smallest] = (u * vt).determinant().signum();
        u * Matrix3::from_diagonal(&sigma) * vt
    }

    fn is_rotation(r: &Matrix3<Real>) -> bool {
        (r.transpose() * r - Matrix3::identity()).norm() < 1e-12
            && (r.determinant() - 1.0).abs() < 1e-12
    }

    #[test]
    fn recovers_the_rotation_of_stretched_and_sheared_gradients_from_any_guess() {
        for seed in 0..200 {
            let q = random_rotation(7 * seed, std::f64::consts::PI);
            // A symmetric positive definite stretch with strains up to ±50 %.
            let b = Matrix3::from_fn(|i, j| pseudo_random(seed * 31 + 3 * i + j) - 0.5);
            let s = Matrix3::identity() + (b + b.transpose()) * 0.25;
            assert!(s.symmetric_eigenvalues().min() > 0.0);
            let f = q * s;
            for guess in [Matrix3::identity(), random_rotation(7 * seed + 5, 3.0)] {
                let r = rotation_3d(&f, guess);
                assert!(is_rotation(&r), "seed {seed}: not a rotation {r}");
                assert!((r - q).norm() < 1e-10, "seed {seed}: {r} against {q}");
            }
        }
    }

    #[test]
    fn inverted_gradients_give_the_rotation_closest_to_them() {
        for seed in 0..200 {
            let q = random_rotation(11 * seed, std::f64::consts::PI);
            // Flip one direction (an inverted neighbourhood) and stretch the others.
            let s = Matrix3::from_diagonal(&Vector3::new(
                1.0 + 0.4 * pseudo_random(seed),
                0.8 + 0.4 * pseudo_random(seed + 1),
                -0.3 * pseudo_random(seed + 2) - 0.05,
            ));
            let f = q * s;
            let r = rotation_3d(&f, q);
            assert!(is_rotation(&r), "seed {seed}");
            let reference = svd_rotation(&f);
            assert!(
                (r.transpose() * f).trace() >= (reference.transpose() * f).trace() - 1e-10,
                "seed {seed}: tr(RᵀF) {} below the SVD's {}",
                (r.transpose() * f).trace(),
                (reference.transpose() * f).trace()
            );
        }
    }

    #[test]
    fn two_dimensional_rotation_is_the_maximiser_of_the_trace() {
        for seed in 0..100 {
            let angle = 6.0 * (pseudo_random(seed) - 0.5);
            let (sin, cos) = angle.sin_cos();
            let q = Matrix::<2>::new(cos, -sin, sin, cos);
            let s = Matrix::<2>::new(1.2, 0.1, 0.1, 0.7 + 0.2 * pseudo_random(seed + 9));
            let r = polar_rotation(&(q * s), &Matrix::<2>::identity());
            assert!((r - q).norm() < 1e-12, "seed {seed}: {r} against {q}");
        }
        let zero = Matrix::<2>::zeros();
        let guess = Matrix::<2>::new(0.0, -1.0, 1.0, 0.0);
        assert_eq!(polar_rotation(&zero, &guess), guess);
    }

    #[test]
    fn warm_started_small_strain_converges_in_few_steps() {
        // From the exact rotation of the last step, a new small rotation and strain need few Newton steps.
        let q0 = random_rotation(3, 1.0);
        let q1 = random_rotation(13, 1e-3) * q0;
        let s = Matrix3::new(1.01, 0.002, 0.0, 0.002, 0.995, 0.001, 0.0, 0.001, 1.003);
        let f = q1 * s;
        let mut r = q0;
        let mut steps = 0;
        while let Some(next) = rotation_step(&f, &r) {
            r = next;
            steps += 1;
            assert!(steps <= 3, "more than 3 steps");
        }
        assert!((r - q1).norm() < 1e-12);
    }
}
