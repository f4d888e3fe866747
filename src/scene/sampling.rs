//! Sampling of scene shapes into particles.
//!
//! Fluid blocks and walls share one lattice of spacing `s = 2r`, offset by `r` from the shape's faces. Walls are
//! [`BOUNDARY_LAYERS`] layers thick: a fluid particle touching a wall (centre `r` from the face) then has boundary
//! samples across its whole support `H = 4r`.
//!
//! **Rest state.** A simulation should start at rest density, or the pressure solve turns the initial density
//! error into a velocity spike in the first step (about 1 m/s at r = 5 mm for a 3 % error). Two choices make the
//! sampled state consistent with the discretisation:
//! - the fluid particle volume is `V_f = 1 / Σ_lattice W` ([`lattice_volume`]): `(2r)^D` times 0.99914 in 2D and
//!   1.00003 in 3D, so that the interior of a block is exactly at `ρ_f⁰`;
//! - Akinci volumes `V_b = 1/Σ_b' W_bb'` over-weight the wall layer next to the fluid (its sum misses the fluid
//!   side), which puts a fluid particle touching a lattice-continuation wall 3.1 % (2D) / 2.6 % (3D) above rest
//!   density. The wall layers are therefore moved outwards by the offset δ at which a particle touching a flat wall
//!   is at rest density ([`wall_offset`], δ ≈ 0.1 r, found by bisection for the kernel at hand). The walls' faces
//!   move by δ; this is the gap the fluid would settle to anyway.
//!
//! **Hexagonal lattice** ([`Lattice::Hexagonal`], 2D). One lattice fixed in space ([`hexagonal_sites`]) holds
//! the fluid blocks and the walls: a block takes the sites inside it, a wall the sites within its thickness
//! `H = 4r`. The walls are then the lattice's own continuation, and each wall sample gets the fluid's volume
//! `V_f = 1 / Σ_lattice W` (dummy particles in the manner of Adami et al. 2012) instead of an Akinci volume:
//! a fluid particle next to a wall sees the full lattice, so it is at rest density *and* its kernel-gradient sum
//! `Σ_j V_j ∇W_ij` vanishes, the two conditions for a uniform pressure to leave it in equilibrium. With Akinci
//! volumes the wall layer next to the fluid is over-weighted (its sum misses the fluid side) and no offset
//! meets both conditions at once; measured in the quick water column (tolerance 1e-6, smoothed warm start) with
//! Akinci volumes on this lattice: per-particle pressure RMS 9.7 % of `ρ g L`, 17 % within `H` of the side walls
//! (1.5 % and 1.5 % with the fluid's volume).

use super::{Boundary, Lattice, PorousBody, Scene, Shape, TankShape};
use crate::kernel::CubicSpline;
use crate::math::{Real, Vector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
    indexed_lattice::<D>(lo, hi, r, |x, _| f(x));
}

/// Lattice points along an extent `extent` at particle radius `r`: the whole spacings `2r` in it (within rounding).
pub fn lattice_count(extent: Real, r: Real) -> usize {
    ((extent / (2.0 * r)) + 1e-6).floor().max(0.0) as usize
}

/// [`lattice`], also passing the lattice index `k` of each point.
fn indexed_lattice<const D: usize>(
    lo: &[Real],
    hi: &[Real],
    r: Real,
    mut f: impl FnMut(Vector<D>, &[i64]),
) {
    let s = 2.0 * r;
    let counts: Vec<i64> = (0..D)
        .map(|d| lattice_count(hi[d] - lo[d], r) as i64)
        .collect();
    if counts.contains(&0) {
        return;
    }
    let mut k = vec![0i64; D];
    loop {
        f(
            Vector::<D>::from_fn(|d, _| lo[d] + r + k[d] as Real * s),
            &k,
        );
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

/// Calls `f` for every point `offset + k·s` of a lattice patch of `2n + 1` points per axis (the last axis from
/// `last.0` to `last.1` points).
fn patch<const D: usize>(
    s: Real,
    n: i64,
    last: (i64, i64),
    offset: Real,
    mut f: impl FnMut(Vector<D>),
) {
    let mut k = vec![-n; D];
    k[D - 1] = last.0;
    loop {
        let mut x = Vector::<D>::from_fn(|d, _| k[d] as Real * s);
        x[D - 1] += offset;
        f(x);
        let mut d = 0;
        loop {
            k[d] += 1;
            let hi = if d == D - 1 { last.1 } else { n };
            if k[d] <= hi {
                break;
            }
            k[d] = if d == D - 1 { last.0 } else { -n };
            d += 1;
            if d == D {
                return;
            }
        }
    }
}

/// The hexagonal lattice's spacings `(a, dy)`: neighbours in a row `a = 2r (2/√3)^{1/2}` apart, rows
/// `dy = a √3/2` apart, so that each site has the square lattice's area `a·dy = (2r)²`.
pub fn hexagonal_spacing(r: Real) -> (Real, Real) {
    let a = 2.0 * r * (2.0 / Real::sqrt(3.0)).sqrt();
    (a, 0.5 * Real::sqrt(3.0) * a)
}

/// Calls `f` for every site of the 2D hexagonal lattice with `lo ≤ x < hi` (within rounding). The lattice is fixed
/// in space: row `j` at height `(j + ½) dy`, its sites at `(i + ¼ + ½ (j mod 2)) a` ([`hexagonal_spacing`]), so
/// that shapes sampled one by one (a block and the tank around it) are parts of one lattice, and no site lies on a
/// face at a whole number of spacings from the origin. The half-open bounds give a site on a shared face to one
/// shape only.
pub fn hexagonal_sites<const D: usize>(
    lo: &[Real],
    hi: &[Real],
    r: Real,
    mut f: impl FnMut(Vector<D>),
) {
    assert_eq!(
        D, 2,
        "the hexagonal lattice is 2D (Scene::validate rejects it in 3D)"
    );
    let (a, dy) = hexagonal_spacing(r);
    let eps = 1e-9 * a;
    let inside = |x: Real, d: usize| x >= lo[d] - eps && x < hi[d] - eps;
    let rows = ((lo[1] / dy - 0.5).floor() as i64)..=((hi[1] / dy - 0.5).ceil() as i64);
    for j in rows {
        let y = (j as Real + 0.5) * dy;
        if !inside(y, 1) {
            continue;
        }
        let shift = 0.25 + 0.5 * j.rem_euclid(2) as Real;
        for i in ((lo[0] / a - shift).floor() as i64)..=((hi[0] / a - shift).ceil() as i64) {
            let x = (i as Real + shift) * a;
            if inside(x, 0) {
                f(Vector::<D>::from_fn(|d, _| if d == 0 { x } else { y }));
            }
        }
    }
}

/// The fluid particle volume `1 / Σ W` over the sites of `lattice` (self term included): the volume at which a
/// particle inside a block has exactly the rest density. [`lattice_volume`] for the square lattice.
pub fn fluid_volume<const D: usize>(lattice: Lattice, kernel: &CubicSpline<D>, r: Real) -> Real {
    match lattice {
        Lattice::Square => lattice_volume(kernel, r),
        Lattice::Hexagonal => {
            let (a, dy) = hexagonal_spacing(r);
            // The site of row 0 at x = a/4, and the sites within two supports of it.
            let centre = Vector::<D>::from_fn(|d, _| if d == 0 { 0.25 * a } else { 0.5 * dy });
            let reach = 2.0 * kernel.support();
            let lo: Vec<Real> = (0..D).map(|d| centre[d] - reach).collect();
            let hi: Vec<Real> = (0..D).map(|d| centre[d] + reach).collect();
            let mut sum = 0.0;
            hexagonal_sites::<D>(&lo, &hi, r, |x| sum += kernel.w(&(x - centre)));
            1.0 / sum
        }
    }
}

/// Fluid particle volume `1 / Σ_lattice W`: the volume at which a particle inside a block of the sampling lattice
/// (spacing `2r`) has exactly the rest density.
pub fn lattice_volume<const D: usize>(kernel: &CubicSpline<D>, r: Real) -> Real {
    let mut sum = 0.0;
    patch::<D>(2.0 * r, 3, (-3, 3), 0.0, |x| sum += kernel.w(&x));
    1.0 / sum
}

/// `V_f Σ W` over a cubic lattice of spacing `2r φ^{-1/D}` (self term included): the fluid-phase part of Eq. 4 at
/// a pore-water particle when the water fills a fraction `φ` of space on a regular lattice. 1 at `φ = 1` (the
/// sampling lattice); above `φ` for sparse water, where the particle's own weight `V_f W(0)` dominates the sum
/// (3D: 0.446 at φ = 0.4, 0.522 at 0.5; 2D: 0.488 at 0.4, 0.546 at 0.5). `φ` must lie in (0, 1].
pub fn pore_lattice_sum<const D: usize>(kernel: &CubicSpline<D>, r: Real, phi: Real) -> Real {
    let s = 2.0 * r * phi.powf(-1.0 / D as Real);
    let n = (kernel.support() / s).ceil() as i64;
    let v_f = lattice_volume(kernel, r);
    let mut sum = 0.0;
    patch::<D>(s, n, (-n, n), 0.0, |x| sum += kernel.w(&x));
    v_f * sum
}

/// The outward offset of the wall layers at which a fluid particle touching a flat wall, with fluid volumes
/// [`lattice_volume`] and Akinci boundary volumes, has exactly the rest density (see the module docs).
pub fn wall_offset<const D: usize>(kernel: &CubicSpline<D>, r: Real) -> Real {
    let s = 2.0 * r;
    let v_f = lattice_volume(kernel, r);
    // The probe particle sits at the origin, a distance r above the wall face at −r; the fluid fills the layers
    // at 0, s, 2s, …; the wall layers lie at −s − δ, −2s − δ.
    let mut fluid = 0.0;
    patch::<D>(s, 3, (0, 3), 0.0, |x| fluid += v_f * kernel.w(&x));
    let density_at = |delta: Real| {
        let mut wall = Vec::new();
        patch::<D>(s, 5, (-(BOUNDARY_LAYERS as i64), -1), -delta, |x| {
            wall.push(x)
        });
        let mut sum = fluid;
        for b in wall.iter().filter(|b| b.norm() < kernel.support()) {
            let sigma: Real = wall.iter().map(|c| kernel.w(&(b - c))).sum();
            sum += kernel.w(b) / sigma;
        }
        sum
    };
    let (mut lo, mut hi) = (0.0, r);
    if density_at(lo) <= 1.0 {
        return 0.0;
    }
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if density_at(mid) > 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Unfilled gaps left by fluid blocks whose extent is not a whole number of spacings `2r`: the lattice starts at
/// `min` and stops at the last whole spacing, so a remainder of `(max − min) mod 2r` stays empty at the `max`
/// side. Against a wall the water flows into that gap when the simulation starts (a block of 0.25 m at r = 1 cm
/// fills 0.24 m and spreads by 4 %), which disturbs a scene meant to start at rest. One sentence per block and
/// axis whose gap is at least half a particle radius.
pub fn fluid_block_gaps(scene: &Scene) -> Vec<String> {
    const AXES: [&str; 3] = ["x", "y", "z"];
    if scene.lattice == Lattice::Hexagonal {
        // A block takes the sites of the fixed lattice inside it, and walls take theirs: no gap between them.
        return Vec::new();
    }
    let s = 2.0 * scene.particle_radius;
    let mut out = Vec::new();
    for (k, b) in scene.fluid_blocks.iter().enumerate() {
        for (d, axis) in AXES.iter().enumerate().take(b.min.len().min(b.max.len())) {
            let extent = b.max[d] - b.min[d];
            let count = lattice_count(extent, scene.particle_radius);
            let filled = count as Real * s;
            let gap = extent - filled;
            if count > 0 && gap >= 0.25 * s {
                out.push(format!(
                    "fluid_blocks[{k}]: the {axis} extent {extent} m is not a whole number of spacings 2r = {s} m: \
                     {count} particles fill {filled:.6} m and leave {gap:.6} m empty at the max side (the water \
                     flows into that gap at the start); use an extent of {filled:.6} or {:.6} m",
                    filled + s,
                ));
            }
        }
    }
    out
}

/// Fluid particles of all blocks, in block order.
pub fn sample_fluid<const D: usize>(scene: &Scene) -> FluidSample<D> {
    let mut out = FluidSample::default();
    for (k, b) in scene.fluid_blocks.iter().enumerate() {
        let v = b
            .velocity
            .as_deref()
            .map(Vector::<D>::from_column_slice)
            .unwrap_or_else(Vector::<D>::zeros);
        let mut rng = ChaCha8Rng::seed_from_u64(k as u64);
        let noise = b.velocity_noise.unwrap_or(0.0);
        let add = |x: Vector<D>| {
            if b.overlap_bodies || !scene.porous_bodies.iter().any(|p| p.shape.contains(&x)) {
                out.position.push(x);
                out.velocity.push(if noise > 0.0 {
                    v + Vector::<D>::from_fn(|_, _| rng.random_range(-noise..=noise))
                } else {
                    v
                });
            }
        };
        match scene.lattice {
            Lattice::Square => lattice::<D>(&b.min, &b.max, scene.particle_radius, add),
            Lattice::Hexagonal => hexagonal_sites::<D>(&b.min, &b.max, scene.particle_radius, add),
        }
    }
    for body in scene.porous_bodies.iter().filter(|b| b.saturated) {
        for x in pore_fluid::<D>(body, scene.particle_radius) {
            out.position.push(x);
            out.velocity.push(Vector::<D>::zeros());
        }
    }
    out
}

/// Solid particles of all porous bodies, in body order.
#[derive(Clone, Debug, Default)]
pub struct SolidSample<const D: usize> {
    /// Positions.
    pub position: Vec<Vector<D>>,
    /// Index of the body (into `Scene::porous_bodies`) of each particle.
    pub body: Vec<u32>,
}

/// Calls `f` with the lattice points (spacing `2r`, starting `r` inside the shape's bounding box) whose centres lie
/// inside the shape, and their lattice indices.
fn shape_lattice<const D: usize>(shape: &Shape, r: Real, mut f: impl FnMut(Vector<D>, &[i64])) {
    let (lo, hi) = shape.bounds(D);
    indexed_lattice::<D>(&lo, &hi, r, |x, k| {
        if shape.contains(&x) {
            f(x, k)
        }
    });
}

/// Solid particles of every porous body: the body's shape sampled on the fluid lattice. Their volumes (pores
/// included) are [`lattice_volume`], so that `Σ_l V_l W_kl = 1` inside a body (MODEL.md "Sampling and masses").
pub fn sample_solids<const D: usize>(scene: &Scene) -> SolidSample<D> {
    let mut out = SolidSample::default();
    for (k, b) in scene.porous_bodies.iter().enumerate() {
        shape_lattice::<D>(&b.shape, scene.particle_radius, |x, _| {
            out.position.push(x);
            out.body.push(k as u32);
        });
    }
    out
}

/// The fluid that fills the pores of a saturated body: a regular lattice of spacing `2r / φ^{1/D}` over the
/// body's shape, so that its number density is `φ / V_f` (φ times the body's volume in water at rest density).
///
/// Why a coarser lattice and not a subset of the body's lattice: Eq. 4 sums the fluid's own kernel weight
/// `V_f W(0)` (0.32 in 3D, 0.46 in 2D) at every fluid particle, and a random subset of fraction φ of the lattice
/// puts that whole self term on top of `φ` of everything else: `ρ̃/ρ⁰ = 1 + (1 − φ) V_f W(0)`, 16 % too dense at
/// φ = 0.5 in 3D, so the first pressure solve blasts the pore water out. The regular lattice of the right
/// density is exactly the packing for which Eq. 4's self-term weight is set (`model::density::PorePacking`), so
/// the pore water starts at rest density away from the body's surface.
fn pore_fluid<const D: usize>(body: &PorousBody, r: Real) -> Vec<Vector<D>> {
    let spacing = 2.0 * r / body.porosity.powf(1.0 / D as Real);
    let (lo, hi) = body.shape.bounds(D);
    let mut out = Vec::new();
    // `lattice` starts half a spacing inside `lo`; its parameter is that half spacing.
    lattice::<D>(&lo, &hi, 0.5 * spacing, |x| {
        if body.shape.contains(&x) {
            out.push(x);
        }
    });
    out
}

impl Shape {
    /// The bounding box `(min, max)` of the shape in `dim` dimensions.
    pub fn bounds(&self, dim: usize) -> (Vec<Real>, Vec<Real>) {
        match self {
            Shape::Box(b) => (b.min.clone(), b.max.clone()),
            Shape::Sphere { center, radius } => (
                center.iter().map(|c| c - radius).collect(),
                center.iter().map(|c| c + radius).collect(),
            ),
            Shape::Polygon { vertices, extent } => {
                let mut lo = vec![Real::INFINITY; dim];
                let mut hi = vec![Real::NEG_INFINITY; dim];
                for v in vertices {
                    for (axis, c) in [(0, v[0]), (dim - 1, v[1])] {
                        lo[axis] = lo[axis].min(c);
                        hi[axis] = hi[axis].max(c);
                    }
                }
                if dim == 3 {
                    let e = extent.unwrap_or([0.0, 0.0]);
                    lo[1] = e[0];
                    hi[1] = e[1];
                }
                (lo, hi)
            }
        }
    }

    /// Whether the point `x` lies inside the shape (boundary points count as inside for boxes).
    pub fn contains<const D: usize>(&self, x: &Vector<D>) -> bool {
        match self {
            Shape::Box(b) => (0..D).all(|d| x[d] >= b.min[d] && x[d] <= b.max[d]),
            Shape::Sphere { center, radius } => {
                (0..D).map(|d| (x[d] - center[d]).powi(2)).sum::<Real>() <= radius * radius
            }
            Shape::Polygon { vertices, extent } => {
                if D == 3 {
                    let e = extent.unwrap_or([0.0, 0.0]);
                    if x[1] < e[0] || x[1] > e[1] {
                        return false;
                    }
                }
                // Even–odd rule in the (x, height) plane.
                let (px, py) = (x[0], x[D - 1]);
                let mut inside = false;
                let n = vertices.len();
                for a in 0..n {
                    let (p, q) = (vertices[a], vertices[(a + n - 1) % n]);
                    if (p[1] > py) != (q[1] > py) {
                        let t = (py - p[1]) / (q[1] - p[1]);
                        if px < p[0] + t * (q[0] - p[0]) {
                            inside = !inside;
                        }
                    }
                }
                inside
            }
        }
    }
}

/// Boundary sample positions of all walls, the layers moved away from the fluid by `offset` ([`wall_offset`];
/// unused on the hexagonal lattice, whose walls continue the fluid's lattice),
/// and the range of samples of each wall in scene order; volumes are computed by the solver (Akinci et al. 2012).
/// Moving boxes are sampled where their path puts them at `t = 0`.
pub fn sample_boundaries<const D: usize>(
    scene: &Scene,
    offset: Real,
) -> (Vec<Vector<D>>, Vec<std::ops::Range<usize>>) {
    let r = scene.particle_radius;
    let thickness = BOUNDARY_LAYERS as Real * 2.0 * r;
    let mut out = Vec::new();
    let mut ranges = Vec::new();
    for wall in &scene.boundaries {
        let start = out.len();
        if scene.lattice == Lattice::Hexagonal {
            hexagonal_wall::<D>(wall, r, thickness, |x| out.push(x));
            ranges.push(start..out.len());
            continue;
        }
        match wall {
            Boundary::Tank(t) => {
                // The lattice of the expanded box, keeping the points outside the inner box.
                let (lo, hi) = grown_tank::<D>(t, thickness);
                lattice::<D>(&lo, &hi, r, |mut x| {
                    if (0..D).any(|d| x[d] < t.min[d] || x[d] > t.max[d]) {
                        for d in 0..D {
                            if x[d] < t.min[d] {
                                x[d] -= offset;
                            } else if x[d] > t.max[d] {
                                x[d] += offset;
                            }
                        }
                        out.push(x);
                    }
                });
            }
            Boundary::Box(_) | Boundary::MovingBox(_) => {
                // A shell of the given thickness inside the obstacle (its core never touches fluid).
                let b = wall.obstacle_at(0.0).expect("an obstacle");
                lattice::<D>(&b.min, &b.max, r, |mut x| {
                    if (0..D).any(|d| x[d] - b.min[d] < thickness || b.max[d] - x[d] < thickness) {
                        for d in 0..D {
                            if x[d] - b.min[d] < thickness {
                                x[d] += offset;
                            } else if b.max[d] - x[d] < thickness {
                                x[d] -= offset;
                            }
                        }
                        out.push(x);
                    }
                });
            }
        }
        ranges.push(start..out.len());
    }
    (out, ranges)
}

/// A tank's box grown by the wall `thickness` on every side but an open top: the region its walls sample.
fn grown_tank<const D: usize>(t: &TankShape, thickness: Real) -> (Vec<Real>, Vec<Real>) {
    let lo = t.min.iter().map(|x| x - thickness).collect();
    let mut hi: Vec<Real> = t.max.iter().map(|x| x + thickness).collect();
    if t.open_top {
        hi[D - 1] = t.max[D - 1];
    }
    (lo, hi)
}

/// The hexagonal lattice's sites ([`hexagonal_sites`]) of one wall, `thickness` deep: a tank's sites in the box
/// grown by `thickness` (not above an open top) outside its interior, an obstacle's sites inside it within
/// `thickness` of a face. No offset: the walls continue the fluid's lattice (module docs).
fn hexagonal_wall<const D: usize>(
    wall: &Boundary,
    r: Real,
    thickness: Real,
    mut f: impl FnMut(Vector<D>),
) {
    let outside =
        |x: &Vector<D>, lo: &[Real], hi: &[Real]| (0..D).any(|d| x[d] < lo[d] || x[d] >= hi[d]);
    match wall {
        Boundary::Tank(t) => {
            let (lo, hi) = grown_tank::<D>(t, thickness);
            hexagonal_sites::<D>(&lo, &hi, r, |x| {
                if outside(&x, &t.min, &t.max) {
                    f(x)
                }
            });
        }
        Boundary::Box(_) | Boundary::MovingBox(_) => {
            let b = wall.obstacle_at(0.0).expect("an obstacle");
            let lo: Vec<Real> = b.min.iter().map(|x| x + thickness).collect();
            let hi: Vec<Real> = b.max.iter().map(|x| x - thickness).collect();
            hexagonal_sites::<D>(&b.min, &b.max, r, |x| {
                if outside(&x, &lo, &hi) {
                    f(x)
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pore_lattice_sum_is_one_on_the_sampling_lattice_and_counts_the_self_term_when_sparse() {
        let r = 0.01;
        let k2 = CubicSpline::<2>::for_particle_radius(r);
        let k3 = CubicSpline::<3>::for_particle_radius(r);
        assert!((pore_lattice_sum(&k2, r, 1.0) - 1.0).abs() < 1e-12);
        assert!((pore_lattice_sum(&k3, r, 1.0) - 1.0).abs() < 1e-12);
        // Very sparse water: only the self term V_f W(0) is left.
        let v3 = lattice_volume(&k3, r);
        assert!((pore_lattice_sum(&k3, r, 0.05) - v3 * k3.w_zero()).abs() < 1e-12);
        // Independent lattice sums (numpy, cubic spline with H = 4r) at φ = 0.4.
        assert!((pore_lattice_sum(&k3, r, 0.4) - 0.4456).abs() < 1e-3);
        assert!((pore_lattice_sum(&k2, r, 0.4) - 0.4877).abs() < 1e-3);
    }

    #[test]
    fn fluid_blocks_that_do_not_fill_whole_spacings_are_reported() {
        let scene = |max_x: Real| {
            Scene::from_json(&format!(
                r#"{{"dim": 2, "particle_radius": 0.01, "end_time": 0.1,
                "fluid_blocks": [{{"min": [0, 0], "max": [{max_x}, 0.5]}}],
                "boundaries": [{{"tank": {{"min": [0, 0], "max": [0.3, 0.8], "open_top": true}}}}]}}"#
            ))
            .unwrap()
        };
        // 0.25 m at 2r = 0.02 m: 12 particles fill 0.24 m, 1 cm stays empty (the water column study's quick case).
        let gaps = fluid_block_gaps(&scene(0.25));
        assert_eq!(gaps.len(), 1, "{gaps:?}");
        assert!(gaps[0].contains("fluid_blocks[0]") && gaps[0].contains("x extent"));
        // Whole spacings (within rounding) and a remainder below half a radius are not reported.
        assert!(fluid_block_gaps(&scene(0.24)).is_empty());
        assert!(fluid_block_gaps(&scene(0.244)).is_empty());
        assert_eq!(fluid_block_gaps(&scene(0.246)).len(), 1);
    }

    #[test]
    fn lattice_volume_and_wall_offset_match_the_flat_wall_calculation() {
        // Independent figures from a direct lattice calculation (2D: lattice sum 1.00086, 3D: 0.99997; a wall at
        // the lattice position gives 1.0309 / 1.0263 and crosses rest density near δ = 0.1 r).
        let r = 0.01;
        let k2 = CubicSpline::<2>::for_particle_radius(r);
        let k3 = CubicSpline::<3>::for_particle_radius(r);
        assert!((lattice_volume(&k2, r) / (2.0 * r).powi(2) - 1.0 / 1.000862).abs() < 1e-5);
        assert!((lattice_volume(&k3, r) / (2.0 * r).powi(3) - 1.0 / 0.999972).abs() < 1e-5);
        for (delta, what) in [(wall_offset(&k2, r), "2D"), (wall_offset(&k3, r), "3D")] {
            assert!(
                delta > 0.08 * r && delta < 0.12 * r,
                "{what}: offset {delta}"
            );
        }
    }

    fn block_scene(block: &str) -> Scene {
        Scene::from_json(&format!(
            r#"{{"dim": 2, "particle_radius": 0.01, "end_time": 0.1,
                "fluid_blocks": [{block}],
                "porous_bodies": [{{"shape": {{"box": {{"min": [0.0, 0.0], "max": [0.2, 0.2]}}}},
                    "porosity": 0.5, "solid_density": 1500.0}}]}}"#
        ))
        .unwrap()
    }

    #[test]
    fn velocity_noise_is_uniform_in_its_range_and_the_same_every_time() {
        let a = 0.5;
        let scene = block_scene(&format!(
            r#"{{"min": [0.0, 0.4], "max": [1.0, 1.4], "velocity": [1.0, 0.0], "velocity_noise": {a}}}"#
        ));
        let s = sample_fluid::<2>(&scene);
        assert_eq!(s.position.len(), 2500);
        assert_eq!(s.velocity, sample_fluid::<2>(&scene).velocity);
        let noise: Vec<Real> = s.velocity.iter().flat_map(|v| [v[0] - 1.0, v[1]]).collect();
        assert!(noise.iter().all(|n| n.abs() <= a));
        // Uniform on [−a, a]: mean 0, variance a²/3. Over n = 5000 values the mean's standard error is a/√(3n) and
        // the variance's √((E x⁴ − (E x²)²)/n) = a² √((1/5 − 1/9)/n); allow four standard errors.
        let n = noise.len() as Real;
        let mean = noise.iter().sum::<Real>() / n;
        let var = noise.iter().map(|x| (x - mean).powi(2)).sum::<Real>() / n;
        assert!(mean.abs() < 4.0 * a / (3.0 * n).sqrt(), "mean {mean}");
        let se_var = (a.powi(4) * (1.0 / 5.0 - 1.0 / 9.0) / n).sqrt();
        assert!((var - a * a / 3.0).abs() < 4.0 * se_var, "variance {var}");
    }

    #[test]
    fn overlapping_blocks_keep_their_particles_inside_porous_bodies() {
        // A 0.4 × 0.2 block half over the body [0, 0.2]²: 20 × 10 lattice points, 10 × 10 of them in the body.
        let block = r#"{"min": [0.0, 0.0], "max": [0.4, 0.2]"#;
        let apart = sample_fluid::<2>(&block_scene(&format!("{block}}}")));
        let overlapping = sample_fluid::<2>(&block_scene(&format!(
            "{block}, \"overlap_bodies\": true}}"
        )));
        assert_eq!(apart.position.len(), 100);
        assert_eq!(overlapping.position.len(), 200);
    }

    #[test]
    fn the_hexagonal_lattice_has_six_neighbours_at_one_spacing_and_the_square_lattices_area_per_site(
    ) {
        let r = 0.01;
        let (a, dy) = hexagonal_spacing(r);
        assert!((a * dy - 4.0 * r * r).abs() < 1e-15 && (dy / a - 0.75_f64.sqrt()).abs() < 1e-15);
        let mut sites = Vec::new();
        hexagonal_sites::<2>(&[-0.3, -0.2], &[0.5, 0.6], r, |x| sites.push(x));
        // Sites per area: 1/(2r)², up to the rows and columns cut at the edges (at most one per unit length of
        // perimeter and spacing).
        let (area, perimeter) = (0.8 * 0.8, 3.2);
        let expected = area / (4.0 * r * r);
        assert!(
            (sites.len() as Real - expected).abs() <= perimeter / dy,
            "{} sites, {expected} expected",
            sites.len()
        );
        for x in sites
            .iter()
            .filter(|x| x[0].abs() < 0.1 && x[1].abs() < 0.1)
        {
            let mut distances: Vec<Real> = sites
                .iter()
                .map(|y| (y - x).norm())
                .filter(|&d| d > 0.0)
                .collect();
            distances.sort_by(Real::total_cmp);
            assert!(
                distances[..6].iter().all(|d| (d - a).abs() < 1e-12),
                "{:?}",
                &distances[..7]
            );
            assert!((distances[6] - 3.0_f64.sqrt() * a).abs() < 1e-12);
        }
    }

    #[test]
    fn fluid_next_to_hexagonal_walls_sees_the_whole_lattice() {
        // A block filling the lower part of a tank, on the hexagonal lattice: blocks and walls are parts of one
        // lattice, so every fluid particle farther than H below the free surface has the density of the infinite
        // lattice (`V_f Σ W = 1`) and a zero kernel-gradient sum, next to the walls and in the corners as well.
        let scene = Scene::from_json(
            r#"{"dim": 2, "particle_radius": 0.01, "end_time": 0.1, "lattice": "hexagonal",
                "fluid_blocks": [{"min": [0, 0], "max": [0.23, 0.3]}],
                "boundaries": [{"tank": {"min": [0, 0], "max": [0.23, 0.5], "open_top": true}}]}"#,
        )
        .unwrap();
        let r = scene.particle_radius;
        let kernel = CubicSpline::<2>::for_particle_radius(r);
        let v_f = fluid_volume(Lattice::Hexagonal, &kernel, r);
        let fluid = sample_fluid::<2>(&scene).position;
        let (walls, ranges) = sample_boundaries::<2>(&scene, 0.0);
        assert_eq!(ranges, vec![0..walls.len()]);
        let all: Vec<Vector<2>> = fluid.iter().chain(&walls).copied().collect();
        let (a, _) = hexagonal_spacing(r);
        let top = fluid.iter().map(|x| x[1]).fold(Real::MIN, Real::max);
        let mut checked = 0;
        for x in &fluid {
            let nearest = all
                .iter()
                .map(|y| (y - x).norm())
                .filter(|&d| d > 0.0)
                .fold(Real::MAX, Real::min);
            assert!(
                (nearest - a).abs() < 1e-12,
                "a fluid particle {nearest} m from its nearest neighbour"
            );
            assert!(
                x[0] > 0.0 && x[0] < 0.23 && x[1] > 0.0,
                "fluid outside the tank at {x:?}"
            );
            if top - x[1] < kernel.support() {
                continue;
            }
            let density: Real = all.iter().map(|y| v_f * kernel.w(&(x - y))).sum();
            let gradient: Vector<2> = all.iter().map(|y| kernel.grad_w(&(x - y)) * v_f).sum();
            assert!(
                (density - 1.0).abs() < 1e-12,
                "V_f Σ W = {density} at {x:?}"
            );
            assert!(
                gradient.norm() * kernel.support() < 1e-12,
                "Σ V ∇W = {gradient:?} at {x:?}"
            );
            checked += 1;
        }
        assert!(checked > 100, "{checked} particles checked");
        // The walls are H thick: every site within H of the fluid belongs to the fluid or to a wall.
        let mut lattice = Vec::new();
        hexagonal_sites::<2>(&[-0.1, -0.1], &[0.33, 0.5], r, |x| lattice.push(x));
        for site in lattice {
            // Below the block's top (above it is air).
            let near_fluid =
                site[1] < 0.3 && fluid.iter().any(|x| (x - site).norm() < kernel.support());
            if near_fluid {
                assert!(
                    all.iter().any(|y| (y - site).norm() < 1e-12),
                    "site {site:?} is empty"
                );
            }
        }
    }
}
