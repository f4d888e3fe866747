//! The memory a scene will need, estimated from its geometry before a single particle is allocated, so that a
//! scene too large for the machine is refused with a message instead of dying in the allocator.
//!
//! Particle counts per phase come from the shapes' volumes on the sampling lattice (spacing `2r`): fluid blocks,
//! porous bodies (their pore water too when saturated) and the wall layers of tanks and obstacles. Fluid that
//! inflows add later is not counted. The bytes per particle of each phase are measured (`docs/memory.md`): the
//! peak resident memory of `porous run` over the first 0.2 s of scenes of several sizes (the peak grows over the
//! first steps and then levels), which holds the particle fields, the neighbour lists with their kernel caches,
//! the solver workspaces and the output buffers. Elastic particles also carry their rest neighbourhoods (corrected
//! gradients, hourglass weights) and the coupled solve's rows.

use super::{BodyKind, Boundary, Scene, Shape, BOUNDARY_LAYERS};
use crate::math::Real;

/// Resident memory of the program before the scene (code, thread stacks, the recording's and tables' set-up).
pub const BASE_BYTES: Real = 30.0e6;

/// Measured bytes per particle, `[2D, 3D]`, of the fluid, porous solid (rigid or fixed), elastic solid and wall
/// samples (`docs/memory.md`).
const FLUID_BYTES: [Real; 2] = [1300.0, 2600.0];
const SOLID_BYTES: [Real; 2] = [650.0, 1200.0];
const ELASTIC_BYTES: [Real; 2] = [3000.0, 7000.0];
const BOUNDARY_BYTES: [Real; 2] = [150.0, 300.0];

/// Estimated particle counts and memory of a scene.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Footprint {
    /// Fluid particles at the start (blocks and the pore water of saturated bodies).
    pub fluid: Real,
    /// Porous solid particles of fixed and rigid bodies.
    pub solid: Real,
    /// Solid particles of elastic bodies.
    pub elastic: Real,
    /// Wall samples.
    pub boundary: Real,
}

impl Footprint {
    /// The counts of `scene` (validated: shapes well formed).
    pub fn of(scene: &Scene) -> Self {
        let dim = scene.dim;
        let spacing = 2.0 * scene.particle_radius;
        let cell = spacing.powi(dim as i32);
        let mut out = Self::default();
        for b in &scene.fluid_blocks {
            out.fluid += (0..dim)
                .map(|d| (b.max[d] - b.min[d]).max(0.0))
                .product::<Real>()
                / cell;
        }
        for b in &scene.porous_bodies {
            let n = shape_volume(&b.shape, dim) / cell;
            if b.kind == BodyKind::Elastic {
                out.elastic += n;
            } else {
                out.solid += n;
            }
            if b.saturated {
                out.fluid += b.porosity * n;
            }
        }
        let wall = 2.0 * BOUNDARY_LAYERS as Real * spacing;
        for b in &scene.boundaries {
            let (min, max) = match b {
                Boundary::Tank(t) => (&t.min, &t.max),
                Boundary::Box(o) => (&o.min, &o.max),
                Boundary::MovingBox(m) => (&m.min, &m.max),
            };
            let outer: Real = (0..dim)
                .map(|d| (max[d] - min[d] + wall) / spacing)
                .product();
            let inner: Real = (0..dim)
                .map(|d| ((max[d] - min[d] - wall) / spacing).max(0.0))
                .product();
            out.boundary += match b {
                // A tank's walls lie outside its inner box; an obstacle's inside its own.
                Boundary::Tank(t) => {
                    let open: Real = if t.open_top {
                        BOUNDARY_LAYERS as Real
                            * (0..dim - 1)
                                .map(|d| (max[d] - min[d] + wall) / spacing)
                                .product::<Real>()
                    } else {
                        0.0
                    };
                    outer
                        - (0..dim)
                            .map(|d| (max[d] - min[d]) / spacing)
                            .product::<Real>()
                        - open
                }
                _ => {
                    (0..dim)
                        .map(|d| (max[d] - min[d]) / spacing)
                        .product::<Real>()
                        - inner
                }
            };
        }
        out
    }

    /// All particles.
    pub fn particles(&self) -> Real {
        self.fluid + self.solid + self.elastic + self.boundary
    }

    /// The estimated peak resident memory of a run, bytes.
    pub fn bytes(&self, dim: usize) -> Real {
        let d = usize::from(dim == 3);
        BASE_BYTES
            + self.fluid * FLUID_BYTES[d]
            + self.solid * SOLID_BYTES[d]
            + self.elastic * ELASTIC_BYTES[d]
            + self.boundary * BOUNDARY_BYTES[d]
    }
}

/// The volume (area in 2D) of a shape.
fn shape_volume(shape: &Shape, dim: usize) -> Real {
    match shape {
        Shape::Box(b) => (0..dim).map(|d| (b.max[d] - b.min[d]).max(0.0)).product(),
        Shape::Sphere { radius, .. } => {
            if dim == 2 {
                std::f64::consts::PI * radius * radius
            } else {
                4.0 / 3.0 * std::f64::consts::PI * radius.powi(3)
            }
        }
        Shape::Polygon { vertices, extent } => {
            let n = vertices.len();
            let twice_area: Real = (0..n)
                .map(|i| {
                    let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum();
            let area = 0.5 * twice_area.abs();
            match (dim, extent) {
                (3, Some([lo, hi])) => area * (hi - lo).max(0.0),
                _ => area,
            }
        }
    }
}

/// The memory this machine can give a new process: `MemAvailable` of `/proc/meminfo` (Linux), bytes.
pub fn available_memory() -> Option<Real> {
    proc_kib("/proc/meminfo", "MemAvailable:")
}

/// The peak resident memory of this process so far: `VmHWM` of `/proc/self/status` (Linux), bytes.
pub fn peak_resident_memory() -> Option<Real> {
    proc_kib("/proc/self/status", "VmHWM:")
}

/// The value in kB of the line starting with `key` in the `/proc` file `path`, in bytes.
fn proc_kib(path: &str, key: &str) -> Option<Real> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: Real = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// Parses a memory size such as `512M`, `24G`, `1.5GiB` or a plain number of bytes.
pub fn parse_memory(text: &str) -> Result<Real, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: Real = number
        .parse()
        .map_err(|_| format!("`{text}` is not a memory size (e.g. 512M, 8G, 1.5GiB)"))?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0_f64.powi(2),
        "g" | "gb" | "gib" => 1024.0_f64.powi(3),
        "t" | "tb" | "tib" => 1024.0_f64.powi(4),
        _ => {
            return Err(format!(
                "`{text}`: unknown unit `{unit}` (use K, M, G or T)"
            ))
        }
    };
    let bytes = value * scale;
    if bytes.is_finite() && bytes > 0.0 {
        Ok(bytes)
    } else {
        Err(format!("`{text}` must be a positive memory size"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_sizes_parse_with_units() {
        assert_eq!(parse_memory("1024").unwrap(), 1024.0);
        assert_eq!(parse_memory("2K").unwrap(), 2048.0);
        assert_eq!(parse_memory("1.5GiB").unwrap(), 1.5 * 1024.0_f64.powi(3));
        assert!(parse_memory("-1G").is_err());
        assert!(parse_memory("lots").is_err());
        assert!(parse_memory("3 parsecs").is_err());
    }

    #[test]
    fn counts_follow_the_shapes_volumes() {
        let scene = Scene::from_json(
            r#"{"dim":2,"particle_radius":0.01,"end_time":0.1,
            "fluid_blocks":[{"min":[0,0],"max":[0.2,0.1]}],
            "porous_bodies":[{"shape":{"sphere":{"center":[0.3,0.1],"radius":0.05}},"porosity":0.5,
                              "solid_density":900,"saturated":true}],
            "boundaries":[{"tank":{"min":[0,0],"max":[0.4,0.4],"open_top":true}}]}"#,
        )
        .unwrap();
        let f = Footprint::of(&scene);
        let disc = std::f64::consts::PI * 0.05 * 0.05 / 4e-4;
        assert!((f.solid - disc).abs() < 1e-9, "{f:?}");
        assert!((f.fluid - (50.0 + 0.5 * disc)).abs() < 1e-9, "{f:?}");
        // Two layers of 0.02 m around the 0.4 × 0.4 box, (0.48² − 0.4²) / 0.02², less the open top's 2 × 24.
        assert!(
            (f.boundary - ((0.48 * 0.48 - 0.16) / 4e-4 - 48.0)).abs() < 1e-6,
            "{f:?}"
        );
    }
}
