//! Least-squares fits of the studies' time series and sweeps: a straight line, and an exponential approach to an
//! equilibrium.

use crate::math::Real;

/// The least-squares line `y = intercept + slope x`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    pub intercept: Real,
    pub slope: Real,
    /// Coefficient of determination; 1 when `y` is constant (the line fits exactly), NaN for fewer than two
    /// distinct `x`.
    pub r_squared: Real,
}

impl Line {
    /// Fits `y` against `x` (equal lengths).
    pub fn fit(x: &[Real], y: &[Real]) -> Self {
        assert_eq!(x.len(), y.len(), "a fit needs as many x as y");
        let n = x.len() as Real;
        let (mx, my) = (x.iter().sum::<Real>() / n, y.iter().sum::<Real>() / n);
        let sxy: Real = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sxx: Real = x.iter().map(|a| (a - mx).powi(2)).sum();
        let syy: Real = y.iter().map(|b| (b - my).powi(2)).sum();
        let slope = sxy / sxx;
        let r_squared = if sxx == 0.0 {
            Real::NAN
        } else if syy > 0.0 {
            sxy * sxy / (sxx * syy)
        } else {
            1.0
        };
        Self {
            intercept: my - slope * mx,
            slope,
            r_squared,
        }
    }
}

/// An exponential approach to an equilibrium, `z(t) = asymptote − amplitude · exp(−(t − start)/time_constant)`,
/// fitted by least squares over a window of samples `start ≤ t ≤ end`.
///
/// The fit is separable: for each time constant the asymptote and amplitude follow from a linear least-squares
/// problem, and the time constant minimising the residual is found by a logarithmic scan from a tenth of the mean
/// sample spacing to 20 window lengths, refined by golden-section search. A series that still rises linearly has
/// its best time constant at the scan's upper end ([`Approach::bounded`]); its asymptote then lies far beyond the
/// data, and [`Approach::remaining`] is large, as it should be for a series that has not begun to level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    pub asymptote: Real,
    pub amplitude: Real,
    pub time_constant: Real,
    /// First and last time of the window.
    pub start: Real,
    pub end: Real,
    /// Root-mean-square residual of the fit.
    pub rms: Real,
    /// The best time constant lies at the end of the scanned range (no curvature in the data).
    pub bounded: bool,
}

impl Approach {
    /// Fits the samples `(t[i], z[i])` (equal lengths, times increasing, at least four samples spanning a
    /// positive time); `None` when there are too few.
    pub fn fit(t: &[Real], z: &[Real]) -> Option<Self> {
        assert_eq!(t.len(), z.len(), "a fit needs as many times as values");
        let (start, end) = (*t.first()?, *t.last()?);
        let span = end - start;
        if t.len() < 4 || span.is_nan() || span <= 0.0 {
            return None;
        }
        let (lo, hi) = (0.1 * span / (t.len() - 1) as Real, 20.0 * span);
        let residual = |tau: Real| Self::linear_part(t, z, start, tau).2;
        // Logarithmic scan, then golden-section search in the bracket around the best scanned point.
        const SCAN: usize = 200;
        let at = |k: usize| lo * (hi / lo).powf(k as Real / (SCAN - 1) as Real);
        let best = (0..SCAN)
            .min_by(|&a, &b| residual(at(a)).total_cmp(&residual(at(b))))
            .expect("the scan is not empty");
        let (mut a, mut b) = (
            at(best.saturating_sub(1)).ln(),
            at((best + 1).min(SCAN - 1)).ln(),
        );
        let g = (5.0_f64.sqrt() - 1.0) / 2.0;
        for _ in 0..60 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if residual(c.exp()) < residual(d.exp()) {
                b = d;
            } else {
                a = c;
            }
        }
        let time_constant = (0.5 * (a + b)).exp();
        let (asymptote, amplitude, rss) = Self::linear_part(t, z, start, time_constant);
        Some(Self {
            asymptote,
            amplitude,
            time_constant,
            start,
            end,
            rms: (rss / t.len() as Real).sqrt(),
            bounded: best == SCAN - 1,
        })
    }

    /// For a fixed time constant: the asymptote, amplitude and residual sum of squares.
    fn linear_part(t: &[Real], z: &[Real], start: Real, tau: Real) -> (Real, Real, Real) {
        // z = c − A e, e = exp(−(t − start)/τ): the line of z against e has intercept c and slope −A.
        let e: Vec<Real> = t.iter().map(|ti| (-(ti - start) / tau).exp()).collect();
        let line = Line::fit(&e, z);
        let (c, slope) = if line.slope.is_finite() {
            (line.intercept, line.slope)
        } else {
            // All e equal (τ far beyond the window's resolution): the best constant.
            (z.iter().sum::<Real>() / z.len() as Real, 0.0)
        };
        let rss = e
            .iter()
            .zip(z)
            .map(|(ei, zi)| (c + slope * ei - zi).powi(2))
            .sum();
        (c, -slope, rss)
    }

    /// The fitted value at time `t`.
    pub fn value(&self, t: Real) -> Real {
        self.asymptote - self.amplitude * (-(t - self.start) / self.time_constant).exp()
    }

    /// How far the fitted series still has to go after the window's end: `asymptote − value(end)`.
    pub fn remaining(&self) -> Real {
        self.asymptote - self.value(self.end)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_recovers_exact_data() {
        let x = [0.0, 1.0, 2.0, 4.0];
        let y: Vec<Real> = x.iter().map(|x| 3.0 - 0.5 * x).collect();
        let l = Line::fit(&x, &y);
        assert!((l.intercept - 3.0).abs() < 1e-12 && (l.slope + 0.5).abs() < 1e-12);
        assert!((l.r_squared - 1.0).abs() < 1e-12);
        assert!(Line::fit(&[1.0, 1.0], &[0.0, 1.0]).r_squared.is_nan());
    }

    #[test]
    fn approach_recovers_an_exponential() {
        let t: Vec<Real> = (0..200).map(|k| 4.0 + 0.05 * k as Real).collect();
        let z: Vec<Real> = t
            .iter()
            .map(|t| 0.42 - 0.3 * (-(t - 4.0) / 3.5).exp())
            .collect();
        let f = Approach::fit(&t, &z).unwrap();
        assert!((f.asymptote - 0.42).abs() < 1e-6, "{f:?}");
        assert!((f.time_constant - 3.5).abs() < 1e-4, "{f:?}");
        assert!((f.amplitude - 0.3).abs() < 1e-6 && !f.bounded, "{f:?}");
        let expected = 0.3 * (-(t[199] - 4.0) / 3.5 as Real).exp();
        assert!((f.remaining() - expected).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn approach_of_a_staircase_is_within_a_step() {
        // A front that moves by whole layers of 0.02: the exponential rounded down to the layer below.
        let step = 0.02;
        let t: Vec<Real> = (0..240).map(|k| 0.05 * k as Real).collect();
        let z: Vec<Real> = t
            .iter()
            .map(|t| ((0.40 - 0.3 * (-t / 2.0).exp()) / step).floor() * step)
            .collect();
        let f = Approach::fit(&t, &z).unwrap();
        assert!((f.asymptote - 0.40).abs() < step, "{f:?}");
        assert!(f.remaining().abs() < step, "{f:?}");
    }

    #[test]
    fn a_straight_rise_is_not_levelled() {
        let t: Vec<Real> = (0..100).map(|k| 0.05 * k as Real).collect();
        let z: Vec<Real> = t.iter().map(|t| 0.1 + 0.02 * t).collect();
        let f = Approach::fit(&t, &z).unwrap();
        assert!(f.bounded, "{f:?}");
        // A linear rise of 0.02 per unit time seen for 5 time units: far more than 0.02 still to come.
        assert!(f.remaining() > 1.0, "{f:?}");
        assert!(Approach::fit(&t[..3], &z[..3]).is_none());
    }

    #[test]
    fn a_flat_series_has_nothing_remaining() {
        let t: Vec<Real> = (0..50).map(|k| 0.1 * k as Real).collect();
        let z = vec![0.3; 50];
        let f = Approach::fit(&t, &z).unwrap();
        assert!(
            (f.asymptote - 0.3).abs() < 1e-12 && f.remaining().abs() < 1e-12,
            "{f:?}"
        );
    }
}
