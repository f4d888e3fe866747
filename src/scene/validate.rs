//! Range checks for every scene value, each error naming the field and the allowed range.

use super::{BodyKind, Boundary, Keyframe, Lattice, Scene, SceneError, Settle, Shape, TimeStep};
use crate::math::Real;

/// Largest number of particles a scene may create (a guard against a radius typo that would exhaust memory).
pub const MAX_PARTICLES: f64 = 5.0e7;

fn positive(field: &str, v: Real) -> Result<(), SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!("must be a finite number > 0 (got {v})"),
        ))
    }
}

fn in_range(field: &str, v: Real, lo: Real, hi: Real, what: &str) -> Result<(), SceneError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!("must be {what} (got {v})"),
        ))
    }
}

fn vector(field: &str, v: &[Real], dim: usize) -> Result<(), SceneError> {
    if v.len() != dim {
        return Err(SceneError::invalid(
            field,
            format!("must have {dim} components (dim = {dim}), got {}", v.len()),
        ));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(SceneError::invalid(
            field,
            format!("components must be finite (got {x})"),
        ));
    }
    Ok(())
}

/// Checks `min < max` componentwise with room for at least one particle spacing.
fn box_corners(
    field: &str,
    min: &[Real],
    max: &[Real],
    dim: usize,
    spacing: Real,
) -> Result<(), SceneError> {
    vector(&format!("{field}.min"), min, dim)?;
    vector(&format!("{field}.max"), max, dim)?;
    for d in 0..dim {
        if max[d] - min[d] < spacing * (1.0 - 1e-9) {
            return Err(SceneError::invalid(
                format!("{field}.max"),
                format!(
                    "must exceed `min` by at least one particle spacing 2r = {spacing} along axis {d} (got {} .. {})",
                    min[d], max[d]
                ),
            ));
        }
    }
    Ok(())
}

/// Checks a moving box's path: at least one keyframe, times finite, non-negative and strictly increasing, offsets
/// finite with `dim` components.
fn path(field: &str, path: &[Keyframe], dim: usize) -> Result<(), SceneError> {
    if path.is_empty() {
        return Err(SceneError::invalid(
            field,
            "needs at least one keyframe {\"time\": t, \"offset\": [...]}",
        ));
    }
    let mut last = None;
    for (k, p) in path.iter().enumerate() {
        let f = format!("{field}[{k}].time");
        if !(p.time.is_finite() && p.time >= 0.0) {
            return Err(SceneError::invalid(
                f,
                format!("must be finite and >= 0 (got {})", p.time),
            ));
        }
        if let Some(t) = last {
            if p.time <= t {
                return Err(SceneError::invalid(
                    f,
                    format!(
                        "must exceed the previous keyframe's time {t} (got {})",
                        p.time
                    ),
                ));
            }
        }
        last = Some(p.time);
        vector(&format!("{field}[{k}].offset"), &p.offset, dim)?;
    }
    Ok(())
}

/// The scene name of an obstacle's kind, for messages.
fn obstacle_kind(b: &Boundary) -> &'static str {
    match b {
        Boundary::Tank(_) => "tank",
        Boundary::Box(_) => "box",
        Boundary::MovingBox(_) => "moving_box",
    }
}

fn inside(min: &[Real], max: &[Real], outer_min: &[Real], outer_max: &[Real], tol: Real) -> bool {
    (0..min.len()).all(|d| min[d] >= outer_min[d] - tol && max[d] <= outer_max[d] + tol)
}

fn overlaps(min: &[Real], max: &[Real], other_min: &[Real], other_max: &[Real], tol: Real) -> bool {
    (0..min.len()).all(|d| min[d] < other_max[d] - tol && max[d] > other_min[d] + tol)
}

/// Checks a porous body's shape: finite coordinates with `dim` components, room for a particle.
fn shape(field: &str, shape: &Shape, dim: usize, spacing: Real) -> Result<(), SceneError> {
    match shape {
        Shape::Box(b) => box_corners(&format!("{field}.box"), &b.min, &b.max, dim, spacing),
        Shape::Sphere { center, radius } => {
            vector(&format!("{field}.sphere.center"), center, dim)?;
            if !(radius.is_finite() && *radius >= 0.5 * spacing) {
                return Err(SceneError::invalid(
                    format!("{field}.sphere.radius"),
                    format!(
                        "must be at least the particle radius r = {} (got {radius})",
                        0.5 * spacing
                    ),
                ));
            }
            Ok(())
        }
        Shape::Polygon { vertices, extent } => {
            let f = format!("{field}.polygon");
            if vertices.len() < 3 {
                return Err(SceneError::invalid(
                    format!("{f}.vertices"),
                    format!("needs at least 3 corners (got {})", vertices.len()),
                ));
            }
            if let Some(v) = vertices.iter().flatten().find(|v| !v.is_finite()) {
                return Err(SceneError::invalid(
                    format!("{f}.vertices"),
                    format!("coordinates must be finite (got {v})"),
                ));
            }
            let n = vertices.len();
            let area = 0.5
                * (0..n)
                    .map(|a| {
                        let (p, q) = (vertices[a], vertices[(a + 1) % n]);
                        p[0] * q[1] - q[0] * p[1]
                    })
                    .sum::<Real>()
                    .abs();
            if area < spacing * spacing {
                return Err(SceneError::invalid(
                    format!("{f}.vertices"),
                    format!(
                        "enclose an area of {area:.3e} m², less than one particle cell (2r)² = {:.3e} m²",
                        spacing * spacing
                    ),
                ));
            }
            match (dim, extent) {
                (2, None) => Ok(()),
                (2, Some(_)) => Err(SceneError::invalid(
                    format!("{f}.extent"),
                    "is for 3D prisms only; leave it out in 2D",
                )),
                (_, None) => Err(SceneError::invalid(
                    format!("{f}.extent"),
                    "is required in 3D: the range [min, max] of the prism along the second axis",
                )),
                (_, Some(e)) => {
                    if e.iter().all(|x| x.is_finite()) && e[1] - e[0] >= spacing * (1.0 - 1e-9) {
                        Ok(())
                    } else {
                        Err(SceneError::invalid(
                            format!("{f}.extent"),
                            format!("must be finite with max − min ≥ 2r = {spacing} (got {e:?})"),
                        ))
                    }
                }
            }
        }
    }
}

/// `settle`: a positive time and viscosity, and nothing in the scene that moves or changes with time besides the
/// fluid (the phase restarts the clock, and it relaxes the fluid only).
fn settle_phase(s: &Scene, settle: &Settle) -> Result<(), SceneError> {
    positive("settle.time", settle.time)?;
    in_range("settle.time", settle.time, 0.0, 1e4, "at most 1e4 s")?;
    positive("settle.viscosity", settle.viscosity)?;
    in_range(
        "settle.viscosity",
        settle.viscosity,
        0.0,
        1e4,
        "at most 1e4 Pa·s",
    )?;
    let moving = if let Some(k) = s
        .boundaries
        .iter()
        .position(|b| matches!(b, Boundary::MovingBox(_)))
    {
        Some(format!("boundaries[{k}] is a moving_box"))
    } else if let Some(k) = s
        .porous_bodies
        .iter()
        .position(|b| b.kind != BodyKind::Fixed)
    {
        Some(format!("porous_bodies[{k}] is not fixed"))
    } else if !s.inflows.is_empty() {
        Some("the scene has inflows".to_string())
    } else if !s.drains.is_empty() {
        Some("the scene has drains".to_string())
    } else {
        None
    };
    match moving {
        Some(what) => Err(SceneError::invalid(
            "settle",
            format!(
                "is only allowed when nothing but the fluid moves or changes with time: {what} (settling relaxes \
                 the fluid alone and restarts the clock)"
            ),
        )),
        None => Ok(()),
    }
}

/// `lattice: hexagonal`: a 2D scene, and none of the parts still sampled on the square lattice (the solids and
/// pore water of porous bodies, the particles an inflow adds).
fn hexagonal_lattice(s: &Scene) -> Result<(), SceneError> {
    let unsupported = if s.dim != 2 {
        Some("is a 2D lattice; 3D scenes use `square` (the cubic lattice)".to_string())
    } else if !s.porous_bodies.is_empty() {
        Some("does not cover porous bodies yet (their solids and pore water are sampled on the square lattice); use `square`".to_string())
    } else if !s.inflows.is_empty() {
        Some(
            "does not cover inflows yet (they add particles on the square lattice); use `square`"
                .to_string(),
        )
    } else {
        None
    };
    match unsupported {
        Some(why) => Err(SceneError::invalid("lattice", format!("`hexagonal` {why}"))),
        None => Ok(()),
    }
}

pub(super) fn validate(s: &Scene) -> Result<(), SceneError> {
    if s.dim != 2 && s.dim != 3 {
        return Err(SceneError::invalid(
            "dim",
            format!("must be 2 or 3 (got {})", s.dim),
        ));
    }
    let dim = s.dim;
    positive("particle_radius", s.particle_radius)?;
    let spacing = 2.0 * s.particle_radius;
    positive("end_time", s.end_time)?;
    in_range("end_time", s.end_time, 0.0, 1e6, "at most 1e6 s")?;
    if let Some(g) = &s.gravity {
        vector("gravity", g, dim)?;
        let magnitude = g.iter().map(|c| c * c).sum::<Real>().sqrt();
        in_range(
            "gravity",
            magnitude,
            0.0,
            1e3,
            "a vector of magnitude at most 1e3 m/s² (about 100 g)",
        )?;
    }
    if let Some(settle) = &s.settle {
        settle_phase(s, settle)?;
    }
    if s.lattice == Lattice::Hexagonal {
        hexagonal_lattice(s)?;
    }
    match &s.time_step {
        TimeStep::Fixed(dt) => {
            positive("time_step.fixed", *dt)?;
            in_range("time_step.fixed", *dt, 0.0, 1.0, "in (0, 1] seconds")?;
        }
        TimeStep::Cfl {
            number,
            min_dt,
            max_dt,
        } => {
            positive("time_step.cfl.number", *number)?;
            in_range("time_step.cfl.number", *number, 0.0, 1.0, "in (0, 1]")?;
            positive("time_step.cfl.min_dt", *min_dt)?;
            positive("time_step.cfl.max_dt", *max_dt)?;
            in_range(
                "time_step.cfl.max_dt",
                *max_dt,
                *min_dt,
                1.0,
                &format!("in [min_dt = {min_dt}, 1] seconds"),
            )?;
        }
    }
    in_range(
        "fluid.rest_density",
        s.fluid.rest_density,
        1.0,
        1e5,
        "in [1, 1e5] kg/m³ (liquids lie between about 600 and 13 600)",
    )?;
    in_range(
        "fluid.viscosity",
        s.fluid.viscosity,
        0.0,
        1e6,
        "in [0, 1e6] Pa·s",
    )?;
    let p = &s.pressure_solver;
    in_range(
        "pressure_solver.tolerance",
        p.tolerance,
        1e-9,
        0.1,
        "in [1e-9, 0.1] (a relative density error)",
    )?;
    if p.min_iterations < 1 || p.min_iterations > p.max_iterations {
        return Err(SceneError::invalid(
            "pressure_solver.min_iterations",
            format!(
                "must be in [1, max_iterations = {}] (got {})",
                p.max_iterations, p.min_iterations
            ),
        ));
    }
    if p.max_iterations > 100_000 {
        return Err(SceneError::invalid(
            "pressure_solver.max_iterations",
            format!("must be at most 100000 (got {})", p.max_iterations),
        ));
    }
    in_range("pressure_solver.omega", p.omega, 1e-3, 1.0, "in [0.001, 1]")?;
    in_range(
        "pressure_solver.max_correction",
        p.max_correction,
        1e-4,
        1e3,
        "in [0.0001, 1000] (a fraction of the rest density; large values correct any compression at once)",
    )?;
    if let Some(t) = p.divergence_tolerance {
        in_range(
            "pressure_solver.divergence_tolerance",
            t,
            1e-12,
            0.1,
            "in [1e-12, 0.1] (a relative density change per step)",
        )?;
    }
    let v = &s.velocity_solver;
    in_range(
        "velocity_solver.tolerance",
        v.tolerance,
        1e-14,
        0.1,
        "in [1e-14, 0.1]",
    )?;
    if v.max_iterations < 1 || v.max_iterations > 100_000 {
        return Err(SceneError::invalid(
            "velocity_solver.max_iterations",
            format!("must be in [1, 100000] (got {})", v.max_iterations),
        ));
    }
    if let Some(speed) = s.stability.runaway_speed {
        positive("stability.runaway_speed", speed)?;
    }
    positive("output.frame_interval", s.output.frame_interval)?;
    if let Some(dt) = s.output.checkpoint_interval {
        positive("output.checkpoint_interval", dt)?;
    }
    if let Some(dt) = s.output.snapshot_interval {
        positive("output.snapshot_interval", dt)?;
    }

    // Boundaries.
    let mut particle_estimate = 0.0;
    for (k, b) in s.boundaries.iter().enumerate() {
        let (field, min, max) = match b {
            Boundary::Tank(t) => (format!("boundaries[{k}].tank"), &t.min, &t.max),
            Boundary::Box(b) => (format!("boundaries[{k}].box"), &b.min, &b.max),
            Boundary::MovingBox(m) => (format!("boundaries[{k}].moving_box"), &m.min, &m.max),
        };
        box_corners(&field, min, max, dim, spacing)?;
        if let Boundary::MovingBox(m) = b {
            path(&format!("{field}.path"), &m.path, dim)?;
        }
        let wall = 2.0 * super::BOUNDARY_LAYERS as Real * spacing;
        let cells: f64 = (0..dim)
            .map(|d| (max[d] - min[d] + wall) / spacing + 1.0)
            .product();
        let interior: f64 = (0..dim)
            .map(|d| ((max[d] - min[d]) / spacing - 1.0).max(0.0))
            .product();
        particle_estimate += cells - interior;
    }

    // Fluid.
    if s.fluid_blocks.is_empty() && s.porous_bodies.is_empty() && s.inflows.is_empty() {
        return Err(SceneError::invalid(
            "fluid_blocks",
            "the scene is empty: give at least one fluid block, porous body or inflow",
        ));
    }
    let tol = 1e-9 * spacing.max(1.0);
    for (k, b) in s.fluid_blocks.iter().enumerate() {
        let field = format!("fluid_blocks[{k}]");
        box_corners(&field, &b.min, &b.max, dim, spacing)?;
        if let Some(v) = &b.velocity {
            vector(&format!("{field}.velocity"), v, dim)?;
        }
        if let Some(a) = b.velocity_noise {
            in_range(
                &format!("{field}.velocity_noise"),
                a,
                0.0,
                1e3,
                "a speed in [0, 1000] m/s",
            )?;
        }
        particle_estimate += (0..dim)
            .map(|d| (b.max[d] - b.min[d]) / spacing)
            .product::<f64>();
        let tanks: Vec<_> = s
            .boundaries
            .iter()
            .filter_map(|b| {
                if let Boundary::Tank(t) = b {
                    Some(t)
                } else {
                    None
                }
            })
            .collect();
        if !tanks.is_empty()
            && !tanks
                .iter()
                .any(|t| inside(&b.min, &b.max, &t.min, &t.max, tol))
        {
            return Err(SceneError::invalid(
                field,
                format!(
                    "lies (partly) outside every tank: min {:?}, max {:?} must be inside a tank's inner box",
                    b.min, b.max
                ),
            ));
        }
        for (j, w) in s.boundaries.iter().enumerate() {
            if let Some(o) = w.obstacle_at(0.0) {
                if overlaps(&b.min, &b.max, &o.min, &o.max, tol) {
                    return Err(SceneError::invalid(
                        field,
                        format!(
                            "overlaps the solid obstacle boundaries[{j}].{} ({:?} .. {:?} at t = 0)",
                            obstacle_kind(w),
                            o.min,
                            o.max
                        ),
                    ));
                }
            }
        }
    }
    // Porous bodies.
    for (k, b) in s.porous_bodies.iter().enumerate() {
        let field = format!("porous_bodies[{k}]");
        if !(b.porosity.is_finite() && (0.0..1.0).contains(&b.porosity)) {
            return Err(SceneError::invalid(
                format!("{field}.porosity"),
                format!("must be in [0, 1) (got {})", b.porosity),
            ));
        }
        in_range(
            &format!("{field}.solid_density"),
            b.solid_density,
            1.0,
            1e5,
            "in [1, 1e5] kg/m³ (the skeleton material's own density; solids lie below about 23 000)",
        )?;
        in_range(
            &format!("{field}.drag"),
            b.drag,
            0.0,
            1e9,
            "in [0, 1e9] Pa·s",
        )?;
        in_range(
            &format!("{field}.adhesion"),
            b.adhesion,
            0.0,
            1e12,
            "in [0, 1e12]",
        )?;
        in_range(
            &format!("{field}.adhesion_falloff"),
            b.adhesion_falloff,
            0.0,
            1.0,
            "in [0, 1]",
        )?;
        if let Some(k) = b.permeability {
            in_range(
                &format!("{field}.permeability"),
                k,
                1e-20,
                1.0,
                "in [1e-20, 1] m² (clay about 1e-18, gravel about 1e-7)",
            )?;
            if b.drag != 0.0 {
                return Err(SceneError::invalid(
                    format!("{field}.permeability"),
                    "give either `drag` (μ_por) or `permeability`, not both",
                ));
            }
            if s.fluid.viscosity <= 0.0 {
                return Err(SceneError::invalid(
                    format!("{field}.permeability"),
                    "needs `fluid.viscosity` > 0 (Darcy's law divides by it)",
                ));
            }
        }
        if let Some(z) = b.capillary_rise {
            in_range(
                &format!("{field}.capillary_rise"),
                z,
                0.0,
                1e3,
                "in [0, 1000] m",
            )?;
            if b.adhesion != 0.0 {
                return Err(SceneError::invalid(
                    format!("{field}.capillary_rise"),
                    "give either `adhesion` (α₀) or `capillary_rise`, not both",
                ));
            }
        }
        let elastic = b.kind == BodyKind::Elastic;
        for (name, given) in [
            ("youngs_modulus", b.youngs_modulus.is_some()),
            ("poisson_ratio", b.poisson_ratio.is_some()),
            ("pinned", b.pinned.is_some()),
            ("bloating", b.bloating != 0.0),
            ("stiffness_change_lambda", b.stiffness_change_lambda != 0.0),
            ("stiffness_change_mu", b.stiffness_change_mu != 0.0),
            ("hourglass_control", b.hourglass_control.is_some()),
            ("compressible_pores", b.compressible_pores.is_some()),
            ("skeleton_viscosity", b.skeleton_viscosity != 0.0),
            ("wall_friction", b.wall_friction != 0.0),
        ] {
            if given && !elastic {
                return Err(SceneError::invalid(
                    format!("{field}.{name}"),
                    "applies to `kind: \"elastic\"` bodies only",
                ));
            }
        }
        if elastic {
            match b.youngs_modulus {
                Some(e) => in_range(
                    &format!("{field}.youngs_modulus"),
                    e,
                    1e-3,
                    1e13,
                    "in [1e-3, 1e13] Pa",
                )?,
                None => {
                    return Err(SceneError::invalid(
                        format!("{field}.youngs_modulus"),
                        "is required for `kind: \"elastic\"` (Pa, > 0)",
                    ))
                }
            }
            if let Some(nu) = b.poisson_ratio {
                if !(nu.is_finite() && (0.0..0.5).contains(&nu)) {
                    return Err(SceneError::invalid(
                        format!("{field}.poisson_ratio"),
                        format!("must be in [0, 0.5) (got {nu})"),
                    ));
                }
            }
            in_range(
                &format!("{field}.bloating"),
                b.bloating,
                -0.5,
                0.5,
                "in [-0.5, 0.5] (a linear swelling strain)",
            )?;
            for (name, z) in [
                ("stiffness_change_lambda", b.stiffness_change_lambda),
                ("stiffness_change_mu", b.stiffness_change_mu),
            ] {
                in_range(&format!("{field}.{name}"), z, -1e3, 1e3, "in [-1000, 1000]")?;
            }
            if let Some(p) = &b.pinned {
                box_corners(&format!("{field}.pinned"), &p.min, &p.max, dim, 0.0)?;
            }
            for (name, nu) in [
                ("skeleton_viscosity", b.skeleton_viscosity),
                ("wall_friction", b.wall_friction),
            ] {
                in_range(
                    &format!("{field}.{name}"),
                    nu,
                    0.0,
                    1e3,
                    "in [0, 1000] m²/s",
                )?;
            }
            if let Some(a) = b.hourglass_control {
                in_range(
                    &format!("{field}.hourglass_control"),
                    a,
                    0.0,
                    100.0,
                    "in [0, 100]",
                )?;
            }
        }
        shape(&format!("{field}.shape"), &b.shape, dim, spacing)?;
        let (lo, hi) = b.shape.bounds(dim);
        particle_estimate += (0..dim)
            .map(|d| (hi[d] - lo[d]) / spacing + 1.0)
            .product::<f64>()
            * if b.saturated { 1.0 + b.porosity } else { 1.0 };
        let tanks: Vec<_> = s
            .boundaries
            .iter()
            .filter_map(|b| match b {
                Boundary::Tank(t) => Some(t),
                _ => None,
            })
            .collect();
        if !tanks.is_empty() && !tanks.iter().any(|t| inside(&lo, &hi, &t.min, &t.max, tol)) {
            return Err(SceneError::invalid(
                format!("{field}.shape"),
                format!(
                    "lies (partly) outside every tank: its bounds {lo:?} .. {hi:?} must be inside a tank's inner box"
                ),
            ));
        }
        for (j, w) in s.boundaries.iter().enumerate() {
            if let Some(o) = w.obstacle_at(0.0) {
                if overlaps(&lo, &hi, &o.min, &o.max, tol) {
                    return Err(SceneError::invalid(
                        format!("{field}.shape"),
                        format!(
                            "overlaps the solid obstacle boundaries[{j}].{} ({:?} .. {:?} at t = 0)",
                            obstacle_kind(w),
                            o.min,
                            o.max
                        ),
                    ));
                }
            }
        }
    }
    // Open boundaries.
    for (k, b) in s.inflows.iter().enumerate() {
        let field = format!("inflows[{k}]");
        box_corners(&field, &b.min, &b.max, dim, spacing)?;
        in_range(
            &format!("{field}.level"),
            b.level,
            b.min[dim - 1] + spacing,
            b.max[dim - 1],
            &format!(
                "in [min + 2r, max] = [{}, {}] along the last axis",
                b.min[dim - 1] + spacing,
                b.max[dim - 1]
            ),
        )?;
    }
    for (k, b) in s.drains.iter().enumerate() {
        let field = format!("drains[{k}]");
        box_corners(&field, &b.min, &b.max, dim, spacing)?;
        for (j, i) in s.inflows.iter().enumerate() {
            if overlaps(&b.min, &b.max, &i.min, &i.max, tol) {
                return Err(SceneError::invalid(
                    field,
                    format!(
                        "overlaps inflows[{j}]: fluid would be added and removed in the same place"
                    ),
                ));
            }
        }
    }
    if particle_estimate > MAX_PARTICLES {
        return Err(SceneError::invalid(
            "particle_radius",
            format!(
                "{} would create about {particle_estimate:.3e} particles; at most {MAX_PARTICLES:.0e} are allowed",
                s.particle_radius
            ),
        ));
    }
    Ok(())
}
