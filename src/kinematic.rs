//! Kinematic boundaries: walls that move along a prescribed path (a plate that squeezes a sponge).
//!
//! A `moving_box` of the scene is sampled like a static obstacle where its path puts it at `t = 0`; its samples
//! keep the Akinci volumes of that placement and move rigidly with the path's offset `o(t)` (piecewise linear,
//! see [`MovingBox::offset`]). In a step `[t, t + Δt]` the samples sit at `X + o(t)` and move with the step's
//! mean velocity `(o(t + Δt) − o(t)) / Δt`, which enters the pressure solve's density change (Eq. 6, walls as
//! moving boundary samples), so the fluid is pushed by the plate without penetrating it. Porous bodies meet the
//! plate through the contact of [`crate::bodies::ContactWall`] at its end-of-step position and velocity.
//!
//! The volumes are not recomputed as the plate moves: a plate brought within `H` of another wall samples the
//! joint wall slightly too densely there (the Akinci volumes of two separate walls), which is the usual choice for
//! moving boundaries (SPlisHSPlasH does the same for kinematic bodies unless asked to recompute).

use crate::math::{vector_from_slice, Real, Vector};
use crate::scene::MovingBox;
use std::ops::Range;

/// The samples of one moving box.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct MovingWall<const D: usize> {
    /// Index of the wall in the scene's `boundaries`.
    pub wall: usize,
    /// Its samples in the boundary particles.
    pub range: Range<usize>,
    /// Sample positions at offset zero.
    rest: Vec<Vector<D>>,
    /// The box and its path.
    shape: MovingBox,
}

impl<const D: usize> MovingWall<D> {
    /// The moving box `shape` (scene wall `wall`) whose samples at `t = 0` are `positions[range]`.
    pub fn new(
        wall: usize,
        shape: MovingBox,
        range: Range<usize>,
        positions: &[Vector<D>],
    ) -> Self {
        let o0 = offset::<D>(&shape, 0.0);
        Self {
            wall,
            rest: positions[range.clone()].iter().map(|x| x - o0).collect(),
            range,
            shape,
        }
    }

    /// Places the samples for the step `[t, t + dt]`: positions at `t`, velocity the step's mean.
    pub fn place(
        &self,
        t: Real,
        dt: Real,
        positions: &mut [Vector<D>],
        velocities: &mut [Vector<D>],
    ) {
        let (a, b) = (
            offset::<D>(&self.shape, t),
            offset::<D>(&self.shape, t + dt),
        );
        let u = (b - a) / dt;
        for (k, x0) in self.range.clone().zip(&self.rest) {
            positions[k] = x0 + a;
            velocities[k] = u;
        }
    }

    /// The sample positions at time `t`.
    pub fn positions_at(&self, t: Real) -> Vec<Vector<D>> {
        let o = offset::<D>(&self.shape, t);
        self.rest.iter().map(|x| x + o).collect()
    }

    /// The box's offset at time `t`.
    pub fn offset(&self, t: Real) -> Vector<D> {
        offset::<D>(&self.shape, t)
    }
}

fn offset<const D: usize>(shape: &MovingBox, t: Real) -> Vector<D> {
    vector_from_slice::<D>(&shape.offset(t)).expect("validated: D components")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Keyframe;

    fn plate() -> MovingBox {
        MovingBox {
            min: vec![0.0, 1.0],
            max: vec![1.0, 1.1],
            path: vec![
                Keyframe {
                    time: 1.0,
                    offset: vec![0.0, 0.0],
                },
                Keyframe {
                    time: 3.0,
                    offset: vec![0.0, -0.5],
                },
            ],
        }
    }

    #[test]
    fn the_path_is_held_before_and_after_and_linear_between_keyframes() {
        let p = plate();
        assert_eq!(p.offset(0.0), vec![0.0, 0.0]);
        assert_eq!(p.offset(2.0), vec![0.0, -0.25]);
        assert_eq!(p.offset(5.0), vec![0.0, -0.5]);
        assert_eq!(p.at(3.0).min, vec![0.0, 0.5]);
    }

    #[test]
    fn samples_move_rigidly_with_the_mean_velocity_of_the_step() {
        let x = vec![Vector::<2>::new(0.5, 1.05), Vector::<2>::new(0.2, 1.0)];
        let wall = MovingWall::<2>::new(0, plate(), 0..2, &x);
        let (mut pos, mut vel) = (x.clone(), vec![Vector::<2>::zeros(); 2]);
        // A step across the first keyframe: half of it moves at 0.25 m/s.
        wall.place(0.9, 0.2, &mut pos, &mut vel);
        assert_eq!(pos, x);
        assert!((vel[0][1] + 0.125).abs() < 1e-12 && vel[1][0] == 0.0);
        wall.place(2.0, 0.1, &mut pos, &mut vel);
        assert!((pos[1][1] - 0.75).abs() < 1e-12 && (vel[1][1] + 0.25).abs() < 1e-12);
    }
}
