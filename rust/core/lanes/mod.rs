//! Four-state kernels in structure-of-arrays form: every quantity of a scalar algorithm
//! becomes a `[f64; LANES]` holding that quantity for [`LANES`] states, so each arithmetic
//! operation runs on four states with vector instructions and the long dependency chains
//! of the tree sweeps of different states overlap. One file per algorithm, mirroring the
//! scalar files:
//!
//! | file | kernel | used by |
//! |---|---|---|
//! | [`dynamics_terms`](mod@dynamics_terms) | M, C and G in one pass | [`crate::batch::dynamics_terms_batch`] |
//! | [`inverse_dynamics`](mod@inverse_dynamics) | recursive Newton-Euler | [`crate::batch::inverse_dynamics_batch`] |
//! | [`forward_dynamics`](mod@forward_dynamics) | M, C, G, then the tree-sparse `L^T D L` factorisation and solve | [`crate::batch::forward_dynamics_batch`] |
//! | [`derivatives`](mod@derivatives) | `dtau/d(q, qd, qdd)` and `dqdd/d(q, qd, u)` by an analytical recursion, one factorisation of M for all columns | [`crate::inverse_dynamics_derivatives::inverse_dynamics_derivatives_batch`], [`crate::forward_dynamics_derivatives::forward_dynamics_derivatives_batch`] |
//! | `constrained` | constrained forward dynamics and the projection, joint rows eliminated | the four-run integrator |
//! | `integrator` | RK4 of four runs at a time, each with its own constraint set, torques and times | [`crate::batch::simulate_batch`], [`crate::batch::simulate_runs`] |
//!
//! A kernel call takes `n <= LANES` states as `n` consecutive rows; the unused lanes
//! compute on copies of the first state and are never written out. Every kernel agrees
//! with its scalar counterpart to round-off (the sums are grouped differently);
//! `tests/core.rs` checks each at random states and at remainder counts (n = 1, 3, 5, ...).

pub(crate) mod constrained;
pub mod derivatives;
pub mod dynamics_terms;
pub mod forward_dynamics;
pub(crate) mod integrator;
pub mod inverse_dynamics;

pub use dynamics_terms::dynamics_terms_lanes;
pub use forward_dynamics::forward_dynamics_lanes;
pub use inverse_dynamics::inverse_dynamics_lanes;

use std::sync::atomic::{AtomicU8, Ordering};

use crate::model::{Model, NB, NQ, PARENT, ROOT};
use crate::trig::sin_cos_array;

/// Which instruction set the kernels use: 0 not decided yet, 1 baseline x86-64 (SSE2:
/// two lanes per instruction), 2 AVX2 (all four lanes in one instruction).
static WIDE: AtomicU8 = AtomicU8::new(0);

/// True if the kernels run their AVX2 build: decided once from the CPU's features
/// (`is_x86_feature_detected!`), so that the library built for baseline x86-64 uses
/// wider vectors where the CPU has them. Only the vector width changes: every lane
/// performs the same operations in the same order (no fused multiply-add), so both
/// builds give bit-identical results (`tests/core.rs` checks it).
#[inline]
pub fn wide_vectors() -> bool {
    match WIDE.load(Ordering::Relaxed) {
        0 => {
            #[cfg(target_arch = "x86_64")]
            let wide = std::is_x86_feature_detected!("avx2");
            #[cfg(not(target_arch = "x86_64"))]
            let wide = false;
            WIDE.store(if wide { 2 } else { 1 }, Ordering::Relaxed);
            wide
        }
        v => v == 2,
    }
}

/// Choose the kernels' build: `false` the baseline one, `true` the AVX2 one if the CPU
/// has AVX2 (for comparing the two; the default is the widest the CPU has). Returns
/// whether the AVX2 build is now used.
pub fn set_wide_vectors(on: bool) -> bool {
    #[cfg(target_arch = "x86_64")]
    let wide = on && std::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    let wide = {
        let _ = on;
        false
    };
    WIDE.store(if wide { 2 } else { 1 }, Ordering::Relaxed);
    wide
}

/// Define `$vis fn $name` that runs `$kernel` (an `#[inline(always)]` function with the
/// same arguments) compiled for AVX2 when [`wide_vectors`], else for the baseline.
macro_rules! dispatch {
    ($(#[$doc:meta])* $vis:vis fn $name:ident $(<$($lt:lifetime),*>)? => $kernel:ident ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        $(#[$doc])*
        $vis fn $name $(<$($lt),*>)? ($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn wide $(<$($lt),*>)? ($($arg: $ty),*) -> $ret {
                    $kernel($($arg),*)
                }
                if super::wide_vectors() {
                    // SAFETY: wide_vectors() is true only if the CPU supports AVX2.
                    return unsafe { wide($($arg),*) };
                }
            }
            $kernel($($arg),*)
        }
    };
}
pub(crate) use dispatch;

/// States per kernel call.
pub const LANES: usize = 4;

/// One quantity of the [`LANES`] states.
pub(crate) type F = [f64; LANES];

#[inline(always)]
pub(crate) fn splat(x: f64) -> F {
    [x; LANES]
}

/// The mask (bit l) of the lanes whose test `ok[l]` failed.
#[inline(always)]
pub(crate) fn failed_lanes(ok: [bool; LANES]) -> u32 {
    let mut bad = 0;
    for (l, fine) in ok.into_iter().enumerate() {
        bad |= u32::from(!fine) << l;
    }
    bad
}

/// Transpose `n <= LANES` rows of width `W` (row-major) into `W` lanes; lanes `n..`
/// repeat row 0.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
pub(crate) fn load<const W: usize>(x: &[f64], n: usize) -> [F; W] {
    let mut v = [splat(0.0); W];
    for l in 0..LANES {
        let src = if l < n { l } else { 0 };
        for k in 0..W {
            v[k][l] = x[src * W + k];
        }
    }
    v
}

/// Write lanes `0..n` of `v` as `n` rows of width `W`.
#[inline(always)]
pub(crate) fn store<const W: usize>(v: &[F; W], n: usize, out: &mut [f64]) {
    for l in 0..n {
        for k in 0..W {
            out[l * W + k] = v[k][l];
        }
    }
}

/// `(sin, cos)` of every body angle of every lane (one vectorisable pass, [`crate::trig`]).
#[inline(always)]
pub(crate) fn sin_cos(psi: &[F; NB]) -> ([F; NB], [F; NB]) {
    // the lanes of the bodies are NB * LANES contiguous values: computed where they lie
    const FLAT: &str = "NB lanes are NB * LANES values";
    let mut sn = [splat(0.0); NB];
    let mut cs = [splat(0.0); NB];
    let x: &[f64; NB * LANES] = psi.as_flattened().try_into().expect(FLAT);
    let s: &mut [f64; NB * LANES] = sn.as_flattened_mut().try_into().expect(FLAT);
    let c: &mut [f64; NB * LANES] = cs.as_flattened_mut().try_into().expect(FLAT);
    sin_cos_array(x, s, c);
    (sn, cs)
}

/// Absolute body angles `psi_b = psi_parent + q_dof(b)` (the root's is `q_2`); of the
/// velocities or accelerations, the bodies' angular velocities or accelerations (every
/// body's angle is its parent's plus one coordinate).
#[inline(always)]
pub(crate) fn absolute(qv: &[F; NQ]) -> [F; NB] {
    let mut psi = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let d = Model::dof_of_body(b);
        for l in 0..LANES {
            psi[b][l] = if p == ROOT {
                qv[2][l]
            } else {
                psi[p][l] + qv[d][l]
            };
        }
    }
    psi
}

/// Joint origins `O_b = O_parent + o_b e(psi_parent)`, `O_root = (x_hB, y_hB)`.
#[inline(always)]
pub(crate) fn origins(
    model: &Model,
    qv: &[F; NQ],
    sn: &[F; NB],
    cs: &[F; NB],
) -> ([F; NB], [F; NB]) {
    let mut ox = [splat(0.0); NB];
    let mut oy = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let o = model.joint_offset[b];
        for l in 0..LANES {
            if p == ROOT {
                ox[b][l] = qv[0][l];
                oy[b][l] = qv[1][l];
            } else {
                ox[b][l] = ox[p][l] + o * cs[p][l];
                oy[b][l] = oy[p][l] + o * sn[p][l];
            }
        }
    }
    (ox, oy)
}
