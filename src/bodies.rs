//! Rigid porous bodies: the motion of a body as a whole under gravity, the fluid's forces and contact with the
//! container.
//!
//! One code path for 2D and 3D: rotations are `D × D` orthogonal matrices `R` (body → world) and angular velocity
//! and momentum are skew-symmetric matrices `Ω`, `L` (in 3D `Ω v = ω × v`; in 2D the one entry `Ω₁₀ = ω`). For
//! particle offsets `r_k = x_k − c` the angular momentum is `L = Σ m_k (r_k v_kᵀ − v_k r_kᵀ) = −(S Ω + Ω S)` with the
//! second moment `S = Σ m_k r_k r_kᵀ = R S₀ Rᵀ`; in the eigenbasis of `S` this gives `Ω'_ij = −L'_ij / (s_i + s_j)`,
//! which is the inverse inertia in both dimensions. A step (symplectic Euler, like the fluid):
//! ```text
//! V ← V + Δt F / M,   L ← L + Δt T,   T = Σ_k (r_k f_kᵀ − f_k r_kᵀ),   Ω = Ω(L, R)
//! R ← cay(Ω Δt) R,    c ← c + Δt V,   x_k = c + R r_k⁰,   v_k = V + Ω (x_k − c)
//! ```
//! with the Cayley map `cay(A) = (I − A/2)⁻¹ (I + A/2)`, which is exactly orthogonal for skew `A`, so the body
//! never shears or grows. Angular momentum is conserved exactly when no torque acts.
//!
//! **Contact** with tanks and obstacles is resolved on the linear motion: after the step every particle must keep
//! its radius `r` from each wall face; the body is moved out by the largest penetration along each face normal and
//! its velocity into that face is removed (inelastic, frictionless). Contact exerts no torque (a simplification:
//! a tipping box on the floor does not roll over by contact); the fluid's forces and gravity do act on rotation.
//!
//! **Contact between rigid bodies** ([`resolve_body_contacts`]) is resolved the same way: after every body has
//! stepped, two bodies whose particles come closer than a spacing `2r` (the distance of neighbouring particles in
//! one body) are moved apart along the contact normal `N` (the penetration-weighted mean of the directions of the
//! pairs that overlap) by the deepest penetration, shared in inverse proportion to their masses so that their
//! common centre of mass stays put, and the approaching part of their relative velocity along `N` is removed by
//! equal and opposite impulses (inelastic, frictionless: linear momentum is conserved). A few sweeps over the pairs
//! and the walls settle stacks of several bodies. Without it a sinker passes through a floater, their particles
//! overlap, and the solid volume fraction around the fluid in between exceeds one.

use crate::kernel::CubicSpline;
use crate::math::{Matrix, Real, Vector};
use crate::model::elasticity::{ElasticSolid, ElasticTerm, Lame, SaturationResponse};
use crate::model::skeleton_pressure::{SkeletonPressure, SkeletonStats, SkeletonView};
use crate::neighbors::{Grid, NeighborList};
use crate::particles::SolidParticles;
use crate::scene::PressureSolverSettings;
use crate::scene::{Boundary, BoxShape, TankShape};

/// A rigid body made of solid particles `first..first + offsets.len()`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RigidBody<const D: usize> {
    /// Index of its first solid particle.
    pub first: usize,
    /// Total mass `Σ m_k`.
    pub mass: Real,
    /// Centre of mass.
    pub center: Vector<D>,
    /// Centre of mass at the start.
    initial_center: Vector<D>,
    /// Velocity of the centre of mass.
    pub velocity: Vector<D>,
    /// Rotation from the body frame to the world.
    pub rotation: Matrix<D>,
    /// Angular momentum about the centre of mass (skew-symmetric).
    pub angular_momentum: Matrix<D>,
    /// Particle offsets from the centre of mass in the body frame.
    offsets: Vec<Vector<D>>,
    /// Particle masses.
    masses: Vec<Real>,
    /// `S₀ = Σ m r⁰ r⁰ᵀ` in the body frame.
    second_moment: Matrix<D>,
}

impl<const D: usize> RigidBody<D> {
    /// A body at rest made of the particles at `positions` (indices from `first`) with masses `masses`.
    pub fn new(first: usize, positions: &[Vector<D>], masses: &[Real]) -> Self {
        let mass: Real = masses.iter().sum();
        let center = positions
            .iter()
            .zip(masses)
            .map(|(x, m)| x * *m)
            .sum::<Vector<D>>()
            / mass;
        let offsets: Vec<Vector<D>> = positions.iter().map(|x| x - center).collect();
        let second_moment = offsets
            .iter()
            .zip(masses)
            .map(|(r, m)| r * r.transpose() * *m)
            .sum();
        Self {
            first,
            mass,
            center,
            initial_center: center,
            velocity: Vector::<D>::zeros(),
            rotation: Matrix::<D>::identity(),
            angular_momentum: Matrix::<D>::zeros(),
            offsets,
            masses: masses.to_vec(),
            second_moment,
        }
    }

    /// The point of the body's initial placement that is now at `x` (for shape tests on a moved body).
    pub fn to_initial_frame(&self, x: &Vector<D>) -> Vector<D> {
        self.initial_center + self.rotation.transpose() * (x - self.center)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// True if the body has no particle.
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// Angular velocity (skew-symmetric) from the angular momentum and the current orientation.
    pub fn angular_velocity(&self) -> Matrix<D> {
        let s = self.rotation * self.second_moment * self.rotation.transpose();
        inverse_inertia(&s, &self.angular_momentum)
    }

    /// Kinetic energy `½ M V² + ½ Σ m |Ω r|²`.
    pub fn kinetic_energy(&self) -> Real {
        let w = self.angular_velocity();
        let rot: Real = self
            .offsets
            .iter()
            .zip(&self.masses)
            .map(|(r0, m)| 0.5 * m * (w * (self.rotation * r0)).norm_squared())
            .sum();
        0.5 * self.mass * self.velocity.norm_squared() + rot
    }

    /// Advances the body by `dt` under the total force `force` and the per-particle forces `particle_forces`
    /// (for the torque; their sum must be included in `force`), then resolves contact with `walls` for
    /// particles of radius `radius`.
    ///
    /// `damping[k] ≥ 0` is how strongly the fluid's velocity-dependent forces (drag, implicit adhesion) resist a
    /// change of particle `k`'s velocity, `f_k(v') ≈ f_k(v) − a_k (v' − v)`. The update is implicit in it: the
    /// linear velocity solves `(M + Δt Σ a_k) ΔV = Δt F` and the angular one `S̃ ΔΩ + ΔΩ S̃ = −Δt T` with
    /// `S̃ = S + Δt Σ a_k r_k r_kᵀ`, so that a light body in a strongly dragging fluid does not overshoot (the
    /// fluid's forces are evaluated with the body's velocity at the start of the step). The cross term between
    /// translation and rotation, `Σ a_k r_k`, is left out (zero for a body with uniform damping about its centre).
    #[allow(clippy::too_many_arguments)] // the step's inputs are distinct physical quantities
    pub fn step(
        &mut self,
        force: Vector<D>,
        positions: &[Vector<D>],
        particle_forces: &[Vector<D>],
        damping: &[Real],
        walls: &[ContactWall<D>],
        radius: Real,
        dt: Real,
    ) {
        let mut torque = Matrix::<D>::zeros();
        let mut s_damp = Matrix::<D>::zeros();
        let mut total_damping = 0.0;
        for ((x, f), a) in positions.iter().zip(particle_forces).zip(damping) {
            let r = x - self.center;
            torque += r * f.transpose() - f * r.transpose();
            s_damp += r * r.transpose() * *a;
            total_damping += a;
        }
        self.velocity += force * (dt / (self.mass + dt * total_damping));
        let s = self.rotation * self.second_moment * self.rotation.transpose();
        let w = inverse_inertia(&s, &self.angular_momentum)
            + inverse_inertia(&(s + s_damp * dt), &(torque * dt));
        self.angular_momentum = -(s * w + w * s);
        let half = w * (0.5 * dt);
        let id = Matrix::<D>::identity();
        if let Some(inv) = (id - half).try_inverse() {
            self.rotation = inv * (id + half) * self.rotation;
        }
        self.center += self.velocity * dt;
        self.resolve_contact(walls, radius);
    }

    /// The particles' current positions.
    fn positions(&self) -> impl Iterator<Item = Vector<D>> + '_ {
        self.offsets
            .iter()
            .map(|r0| self.center + self.rotation * r0)
    }

    /// The largest distance of a particle from the centre of mass.
    fn extent(&self) -> Real {
        self.offsets.iter().map(|r| r.norm()).fold(0.0, Real::max)
    }

    /// Moves the body out of the walls and removes its velocity into them (see the module docs).
    fn resolve_contact(&mut self, walls: &[ContactWall<D>], radius: Real) {
        let mut push = Push::default();
        for x in self.positions() {
            wall_push(&x, walls, radius, &mut push);
        }
        apply_push(&push, &mut self.center, &mut self.velocity);
    }

    /// Writes the particles' positions and velocities.
    pub fn place(&self, positions: &mut [Vector<D>], velocities: &mut [Vector<D>]) {
        let w = self.angular_velocity();
        for ((x, v), r0) in positions.iter_mut().zip(velocities).zip(&self.offsets) {
            let r = self.rotation * r0;
            *x = self.center + r;
            *v = self.velocity + w * r;
        }
    }
}

/// Sweeps over the pairs of bodies and the walls in [`resolve_body_contacts`].
const CONTACT_SWEEPS: usize = 4;

/// Separates rigid bodies whose particles overlap (closer than `2 radius`) and removes their approaching relative
/// velocity, then keeps every body off the walls again (see the module docs); a few sweeps. Returns the number of
/// pairs of bodies that were in contact in the first sweep.
pub fn resolve_body_contacts<const D: usize>(
    bodies: &mut [&mut RigidBody<D>],
    walls: &[ContactWall<D>],
    radius: Real,
) -> usize {
    let spacing = 2.0 * radius;
    let mut touching = 0;
    for sweep in 0..CONTACT_SWEEPS {
        let mut moved = false;
        for a in 0..bodies.len() {
            for b in a + 1..bodies.len() {
                let (left, right) = bodies.split_at_mut(b);
                if let Some((normal, depth)) = overlap(&*left[a], &*right[0], spacing) {
                    separate(&mut *left[a], &mut *right[0], &normal, depth);
                    touching += usize::from(sweep == 0);
                    moved = true;
                }
            }
        }
        if !moved {
            break;
        }
        for body in bodies.iter_mut() {
            body.resolve_contact(walls, radius);
        }
    }
    touching
}

/// The contact normal (from `b` towards `a`) and the deepest penetration of two bodies whose particles come
/// closer than `spacing`; `None` if none do.
fn overlap<const D: usize>(
    a: &RigidBody<D>,
    b: &RigidBody<D>,
    spacing: Real,
) -> Option<(Vector<D>, Real)> {
    if (a.center - b.center).norm() >= a.extent() + b.extent() + spacing {
        return None;
    }
    let grid = Grid::build(&b.positions().collect::<Vec<_>>(), spacing);
    let mut sum = Vector::<D>::zeros();
    let mut deepest: Real = 0.0;
    for x in a.positions() {
        grid.for_each_candidate(&x, |_, y| {
            let d = x - y;
            let dist = d.norm();
            if dist < spacing && dist > 0.0 {
                let depth = spacing - dist;
                sum += d * (depth / dist);
                deepest = deepest.max(depth);
            }
        });
    }
    let n = sum.norm();
    (deepest > 0.0 && n > 0.0).then(|| (sum / n, deepest))
}

/// Moves `a` along `normal` and `b` against it by `depth` in all, in inverse proportion to their masses, and
/// removes their approaching relative velocity along `normal` by equal and opposite impulses.
fn separate<const D: usize>(
    a: &mut RigidBody<D>,
    b: &mut RigidBody<D>,
    normal: &Vector<D>,
    depth: Real,
) {
    let total = a.mass + b.mass;
    a.center += normal * (depth * b.mass / total);
    b.center -= normal * (depth * a.mass / total);
    let approach = (a.velocity - b.velocity).dot(normal);
    if approach < 0.0 {
        let impulse = -approach * a.mass * b.mass / total;
        a.velocity += normal * (impulse / a.mass);
        b.velocity -= normal * (impulse / b.mass);
    }
}

/// The particles of all elastic bodies and their per-step motion, strongly coupled with the fluid.
///
/// Their velocities are unknowns of the one implicit velocity system of Eq. 23 (after the fluid's), whose solid
/// rows read
/// ```text
/// m_k v_k − Δt² (K v)_k − Δt (F_coupling v)_k = m_k v_k^* + Δt (f_k^el(x^n) + b_k^coupling)
/// v_k^* = v_k^n + Δt (g + f_k^b/m_k)
/// ```
/// with `K` the elastic stiffness with the rotations of `x^n` ([`crate::model::elasticity`]), drag (Eq. 16) and
/// adhesion (Eq. 15) implicit on both phases of each pair ([`crate::model::coupling::SolidUnknowns`]) and `f^b`
/// the buoyancy of Eq. 17 from the last pressure solve, evaluated at `x^n` (right-hand side only, as in the
/// paper). The pressure solve then sees the solids' new velocities (Eq. 6), and [`ElasticBodies::finish`] moves
/// `x ← x + Δt v` and resolves contact with the walls particle by particle. Pinned particles keep `v = 0`: their
/// velocity is known, their rows stay `m v = 0`.
///
/// **Why the buoyancy lags a step (measured).** Adding this step's pressure force after the solve instead
/// (`f^p(p^{n+1}) − f^p(p^n)` as an explicit kick, the fluid's treatment) leaves the solid's response to it
/// outside the implicit stiffness: a saturated column (φ = 0.5, ρ_s = 3000, E = 1e5 Pa, r = 5 mm) under the
/// start-up pressure transient of the saturated sampling (1.2e5 Pa at step 1, also with a fixed body) got
/// kicks of 1.6 m/s and went unstable at t = 0.15 s; with the lagged buoyancy it settles (top 2.52 mm down,
/// 2.51 mm with the earlier partitioned scheme).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ElasticBodies<const D: usize> {
    /// Solid particle index of each elastic particle.
    pub index: Vec<usize>,
    /// Pinned particles (velocity held at 0).
    pub held: Vec<bool>,
    solid: ElasticSolid<D>,
    forces: Vec<Vector<D>>,
    mass: Vec<Real>,
    v_star: Vec<Vector<D>>,
    /// Solution minus `v*` of the last solve (the next warm start).
    dv: Vec<Vector<D>>,
    /// Rest positions of the elastic particles.
    rest: Vec<Vector<D>>,
    /// For each solid particle, its elastic index (`u32::MAX` if it is not elastic).
    elastic_index: Vec<u32>,
    /// For each solid particle, its elastic index if its velocity is an unknown (elastic and not pinned), else
    /// `u32::MAX`.
    unknown_index: Vec<u32>,
    /// The skeleton pressure that keeps the pores from closing beyond their limit (Eq. 5, 8).
    skeleton: SkeletonPressure<D>,
    /// Largest strain norm `‖ε‖` of the last step.
    pub max_strain: Real,
}

impl<const D: usize> ElasticBodies<D> {
    /// The elastic particles `index` of `solid` with per-particle Lamé parameters `lame`, pinned flags `held` and
    /// skeleton rest densities `rest_density` (see [`crate::model::skeleton_pressure`]); their current positions
    /// are the rest state.
    pub fn new(
        solid: &SolidParticles<D>,
        index: Vec<usize>,
        lame: &[Lame],
        held: Vec<bool>,
        rest_density: Vec<Real>,
        kernel: &CubicSpline<D>,
    ) -> Self {
        let rest: Vec<Vector<D>> = index.iter().map(|&k| solid.position[k]).collect();
        let volume: Vec<Real> = index.iter().map(|&k| solid.volume[k]).collect();
        let body: Vec<u32> = index.iter().map(|&k| solid.body[k]).collect();
        let n = index.len();
        let mut elastic_index = vec![u32::MAX; solid.len()];
        let mut unknown_index = vec![u32::MAX; solid.len()];
        for (e, &k) in index.iter().enumerate() {
            elastic_index[k] = e as u32;
            if !held[e] {
                unknown_index[k] = e as u32;
            }
        }
        Self {
            solid: ElasticSolid::new(&rest, &volume, lame, &body, kernel),
            rest,
            elastic_index,
            unknown_index,
            index,
            held,
            forces: vec![Vector::<D>::zeros(); n],
            mass: vec![0.0; n],
            v_star: vec![Vector::<D>::zeros(); n],
            dv: vec![Vector::<D>::zeros(); n],
            skeleton: SkeletonPressure::new(rest_density),
            max_strain: 0.0,
        }
    }

    /// Sets each elastic particle's response to saturation (Eq. 21–22).
    pub fn set_response(&mut self, response: Vec<SaturationResponse>) {
        self.solid.set_response(response);
    }

    /// Sets each elastic particle's hourglass control strength (see [`ElasticSolid::set_hourglass`]).
    pub fn set_hourglass(&mut self, alpha: Vec<Real>) {
        self.solid.set_hourglass(alpha);
    }

    /// The elastic state (rest neighbourhoods, rotations, stresses).
    pub fn solid(&self) -> &ElasticSolid<D> {
        &self.solid
    }

    /// Current over rest volume of the elastic particles of `solid` (see [`ElasticSolid::volume_ratio`]).
    pub fn volume_ratio(&self, solid: &SolidParticles<D>) -> Real {
        let x: Vec<Vector<D>> = self.index.iter().map(|&k| solid.position[k]).collect();
        self.solid.volume_ratio(&x)
    }

    /// The elastic index of solid particle `k`, if it is elastic.
    pub fn elastic_index(&self, k: usize) -> Option<usize> {
        self.elastic_index
            .get(k)
            .filter(|&&e| e != u32::MAX)
            .map(|&e| e as usize)
    }

    /// Rest position of elastic particle `e`.
    pub fn rest_position(&self, e: usize) -> &Vector<D> {
        &self.rest[e]
    }

    /// Deformation gradients `F_e` of the elastic particles at the current positions of `solid`.
    pub fn deformation_gradients(&self, solid: &SolidParticles<D>) -> Vec<Matrix<D>> {
        let x: Vec<Vector<D>> = self.index.iter().map(|&k| solid.position[k]).collect();
        self.solid.deformation_gradients(&x)
    }

    /// Kinetic energy `Σ ½ m v²` of the elastic particles.
    pub fn kinetic_energy(&self, solid: &SolidParticles<D>) -> Real {
        self.index
            .iter()
            .map(|&k| 0.5 * solid.mass[k] * solid.velocity[k].norm_squared())
            .sum()
    }

    /// For each solid particle, its elastic index if its velocity is an unknown of the coupled system, else
    /// `u32::MAX`.
    pub fn unknown_index(&self) -> &[u32] {
        &self.unknown_index
    }

    /// Begins a step at `x^n` (see the type's docs): saturation response (Eq. 21–22), rotations, stresses and
    /// forces (Eq. 19–20), masses and `v* = v^n + Δt (g + f^b/m)` with `buoyancy` the pressure force of the last
    /// pressures per solid particle (Eq. 17; [`Self::mass`], [`Self::v_star`], [`Self::warm_start`]).
    pub fn begin_step(
        &mut self,
        solid: &SolidParticles<D>,
        gravity: &Vector<D>,
        buoyancy: &[Vector<D>],
        dt: Real,
    ) {
        let x: Vec<Vector<D>> = self.index.iter().map(|&k| solid.position[k]).collect();
        if self.solid.responds_to_saturation() {
            let s: Vec<Real> = self.index.iter().map(|&k| solid.saturation[k]).collect();
            self.solid.set_saturation(&s);
        }
        self.max_strain = self.solid.update(&x);
        self.solid.forces(&mut self.forces);
        for (e, &k) in self.index.iter().enumerate() {
            let m = solid.mass[k];
            self.mass[e] = m;
            self.v_star[e] = if self.held[e] {
                Vector::<D>::zeros()
            } else {
                solid.velocity[k] + (gravity + buoyancy[k] / m) * dt
            };
        }
    }

    /// Masses of the elastic rows of the system.
    pub fn mass(&self) -> &[Real] {
        &self.mass
    }

    /// `v*` of the elastic rows.
    pub fn v_star(&self) -> &[Vector<D>] {
        &self.v_star
    }

    /// The warm start `v* + Δv^{n−1}` of the elastic rows (pinned rows 0).
    pub fn warm_start(&self) -> impl Iterator<Item = Vector<D>> + '_ {
        self.v_star
            .iter()
            .zip(&self.dv)
            .zip(&self.held)
            .map(|((v, dv), &held)| if held { *v } else { v + dv })
    }

    /// The elastic term of the system for this step, its unknowns from `offset` on.
    pub fn term(&self, offset: usize, dt: Real) -> ElasticTerm<'_, D> {
        ElasticTerm {
            solid: &self.solid,
            forces: &self.forces,
            held: &self.held,
            offset,
            dt,
        }
    }

    /// Takes the solution `v` of the elastic rows: keeps `v − v*` for the next warm start and writes `v` into
    /// `solid` (the pressure solve sees it).
    pub fn take_solution(&mut self, solid: &mut SolidParticles<D>, v: &[Vector<D>]) {
        for (e, &k) in self.index.iter().enumerate() {
            self.dv[e] = v[e] - self.v_star[e];
            solid.velocity[k] = if self.held[e] {
                Vector::<D>::zeros()
            } else {
                v[e]
            };
        }
    }

    /// The skeleton pressure solve (Eq. 5, 6, 8) on the velocities the coupled solve left in `solid`, which it
    /// corrects; `neighbors` are the solid–solid lists of the current positions (self left out), `w_zero` the
    /// kernel's `W(0)`.
    pub fn solve_skeleton_pressure(
        &mut self,
        solid: &mut SolidParticles<D>,
        neighbors: &NeighborList<D>,
        w_zero: Real,
        settings: &PressureSolverSettings,
        dt: Real,
    ) -> SkeletonStats {
        let view = SkeletonView {
            index: &self.index,
            elastic_index: &self.elastic_index,
            held: &self.held,
            neighbors,
            w_zero,
            body: &solid.body,
            mass: &solid.mass,
            volume: &solid.volume,
        };
        self.skeleton
            .solve(&view, &mut solid.velocity, settings, dt)
    }

    /// Skeleton pressures of the last solve, per elastic particle.
    pub fn skeleton_pressure(&self) -> &[Real] {
        self.skeleton.pressure()
    }

    /// Ends the step: adds `Δt f/m` with `explicit` forces per solid particle (drag and adhesion of the explicit
    /// coupling variant), moves `x ← x + Δt v` and keeps the particles off the walls.
    pub fn finish(
        &mut self,
        solid: &mut SolidParticles<D>,
        explicit: Option<&[Vector<D>]>,
        walls: &[ContactWall<D>],
        radius: Real,
        dt: Real,
    ) {
        for (e, &k) in self.index.iter().enumerate() {
            if self.held[e] {
                continue;
            }
            let mut v = solid.velocity[k];
            if let Some(f) = explicit {
                v += f[k] * (dt / self.mass[e]);
            }
            let mut x = solid.position[k] + v * dt;
            keep_off_walls(&mut x, &mut v, walls, radius);
            solid.position[k] = x;
            solid.velocity[k] = v;
        }
    }
}

/// A wall as the rigid and elastic bodies meet it: its shape at the end of the step and the velocity it moves
/// with (zero for static walls, the path's velocity for a moving box).
#[derive(Clone, Debug)]
pub struct ContactWall<const D: usize> {
    /// Its shape.
    pub shape: ContactShape,
    /// Its velocity during the step.
    pub velocity: Vector<D>,
}

/// The shape of a [`ContactWall`].
#[derive(Clone, Debug)]
pub enum ContactShape {
    /// A container: bodies stay inside its inner box.
    Tank(TankShape),
    /// An obstacle: bodies stay outside the box.
    Obstacle(BoxShape),
}

impl<const D: usize> ContactWall<D> {
    /// The scene's walls at the end of a step `[t, t + dt]`: moving boxes where their path puts them at `t + dt`,
    /// with the path's mean velocity over the step.
    pub fn at_end_of_step(walls: &[Boundary], t: Real, dt: Real) -> Vec<Self> {
        walls
            .iter()
            .map(|w| match w {
                Boundary::Tank(t) => ContactWall {
                    shape: ContactShape::Tank(t.clone()),
                    velocity: Vector::<D>::zeros(),
                },
                Boundary::Box(b) => ContactWall {
                    shape: ContactShape::Obstacle(b.clone()),
                    velocity: Vector::<D>::zeros(),
                },
                Boundary::MovingBox(m) => {
                    let (a, b) = (m.offset(t), m.offset(t + dt));
                    ContactWall {
                        shape: ContactShape::Obstacle(m.at(t + dt)),
                        velocity: Vector::<D>::from_fn(|d, _| (b[d] - a[d]) / dt),
                    }
                }
            })
            .collect()
    }
}

/// The displacement a point (or a rigid body) needs to keep clear of the walls: along `+e_d` in `depth[d]` and
/// along `−e_d` in `depth[D + d]`, and the velocity component along that direction of the wall that pushes
/// furthest (the point may not move into the wall faster than the wall moves).
#[derive(Clone, Copy, Debug, Default)]
struct Push {
    depth: [Real; 6],
    speed: [Real; 6],
}

impl Push {
    fn raise(&mut self, slot: usize, depth: Real, speed: Real) {
        if depth > self.depth[slot] {
            self.depth[slot] = depth;
            self.speed[slot] = speed;
        }
    }
}

/// Raises `push` to the largest displacement a point at `x` needs to keep `radius` from every wall face (tanks:
/// their inner faces, the top only if closed; obstacles: out along the axis of least penetration).
fn wall_push<const D: usize>(
    x: &Vector<D>,
    walls: &[ContactWall<D>],
    radius: Real,
    push: &mut Push,
) {
    for wall in walls {
        let u = &wall.velocity;
        match &wall.shape {
            ContactShape::Tank(t) => {
                for d in 0..D {
                    push.raise(d, t.min[d] + radius - x[d], u[d]);
                    if !(t.open_top && d == D - 1) {
                        push.raise(D + d, x[d] - (t.max[d] - radius), -u[d]);
                    }
                }
            }
            ContactShape::Obstacle(b) => {
                let mut best: Option<(usize, Real, bool)> = None;
                for d in 0..D {
                    let below = x[d] - (b.min[d] - radius);
                    let above = (b.max[d] + radius) - x[d];
                    if below <= 0.0 || above <= 0.0 {
                        best = None;
                        break;
                    }
                    let (depth, up) = if above < below {
                        (above, true)
                    } else {
                        (below, false)
                    };
                    if best.is_none_or(|(_, p, _)| depth < p) {
                        best = Some((d, depth, up));
                    }
                }
                if let Some((d, depth, up)) = best {
                    if up {
                        push.raise(d, depth, u[d]);
                    } else {
                        push.raise(D + d, depth, -u[d]);
                    }
                }
            }
        }
    }
}

/// Moves `x` by `push` (see [`wall_push`]) and removes the velocity into each face it was pushed from beyond the
/// face's own velocity (inelastic, frictionless contact).
fn apply_push<const D: usize>(push: &Push, x: &mut Vector<D>, v: &mut Vector<D>) {
    for d in 0..D {
        let (up, down) = (push.depth[d], push.depth[D + d]);
        if up > 0.0 {
            x[d] += up;
            v[d] = v[d].max(push.speed[d]);
        }
        if down > 0.0 {
            x[d] -= down;
            v[d] = v[d].min(-push.speed[D + d]);
        }
    }
}

/// Keeps one particle `radius` away from every wall face: [`wall_push`] and [`apply_push`] for a single point
/// (the contact of elastic bodies, particle by particle).
pub fn keep_off_walls<const D: usize>(
    x: &mut Vector<D>,
    v: &mut Vector<D>,
    walls: &[ContactWall<D>],
    radius: Real,
) {
    let mut push = Push::default();
    wall_push(x, walls, radius, &mut push);
    apply_push(&push, x, v);
}

/// The skew-symmetric `Ω` with `S Ω + Ω S = −L` for a symmetric second moment `S` and a skew-symmetric `L`,
/// solved on the `D(D−1)/2` independent components (1 in 2D, 3 in 3D); zero if `S` is singular.
fn inverse_inertia<const D: usize>(s: &Matrix<D>, l: &Matrix<D>) -> Matrix<D> {
    let pairs: Vec<(usize, usize)> = (0..D)
        .flat_map(|a| (a + 1..D).map(move |b| (a, b)))
        .collect();
    let n = pairs.len();
    let basis = |&(a, b): &(usize, usize)| {
        let mut e = Matrix::<D>::zeros();
        e[(a, b)] = 1.0;
        e[(b, a)] = -1.0;
        e
    };
    let mut system = nalgebra::DMatrix::<Real>::zeros(n, n);
    for (col, p) in pairs.iter().enumerate() {
        let e = basis(p);
        let image = s * e + e * s;
        for (row, &(a, b)) in pairs.iter().enumerate() {
            system[(row, col)] = image[(a, b)];
        }
    }
    let rhs = nalgebra::DVector::<Real>::from_iterator(n, pairs.iter().map(|&(a, b)| -l[(a, b)]));
    match system.lu().solve(&rhs) {
        Some(w) => pairs.iter().zip(w.iter()).map(|(p, w)| basis(p) * *w).sum(),
        None => Matrix::<D>::zeros(),
    }
}

/// Sums per-particle forces per body (`body[k]` the body of particle `k`).
pub fn sum_per_body<const D: usize>(
    forces: &[Vector<D>],
    body: &[u32],
    bodies: usize,
) -> Vec<Vector<D>> {
    let mut out = vec![Vector::<D>::zeros(); bodies];
    for (f, &b) in forces.iter().zip(body) {
        out[b as usize] += f;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud<const D: usize>() -> (Vec<Vector<D>>, Vec<Real>) {
        let mut x = Vec::new();
        let mut m = Vec::new();
        for k in 0..40 {
            let t = k as Real;
            x.push(Vector::<D>::from_fn(|d, _| {
                ((t + 1.0) * (0.37 + 0.21 * d as Real)).sin() * (1.0 + d as Real)
            }));
            m.push(1.0 + 0.5 * (t * 0.7).cos());
        }
        (x, m)
    }

    fn spin_conserves_angular_momentum_and_energy<const D: usize>() {
        let (x, m) = cloud::<D>();
        let mut body = RigidBody::<D>::new(0, &x, &m);
        // A kick: angular momentum from a torque impulse.
        let mut l = Matrix::<D>::zeros();
        l[(1, 0)] = 3.0;
        l[(0, 1)] = -3.0;
        if D == 3 {
            l[(2, 0)] = 1.0;
            l[(0, 2)] = -1.0;
        }
        body.angular_momentum = l;
        let e0 = body.kinetic_energy();
        let zero = vec![Vector::<D>::zeros(); x.len()];
        let mut pos = x.clone();
        let mut vel = zero.clone();
        for _ in 0..2000 {
            body.place(&mut pos, &mut vel);
            body.step(
                Vector::<D>::zeros(),
                &pos,
                &zero,
                &[0.0; 40],
                &[],
                0.0,
                1e-3,
            );
        }
        assert!((body.angular_momentum - l).norm() < 1e-12 * l.norm());
        let orth = (body.rotation.transpose() * body.rotation - Matrix::<D>::identity()).norm();
        assert!(orth < 1e-10, "rotation drifted from orthogonal: {orth}");
        // The Cayley step is not exactly energy-conserving for a tumbling body; it must stay close.
        let e = body.kinetic_energy();
        assert!((e / e0 - 1.0).abs() < 1e-2, "energy {e0} -> {e}");
        // The particles' angular momentum equals the body's.
        body.place(&mut pos, &mut vel);
        let lp: Matrix<D> = pos
            .iter()
            .zip(&vel)
            .zip(&m)
            .map(|((x, v), m)| {
                let r = x - body.center;
                (r * v.transpose() - v * r.transpose()) * *m
            })
            .sum();
        assert!((lp - l).norm() < 1e-9 * l.norm(), "{lp} vs {l}");
    }

    #[test]
    fn a_spinning_body_keeps_its_angular_momentum_2d() {
        spin_conserves_angular_momentum_and_energy::<2>();
    }

    #[test]
    fn a_spinning_body_keeps_its_angular_momentum_3d() {
        spin_conserves_angular_momentum_and_energy::<3>();
    }

    #[test]
    fn a_body_falls_freely_and_lands_on_the_floor() {
        let (x, m) = cloud::<2>();
        let x: Vec<Vector<2>> = x
            .iter()
            .map(|p| p * 0.01 + Vector::<2>::new(0.5, 0.5))
            .collect();
        let mut body = RigidBody::<2>::new(0, &x, &m);
        let y0 = body.center[1];
        let g = Vector::<2>::new(0.0, -9.81);
        let walls = ContactWall::<2>::at_end_of_step(
            &[Boundary::Tank(TankShape {
                min: vec![0.0, 0.0],
                max: vec![1.0, 1.0],
                open_top: true,
            })],
            0.0,
            1e-3,
        );
        let zero = vec![Vector::<2>::zeros(); x.len()];
        let dt = 1e-3;
        let mut pos = x.clone();
        let mut vel = zero.clone();
        for n in 1..=100 {
            body.step(g * body.mass, &pos, &zero, &[0.0; 40], &walls, 0.005, dt);
            body.place(&mut pos, &mut vel);
            // Symplectic Euler: y_n = y_0 − g Δt² n (n + 1) / 2.
            let expected = y0 - 9.81 * dt * dt * (n * (n + 1)) as Real / 2.0;
            assert!((body.center[1] - expected).abs() < 1e-12);
        }
        for _ in 0..2000 {
            body.step(g * body.mass, &pos, &zero, &[0.0; 40], &walls, 0.005, dt);
            body.place(&mut pos, &mut vel);
        }
        let lowest = pos.iter().map(|p| p[1]).fold(Real::INFINITY, Real::min);
        assert!((lowest - 0.005).abs() < 1e-9, "resting at {lowest}");
        assert!(body.velocity[1].abs() < 1e-12);
    }

    /// A square lattice block of `n × n` particles of spacing `2r` centred at `c`.
    fn block(c: Vector<2>, n: usize, r: Real) -> Vec<Vector<2>> {
        let half = (n as Real - 1.0) * r;
        (0..n * n)
            .map(|k| {
                c + Vector::<2>::new(
                    (k % n) as Real * 2.0 * r - half,
                    (k / n) as Real * 2.0 * r - half,
                )
            })
            .collect()
    }

    #[test]
    fn colliding_bodies_stop_a_spacing_apart_and_keep_their_momentum() {
        let r = 0.01;
        let (xa, xb) = (
            block(Vector::<2>::new(0.0, 0.0), 6, r),
            block(Vector::<2>::new(0.2, 0.0), 4, r),
        );
        let mut a = RigidBody::<2>::new(0, &xa, &vec![2.0; xa.len()]);
        let mut b = RigidBody::<2>::new(xa.len(), &xb, &vec![1.0; xb.len()]);
        (a.velocity, b.velocity) = (Vector::<2>::new(1.0, 0.1), Vector::<2>::new(-2.0, 0.1));
        let momentum = a.velocity * a.mass + b.velocity * b.mass;
        let dt = 1e-3;
        let mut contacts = 0;
        for _ in 0..200 {
            for body in [&mut a, &mut b] {
                let pos: Vec<Vector<2>> = body.positions().collect();
                let zero = vec![Vector::<2>::zeros(); pos.len()];
                body.step(
                    Vector::<2>::zeros(),
                    &pos,
                    &zero,
                    &vec![0.0; pos.len()],
                    &[],
                    r,
                    dt,
                );
            }
            contacts += resolve_body_contacts(&mut [&mut a, &mut b], &[], r);
            // Never closer than a spacing (to rounding), whatever the approach speed.
            let closest = a
                .positions()
                .flat_map(|x| b.positions().map(move |y| (x - y).norm()))
                .fold(Real::INFINITY, Real::min);
            assert!(closest >= 2.0 * r - 1e-12, "particles {closest} apart");
        }
        assert!(contacts > 0, "the bodies never met");
        let after = a.velocity * a.mass + b.velocity * b.mass;
        assert!(
            (after - momentum).norm() < 1e-12 * momentum.norm(),
            "{momentum} -> {after}"
        );
        // Inelastic along the normal (x): they move on together; the tangential velocities are untouched.
        assert!((a.velocity[0] - b.velocity[0]).abs() < 1e-12);
        assert!((a.velocity[1] - 0.1).abs() < 1e-12 && (b.velocity[1] - 0.1).abs() < 1e-12);
    }
}
