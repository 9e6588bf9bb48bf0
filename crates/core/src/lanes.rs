//! Arithmetic on a real number or on `L` of them side by side, so that the helpers of Heeb's
//! algorithm are written once, for one shot and for `L` shots at a time.
//!
//! [`Lanes`] is a plain array with element-wise operators: LLVM keeps it in vector registers and
//! turns each operator into one vector instruction (or two for more lanes than a register holds).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// What the algorithm's helpers compute with: `f64`, or [`Lanes`] of them.
pub(crate) trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// `x` in every lane.
    fn splat(x: f64) -> Self;
    /// Square root, correctly rounded as `f64::sqrt`.
    fn sqrt(self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// `L` numbers, one per shot or run, operated on element by element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Lanes<const L: usize>(pub [f64; L]);

macro_rules! lanewise {
    ($trait:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $trait for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                                for (r, o) in r.iter_mut().zip(o.0) {
                    *r $op o;
                }
                Self(r)
            }
        }
    };
}

lanewise!(Add, add, +=);
lanewise!(Sub, sub, -=);
lanewise!(Mul, mul, *=);
lanewise!(Div, div, /=);

impl<const L: usize> Neg for Lanes<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut r = self.0;
        for x in &mut r {
            *x = -*x;
        }
        Self(r)
    }
}

impl<const L: usize> Real for Lanes<L> {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; L])
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        let mut r = self.0;
        for x in &mut r {
            *x = x.sqrt();
        }
        Self(r)
    }
}

/// A 3-vector of [`Real`]s.
pub(crate) type V3<T> = [T; 3];

/// `a × b`, as nalgebra computes it.
#[inline(always)]
pub(crate) fn cross<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a·b`.
#[inline(always)]
pub(crate) fn dot<T: Real>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `k·a`.
#[inline(always)]
pub(crate) fn scale<T: Real>(k: T, a: V3<T>) -> V3<T> {
    [k * a[0], k * a[1], k * a[2]]
}

/// `a + b`.
#[inline(always)]
pub(crate) fn add<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline(always)]
pub(crate) fn sub<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `|a|`.
#[inline(always)]
pub(crate) fn norm<T: Real>(a: V3<T>) -> T {
    dot(a, a).sqrt()
}

/// `a/|a|`, with one division.
#[inline(always)]
pub(crate) fn unit<T: Real>(a: V3<T>) -> V3<T> {
    scale(T::splat(1.0) / norm(a), a)
}
