//! Closed intervals of reals with outward rounding, enough for the workspace proof.
//!
//! Every operation computes its bounds in round-to-nearest f64 and then widens them by
//! [`widen`], a relative `2^-50` plus an absolute `1e-300`: more than the half-ulp error
//! of one IEEE operation (and than the error of the platform's `sin`/`cos` on small
//! arguments, a few ulps at most, covered by the extra absolute `SIN_COS_SLACK`). So the true
//! real-valued result of each operation on any reals inside the operands lies inside the
//! result, and a bound built from these operations is a bound on the real function.

/// Relative widening of every bound (4 ulps of 1.0).
const REL: f64 = 8.881_784_197_001_252e-16;
/// Absolute widening for bounds near zero.
const TINY: f64 = 1e-300;
/// Extra absolute slack on `sin` and `cos` (values in [-1, 1]).
const SIN_COS_SLACK: f64 = 1e-15;

fn down(x: f64) -> f64 {
    x - (x.abs() * REL + TINY)
}

fn up(x: f64) -> f64 {
    x + (x.abs() * REL + TINY)
}

/// `[lo, hi]` with `lo <= hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iv {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// Widen `[lo, hi]` outward by the rounding slack.
fn widen(lo: f64, hi: f64) -> Iv {
    Iv {
        lo: down(lo),
        hi: up(hi),
    }
}

impl Iv {
    /// `[lo, hi]` as given (exact inputs need no widening).
    pub fn new(lo: f64, hi: f64) -> Iv {
        debug_assert!(lo <= hi, "interval [{lo}, {hi}]");
        Iv { lo, hi }
    }

    /// The point `[x, x]`.
    pub fn point(x: f64) -> Iv {
        Iv { lo: x, hi: x }
    }

    /// Midpoint.
    pub fn mid(self) -> f64 {
        0.5 * (self.lo + self.hi)
    }

    /// Width.
    pub fn width(self) -> f64 {
        self.hi - self.lo
    }

    /// Largest `|x|` over the interval.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// Smallest `|x|` over the interval (0 when it contains 0).
    pub fn mig(self) -> f64 {
        if self.lo > 0.0 {
            self.lo
        } else if self.hi < 0.0 {
            -self.hi
        } else {
            0.0
        }
    }

    /// Sum.
    pub fn plus(self, o: Iv) -> Iv {
        widen(self.lo + o.lo, self.hi + o.hi)
    }

    /// Difference.
    pub fn minus(self, o: Iv) -> Iv {
        widen(self.lo - o.hi, self.hi - o.lo)
    }

    /// Product.
    pub fn times(self, o: Iv) -> Iv {
        let c = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        widen(
            c.iter().copied().fold(f64::INFINITY, f64::min),
            c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// Square (tighter than `self.times(self)`: never negative).
    pub fn sqr(self) -> Iv {
        let m = self.mig();
        let big = self.mag();
        widen(m * m, big * big).max_lo(0.0)
    }

    /// Quotient by an interval that does not contain 0 (`None` when it does).
    pub fn over(self, o: Iv) -> Option<Iv> {
        if o.lo <= 0.0 && o.hi >= 0.0 {
            return None;
        }
        Some(self.mul_exact_recip(o))
    }

    fn mul_exact_recip(self, o: Iv) -> Iv {
        let c = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        widen(
            c.iter().copied().fold(f64::INFINITY, f64::min),
            c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// Square root of a non-negative interval (negative parts clipped to 0).
    pub fn sqrt(self) -> Iv {
        widen(self.lo.max(0.0).sqrt(), self.hi.max(0.0).sqrt()).max_lo(0.0)
    }

    /// Convex hull of two intervals.
    pub fn hull(self, o: Iv) -> Iv {
        Iv {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }

    /// Intersection (assumes they overlap, as two enclosures of one quantity do).
    pub fn meet(self, o: Iv) -> Iv {
        let lo = self.lo.max(o.lo);
        let hi = self.hi.min(o.hi);
        if lo <= hi {
            Iv { lo, hi }
        } else {
            self.hull(o)
        }
    }

    fn max_lo(self, floor: f64) -> Iv {
        Iv {
            lo: self.lo.max(floor),
            hi: self.hi.max(floor),
        }
    }

    /// `sin` over the interval.
    pub fn sin(self) -> Iv {
        // sin(x) = cos(x − π/2).
        self.minus(Iv::point(std::f64::consts::FRAC_PI_2)).cos()
    }

    /// `cos` over the interval: the end values, and ±1 where the interval holds a multiple
    /// of π where cos peaks (even multiples) or dips (odd multiples).
    pub fn cos(self) -> Iv {
        let (a, b) = (self.lo.cos(), self.hi.cos());
        let mut lo = a.min(b);
        let mut hi = a.max(b);
        let pi = std::f64::consts::PI;
        // Slightly wide range of k so that rounding in lo/π cannot skip an extremum.
        let k_lo = (self.lo / pi).floor() as i64 - 1;
        let k_hi = (self.hi / pi).ceil() as i64 + 1;
        if self.width() >= 2.0 * pi {
            return Iv { lo: -1.0, hi: 1.0 };
        }
        for k in k_lo..=k_hi {
            let x = k as f64 * pi;
            if x >= down(self.lo) && x <= up(self.hi) {
                if k % 2 == 0 {
                    hi = 1.0;
                } else {
                    lo = -1.0;
                }
            }
        }
        Iv {
            lo: (lo - SIN_COS_SLACK).max(-1.0),
            hi: (hi + SIN_COS_SLACK).min(1.0),
        }
    }
}

/// An interval 3-vector.
pub type Iv3 = [Iv; 3];

/// Dot product of interval vectors.
pub fn dot3(a: &Iv3, b: &Iv3) -> Iv {
    a[0].times(b[0])
        .plus(a[1].times(b[1]))
        .plus(a[2].times(b[2]))
}

/// Cross product of interval vectors.
pub fn cross3(a: &Iv3, b: &Iv3) -> Iv3 {
    [
        a[1].times(b[2]).minus(a[2].times(b[1])),
        a[2].times(b[0]).minus(a[0].times(b[2])),
        a[0].times(b[1]).minus(a[1].times(b[0])),
    ]
}

#[cfg(test)]
mod tests {
    use super::Iv;

    #[test]
    fn cos_and_sin_enclose_samples_and_extrema() {
        for (lo, hi) in [
            (-0.3, 0.2),
            (1.0, 2.0),
            (3.0, 3.3),
            (-4.0, -1.2),
            (0.1, 0.1),
        ] {
            let (c, s) = (Iv::new(lo, hi).cos(), Iv::new(lo, hi).sin());
            for k in 0..=100 {
                let x = lo + (hi - lo) * f64::from(k) / 100.0;
                assert!(c.lo <= x.cos() && x.cos() <= c.hi, "cos {x} in {c:?}");
                assert!(s.lo <= x.sin() && x.sin() <= s.hi, "sin {x} in {s:?}");
            }
        }
        assert_eq!(Iv::new(-0.1, 0.1).cos().hi, 1.0);
        assert_eq!(Iv::new(3.0, 3.3).cos().lo, -1.0);
    }

    #[test]
    fn products_and_squares_enclose() {
        let a = Iv::new(-1.5, 0.5);
        let b = Iv::new(2.0, 3.0);
        let p = a.times(b);
        assert!(p.lo <= -4.5 && p.hi >= 1.5);
        let s = a.sqr();
        assert!(s.lo == 0.0 && s.hi >= 2.25);
        assert!(a.over(Iv::new(-1.0, 1.0)).is_none());
        let q = a.over(b).expect("b excludes 0");
        assert!(q.lo <= -0.75 && q.hi >= 0.25);
    }
}
