//! Recursive Newton-Euler inverse dynamics of [`LANES`] states at once: the equations of
//! [`crate::inverse_dynamics`](mod@crate::inverse_dynamics) with every quantity a lane
//! vector,
//!
//! ```text
//! tau = M(q) qdd + C(q, qd) + G(q) - sum_i J_i(q)^T lambda_i
//! ```
//! Forward sweep: angles, rates, angular accelerations, joint origins and the origin
//! accelerations `a_O_b = a_O_p + o_b (alpha_p perp(e_p) - omega_p^2 e_p)` (no linear
//! velocities are needed). Backward sweep: subtree force and moment about each joint.
//! The joints' rotor inertias add `a_k qdd_k` ([`Model::armature`]).

use super::{splat, F, LANES};
use crate::model::{Model, NB, NQ, NTOE, PARENT, ROOT};

super::dispatch! {
    /// `tau` for `n <= LANES` states: `q`, `qd`, `qdd` and `out` hold `n` rows of 12,
    /// `forces` (if given) `n` rows of 8 (toes FL, FR, BL, BR, each (x, y)).
    pub fn inverse_dynamics_lanes => kernel(model: &Model, q: &[f64], qd: &[f64], qdd: &[f64], forces: Option<&[f64]>, out: &mut [f64]) -> ()
}

#[inline(always)]
fn kernel(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) {
    let n = q.len() / NQ;
    debug_assert!((1..=LANES).contains(&n));
    let qv: [F; NQ] = super::load(q, n);
    let vv: [F; NQ] = super::load(qd, n);
    let av: [F; NQ] = super::load(qdd, n);
    let psi = super::absolute(&qv);
    let om = super::absolute(&vv);
    let al = super::absolute(&av);
    let (sn, cs) = super::sin_cos(&psi);
    let (ox, oy) = super::origins(model, &qv, &sn, &cs);
    // origin accelerations, body forces and moments about the own origin
    let g = model.params.g;
    let mut ax = [splat(0.0); NB];
    let mut ay = [splat(0.0); NB];
    let mut fx = [splat(0.0); NB];
    let mut fy = [splat(0.0); NB];
    let mut nm = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let (o, c, m, j) = (
            model.joint_offset[b],
            model.com_offset[b],
            model.mass[b],
            model.inertia[b],
        );
        for l in 0..LANES {
            let (a0x, a0y) = if p == ROOT {
                (av[0][l], av[1][l])
            } else {
                let w2 = om[p][l] * om[p][l];
                (
                    ax[p][l] + o * (-al[p][l] * sn[p][l] - w2 * cs[p][l]),
                    ay[p][l] + o * (al[p][l] * cs[p][l] - w2 * sn[p][l]),
                )
            };
            ax[b][l] = a0x;
            ay[b][l] = a0y;
            let w2 = om[b][l] * om[b][l];
            let acx = a0x + c * (-al[b][l] * sn[b][l] - w2 * cs[b][l]);
            let acy = a0y + c * (al[b][l] * cs[b][l] - w2 * sn[b][l]);
            fx[b][l] = m * acx;
            fy[b][l] = m * (acy + g);
            nm[b][l] = c * (cs[b][l] * fy[b][l] - sn[b][l] * fx[b][l]) + j * al[b][l];
        }
    }
    if let Some(f) = forces {
        let fv: [F; 2 * NTOE] = super::load(f, n);
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let d = model.toe_offset[t];
            for l in 0..LANES {
                let (lx, ly) = (fv[2 * t][l], fv[2 * t + 1][l]);
                fx[b][l] -= lx;
                fy[b][l] -= ly;
                nm[b][l] -= d * (cs[b][l] * ly - sn[b][l] * lx);
            }
        }
    }
    for b in (1..NB).rev() {
        let p = PARENT[b];
        for l in 0..LANES {
            let dx = ox[b][l] - ox[p][l];
            let dy = oy[b][l] - oy[p][l];
            nm[p][l] += nm[b][l] + dx * fy[b][l] - dy * fx[b][l];
            fx[p][l] += fx[b][l];
            fy[p][l] += fy[b][l];
        }
    }
    let mut tau = [splat(0.0); NQ];
    tau[0] = fx[0];
    tau[1] = fy[0];
    for b in 0..NB {
        tau[Model::dof_of_body(b)] = nm[b];
    }
    let k_s = model.params.k_s;
    for l in 0..LANES {
        tau[3][l] += k_s * qv[3][l];
    }
    // the spine damper c_s qd_3 (skipped when zero, as the scalar pass does)
    if model.params.c_s != 0.0 {
        let d = super::forward_dynamics::damper_lanes(model.params.c_s, vv[3]);
        for l in 0..LANES {
            tau[3][l] += d[l];
        }
    }
    // rotor inertias: a_k qdd_k (skipped when zero, as the scalar pass does)
    for k in 3..NQ {
        let a = model.armature[k];
        if a != 0.0 {
            for l in 0..LANES {
                tau[k][l] += a * av[k][l];
            }
        }
    }
    super::store(&tau, n, out);
}
