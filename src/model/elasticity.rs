//! Corotated linear SPH elasticity (Eq. 19–20; Becker et al. 2009, Peer et al. 2018), one of the terms of the
//! implicit velocity system of Eq. 23.
//!
//! **Rest state, frozen at the start.** Each elastic particle `k` keeps its rest position `X_k`, its rest
//! neighbours `l` (same body, `|X_k − X_l| < H`) and the kernel-corrected gradients
//! `g_kl = C_kᵀ ∇W(X_l − X_k)` with `C_k = (Σ_l V_l (X_l − X_k) ∇W(X_l − X_k)ᵀ)⁻¹`, so that the deformation gradient
//! ```text
//! F_k = Σ_l V_l (x_l − x_k) g_klᵀ
//! ```
//! is exact for every affine motion, also at the body's surface.
//!
//! **Stress.** `R_k` is the rotation of the polar decomposition `F_k = R_k S_k` ([`crate::model::corotation`]:
//! warm-started from the last step, robust in 2D and 3D, also for inverted neighbourhoods),
//! `ε_k = sym(R_kᵀ F_k) − I`, `σ_k = 2μ ε_k + λ tr(ε_k) I` (Eq. 20) and the first Piola–Kirchhoff stress
//! `P_k = R_k σ_k`.
//!
//! **Force (our reading of Eq. 19).** The force is the negative gradient of the corotated energy
//! `E = Σ_k V_k (μ ‖S_k − I‖² + λ/2 tr(S_k − I)²)`, whose derivative is exactly `P_k = R_k σ_k`:
//! ```text
//! f_m = V_m Σ_l V_l (P_m g_ml − P_l g_lm)
//! ```
//! (rest neighbourhoods are symmetric). `E` is invariant under translations and rotations, so the force conserves
//! linear and angular momentum, and a rigid motion produces neither stress nor force (both tested).
//!
//! **Saturation (Eq. 21–22).** With [`SaturationResponse`] per particle, [`ElasticSolid::set_saturation`]
//! sets `λ(S) = max(1 + ζ_λ S, 10⁻³) λ`, `μ(S) = max(1 + ζ_μ S, 10⁻³) μ` (Eq. 22) and the bloating stress
//! `σ^bloat = −β S (2μ(S) + D λ(S)) I` (Eq. 21), which enters the stress of the right-hand side only.
//! **Our reading of Eq. 21's scale:** MODEL.md leaves the elastic factor open and the reference code uses `λ`
//! alone, which vanishes for `ν = 0`; with `2μ + Dλ` the bloating parameter `β` is the linear swelling strain of a
//! free body at saturation `S` (`ε = β S I` makes `σ = 0`), whatever the Poisson ratio (tested).
//!
//! **Hourglass control (zero-energy modes).** `F_k` sees only the affine part of the motion around `k`, so
//! patterns that leave every `F_k` unchanged (alternating rows, for instance) cost no energy and grow wherever
//! forces act on single particles (contact, pins): a block squeezed by a plate showed row spacings alternating
//! 8.7 / 9.4 mm. After Ganzenmüller (2015) we penalise the part of each rest bond that `F_k` does not explain,
//! `d_kl = x_l − x_k − F_k X_kl` (zero for every affine motion, invariant under rotations), with the energy
//! ```text
//! E_hg = ½ Σ_k Σ_l α μ_k c_kl |d_kl|²,   c_kl = −γ_D V_k V_l W′(|X_kl|) / |X_kl|
//! ```
//! (our form: a quadratic energy rather than Ganzenmüller's projected force, so that its force `−∂E_hg/∂x` is
//! linear in `x`, conserves linear and angular momentum, and its Hessian is constant and exactly part of `K`
//! below; `μ_k` follows Eq. 22). The weights are the kernel's radial slope, positive inside the support, so that
//! `c_kl X_kl = −γ_D V_k V_l ∇W_kl`: the hourglass sums are then the deformation gradient's own sum times
//! per-particle matrices, and the products need no pass over the slots of their own (see
//! [`ElasticSolid::apply_operator`]). [`hourglass_scale_factor`] `γ_D` gives them the second moment of the weights
//! `V_k V_l W(X_kl)/|X_kl|²` on a full lattice neighbourhood. `α` is the scene's `hourglass_control`
//! ([`DEFAULT_HOURGLASS_CONTROL`]): on the squeezed block α = 5 leaves a non-affine residual of 0.21 % of the
//! spacing in the interior against 1.76 % without, and changes neither the own-weight column nor the swelling and
//! softening checks beyond their tolerances (tests). It does not touch affine deformations at all (tested), but stiffens curvature slightly.
//!
//! **Implicit part.** With the rotations held for the step, `f` is linear in the positions: `f(x + Δt v) =
//! f(x) + Δt K v` with `K v` the same sum for `Ṗ_k = R_k σ(sym(R_kᵀ Ḟ_k))`, `Ḟ_k = Σ_l V_l (v_l − v_k) g_klᵀ`.
//! `K` is the negative Hessian of a convex quadratic energy, symmetric negative semi-definite, so the elastic term
//! keeps `M − Δt F` of Eq. 23 symmetric positive definite: [`ElasticTerm`] adds `Δt K v` to the product, its
//! `D × D` diagonal blocks to the preconditioner and `f(x^n)` to the right-hand side.

use crate::kernel::CubicSpline;
use crate::math::{Matrix, Real, Vector, MIN_PARALLEL_LEN};
pub use crate::model::corotation::{determinant, polar_rotation};
use crate::model::implicit::VelocityTerm;
use crate::neighbors::{Grid, NeighborList};
use rayon::prelude::*;

/// Lamé parameters of an isotropic linear-elastic material.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lame {
    /// First Lamé parameter `λ` in Pa.
    pub lambda: Real,
    /// Shear modulus `μ` in Pa.
    pub mu: Real,
}

impl Lame {
    /// From Young's modulus `E` (Pa) and Poisson's ratio `ν` ∈ [0, 0.5): `λ = Eν/((1 + ν)(1 − 2ν))`,
    /// `μ = E/(2(1 + ν))`. In 2D these are the plane-strain parameters (the cross-section of a long body).
    pub fn from_young_poisson(young: Real, poisson: Real) -> Self {
        Self {
            lambda: young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson)),
            mu: young / (2.0 * (1.0 + poisson)),
        }
    }

    /// `σ = 2μ ε + λ tr(ε) I` (Eq. 20 without bloating).
    pub fn stress<const D: usize>(&self, strain: &Matrix<D>) -> Matrix<D> {
        strain * (2.0 * self.mu) + Matrix::<D>::identity() * (self.lambda * strain.trace())
    }
}

/// How a particle's material responds to its saturation (Eq. 21–22); the default does not respond.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SaturationResponse {
    /// `β_bloat`: linear swelling strain of a free body at saturation 1.
    pub bloating: Real,
    /// `ζ_λ` of Eq. 22.
    pub stiffness_change_lambda: Real,
    /// `ζ_μ` of Eq. 22.
    pub stiffness_change_mu: Real,
}

impl SaturationResponse {
    /// Smallest stiffness factor of Eq. 22 (relative to the dry value).
    pub const MIN_STIFFNESS: Real = 1e-3;

    /// True if saturation changes nothing.
    pub fn is_inert(&self) -> bool {
        *self == Self::default()
    }

    /// The Lamé parameters at saturation `s` (Eq. 22) for dry parameters `dry`.
    pub fn lame(&self, dry: &Lame, s: Real) -> Lame {
        Lame {
            lambda: dry.lambda * (1.0 + self.stiffness_change_lambda * s).max(Self::MIN_STIFFNESS),
            mu: dry.mu * (1.0 + self.stiffness_change_mu * s).max(Self::MIN_STIFFNESS),
        }
    }
}

/// `γ_D = (1/D) Σ_{l ≠ 0} V W(X_l)` over the sampling lattice (spacing `2r = H/2`, `V = (2r)^D`): 0.227 in 3D,
/// 0.273 in 2D. With it the hourglass weights `c_kl = −γ_D V_k V_l W′(|X_kl|)/|X_kl|` have, on a full lattice
/// neighbourhood, the second moment `Σ_l c_kl X_kl X_klᵀ = γ_D V_k I` of the weights `V_k V_l W(X_kl)/|X_kl|²`, so
/// that the hourglass strength `α` means the same stiffness against the lattice's zero-energy modes.
pub fn hourglass_scale_factor<const D: usize>(kernel: &CubicSpline<D>) -> Real {
    let h = kernel.support();
    let spacing = 0.5 * h;
    let volume = spacing.powi(D as i32);
    let reach = 2i64;
    let cells = (2 * reach + 1).pow(D as u32);
    let sum: Real = (0..cells)
        .map(|c| {
            let mut x = Vector::<D>::zeros();
            let mut rem = c;
            for d in 0..D {
                x[d] = ((rem % (2 * reach + 1)) - reach) as Real * spacing;
                rem /= 2 * reach + 1;
            }
            let d2 = x.norm_squared();
            if d2 > 0.0 && d2 < h * h {
                volume * kernel.w(&x)
            } else {
                0.0
            }
        })
        .sum();
    sum / D as Real
}

/// Default hourglass control strength `α` (scene field `hourglass_control`), chosen by measurement (see the
/// module docs).
pub const DEFAULT_HOURGLASS_CONTROL: Real = 5.0;

/// The elastic particles of all elastic bodies: rest state, rotations and stresses.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ElasticSolid<const D: usize> {
    volume: Vec<Real>,
    /// Current (saturation-dependent) and dry Lamé parameters, the response to saturation, and the bloating
    /// pressure `β S (2μ + Dλ)` of the last [`set_saturation`](Self::set_saturation).
    lame: Vec<Lame>,
    dry: Vec<Lame>,
    response: Vec<SaturationResponse>,
    bloating: Vec<Real>,
    /// CSR rest neighbourhoods: the neighbours of `k` are `neighbor[offset[k]..offset[k + 1]]`.
    offset: Vec<usize>,
    neighbor: Vec<u32>,
    /// For each slot (k, l), the slot of (l, k) (read by the reference forms the tests compare with).
    #[cfg(test)]
    reverse: Vec<u32>,
    /// Corrected gradients `g_kl` per slot.
    grad: Vec<Vector<D>>,
    /// `Σ_l V_l g_kl` per particle.
    grad_sum: Vec<Vector<D>>,
    /// Rotations `R_k` of the last [`update`](Self::update) (identity at rest).
    rotation: Vec<Matrix<D>>,
    /// Stresses `P_k = R_k σ_k` of the last update.
    stress: Vec<Matrix<D>>,
    /// Rest offsets `X_kl = X_l − X_k` per slot.
    rest_offset: Vec<Vector<D>>,
    /// Hourglass weights `c_kl = −γ_D V_k V_l W′(|X_kl|) / |X_kl|` per slot (module docs).
    hourglass_weight: Vec<Real>,
    /// `C_k⁻¹ = Σ_l V_l X_kl ∇W_klᵀ` per particle (`−I` where the correction fell back to `−I`).
    correction_inverse: Vec<Matrix<D>>,
    /// Hourglass control strength `α_k` per particle (see the module docs; all 0: no hourglass term).
    hourglass: Vec<Real>,
    /// Whether some `α_k > 0` (the products skip the hourglass sums otherwise).
    has_hourglass: bool,
    /// `γ_D` of the hourglass weights ([`hourglass_scale_factor`]).
    hourglass_gamma: Real,
    /// The hourglass energy's Hessian diagonal (a multiple of `I`) per particle.
    hourglass_diagonal: Vec<Real>,
    /// `V_l g_kl` per slot: the weights of `F_k` (see [`deformation_gradient`](Self::deformation_gradient)).
    weighted_grad: Vec<Vector<D>>,
    /// `g_lk` per slot (k, l): the reverse slot's gradient, stored in this slot's order so that the force's second
    /// sum streams it.
    reverse_grad: Vec<Vector<D>>,
    /// `h_k = Σ_l c_kl X_kl` per particle.
    hourglass_sum: Vec<Vector<D>>,
    /// `M_k = Σ_l c_kl X_kl X_klᵀ` per particle.
    hourglass_moment: Vec<Matrix<D>>,
    /// `a_k = α_k μ_k` per particle (follows the Lamé parameters).
    hourglass_scale: Vec<Real>,
    /// The forces at the positions of the last update (elastic and hourglass).
    force: Vec<Vector<D>>,
    /// Buffers of the stiffness products.
    #[serde(skip)]
    buffers: ProductBuffers<D>,
}

/// The per-particle intermediates of one application of the elastic operator: `Q_k = V_k P_k − B_k` and
/// `G_k = a_k F_k` (see [`ElasticSolid::apply_operator`]).
#[derive(Debug, Default)]
struct OperatorBuffers<const D: usize> {
    q: Vec<Matrix<D>>,
    own: Vec<Vector<D>>,
}

/// [`OperatorBuffers`] of the stiffness products, reused by every CG iteration (nothing is allocated there once
/// warm). A product borrows them for its duration; products of one solid never run concurrently.
#[derive(Debug, Default)]
struct ProductBuffers<const D: usize>(std::sync::Mutex<OperatorBuffers<D>>);

impl<const D: usize> Clone for ProductBuffers<D> {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl<const D: usize> ElasticSolid<D> {
    /// Builds the rest state from rest positions, volumes (pores included), per-particle Lamé parameters and a
    /// body index per particle (particles of different bodies are never neighbours).
    pub fn new(
        rest: &[Vector<D>],
        volume: &[Real],
        lame: &[Lame],
        body: &[u32],
        kernel: &CubicSpline<D>,
    ) -> Self {
        let n = rest.len();
        let h = kernel.support();
        let grid = Grid::build(rest, h);
        let list = NeighborList::build(rest, rest, &grid, h, true);
        let mut offset = Vec::with_capacity(n + 1);
        let mut neighbor = Vec::new();
        offset.push(0);
        for k in 0..n {
            let mut own: Vec<u32> = list
                .of(k)
                .iter()
                .copied()
                .filter(|&l| body[l as usize] == body[k])
                .collect();
            own.sort_unstable();
            neighbor.extend(own);
            offset.push(neighbor.len());
        }
        let reverse: Vec<u32> = (0..n)
            .into_par_iter()
            .with_min_len(MIN_PARALLEL_LEN)
            .flat_map_iter(|k| {
                let (offset, neighbor) = (&offset, &neighbor);
                (offset[k]..offset[k + 1]).map(move |s| {
                    let l = neighbor[s] as usize;
                    let slots = &neighbor[offset[l]..offset[l + 1]];
                    let at = slots
                        .binary_search(&(k as u32))
                        .expect("rest neighbourhoods are symmetric");
                    (offset[l] + at) as u32
                })
            })
            .collect();
        let raw = |k: usize, s: usize| kernel.grad_w(&(rest[neighbor[s] as usize] - rest[k]));
        // The kernel moments `C_k⁻¹ = Σ_l V_l X_kl ∇W_klᵀ`. A particle with too few neighbours to span space keeps
        // the uncorrected gradient (scaled so that a full neighbourhood's moment ≈ −I would give the same result).
        let correction_inverse: Vec<Matrix<D>> = (0..n)
            .into_par_iter()
            .with_min_len(MIN_PARALLEL_LEN)
            .map(|k| {
                let b = (offset[k]..offset[k + 1]).fold(Matrix::<D>::zeros(), |b, s| {
                    let l = neighbor[s] as usize;
                    b + (rest[l] - rest[k]) * raw(k, s).transpose() * volume[l]
                });
                if b.try_inverse().is_some() {
                    b
                } else {
                    -Matrix::<D>::identity()
                }
            })
            .collect();
        let grad: Vec<Vector<D>> = (0..n)
            .flat_map(|k| {
                let c = correction_inverse[k]
                    .try_inverse()
                    .unwrap_or(-Matrix::<D>::identity());
                (offset[k]..offset[k + 1]).map(move |s| c.transpose() * raw(k, s))
            })
            .collect();
        let grad_sum = (0..n)
            .map(|k| {
                (offset[k]..offset[k + 1])
                    .map(|s| grad[s] * volume[neighbor[s] as usize])
                    .sum()
            })
            .collect();
        let owner: Vec<u32> = (0..n)
            .flat_map(|k| std::iter::repeat_n(k as u32, offset[k + 1] - offset[k]))
            .collect();
        let rest_offset: Vec<Vector<D>> = (0..neighbor.len())
            .map(|s| rest[neighbor[s] as usize] - rest[owner[s] as usize])
            .collect();
        let gamma = hourglass_scale_factor(kernel);
        let hourglass_weight: Vec<Real> = (0..neighbor.len())
            .map(|s| {
                let x = &rest_offset[s];
                let d2 = x.norm_squared();
                if d2 > 0.0 {
                    // −W′(|X|)/|X| = −∇W(X)·X / |X|², positive inside the support.
                    -gamma
                        * volume[owner[s] as usize]
                        * volume[neighbor[s] as usize]
                        * kernel.grad_w(x).dot(x)
                        / d2
                } else {
                    0.0
                }
            })
            .collect();
        let weighted_grad = (0..neighbor.len())
            .map(|s| grad[s] * volume[neighbor[s] as usize])
            .collect();
        let reverse_grad = reverse.iter().map(|&b| grad[b as usize]).collect();
        let hourglass_sum = (0..n)
            .map(|k| {
                (offset[k]..offset[k + 1])
                    .map(|s| rest_offset[s] * hourglass_weight[s])
                    .sum()
            })
            .collect();
        let hourglass_moment = (0..n)
            .map(|k| {
                (offset[k]..offset[k + 1])
                    .map(|s| rest_offset[s] * rest_offset[s].transpose() * hourglass_weight[s])
                    .sum()
            })
            .collect();
        Self {
            volume: volume.to_vec(),
            lame: lame.to_vec(),
            dry: lame.to_vec(),
            response: vec![SaturationResponse::default(); n],
            bloating: vec![0.0; n],
            offset,
            neighbor,
            #[cfg(test)]
            reverse,
            grad,
            grad_sum,
            rotation: vec![Matrix::<D>::identity(); n],
            stress: vec![Matrix::<D>::zeros(); n],
            rest_offset,
            hourglass_weight,
            correction_inverse,
            hourglass: vec![0.0; n],
            has_hourglass: false,
            hourglass_gamma: gamma,
            hourglass_diagonal: vec![0.0; n],
            weighted_grad,
            reverse_grad,
            hourglass_sum,
            hourglass_moment,
            hourglass_scale: vec![0.0; n],
            force: vec![Vector::<D>::zeros(); n],
            buffers: ProductBuffers::default(),
        }
    }

    /// Sets the hourglass control strength `α_k` of each particle (default 0: none; see the module docs).
    pub fn set_hourglass(&mut self, alpha: Vec<Real>) {
        assert_eq!(alpha.len(), self.len());
        assert!(alpha.iter().all(|a| a.is_finite() && *a >= 0.0));
        self.has_hourglass = alpha.iter().any(|&a| a > 0.0);
        self.hourglass = alpha;
        self.update_hourglass_diagonal();
    }

    /// `a_k = α_k μ_k` and the hourglass energy's Hessian diagonal, after a change of `α` or `μ`.
    fn update_hourglass_diagonal(&mut self) {
        self.hourglass_scale = (0..self.len())
            .map(|k| self.hourglass[k] * self.lame[k].mu)
            .collect();
        self.update_hourglass_hessian_diagonal();
    }

    /// The hourglass weight `α_k μ_k c_kl` of slot `s` of particle `k`.
    fn hourglass_coefficient(&self, k: usize, s: usize) -> Real {
        self.hourglass[k] * self.lame[k].mu * self.hourglass_weight[s]
    }

    /// `∂²E_hg/∂x_j²` per particle: `Σ_kl α_k μ_k c_kl s_kl,j²` with `s_kl,j` the coefficient of `x_j` in
    /// `d_kl` (module docs). Once per change of `α` or `μ`, `O(N n²)` for `n` neighbours.
    fn update_hourglass_hessian_diagonal(&mut self) {
        let mut diag = vec![0.0; self.len()];
        if self.has_hourglass {
            for k in 0..self.len() {
                for s in self.slots(k) {
                    let c = self.hourglass_coefficient(k, s);
                    if c == 0.0 {
                        continue;
                    }
                    let x = &self.rest_offset[s];
                    let l = self.neighbor[s] as usize;
                    let own = -1.0 + self.grad_sum[k].dot(x);
                    diag[k] += c * own * own;
                    for m_slot in self.slots(k) {
                        let m = self.neighbor[m_slot] as usize;
                        if m == k {
                            continue;
                        }
                        let delta = if m == l { 1.0 } else { 0.0 };
                        let sm = delta - self.volume[m] * self.grad[m_slot].dot(x);
                        diag[m] += c * sm * sm;
                    }
                }
            }
        }
        self.hourglass_diagonal = diag;
    }

    /// The hourglass energy `E_hg = ½ Σ_k Σ_l α_k μ_k c_kl |d_kl|²` at positions `x` (module docs).
    pub fn hourglass_energy(&self, x: &[Vector<D>]) -> Real {
        (0..self.len())
            .map(|k| {
                let f = self.deformation_gradient(k, x);
                self.slots(k)
                    .map(|s| {
                        let l = self.neighbor[s] as usize;
                        let d = x[l] - x[k] - f * self.rest_offset[s];
                        0.5 * self.hourglass_coefficient(k, s) * d.norm_squared()
                    })
                    .sum::<Real>()
            })
            .sum()
    }

    /// `out = ∂E_hg/∂u` for a field `u` (positions, or velocities for the rate): with
    /// `w_kl = α_k μ_k c_kl d_kl(u)` and `B_k = Σ_l w_kl X_klᵀ`,
    /// `∂E_hg/∂u_j = Σ_{k ∈ N(j)} (w_kj − V_j B_k g_kj) − Σ_l w_jl + B_j Σ_l V_l g_jl`.
    /// `f` holds the deformation gradients of `u` ([`deformation_gradients`](Self::deformation_gradients)).
    #[cfg(test)]
    fn hourglass_gradient(&self, u: &[Vector<D>], f: &[Matrix<D>], out: &mut [Vector<D>]) {
        let mut w = vec![Vector::<D>::zeros(); self.neighbor.len()];
        for k in 0..self.len() {
            for s in self.slots(k) {
                let l = self.neighbor[s] as usize;
                w[s] =
                    (u[l] - u[k] - f[k] * self.rest_offset[s]) * self.hourglass_coefficient(k, s);
            }
        }
        let b: Vec<Matrix<D>> = (0..self.len())
            .into_par_iter()
            .with_min_len(MIN_PARALLEL_LEN)
            .map(|k| {
                self.slots(k)
                    .map(|s| w[s] * self.rest_offset[s].transpose())
                    .sum()
            })
            .collect();
        out.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(j, o)| {
                let mut g = b[j] * self.grad_sum[j];
                for s in self.slots(j) {
                    let l = self.neighbor[s] as usize;
                    let back = self.reverse[s] as usize;
                    g += w[back] - b[l] * self.grad[back] * self.volume[j] - w[s];
                }
                *o = g;
            });
    }

    /// Sets each particle's response to saturation (default: none).
    pub fn set_response(&mut self, response: Vec<SaturationResponse>) {
        assert_eq!(response.len(), self.len());
        self.response = response;
    }

    /// True if some particle's material responds to saturation.
    pub fn responds_to_saturation(&self) -> bool {
        self.response.iter().any(|r| !r.is_inert())
    }

    /// Eq. 21–22 for saturations `s` (one per particle): the Lamé parameters and bloating pressures used from the
    /// next [`update`](Self::update) on.
    pub fn set_saturation(&mut self, s: &[Real]) {
        for (k, &sk) in s.iter().enumerate().take(self.len()) {
            let l = self.response[k].lame(&self.dry[k], sk);
            self.bloating[k] = self.response[k].bloating * sk * (2.0 * l.mu + D as Real * l.lambda);
            self.lame[k] = l;
        }
        if self.has_hourglass {
            self.update_hourglass_diagonal();
        }
    }

    /// Number of elastic particles.
    pub fn len(&self) -> usize {
        self.volume.len()
    }

    /// True if there is no elastic particle.
    pub fn is_empty(&self) -> bool {
        self.volume.is_empty()
    }

    fn slots(&self, k: usize) -> std::ops::Range<usize> {
        self.offset[k]..self.offset[k + 1]
    }

    /// [`deformation_gradient`](Self::deformation_gradient) of every particle.
    pub fn deformation_gradients(&self, x: &[Vector<D>]) -> Vec<Matrix<D>> {
        (0..self.len())
            .into_par_iter()
            .with_min_len(MIN_PARALLEL_LEN)
            .map(|k| self.deformation_gradient(k, x))
            .collect()
    }

    /// `F_k = Σ_l V_l (x_l − x_k) g_klᵀ` (also the rate `Ḟ_k` when given velocities).
    #[inline]
    pub fn deformation_gradient(&self, k: usize, x: &[Vector<D>]) -> Matrix<D> {
        let xk = x[k];
        let mut f = Matrix::<D>::zeros();
        for s in self.slots(k) {
            let delta = x[self.neighbor[s] as usize] - xk;
            f.ger(1.0, &delta, &self.weighted_grad[s], 1.0);
        }
        f
    }

    /// The elastic and hourglass force of a field `u` (positions, or velocities for the stiffness product), for
    /// first Piola–Kirchhoff stresses `stress(k, F_k)` of its deformation gradients:
    /// ```text
    /// f_m = V_m Σ_l V_l (P_m g_ml − P_l g_lm) − ∂E_hg/∂u_m = Q_m s_m − V_m Σ_l Q_l g_lm + Σ_l (w_ml − w_lm)
    /// ```
    /// with `Q_k = V_k P_k − B_k`, the bond terms `w_kl = a_k c_kl d_kl(u)` (`a_k = α_k μ_k`) and
    /// `B_k = Σ_l w_kl X_klᵀ`, `s_m = Σ_l V_l g_ml`: the divergence of the stresses and the hourglass gradient of
    /// [`hourglass_gradient`](Self::hourglass_gradient) in one pass over the slots. The bond terms are never
    /// stored: with `δ_kl = u_l − u_k`, `B_k = a_k (Σ_l δ_kl (c_kl X_kl)ᵀ − F_k M_k)` and
    /// `Σ_l (w_ml − w_lm) = Σ_l c_ml (a_m + a_l) δ_ml − G_m h_m − Σ_l G_l c_ml X_ml` with `G_k = a_k F_k`
    /// (`X_lm = −X_ml`, `c` symmetric; `h_k`, `M_k` are the rest sums of `c X` and `c X Xᵀ`); the two hourglass
    /// sums over slots reduce to per-particle products ([`operator_rows`](Self::operator_rows)). Calls
    /// `emit(m, f_m, &mut out[m])`. Two parallel passes over the particles, the first writing each particle's rows
    /// into `buffers`, the second reading them; deterministic (every sum is over one particle's slots, in order).
    fn apply_operator(
        &self,
        u: &[Vector<D>],
        stress: impl Fn(usize, &Matrix<D>) -> Matrix<D> + Sync,
        buffers: &mut OperatorBuffers<D>,
        out: &mut [Vector<D>],
        emit: impl Fn(usize, Vector<D>, &mut Vector<D>) + Sync,
    ) {
        let n = self.len();
        let hourglass = self.has_hourglass;
        let OperatorBuffers { q, own } = buffers;
        q.resize(n, Matrix::<D>::zeros());
        own.resize(n, Vector::<D>::zeros());
        q.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .zip(own.par_iter_mut())
            .enumerate()
            .for_each(|(k, (qk, ok))| {
                let f = self.deformation_gradient(k, u);
                (*qk, *ok) = self.operator_rows(k, &stress(k, &f), &f, hourglass);
            });
        self.operator_output(u, q, own, hourglass, out, emit);
    }

    /// The per-particle rows of [`apply_operator`](Self::apply_operator) from the stress `P_k` and `F_k`: the
    /// matrix `Q_k + H_k` that the neighbours' second pass reads and the particle's own term `Q_k s_k − G_k h_k`,
    /// with `Q_k = V_k P_k − B_k`, `B_k = a_k (A_k − F_k M_k)`, `G_k = a_k F_k` and `H_k = γ_D V_k G_k C_k⁻ᵀ`. The
    /// hourglass sum `A_k = Σ_l c_kl δ_kl X_klᵀ` needs no pass of its own: with `c_kl X_kl = −γ_D V_k V_l ∇W_kl`
    /// it is `−γ_D V_k F_k C_k⁻¹`, and the neighbours' `Σ_l G_l c_ml X_ml = V_m Σ_l H_l g_lm` joins the stress
    /// divergence.
    #[inline]
    fn operator_rows(
        &self,
        k: usize,
        p: &Matrix<D>,
        f: &Matrix<D>,
        hourglass: bool,
    ) -> (Matrix<D>, Vector<D>) {
        let mut q = p * self.volume[k];
        if hourglass {
            let (scale, gamma) = (self.hourglass_scale[k], self.hourglass_gamma);
            let a = f * self.correction_inverse[k] * (-gamma * self.volume[k]);
            q -= (a - f * self.hourglass_moment[k]) * scale;
            let g = f * scale;
            let own = q * self.grad_sum[k] - g * self.hourglass_sum[k];
            let h = g * self.correction_inverse[k].transpose() * (gamma * self.volume[k]);
            (q + h, own)
        } else {
            let own = q * self.grad_sum[k];
            (q, own)
        }
    }

    /// Second pass of [`apply_operator`](Self::apply_operator):
    /// `f_m = (Q_m s_m − G_m h_m) − V_m Σ_l (Q_l + H_l) g_lm + Σ_l c_ml (a_m + a_l) δ_ml`.
    fn operator_output(
        &self,
        u: &[Vector<D>],
        q: &[Matrix<D>],
        own: &[Vector<D>],
        hourglass: bool,
        out: &mut [Vector<D>],
        emit: impl Fn(usize, Vector<D>, &mut Vector<D>) + Sync,
    ) {
        out.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(m, o)| {
                let mut back = Vector::<D>::zeros();
                let mut bonds = Vector::<D>::zeros();
                let um = u[m];
                for s in self.slots(m) {
                    let l = self.neighbor[s] as usize;
                    back.gemv(1.0, &q[l], &self.reverse_grad[s], 1.0);
                    if hourglass {
                        let weight = self.hourglass_weight[s]
                            * (self.hourglass_scale[m] + self.hourglass_scale[l]);
                        bonds += (u[l] - um) * weight;
                    }
                }
                emit(m, own[m] - back * self.volume[m] + bonds, o);
            });
    }

    /// The volume-weighted mean of `det F_k` at positions `x`: the body's current volume over its rest volume.
    pub fn volume_ratio(&self, x: &[Vector<D>]) -> Real {
        let total: Real = self.volume.iter().sum();
        (0..self.len())
            .map(|k| self.volume[k] * determinant(&self.deformation_gradient(k, x)))
            .sum::<Real>()
            / total
    }

    /// Rotations (polar decomposition, warm-started) and stresses `P_k = R_k σ_k` at positions `x`, and the forces
    /// there. Returns the largest strain norm `‖ε_k‖`. One pass over the slots gives each particle's `F_k` (and the
    /// hourglass sums), from which its rotation, stress and operator rows follow; a second pass gives the forces.
    pub fn update(&mut self, x: &[Vector<D>]) -> Real {
        let n = self.len();
        let hourglass = self.has_hourglass;
        let mut rotation = std::mem::take(&mut self.rotation);
        let mut stress = std::mem::take(&mut self.stress);
        let mut force = std::mem::take(&mut self.force);
        let mut buffers = std::mem::take(&mut *self.buffers.0.lock().expect("unpoisoned"));
        let OperatorBuffers { q, own } = &mut buffers;
        q.resize(n, Matrix::<D>::zeros());
        own.resize(n, Vector::<D>::zeros());
        let largest = rotation
            .par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .zip(stress.par_iter_mut())
            .zip(q.par_iter_mut().zip(own.par_iter_mut()))
            .enumerate()
            .map(|(k, ((r, p), (qk, ok)))| {
                let f = self.deformation_gradient(k, x);
                *r = polar_rotation(&f, r);
                let rt_f = r.transpose() * f;
                let strain = (rt_f + rt_f.transpose()) * 0.5 - Matrix::<D>::identity();
                let sigma =
                    self.lame[k].stress(&strain) - Matrix::<D>::identity() * self.bloating[k];
                *p = *r * sigma;
                (*qk, *ok) = self.operator_rows(k, p, &f, hourglass);
                strain.norm()
            })
            .reduce(|| 0.0, Real::max);
        self.operator_output(x, q, own, hourglass, &mut force, |_, f, o| *o = f);
        self.rotation = rotation;
        self.stress = stress;
        self.force = force;
        *self.buffers.0.lock().expect("unpoisoned") = buffers;
        largest
    }

    /// The stress `P_k = R_k σ_k` of the last update.
    pub fn stress(&self, k: usize) -> &Matrix<D> {
        &self.stress[k]
    }

    /// `out_m = V_m Σ_l V_l (P_m g_ml − P_l g_lm)` for per-particle matrices `p` (stresses or their rates): the
    /// reference form of [`apply_operator`](Self::apply_operator)'s stress part.
    #[cfg(test)]
    fn divergence(&self, p: &[Matrix<D>], out: &mut [Vector<D>]) {
        out.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(m, o)| {
                let mut f = Vector::<D>::zeros();
                for s in self.slots(m) {
                    let l = self.neighbor[s] as usize;
                    let back = self.reverse[s] as usize;
                    f += (p[m] * self.grad[s] - p[l] * self.grad[back]) * self.volume[l];
                }
                *o = f * self.volume[m];
            });
    }

    /// The elastic forces `f(x)` (elastic and hourglass) at the positions of the last [`update`](Self::update).
    pub fn forces(&self, out: &mut [Vector<D>]) {
        out.copy_from_slice(&self.force);
    }

    /// `out += K v`: the change of the forces per unit displacement `v`, with the rotations of the last update held.
    pub fn add_stiffness_product(&self, v: &[Vector<D>], out: &mut [Vector<D>]) {
        self.apply_stiffness(v, out, |_, kv, o| *o += kv);
    }

    /// `emit(m, (K v)_m, &mut out[m])` for every particle `m` (the stresses `Ṗ_k = R_k σ(sym(R_kᵀ Ḟ_k))`).
    fn apply_stiffness(
        &self,
        v: &[Vector<D>],
        out: &mut [Vector<D>],
        emit: impl Fn(usize, Vector<D>, &mut Vector<D>) + Sync,
    ) {
        let mut buffers = self.buffers.0.lock().expect("unpoisoned");
        let rate = |k: usize, f: &Matrix<D>| {
            let r = &self.rotation[k];
            let rt_f = r.transpose() * f;
            r * self.lame[k].stress(&((rt_f + rt_f.transpose()) * 0.5))
        };
        self.apply_operator(v, rate, &mut buffers, out, emit);
    }

    /// `K_mm`, the `D × D` diagonal blocks of `K`, added to `out`.
    ///
    /// A displacement `a` of particle `m` alone changes `F_m` by `−a s_mᵀ` (`s_m = Σ_l V_l g_ml`) and each
    /// neighbour's `F_l` by `V_m a g_lmᵀ`; with `M_R(b) = R (μ (‖b‖² I + b bᵀ) + λ b bᵀ) Rᵀ` this gives
    /// `K_mm = −V_m (M_{R_m}(s_m) + V_m Σ_l V_l M_{R_l}(g_lm))`.
    pub fn add_stiffness_diagonal(&self, out: &mut [Matrix<D>]) {
        // R (μ ‖b‖² I + (μ + λ) b bᵀ) Rᵀ = μ ‖b‖² I + (μ + λ) (R b)(R b)ᵀ, R being orthogonal: per slot one rotation
        // of a vector, an isotropic part summed as a scalar and a rank-one update.
        out.par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .enumerate()
            .for_each(|(m, o)| {
                let mut iso = 0.0;
                let mut outer = Matrix::<D>::zeros();
                for s in self.slots(m) {
                    let l = self.neighbor[s] as usize;
                    let (g, lame, v) = (&self.reverse_grad[s], &self.lame[l], self.volume[l]);
                    let c = self.rotation[l] * g;
                    iso += v * lame.mu * g.norm_squared();
                    outer.ger(v * (lame.mu + lame.lambda), &c, &c, 1.0);
                }
                let (b, lame, vm) = (&self.grad_sum[m], &self.lame[m], self.volume[m]);
                let c = self.rotation[m] * b;
                iso = lame.mu * b.norm_squared() + iso * vm;
                outer *= vm;
                outer.ger(lame.mu + lame.lambda, &c, &c, 1.0);
                *o -= (Matrix::<D>::identity() * iso + outer) * vm
                    + Matrix::<D>::identity() * self.hourglass_diagonal[m];
            });
    }
}

/// The elastic term of Eq. 23 over the elastic particles, unknowns `offset..offset + n` of the coupled system
/// (after the fluid's): implicit part `Δt K`, right-hand side `f(x^n)` from the last [`ElasticSolid::update`].
/// Rows of `held` particles (pinned by the scene) are left out: their velocity is prescribed.
pub struct ElasticTerm<'a, const D: usize> {
    /// The elastic particles.
    pub solid: &'a ElasticSolid<D>,
    /// The forces `f(x^n)`.
    pub forces: &'a [Vector<D>],
    /// Particles whose velocity is prescribed (their rows are left out).
    pub held: &'a [bool],
    /// Index of the first elastic unknown.
    pub offset: usize,
    /// Time step.
    pub dt: Real,
}

impl<const D: usize> ElasticTerm<'_, D> {
    fn rows(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.held.len()
    }
}

impl<const D: usize> VelocityTerm<D> for ElasticTerm<'_, D> {
    fn name(&self) -> &'static str {
        "elasticity"
    }

    fn add_product(&self, v: &[Vector<D>], out: &mut [Vector<D>]) {
        let dt = self.dt;
        self.solid
            .apply_stiffness(&v[self.rows()], &mut out[self.rows()], |m, kv, o| {
                if !self.held[m] {
                    *o += kv * dt
                }
            });
    }

    fn add_diagonal(&self, diag: &mut [Matrix<D>]) {
        let mut k = vec![Matrix::<D>::zeros(); self.held.len()];
        self.solid.add_stiffness_diagonal(&mut k);
        diag[self.rows()]
            .par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .zip(k)
            .for_each(|(d, b)| *d += b * self.dt);
    }

    fn add_rhs(&self, rhs: &mut [Vector<D>]) {
        rhs[self.rows()]
            .par_iter_mut()
            .with_min_len(MIN_PARALLEL_LEN)
            .zip(self.forces)
            .zip(self.held)
            .for_each(|((b, f), &held)| {
                if !held {
                    *b += *f
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of `n^D` particles on the lattice of spacing `2r`, volumes `(2r)^D`.
    fn block<const D: usize>(n: usize, r: Real) -> (Vec<Vector<D>>, Vec<Real>) {
        let mut x = Vec::new();
        let total = n.pow(D as u32);
        for c in 0..total {
            let mut p = Vector::<D>::zeros();
            let mut rem = c;
            for d in 0..D {
                p[d] = (rem % n) as Real * 2.0 * r;
                rem /= n;
            }
            x.push(p);
        }
        let v = vec![(2.0 * r).powi(D as i32); total];
        (x, v)
    }

    fn solid<const D: usize>(x: &[Vector<D>], v: &[Real], lame: Lame) -> ElasticSolid<D> {
        let r = 0.01;
        ElasticSolid::new(
            x,
            v,
            &vec![lame; x.len()],
            &vec![0; x.len()],
            &CubicSpline::<D>::for_particle_radius(r),
        )
    }

    fn rotation<const D: usize>(angle: Real) -> Matrix<D> {
        let mut r = Matrix::<D>::identity();
        let (s, c) = angle.sin_cos();
        r[(0, 0)] = c;
        r[(0, 1)] = -s;
        r[(1, 0)] = s;
        r[(1, 1)] = c;
        if D == 3 {
            // Then about the first axis, so that the 3D rotation is not planar.
            let mut q = Matrix::<D>::identity();
            q[(1, 1)] = c;
            q[(1, 2)] = -s;
            q[(2, 1)] = s;
            q[(2, 2)] = c;
            r = q * r;
        }
        r
    }

    fn pseudo_random(k: usize, d: usize) -> Real {
        ((k * 7919 + d * 104729) as Real * 0.618_033_988_7).fract() - 0.5
    }

    fn rigid_motion_gives_no_stress_and_no_force<const D: usize>() {
        let lame = Lame::from_young_poisson(1e6, 0.3);
        let (x0, v) = block::<D>(6, 0.01);
        let mut s = solid(&x0, &v, lame);
        let r = rotation::<D>(0.7);
        let shift = Vector::<D>::from_element(0.3);
        let x: Vec<Vector<D>> = x0.iter().map(|p| r * p + shift).collect();
        s.update(&x);
        let mut f = vec![Vector::<D>::zeros(); x.len()];
        s.forces(&mut f);
        // Scale: the force a strain of 1 would give, E V / (2r).
        let scale = 1e6 * v[0] / 0.02;
        for (k, fk) in f.iter().enumerate() {
            assert!(s.stress(k).norm() < 1e-6 * 1e6, "stress {}", s.stress(k));
            assert!(fk.norm() < 1e-9 * scale, "force {fk}");
        }
    }

    #[test]
    fn rigid_motion_gives_no_stress_and_no_force_2d_3d() {
        rigid_motion_gives_no_stress_and_no_force::<2>();
        rigid_motion_gives_no_stress_and_no_force::<3>();
    }

    fn uniform_stretch_gives_hookes_stress_everywhere<const D: usize>() {
        let lame = Lame::from_young_poisson(2e5, 0.25);
        let (x0, v) = block::<D>(5, 0.01);
        let mut s = solid(&x0, &v, lame);
        let e = 1e-3;
        let x: Vec<Vector<D>> = x0.iter().map(|p| p * (1.0 + e)).collect();
        s.update(&x);
        // σ = (2μ + Dλ) e I for ε = e I, at every particle (the corrected gradients are exact for affine maps).
        let expected = (2.0 * lame.mu + D as Real * lame.lambda) * e;
        for k in 0..x.len() {
            let p = s.stress(k);
            for i in 0..D {
                assert!((p[(i, i)] / expected - 1.0).abs() < 1e-9, "{p}");
            }
        }
    }

    #[test]
    fn uniform_stretch_gives_hookes_stress_everywhere_2d_3d() {
        uniform_stretch_gives_hookes_stress_everywhere::<2>();
        uniform_stretch_gives_hookes_stress_everywhere::<3>();
    }

    fn deformed<const D: usize>(x0: &[Vector<D>], amplitude: Real) -> Vec<Vector<D>> {
        let r = rotation::<D>(0.3);
        x0.iter()
            .enumerate()
            .map(|(k, p)| r * p + Vector::<D>::from_fn(|d, _| amplitude * pseudo_random(k, d)))
            .collect()
    }

    fn forces_conserve_momentum<const D: usize>() {
        let lame = Lame::from_young_poisson(1e6, 0.3);
        let (x0, v) = block::<D>(5, 0.01);
        let mut s = solid(&x0, &v, lame);
        let x = deformed(&x0, 2e-3);
        s.update(&x);
        let mut f = vec![Vector::<D>::zeros(); x.len()];
        s.forces(&mut f);
        let total: Vector<D> = f.iter().sum();
        let scale: Real = f.iter().map(|g| g.norm()).sum();
        assert!(scale > 0.0);
        assert!(total.norm() < 1e-10 * scale, "net force {total}");
        // Angular momentum: Σ x ∧ f = 0 (the antisymmetric part of Σ x fᵀ).
        let mut torque = Matrix::<D>::zeros();
        for (p, g) in x.iter().zip(&f) {
            torque += p * g.transpose() - g * p.transpose();
        }
        let lever: Real = x.iter().map(|p| p.norm()).fold(0.0, Real::max);
        assert!(torque.norm() < 1e-8 * scale * lever, "net torque {torque}");
    }

    #[test]
    fn elastic_forces_conserve_linear_and_angular_momentum_2d_3d() {
        forces_conserve_momentum::<2>();
        forces_conserve_momentum::<3>();
    }

    fn stiffness_is_the_symmetric_derivative_of_the_force<const D: usize>(hourglass: Real) {
        let lame = Lame::from_young_poisson(1e6, 0.3);
        let (x0, v) = block::<D>(5, 0.01);
        let mut s = solid(&x0, &v, lame);
        s.set_hourglass(vec![hourglass; x0.len()]);
        let x = deformed(&x0, 1e-3);
        s.update(&x);
        let n = x.len();
        let u: Vec<Vector<D>> = (0..n)
            .map(|k| Vector::<D>::from_fn(|d, _| pseudo_random(k + 3, d)))
            .collect();
        let w: Vec<Vector<D>> = (0..n)
            .map(|k| Vector::<D>::from_fn(|d, _| pseudo_random(2 * k + 1, d + 1)))
            .collect();
        let mut ku = vec![Vector::<D>::zeros(); n];
        let mut kw = vec![Vector::<D>::zeros(); n];
        s.add_stiffness_product(&u, &mut ku);
        s.add_stiffness_product(&w, &mut kw);
        let dot =
            |a: &[Vector<D>], b: &[Vector<D>]| a.iter().zip(b).map(|(p, q)| p.dot(q)).sum::<Real>();
        let (wku, ukw) = (dot(&w, &ku), dot(&u, &kw));
        assert!(
            (wku - ukw).abs() < 1e-10 * wku.abs().max(ukw.abs()),
            "{wku} vs {ukw}"
        );
        assert!(
            dot(&u, &ku) < 0.0,
            "K must be negative definite on a non-rigid displacement"
        );
        // K u is the change of the force for a displacement u with the rotations held (exact: f is linear then).
        let mut f0 = vec![Vector::<D>::zeros(); n];
        s.forces(&mut f0);
        let h = 1e-6;
        let xh: Vec<Vector<D>> = x.iter().zip(&u).map(|(p, q)| p + q * h).collect();
        let held = s.clone();
        let stress: Vec<Matrix<D>> = (0..n)
            .map(|k| {
                let r = held.rotation[k];
                let rt_f = r.transpose() * held.deformation_gradient(k, &xh);
                r * lame.stress(&((rt_f + rt_f.transpose()) * 0.5 - Matrix::<D>::identity()))
            })
            .collect();
        // The force at x + h u from the reference forms (the stress divergence and the hourglass gradient, each
        // on its own), so that the fused operator behind `forces` and `add_stiffness_product` is checked too.
        let mut f1 = vec![Vector::<D>::zeros(); n];
        held.divergence(&stress, &mut f1);
        let mut g = vec![Vector::<D>::zeros(); n];
        held.hourglass_gradient(&xh, &held.deformation_gradients(&xh), &mut g);
        for (f, g) in f1.iter_mut().zip(&g) {
            *f -= g;
        }
        for k in 0..n {
            let fd = (f1[k] - f0[k]) / h;
            assert!(
                (fd - ku[k]).norm() < 1e-6 * ku[k].norm().max(1.0),
                "{fd} vs {}",
                ku[k]
            );
        }
        // The diagonal blocks are the product with a displacement of one particle alone.
        let mut diag = vec![Matrix::<D>::zeros(); n];
        s.add_stiffness_diagonal(&mut diag);
        for m in [0, n / 2, n - 1] {
            for c in 0..D {
                let mut e = vec![Vector::<D>::zeros(); n];
                e[m][c] = 1.0;
                let mut ke = vec![Vector::<D>::zeros(); n];
                s.add_stiffness_product(&e, &mut ke);
                let column = diag[m].column(c).into_owned();
                assert!(
                    (ke[m] - column).norm() < 1e-9 * column.norm(),
                    "{} vs {column}",
                    ke[m]
                );
            }
        }
    }

    #[test]
    fn stiffness_is_the_symmetric_derivative_of_the_force_2d_3d() {
        for hourglass in [0.0, 2.0] {
            stiffness_is_the_symmetric_derivative_of_the_force::<2>(hourglass);
            stiffness_is_the_symmetric_derivative_of_the_force::<3>(hourglass);
        }
    }

    fn hourglass_term_vanishes_on_affine_motion_and_is_the_energy_gradient<const D: usize>() {
        let lame = Lame::from_young_poisson(1e6, 0.3);
        let (x0, v) = block::<D>(5, 0.01);
        let mut s = solid(&x0, &v, lame);
        s.set_hourglass(vec![1.0; x0.len()]);
        let n = x0.len();
        // Affine (rotation, stretch and shear, translation): no hourglass energy or force.
        let a = rotation::<D>(0.4) * Matrix::<D>::from_fn(|i, j| if i == j { 1.1 } else { 0.05 });
        let x: Vec<Vector<D>> = x0
            .iter()
            .map(|p| a * p + Vector::<D>::repeat(0.3))
            .collect();
        let mut g = vec![Vector::<D>::zeros(); n];
        s.hourglass_gradient(&x, &s.deformation_gradients(&x), &mut g);
        let scale = 1e6 * v[0] / 0.02; // μ V / spacing, the force of a unit strain
        assert!(s.hourglass_energy(&x) < 1e-20 * scale);
        assert!(
            g.iter().all(|g| g.norm() < 1e-9 * scale),
            "affine motion feels {:?}",
            g[0]
        );
        // A non-affine displacement: the gradient is the derivative of the energy.
        let x = deformed(&x0, 1e-3);
        assert!(s.hourglass_energy(&x) > 0.0);
        s.hourglass_gradient(&x, &s.deformation_gradients(&x), &mut g);
        let h = 1e-7;
        for k in [0, n / 3, n - 1] {
            for d in 0..D {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k][d] += h;
                xm[k][d] -= h;
                let fd = (s.hourglass_energy(&xp) - s.hourglass_energy(&xm)) / (2.0 * h);
                assert!(
                    (fd - g[k][d]).abs() < 1e-6 * g[k].norm().max(1e-3 * scale),
                    "particle {k} axis {d}: {fd} vs {}",
                    g[k][d]
                );
            }
        }
    }

    #[test]
    fn hourglass_term_vanishes_on_affine_motion_and_is_the_energy_gradient_2d_3d() {
        hourglass_term_vanishes_on_affine_motion_and_is_the_energy_gradient::<2>();
        hourglass_term_vanishes_on_affine_motion_and_is_the_energy_gradient::<3>();
    }

    fn free_swelling_by_the_bloating_strain_is_stress_free<const D: usize>() {
        let lame = Lame::from_young_poisson(1e5, 0.3);
        let (x0, v) = block::<D>(5, 0.01);
        let mut s = solid(&x0, &v, lame);
        let beta = 0.02;
        s.set_response(vec![
            SaturationResponse {
                bloating: beta,
                ..Default::default()
            };
            x0.len()
        ]);
        // Half saturated: free swelling strain β S = 0.01 per axis.
        s.set_saturation(&vec![0.5; x0.len()]);
        let x: Vec<Vector<D>> = x0.iter().map(|p| p * (1.0 + 0.5 * beta)).collect();
        s.update(&x);
        for k in 0..x.len() {
            assert!(s.stress(k).norm() < 1e-9 * 1e5, "{}", s.stress(k));
        }
        // At the rest shape the same saturation pushes outwards: the bloating pressure β S (2μ + Dλ).
        s.update(&x0);
        let expected = -0.5 * beta * (2.0 * lame.mu + D as Real * lame.lambda);
        for k in 0..x.len() {
            assert!((s.stress(k)[(0, 0)] / expected - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn free_swelling_by_the_bloating_strain_is_stress_free_2d_3d() {
        free_swelling_by_the_bloating_strain_is_stress_free::<2>();
        free_swelling_by_the_bloating_strain_is_stress_free::<3>();
    }

    #[test]
    fn stiffness_follows_saturation_and_is_clamped() {
        let dry = Lame::from_young_poisson(1e5, 0.25);
        let soft = SaturationResponse {
            stiffness_change_mu: -0.5,
            stiffness_change_lambda: -2.0,
            ..Default::default()
        };
        let wet = soft.lame(&dry, 1.0);
        assert!((wet.mu / dry.mu - 0.5).abs() < 1e-12);
        assert!((wet.lambda / dry.lambda - SaturationResponse::MIN_STIFFNESS).abs() < 1e-12);
        assert_eq!(soft.lame(&dry, 0.0), dry);
        // Through the solid: a uniform stretch at S = 1 gives the softened Hooke stress.
        let (x0, v) = block::<2>(4, 0.01);
        let mut s = solid(&x0, &v, dry);
        s.set_response(vec![soft; x0.len()]);
        s.set_saturation(&vec![1.0; x0.len()]);
        let e = 1e-3;
        let x: Vec<Vector<2>> = x0.iter().map(|p| p * (1.0 + e)).collect();
        s.update(&x);
        let expected = (2.0 * wet.mu + 2.0 * wet.lambda) * e;
        assert!((s.stress(0)[(0, 0)] / expected - 1.0).abs() < 1e-9);
    }

    #[test]
    fn lame_parameters_of_steel_like_material() {
        let l = Lame::from_young_poisson(200e9, 0.3);
        assert!((l.mu / 76.923e9 - 1.0).abs() < 1e-4);
        assert!((l.lambda / 115.385e9 - 1.0).abs() < 1e-4);
    }
}
