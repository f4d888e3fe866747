//! Sampling of scene shapes into particles.
//!
//! Fluid blocks and walls share one lattice of spacing `s = 2r`, offset by `r` from the shape's faces, so a wall
//! continues the fluid lattice across the interface. Walls are [`BOUNDARY_LAYERS`] layers thick: a fluid particle
//! touching a wall (centre `r` from the face) then has boundary samples across its whole support `H = 4r`.

use super::{Boundary, Scene};
use crate::math::{Real, Vector};

/// Layers of boundary particles behind every wall face.
pub const BOUNDARY_LAYERS: usize = 2;

/// Fluid particles of a scene before they enter the solver.
#[derive(Clone, Debug, Default)]
pub struct FluidSample<const D: usize> {
    /// Positions.
    pub position: Vec<Vector<D>>,
    /// Initial velocities.
    pub velocity: Vec<Vector<D>>,
}

/// Calls `f` for every lattice point `lo + r + k·2r` with all components `≤ hi − r` (within rounding).
fn lattice<const D: usize>(lo: &[Real], hi: &[Real], r: Real, mut f: impl FnMut(Vector<D>)) {
    let s = 2.0 * r;
    let counts: Vec<i64> = (0..D).map(|d| (((hi[d] - lo[d]) / s) + 1e-6).floor().max(0.0) as i64).collect();
    if counts.iter().any(|&n| n == 0) {
        return;
    }
    let mut k = vec![0i64; D];
    loop {
        f(Vector::<D>::from_fn(|d, _| lo[d] + r + k[d] as Real * s));
        let mut d = 0;
        loop {
            k[d] += 1;
            if k[d] < counts[d] {
                break;
            }
            k[d] = 0;
            d += 1;
            if d == D {
                return;
            }
        }
    }
}

/// Fluid particles of all blocks, in block order.
pub fn sample_fluid<const D: usize>(scene: &Scene) -> FluidSample<D> {
    let mut out = FluidSample::default();
    for b in &scene.fluid_blocks {
        let v = b.velocity.as_deref().map(Vector::<D>::from_column_slice).unwrap_or_else(Vector::<D>::zeros);
        lattice::<D>(&b.min, &b.max, scene.particle_radius, |x| {
            out.position.push(x);
            out.velocity.push(v);
        });
    }
    out
}

/// Boundary sample positions of all walls (volumes are computed by the solver, Akinci et al. 2012).
pub fn sample_boundaries<const D: usize>(scene: &Scene) -> Vec<Vector<D>> {
    let r = scene.particle_radius;
    let thickness = BOUNDARY_LAYERS as Real * 2.0 * r;
    let mut out = Vec::new();
    for b in &scene.boundaries {
        match b {
            Boundary::Tank(t) => {
                // The lattice of the expanded box, keeping the points outside the inner box.
                let lo: Vec<Real> = t.min.iter().map(|x| x - thickness).collect();
                let mut hi: Vec<Real> = t.max.iter().map(|x| x + thickness).collect();
                if t.open_top {
                    hi[D - 1] = t.max[D - 1];
                }
                lattice::<D>(&lo, &hi, r, |x| {
                    if (0..D).any(|d| x[d] < t.min[d] || x[d] > t.max[d]) {
                        out.push(x);
                    }
                });
            }
            Boundary::Box(b) => {
                // A shell of the given thickness inside the obstacle (its core never touches fluid).
                lattice::<D>(&b.min, &b.max, r, |x| {
                    if (0..D).any(|d| x[d] - b.min[d] < thickness || b.max[d] - x[d] < thickness) {
                        out.push(x);
                    }
                });
            }
        }
    }
    out
}
