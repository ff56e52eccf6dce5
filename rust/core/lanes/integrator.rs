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
use super::{splat, F, LANES};
use crate::error::{Error, Result};
use crate::forward_dynamics::{project_into, ConstrainedAcceleration};
use crate::integrator::{out_of_range, EvalInfo, Phase, Trajectory, MAX_STATE};
use crate::kinematics::VecQ;
use crate::model::{Model, NQ, NTOE, NU};

/// Run `n` runs to their end, four at a time: `start(i)` begins run `i` (its
/// [`Phase::start`]); every run must have time-based torques and a constraint set of
/// `layout`. Results in the order of `i`.
pub(crate) fn simulate_lanes<'a, S>(
    model: &'a Model,
    layout: &Layout,
    n: usize,
    mut start: S,
) -> Vec<Result<Trajectory>>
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
        let Some(first) = slots.iter().flatten().next() else {
            break;
        };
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
    out.into_iter()
        .map(|r| r.expect("every run was simulated"))
        .collect()
}

#[inline(always)]
fn column(v: &[F; NQ], l: usize) -> VecQ {
    VecQ::from_fn(|i, _| v[i][l])
}

#[inline(always)]
fn set_column(v: &mut [F; NQ], l: usize, x: &VecQ) {
    for i in 0..NQ {
        v[i][l] = x[i];
    }
}

/// The first live lane, if any.
#[inline(always)]
fn first_live(live: &[bool; LANES]) -> Option<usize> {
    (0..LANES).find(|&l| live[l])
}

/// Fill the per-lane inputs of an evaluation at the times `t` of the state already in
/// `inp.q`, `inp.qd`: with `torques`, each live lane's state is range-checked as by
/// [`crate::integrator::Stepper::eval`] (a lane out of range dies with its error) and its
/// torques evaluated and counted ([`crate::integrator::Stepper::stage_torques`]). The
/// lanes that are not live take the first live lane's time, state, torques and set.
/// False if no lane is live.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
fn inputs<'s>(
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    live: &mut [bool; LANES],
    errors: &mut [Option<Error>; LANES],
    t: &[f64; LANES],
    torques: bool,
    inp: &mut LaneInput<'s>,
) -> bool {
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
                errors[l] = Some(out_of_range(t[l], &column(&inp.q, l), &column(&inp.qd, l)));
                live[l] = false;
                continue;
            }
            let u = slots[l]
                .as_mut()
                .expect("a live lane holds a run")
                .1
                .st
                .stage_torques(t[l]);
            for i in 0..4 {
                inp.tau[i][l] = 0.0;
            }
            for k in 0..NU {
                inp.tau[4 + k][l] = u[k];
            }
        }
    }
    // the first live lane after the range check
    let Some(first) = first_live(live) else {
        return false;
    };
    for l in 0..LANES {
        let src = if live[l] { l } else { first };
        let st = &slots[src].as_ref().expect("live").1.st;
        inp.t[l] = t[src];
        inp.w[l] = st.w;
        inp.sets[l] = st.set;
        if src != l {
            for i in 0..NQ {
                inp.q[i][l] = inp.q[i][src];
                inp.qd[i][l] = inp.qd[i][src];
                inp.tau[i][l] = inp.tau[i][src];
            }
        }
    }
    true
}

/// qdd of a stage of the live lanes at the state in `inp.q`, `inp.qd` into `qdd`; a lane
/// the kernel flags is evaluated by the scalar [`crate::integrator::Stepper::eval`] (a
/// failure there ends its run). False if no lane is live.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn stage<'s>(
    model: &Model,
    layout: &Layout,
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    live: &mut [bool; LANES],
    errors: &mut [Option<Error>; LANES],
    t: &[f64; LANES],
    inp: &mut LaneInput<'s>,
    ev: &mut LaneEval,
    qdd: &mut [F; NQ],
) -> bool {
    if !inputs(slots, live, errors, t, true, inp) {
        return false;
    }
    evaluate_lanes(model, layout, inp, Mode::Stage, ev);
    *qdd = ev.x;
    for l in 0..LANES {
        if !live[l] || ev.bad & (1 << l) == 0 {
            continue;
        }
        let st = &mut slots[l].as_mut().expect("live").1.st;
        st.uncount();
        match st.eval(t[l], &column(&inp.q, l), &column(&inp.qd, l)) {
            Ok(a) => set_column(qdd, l, &a.qdd),
            Err(e) => {
                errors[l] = Some(e);
                live[l] = false;
            }
        }
    }
    first_live(live).is_some()
}

/// The state of an RK4 stage, `q0 + kq c` and `qd0 + kv c` (the products and sums of
/// [`crate::integrator::Stepper::step`]), into `inp.q` and `inp.qd`; returns its rates
/// (the next stage's `kq`).
#[inline(always)]
fn stage_state(
    inp: &mut LaneInput,
    q0: &[F; NQ],
    qd0: &[F; NQ],
    kq: &[F; NQ],
    kv: &[F; NQ],
    c: &[f64; LANES],
) -> [F; NQ] {
    for i in 0..NQ {
        for l in 0..LANES {
            inp.q[i][l] = q0[i][l] + kq[i][l] * c[l];
            inp.qd[i][l] = qd0[i][l] + kv[i][l] * c[l];
        }
    }
    inp.qd
}

super::dispatch! {
    /// One step of every run in `slots` that has not ended; returns the error of each lane
    /// whose run failed in it. The RK4 sums of [`crate::integrator::Stepper::step`] are
    /// formed for the four lanes at once, in the lane layout the kernel reads, with the
    /// same operations in the same order (so a lane's state has the bits of the scalar step).
    fn step_lanes<'s> => step_kernel(
        model: &Model,
        layout: &Layout,
        slots: &mut [Option<(usize, Phase<'s>)>; LANES],
        inp: &mut LaneInput<'s>,
        ev: &mut LaneEval
    ) -> [Option<Error>; LANES]
}

#[inline(always)]
fn step_kernel<'s>(
    model: &Model,
    layout: &Layout,
    slots: &mut [Option<(usize, Phase<'s>)>; LANES],
    inp: &mut LaneInput<'s>,
    ev: &mut LaneEval,
) -> [Option<Error>; LANES] {
    let mut errors: [Option<Error>; LANES] = [None, None, None, None];
    let mut live = [false; LANES];
    let (mut t0, mut h, mut t_new) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
    let z = [splat(0.0); NQ];
    // the start of the step and its evaluation (k1)
    let (mut q0, mut qd0, mut k1v) = (z, z, z);
    for l in 0..LANES {
        if let Some((_, p)) = slots[l].as_ref() {
            live[l] = !p.done;
            t0[l] = p.t;
            t_new[l] = p.next_time();
            h[l] = t_new[l] - p.t;
            set_column(&mut q0, l, &p.q);
            set_column(&mut qd0, l, &p.qd);
            set_column(&mut k1v, l, &p.acc.qdd);
        }
    }
    let mut ts = [0.0; LANES];
    let (mut k2v, mut k3v, mut k4v) = (z, z, z);
    let half: [f64; LANES] = std::array::from_fn(|l| h[l] / 2.0);
    // k2 at t + h/2 from (q + k1q h/2, qd + k1v h/2), with k1q = qd
    for l in 0..LANES {
        ts[l] = t0[l] + h[l] / 2.0;
    }
    let k2q = stage_state(inp, &q0, &qd0, &qd0, &k1v, &half);
    if !stage(
        model,
        layout,
        slots,
        &mut live,
        &mut errors,
        &ts,
        inp,
        ev,
        &mut k2v,
    ) {
        return errors;
    }
    // k3 at t + h/2 from (q + k2q h/2, qd + k2v h/2)
    let k3q = stage_state(inp, &q0, &qd0, &k2q, &k2v, &half);
    if !stage(
        model,
        layout,
        slots,
        &mut live,
        &mut errors,
        &ts,
        inp,
        ev,
        &mut k3v,
    ) {
        return errors;
    }
    // k4 at t + h from (q + k3q h, qd + k3v h)
    for l in 0..LANES {
        ts[l] = t0[l] + h[l];
    }
    let k4q = stage_state(inp, &q0, &qd0, &k3q, &k3v, &h);
    if !stage(
        model,
        layout,
        slots,
        &mut live,
        &mut errors,
        &ts,
        inp,
        ev,
        &mut k4v,
    ) {
        return errors;
    }
    // the new state, range-checked
    let (mut qn, mut vn) = (z, z);
    for i in 0..NQ {
        for l in 0..LANES {
            qn[i][l] = q0[i][l]
                + (((qd0[i][l] + k2q[i][l] * 2.0) + k3q[i][l] * 2.0) + k4q[i][l]) * (h[l] / 6.0);
            vn[i][l] = qd0[i][l]
                + (((k1v[i][l] + k2v[i][l] * 2.0) + k3v[i][l] * 2.0) + k4v[i][l]) * (h[l] / 6.0);
        }
    }
    let mut out_of = [false; LANES];
    for i in 0..NQ {
        for l in 0..LANES {
            out_of[l] |= !(qn[i][l].abs() <= MAX_STATE) | !(vn[i][l].abs() <= MAX_STATE);
        }
    }
    for l in 0..LANES {
        if !(live[l] && out_of[l]) {
            continue;
        }
        errors[l] = Some(out_of_range(ts[l], &column(&qn, l), &column(&vn, l)));
        live[l] = false;
    }
    // the projection onto the constraints at t + h
    let project: [bool; LANES] = std::array::from_fn(|l| {
        live[l] && layout.n > 0 && slots[l].as_ref().is_some_and(|(_, p)| p.st.project)
    });
    if project.iter().any(|&p| p) {
        (inp.q, inp.qd) = (qn, vn);
        if inputs(slots, &mut live, &mut errors, &ts, false, inp) {
            evaluate_lanes(model, layout, inp, Mode::Projection, ev);
            for l in 0..LANES {
                if !(project[l] && live[l]) {
                    continue;
                }
                if ev.bad & (1 << l) == 0 {
                    for i in 0..NQ {
                        qn[i][l] -= ev.x[i][l];
                        vn[i][l] -= ev.y[i][l];
                    }
                    continue;
                }
                let st = &mut slots[l].as_mut().expect("live").1.st;
                let (mut ql, mut vl) = (column(&qn, l), column(&vn, l));
                match project_into(model, st.set, ts[l], &mut ql, &mut vl, &mut st.ws) {
                    Ok(()) => {
                        set_column(&mut qn, l, &ql);
                        set_column(&mut vn, l, &vl);
                    }
                    Err(e) => {
                        errors[l] = Some(e);
                        live[l] = false;
                    }
                }
            }
        }
    }
    // the evaluation of the new state (the next step's k1), its check and the step's end
    (inp.q, inp.qd) = (qn, vn);
    if !inputs(slots, &mut live, &mut errors, &t_new, true, inp) {
        return errors;
    }
    evaluate_lanes(model, layout, inp, Mode::Dynamics, ev);
    for l in (0..LANES).filter(|&l| live[l]) {
        let phase = &mut slots[l].as_mut().expect("live").1;
        let tol = phase.st.tol;
        let n = layout.n;
        let (mut ql, mut vl) = (column(&qn, l), column(&vn, l));
        let fine = ev.bad & (1 << l) == 0
            && !(project[l]
                && (0..n)
                    .any(|r| !(ev.err[r][l].abs() <= tol) || !(ev.err_rate[r][l].abs() <= tol)));
        let result = if fine {
            let mut acc = ConstrainedAcceleration {
                qdd: column(&ev.x, l),
                multipliers: VecQ::zeros(),
                n,
            };
            for r in 0..n {
                acc.multipliers[r] = ev.y[r][l];
            }
            let u = phase.st.u;
            let mut power = 0.0;
            for k in 0..NU {
                power += u[k] * vl[4 + k];
            }
            for r in 0..n {
                power += acc.multipliers[r] * ev.a_qd[r][l];
            }
            power -= crate::energy::damper_dissipation(model, vl[3]);
            let toe_y: [f64; NTOE] = std::array::from_fn(|k| ev.toe_y[k][l]);
            let info = EvalInfo {
                toe_y,
                energy: ev.kinetic[l] + ev.potential[l],
                power,
                kinetic: ev.kinetic[l],
            };
            phase.accept(ql, vl, acc, &info)
        } else {
            // re-evaluated (and re-projected until it holds) by the scalar path
            phase.st.uncount();
            phase
                .st
                .eval_projected(t_new[l], &mut ql, &mut vl)
                .and_then(|acc| {
                    let info = phase.st.info(&ql, &vl, &acc);
                    phase.accept(ql, vl, acc, &info)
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
        let q0 = VecQ::from_column_slice(&[
            0.0, 0.5, 0.05, -0.3, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8,
        ]);
        let kin = Kinematics::at(&model, &q0);
        let mut items = vec![
            Constraint::Toe {
                toe: 2,
                point: kin.toe[2],
            },
            Constraint::Toe {
                toe: 3,
                point: kin.toe[3],
            },
        ];
        for d in 4..8 {
            items.push(Constraint::Lock {
                dof: d,
                angle: q0[d],
            });
        }
        items.push(Constraint::Path {
            dof: 3,
            path: JointPath::Harmonic {
                offset: 0.0,
                amplitude: -0.3,
                omega: 10.0,
                phase: 0.0,
            },
        });
        let set = ConstraintSet::new(items).unwrap();
        let torques = Torques::table(
            vec![0.0, 0.2],
            vec![[0.0, 0.0, 0.0, 0.0, 40.0, 10.0, 40.0, 10.0], [0.0; NU]],
        )
        .unwrap();
        let opts = SimOptions {
            t_end: 0.03,
            dt: 1e-4,
            liftoff: true,
            ..SimOptions::default()
        };
        let qd0: Vec<VecQ> = (0..4)
            .map(|k| {
                impact(
                    &model,
                    &set,
                    0.0,
                    &q0,
                    &VecQ::from_fn(|i, _| 0.05 * ((i + 3 * k) as f64).sin()),
                )
                .unwrap()
                .0
            })
            .collect();
        let layout = Layout::of(&set);
        FORCE_BAD.with(|f| f.set(0b0101));
        let lanes = simulate_lanes(&model, &layout, 4, |k| {
            Phase::start(&model, &set, &q0, &qd0[k], &torques, &opts)
        });
        FORCE_BAD.with(|f| f.set(0));
        for (k, got) in lanes.iter().enumerate() {
            let got = got.as_ref().unwrap();
            let want = simulate(&model, &set, &q0, &qd0[k], &torques, &opts).unwrap();
            assert_eq!(got.len(), want.len());
            if k % 2 == 0 {
                assert_eq!(got, &want, "flagged lane {k}");
            } else {
                let err = got
                    .q
                    .iter()
                    .zip(&want.q)
                    .fold(0.0f64, |e, (a, b)| e.max((a - b).abs()));
                assert!(err < 1e-12, "lane {k}: {err}");
            }
        }
    }
}
