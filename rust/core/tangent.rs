//! Forward-mode tangent numbers for the derivative passes: a value and its derivatives
//! along `N` seed directions, `x + sum_k d_k eps_k` with `eps_j eps_k = 0`.
//!
//! Only the operations the planar recursions use are defined (`+`, `-`, `*`, negation,
//! `sin_cos`); every derivative is the exact derivative of the computed value, to
//! round-off (no step size, no truncation error). The arrays are fixed-size, so a
//! pass allocates nothing.

use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// A value with its derivatives along `N` directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangent<const N: usize> {
    /// The value.
    pub v: f64,
    /// Its derivative along each seed direction.
    pub d: [f64; N],
}

impl<const N: usize> Default for Tangent<N> {
    fn default() -> Self {
        Self::constant(0.0)
    }
}

impl<const N: usize> Tangent<N> {
    /// A constant (all derivatives zero).
    #[inline]
    pub const fn constant(v: f64) -> Self {
        Tangent { v, d: [0.0; N] }
    }

    /// The independent variable number `k`: derivative 1 along direction `k`.
    ///
    /// # Panics
    /// If `k >= N`.
    #[inline]
    pub fn seed(v: f64, k: usize) -> Self {
        let mut t = Self::constant(v);
        t.d[k] = 1.0;
        t
    }

    /// `x * s + y * r` for plain numbers `s`, `r`: one pass over the derivatives.
    #[inline]
    fn combine(x: &Self, s: f64, y: &Self, r: f64, v: f64) -> Self {
        let mut d = x.d;
        for (a, b) in d.iter_mut().zip(y.d.iter()) {
            *a = *a * s + *b * r;
        }
        Tangent { v, d }
    }

    /// `(sin x, cos x)` with their derivatives `cos x dx`, `-sin x dx`.
    #[inline]
    pub fn sin_cos(&self) -> (Self, Self) {
        let (s, c) = crate::trig::sin_cos(self.v);
        let mut ds = [0.0; N];
        let mut dc = [0.0; N];
        for k in 0..N {
            ds[k] = c * self.d[k];
            dc[k] = -s * self.d[k];
        }
        (Tangent { v: s, d: ds }, Tangent { v: c, d: dc })
    }

    /// `1 / x` with its derivatives `-dx / x^2`.
    #[inline]
    pub fn recip(&self) -> Self {
        let r = 1.0 / self.v;
        let mut d = self.d;
        for x in d.iter_mut() {
            *x *= -r * r;
        }
        Tangent { v: r, d }
    }

    /// `self * s` for a plain number `s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x *= s;
        }
        Tangent { v: self.v * s, d }
    }
}

impl<const N: usize> Add for Tangent<N> {
    type Output = Self;
    #[inline]
    fn add(mut self, o: Self) -> Self {
        self += o;
        self
    }
}

impl<const N: usize> Sub for Tangent<N> {
    type Output = Self;
    #[inline]
    fn sub(mut self, o: Self) -> Self {
        self -= o;
        self
    }
}

impl<const N: usize> AddAssign for Tangent<N> {
    #[inline]
    fn add_assign(&mut self, o: Self) {
        self.v += o.v;
        for k in 0..N {
            self.d[k] += o.d[k];
        }
    }
}

impl<const N: usize> SubAssign for Tangent<N> {
    #[inline]
    fn sub_assign(&mut self, o: Self) {
        self.v -= o.v;
        for k in 0..N {
            self.d[k] -= o.d[k];
        }
    }
}

impl<const N: usize> Neg for Tangent<N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self.scale(-1.0)
    }
}

impl<const N: usize> Mul for Tangent<N> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::combine(&self, o.v, &o, self.v, self.v * o.v)
    }
}

impl<const N: usize> Mul<f64> for Tangent<N> {
    type Output = Self;
    #[inline]
    fn mul(self, s: f64) -> Self {
        self.scale(s)
    }
}

impl<const N: usize> Add<f64> for Tangent<N> {
    type Output = Self;
    #[inline]
    fn add(mut self, s: f64) -> Self {
        self.v += s;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_and_sine_rules() {
        let x = Tangent::<2>::seed(0.7, 0);
        let y = Tangent::<2>::seed(-1.3, 1);
        let (s, c) = x.sin_cos();
        let f = s * y + c * c; // d/dx = cos x y - 2 c s, d/dy = sin x
        assert!((f.d[0] - (0.7f64.cos() * -1.3 - 2.0 * 0.7f64.cos() * 0.7f64.sin())).abs() < 1e-15);
        assert!((f.d[1] - 0.7f64.sin()).abs() < 1e-15);
        let g = (x - y).scale(3.0) + 1.0;
        assert_eq!(g.d, [3.0, -3.0]);
        assert_eq!((-g).d, [-3.0, 3.0]);
        let r = y.recip(); // d(1/y)/dy = -1/y^2
        assert!((r.v + 1.0 / 1.3).abs() < 1e-15 && (r.d[1] + 1.0 / (1.3 * 1.3)).abs() < 1e-15);
    }
}
