//! The paper's own scenes, as its authors ship them with their implementation (the first author's public
//! SPlisHSPlasH fork, `data/Scenes/Porous_{Climb,Float,Seep}.json`), in porous-sph's scene format.
//!
//! The authors' geometry and parameters are mapped one to one (their y-up is our z-up): particle volume `(2r)³`;
//! their blocks (`denseMode 0`) put particle centres at `min + 2r (k + 1)`, `k < round((max − min)/2r) − 1`, and each
//! block here is the box `[first − r, last + r]` of those centres, so that porous-sph samples the same particles;
//! fixed Δt 1 ms; pressure tolerance 5e-4 (their `maxError` 0.05 %), 2 to 100 Jacobi iterations at ω 0.5; CG
//! tolerance 1e-4, at most 100 iterations; their kinematic fluid viscosity 0.02 m²/s is μ = 20 Pa·s; their `drag`
//! is μ_por, `adhesion`/`adhesionFalloff` α₀/β_cap; their solid `density0` is the bulk density, so
//! `solid_density = density0/(1 − φ)`; E 250 kPa, ν 0.33, incompressible pores; their solid "Standard viscosity"
//! (Float and Seep: 0.01 m²/s inside the body, 0.1 m²/s against the walls) is `skeleton_viscosity` and
//! `wall_friction` (`model::solid_friction`). Their container (volume maps, no wall particles) is a tank of the same
//! inner size, open at the top. `studies/paper_study.rs` checks them against the model's predictions and
//! `studies/perf_study.rs` times them.

use super::{
    BodyKind, Boundary, BoxShape, FluidBlock, FluidMaterial, PorousBody, PressureSolverSettings,
    Scene, Shape, TankShape, TimeStep, VelocitySolverSettings,
};
use crate::math::Real;

/// The scenes are three-dimensional.
pub const D: usize = 3;
/// Rest density of the water, kg/m³.
pub const RHO_F: Real = 1000.0;
/// Gravity, m/s².
pub const G: Real = 9.81;
/// Porosity of every body.
pub const POROSITY: Real = 0.6;

/// A block in the authors' coordinates (y up), before their `denseMode 0` sampling.
#[derive(Clone, Copy)]
pub struct AuthorsBox {
    /// Lower corner, their axes.
    pub min: [Real; 3],
    /// Upper corner, their axes.
    pub max: [Real; 3],
}

impl AuthorsBox {
    /// The box whose porous-sph sampling at radius `r` gives the authors' particles, in our axes (z up): per axis
    /// `n = round((max − min)/2r) − 1` centres from `min + 2r`, so `[min + r, min + 2r n + r]`.
    pub fn ours(&self, r: Real) -> BoxShape {
        let s = 2.0 * r;
        let axis = |d: usize| {
            let n = ((self.max[d] - self.min[d]) / s).round() - 1.0;
            (self.min[d] + s - r, self.min[d] + s * n + r)
        };
        // Their (x, y, z) with y up is our (x, z, y).
        let (x, y, z) = (axis(0), axis(2), axis(1));
        BoxShape {
            min: vec![x.0, y.0, z.0],
            max: vec![x.1, y.1, z.1],
        }
    }
}

/// The parts of one of the authors' scenes that differ between them.
pub struct PaperScene {
    /// The fluid blocks.
    pub fluid: Vec<AuthorsBox>,
    /// The elastic porous body.
    pub body: AuthorsBox,
    /// Inner size of the container in our axes: x and y half-widths, m.
    pub half_width: [Real; 2],
    /// Our tank's height, m.
    pub height: Real,
    /// Their solid `density0`: the body's bulk density, kg/m³.
    pub bulk_density: Real,
    /// Their `drag`: μ_por, Pa·s.
    pub drag: Real,
    /// Their `adhesion`: α₀, N/m.
    pub adhesion: Real,
    /// Their `adhesionFalloff`: β_cap.
    pub falloff: Real,
    /// Their solid "Standard viscosity" (inside the body, against the walls), m²/s.
    pub friction: Option<(Real, Real)>,
}

/// `Porous_Seep.json`: a 0.96 m block of water falls onto a dry elastic porous block (φ 0.6, μ_por 5 Pa·s) that
/// fills the container's footprint.
pub fn seep() -> PaperScene {
    PaperScene {
        fluid: vec![AuthorsBox {
            min: [-0.49, 1.06, -0.49],
            max: [0.49, 2.06, 0.49],
        }],
        body: AuthorsBox {
            min: [-0.49, 0.025, -0.49],
            max: [0.49, 1.025, 0.49],
        },
        half_width: [0.5, 0.5],
        height: 2.5,
        bulk_density: 2000.0,
        drag: 5.0,
        adhesion: 0.0,
        falloff: 0.0,
        friction: Some((0.01, 0.1)),
    }
}

/// `Porous_Float.json`: an elastic porous box (bulk density 300 kg/m³) dropped onto water.
pub fn float() -> PaperScene {
    PaperScene {
        fluid: vec![AuthorsBox {
            min: [-0.48, 0.06, -0.48],
            max: [0.48, 1.06, 0.48],
        }],
        body: AuthorsBox {
            min: [-0.3, 1.05, -0.3],
            max: [0.3, 1.55, 0.3],
        },
        half_width: [0.5, 0.5],
        height: 2.0,
        bulk_density: 300.0,
        drag: 0.0,
        adhesion: 0.0,
        falloff: 0.0,
        friction: Some((0.01, 0.1)),
    }
}

/// `Porous_Climb.json`: an elastic porous block (φ 0.6, α₀ 500 N/m, β_cap 0.5, μ_por 1 Pa·s) standing between two
/// pools.
pub fn climb() -> PaperScene {
    PaperScene {
        fluid: vec![
            AuthorsBox {
                min: [-1.48, 0.01, -0.48],
                max: [-0.6, 0.45, 0.48],
            },
            AuthorsBox {
                min: [0.6, 0.01, -0.48],
                max: [1.48, 0.45, 0.48],
            },
        ],
        body: AuthorsBox {
            min: [-0.47, 0.01, -0.47],
            max: [0.47, 1.0, 0.47],
        },
        half_width: [1.5, 0.5],
        height: 1.5,
        bulk_density: 1000.0,
        drag: 1.0,
        adhesion: 500.0,
        falloff: 0.5,
        friction: None,
    }
}

impl PaperScene {
    /// The scene at particle radius `r`, run until `end` seconds; `friction: false` leaves the solid friction out.
    pub fn scene(&self, r: Real, end: Real, friction: bool) -> Scene {
        let (skeleton_viscosity, wall_friction) =
            self.friction.filter(|_| friction).unwrap_or((0.0, 0.0));
        let [wx, wy] = self.half_width;
        Scene {
            gravity: Some(vec![0.0, 0.0, -G]),
            time_step: TimeStep::Fixed(1e-3),
            fluid: FluidMaterial {
                rest_density: RHO_F,
                viscosity: 20.0,
            },
            pressure_solver: PressureSolverSettings {
                tolerance: 5e-4,
                min_iterations: 2,
                max_iterations: 100,
                omega: 0.5,
                ..Default::default()
            },
            velocity_solver: VelocitySolverSettings {
                tolerance: 1e-4,
                max_iterations: 100,
            },
            fluid_blocks: self
                .fluid
                .iter()
                .map(|b| {
                    let s = b.ours(r);
                    FluidBlock {
                        min: s.min,
                        max: s.max,
                        ..Default::default()
                    }
                })
                .collect(),
            boundaries: vec![Boundary::Tank(TankShape {
                min: vec![-wx, -wy, 0.0],
                max: vec![wx, wy, self.height],
                open_top: true,
            })],
            porous_bodies: vec![PorousBody {
                kind: BodyKind::Elastic,
                drag: self.drag,
                adhesion: self.adhesion,
                adhesion_falloff: self.falloff,
                youngs_modulus: Some(2.5e5),
                poisson_ratio: Some(0.33),
                compressible_pores: Some(false),
                skeleton_viscosity,
                wall_friction,
                ..PorousBody::new(
                    Shape::Box(self.body.ours(r)),
                    POROSITY,
                    self.bulk_density / (1.0 - POROSITY),
                )
            }],
            ..Scene::new(D, r, end)
        }
    }

    /// The same scene with the body's block full of water instead (no porous body): about as many particles, all
    /// fluid, to set the porous step's cost against the fluid-only step's.
    pub fn water_only(&self, r: Real, end: Real) -> Scene {
        let mut scene = self.scene(r, end, false);
        scene.porous_bodies.clear();
        let s = self.body.ours(r);
        scene.fluid_blocks.push(FluidBlock {
            min: s.min,
            max: s.max,
            ..Default::default()
        });
        scene
    }
}
