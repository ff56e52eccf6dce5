//! Forward kinematics of the planar tree: positions, velocities and accelerations of
//! every body's origin (its proximal joint), CoM and toe; toe Jacobians J_i = dP_i/dq
//! and the Jdot_i qd terms (MODEL.md section 3).
//!
//! With `e(psi) = (cos psi, sin psi)` and `perp(v) = (-v_y, v_x)`:
//!
//! ```text
//! psi_b   = psi_parent + q_dof(b)            omega_b = omega_parent + qd_dof(b)
//! O_b     = O_parent + o_b e(psi_parent)     (o_b: joint offset on the parent's axis)
//! r_b     = O_b + c_b e(psi_b)               (CoM)
//! a_O_b   = a_O_parent + o_b (alpha_parent perp(e) - omega_parent^2 e)
//! ```
//! A point P of body b has Jacobian columns `e_x`, `e_y` for x_hB, y_hB and
//! `perp(P - O_a)` for the angle of every body `a` on the path root -> b.

use nalgebra::{SMatrix, SVector, Vector2};

use crate::model::{Model, NB, NQ, NTOE, PARENT, ROOT};

/// A planar vector.
pub type V2 = Vector2<f64>;
/// A vector of generalised coordinates (or velocities, accelerations, forces).
pub type VecQ = SVector<f64, NQ>;
/// A 12 x 12 matrix (the mass matrix).
pub type MatQ = SMatrix<f64, NQ, NQ>;
/// A 2 x 12 point Jacobian.
pub type Jac2 = SMatrix<f64, 2, NQ>;

/// `e(psi) = (cos psi, sin psi)`.
#[inline]
pub fn e(psi: f64) -> V2 {
    let (s, c) = crate::trig::sin_cos(psi);
    V2::new(c, s)
}

/// Rotation by +90 degrees: `perp(v) = (-v_y, v_x)`; `perp(r) * omega` is the velocity of a point at r.
#[inline]
pub fn perp(v: V2) -> V2 {
    V2::new(-v.y, v.x)
}

/// The planar cross product `a x b = a_x b_y - a_y b_x` (a scalar: the z component).
#[inline]
pub fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Kinematic state of every body. Positions are filled by [`Kinematics::update_positions`],
/// velocities by [`Kinematics::update_velocities`], accelerations by
/// [`Kinematics::update_accelerations`] (each needs the one before).
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    /// Absolute angle of each body.
    pub psi: [f64; NB],
    /// `e(psi)` of each body.
    pub axis: [V2; NB],
    /// Origin (proximal joint) of each body.
    pub origin: [V2; NB],
    /// CoM of each body.
    pub com: [V2; NB],
    /// Toe positions (FL, FR, BL, BR).
    pub toe: [V2; NTOE],
    /// Angular velocity of each body.
    pub omega: [f64; NB],
    /// Velocity of each body's origin.
    pub v_origin: [V2; NB],
    /// Velocity of each body's CoM.
    pub v_com: [V2; NB],
    /// Toe velocities.
    pub v_toe: [V2; NTOE],
    /// Angular acceleration of each body.
    pub alpha: [f64; NB],
    /// Acceleration of each body's origin.
    pub a_origin: [V2; NB],
    /// Acceleration of each body's CoM.
    pub a_com: [V2; NB],
    /// Toe accelerations (with `qdd = 0` these are the Jdot qd terms).
    pub a_toe: [V2; NTOE],
    /// The spine's rate `qd_3` (the spine damper's velocity, [`Model`]'s `c_s`).
    pub spine_rate: f64,
}

impl Default for Kinematics {
    fn default() -> Self {
        let z = V2::zeros();
        Kinematics {
            psi: [0.0; NB],
            axis: [z; NB],
            origin: [z; NB],
            com: [z; NB],
            toe: [z; NTOE],
            omega: [0.0; NB],
            v_origin: [z; NB],
            v_com: [z; NB],
            v_toe: [z; NTOE],
            alpha: [0.0; NB],
            a_origin: [z; NB],
            a_com: [z; NB],
            a_toe: [z; NTOE],
            spine_rate: 0.0,
        }
    }
}

impl Kinematics {
    /// Kinematics at `q` (positions only).
    pub fn at(model: &Model, q: &VecQ) -> Self {
        let mut k = Self::default();
        k.update_positions(model, q);
        k
    }

    /// Kinematics at `(q, qd)` (positions and velocities).
    pub fn at_velocity(model: &Model, q: &VecQ, qd: &VecQ) -> Self {
        let mut k = Self::at(model, q);
        k.update_velocities(model, qd);
        k
    }

    /// Fill angles, origins, CoMs and toes.
    #[inline]
    pub fn update_positions(&mut self, model: &Model, q: &VecQ) {
        // Angles first (additions only), then all sines and cosines in one
        // branch-free, vectorisable pass, then the points.
        for b in 0..NB {
            let p = PARENT[b];
            self.psi[b] = if p == ROOT {
                q[2]
            } else {
                self.psi[p] + q[Model::dof_of_body(b)]
            };
        }
        let mut sn = [0.0; NB];
        let mut cs = [0.0; NB];
        crate::trig::sin_cos_array(&self.psi, &mut sn, &mut cs);
        for b in 0..NB {
            let p = PARENT[b];
            let (ox, oy) = if p == ROOT {
                (q[0], q[1])
            } else {
                let o = model.joint_offset[b];
                (self.origin[p].x + o * cs[p], self.origin[p].y + o * sn[p])
            };
            self.axis[b] = V2::new(cs[b], sn[b]);
            self.origin[b] = V2::new(ox, oy);
            let c = model.com_offset[b];
            self.com[b] = V2::new(ox + c * cs[b], oy + c * sn[b]);
        }
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let l = model.toe_offset[t];
            self.toe[t] = V2::new(self.origin[b].x + l * cs[b], self.origin[b].y + l * sn[b]);
        }
    }

    /// Fill angular velocities and point velocities (positions must be current).
    #[inline]
    pub fn update_velocities(&mut self, model: &Model, qd: &VecQ) {
        self.spine_rate = qd[3];
        for b in 0..NB {
            let p = PARENT[b];
            let (vx, vy) = if p == ROOT {
                self.omega[b] = qd[2];
                (qd[0], qd[1])
            } else {
                self.omega[b] = self.omega[p] + qd[Model::dof_of_body(b)];
                let ow = model.joint_offset[b] * self.omega[p];
                // perp(axis) = (-sin, cos)
                (
                    self.v_origin[p].x - ow * self.axis[p].y,
                    self.v_origin[p].y + ow * self.axis[p].x,
                )
            };
            self.v_origin[b] = V2::new(vx, vy);
            let cw = model.com_offset[b] * self.omega[b];
            self.v_com[b] = V2::new(vx - cw * self.axis[b].y, vy + cw * self.axis[b].x);
        }
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let lw = model.toe_offset[t] * self.omega[b];
            self.v_toe[t] = V2::new(
                self.v_origin[b].x - lw * self.axis[b].y,
                self.v_origin[b].y + lw * self.axis[b].x,
            );
        }
    }

    /// Fill accelerations for `qdd` (velocities must be current). With `qdd = 0` the
    /// toe accelerations are `Jdot_i qd`.
    #[inline]
    pub fn update_accelerations(&mut self, model: &Model, qdd: &VecQ) {
        for b in 0..NB {
            let p = PARENT[b];
            let (ax, ay) = if p == ROOT {
                self.alpha[b] = qdd[2];
                (qdd[0], qdd[1])
            } else {
                self.alpha[b] = self.alpha[p] + qdd[Model::dof_of_body(b)];
                let (px, py) = point_acc(
                    self.axis[p],
                    self.omega[p],
                    self.alpha[p],
                    model.joint_offset[b],
                );
                (self.a_origin[p].x + px, self.a_origin[p].y + py)
            };
            self.a_origin[b] = V2::new(ax, ay);
            let (cx, cy) = point_acc(
                self.axis[b],
                self.omega[b],
                self.alpha[b],
                model.com_offset[b],
            );
            self.a_com[b] = V2::new(ax + cx, ay + cy);
        }
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let (tx, ty) = point_acc(
                self.axis[b],
                self.omega[b],
                self.alpha[b],
                model.toe_offset[t],
            );
            self.a_toe[t] = V2::new(self.a_origin[b].x + tx, self.a_origin[b].y + ty);
        }
    }

    /// [`Kinematics::update_accelerations`] for `qdd = 0`: the velocity-product
    /// accelerations (`alpha = 0`, only the `-omega^2` terms), which give `C(q, qd)` and the
    /// toes' `Jdot_i qd`. The same numbers as the general update, with less work.
    #[inline]
    #[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
    pub fn update_velocity_product_accelerations(&mut self, model: &Model) {
        for b in 0..NB {
            let p = PARENT[b];
            self.alpha[b] = 0.0;
            let (ax, ay) = if p == ROOT {
                (0.0, 0.0)
            } else {
                let k = model.joint_offset[b] * self.omega[p] * self.omega[p];
                (
                    self.a_origin[p].x - k * self.axis[p].x,
                    self.a_origin[p].y - k * self.axis[p].y,
                )
            };
            self.a_origin[b] = V2::new(ax, ay);
            let k = model.com_offset[b] * self.omega[b] * self.omega[b];
            self.a_com[b] = V2::new(ax - k * self.axis[b].x, ay - k * self.axis[b].y);
        }
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let k = model.toe_offset[t] * self.omega[b] * self.omega[b];
            self.a_toe[t] = V2::new(
                self.a_origin[b].x - k * self.axis[b].x,
                self.a_origin[b].y - k * self.axis[b].y,
            );
        }
    }

    /// Jacobian (2 x 12) of a point `p` rigidly attached to body `b`.
    pub fn point_jacobian(&self, model: &Model, b: usize, p: V2) -> Jac2 {
        let mut j = Jac2::zeros();
        j[(0, 0)] = 1.0;
        j[(1, 1)] = 1.0;
        let mut mask = model.ancestors[b];
        while mask != 0 {
            let a = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let col = perp(p - self.origin[a]);
            let d = Model::dof_of_body(a);
            j[(0, d)] = col.x;
            j[(1, d)] = col.y;
        }
        j
    }

    /// Toe Jacobian J_i = dP_i/dq (2 x 12), toe order FL, FR, BL, BR.
    pub fn toe_jacobian(&self, model: &Model, toe: usize) -> Jac2 {
        self.point_jacobian(model, model.toe_body[toe], self.toe[toe])
    }

    /// Trunk CoM r_c of eq. 1 (rear and front trunk only).
    pub fn trunk_com(&self, model: &Model) -> V2 {
        weighted(model, &self.com, 0b11)
    }

    /// Trunk CoM velocity (velocities must be current).
    pub fn trunk_com_velocity(&self, model: &Model) -> V2 {
        weighted(model, &self.v_com, 0b11)
    }

    /// Whole-robot CoM (legs included).
    pub fn com(&self, model: &Model) -> V2 {
        weighted(model, &self.com, (1 << NB) - 1)
    }

    /// Whole-robot CoM velocity.
    pub fn com_velocity(&self, model: &Model) -> V2 {
        weighted(model, &self.v_com, (1 << NB) - 1)
    }

    /// Whole-robot CoM acceleration (accelerations must be current).
    pub fn com_acceleration(&self, model: &Model) -> V2 {
        weighted(model, &self.a_com, (1 << NB) - 1)
    }
}

/// Acceleration, relative to the body's origin, of the point at distance `d` along
/// `axis` of a body turning at (omega, alpha): `d (alpha perp(axis) - omega^2 axis)`.
#[inline]
fn point_acc(axis: V2, omega: f64, alpha: f64, d: f64) -> (f64, f64) {
    let (c, s) = (axis.x, axis.y);
    let w2 = omega * omega;
    (d * (-alpha * s - w2 * c), d * (alpha * c - w2 * s))
}

/// Mass-weighted mean of `x` over the bodies in `mask`.
fn weighted(model: &Model, x: &[V2; NB], mask: u16) -> V2 {
    let mut s = V2::zeros();
    let mut m = 0.0;
    for (b, xb) in x.iter().enumerate() {
        if mask & (1 << b) != 0 {
            s += model.mass[b] * xb;
            m += model.mass[b];
        }
    }
    s / m
}
