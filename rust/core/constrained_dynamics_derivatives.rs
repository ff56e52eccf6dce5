//! Exact derivatives of constrained forward dynamics (the KKT system of
//! [`crate::forward_dynamics::constrained_into`], docs/model.md section 5) with respect to
//! `q`, `qd` and `u`: `d(qdd, mu)/d(q, qd, u)`.
//!
//! The solution `(qdd, mu)` satisfies, with `ID` the inverse dynamics whose toe forces are
//! the toe rows' multipliers and `c` the constraint rows at acceleration level,
//!
//! ```text
//! ID(q, qd, qdd; lambda = mu_toes) - sum_joint rows e_k mu_k = B u
//! c(q, qd, qdd) = A(q) qdd - (b'' - Adot qd - 2 w dPhi/dt - w^2 Phi) = 0
//! ```
//! Differentiating both at the solution (implicit functions) gives one KKT system per
//! direction `x`, with the same matrix as the solve itself:
//!
//! ```text
//! [ M  -A^T ] [ dqdd/dx ]   [ -dID/dx + B dU/dx ]
//! [ A   0   ] [ dmu/dx  ] = [ -dc/dx            ]      (qdd, mu held fixed in dID, dc)
//! ```
//! `dID/dx` comes from the tangent Newton-Euler pass of
//! [`crate::inverse_dynamics_derivatives`], which also carries the toe accelerations
//! (`J qdd + Jdot qd`), velocities and positions, so that `dc/dx` of a toe row is exact,
//! Baumgarte terms included; a joint row's `dc/dq_k = w^2`, `dc/dqd_k = 2 w`. The 32
//! systems are solved through the Schur complement `S = A M^-1 A^T`.

use nalgebra::SMatrix;

use crate::constraints::{Constraint, ConstraintRows, ConstraintSet};
use crate::error::{Error, Result};
use crate::forward_dynamics::{
    constrained_into, generalized_torque, schur, ConstrainedAcceleration, VecU, Workspace,
};
use crate::forward_dynamics_derivatives::MatQU;
use crate::inverse_dynamics_derivatives::{
    for_each_row_of, mass_matrix_at, rnea_tangent_with_points, rows_of, same_rows, state_row,
    state_tangent_pass, MatQP, TangentModel, TangentTerms, NPARAM, NSTATE,
};
use crate::kinematics::{MatQ, VecQ, V2};
use crate::linalg::{factor_in_place, solve_in_place, SmallCholesky};
use crate::model::{Model, NQ, NTOE, NU};
use crate::tangent::Tangent;

/// `(qdd, mu)` of a constrained evaluation and their derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstrainedDerivatives {
    /// qdd.
    pub qdd: VecQ,
    /// The multipliers (first `n` used), in the order of the set's rows.
    pub multipliers: VecQ,
    /// Number of rows.
    pub n: usize,
    /// `dqdd/dq`.
    pub qdd_dq: MatQ,
    /// `dqdd/dqd`.
    pub qdd_dqd: MatQ,
    /// `dqdd/du`.
    pub qdd_du: MatQU,
    /// `dmu/dq` (rows `0..n`).
    pub mu_dq: MatQ,
    /// `dmu/dqd` (rows `0..n`).
    pub mu_dqd: MatQ,
    /// `dmu/du` (rows `0..n`).
    pub mu_du: MatQU,
}

impl ConstrainedDerivatives {
    /// The record of a solution, its derivatives still zero.
    pub(crate) fn of(sol: &ConstrainedAcceleration) -> Self {
        ConstrainedDerivatives {
            qdd: sol.qdd,
            multipliers: sol.multipliers,
            n: sol.n,
            qdd_dq: MatQ::zeros(),
            qdd_dqd: MatQ::zeros(),
            qdd_du: MatQU::zeros(),
            mu_dq: MatQ::zeros(),
            mu_dqd: MatQ::zeros(),
            mu_du: MatQU::zeros(),
        }
    }
}

/// Number of directions: `q` (12), `qd` (12), `u` (8).
const NDIR: usize = NSTATE + NU;

/// `(qdd, mu)` and their derivatives with respect to `(q, qd, u)` for the constraint set
/// at time `t`, Baumgarte frequency `stabilization` (the solve of
/// [`constrained_into`] with `tau = B u`).
#[allow(clippy::too_many_arguments)]
pub fn constrained_dynamics_derivatives(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    u: &VecU,
    stabilization: f64,
    ws: &mut Workspace,
) -> Result<ConstrainedDerivatives> {
    constrained_derivatives_at(
        model,
        set,
        t,
        q,
        qd,
        &generalized_torque(u),
        stabilization,
        false,
        ws,
    )
    .map(|(d, _)| d)
}

/// The toe forces a set's multipliers hold (each toe row's pair), zero for the toes not held.
pub(crate) fn toe_forces(set: &ConstraintSet, multipliers: &VecQ) -> [V2; NTOE] {
    let mut forces = [V2::zeros(); NTOE];
    let mut r = 0;
    for c in set.items() {
        if let Constraint::Toe { toe, .. } = c {
            forces[*toe] = V2::new(multipliers[r], multipliers[r + 1]);
        }
        r += c.rows();
    }
    forces
}

/// The mass matrix at `q` in its factored form (`factor_in_place`), or the error for a
/// matrix that is not positive definite.
pub(crate) fn factored_mass_matrix(model: &Model, q: &VecQ) -> Result<MatQ> {
    let mut factor = mass_matrix_at(model, q);
    if !factor_in_place(&mut factor) {
        return Err(Error::arg(
            "q",
            "the mass matrix is not positive definite at this state (check the robot parameters)",
        ));
    }
    Ok(factor)
}

/// The KKT matrix `[M -A^T; A 0]` of one constrained evaluation in factored form, shared by
/// every right-hand side of its linearised system: `M`'s factor and, with rows, the Schur
/// complement's parts `X = M^-1 A^T` and the Cholesky factor of `S = A X`.
pub(crate) struct KktFactor<'a> {
    factor: MatQ,
    rows: &'a ConstraintRows,
    /// The set's row count (`rows` is read only when it is > 0).
    n: usize,
    schur: Option<(MatQ, SmallCholesky)>,
}

impl<'a> KktFactor<'a> {
    /// The factored KKT matrix at `q` with the `n` rows `rows` evaluated there.
    pub(crate) fn at(model: &Model, q: &VecQ, rows: &'a ConstraintRows, n: usize) -> Result<Self> {
        let factor = factored_mass_matrix(model, q)?;
        let schur = if n > 0 {
            Some(schur(&factor, rows)?)
        } else {
            None
        };
        Ok(KktFactor {
            factor,
            rows,
            n,
            schur,
        })
    }

    /// `(x, y)` of `[M -A^T; A 0] [x; y] = [r1; r2]`: `S y = r2 - A M^-1 r1`,
    /// `x = M^-1 r1 + X y` (`y`'s rows past the set's count zero).
    pub(crate) fn solve(&self, r1: VecQ, r2: &VecQ) -> (VecQ, VecQ) {
        let mut x = r1;
        solve_in_place(&self.factor, &mut x);
        let mut y = VecQ::zeros();
        if let Some((xm, cs)) = &self.schur {
            for k in 0..self.n {
                y[k] = r2[k] - self.rows.a.row(k).dot(&x.transpose());
            }
            cs.solve_in_place(&mut y);
            for k in 0..self.n {
                x += xm.column(k) * y[k];
            }
        }
        (x, y)
    }
}

/// A constrained evaluation and its linearisation along the `N` directions of a tangent
/// pass (the 24 state directions, or the 18 parameters): the solution, the tangent
/// Newton-Euler terms at it (the toe rows' multipliers as the toe forces; the toe
/// velocities and positions too under Baumgarte stabilisation) and the factored KKT
/// matrix.
pub(crate) struct Linearisation<'a, const N: usize> {
    pub(crate) sol: ConstrainedAcceleration,
    pub(crate) terms: TangentTerms<N>,
    pub(crate) kkt: KktFactor<'a>,
}

/// The linearisation along the 24 state directions.
pub(crate) type StateLinearisation<'a> = Linearisation<'a, NSTATE>;

/// The solve of [`constrained_into`] at `(t, q, qd)` under `tau` and its linearisation by
/// `pass` (given `qdd`, the toe forces and whether the toe points and rates are needed:
/// under Baumgarte stabilisation); the constraint rows stay in `ws`. Both the state and
/// the parameter derivatives set up their KKT systems here.
#[allow(clippy::too_many_arguments)]
fn linearise<'a, const N: usize>(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    ws: &'a mut Workspace,
    pass: impl FnOnce(&VecQ, &[V2; NTOE], bool) -> TangentTerms<N>,
) -> Result<Linearisation<'a, N>> {
    let sol = constrained_into(model, set, t, q, qd, tau, stabilization, ws)?;
    let ws: &'a Workspace = ws;
    let forces = toe_forces(set, &sol.multipliers);
    let terms = pass(&sol.qdd, &forces, stabilization != 0.0);
    let kkt = KktFactor::at(model, q, &ws.rows, sol.n)?;
    Ok(Linearisation { sol, terms, kkt })
}

/// [`linearise`] along the state directions, `p` the constant tangent model of `model`
/// ([`TangentModel::constant`]; a replay keeps one for the whole run).
#[allow(clippy::too_many_arguments)]
pub(crate) fn linearised_at<'a>(
    model: &Model,
    p: &TangentModel<NSTATE>,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    ws: &'a mut Workspace,
) -> Result<StateLinearisation<'a>> {
    linearise(
        model,
        set,
        t,
        q,
        qd,
        tau,
        stabilization,
        ws,
        |qdd, forces, points| state_tangent_pass(p, q, qd, qdd, Some(forces), points),
    )
}

/// [`linearise`] along the 18 parameters (the tangent model seeded with them; the state a
/// constant).
#[allow(clippy::too_many_arguments)]
fn parameter_linearisation<'a>(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    ws: &'a mut Workspace,
) -> Result<Linearisation<'a, NPARAM>> {
    let p = TangentModel::seeded(model);
    let c =
        |x: &VecQ| -> [Tangent<NPARAM>; NQ] { std::array::from_fn(|i| Tangent::constant(x[i])) };
    linearise(
        model,
        set,
        t,
        q,
        qd,
        tau,
        stabilization,
        ws,
        |qdd, forces, points| {
            rnea_tangent_with_points(&p, &c(q), &c(qd), &c(qdd), Some(forces), points)
        },
    )
}

/// The derivatives of the toe rows' acceleration-level constraint with its Baumgarte
/// terms, `d (a + 2 w v + w^2 p)` (toe acceleration, velocity, position: x then y of each
/// held toe), along the pass's `N` directions, by row of the set (the joint rows zero).
pub(crate) fn toe_row_rates<const N: usize>(
    set: &ConstraintSet,
    terms: &TangentTerms<N>,
    w: f64,
) -> SMatrix<f64, NQ, N> {
    let mut rates = SMatrix::<f64, NQ, N>::zeros();
    let mut r = 0;
    for c in set.items() {
        if let Constraint::Toe { toe, .. } = c {
            for k in 0..2 {
                let (a, v, p) = (
                    &terms.a_toe[*toe][k],
                    &terms.v_toe[*toe][k],
                    &terms.p_toe[*toe][k],
                );
                for dir in 0..N {
                    let mut dc = a.d[dir];
                    if w != 0.0 {
                        dc += 2.0 * w * v.d[dir] + w * w * p.d[dir];
                    }
                    rates[(r + k, dir)] = dc;
                }
            }
        }
        r += c.rows();
    }
    rates
}

/// [`constrained_dynamics_derivatives`] for the generalised force `tau` (the joint
/// torques' `B u` plus any force on the other rows, e.g. a spine servo's on row 3): the
/// `u` columns are the responses to `tau_4..tau_11`; with `row3`, also the response
/// `(dqdd, dmu)/d tau_3` to a generalised force on the spine row (zeros otherwise).
#[allow(clippy::too_many_arguments)]
pub fn constrained_derivatives_at(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    row3: bool,
    ws: &mut Workspace,
) -> Result<(ConstrainedDerivatives, (VecQ, VecQ))> {
    let p = TangentModel::<NSTATE>::constant(model);
    constrained_derivatives_with(&p, model, set, t, q, qd, tau, stabilization, row3, ws)
}

/// [`constrained_derivatives_at`] with the constant tangent model `p` of `model` given.
#[allow(clippy::too_many_arguments)]
pub(crate) fn constrained_derivatives_with(
    p: &TangentModel<NSTATE>,
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    row3: bool,
    ws: &mut Workspace,
) -> Result<(ConstrainedDerivatives, (VecQ, VecQ))> {
    let lin = linearised_at(model, p, set, t, q, qd, tau, stabilization, ws)?;
    let n = lin.sol.n;
    let w = stabilization;
    let rates = toe_row_rates(set, &lin.terms, w);
    let mut out = ConstrainedDerivatives::of(&lin.sol);
    let mut spine = (VecQ::zeros(), VecQ::zeros());
    for dir in 0..NDIR + usize::from(row3) {
        // right-hand sides of the linearised KKT system along this direction
        let mut r1 = VecQ::zeros();
        let mut r2 = VecQ::zeros();
        if dir < NSTATE {
            for i in 0..NQ {
                r1[i] = -lin.terms.tau[i].d[dir];
            }
            let mut r = 0;
            for c in set.items() {
                match c {
                    Constraint::Toe { .. } => {
                        for k in 0..2 {
                            r2[r + k] = -rates[(r + k, dir)];
                        }
                    }
                    Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => {
                        let dc = if dir == *dof {
                            w * w
                        } else if dir == NQ + *dof {
                            2.0 * w
                        } else {
                            0.0
                        };
                        r2[r] = -dc;
                    }
                }
                r += c.rows();
            }
        } else if dir < NDIR {
            r1[4 + dir - NSTATE] = 1.0;
        } else {
            r1[3] = 1.0;
        }
        let (dqdd, dmu) = lin.kkt.solve(r1, &r2);
        if dir == NDIR {
            spine = (dqdd, dmu);
            continue;
        }
        for i in 0..NQ {
            match dir {
                d if d < NQ => out.qdd_dq[(i, d)] = dqdd[i],
                d if d < NSTATE => out.qdd_dqd[(i, d - NQ)] = dqdd[i],
                d => out.qdd_du[(i, d - NSTATE)] = dqdd[i],
            }
        }
        for i in 0..n {
            match dir {
                d if d < NQ => out.mu_dq[(i, d)] = dmu[i],
                d if d < NSTATE => out.mu_dqd[(i, d - NQ)] = dmu[i],
                d => out.mu_du[(i, d - NSTATE)] = dmu[i],
            }
        }
    }
    Ok((out, spine))
}

/// Write the first `rows` rows of a 12 x C matrix row-major into `out`.
fn write_rows<const C: usize>(m: &nalgebra::SMatrix<f64, NQ, C>, rows: usize, out: &mut [f64]) {
    for i in 0..rows {
        for k in 0..C {
            out[i * C + k] = m[(i, k)];
        }
    }
}

/// [`constrained_dynamics_derivatives`] for each row of `(N, 12)` stacks (`u`: `N x 8`),
/// in parallel, each state first checked against the set's position rows to `tolerance`.
/// Outputs (row-major blocks): `qdd_dq`, `qdd_dqd` `N x 144`; `qdd_du` `N x 96`; `mu_dq`,
/// `mu_dqd` `N x 12 m`; `mu_du` `N x 8 m` (`m` rows of the set).
#[allow(clippy::too_many_arguments)]
pub fn constrained_dynamics_derivatives_batch(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    stabilization: f64,
    tolerance: f64,
    outs: [&mut [f64]; 6],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("u", u, NU)])?;
    let m = set.n_rows();
    let widths = [NQ * NQ, NQ * NQ, NQ * NU, m * NQ, m * NQ, m * NU];
    for_each_row_of(
        "the constrained-dynamics derivatives",
        outs,
        widths,
        n,
        |i, o| {
            let mut ws = Workspace::default();
            let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
            let d = constrained_dynamics_derivatives(
                model,
                set,
                t,
                &state_row(q, i),
                &state_row(qd, i),
                &ui,
                stabilization,
                &mut ws,
            )?;
            set.check_satisfied(&ws.rows, tolerance, None, ("q", "qd"))?;
            write_rows(&d.qdd_dq, NQ, o[0]);
            write_rows(&d.qdd_dqd, NQ, o[1]);
            write_rows(&d.qdd_du, NQ, o[2]);
            write_rows(&d.mu_dq, m, o[3]);
            write_rows(&d.mu_dqd, m, o[4]);
            write_rows(&d.mu_du, m, o[5]);
            Ok(())
        },
    )
}

/// `d qdd/d(parameters)` (12 x 18) and `d mu/d(parameters)` (rows `0..n`) of the
/// constrained dynamics, columns in the order of
/// [`crate::inverse_dynamics_derivatives::PARAMETER_NAMES`]: the linearised KKT system of
/// [`constrained_dynamics_derivatives`] along the parameter directions (the ground points,
/// joint targets and torques held fixed).
#[allow(clippy::too_many_arguments)]
pub fn constrained_dynamics_parameter_derivatives(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    u: &VecU,
    stabilization: f64,
    ws: &mut Workspace,
) -> Result<(MatQP, MatQP)> {
    constrained_parameter_derivatives_at(
        model,
        set,
        t,
        q,
        qd,
        &generalized_torque(u),
        stabilization,
        ws,
    )
}

/// [`constrained_dynamics_parameter_derivatives`] for the generalised force `tau` (held
/// fixed).
#[allow(clippy::too_many_arguments)]
pub fn constrained_parameter_derivatives_at(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    ws: &mut Workspace,
) -> Result<(MatQP, MatQP)> {
    let lin = parameter_linearisation(model, set, t, q, qd, tau, stabilization, ws)?;
    let (terms, kkt) = (&lin.terms, &lin.kkt);
    let rates = toe_row_rates(set, terms, stabilization);
    let (mut dqdd_dp, mut dmu_dp) = (MatQP::zeros(), MatQP::zeros());
    for dir in 0..NPARAM {
        let r1 = VecQ::from_fn(|i, _| -terms.tau[i].d[dir]);
        let mut r2 = VecQ::zeros();
        let mut r = 0;
        for c in set.items() {
            if let Constraint::Toe { .. } = c {
                for k in 0..2 {
                    r2[r + k] = -rates[(r + k, dir)];
                }
            }
            r += c.rows();
        }
        let (dqdd, dmu) = kkt.solve(r1, &r2);
        dqdd_dp.set_column(dir, &dqdd);
        dmu_dp.set_column(dir, &dmu);
    }
    Ok((dqdd_dp, dmu_dp))
}

/// [`constrained_dynamics_parameter_derivatives`] for each row of `(N, 12)` stacks, each
/// state first checked against the set's position rows to `tolerance`: `dqdd_dp` is
/// `N x 216`, `dmu_dp` `N x 18 m` (row-major blocks).
#[allow(clippy::too_many_arguments)]
pub fn constrained_dynamics_parameter_derivatives_batch(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    stabilization: f64,
    tolerance: f64,
    outs: [&mut [f64]; 2],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("u", u, NU)])?;
    let m = set.n_rows();
    for_each_row_of(
        "the constrained-dynamics parameter derivatives",
        outs,
        [NQ * NPARAM, m * NPARAM],
        n,
        |i, o| {
            let mut ws = Workspace::default();
            let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
            let (a, b) = constrained_dynamics_parameter_derivatives(
                model,
                set,
                t,
                &state_row(q, i),
                &state_row(qd, i),
                &ui,
                stabilization,
                &mut ws,
            )?;
            set.check_satisfied(&ws.rows, tolerance, None, ("q", "qd"))?;
            write_rows(&a, NQ, o[0]);
            write_rows(&b, m, o[1]);
            Ok(())
        },
    )
}
