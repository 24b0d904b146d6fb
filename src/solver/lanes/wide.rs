//! Eight f64 lanes in two AVX2 registers, for the pair loops' boundary
//! rows (which stay in f64: the tools' wrench must be the exact negative of
//! their force on the fluid). The portable build's are `portable`.

// ----- AVX2 build: two 4-wide registers ---------------------------------

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use crate::solver::lanes::{Idx, Lanes};
    use crate::solver::records::{LANES, R4};
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(in crate::solver::lanes) struct A2([__m256d; 2]);

    #[inline(always)]
    unsafe fn both(a: A2, b: A2, f: impl Fn(__m256d, __m256d) -> __m256d) -> A2 {
        A2([f(a.0[0], b.0[0]), f(a.0[1], b.0[1])])
    }

    /// Records at four pointers, transposed into (field 0, 1, 2, 3).
    #[inline(always)]
    unsafe fn transpose4(p: [*const f64; 4]) -> [__m256d; 4] {
        let r0 = _mm256_load_pd(p[0]);
        let r1 = _mm256_load_pd(p[1]);
        let r2 = _mm256_load_pd(p[2]);
        let r3 = _mm256_load_pd(p[3]);
        let t0 = _mm256_unpacklo_pd(r0, r1); // x0 x1 z0 z1
        let t1 = _mm256_unpackhi_pd(r0, r1); // y0 y1 m0 m1
        let t2 = _mm256_unpacklo_pd(r2, r3);
        let t3 = _mm256_unpackhi_pd(r2, r3);
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }

    #[inline(always)]
    unsafe fn rec<I: Idx>(recs: *const R4, j: *const I, l: usize) -> *const f64 {
        recs.add((*j.add(l)).get()) as *const f64
    }

    /// Lanes 4h..4h + 4 below `live`, as a blend mask.
    #[inline(always)]
    unsafe fn live_mask(live: usize, h: usize) -> __m256d {
        let iota = _mm256_setr_epi64x(0, 1, 2, 3);
        let lim = _mm256_set1_epi64x(live as i64 - 4 * h as i64);
        _mm256_castsi256_pd(_mm256_cmpgt_epi64(lim, iota))
    }

    #[inline(always)]
    unsafe fn hsum4(v: __m256d) -> f64 {
        let mut a = [0.0; 4];
        _mm256_storeu_pd(a.as_mut_ptr(), v);
        (a[0] + a[1]) + (a[2] + a[3])
    }

    // SAFETY: used only inside `#[target_feature(enable = "avx2")]`
    // functions, which run only after AVX2 was detected.
    unsafe impl Lanes for A2 {
        type Rec = R4;
        #[inline(always)]
        unsafe fn splat(x: f64) -> Self {
            let v = _mm256_set1_pd(x);
            A2([v, v])
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_add_pd(a, b))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_sub_pd(a, b))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_mul_pd(a, b))
        }
        #[inline(always)]
        unsafe fn max(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_max_pd(a, b))
        }
        #[inline(always)]
        unsafe fn min(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_min_pd(a, b))
        }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self {
            both(self, o, |a, b| _mm256_div_pd(a, b))
        }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self {
            A2([_mm256_sqrt_pd(self.0[0]), _mm256_sqrt_pd(self.0[1])])
        }
        #[inline(always)]
        unsafe fn keep_gt(self, a: Self, b: Self) -> Self {
            let m0 = _mm256_cmp_pd::<_CMP_GT_OQ>(a.0[0], b.0[0]);
            let m1 = _mm256_cmp_pd::<_CMP_GT_OQ>(a.0[1], b.0[1]);
            A2([_mm256_and_pd(m0, self.0[0]), _mm256_and_pd(m1, self.0[1])])
        }
        #[inline(always)]
        unsafe fn load8<I: Idx>(recs: *const R4, j: *const I, live: usize) -> [Self; 4] {
            let mut a = transpose4([
                rec(recs, j, 0),
                rec(recs, j, 1),
                rec(recs, j, 2),
                rec(recs, j, 3),
            ]);
            let mut b = transpose4([
                rec(recs, j, 4),
                rec(recs, j, 5),
                rec(recs, j, 6),
                rec(recs, j, 7),
            ]);
            if live < LANES {
                a[3] = _mm256_and_pd(a[3], live_mask(live, 0));
                b[3] = _mm256_and_pd(b[3], live_mask(live, 1));
            }
            [
                A2([a[0], b[0]]),
                A2([a[1], b[1]]),
                A2([a[2], b[2]]),
                A2([a[3], b[3]]),
            ]
        }
        #[inline(always)]
        unsafe fn hsum(self) -> f64 {
            debug_assert_eq!(LANES, 8);
            hsum4(self.0[0]) + hsum4(self.0[1])
        }
    }
}
