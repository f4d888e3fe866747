//! Kinematic boundaries (`moving_box`): a plate that follows its path pushes fluid and squeezes elastic bodies.

use nalgebra::Matrix2;
use porous_sph::math::{Real, Vector};
use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;

/// A weightless dry porous elastic block `[0.1, 0.2] × [0, 0.1]` (r = 5 mm, ν = 0.3, plane strain) of porosity
/// `porosity` with compressible or incompressible pores on the floor of a tank, a frictionless plate touching its
/// top that moves down by `squeeze` over 1 s and then holds.
fn pressed_block(squeeze: Real, porosity: Real, compressible: bool) -> Scene {
    Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": 0.005, "end_time": 1.6, "gravity": [0.0, 0.0],
        "time_step": {{"fixed": 0.001}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.0}},
        "fluid_blocks": [],
        "velocity_solver": {{"tolerance": 1e-8, "max_iterations": 500}},
        "porous_bodies": [{{"shape": {{"box": {{"min": [0.1, 0.0], "max": [0.2, 0.1]}}}},
            "porosity": {porosity}, "solid_density": 2000.0, "kind": "elastic", "youngs_modulus": 1e5,
            "poisson_ratio": 0.3, "compressible_pores": {compressible}}}],
        "boundaries": [
            {{"tank": {{"min": [0.0, 0.0], "max": [0.3, 0.3], "open_top": true}}}},
            {{"moving_box": {{"min": [0.05, 0.1], "max": [0.25, 0.13],
                "path": [{{"time": 0.0, "offset": [0.0, 0.0]}}, {{"time": 1.0, "offset": [0.0, {drop}]}}]}}}}
        ]
    }}"#,
        drop = -squeeze,
    ))
    .unwrap()
}

/// Least-squares affine fit `x ≈ A X + b` of the particles whose rest position lies at least `margin` inside the
/// block: `A` and the RMS of the residual.
fn affine_fit(rest: &[Vector<2>], x: &[Vector<2>], margin: Real) -> (Matrix2<Real>, Real) {
    let inner: Vec<usize> = (0..rest.len())
        .filter(|&k| {
            let p = rest[k];
            p[0] > 0.1 + margin && p[0] < 0.2 - margin && p[1] > margin && p[1] < 0.1 - margin
        })
        .collect();
    let n = inner.len() as Real;
    let mean = |v: &[Vector<2>]| inner.iter().map(|&k| v[k]).sum::<Vector<2>>() / n;
    let (mx, mr) = (mean(x), mean(rest));
    let (mut sxr, mut srr) = (Matrix2::<Real>::zeros(), Matrix2::<Real>::zeros());
    for &k in &inner {
        let (a, b) = (x[k] - mx, rest[k] - mr);
        sxr += a * b.transpose();
        srr += b * b.transpose();
    }
    let fit = sxr * srr.try_inverse().unwrap();
    let rms = (inner
        .iter()
        .map(|&k| (x[k] - mx - fit * (rest[k] - mr)).norm_squared())
        .sum::<Real>()
        / n)
        .sqrt();
    (fit, rms)
}

/// Squeezes the block (φ = 0.5, compressible pores) by `squeeze` with hourglass control `alpha`: the top row's
/// height, the plate face's and the interior's affine fit.
fn squeeze(squeeze: Real, alpha: Real) -> (Real, Real, Matrix2<Real>, Real) {
    squeeze_block(pressed_block(squeeze, 0.5, true), alpha)
}

fn squeeze_block(mut scene: Scene, alpha: Real) -> (Real, Real, Matrix2<Real>, Real) {
    scene.porous_bodies[0].hourglass_control = Some(alpha);
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    assert_eq!(sim.moving_walls().len(), 1);
    let rest = sim.solid().position.clone();
    while sim.time() < scene.end_time - 1e-9 {
        sim.step().unwrap();
    }
    let x = &sim.solid().position;
    let top = x.iter().map(|p| p[1]).fold(Real::NEG_INFINITY, Real::max);
    let face = 0.1 + sim.moving_walls()[0].offset(sim.time())[1];
    let (fit, rms) = affine_fit(&rest, x, 0.02);
    (top, face, fit, rms)
}

#[test]
fn a_plate_squeezes_an_elastic_block_with_the_poisson_bulge_of_uniaxial_stress() {
    let r = 0.005;
    let (top, face, fit, rms) = squeeze(0.01, 5.0);
    // The top row keeps its radius from the plate's face.
    assert!(
        (top - (face - r)).abs() < 0.1 * r,
        "top row at {top} m, plate face at {face} m"
    );
    // Frictionless faces: uniaxial stress, σ_xx = 0, so in plane strain ε_xx = −ν/(1 − ν) ε_yy (exact for the
    // corotated model, whose stress is linear in the stretch). Measured in the interior (two spacings in from
    // every face): the rows touching the plate and the floor compress more than the interior (8.4 mm spacing
    // against 9.05 mm), a surface effect of the discretisation.
    let (ex, ey) = (fit[(0, 0)] - 1.0, fit[(1, 1)] - 1.0);
    let nu = 0.3;
    let expected = -nu / (1.0 - nu) * ey;
    assert!(ey < -0.08, "the block was not compressed: ε_yy = {ey}");
    assert!(
        (ex / expected - 1.0).abs() < 0.10,
        "lateral strain {ex}, uniaxial stress predicts {expected} (ε_yy = {ey})"
    );
    // The interior deforms affinely: no zero-energy (hourglass) pattern. Without hourglass control the
    // rows alternate (8.7 / 9.4 mm spacing): the same fit leaves a residual several times larger.
    let (_, _, _, uncontrolled) = squeeze(0.01, 0.0);
    eprintln!(
        "squeezed block: ε_yy {ey:.4}, ε_xx {ex:.4} (uniaxial stress: {expected:.4}), residual {:.3} % of the \
         spacing (no hourglass control: {:.3} %)",
        100.0 * rms / (2.0 * r),
        100.0 * uncontrolled / (2.0 * r)
    );
    assert!(rms < 0.01 * 2.0 * r, "non-affine residual {rms} m");
    assert!(uncontrolled > 3.0 * rms, "{uncontrolled} vs {rms}");
}

#[test]
fn a_plate_lowered_into_water_raises_the_level_by_the_volume_it_displaces_and_stays_dry_inside() {
    // A 2D tank 0.4 m wide with 0.12 m of water; a 0.1 m wide plate enters 0.06 m deep in 1 s and holds for
    // 1 s. The level rises by 0.1 × 0.06 / (0.4 − 0.1) = 0.02 m around it.
    let r = 0.005;
    let scene = Scene::from_json(&format!(
        r#"{{
        "dim": 2, "particle_radius": {r}, "end_time": 2.0,
        "time_step": {{"cfl": {{"number": 0.4, "min_dt": 1e-5, "max_dt": 0.002}}}},
        "fluid": {{"rest_density": 1000.0, "viscosity": 0.01}},
        "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.4, 0.12]}}],
        "boundaries": [
            {{"tank": {{"min": [0.0, 0.0], "max": [0.4, 0.4], "open_top": true}}}},
            {{"moving_box": {{"min": [0.15, 0.14], "max": [0.25, 0.3],
                "path": [{{"time": 0.0, "offset": [0.0, 0.0]}}, {{"time": 1.0, "offset": [0.0, -0.08]}}]}}}}
        ]
    }}"#
    ))
    .unwrap();
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    let mass0: Real = sim.fluid().mass.iter().sum();
    let mut worst_inside: Real = 0.0;
    while sim.time() < scene.end_time - 1e-9 {
        sim.step().unwrap();
        let o = sim.moving_walls()[0].offset(sim.time())[1];
        let (lo, hi) = (0.14 + o, 0.3 + o);
        // Depth of the deepest fluid particle inside the plate (positive: inside).
        for p in &sim.fluid().position {
            if p[0] > 0.15 && p[0] < 0.25 && p[1] > lo && p[1] < hi {
                let depth = (p[0] - 0.15).min(0.25 - p[0]).min(p[1] - lo).min(hi - p[1]);
                worst_inside = worst_inside.max(depth);
            }
        }
    }
    assert!(
        worst_inside < 0.5 * r,
        "a fluid particle got {worst_inside} m into the plate"
    );
    let mass: Real = sim.fluid().mass.iter().sum();
    assert_eq!(mass, mass0);
    // Level beside the plate: the mean height of the top particles in two 5 cm strips, plus r.
    let level = |a: Real, b: Real| {
        let mut ys: Vec<Real> = sim
            .fluid()
            .position
            .iter()
            .filter(|p| p[0] > a && p[0] < b)
            .map(|p| p[1])
            .collect();
        ys.sort_by(|a, b| b.total_cmp(a));
        ys[..5].iter().sum::<Real>() / 5.0 + r
    };
    let measured = 0.5 * (level(0.03, 0.08) + level(0.32, 0.37));
    let expected = 0.12 + 0.1 * 0.06 / 0.3;
    assert!(
        (measured - expected).abs() < 2.0 * r,
        "level {measured} m beside the plate, volume conservation predicts {expected} m"
    );
}

/// The volume ratio the SPH density of Eq. 3 reports for an interior particle of the lattice (spacing `2r`,
/// volumes normalised so that `Σ V W = 1` at rest) deformed affinely by `f`: `Σ W(X) / Σ W(F X)`. It differs
/// from `det F` by the kernel sum's error for a stretched lattice: how well a volume constraint on the SPH
/// density can hold `det F` at this resolution.
fn sph_volume_ratio(f: &Matrix2<Real>, r: Real) -> Real {
    let kernel = porous_sph::kernel::CubicSpline::<2>::for_particle_radius(r);
    let (mut rest, mut deformed) = (0.0, 0.0);
    for i in -6..=6 {
        for j in -6..=6 {
            let x = Vector::<2>::new(i as Real, j as Real) * (2.0 * r);
            rest += kernel.w(&x);
            deformed += kernel.w(&(f * x));
        }
    }
    rest / deformed
}

/// Incompressible pores (`compressible_pores: false`, Eq. 5 with the rest bulk density): the block squeezed by
/// the plate keeps its volume and spreads sideways instead of compressing as ν = 0.3 alone would let it.
#[test]
fn a_block_with_incompressible_pores_keeps_its_volume_when_squeezed() {
    let r = 0.005;
    let (_, _, fit, _) = squeeze_block(pressed_block(0.01, 0.5, false), 5.0);
    let (ex, ey) = (fit[(0, 0)] - 1.0, fit[(1, 1)] - 1.0);
    let (area, sph) = (fit.determinant(), sph_volume_ratio(&fit, r));
    let (_, _, free, _) = squeeze(0.01, 5.0);
    eprintln!(
        "incompressible pores: ε_yy {ey:.4}, ε_xx {ex:.4}, interior area ratio {area:.5} (SPH density's \
         volume ratio {sph:.5}; compressible pores: {:.5})",
        free.determinant()
    );
    assert!(ey < -0.08, "the block was not compressed: ε_yy = {ey}");
    // The skeleton pressure holds the SPH density at its rest value (average error 5e-4); the SPH density of a
    // lattice stretched like this one differs from det F by 0.3 % (`sph_volume_ratio`, printed), so the area is
    // checked to 0.5 %, where ν = 0.3 alone gives an area 6 % smaller.
    assert!(
        (sph - area).abs() < 0.005,
        "lattice sum {sph} vs area {area}"
    );
    assert!((area - 1.0).abs() < 0.005, "interior area ratio {area}");
    assert!(
        free.determinant() < 0.95,
        "compressible pores: {}",
        free.determinant()
    );
}

/// Compressible pores (the default): the pores may close but the skeleton material not. Squeezed 20 %, a block
/// of porosity 0.5 loses 13 % of its area (pores closing, ν = 0.3), one of porosity 0.1 only its pore volume:
/// Eq. 5 with `ρ⁰ = ρ_s⁰` keeps it at `1 − φ = 0.9` and it spreads instead.
#[test]
fn a_sponge_squeezed_beyond_its_pore_volume_keeps_its_skeleton_volume() {
    let r = 0.005;
    let (_, _, free, _) = squeeze_block(pressed_block(0.02, 0.5, true), 5.0);
    let (_, _, fit, _) = squeeze_block(pressed_block(0.02, 0.1, true), 5.0);
    let (area, sph) = (fit.determinant(), sph_volume_ratio(&fit, r));
    eprintln!(
        "squeezed 20 %: interior area ratio {:.4} at φ = 0.5; {area:.4} at φ = 0.1 (SPH density's volume \
         ratio {sph:.4}, limit 0.9), ε_yy {:.4}, ε_xx {:.4}",
        free.determinant(),
        fit[(1, 1)] - 1.0,
        fit[(0, 0)] - 1.0
    );
    assert!(
        free.determinant() < 0.9,
        "φ = 0.5: area {}",
        free.determinant()
    );
    // As above: the area to 0.5 % of the limit (the lattice sum's gap to det F is printed).
    assert!(
        (sph - area).abs() < 0.005,
        "lattice sum {sph} vs area {area}"
    );
    assert!(
        area > 0.9 * (1.0 - 0.005),
        "φ = 0.1: interior area ratio {area} (limit 0.9)"
    );
}
