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

use super::{Boundary, PorousBody, Scene, Shape};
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
        lattice::<D>(&b.min, &b.max, scene.particle_radius, |x| {
            if b.overlap_bodies || !scene.porous_bodies.iter().any(|p| p.shape.contains(&x)) {
                out.position.push(x);
                out.velocity.push(if noise > 0.0 {
                    v + Vector::<D>::from_fn(|_, _| rng.random_range(-noise..=noise))
                } else {
                    v
                });
            }
        });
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

/// Boundary sample positions of all walls, the layers moved away from the fluid by `offset` ([`wall_offset`]),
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
        match wall {
            Boundary::Tank(t) => {
                // The lattice of the expanded box, keeping the points outside the inner box.
                let lo: Vec<Real> = t.min.iter().map(|x| x - thickness).collect();
                let mut hi: Vec<Real> = t.max.iter().map(|x| x + thickness).collect();
                if t.open_top {
                    hi[D - 1] = t.max[D - 1];
                }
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
}
