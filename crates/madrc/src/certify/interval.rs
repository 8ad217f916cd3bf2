//! Real and complex (rectangular) intervals under outward rounding.
//!
//! Soundness: every operation computes its bounds in IEEE 754 binary64 with round-to-nearest, whose
//! result lies within half an ulp of the exact value, and then moves the lower bound one float down
//! and the upper bound one float up (`next_down`, `next_up`). The exact result of the operation on
//! any reals inside the operands therefore lies inside the result. `sqrt` is correctly rounded too
//! (IEEE 754 requires it), so the same argument holds. No transcendental function is used. A NaN
//! bound (0 times infinity, overflow arithmetic) makes an interval that contains everything: its
//! tests ([`Iv::excludes_zero`], [`Iv::below`]) then answer "not proven".
//!
//! Written by hand rather than with a crate such as `inari` because the proof needs only the four
//! operations and the square root, and inari needs MPFR (a C build) and x86-64 or AArch64 rounding
//! intrinsics; this file is the whole arithmetic the certificate rests on.

use std::ops::{Add, Mul, Neg, Sub};

/// A closed real interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iv {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

fn down(x: f64) -> f64 {
    x.next_down()
}

fn up(x: f64) -> f64 {
    x.next_up()
}

impl Iv {
    /// `[lo, hi]` as given (the caller guarantees `lo <= hi`).
    pub const fn new(lo: f64, hi: f64) -> Iv {
        Iv { lo, hi }
    }

    /// The point `x` (exact: a float is a real number).
    pub const fn point(x: f64) -> Iv {
        Iv { lo: x, hi: x }
    }

    /// `[-r, r]`.
    pub fn symmetric(r: f64) -> Iv {
        Iv { lo: -r, hi: r }
    }

    /// Zero.
    pub const ZERO: Iv = Iv::point(0.0);
    /// One.
    pub const ONE: Iv = Iv::point(1.0);

    /// Midpoint (a float inside the interval).
    pub fn mid(&self) -> f64 {
        let m = self.lo + 0.5 * (self.hi - self.lo);
        m.clamp(self.lo, self.hi)
    }

    /// Width `hi - lo` rounded up.
    pub fn width(&self) -> f64 {
        up(self.hi - self.lo)
    }

    /// Largest magnitude `max(|lo|, |hi|)`.
    pub fn mag(&self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// Smallest magnitude over the interval (0 when it contains 0).
    pub fn mig(&self) -> f64 {
        if self.lo > 0.0 {
            self.lo
        } else if self.hi < 0.0 {
            -self.hi
        } else {
            0.0
        }
    }

    /// True when every point is nonzero (and the bounds are numbers).
    pub fn excludes_zero(&self) -> bool {
        self.lo > 0.0 || self.hi < 0.0
    }

    /// True when every point is below `x`.
    pub fn below(&self, x: f64) -> bool {
        self.hi < x
    }

    /// The smallest interval holding both.
    pub fn hull(&self, o: &Iv) -> Iv {
        Iv::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// True when `x` lies inside.
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// `self^2` (tighter than `self * self` when it contains 0).
    pub fn sqr(&self) -> Iv {
        let (a, b) = (self.lo * self.lo, self.hi * self.hi);
        if self.lo >= 0.0 {
            Iv::new(down(a), up(b))
        } else if self.hi <= 0.0 {
            Iv::new(down(b), up(a))
        } else {
            Iv::new(0.0, up(a.max(b)))
        }
    }

    /// `self / o`; everything (`[-inf, inf]`) when `o` contains 0.
    pub fn div(&self, o: &Iv) -> Iv {
        if !o.excludes_zero() {
            return Iv::new(f64::NEG_INFINITY, f64::INFINITY);
        }
        let q = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        Iv::new(down(min4(q)), up(max4(q)))
    }

    /// Square root of an interval of non-negative numbers (its negative part dropped).
    pub fn sqrt(&self) -> Iv {
        Iv::new(down(self.lo.max(0.0).sqrt()).max(0.0), up(self.hi.sqrt()))
    }

    /// `self * x` for a float `x`.
    pub fn scale(&self, x: f64) -> Iv {
        *self * Iv::point(x)
    }

    /// The interval widened by `r` on both sides.
    pub fn widen(&self, r: f64) -> Iv {
        Iv::new(down(self.lo - r), up(self.hi + r))
    }
}

fn min4(q: [f64; 4]) -> f64 {
    if q.iter().any(|x| x.is_nan()) {
        return f64::NEG_INFINITY;
    }
    q[0].min(q[1]).min(q[2]).min(q[3])
}

fn max4(q: [f64; 4]) -> f64 {
    if q.iter().any(|x| x.is_nan()) {
        return f64::INFINITY;
    }
    q[0].max(q[1]).max(q[2]).max(q[3])
}

impl Add for Iv {
    type Output = Iv;
    fn add(self, o: Iv) -> Iv {
        Iv::new(down(self.lo + o.lo), up(self.hi + o.hi))
    }
}

impl Sub for Iv {
    type Output = Iv;
    fn sub(self, o: Iv) -> Iv {
        Iv::new(down(self.lo - o.hi), up(self.hi - o.lo))
    }
}

impl Neg for Iv {
    type Output = Iv;
    fn neg(self) -> Iv {
        Iv::new(-self.hi, -self.lo)
    }
}

impl Mul for Iv {
    type Output = Iv;
    fn mul(self, o: Iv) -> Iv {
        let q = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        // 0 * inf is NaN in IEEE arithmetic; a zero factor makes the product zero.
        let fix = |p: f64| if p.is_nan() { 0.0 } else { p };
        if q.iter().any(|p| p.is_nan()) {
            let q = q.map(fix);
            return Iv::new(down(min4(q)), up(max4(q)));
        }
        Iv::new(down(min4(q)), up(max4(q)))
    }
}

/// A complex rectangle `re + i im`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cx {
    /// Real part.
    pub re: Iv,
    /// Imaginary part.
    pub im: Iv,
}

impl Cx {
    /// `re + i im`.
    pub const fn new(re: Iv, im: Iv) -> Cx {
        Cx { re, im }
    }

    /// A real interval as a complex one.
    pub const fn real(re: Iv) -> Cx {
        Cx { re, im: Iv::ZERO }
    }

    /// True when no point of the rectangle is 0.
    pub fn excludes_zero(&self) -> bool {
        self.re.excludes_zero() || self.im.excludes_zero()
    }

    /// `self * x` for a real interval.
    pub fn scale(&self, x: Iv) -> Cx {
        Cx::new(self.re * x, self.im * x)
    }

    /// A lower bound of `|w|` over the rectangle.
    pub fn mig(&self) -> f64 {
        let (r, i) = (self.re.mig(), self.im.mig());
        down((r * r + i * i).sqrt()).max(0.0)
    }

    /// An upper bound of `|w|` over the rectangle.
    pub fn mag(&self) -> f64 {
        let (r, i) = (self.re.mag(), self.im.mag());
        up(up(up(r * r) + up(i * i)).sqrt())
    }
}

impl Add for Cx {
    type Output = Cx;
    fn add(self, o: Cx) -> Cx {
        Cx::new(self.re + o.re, self.im + o.im)
    }
}

impl Sub for Cx {
    type Output = Cx;
    fn sub(self, o: Cx) -> Cx {
        Cx::new(self.re - o.re, self.im - o.im)
    }
}

impl Mul for Cx {
    type Output = Cx;
    /// Each of `ac - bd` and `ad + bc` has every variable once, so both parts are the exact ranges
    /// over the rectangles (enlarged only by rounding).
    fn mul(self, o: Cx) -> Cx {
        Cx::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

/// `sum c[k] x^k` by Horner's rule over real-interval coefficients at a complex rectangle.
pub fn horner(c: &[Iv], x: Cx) -> Cx {
    let mut acc = Cx::real(Iv::ZERO);
    for ck in c.iter().rev() {
        acc = acc * x + Cx::real(*ck);
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 0.1 + 0.2 is not 0.3 in floats; the enclosure holds the real sum of the floats nearest
    /// 0.1 and 0.2, which is 0.3000000000000000166533453693773481063544750213623046875, strictly
    /// between the float 0.30000000000000004 and its predecessor.
    #[test]
    fn sums_enclose_the_real_sum() {
        let s = Iv::point(0.1) + Iv::point(0.2);
        assert!(s.lo < 0.30000000000000004 && s.hi >= 0.30000000000000004);
        assert!(s.lo <= 0.3 && s.contains(0.30000000000000004));
        // (1 + 2^-60) is not a float, the exact 1 + 2^-60 lies in [1, next_up(1)].
        let t = Iv::ONE + Iv::point(2f64.powi(-60));
        assert!(t.lo <= 1.0 && t.hi > 1.0);
    }

    /// Products of signed intervals: [-1, 2] * [-3, 4] = [-6, 8]; x^2 of [-1, 2] is [0, 4] while
    /// x * x gives [-2, 4].
    #[test]
    fn products_and_squares() {
        let p = Iv::new(-1.0, 2.0) * Iv::new(-3.0, 4.0);
        assert!(p.lo <= -6.0 && p.lo > -6.000001 && p.hi >= 8.0 && p.hi < 8.000001);
        let s = Iv::new(-1.0, 2.0).sqr();
        assert_eq!(s.lo, 0.0);
        assert!(s.hi >= 4.0);
        assert!(Iv::new(-1.0, 2.0).div(&Iv::new(-1.0, 1.0)).lo == f64::NEG_INFINITY);
        let q = Iv::ONE.div(&Iv::point(3.0));
        assert!(q.lo < 1.0 / 3.0 && q.hi > 1.0 / 3.0);
    }

    /// (1 + 2i)(3 - i) = 5 + 5i; a rectangle product holds every product of its points.
    #[test]
    fn complex_products_hold_the_products_of_points() {
        let a = Cx::new(Iv::point(1.0), Iv::point(2.0));
        let b = Cx::new(Iv::point(3.0), Iv::point(-1.0));
        let p = a * b;
        assert!(p.re.contains(5.0) && p.im.contains(5.0));
        let r = Cx::new(Iv::new(0.5, 1.0), Iv::new(-0.25, 0.25));
        let q = r * r;
        for &(x, y) in &[(0.5, -0.25), (1.0, 0.25), (0.75, 0.0), (0.5, 0.25)] {
            let (re, im) = (x * x - y * y, 2.0 * x * y);
            assert!(q.re.contains(re) && q.im.contains(im));
        }
        // z^2 + 1 at z = i is 0; at the rectangle around i the value set holds 0.
        let c = [Iv::ONE, Iv::ZERO, Iv::ONE];
        assert!(!horner(&c, Cx::new(Iv::ZERO, Iv::ONE)).excludes_zero());
        assert!(horner(&c, Cx::new(Iv::ZERO, Iv::new(0.0, 0.5))).excludes_zero());
    }
}
