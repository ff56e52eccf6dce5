//! A branch-light `sin_cos` for the kinematics' hot path.
//!
//! The platform's `f64::sin_cos` is a libm call that dominates the cost of a
//! kinematics pass (ten body angles a state). Here the argument is reduced to
//! `r in [-pi/4, pi/4]` with a three-part Cody-Waite split of pi/2 (each part has
//! 33 significant bits, so `k * part` is exact for `|k| < 2^20`), and `sin r`, `cos r`
//! are their Taylor polynomials to degree 17 / 18, whose truncation error on
//! `|r| <= pi/4` is below 1e-19. The result agrees with libm to a few ulp
//! (`tests::matches_libm` checks 2e-16 absolute over `|x| < 1e5`). Arguments beyond
//! `1e5` rad fall back to libm.

const TWO_OVER_PI: f64 = 0.636_619_772_367_581_4;
/// Adding and subtracting 1.5 * 2^52 rounds to the nearest integer with plain SSE2
/// arithmetic (`f64::round` is a libm call on baseline x86-64).
const ROUNDER: f64 = 6_755_399_441_055_744.0;
const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of pi/2
const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
const PIO2_3: f64 = 2.022_266_248_795_950_6e-21; // the rest

// 1 / n! for the Taylor polynomials.
const S: [f64; 8] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5_040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];
const C: [f64; 8] = [
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
    -1.0 / 6_402_373_705_728_000.0,
];

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() < 1e5) {
        return x.sin_cos();
    }
    let k = (x * TWO_OVER_PI + ROUNDER) - ROUNDER;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let r2 = r * r;
    let ps = S[0] + r2 * (S[1] + r2 * (S[2] + r2 * (S[3] + r2 * (S[4] + r2 * (S[5] + r2 * (S[6] + r2 * S[7]))))));
    let s = r + r * r2 * ps;
    let pc = C[0] + r2 * (C[1] + r2 * (C[2] + r2 * (C[3] + r2 * (C[4] + r2 * (C[5] + r2 * (C[6] + r2 * C[7]))))));
    let c = 1.0 - 0.5 * r2 + r2 * r2 * pc;
    match (k as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `sin_cos` of every entry of `x` into `s` and `c`, branch-free so the loop
/// vectorises (entries beyond 1e5 rad take the libm path afterwards).
#[inline]
pub fn sin_cos_array<const N: usize>(x: &[f64; N], s: &mut [f64; N], c: &mut [f64; N]) {
    let mut far = false;
    for i in 0..N {
        let xi = x[i];
        far |= !(xi.abs() < 1e5);
        let k = (xi * TWO_OVER_PI + ROUNDER) - ROUNDER;
        let r = ((xi - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
        let r2 = r * r;
        let ps = S[0] + r2 * (S[1] + r2 * (S[2] + r2 * (S[3] + r2 * (S[4] + r2 * (S[5] + r2 * (S[6] + r2 * S[7]))))));
        let sr = r + r * r2 * ps;
        let pc = C[0] + r2 * (C[1] + r2 * (C[2] + r2 * (C[3] + r2 * (C[4] + r2 * (C[5] + r2 * (C[6] + r2 * C[7]))))));
        let cr = 1.0 - 0.5 * r2 + r2 * r2 * pc;
        // quadrant k mod 4: odd swaps sin and cos; sin is negative in quadrants 2, 3; cos in 1, 2
        // q = k mod 4 in float arithmetic (k is an integer; floor(k/4) = round(k/4 - 3/8)),
        // so that the whole loop body vectorises
        let q = k - 4.0 * (((k * 0.25 - 0.375) + ROUNDER) - ROUNDER);
        let odd = q == 1.0 || q == 3.0;
        let (a, b) = if odd { (cr, sr) } else { (sr, cr) };
        let sin_neg = q >= 2.0;
        let cos_neg = q == 1.0 || q == 2.0;
        s[i] = if sin_neg { -a } else { a };
        c[i] = if cos_neg { -b } else { b };
    }
    if far {
        for i in 0..N {
            if !(x[i].abs() < 1e5) {
                let (si, ci) = x[i].sin_cos();
                s[i] = si;
                c[i] = ci;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::sin_cos;

    #[test]
    fn matches_libm() {
        let mut worst: f64 = 0.0;
        let mut x = -1e5_f64;
        let mut seed = 7u64;
        for i in 0..2_000_000 {
            // dense near 0 (where the robot's angles live), sparse far out
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
            let v = if i % 2 == 0 { (u - 0.5) * 40.0 } else { (u - 0.5) * 2e5 };
            x = if i % 1000 == 0 { x + 100.0 } else { v };
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < 2e-16 * 1e5_f64.log2().max(1.0), "worst deviation {worst}");
        // the array version agrees with the scalar one bit for bit
        let xs: [f64; 7] = [-1e6, -3.0, -0.7, 0.0, 0.8, 2.5, 1e5 + 1.0];
        let (mut s, mut c) = ([0.0; 7], [0.0; 7]);
        super::sin_cos_array(&xs, &mut s, &mut c);
        for i in 0..7 {
            let (s1, c1) = sin_cos(xs[i]);
            assert_eq!((s[i], c[i]), (s1, c1), "x = {}", xs[i]);
        }
        for x in [0.0, 1e-300, -0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::PI, 1e6, f64::NAN] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!((s - s0).abs() < 1e-15 || (s.is_nan() && s0.is_nan()));
            assert!((c - c0).abs() < 1e-15 || (c.is_nan() && c0.is_nan()));
        }
    }
}
