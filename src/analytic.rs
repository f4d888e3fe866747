//! Closed-form predictions the studies compare with (MODEL.md, "What the model predicts").

use crate::math::Real;

/// Steady seepage through a homogeneous trapezoidal dam on an impervious floor: Kozeny's basic parabola with
/// Casagrande's entrance correction and exit point (MODEL.md, "Casagrande").
///
/// Coordinates: `x` horizontal from the upstream toe, `y` up from the floor. The upstream face rises from the toe
/// with `upstream_slope` horizontal per vertical, the crest is `crest_width` long at `height`, and the downstream
/// face falls with `downstream_slope` to the downstream toe F at `x_F = (m_u + m_d) height + crest_width`.
///
/// - B = `(m_u h, h)`: where the reservoir surface (depth `h`) meets the upstream face; `m = m_u h` is the horizontal
///   projection of the wetted upstream face, and A lies `0.3 m` upstream of B on the surface.
/// - Basic parabola with focus F: `y² = y₀² + 2 y₀ ξ`, `ξ = x_F − x`, `y₀ = √(h² + d²) − d`, `d = x_F − x_A`.
/// - Exit point (L. Casagrande, downstream face angle `α ≤ 60°`): `a = √(d² + h²) − √(d² − h² cot² α)` along the
///   face from F, at height `a sin α`.
///
/// [`Casagrande::line`] draws the whole phreatic line: the basic parabola in the core; from B to `x_B + 0.25 m` a
/// cubic leaving B perpendicular to the upstream face (the face is an equipotential) and joining the parabola with
/// its slope (Casagrande's entrance correction, drawn by hand in the original); over the last `0.3 m` before the exit
/// the line runs below the downstream face by a gap that falls quadratically from the parabola's to 0 at the exit
/// point (continuous, tangent to the face at the exit, never above it; Casagrande's exit correction, also drawn by
/// hand). Only the core, where the line *is* the parabola, enters the studies' checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Casagrande {
    /// Reservoir depth `h`.
    pub water_level: Real,
    /// `x_B`.
    pub x_b: Real,
    /// `m`, the horizontal projection of the wetted upstream face.
    pub wetted_face: Real,
    /// `x_F`, the downstream toe.
    pub x_toe: Real,
    /// `d`.
    pub d: Real,
    /// `y₀`.
    pub y0: Real,
    /// Downstream slope `cot α`.
    pub downstream_slope: Real,
    /// Upstream slope `m_u` (horizontal per vertical).
    pub upstream_slope: Real,
    /// Distance `a` of the exit point from F along the downstream face.
    pub exit_distance: Real,
}

impl Casagrande {
    /// The prediction for a dam of `height` and `crest_width`, face slopes `upstream_slope` and `downstream_slope`
    /// (horizontal per vertical), holding back water of depth `water_level < height`.
    pub fn new(
        height: Real,
        crest_width: Real,
        upstream_slope: Real,
        downstream_slope: Real,
        water_level: Real,
    ) -> Self {
        let h = water_level;
        let x_b = upstream_slope * h;
        let wetted_face = x_b;
        let x_toe = (upstream_slope + downstream_slope) * height + crest_width;
        let x_a = x_b - 0.3 * wetted_face;
        let d = x_toe - x_a;
        let y0 = (h * h + d * d).sqrt() - d;
        let cot = downstream_slope;
        let exit_distance = (d * d + h * h).sqrt() - (d * d - h * h * cot * cot).max(0.0).sqrt();
        Self {
            water_level: h,
            x_b,
            wetted_face,
            x_toe,
            d,
            y0,
            downstream_slope,
            upstream_slope,
            exit_distance,
        }
    }

    /// Downstream face angle `α` to the floor.
    fn alpha(&self) -> Real {
        (1.0 / self.downstream_slope).atan()
    }

    /// Exit point `(x, y)` on the downstream face.
    pub fn exit(&self) -> (Real, Real) {
        let a = self.alpha();
        (
            self.x_toe - self.exit_distance * a.cos(),
            self.exit_distance * a.sin(),
        )
    }

    /// Height of Kozeny's basic parabola at `x` (0 downstream of F).
    pub fn parabola(&self, x: Real) -> Real {
        let xi = (self.x_toe - x).max(0.0);
        (self.y0 * self.y0 + 2.0 * self.y0 * xi).sqrt()
    }

    fn parabola_slope(&self, x: Real) -> Real {
        -self.y0 / self.parabola(x)
    }

    /// The x range of the core of the dam where the checks compare lines: `[x_B + 0.25 m, x_exit − 0.3 m]`.
    pub fn core(&self) -> (Real, Real) {
        (
            self.x_b + 0.25 * self.wetted_face,
            self.exit().0 - 0.3 * self.wetted_face,
        )
    }

    /// Height of the phreatic line at `x` (see the type's docs); `None` outside `[x_B, x_exit]`.
    pub fn line(&self, x: Real) -> Option<Real> {
        let x_exit = self.exit().0;
        if !(x >= self.x_b && x <= x_exit) {
            return None;
        }
        let (c0, c1) = self.core();
        if x < c0 {
            // Perpendicular to the upstream face at B: direction (1, −m_u) per unit x.
            Some(hermite(
                x,
                (self.x_b, self.water_level, -self.upstream_slope),
                (c0, self.parabola(c0), self.parabola_slope(c0)),
            ))
        } else if x > c1 {
            // Below the face by a gap that shrinks quadratically to 0 at the exit: tangent to the face there and
            // never above it.
            let face = |x: Real| (self.x_toe - x) / self.downstream_slope;
            let t = (x_exit - x) / (x_exit - c1);
            Some(face(x) - (face(c1) - self.parabola(c1)) * t * t)
        } else {
            Some(self.parabola(x))
        }
    }
}

/// Cubic Hermite interpolation between `(x, y, dy/dx)` end points.
fn hermite(x: Real, a: (Real, Real, Real), b: (Real, Real, Real)) -> Real {
    let h = b.0 - a.0;
    let t = (x - a.0) / h;
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * a.1
        + (t3 - 2.0 * t2 + t) * h * a.2
        + (-2.0 * t3 + 3.0 * t2) * b.1
        + (t3 - t2) * h * b.2
}

#[cfg(test)]
mod tests {
    use super::*;

    /// MODEL.md's worked example: height 1 m, crest 0.3 m, slopes 1:1.5, water 0.8 m → y₀ = 0.127 m,
    /// y(2.0 m) = 0.588 m, exit ≈ 0.24 m high.
    #[test]
    fn model_example() {
        let c = Casagrande::new(1.0, 0.3, 1.5, 1.5, 0.8);
        assert!((c.y0 - 0.127).abs() < 5e-4, "y0 = {}", c.y0);
        assert!((c.parabola(2.0) - 0.588).abs() < 5e-4);
        assert!((c.exit().1 - 0.24).abs() < 5e-3, "exit {:?}", c.exit());
        // The parabola passes through A at the water level, by construction of y₀.
        let x_a = c.x_b - 0.3 * c.wetted_face;
        assert!((c.parabola(x_a) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn line_is_continuous_and_ends_at_b_and_the_exit() {
        let c = Casagrande::new(1.0, 0.3, 1.5, 1.5, 0.8);
        let (x_exit, y_exit) = c.exit();
        assert!((c.line(c.x_b).unwrap() - 0.8).abs() < 1e-12);
        assert!((c.line(x_exit).unwrap() - y_exit).abs() < 1e-12);
        assert!(c.line(c.x_b - 1e-6).is_none() && c.line(x_exit + 1e-6).is_none());
        let n = 2000;
        let mut prev = c.line(c.x_b).unwrap();
        for k in 1..=n {
            let x = c.x_b + (x_exit - c.x_b) * k as Real / n as Real;
            let y = c.line(x).unwrap();
            assert!((y - prev).abs() < 2e-3, "jump at x = {x}");
            assert!(y <= 0.8 + 1e-12 && y >= y_exit - 1e-12, "y({x}) = {y}");
            prev = y;
        }
    }
}
