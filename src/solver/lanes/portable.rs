//! The portable build's lanes: `[F; 8]` for F = f64 (boundary rows) and
//! f32 (fluid rows), one IEEE operation per lane in the order the SIMD
//! builds use, so all builds agree bitwise.

use super::single::Lanes32;
use super::{Idx, Lanes};
use crate::solver::records::{R4f, LANES, R4};
use std::ops::{Add, Div, Mul, Sub};

/// A lane's scalar and the record it reads.
pub(super) trait Scalar:
    Copy
    + Default
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
{
    type Rec;
    /// `x` rounded to this type.
    fn of(x: f64) -> Self;
    /// Exactly, in f64.
    fn wide(self) -> f64;
    fn root(self) -> Self;
    fn fields(r: &Self::Rec) -> [Self; 4];
}

impl Scalar for f64 {
    type Rec = R4;
    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn wide(self) -> f64 {
        self
    }
    #[inline(always)]
    fn root(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn fields(r: &R4) -> [f64; 4] {
        r.0
    }
}

impl Scalar for f32 {
    type Rec = R4f;
    #[inline(always)]
    fn of(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn wide(self) -> f64 {
        self.into()
    }
    #[inline(always)]
    fn root(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn fields(r: &R4f) -> [f32; 4] {
        r.0
    }
}

#[derive(Clone, Copy)]
pub(super) struct Portable<F>([F; LANES]);

impl<F: Scalar> Portable<F> {
    #[inline(always)]
    fn map2(self, o: Self, f: impl Fn(F, F) -> F) -> Self {
        let mut r = [F::default(); LANES];
        for l in 0..LANES {
            r[l] = f(self.0[l], o.0[l]);
        }
        Portable(r)
    }
}

// SAFETY: plain arithmetic, no CPU features.
unsafe impl<F: Scalar> Lanes for Portable<F> {
    type Rec = F::Rec;
    #[inline(always)]
    unsafe fn splat(x: f64) -> Self {
        Portable([F::of(x); LANES])
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        self.map2(o, |a, b| a + b)
    }
    #[inline(always)]
    unsafe fn sub(self, o: Self) -> Self {
        self.map2(o, |a, b| a - b)
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        self.map2(o, |a, b| a * b)
    }
    #[inline(always)]
    unsafe fn div(self, o: Self) -> Self {
        self.map2(o, |a, b| a / b)
    }
    #[inline(always)]
    unsafe fn sqrt(self) -> Self {
        self.map2(self, |a, _| a.root())
    }
    // max/min as the SIMD instructions compute them: the second operand
    // when the comparison is false (so NaN handling matches too).
    #[inline(always)]
    unsafe fn max(self, o: Self) -> Self {
        self.map2(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    unsafe fn min(self, o: Self) -> Self {
        self.map2(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    unsafe fn keep_gt(self, a: Self, b: Self) -> Self {
        let mut r = [F::default(); LANES];
        for l in 0..LANES {
            r[l] = if a.0[l] > b.0[l] {
                self.0[l]
            } else {
                F::default()
            };
        }
        Portable(r)
    }
    #[inline(always)]
    unsafe fn load8<I: Idx>(recs: *const F::Rec, j: *const I, live: usize) -> [Self; 4] {
        let mut f = [[F::default(); LANES]; 4];
        for l in 0..LANES {
            let r = F::fields(&*recs.add((*j.add(l)).get()));
            for (c, fc) in f.iter_mut().enumerate() {
                fc[l] = if c == 3 && l >= live {
                    F::default()
                } else {
                    r[c]
                };
            }
        }
        f.map(Portable)
    }
    #[inline(always)]
    unsafe fn hsum(self) -> f64 {
        let w = self.0.map(F::wide);
        ((w[0] + w[1]) + (w[2] + w[3])) + ((w[4] + w[5]) + (w[6] + w[7]))
    }
}

// SAFETY: as `Lanes`.
unsafe impl Lanes32 for Portable<f32> {
    type Wide = Portable<f64>;
    #[inline(always)]
    unsafe fn gather<I: Idx>(v: *const f32, j: *const I, live: usize) -> Self {
        let mut r = [0.0; LANES];
        for (l, rl) in r.iter_mut().enumerate().take(live) {
            *rl = *v.add((*j.add(l)).get());
        }
        Portable(r)
    }
}
