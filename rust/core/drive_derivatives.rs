//! Derivatives of what drives a simulated phase besides the dynamics: the whole-robot
//! CoM and its velocity in tangent numbers (the feedback of the toe-force law,
//! [`crate::force_control`]), the partial derivatives of the law's desired force in time
//! and in its own numbers, and the weights of a tabulated joint path's knots (a cubic
//! Hermite table, [`crate::constraints::HermiteTable`]) in the path and its first three
//! time derivatives. [`crate::sensitivity`] combines them with the KKT derivatives of
//! [`crate::constrained_dynamics_derivatives`]; docs/derivatives.md writes the equations out.

use crate::constraints::HermiteTable;
use crate::force_control::ToeForceLaw;
use crate::inverse_dynamics_derivatives::TangentModel;
use crate::kinematics::V2;
use crate::model::{Model, NB, NQ, PARENT, ROOT};
use crate::tangent::Tangent;

type T<const N: usize> = Tangent<N>;

/// The whole-robot CoM `r_G = sum m_b r_b / m` and its velocity `v_G` at `(q, qd)` in
/// tangent numbers (the same sums as [`crate::kinematics::Kinematics::com`] and
/// [`crate::kinematics::Kinematics::com_velocity`]).
pub fn com_tangent<const N: usize>(
    p: &TangentModel<N>,
    q: &[T<N>; NQ],
    qd: &[T<N>; NQ],
) -> ([T<N>; 2], [T<N>; 2]) {
    let z = T::<N>::constant(0.0);
    let (mut psi, mut cs, mut sn) = ([z; NB], [z; NB], [z; NB]);
    let (mut ox, mut oy, mut omega, mut vx, mut vy) = ([z; NB], [z; NB], [z; NB], [z; NB], [z; NB]);
    let (mut r, mut v, mut m) = ([z; 2], [z; 2], z);
    for b in 0..NB {
        let par = PARENT[b];
        let k = Model::dof_of_body(b);
        if par == ROOT {
            psi[b] = q[2];
            ox[b] = q[0];
            oy[b] = q[1];
            omega[b] = qd[2];
            vx[b] = qd[0];
            vy[b] = qd[1];
        } else {
            psi[b] = psi[par] + q[k];
            let o = p.joint_offset[b];
            ox[b] = ox[par] + o * cs[par];
            oy[b] = oy[par] + o * sn[par];
            omega[b] = omega[par] + qd[k];
            let ow = o * omega[par];
            vx[b] = vx[par] - ow * sn[par];
            vy[b] = vy[par] + ow * cs[par];
        }
        let (s, c) = psi[b].sin_cos();
        sn[b] = s;
        cs[b] = c;
        let (cb, mb) = (p.com_offset[b], p.mass[b]);
        let cw = cb * omega[b];
        r[0] += mb * (ox[b] + cb * c);
        r[1] += mb * (oy[b] + cb * s);
        v[0] += mb * (vx[b] - cw * s);
        v[1] += mb * (vy[b] + cw * c);
        m += mb;
    }
    let inv = m.recip();
    ([r[0] * inv, r[1] * inv], [v[0] * inv, v[1] * inv])
}

/// Number of the toe-force law's own directions: its force series' sine and cosine
/// coefficients (x, y of each harmonic), the reference's start CoM `r0` and velocity
/// `v0`, and the gains `k_p`, `k_d`.
pub fn law_directions(law: &ToeForceLaw) -> usize {
    let f = &law.reference().force;
    2 * (f.sin().len() + f.cos().len()) + 6
}

/// The partial derivatives of the law's desired total force
/// `lambda_des = lambda(t) + m (k_p (r_ref(t) - r_G) + k_d (v_ref(t) - v_G))` at time `t`
/// and CoM `(r, v)`: along `t` (state fixed) and along each of the
/// [`law_directions`] (in their order). The state's share, `-m (k_p dr_G + k_d dv_G)`,
/// is the caller's.
pub fn desired_force_partials(law: &ToeForceLaw, t: f64, r: V2, v: V2) -> (V2, Vec<V2>) {
    let rf = law.reference();
    let (kp, kd) = law.gains();
    let m = rf.mass;
    let (f, r_ref, v_ref) = rf.eval(t);
    let series = &rf.force;
    let w0 = series.omega();
    // lambda'(t)
    let mut rate = V2::zeros();
    let mut out = Vec::with_capacity(law_directions(law));
    let mut sin_cols = Vec::with_capacity(series.sin().len());
    for (k, a) in series.sin().iter().enumerate() {
        let w = (k + 1) as f64 * w0;
        let (s, c) = (w * t).sin_cos();
        rate += a * (w * c);
        sin_cols.push(s + kp * (t / w - s / (w * w)) + kd * ((1.0 - c) / w));
    }
    let mut cos_cols = Vec::with_capacity(series.cos().len());
    for (k, b) in series.cos().iter().enumerate() {
        let w = (k + 1) as f64 * w0;
        let (s, c) = (w * t).sin_cos();
        rate -= b * (w * s);
        cos_cols.push(c + kp * ((1.0 - c) / (w * w)) + kd * (s / w));
    }
    for x in sin_cols.iter().chain(cos_cols.iter()) {
        out.push(V2::new(*x, 0.0));
        out.push(V2::new(0.0, *x));
    }
    for x in [m * kp, m * (kp * t + kd)] {
        out.push(V2::new(x, 0.0));
        out.push(V2::new(0.0, x));
    }
    out.push((r_ref - r) * m);
    out.push((v_ref - v) * m);
    let a_ref = f / m - V2::new(0.0, rf.g);
    let dt = rate + (v_ref * kp + a_ref * kd) * m;
    (dt, out)
}

/// `d lambda_des / d omega` at time `t` (state fixed): the law's desired force
/// `lambda(t) + m (k_p (r_ref(t) - r_G) + k_d (v_ref(t) - v_G))` along the base frequency
/// of its series, every harmonic `n omega` and the reference's integrals
/// (`r_ref = r0 + v0 t + int int lambda / m - g t^2 / 2`, `v_ref = v0 + int lambda / m - g t`)
/// moving with it. Harmonic `n` (`w = n omega`) contributes `n` times, for a sine
/// coefficient `a`, `a t cos wt + k_p a (2 sin wt / w^3 - t (1 + cos wt) / w^2)
/// + k_d a (t sin wt / w - (1 - cos wt) / w^2)`, and for a cosine coefficient `b`,
/// `-b t sin wt + k_p b (t sin wt / w^2 - 2 (1 - cos wt) / w^3) + k_d b (t cos wt / w - sin wt / w^2)`.
pub fn desired_force_omega(law: &ToeForceLaw, t: f64) -> V2 {
    let series = &law.reference().force;
    let (kp, kd) = law.gains();
    let w0 = series.omega();
    let mut out = V2::zeros();
    for (k, a) in series.sin().iter().enumerate() {
        let n = (k + 1) as f64;
        let w = n * w0;
        let (s, c) = (w * t).sin_cos();
        let (w2, w3) = (w * w, w * w * w);
        let f = t * c;
        let f1 = t * s / w - (1.0 - c) / w2;
        let f2 = 2.0 * s / w3 - t * (1.0 + c) / w2;
        out += a * (n * (f + kp * f2 + kd * f1));
    }
    for (k, b) in series.cos().iter().enumerate() {
        let n = (k + 1) as f64;
        let w = n * w0;
        let (s, c) = (w * t).sin_cos();
        let (w2, w3) = (w * w, w * w * w);
        let f = -t * s;
        let f1 = t * c / w - s / w2;
        let f2 = t * s / w2 - 2.0 * (1.0 - c) / w3;
        out += b * (n * (f + kp * f2 + kd * f1));
    }
    out
}

/// A knot value of a table: `(index, is_rate)` (an angle `y[index]` or a rate
/// `yd[index]`) and its weights in `(theta, theta', theta'', theta''')`.
pub type KnotWeight = (usize, bool, [f64; 4]);

/// The weights of the knot values of `tab` in the path and its first three time
/// derivatives at time `s`, on the cubic (or the straight continuation outside the
/// table) that [`HermiteTable::eval`] evaluates there. The path is linear in its knot
/// values, so `theta(s) = sum w_0 value` and likewise for the derivatives; the third
/// derivative of a cubic is constant on its interval (0 outside the table).
pub fn hermite_weights(tab: &HermiteTable, s: f64) -> [KnotWeight; 4] {
    let (t, _, _) = tab.knots();
    let n = t.len();
    let none = (0, false, [0.0; 4]);
    if s < t[0] {
        return [
            (0, false, [1.0, 0.0, 0.0, 0.0]),
            (0, true, [s - t[0], 1.0, 0.0, 0.0]),
            none,
            none,
        ];
    }
    if s > t[n - 1] {
        return [
            (n - 1, false, [1.0, 0.0, 0.0, 0.0]),
            (n - 1, true, [s - t[n - 1], 1.0, 0.0, 0.0]),
            none,
            none,
        ];
    }
    let k = t
        .partition_point(|&tk| tk <= s)
        .saturating_sub(1)
        .min(n - 2);
    let h = t[k + 1] - t[k];
    let x = (s - t[k]) / h;
    let (x2, x3) = (x * x, x * x * x);
    let (h2, h3) = (h * h, h * h * h);
    [
        (
            k,
            false,
            [
                2.0 * x3 - 3.0 * x2 + 1.0,
                (6.0 * x2 - 6.0 * x) / h,
                (12.0 * x - 6.0) / h2,
                12.0 / h3,
            ],
        ),
        (
            k,
            true,
            [
                (x3 - 2.0 * x2 + x) * h,
                3.0 * x2 - 4.0 * x + 1.0,
                (6.0 * x - 4.0) / h,
                6.0 / h2,
            ],
        ),
        (
            k + 1,
            false,
            [
                -2.0 * x3 + 3.0 * x2,
                (-6.0 * x2 + 6.0 * x) / h,
                (-12.0 * x + 6.0) / h2,
                -12.0 / h3,
            ],
        ),
        (
            k + 1,
            true,
            [
                (x3 - x2) * h,
                3.0 * x2 - 2.0 * x,
                (6.0 * x - 2.0) / h,
                6.0 / h2,
            ],
        ),
    ]
}

/// `theta'''(s)` of a table (see [`hermite_weights`]).
pub fn hermite_jerk(tab: &HermiteTable, s: f64) -> f64 {
    let (_, y, yd) = tab.knots();
    hermite_weights(tab, s)
        .iter()
        .map(|&(i, rate, w)| w[3] * if rate { yd[i] } else { y[i] })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{Kinematics, VecQ};

    #[test]
    fn the_weights_reproduce_the_table_and_its_derivatives() {
        let tab = HermiteTable::new(
            vec![0.0, 0.1, 0.3],
            vec![0.2, -0.1, 0.4],
            vec![3.0, -2.0, 1.0],
        )
        .unwrap();
        let (_, y, yd) = tab.knots();
        for s in [-0.05, 0.0, 0.03, 0.1, 0.17, 0.3, 0.4] {
            let mut v = [0.0; 4];
            for (i, rate, w) in hermite_weights(&tab, s) {
                let x = if rate { yd[i] } else { y[i] };
                for k in 0..4 {
                    v[k] += w[k] * x;
                }
            }
            let (a, b, c) = tab.eval(s);
            assert!((v[0] - a).abs() < 1e-13 && (v[1] - b).abs() < 1e-12, "{s}");
            assert!((v[2] - c).abs() < 1e-10 * c.abs().max(1.0), "{s}");
            // theta''' against a central difference of theta'' inside a cubic
            if (0.01..0.09).contains(&s) || (0.11..0.29).contains(&s) {
                let e = 1e-6;
                let fd = (tab.eval(s + e).2 - tab.eval(s - e).2) / (2.0 * e);
                assert!((hermite_jerk(&tab, s) - fd).abs() < 1e-5 * fd.abs().max(1.0));
            }
        }
    }

    #[test]
    fn the_com_tangent_is_the_kinematics_com_and_its_jacobian() {
        let model = Model::bqr3();
        let q = VecQ::from_fn(|i, _| 0.3 * (i as f64 + 1.0).sin());
        let qd = VecQ::from_fn(|i, _| 0.7 * (i as f64 + 2.0).cos());
        let p = TangentModel::<24>::constant(&model);
        let tq: [T<24>; NQ] = std::array::from_fn(|i| T::seed(q[i], i));
        let tqd: [T<24>; NQ] = std::array::from_fn(|i| T::seed(qd[i], NQ + i));
        let (r, v) = com_tangent(&p, &tq, &tqd);
        let mut kin = Kinematics::at(&model, &q);
        kin.update_velocities(&model, &qd);
        assert!((r[0].v - kin.com(&model).x).abs() < 1e-14);
        assert!((v[1].v - kin.com_velocity(&model).y).abs() < 1e-13);
        // dv_G/dqd = dr_G/dq (v_G = J_G qd)
        for k in 0..NQ {
            for a in 0..2 {
                assert!((v[a].d[NQ + k] - r[a].d[k]).abs() < 1e-14);
            }
        }
        let e = 1e-6;
        for k in 0..NQ {
            let (mut qp, mut qm) = (q, q);
            qp[k] += e;
            qm[k] -= e;
            let fd = (Kinematics::at(&model, &qp).com(&model)
                - Kinematics::at(&model, &qm).com(&model))
                / (2.0 * e);
            assert!((r[0].d[k] - fd.x).abs() < 1e-9 && (r[1].d[k] - fd.y).abs() < 1e-9);
        }
    }
}
