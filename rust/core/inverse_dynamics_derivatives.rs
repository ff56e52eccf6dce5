//! Exact derivatives of inverse dynamics, `tau = M(q) qdd + C(q, qd) + G(q) - sum_i
//! J_i(q)^T lambda_i` (eq. 8), with respect to `q`, `qd` and `qdd`.
//!
//! The Newton-Euler pass of [`crate::inverse_dynamics`](mod@crate::inverse_dynamics) is run once on tangent numbers
//! ([`crate::tangent::Tangent`]): every quantity of the forward sweep (angles, axes,
//! joint origins, CoMs, angular rates and accelerations, point accelerations) and of the
//! backward sweep (body forces, subtree forces and moments about each joint) carries its
//! derivatives along the directions of the ten angles of `q` and of `qd` (the base
//! position and velocity drop out of the generalised force). The result is
//! `dtau/dq` and `dtau/dqd` exactly (to round-off); `dtau/dqdd = M(q)` is the mass
//! matrix of [`crate::mass_matrix`](mod@crate::mass_matrix). The toe forces are held fixed: `dtau/dq` includes
//! `-sum_i (dJ_i/dq)^T lambda_i`. The spine spring adds `k_s` to `dtau_3/dq_3`, the
//! spine damper `c_s` to `dtau_3/dqd_3`.
//!
//! The same pass, with the robot's parameters as the seed directions, gives
//! `dtau/d(parameters)` ([`inverse_dynamics_parameter_derivatives`]).
//!
//! `docs/derivatives.md` gives the method and the checks.

use nalgebra::SMatrix;
use rayon::prelude::*;

use crate::error::{check_result, try_vec, Error, Result};
use crate::kinematics::{Kinematics, MatQ, VecQ, V2};
use crate::mass_matrix::mass_matrix_into;
use crate::model::{Model, NB, NQ, NTOE, PARENT, ROOT};
use crate::tangent::Tangent;

/// Seed directions of the state pass: `q` (0..12) then `qd` (12..24).
pub const NSTATE: usize = 2 * NQ;

/// Number of robot parameters ([`crate::model::RobotParams`], in the order of
/// [`PARAMETER_NAMES`]).
pub const NPARAM: usize = 18;

/// The robot parameters in the order of the columns of the parameter derivatives.
pub const PARAMETER_NAMES: [&str; NPARAM] = [
    "m_bB", "m_bF", "m1", "m2", "l_bB", "l_bF", "l1", "l2", "g", "k_s", "c_bB", "c_bF", "c1", "c2",
    "J_bB", "J_bF", "J1", "J2",
];

/// 12 x 18: derivatives with respect to the robot parameters.
pub type MatQP = SMatrix<f64, NQ, NPARAM>;

type T<const N: usize> = Tangent<N>;

/// The constant tree of a [`Model`] in tangent numbers (constant, or seeded along the
/// parameter directions).
#[derive(Debug, Clone, Copy)]
pub struct TangentModel<const N: usize> {
    /// [`Model::joint_offset`].
    pub joint_offset: [T<N>; NB],
    /// [`Model::com_offset`].
    pub com_offset: [T<N>; NB],
    /// [`Model::mass`].
    pub mass: [T<N>; NB],
    /// [`Model::inertia`].
    pub inertia: [T<N>; NB],
    /// [`Model::toe_offset`].
    pub toe_offset: [T<N>; NTOE],
    /// Gravity.
    pub g: T<N>,
    /// Spine stiffness.
    pub k_s: T<N>,
    /// Spine damper (a constant: not among the parameter directions).
    pub c_s: T<N>,
}

impl<const N: usize> TangentModel<N> {
    /// The model's numbers as constants (zero derivatives).
    pub fn constant(model: &Model) -> Self {
        let c = |x: &[f64]| -> [T<N>; NB] { std::array::from_fn(|b| T::constant(x[b])) };
        TangentModel {
            joint_offset: c(&model.joint_offset),
            com_offset: c(&model.com_offset),
            mass: c(&model.mass),
            inertia: c(&model.inertia),
            toe_offset: std::array::from_fn(|t| T::constant(model.toe_offset[t])),
            g: T::constant(model.params.g),
            k_s: T::constant(model.params.k_s),
            c_s: T::constant(model.params.c_s),
        }
    }
}

impl TangentModel<NPARAM> {
    /// The model with each of its 18 parameters seeded along its own direction
    /// ([`PARAMETER_NAMES`]). The tree's numbers are built from the parameters exactly as
    /// [`Model::new`] does.
    pub fn seeded(model: &Model) -> Self {
        let p = &model.params;
        let values = [
            p.m_bB, p.m_bF, p.m1, p.m2, p.l_bB, p.l_bF, p.l1, p.l2, p.g, p.k_s, p.c_bB, p.c_bF,
            p.c1, p.c2, p.J_bB, p.J_bF, p.J1, p.J2,
        ];
        let s: [T<NPARAM>; NPARAM] = std::array::from_fn(|k| T::seed(values[k], k));
        let [m_bb, m_bf, m1, m2, l_bb, l_bf, l1, l2, g, k_s, c_bb, c_bf, c1, c2, j_bb, j_bf, j1, j2] =
            s;
        let z = T::constant(0.0);
        TangentModel {
            joint_offset: [z, l_bb, l_bf, l1, l_bf, l1, z, l1, z, l1],
            com_offset: [c_bb, c_bf, c1, c2, c1, c2, c1, c2, c1, c2],
            mass: [m_bb, m_bf, m1, m2, m1, m2, m1, m2, m1, m2],
            inertia: [j_bb, j_bf, j1, j2, j1, j2, j1, j2, j1, j2],
            toe_offset: [l2; NTOE],
            g,
            k_s,
            c_s: T::constant(p.c_s),
        }
    }
}

/// What one tangent Newton-Euler pass returns.
#[derive(Debug, Clone, Copy)]
pub struct TangentTerms<const N: usize> {
    /// `tau = M qdd + C + G - sum J_i^T lambda_i` (spring included).
    pub tau: [T<N>; NQ],
    /// Toe accelerations `J_i qdd + Jdot_i qd` (x, y of FL, FR, BL, BR).
    pub a_toe: [[T<N>; 2]; NTOE],
    /// Toe positions (computed only when asked for, zero otherwise).
    pub p_toe: [[T<N>; 2]; NTOE],
    /// Toe velocities `J_i qd` (computed only when asked for, zero otherwise).
    pub v_toe: [[T<N>; 2]; NTOE],
}

/// `d (alpha perp(axis) - omega^2 axis)`: the acceleration of a point at distance `d`
/// along a body's axis relative to its origin.
#[inline]
fn point_acc<const N: usize>(
    c: &T<N>,
    s: &T<N>,
    w2: &T<N>,
    alpha: &T<N>,
    d: &T<N>,
) -> (T<N>, T<N>) {
    let ax = -(*alpha * *s) - *w2 * *c;
    let ay = *alpha * *c - *w2 * *s;
    (*d * ax, *d * ay)
}

/// The Newton-Euler pass of [`crate::inverse_dynamics::rnea_from_kinematics`] (gravity
/// and spring included) on tangent numbers. `toe_forces` are constants.
pub fn rnea_tangent<const N: usize>(
    p: &TangentModel<N>,
    q: &[T<N>; NQ],
    qd: &[T<N>; NQ],
    qdd: &[T<N>; NQ],
    toe_forces: Option<&[V2; NTOE]>,
) -> TangentTerms<N> {
    rnea_tangent_with_points(p, q, qd, qdd, toe_forces, false)
}

/// [`rnea_tangent`], and with `points` also the toe positions and velocities (the
/// Baumgarte terms of a held toe).
#[inline(always)]
pub fn rnea_tangent_with_points<const N: usize>(
    p: &TangentModel<N>,
    q: &[T<N>; NQ],
    qd: &[T<N>; NQ],
    qdd: &[T<N>; NQ],
    toe_forces: Option<&[V2; NTOE]>,
    points: bool,
) -> TangentTerms<N> {
    let z = T::<N>::constant(0.0);
    let mut psi = [z; NB];
    let mut cs = [z; NB];
    let mut sn = [z; NB];
    let mut ox = [z; NB];
    let mut oy = [z; NB];
    let mut omega = [z; NB];
    let mut w2 = [z; NB];
    let mut alpha = [z; NB];
    let mut aox = [z; NB];
    let mut aoy = [z; NB];
    for b in 0..NB {
        let par = PARENT[b];
        let k = Model::dof_of_body(b);
        if par == ROOT {
            psi[b] = q[2];
            ox[b] = q[0];
            oy[b] = q[1];
            omega[b] = qd[2];
            alpha[b] = qdd[2];
            aox[b] = qdd[0];
            aoy[b] = qdd[1];
        } else {
            psi[b] = psi[par] + q[k];
            let o = p.joint_offset[b];
            ox[b] = ox[par] + o * cs[par];
            oy[b] = oy[par] + o * sn[par];
            omega[b] = omega[par] + qd[k];
            alpha[b] = alpha[par] + qdd[k];
            let (px, py) = point_acc(&cs[par], &sn[par], &w2[par], &alpha[par], &o);
            aox[b] = aox[par] + px;
            aoy[b] = aoy[par] + py;
        }
        let (s, c) = psi[b].sin_cos();
        sn[b] = s;
        cs[b] = c;
        w2[b] = omega[b] * omega[b];
    }
    // body forces F_b = m_b (a_b + g e_y), moments about each body's origin
    let mut fx = [z; NB];
    let mut fy = [z; NB];
    let mut n = [z; NB];
    for b in 0..NB {
        let c = p.com_offset[b];
        let (px, py) = point_acc(&cs[b], &sn[b], &w2[b], &alpha[b], &c);
        let m = p.mass[b];
        fx[b] = m * (aox[b] + px);
        fy[b] = m * (aoy[b] + py + p.g);
        let (rx, ry) = (c * cs[b], c * sn[b]);
        n[b] = rx * fy[b] - ry * fx[b] + p.inertia[b] * alpha[b];
    }
    let mut p_toe = [[z; 2]; NTOE];
    let mut v_toe = [[z; 2]; NTOE];
    if points {
        // v_O_b = v_O_parent + o_b omega_parent perp(e_parent)
        let (mut vx, mut vy) = ([z; NB], [z; NB]);
        for b in 0..NB {
            let par = PARENT[b];
            if par == ROOT {
                vx[b] = qd[0];
                vy[b] = qd[1];
            } else {
                let ow = p.joint_offset[b] * omega[par];
                vx[b] = vx[par] - ow * sn[par];
                vy[b] = vy[par] + ow * cs[par];
            }
        }
        for t in 0..NTOE {
            let b = crate::model::TOE_BODY[t];
            let l = p.toe_offset[t];
            p_toe[t] = [ox[b] + l * cs[b], oy[b] + l * sn[b]];
            let lw = l * omega[b];
            v_toe[t] = [vx[b] - lw * sn[b], vy[b] + lw * cs[b]];
        }
    }
    let mut a_toe = [[z; 2]; NTOE];
    for t in 0..NTOE {
        let b = crate::model::TOE_BODY[t];
        let l = p.toe_offset[t];
        let (px, py) = point_acc(&cs[b], &sn[b], &w2[b], &alpha[b], &l);
        a_toe[t] = [aox[b] + px, aoy[b] + py];
        if let Some(tf) = toe_forces {
            let (lx, ly) = (tf[t].x, tf[t].y);
            fx[b] = fx[b] + (-lx);
            fy[b] = fy[b] + (-ly);
            let (rx, ry) = (l * cs[b], l * sn[b]);
            n[b] -= rx.scale(ly) - ry.scale(lx);
        }
    }
    for b in (1..NB).rev() {
        let par = PARENT[b];
        let (dx, dy) = (ox[b] - ox[par], oy[b] - oy[par]);
        let add = n[b] + dx * fy[b] - dy * fx[b];
        n[par] += add;
        let (fxb, fyb) = (fx[b], fy[b]);
        fx[par] += fxb;
        fy[par] += fyb;
    }
    let mut tau = [z; NQ];
    tau[0] = fx[0];
    tau[1] = fy[0];
    for b in 0..NB {
        tau[Model::dof_of_body(b)] = n[b];
    }
    tau[3] += p.k_s * q[3];
    if p.c_s.v != 0.0 {
        // the spine damper c_s qd_3 (skipped when zero, as the scalar pass does)
        tau[3] += p.c_s * qd[3];
    }
    TangentTerms {
        tau,
        a_toe,
        p_toe,
        v_toe,
    }
}

/// The state `(q, qd)` seeded along the 24 directions of [`NSTATE`], `qdd` constant.
#[allow(clippy::type_complexity)]
pub fn seeded_state(
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
) -> ([T<NSTATE>; NQ], [T<NSTATE>; NQ], [T<NSTATE>; NQ]) {
    (
        std::array::from_fn(|i| T::seed(q[i], i)),
        std::array::from_fn(|i| T::seed(qd[i], NQ + i)),
        std::array::from_fn(|i| T::constant(qdd[i])),
    )
}

/// [`rnea_tangent_with_points`] compiled a second time for AVX2 and chosen at run time as
/// the four-state kernels are ([`crate::lanes::wide_vectors`]): the same operations (no
/// fused multiply-add), so both builds give the same bits.
#[allow(clippy::type_complexity)]
pub fn tangent_pass<const N: usize>(
    p: &TangentModel<N>,
    tq: &[T<N>; NQ],
    tqd: &[T<N>; NQ],
    tqdd: &[T<N>; NQ],
    toe_forces: Option<&[V2; NTOE]>,
    points: bool,
) -> TangentTerms<N> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn wide<const N: usize>(
            p: &TangentModel<N>,
            tq: &[T<N>; NQ],
            tqd: &[T<N>; NQ],
            tqdd: &[T<N>; NQ],
            toe_forces: Option<&[V2; NTOE]>,
            points: bool,
        ) -> TangentTerms<N> {
            rnea_tangent_with_points(p, tq, tqd, tqdd, toe_forces, points)
        }
        if crate::lanes::wide_vectors() {
            // SAFETY: wide_vectors() is true only if the CPU supports AVX2.
            return unsafe { wide(p, tq, tqd, tqdd, toe_forces, points) };
        }
    }
    rnea_tangent_with_points(p, tq, tqd, tqdd, toe_forces, points)
}

/// The tangent pass along the 24 state directions ([`NSTATE`]) at `(q, qd, qdd)`.
pub fn state_tangent_pass(
    p: &TangentModel<NSTATE>,
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
    toe_forces: Option<&[V2; NTOE]>,
    points: bool,
) -> TangentTerms<NSTATE> {
    let (tq, tqd, tqdd) = seeded_state(q, qd, qdd);
    tangent_pass(p, &tq, &tqd, &tqdd, toe_forces, points)
}

/// Directions of the inverse-dynamics pass: the ten angles of `q`, then of `qd`. The
/// generalised force does not depend on the base position nor on the base velocity
/// (moving or translating the whole robot changes no relative position, velocity or
/// acceleration), so their columns are zero, and the pass carries only 20 directions.
const NID: usize = 2 * (NQ - 2);

/// `dtau/dq` and `dtau/dqd` of inverse dynamics at `(q, qd, qdd)` with fixed toe forces,
/// and `tau` itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseDynamicsDerivatives {
    /// `tau` at the state (equal to [`crate::inverse_dynamics()`] to round-off).
    pub tau: VecQ,
    /// `dtau/dq` (row i, column k: `d tau_i / d q_k`).
    pub dq: MatQ,
    /// `dtau/dqd`.
    pub dqd: MatQ,
}

/// `tau`, `dtau/dq` and `dtau/dqd` of inverse dynamics (`dtau/dqdd` is the mass matrix).
pub fn inverse_dynamics_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
    toe_forces: Option<&[V2; NTOE]>,
) -> InverseDynamicsDerivatives {
    let p = TangentModel::<NID>::constant(model);
    let seed = |x: &VecQ, first: usize| -> [T<NID>; NQ] {
        std::array::from_fn(|i| {
            if i < 2 {
                T::constant(x[i])
            } else {
                T::seed(x[i], first + i - 2)
            }
        })
    };
    let tqdd: [T<NID>; NQ] = std::array::from_fn(|i| T::constant(qdd[i]));
    let r = tangent_pass(&p, &seed(q, 0), &seed(qd, NQ - 2), &tqdd, toe_forces, false);
    let mut out = InverseDynamicsDerivatives {
        tau: VecQ::zeros(),
        dq: MatQ::zeros(),
        dqd: MatQ::zeros(),
    };
    for i in 0..NQ {
        out.tau[i] = r.tau[i].v;
        for k in 2..NQ {
            out.dq[(i, k)] = r.tau[i].d[k - 2];
            out.dqd[(i, k)] = r.tau[i].d[NQ - 2 + k - 2];
        }
    }
    // rotor inertias: a_k qdd_k is constant in q and qd (dtau/dqdd = M holds them)
    crate::inverse_dynamics::add_rotor_torques(model, qdd.as_slice(), out.tau.as_mut_slice());
    out
}

/// `d(M(q) v)/dq` (12 x 12, row i, column k: `d (M v)_i / d q_k`): the derivative of the
/// mass matrix contracted with a vector `v`. The pass of [`inverse_dynamics_derivatives`]
/// with `qd = 0`, `qdd = v` and neither gravity nor the spring, whose `tau` is `M v` (C
/// is quadratic in qd, so neither C nor its q-derivative appears at `qd = 0`).
pub fn mass_matrix_contracted_derivative(model: &Model, q: &VecQ, v: &VecQ) -> MatQ {
    let mut p = TangentModel::<NSTATE>::constant(model);
    p.g = T::constant(0.0);
    p.k_s = T::constant(0.0);
    p.c_s = T::constant(0.0);
    let (tq, tqd, tqdd) = seeded_state(q, &VecQ::zeros(), v);
    let r = rnea_tangent(&p, &tq, &tqd, &tqdd, None);
    MatQ::from_fn(|i, k| r.tau[i].d[k])
}

/// `dtau/d(parameters)` (12 x 18, columns in the order of [`PARAMETER_NAMES`]) of
/// inverse dynamics at `(q, qd, qdd)` with fixed toe forces. A length moves the joints
/// and the toe it places; the CoM offsets and inertias are parameters of their own, so
/// they stay fixed when a length changes.
pub fn inverse_dynamics_parameter_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
    toe_forces: Option<&[V2; NTOE]>,
) -> MatQP {
    let p = TangentModel::seeded(model);
    let c = |x: &VecQ| -> [T<NPARAM>; NQ] { std::array::from_fn(|i| T::constant(x[i])) };
    let r = rnea_tangent(&p, &c(q), &c(qd), &c(qdd), toe_forces);
    let mut out = MatQP::zeros();
    for i in 0..NQ {
        for k in 0..NPARAM {
            out[(i, k)] = r.tau[i].d[k];
        }
    }
    out
}

/// M(q) as a matrix (the `dtau/dqdd` block).
pub(crate) fn mass_matrix_at(model: &Model, q: &VecQ) -> MatQ {
    let kin = Kinematics::at(model, q);
    let mut m = MatQ::zeros();
    mass_matrix_into(model, &kin, &mut m);
    m
}

/// Rows handed to one rayon task at least.
const MIN_ROWS_PER_TASK: usize = 16;

/// Call `f(i, outs_i)` for every row `i` of the output slices (row widths `widths`), in
/// parallel for more than [`MIN_ROWS_PER_TASK`] rows; each row written is checked for
/// finiteness. Returns the error of the lowest failing row, wrapped in
/// [`Error::InRow`].
pub(crate) fn for_each_row_of<const K: usize, F>(
    what: &'static str,
    outs: [&mut [f64]; K],
    widths: [usize; K],
    n: usize,
    f: F,
) -> Result<()>
where
    F: Fn(usize, &mut [&mut [f64]; K]) -> Result<()> + Sync + Send,
{
    for k in 0..K {
        if outs[k].len() != n * widths[k] {
            return Err(Error::arg(
                "out",
                format!(
                    "output {k} has {} entries, expected {}",
                    outs[k].len(),
                    n * widths[k]
                ),
            ));
        }
    }
    let mut rows: Vec<[&mut [f64]; K]> = try_vec(n, "row table")?;
    // split each output into its rows (a width of 0, e.g. the multipliers of an empty
    // constraint set, gives empty rows)
    let mut rest = outs;
    for _ in 0..n {
        rows.push(std::array::from_fn(|k| {
            let (head, tail) = std::mem::take(&mut rest[k]).split_at_mut(widths[k]);
            rest[k] = tail;
            head
        }));
    }
    let one = |(i, row): (usize, &mut [&mut [f64]; K])| -> Option<(usize, Error)> {
        let r = f(i, row).and_then(|()| row.iter().try_for_each(|x| check_result(what, x)));
        r.err().map(|e| (i, e))
    };
    let first = if n > MIN_ROWS_PER_TASK {
        rows.par_iter_mut()
            .with_min_len(MIN_ROWS_PER_TASK)
            .enumerate()
            .filter_map(one)
            .min_by_key(|(i, _)| *i)
    } else {
        rows.iter_mut()
            .enumerate()
            .filter_map(one)
            .min_by_key(|(i, _)| *i)
    };
    match first {
        None => Ok(()),
        Some((row, error)) => Err(Error::InRow {
            row,
            error: Box::new(error),
        }),
    }
}

/// Number of rows of `x` (width `w`), or an error naming it.
pub(crate) fn rows_of(name: &str, x: &[f64], w: usize) -> Result<usize> {
    if x.len() % w != 0 {
        return Err(Error::arg(
            name,
            format!("length {} is not a whole number of rows of {w}", x.len()),
        ));
    }
    Ok(x.len() / w)
}

/// Check that every input has `n` rows.
pub(crate) fn same_rows(n: usize, inputs: &[(&str, &[f64], usize)]) -> Result<()> {
    for &(name, x, w) in inputs {
        let m = rows_of(name, x, w)?;
        if m != n {
            return Err(Error::arg(name, format!("has {m} rows, expected {n}")));
        }
    }
    Ok(())
}

/// The toe forces of row `i` of an `(N, 8)` slice.
pub(crate) fn toe_forces_row(f: Option<&[f64]>, i: usize) -> Option<[V2; NTOE]> {
    f.map(|f| {
        let r = &f[i * 2 * NTOE..(i + 1) * 2 * NTOE];
        std::array::from_fn(|t| V2::new(r[2 * t], r[2 * t + 1]))
    })
}

/// Row `i` of an `(N, 12)` slice.
#[inline]
pub(crate) fn state_row(x: &[f64], i: usize) -> VecQ {
    VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ])
}

/// Write a 12 x C matrix row-major (numpy order) into `out`.
#[inline]
pub(crate) fn write_row_major<const C: usize>(m: &SMatrix<f64, NQ, C>, out: &mut [f64]) {
    for i in 0..NQ {
        for k in 0..C {
            out[i * C + k] = m[(i, k)];
        }
    }
}

/// [`inverse_dynamics_derivatives`] for each row of `(N, 12)` stacks, in parallel and
/// [`crate::lanes::LANES`] states at a time by the analytical recursion of
/// [`crate::lanes::derivatives`] (equal to the single-state tangent pass to round-off):
/// `dq`, `dqd`, `dqdd` are `N x 144`, each 12 x 12 block row-major (`[i * 12 + k] =
/// d tau_i / d x_k`); `forces` is `N x 8` (toes FL, FR, BL, BR, each (x, y)).
#[allow(clippy::too_many_arguments)]
pub fn inverse_dynamics_derivatives_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    dq: &mut [f64],
    dqd: &mut [f64],
    dqdd: &mut [f64],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("qdd", qdd, NQ)])?;
    if let Some(f) = forces {
        same_rows(n, &[("toe_forces", f, 2 * NTOE)])?;
    }
    crate::lanes::derivatives::for_each_block3(
        "the inverse-dynamics derivatives",
        [dq, dqd, dqdd],
        [NQ * NQ; 3],
        n,
        |i, w, [a, b, c]| {
            let (r0, r1) = (i * NQ, (i + w) * NQ);
            let f = forces.map(|f| &f[i * 2 * NTOE..(i + w) * 2 * NTOE]);
            crate::lanes::derivatives::inverse_dynamics_derivatives_lanes(
                model,
                &q[r0..r1],
                &qd[r0..r1],
                &qdd[r0..r1],
                f,
                a,
                b,
                c,
            );
            Ok(())
        },
    )
}

/// [`mass_matrix_contracted_derivative`] for each row of `(N, 12)` stacks `q`, `v`:
/// `out` is `N x 144`, each 12 x 12 block row-major.
pub fn mass_matrix_contracted_derivative_batch(
    model: &Model,
    q: &[f64],
    v: &[f64],
    out: &mut [f64],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("v", v, NQ)])?;
    for_each_row_of("the mass-matrix derivative", [out], [NQ * NQ], n, |i, o| {
        write_row_major(
            &mass_matrix_contracted_derivative(model, &state_row(q, i), &state_row(v, i)),
            o[0],
        );
        Ok(())
    })
}

/// [`inverse_dynamics_parameter_derivatives`] for each row of `(N, 12)` stacks:
/// `out` is `N x 216`, each 12 x 18 block row-major.
pub fn inverse_dynamics_parameter_derivatives_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("qdd", qdd, NQ)])?;
    if let Some(f) = forces {
        same_rows(n, &[("toe_forces", f, 2 * NTOE)])?;
    }
    for_each_row_of(
        "the parameter derivatives",
        [out],
        [NQ * NPARAM],
        n,
        |i, o| {
            let fi = toe_forces_row(forces, i);
            let d = inverse_dynamics_parameter_derivatives(
                model,
                &state_row(q, i),
                &state_row(qd, i),
                &state_row(qdd, i),
                fi.as_ref(),
            );
            write_row_major(&d, o[0]);
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inverse_dynamics::inverse_dynamics;

    fn state(seed: u64) -> (VecQ, VecQ, VecQ) {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let q = VecQ::from_fn(|_, _| 3.0 * next());
        let qd = VecQ::from_fn(|_, _| 5.0 * next());
        let qdd = VecQ::from_fn(|_, _| 20.0 * next());
        (q, qd, qdd)
    }

    #[test]
    fn tangent_pass_gives_the_value_of_the_f64_pass() {
        let model = Model::new(crate::model::RobotParams {
            k_s: 80.0,
            ..crate::model::RobotParams::bqr3()
        })
        .unwrap();
        let (q, qd, qdd) = state(3);
        let f = [
            V2::new(10.0, 200.0),
            V2::new(-5.0, 40.0),
            V2::new(30.0, 100.0),
            V2::new(0.0, 0.0),
        ];
        let d = inverse_dynamics_derivatives(&model, &q, &qd, &qdd, Some(&f));
        let tau = inverse_dynamics(&model, &q, &qd, &qdd, Some(&f));
        assert!((d.tau - tau).norm() <= 1e-12 * tau.norm());
    }
}
