//! Geometry that cannot be what the user meant.
//!
//! - **Errors**: fluid blocks that overlap (their particles would sit on top of each other, doubling the density
//!   there: the pressure solve throws them apart at the first step) and porous bodies whose particles coincide
//!   (doubled skeleton mass and volume where the bodies overlap).
//! - **Warnings**: fluid, or a rigid or elastic body, with nothing under it along gravity (no tank floor, no
//!   obstacle below its footprint's centre): it falls out of the scene. A fixed porous body is not a floor: water
//!   seeps through it. Drains and inflows may make such a scene deliberate, so it is only a warning.

use super::{BodyKind, Boundary, Scene, SceneError};
use crate::math::{Real, Vector};
use crate::neighbors::Grid;

/// The first pair of fluid blocks whose boxes overlap by more than half a spacing along every axis.
pub fn overlapping_fluid_blocks(scene: &Scene) -> Result<(), SceneError> {
    let half = scene.particle_radius;
    let blocks = &scene.fluid_blocks;
    for a in 0..blocks.len() {
        for b in a + 1..blocks.len() {
            let (p, q) = (&blocks[a], &blocks[b]);
            let overlap =
                (0..scene.dim).all(|d| p.max[d].min(q.max[d]) - p.min[d].max(q.min[d]) > half);
            if overlap {
                return Err(SceneError::invalid(
                    format!("fluid_blocks[{b}]"),
                    format!(
                        "overlaps fluid_blocks[{a}]: the particles of both would fill the common region at twice \
                         the rest density; make the blocks meet at a face instead"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Porous bodies sampled on top of each other: particles of two different bodies closer than half a spacing.
pub fn overlapping_bodies<const D: usize>(
    position: &[Vector<D>],
    body: &[u32],
    particle_radius: Real,
) -> Result<(), SceneError> {
    let close = particle_radius;
    let grid = Grid::build(position, 2.0 * particle_radius);
    let mut found: Option<(u32, u32, usize)> = None;
    for (k, x) in position.iter().enumerate() {
        grid.for_each_candidate(x, |l, y| {
            let (a, b) = (body[k], body[l as usize]);
            if a < b && (x - y).norm() < close {
                let entry = found.get_or_insert((a, b, 0));
                if (entry.0, entry.1) == (a, b) {
                    entry.2 += 1;
                }
            }
        });
    }
    match found {
        Some((a, b, n)) => Err(SceneError::invalid(
            format!("porous_bodies[{b}]"),
            format!(
                "overlaps porous_bodies[{a}]: {n} of its particles coincide with theirs (closer than r), so the \
                 skeleton's mass and volume would be doubled there; make the bodies meet at a face instead"
            ),
        )),
        None => Ok(()),
    }
}

/// Fluid blocks and loose (rigid, elastic) porous bodies with no tank floor or obstacle under the centre of their
/// footprint along gravity, one sentence each. Only checked when gravity points down the last axis.
pub fn unsupported(scene: &Scene) -> Vec<String> {
    let dim = scene.dim;
    let g = scene.gravity_components();
    let down = (0..dim - 1).all(|d| g[d] == 0.0) && g[dim - 1] < 0.0;
    if !down {
        return Vec::new();
    }
    let last = dim - 1;
    // Whether a floor lies under the point `c` (horizontal coordinates) at or below height `bottom`.
    let floor_under = |c: &[Real], bottom: Real| {
        scene.boundaries.iter().any(|b| {
            let (min, max, floor) = match b {
                Boundary::Tank(t) => (&t.min, &t.max, t.min[last]),
                Boundary::Box(o) => (&o.min, &o.max, o.max[last]),
                Boundary::MovingBox(m) => (&m.min, &m.max, m.max[last]),
            };
            (0..last).all(|d| min[d] <= c[d] && c[d] <= max[d]) && floor <= bottom + 1e-9
        })
    };
    let centre =
        |lo: &[Real], hi: &[Real]| (0..last).map(|d| 0.5 * (lo[d] + hi[d])).collect::<Vec<_>>();
    let mut out = Vec::new();
    for (k, b) in scene.fluid_blocks.iter().enumerate() {
        if !floor_under(&centre(&b.min, &b.max), b.min[last]) {
            out.push(format!(
                "fluid_blocks[{k}]: nothing is under it (no tank floor or obstacle below the centre of its \
                 footprint): the water falls out of the scene"
            ));
        }
    }
    for (k, b) in scene.porous_bodies.iter().enumerate() {
        if b.kind == BodyKind::Fixed {
            continue;
        }
        let (lo, hi) = b.shape.bounds(dim);
        if !floor_under(&centre(&lo, &hi), lo[last]) {
            out.push(format!(
                "porous_bodies[{k}]: nothing is under it (no tank floor or obstacle below the centre of its \
                 footprint): the body falls out of the scene"
            ));
        }
    }
    out
}
