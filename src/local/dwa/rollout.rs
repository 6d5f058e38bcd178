//! The trajectory rollout of the unicycle model: one yaw rate's polyline at unit speed
//! (every speed of that yaw rate rolls out the same polyline, scaled by its speed), and every
//! trajectory's poses stored by step for the moving-obstacle pass.

use crate::geom::{Real, Vector2};

/// Rolls out yaw rate `w_radps` from the unit heading `heading` over `steps` steps of `dt_s`
/// at unit speed into `unit` (positions relative to the robot, metres per m/s, by step), and
/// returns the unit heading at its end. The heading before each step depends on the yaw rate
/// alone, so one polyline serves every speed.
pub(super) fn roll_out_unit(
    heading: Vector2,
    w_radps: Real,
    dt_s: Real,
    steps: usize,
    unit: &mut Vec<[Real; 2]>,
) -> Vector2 {
    let dt = dt_s;
    let (cw, sw) = ((w_radps * dt).cos(), (w_radps * dt).sin());
    let (mut c, mut s) = (heading.x, heading.y);
    let (mut ux, mut uy) = (0.0, 0.0);
    unit.clear();
    for _ in 0..steps {
        ux += c * dt;
        uy += s * dt;
        unit.push([ux, uy]);
        (c, s) = (c * cw - s * sw, s * cw + c * sw);
    }
    Vector2::new(c, s)
}

/// Every trajectory's poses relative to the robot, step by step (`f32`, so the moving-obstacle
/// pass runs over all trajectories of a step at once, vectorised).
#[derive(Clone, Debug, Default)]
pub(super) struct PosesByStep {
    /// x of trajectory i at step k at `k * n + i`, metres.
    xs: Vec<f32>,
    /// y, likewise.
    ys: Vec<f32>,
    /// Trajectories.
    n: usize,
}

impl PosesByStep {
    /// Room for `n` trajectories of `steps` steps when `store` (else none is stored this
    /// step); the old contents stay, as `Self::store` overwrites every element.
    pub(super) fn reset(&mut self, n: usize, steps: usize, store: bool) {
        self.n = n;
        if store {
            self.xs.resize(n * steps, 0.0);
            self.ys.resize(n * steps, 0.0);
        }
    }

    /// Stores the trajectories of one yaw rate, the polyline `unit` scaled by each of the
    /// speeds `vs`, as trajectories `first..first + vs.len()`.
    pub(super) fn store(&mut self, unit: &[[Real; 2]], vs: &[Real], first: usize) {
        let (n, nv) = (self.n, vs.len());
        for (k, &[ux, uy]) in unit.iter().enumerate() {
            let (xk, yk) = (&mut self.xs[k * n + first..][..nv], &mut self.ys[k * n + first..][..nv]);
            for ((x, y), &v) in xk.iter_mut().zip(yk.iter_mut()).zip(vs) {
                (*x, *y) = ((v * ux) as f32, (v * uy) as f32);
            }
        }
    }

    /// The trajectories' x and y at step `k`.
    pub(super) fn step(&self, k: usize) -> (&[f32], &[f32]) {
        let n = self.n;
        (&self.xs[k * n..(k + 1) * n], &self.ys[k * n..(k + 1) * n])
    }

    /// Trajectories.
    pub(super) fn len(&self) -> usize {
        self.n
    }
}
