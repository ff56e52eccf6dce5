//! The RK4 of [`crate::integrator`] for four runs at a time: each lane holds one run
//! ([`Phase`]) with its own constraint set (of one shared [`Layout`]), torques, times and
//! step size; the evaluations of a regular step (stages k2, k3, k4, the projection of the
//! new state and its evaluation) are computed for the four runs together by
//! [`evaluate_lanes`]. Everything else is the scalar integrator's own code, run per lane:
//! the start of a run, the range check of every stage, the constraint check after the
//! projection, the energy balance, the events (a step in which an event fires is re-taken
//! by the scalar step-size search), the record. A lane whose evaluation the kernel flags
//! (M not positive definite, a toe row failing the pivot test) or whose projected state
//! fails the constraint check is evaluated again by the scalar functions, which re-project,
//! fall back to the general Schur complement or report the error. A run that ends leaves
//! its lane and the next run takes it.
//!
//! The runs must have torques that are a function of time and of the evaluation count
//! ([`crate::integrator::time_based`]); the results agree with [`crate::integrator::simulate`]
//! to round-off.

use super::constrained::{evaluate_lanes, LaneEval, LaneInput, Layout, Mode};
use super::{F, LANES};
use crate::error::{Error, Result};
use crate::forward_dynamics::{project_into, ConstrainedAcceleration};
use crate::integrator::{out_of_range, EvalInfo, Phase, Trajectory, MAX_STATE};
use crate::kinematics::VecQ;
use crate::model::{Model, NQ, NTOE, NU};

/// Run `n` runs to their end, four at a time: `start(i)` begins run `i` (its
/// [`Phase::start`]); every run must have time-based torques and a constraint set of
/// `layout`. Results in the order of `i`.
pub(crate) fn simulate_lanes<'a, S>(model: &'a Model, layout: &Layout, n: usize, mut start: S) -> Vec<Result<Trajectory>>
where
    S: FnMut(usize) -> Result<Phase<'a>>,
{
    let mut out: Vec<Option<Result<Trajectory>>> = (0..n).map(|_| None).collect();
    let mut slots: [Option<(usize, Phase<'a>)>; LANES] = [None, None, None, None];
    let mut next = 0;
    let mut ev = LaneEval::default();
    let mut inp: Option<LaneInput<'a>> = None;
    loop {
        for slot in slots.iter_mut() {
            while slot.is_none() && next < n {
                let i = next;
                next += 1;
                match start(i) {
                    Ok(phase) if !phase.done => *slot = Some((i, phase)),
                    Ok(phase) => out[i] = Some(Ok(phase.finish())),
                    Err(e) => out[i] = Some(Err(e)),
                }
            }
        }
        let Some(first) = slots.iter().flatten().next() else { break };
        let inp = inp.get_or_insert_with(|| LaneInput::for_set(first.1.st.set));
        let errors = step_lanes(model, layout, &mut slots, inp, &mut ev);
        for (slot, error) in slots.iter_mut().zip(errors) {
            let finished = error.is_some() || slot.as_ref().is_some_and(|(_, p)| p.done);
            if finished {
                let (i, phase) = slot.take().expect("a finished lane holds a run");
                out[i] = Some(match error {
                    Some(e) => Err(e),
                    None => Ok(phase.finish()),
                });
            }
        }
    }
    out.into_iter().map(|r| r.expect("every run was simulated")).collect()
}

#[inline(always)]
fn column(v: &[F; NQ], l: usize) -> VecQ {
    VecQ::from_fn(|i, _| v[i][l])
}

/// The inputs of the live lanes (`live[l]`); the other lanes repeat the first live one.
/// With `torques`, each live lane's state is range-checked as by
/// [`crate::integrator::Stepper::eval`] (a lane out of range dies with its error) and its
/// torques evaluated and counted ([`crate::integrator::Stepper::stage_torques`]).
#[allow(clippy::too_many_arguments)]
fn inputs<'s>(
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    live: &mut [bool; LANES],
    errors: &mut [Option<Error>; LANES],
    t: &[f64; LANES],
    q: &[VecQ; LANES],
    qd: &[VecQ; LANES],
    torques: bool,
    inp: &mut LaneInput<'s>,
) -> bool {
    let Some(first) = (0..LANES).find(|&l| live[l]) else { return false };
    for l in 0..LANES {
        let src = if live[l] { l } else { first };
        for i in 0..NQ {
            inp.q[i][l] = q[src][i];
            inp.qd[i][l] = qd[src][i];
        }
    }
    if torques {
        // the range check of Stepper::eval, for the four lanes at once
        let mut out_of = [false; LANES];
        for i in 0..NQ {
            for l in 0..LANES {
                out_of[l] |= !(inp.q[i][l].abs() <= MAX_STATE) | !(inp.qd[i][l].abs() <= MAX_STATE);
            }
        }
        for l in 0..LANES {
            if !live[l] {
                continue;
            }
            if out_of[l] {
                errors[l] = Some(out_of_range(t[l], &q[l], &qd[l]));
                live[l] = false;
                continue;
            }
            let u = slots[l].as_mut().expect("a live lane holds a run").1.st.stage_torques(t[l]);
            for i in 0..4 {
                inp.tau[i][l] = 0.0;
            }
            for k in 0..NU {
                inp.tau[4 + k][l] = u[k];
            }
        }
    }
    // the first live lane again (one may have died in its range check)
    let Some(first) = (0..LANES).find(|&l| live[l]) else { return false };
    for l in 0..LANES {
        let src = if live[l] { l } else { first };
        let st = &slots[src].as_ref().expect("live").1.st;
        inp.t[l] = t[src];
        inp.w[l] = st.w;
        inp.sets[l] = st.set;
        if src != l {
            for i in 0..NQ {
                inp.q[i][l] = q[src][i];
                inp.qd[i][l] = qd[src][i];
                inp.tau[i][l] = inp.tau[i][src];
            }
        }
    }
    true
}

/// qdd of a stage of the live lanes; a lane the kernel flags is evaluated by the scalar
/// [`crate::integrator::Stepper::eval`] (a failure there ends its run).
#[allow(clippy::too_many_arguments)]
fn stage<'s>(
    model: &Model,
    layout: &Layout,
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    live: &mut [bool; LANES],
    errors: &mut [Option<Error>; LANES],
    t: &[f64; LANES],
    q: &[VecQ; LANES],
    qd: &[VecQ; LANES],
    inp: &mut LaneInput<'s>,
    ev: &mut LaneEval,
) -> [VecQ; LANES] {
    let mut qdd = [VecQ::zeros(); LANES];
    if !inputs(slots, live, errors, t, q, qd, true, inp) {
        return qdd;
    }
    evaluate_lanes(model, layout, inp, Mode::Stage, ev);
    for l in 0..LANES {
        if !live[l] {
            continue;
        }
        if ev.bad & (1 << l) == 0 {
            qdd[l] = column(&ev.x, l);
            continue;
        }
        let st = &mut slots[l].as_mut().expect("live").1.st;
        st.uncount();
        match st.eval(t[l], &q[l], &qd[l]) {
            Ok(a) => qdd[l] = a.qdd,
            Err(e) => {
                errors[l] = Some(e);
                live[l] = false;
            }
        }
    }
    qdd
}

/// One step of every run in `slots` that has not ended; returns the error of each lane
/// whose run failed in it.
fn step_lanes<'s>(
    model: &Model,
    layout: &Layout,
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    inp: &mut LaneInput<'s>,
    ev: &mut LaneEval,
) -> [Option<Error>; LANES] {
    let mut errors: [Option<Error>; LANES] = [None, None, None, None];
    let mut live = [false; LANES];
    let (mut t0, mut h, mut t_new) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
    let (mut q, mut qd, mut k1v) = ([VecQ::zeros(); LANES], [VecQ::zeros(); LANES], [VecQ::zeros(); LANES]);
    for l in 0..LANES {
        if let Some((_, p)) = slots[l].as_ref() {
            live[l] = !p.done;
            t0[l] = p.t;
            t_new[l] = p.next_time();
            h[l] = t_new[l] - p.t;
            (q[l], qd[l], k1v[l]) = (p.q, p.qd, p.acc.qdd);
        }
    }
    let (mut ts, mut qs, mut vs) = ([0.0; LANES], [VecQ::zeros(); LANES], [VecQ::zeros(); LANES]);
    // k2, k3, k4 as in Stepper::step
    let k1q = qd;
    for l in 0..LANES {
        ts[l] = t0[l] + h[l] / 2.0;
        qs[l] = q[l] + k1q[l] * (h[l] / 2.0);
        vs[l] = qd[l] + k1v[l] * (h[l] / 2.0);
    }
    let k2v = stage(model, layout, slots, &mut live, &mut errors, &ts, &qs, &vs, inp, ev);
    let k2q = vs;
    for l in 0..LANES {
        qs[l] = q[l] + k2q[l] * (h[l] / 2.0);
        vs[l] = qd[l] + k2v[l] * (h[l] / 2.0);
    }
    let k3v = stage(model, layout, slots, &mut live, &mut errors, &ts, &qs, &vs, inp, ev);
    let k3q = vs;
    for l in 0..LANES {
        ts[l] = t0[l] + h[l];
        qs[l] = q[l] + k3q[l] * h[l];
        vs[l] = qd[l] + k3v[l] * h[l];
    }
    let k4v = stage(model, layout, slots, &mut live, &mut errors, &ts, &qs, &vs, inp, ev);
    let k4q = vs;
    let (mut qn, mut vn) = ([VecQ::zeros(); LANES], [VecQ::zeros(); LANES]);
    for l in 0..LANES {
        if !live[l] {
            continue;
        }
        qn[l] = q[l] + (k1q[l] + k2q[l] * 2.0 + k3q[l] * 2.0 + k4q[l]) * (h[l] / 6.0);
        vn[l] = qd[l] + (k1v[l] + k2v[l] * 2.0 + k3v[l] * 2.0 + k4v[l]) * (h[l] / 6.0);
        if qn[l].iter().chain(vn[l].iter()).any(|v| !(v.abs() <= MAX_STATE)) {
            errors[l] = Some(out_of_range(ts[l], &qn[l], &vn[l]));
            live[l] = false;
        }
    }
    // the projection onto the constraints at t + h
    let project: [bool; LANES] = std::array::from_fn(|l| live[l] && layout.n > 0 && slots[l].as_ref().is_some_and(|(_, p)| p.st.project));
    if project.iter().any(|&p| p) {
        if inputs(slots, &mut live, &mut errors, &ts, &qn, &vn, false, inp) {
            evaluate_lanes(model, layout, inp, Mode::Projection, ev);
            for l in 0..LANES {
                if !(project[l] && live[l]) {
                    continue;
                }
                if ev.bad & (1 << l) == 0 {
                    qn[l] -= column(&ev.x, l);
                    vn[l] -= column(&ev.y, l);
                    continue;
                }
                let st = &mut slots[l].as_mut().expect("live").1.st;
                if let Err(e) = project_into(model, st.set, ts[l], &mut qn[l], &mut vn[l], &mut st.ws) {
                    errors[l] = Some(e);
                    live[l] = false;
                }
            }
        }
    }
    // the evaluation of the new state (the next step's k1), its check and the step's end
    if !inputs(slots, &mut live, &mut errors, &t_new, &qn, &vn, true, inp) {
        return errors;
    }
    evaluate_lanes(model, layout, inp, Mode::Dynamics, ev);
    for l in 0..LANES {
        if !live[l] {
            continue;
        }
        let phase = &mut slots[l].as_mut().expect("live").1;
        let tol = phase.st.tol;
        let n = layout.n;
        let fine = ev.bad & (1 << l) == 0
            && !(project[l] && (0..n).any(|r| !(ev.err[r][l].abs() <= tol) || !(ev.err_rate[r][l].abs() <= tol)));
        let result = if fine {
            let mut acc = ConstrainedAcceleration { qdd: column(&ev.x, l), multipliers: VecQ::zeros(), n };
            for r in 0..n {
                acc.multipliers[r] = ev.y[r][l];
            }
            let u = phase.st.u;
            let mut power = 0.0;
            for k in 0..NU {
                power += u[k] * vn[l][4 + k];
            }
            for r in 0..n {
                power += acc.multipliers[r] * ev.a_qd[r][l];
            }
            let toe_y: [f64; NTOE] = std::array::from_fn(|k| ev.toe_y[k][l]);
            let info = EvalInfo { toe_y, energy: ev.kinetic[l] + ev.potential[l], power, kinetic: ev.kinetic[l] };
            phase.accept(qn[l], vn[l], acc, &info)
        } else {
            // re-evaluated (and re-projected until it holds) by the scalar path
            phase.st.uncount();
            phase.st.eval_projected(t_new[l], &mut qn[l], &mut vn[l]).and_then(|acc| {
                let info = phase.st.info(&qn[l], &vn[l], &acc);
                phase.accept(qn[l], vn[l], acc, &info)
            })
        };
        if let Err(e) = result {
            errors[l] = Some(e);
        }
    }
    errors
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::{Constraint, ConstraintSet, JointPath};
    use crate::forward_dynamics::impact;
    use crate::integrator::{simulate, SimOptions, Torques};
    use crate::kinematics::Kinematics;
    use crate::lanes::constrained::FORCE_BAD;
    use crate::model::RobotParams;

    #[test]
    fn flagged_lanes_are_evaluated_by_the_scalar_path_bit_for_bit() {
        // lanes 0 and 2 flagged at every evaluation: their runs go through the scalar
        // fallbacks only and must give the bits of simulate; lanes 1 and 3 its values
        let mut p = RobotParams::bqr3();
        p.k_s = 40.0;
        let model = Model::new(p).unwrap();
        let q0 = VecQ::from_column_slice(&[0.0, 0.5, 0.05, -0.3, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8]);
        let kin = Kinematics::at(&model, &q0);
        let mut items = vec![Constraint::Toe { toe: 2, point: kin.toe[2] }, Constraint::Toe { toe: 3, point: kin.toe[3] }];
        for d in 4..8 {
            items.push(Constraint::Lock { dof: d, angle: q0[d] });
        }
        items.push(Constraint::Path { dof: 3, path: JointPath::Harmonic { offset: 0.0, amplitude: -0.3, omega: 10.0, phase: 0.0 } });
        let set = ConstraintSet::new(items).unwrap();
        let torques = Torques::table(vec![0.0, 0.2], vec![[0.0, 0.0, 0.0, 0.0, 40.0, 10.0, 40.0, 10.0], [0.0; NU]]).unwrap();
        let opts = SimOptions { t_end: 0.03, dt: 1e-4, liftoff: true, ..SimOptions::default() };
        let qd0: Vec<VecQ> = (0..4)
            .map(|k| impact(&model, &set, 0.0, &q0, &VecQ::from_fn(|i, _| 0.05 * ((i + 3 * k) as f64).sin())).unwrap().0)
            .collect();
        let layout = Layout::of(&set);
        FORCE_BAD.with(|f| f.set(0b0101));
        let lanes = simulate_lanes(&model, &layout, 4, |k| Phase::start(&model, &set, &q0, &qd0[k], &torques, &opts));
        FORCE_BAD.with(|f| f.set(0));
        for (k, got) in lanes.iter().enumerate() {
            let got = got.as_ref().unwrap();
            let want = simulate(&model, &set, &q0, &qd0[k], &torques, &opts).unwrap();
            assert_eq!(got.len(), want.len());
            if k % 2 == 0 {
                assert_eq!(got, &want, "flagged lane {k}");
            } else {
                let err = got.q.iter().zip(&want.q).fold(0.0f64, |e, (a, b)| e.max((a - b).abs()));
                assert!(err < 1e-12, "lane {k}: {err}");
            }
        }
    }
}
