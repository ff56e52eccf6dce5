//! Constraint rows `A(q) qdd = b` of MODEL.md section 5: a toe held at a ground
//! point, a joint locked at an angle, a joint following a prescribed trajectory.
//!
//! Each constraint contributes rows of `Phi(q, t) = 0`:
//!
//! | kind | rows | Phi | A = dPhi/dq | acceleration right-hand side |
//! |---|---|---|---|---|
//! | toe `i` held at `p` | 2 | `P_i(q) - p` | `J_i` | `-Jdot_i qd` |
//! | joint `k` locked at `a` | 1 | `q_k - a` | `e_k^T` | `0` |
//! | joint `k` on path `theta(t)` | 1 | `q_k - theta(t)` | `e_k^T` | `theta''(t)` |
//!
//! The drift of `Phi` and `dPhi/dt` is held down with Baumgarte terms (see
//! [`crate::forward_dynamics`](mod@crate::forward_dynamics)).

use crate::error::{check_finite, Error, Result};
use crate::kinematics::{Kinematics, MatQ, VecQ, V2};
use crate::model::{Model, COORDINATE_NAMES, NQ, NTOE, TOE_NAMES};

/// Largest angle magnitude a lock or prescribed path may ask for \[rad\].
pub const MAX_ANGLE: f64 = 1e6;

/// Largest acceleration amplitude of a harmonic path \[rad/s^2\] (beyond it the
/// multiplier that drives the joint is not representable in any meaningful unit).
pub const MAX_PATH_ACCELERATION: f64 = 1e12;

/// A cubic Hermite spline through `(t_k, angle_k, rate_k)`; outside the table it
/// continues linearly with the end rate.
///
/// The table's cubics cover the closed interval `[t_0, t_last]`: at the first knot the
/// acceleration is the first cubic's at its start, at the last knot the last cubic's at
/// its end (a run of RK4 that starts or ends there evaluates its first or last stage on
/// the knot and keeps its order); only strictly outside the table is the acceleration 0.
/// At an interior knot the acceleration jumps; there the value is the following cubic's
/// at its start (the cubic of a run that starts on the knot), so a run that ends on an
/// interior knot is given a table that ends there.
#[derive(Debug, Clone, PartialEq)]
pub struct HermiteTable {
    t: Vec<f64>,
    y: Vec<f64>,
    yd: Vec<f64>,
}

impl HermiteTable {
    /// Build from knots; `t` must be strictly increasing, all arrays of one length >= 2, finite.
    pub fn new(t: Vec<f64>, y: Vec<f64>, yd: Vec<f64>) -> Result<Self> {
        if t.len() < 2 {
            return Err(Error::arg(
                "t",
                format!("needs at least 2 knots, got {}", t.len()),
            ));
        }
        if y.len() != t.len() || yd.len() != t.len() {
            return Err(Error::arg(
                "angle/rate",
                format!(
                    "lengths {} and {} must equal len(t) = {}",
                    y.len(),
                    yd.len(),
                    t.len()
                ),
            ));
        }
        check_finite("t", &t)?;
        check_finite("angle", &y)?;
        check_finite("rate", &yd)?;
        if let Some(k) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::arg(
                "t",
                format!("must be strictly increasing (t[{}] >= t[{}])", k, k + 1),
            ));
        }
        Ok(HermiteTable { t, y, yd })
    }

    /// The knots: times, angles and rates.
    pub fn knots(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.t, &self.y, &self.yd)
    }

    /// (angle, rate, acceleration) at time `s`.
    pub fn eval(&self, s: f64) -> (f64, f64, f64) {
        let n = self.t.len();
        if s < self.t[0] {
            return (self.y[0] + self.yd[0] * (s - self.t[0]), self.yd[0], 0.0);
        }
        if s > self.t[n - 1] {
            return (
                self.y[n - 1] + self.yd[n - 1] * (s - self.t[n - 1]),
                self.yd[n - 1],
                0.0,
            );
        }
        // the cubic [t_k, t_k+1] holding s; the last knot belongs to the last cubic
        let k = self
            .t
            .partition_point(|&tk| tk <= s)
            .saturating_sub(1)
            .min(n - 2);
        let (t0, t1) = (self.t[k], self.t[k + 1]);
        let h = t1 - t0;
        let x = (s - t0) / h;
        let (y0, y1, m0, m1) = (self.y[k], self.y[k + 1], self.yd[k] * h, self.yd[k + 1] * h);
        let x2 = x * x;
        let x3 = x2 * x;
        let y = (2.0 * x3 - 3.0 * x2 + 1.0) * y0
            + (x3 - 2.0 * x2 + x) * m0
            + (-2.0 * x3 + 3.0 * x2) * y1
            + (x3 - x2) * m1;
        let dy = (6.0 * x2 - 6.0 * x) * y0
            + (3.0 * x2 - 4.0 * x + 1.0) * m0
            + (-6.0 * x2 + 6.0 * x) * y1
            + (3.0 * x2 - 2.0 * x) * m1;
        let ddy = (12.0 * x - 6.0) * y0
            + (6.0 * x - 4.0) * m0
            + (-12.0 * x + 6.0) * y1
            + (6.0 * x - 2.0) * m1;
        (y, dy / h, ddy / (h * h))
    }
}

/// A prescribed joint trajectory theta(t).
#[derive(Debug, Clone, PartialEq)]
pub enum JointPath {
    /// `theta(t) = offset + amplitude cos(omega t + phase)`. Eq. 22 of the paper is
    /// `phi_s0 sin(pi t / T_TO + pi/2)` = amplitude `phi_s0`, omega `pi / T_TO`, phase 0.
    Harmonic {
        /// Constant part \[rad\].
        offset: f64,
        /// Amplitude \[rad\].
        amplitude: f64,
        /// Angular frequency \[rad/s\].
        omega: f64,
        /// Phase \[rad\].
        phase: f64,
    },
    /// A cubic Hermite table.
    Table(HermiteTable),
}

impl JointPath {
    /// (angle, rate, acceleration) at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        match self {
            JointPath::Harmonic {
                offset,
                amplitude,
                omega,
                phase,
            } => {
                let (s, c) = (omega * t + phase).sin_cos();
                (
                    offset + amplitude * c,
                    -amplitude * omega * s,
                    -amplitude * omega * omega * c,
                )
            }
            JointPath::Table(tab) => tab.eval(t),
        }
    }
}

/// One constraint of the set.
#[derive(Debug, Clone, PartialEq)]
pub enum Constraint {
    /// Toe `toe` (0..4: FL, FR, BL, BR) held at the ground point `point`.
    Toe {
        /// Toe index.
        toe: usize,
        /// World point \[m\].
        point: V2,
    },
    /// Coordinate `dof` locked at `angle`.
    Lock {
        /// Coordinate index 0..12.
        dof: usize,
        /// Value held.
        angle: f64,
    },
    /// Coordinate `dof` following `path`.
    Path {
        /// Coordinate index 0..12.
        dof: usize,
        /// The prescribed trajectory.
        path: JointPath,
    },
}

impl Constraint {
    /// Number of rows this constraint adds.
    pub fn rows(&self) -> usize {
        match self {
            Constraint::Toe { .. } => 2,
            _ => 1,
        }
    }
}

/// A validated set of constraints: at most 12 rows, each toe and coordinate at most once.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConstraintSet {
    items: Vec<Constraint>,
    rows: usize,
    toe_row: [Option<usize>; NTOE],
}

/// The rows of a constraint set evaluated at one state (first `n` rows used).
#[derive(Debug, Clone, Copy)]
pub struct ConstraintRows {
    /// Number of rows.
    pub n: usize,
    /// `A = dPhi/dq`, rows `0..n`.
    pub a: MatQ,
    /// `Phi(q, t)`.
    pub err: VecQ,
    /// `dPhi/dt = A qd - db/dt`.
    pub err_rate: VecQ,
    /// The acceleration right-hand side without stabilisation: `b'' - Adot qd`.
    pub acc: VecQ,
}

impl Default for ConstraintRows {
    fn default() -> Self {
        ConstraintRows {
            n: 0,
            a: MatQ::zeros(),
            err: VecQ::zeros(),
            err_rate: VecQ::zeros(),
            acc: VecQ::zeros(),
        }
    }
}

impl ConstraintSet {
    /// Validate and build. Errors name the offending constraint.
    pub fn new(items: Vec<Constraint>) -> Result<Self> {
        let mut rows = 0;
        let mut toe_row = [None; NTOE];
        let mut dof_used = [false; NQ];
        for (k, c) in items.iter().enumerate() {
            match c {
                Constraint::Toe { toe, point } => {
                    if *toe >= NTOE {
                        return Err(Error::InvalidConstraint(format!(
                            "constraint {k}: toe index {toe} out of range 0..4 (FL, FR, BL, BR)"
                        )));
                    }
                    if toe_row[*toe].is_some() {
                        return Err(Error::InvalidConstraint(format!(
                            "constraint {k}: toe {} is held twice",
                            TOE_NAMES[*toe]
                        )));
                    }
                    if !(point.x.is_finite() && point.y.is_finite()) {
                        return Err(Error::InvalidConstraint(format!(
                            "constraint {k}: ground point of toe {} must be finite",
                            TOE_NAMES[*toe]
                        )));
                    }
                    toe_row[*toe] = Some(rows);
                }
                Constraint::Lock { dof, angle } => {
                    Self::check_dof(k, *dof, &mut dof_used)?;
                    if !(angle.is_finite() && angle.abs() <= MAX_ANGLE) {
                        return Err(Error::InvalidConstraint(format!(
                            "constraint {k}: lock value of {} must be finite with magnitude at most {MAX_ANGLE:.0e}, got {angle}",
                            COORDINATE_NAMES[*dof]
                        )));
                    }
                }
                Constraint::Path { dof, path } => {
                    Self::check_dof(k, *dof, &mut dof_used)?;
                    if let JointPath::Harmonic {
                        offset,
                        amplitude,
                        omega,
                        phase,
                    } = path
                    {
                        if ![offset, amplitude, omega, phase]
                            .iter()
                            .all(|v| v.is_finite())
                        {
                            return Err(Error::InvalidConstraint(format!(
                                "constraint {k}: harmonic path of {} must have finite parameters",
                                COORDINATE_NAMES[*dof]
                            )));
                        }
                        // the angle, rate and acceleration must stay finite: |a w^2| and |offset| + |a| bounded
                        if !(offset.abs() + amplitude.abs() <= MAX_ANGLE
                            && (amplitude * omega * omega).abs() <= MAX_PATH_ACCELERATION)
                        {
                            return Err(Error::InvalidConstraint(format!(
                                "constraint {k}: harmonic path of {} out of range: |offset| + |amplitude| = {:.3e} rad \
                                 (at most {MAX_ANGLE:.0e}) and |amplitude omega^2| = {:.3e} rad/s^2 (at most {MAX_PATH_ACCELERATION:.0e})",
                                COORDINATE_NAMES[*dof],
                                offset.abs() + amplitude.abs(),
                                (amplitude * omega * omega).abs()
                            )));
                        }
                    }
                }
            }
            rows += c.rows();
        }
        if rows > NQ {
            return Err(Error::InvalidConstraint(format!(
                "{rows} constraint rows for {NQ} coordinates: at most {NQ} independent rows exist"
            )));
        }
        Ok(ConstraintSet {
            items,
            rows,
            toe_row,
        })
    }

    fn check_dof(k: usize, dof: usize, used: &mut [bool; NQ]) -> Result<()> {
        if dof >= NQ {
            return Err(Error::InvalidConstraint(format!(
                "constraint {k}: coordinate index {dof} out of range 0..12"
            )));
        }
        if used[dof] {
            return Err(Error::InvalidConstraint(format!(
                "constraint {k}: coordinate {} is constrained twice",
                COORDINATE_NAMES[dof]
            )));
        }
        used[dof] = true;
        Ok(())
    }

    /// The empty set (free motion).
    pub fn empty() -> Self {
        Self::default()
    }

    /// The constraints, in the order given.
    pub fn items(&self) -> &[Constraint] {
        &self.items
    }

    /// Total number of rows (= number of multipliers).
    pub fn n_rows(&self) -> usize {
        self.rows
    }

    /// First row of toe `i`'s two rows, if that toe is held.
    pub fn toe_row(&self, toe: usize) -> Option<usize> {
        self.toe_row[toe]
    }

    /// Move the ground point of the row holding toe `toe` to `point`, in place (the
    /// layout of the rows is unchanged): a set whose toes follow a moving reference
    /// without being rebuilt. An error if the toe is not held or `point` is not finite.
    pub fn move_toe(&mut self, toe: usize, point: V2) -> Result<()> {
        if !(point.x.is_finite() && point.y.is_finite()) {
            return Err(Error::InvalidConstraint(format!(
                "the ground point of toe {} must be finite",
                TOE_NAMES[toe.min(NTOE - 1)]
            )));
        }
        for c in self.items.iter_mut() {
            if let Constraint::Toe { toe: k, point: p } = c {
                if *k == toe {
                    *p = point;
                    return Ok(());
                }
            }
        }
        Err(Error::InvalidConstraint(format!(
            "toe index {toe} is not held by the set"
        )))
    }
    /// A description of row `r`, e.g. `"row 1 (constraint 0: ToeContact BL, y)"`.
    pub fn row_label(&self, r: usize) -> String {
        let mut first = 0;
        for (k, c) in self.items.iter().enumerate() {
            if r < first + c.rows() {
                let what = match c {
                    Constraint::Toe { toe, .. } => {
                        format!(
                            "ToeContact {}, {}",
                            TOE_NAMES[*toe],
                            if r == first { "x" } else { "y" }
                        )
                    }
                    Constraint::Lock { dof, .. } => format!("JointLock {}", COORDINATE_NAMES[*dof]),
                    Constraint::Path { dof, .. } => {
                        format!("JointTrajectory {}", COORDINATE_NAMES[*dof])
                    }
                };
                return format!("row {r} (constraint {k}: {what})");
            }
            first += c.rows();
        }
        format!("row {r}")
    }

    /// The row of `values[..n]` with the largest magnitude and that magnitude (NaN wins).
    pub fn worst_row(values: &VecQ, n: usize) -> Option<(usize, f64)> {
        let mut worst: Option<(usize, f64)> = None;
        for (r, v) in values.iter().take(n).enumerate() {
            let a = v.abs();
            if a.is_nan() {
                return Some((r, a));
            }
            if worst.map_or(true, |(_, w)| a > w) {
                worst = Some((r, a));
            }
        }
        worst
    }

    /// `Err(ConstraintViolated)` naming the worst row if `|Phi| > tol` (and, with
    /// `rate_tol`, if `|dPhi/dt| > rate_tol`) for rows evaluated into `rows`.
    pub fn check_satisfied(
        &self,
        rows: &ConstraintRows,
        tol: f64,
        rate_tol: Option<f64>,
        names: (&'static str, &'static str),
    ) -> Result<()> {
        if let Some((r, e)) = Self::worst_row(&rows.err, rows.n) {
            if !(e <= tol) {
                return Err(Error::ConstraintViolated {
                    what: names.0,
                    row: self.row_label(r),
                    error: e,
                    tolerance: tol,
                });
            }
        }
        if let Some(rt) = rate_tol {
            if let Some((r, e)) = Self::worst_row(&rows.err_rate, rows.n) {
                if !(e <= rt) {
                    return Err(Error::ConstraintViolated {
                        what: names.1,
                        row: self.row_label(r),
                        error: e,
                        tolerance: rt,
                    });
                }
            }
        }
        Ok(())
    }

    /// Check that `(q, qd)` satisfies the rows at time `t`: `|Phi| <= tol` and, if `qd`
    /// is given, `|dPhi/dt| <= tol` (per second); the error names the worst row.
    /// `names` are the words for the positions and the velocities in the message.
    pub fn check_state(
        &self,
        model: &Model,
        t: f64,
        q: &VecQ,
        qd: Option<&VecQ>,
        tol: f64,
        names: (&'static str, &'static str),
    ) -> Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let zero = VecQ::zeros();
        let v = qd.unwrap_or(&zero);
        let kin = Kinematics::at_velocity(model, q, v);
        let mut rows = ConstraintRows::default();
        self.evaluate(model, &kin, t, q, v, &mut rows);
        self.check_satisfied(&rows, tol, qd.map(|_| tol), names)
    }

    /// Evaluate every row. `kin` must hold positions, velocities and the `qdd = 0`
    /// accelerations (so that `kin.a_toe[i] = Jdot_i qd`).
    pub fn evaluate(
        &self,
        model: &Model,
        kin: &Kinematics,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        out: &mut ConstraintRows,
    ) {
        out.n = self.rows;
        let mut r = 0;
        for c in &self.items {
            match c {
                Constraint::Toe { toe, point } => {
                    let j = kin.toe_jacobian(model, *toe);
                    for k in 0..2 {
                        for col in 0..NQ {
                            out.a[(r + k, col)] = j[(k, col)];
                        }
                    }
                    let e = kin.toe[*toe] - point;
                    let v = kin.v_toe[*toe];
                    let a = kin.a_toe[*toe];
                    for k in 0..2 {
                        out.err[r + k] = e[k];
                        out.err_rate[r + k] = v[k];
                        out.acc[r + k] = -a[k];
                    }
                    r += 2;
                }
                Constraint::Lock { dof, angle } => {
                    out.a.row_mut(r).fill(0.0);
                    out.a[(r, *dof)] = 1.0;
                    out.err[r] = q[*dof] - angle;
                    out.err_rate[r] = qd[*dof];
                    out.acc[r] = 0.0;
                    r += 1;
                }
                Constraint::Path { dof, path } => {
                    let (th, thd, thdd) = path.eval(t);
                    out.a.row_mut(r).fill(0.0);
                    out.a[(r, *dof)] = 1.0;
                    out.err[r] = q[*dof] - th;
                    out.err_rate[r] = qd[*dof] - thd;
                    out.acc[r] = thdd;
                    r += 1;
                }
            }
        }
        for k in r..NQ {
            out.a.row_mut(k).fill(0.0);
            out.err[k] = 0.0;
            out.err_rate[k] = 0.0;
            out.acc[k] = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::HermiteTable;

    /// The acceleration at the end knots is the cubic's own there (not the linear
    /// continuation's 0), and at an interior knot the following cubic's at its start.
    #[test]
    fn hermite_table_acceleration_at_knots() {
        let tab = HermiteTable::new(
            vec![0.0, 0.1, 0.3],
            vec![0.0, 0.1, -0.2],
            vec![5.0, -2.0, 1.0],
        )
        .unwrap();
        // cubic 0 on [0, 0.1]: y0 = 0, y1 = 0.1, m0 = 0.5, m1 = -0.2 (h = 0.1)
        let (h0, y0, y1, m0, m1) = (0.1, 0.0, 0.1, 0.5, -0.2);
        let start0 = (-6.0 * y0 - 4.0 * m0 + 6.0 * y1 - 2.0 * m1) / (h0 * h0);
        // cubic 1 on [0.1, 0.3]: y0 = 0.1, y1 = -0.2, m0 = -0.4, m1 = 0.2 (h = 0.2)
        let (h1, z0, z1, n0, n1) = (0.2, 0.1, -0.2, -0.4, 0.2);
        let start1 = (-6.0 * z0 - 4.0 * n0 + 6.0 * z1 - 2.0 * n1) / (h1 * h1);
        let end1 = (6.0 * z0 + 2.0 * n0 - 6.0 * z1 + 4.0 * n1) / (h1 * h1);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
        let (y, yd, ydd) = tab.eval(0.0);
        assert!(
            y == 0.0 && yd == 5.0 && close(ydd, start0),
            "first knot: {ydd} vs {start0}"
        );
        let (_, yd, ydd) = tab.eval(0.1);
        assert!(
            close(yd, -2.0) && close(ydd, start1),
            "interior knot: {ydd} vs {start1}"
        );
        let (y, yd, ydd) = tab.eval(0.3);
        assert!(
            close(y, -0.2) && close(yd, 1.0) && close(ydd, end1),
            "last knot: {ydd} vs {end1}"
        );
        // strictly outside: the straight lines of the end rates
        assert_eq!(tab.eval(-0.1).2, 0.0);
        assert_eq!(tab.eval(0.4), (-0.2 + 1.0 * (0.4 - 0.3), 1.0, 0.0));
        // just inside the ends: continuous with the knot values
        assert!(close(tab.eval(1e-12).2, start0) && close(tab.eval(0.3 - 1e-12).2, end1));
    }
}
