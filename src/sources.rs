//! Open boundaries: constant-head inflows and drains (scene fields `inflows` and `drains`).
//!
//! Steady flows through porous bodies (the seepage through a dam of `dam_study`) need a reservoir whose level does
//! not fall while the body fills and drains, and an outlet that takes the water away so that no tail water builds
//! up. Both act between steps, after the positions are integrated, and change the number of fluid particles; every
//! particle added or removed is counted (`StepStats::inflow_volume`, `drained_volume`), so the fluid mass balance
//! `initial + added − drained = current` holds exactly and is tested.
//!
//! **Inflow.** The region `[min, max]` is divided into vertical columns one particle spacing `2r` wide, with
//! lattice points at `min + r + 2r k` (the lattice the fluid blocks are sampled on). After every step each column
//! gets one new particle at its lowest lattice point at or below `level` that is at least [`CLEARANCE`] `· 2r` away
//! from every fluid particle, if there is one. In a full region that is the first point above the free surface, so
//! the surface (one radius above the top centres) is held within about `r` of `level`; points are never placed
//! closer to existing particles than a slightly compressed lattice would be, so no pressure spike is created. A new
//! particle gets rest density, zero pressure (it joins at the free surface), the fluid's particle mass and the
//! mean velocity of the fluid within two spacings (at rest if there is none). At most one particle per column is
//! added per step, so the region refills at up to `2r/Δt`, far faster than the seepage it feeds.
//!
//! **Drain.** A fluid particle whose position lies in a drain box is removed from the scene.

use crate::math::{Real, Vector};
use crate::particles::FluidParticles;
use crate::scene::Scene;

/// A new particle keeps at least this many spacings `2r` from every fluid particle.
pub const CLEARANCE: Real = 0.9;

/// Indices of the buckets at `index ± 1` along each horizontal axis (the grid has `padded` buckets per axis).
fn neighbour_buckets<'a, const D: usize>(
    index: &[usize; D],
    padded: &'a [usize],
) -> impl Iterator<Item = usize> + 'a {
    let index = *index;
    (0..3usize.pow(D as u32 - 1)).filter_map(move |code| {
        let mut flat = 0;
        let mut code = code;
        for d in (0..D - 1).rev() {
            let k = (index[d] + code % 3).checked_sub(1)?;
            code /= 3;
            if k >= padded[d] {
                return None;
            }
            flat = flat * padded[d] + k;
        }
        Some(flat)
    })
}

/// One inflow region prepared for the step loop.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct InflowColumns<const D: usize> {
    min: Vector<D>,
    level: Real,
    /// Columns per horizontal axis (the last entry is unused).
    #[serde(with = "crate::serde_arrays::one")]
    counts: [usize; D],
}

/// The scene's inflows and drains, with the volumes they moved so far.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Sources<const D: usize> {
    inflows: Vec<InflowColumns<D>>,
    drains: Vec<(Vector<D>, Vector<D>)>,
    spacing: Real,
    /// Mass and rest density of a new fluid particle.
    mass: Real,
    rest_density: Real,
    /// Fluid volume (at rest density) added by inflows so far.
    pub added_volume: Real,
    /// Fluid volume (at rest density) removed by drains so far.
    pub drained_volume: Real,
}

fn corner<const D: usize>(v: &[Real]) -> Vector<D> {
    Vector::<D>::from_iterator(v.iter().copied())
}

impl<const D: usize> Sources<D> {
    /// The open boundaries of a validated scene whose fluid particles have mass `mass`.
    pub fn new(scene: &Scene, mass: Real) -> Self {
        let spacing = 2.0 * scene.particle_radius;
        let inflows = scene
            .inflows
            .iter()
            .map(|i| {
                let (min, max) = (corner::<D>(&i.min), corner::<D>(&i.max));
                let mut counts = [1usize; D];
                for (d, n) in counts.iter_mut().enumerate().take(D - 1) {
                    *n = (((max[d] - min[d]) / spacing) * (1.0 + 1e-9))
                        .floor()
                        .max(1.0) as usize;
                }
                InflowColumns {
                    min,
                    level: i.level,
                    counts,
                }
            })
            .collect();
        let drains = scene
            .drains
            .iter()
            .map(|b| (corner::<D>(&b.min), corner::<D>(&b.max)))
            .collect();
        Self {
            inflows,
            drains,
            spacing,
            mass,
            rest_density: scene.fluid.rest_density,
            added_volume: 0.0,
            drained_volume: 0.0,
        }
    }

    /// True if the scene has neither inflows nor drains.
    pub fn is_empty(&self) -> bool {
        self.inflows.is_empty() && self.drains.is_empty()
    }

    /// Removes the fluid particles inside drains; returns how many were removed.
    pub fn drain(&mut self, fluid: &mut FluidParticles<D>) -> usize {
        if self.drains.is_empty() {
            return 0;
        }
        let inside = |x: &Vector<D>| {
            self.drains
                .iter()
                .any(|(lo, hi)| (0..D).all(|d| x[d] >= lo[d] && x[d] <= hi[d]))
        };
        let keep: Vec<bool> = fluid.position.iter().map(|x| !inside(x)).collect();
        let removed = keep.iter().filter(|k| !**k).count();
        if removed > 0 {
            let volume: Real = (0..fluid.len())
                .filter(|&i| !keep[i])
                .map(|i| fluid.mass[i] / self.rest_density)
                .sum();
            self.drained_volume += volume;
            fluid.retain(&keep);
        }
        removed
    }

    /// Tops up every inflow region (module docs); new particles get ids from `next_id` on. Returns how many were
    /// added.
    pub fn refill(&mut self, fluid: &mut FluidParticles<D>, next_id: &mut u32) -> usize {
        let (mass, rest_density) = (self.mass, self.rest_density);
        let s = self.spacing;
        let r = 0.5 * s;
        let clearance2 = (CLEARANCE * s).powi(2);
        let mut added = 0;
        for inflow in &mut self.inflows {
            // Fluid particles near the region, bucketed by column (with a margin of one column on every side).
            let padded: Vec<usize> = (0..D - 1).map(|d| inflow.counts[d] + 2).collect();
            let n_padded: usize = padded.iter().product();
            let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); n_padded];
            let bucket_of = |x: &Vector<D>| -> Option<usize> {
                let mut index = 0;
                for d in (0..D - 1).rev() {
                    let c = ((x[d] - inflow.min[d]) / s).floor() + 1.0;
                    if !(c >= 0.0 && (c as usize) < padded[d]) {
                        return None;
                    }
                    index = index * padded[d] + c as usize;
                }
                let y = x[D - 1];
                (y >= inflow.min[D - 1] - s && y <= inflow.level + 2.0 * s).then_some(index)
            };
            for (i, x) in fluid.position.iter().enumerate() {
                if let Some(b) = bucket_of(x) {
                    buckets[b].push(i);
                }
            }
            let columns: usize = inflow.counts[..D - 1].iter().product();
            for c in 0..columns {
                // Column centre and its padded multi-index.
                let mut x = Vector::<D>::zeros();
                let mut index = [0usize; D];
                let mut rest = c;
                for d in 0..D - 1 {
                    let k = rest % inflow.counts[d];
                    rest /= inflow.counts[d];
                    x[d] = inflow.min[d] + r + s * k as Real;
                    index[d] = k + 1;
                }
                let near: Vec<usize> = neighbour_buckets::<D>(&index, &padded)
                    .flat_map(|b| buckets[b].iter().copied())
                    .collect();
                // The lowest free lattice point of the column at or below the level.
                let mut y = inflow.min[D - 1] + r;
                let found = loop {
                    if y > inflow.level + 1e-9 * s {
                        break None;
                    }
                    x[D - 1] = y;
                    if near
                        .iter()
                        .all(|&i| (fluid.position[i] - x).norm_squared() >= clearance2)
                    {
                        break Some(x);
                    }
                    y += s;
                };
                let Some(x) = found else {
                    continue;
                };
                // Move with the water around it (mean velocity within 2 spacings), at rest if there is none.
                let (sum, n) = near
                    .iter()
                    .filter(|&&i| (fluid.position[i] - x).norm_squared() <= 4.0 * s * s)
                    .fold((Vector::<D>::zeros(), 0usize), |(v, n), &i| {
                        (v + fluid.velocity[i], n + 1)
                    });
                let v = if n > 0 { sum / n as Real } else { sum };
                fluid.push(*next_id, x, v, mass, rest_density, 0.0);
                *next_id += 1;
                self.added_volume += mass / rest_density;
                added += 1;
            }
        }
        added
    }
}
