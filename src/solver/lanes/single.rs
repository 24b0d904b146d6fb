//! Eight f32 lanes, for the pair loops' fluid rows: AVX2 (one 8-wide
//! register, also run by the AVX-512 build so that its lanes, and so its
//! bits, are those of the others; the portable build's are `portable`).
//! Sums are kept per lane in f32 and the lanes added in f64 (`hsum`), in
//! the order every build uses.

use super::{Idx, Lanes};
use crate::solver::records::{R4f, R4};

/// Eight f32 lanes (`Lanes` with f32 records), and what the fluid rows
/// need besides.
///
/// # Safety
/// As `Lanes`.
pub(super) unsafe trait Lanes32: Lanes<Rec = R4f> {
    /// The f64 lanes of the same build, for the boundary rows.
    type Wide: Lanes<Rec = R4>;
    /// `v[j[l]]` in the lanes l < `live`, +0 in the others (not read).
    unsafe fn gather<I: Idx>(v: *const f32, j: *const I, live: usize) -> Self;
}

// ----- AVX2 build (also run by the AVX-512 build): one register ---------

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use super::{Idx, Lanes, Lanes32, R4f};
    use crate::solver::records::LANES;
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(in crate::solver::lanes) struct F8(__m256);

    #[inline(always)]
    unsafe fn rec<I: Idx>(recs: *const R4f, j: *const I, l: usize) -> *const f32 {
        recs.add((*j.add(l)).get()) as *const f32
    }

    /// Lanes below `live`, as a blend mask.
    #[inline(always)]
    unsafe fn live_mask(live: usize) -> __m256 {
        let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(live as i32), iota))
    }

    // SAFETY: used only inside functions compiled with AVX2 enabled, which
    // run only after AVX2 was detected.
    unsafe impl Lanes for F8 {
        type Rec = R4f;
        #[inline(always)]
        unsafe fn splat(x: f64) -> Self {
            F8(_mm256_set1_ps(x as f32))
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            F8(_mm256_add_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self {
            F8(_mm256_sub_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            F8(_mm256_mul_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn max(self, o: Self) -> Self {
            F8(_mm256_max_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn min(self, o: Self) -> Self {
            F8(_mm256_min_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self {
            F8(_mm256_div_ps(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self {
            F8(_mm256_sqrt_ps(self.0))
        }
        #[inline(always)]
        unsafe fn keep_gt(self, a: Self, b: Self) -> Self {
            F8(_mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(a.0, b.0), self.0))
        }
        #[inline(always)]
        unsafe fn load8<I: Idx>(recs: *const R4f, j: *const I, live: usize) -> [Self; 4] {
            // Records l and l + 4 share a register (one per 128-bit half),
            // so one in-lane 4×4 transpose gives the fields in lane order.
            let pair = |l: usize| {
                let lo = _mm_load_ps(rec(recs, j, l));
                let hi = _mm_load_ps(rec(recs, j, l + 4));
                _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(lo), hi)
            };
            let (r04, r15, r26, r37) = (pair(0), pair(1), pair(2), pair(3));
            let t0 = _mm256_unpacklo_ps(r04, r15); // x0 x1 y0 y1 | x4 x5 y4 y5
            let t1 = _mm256_unpackhi_ps(r04, r15); // z0 z1 m0 m1 | z4 z5 m4 m5
            let t2 = _mm256_unpacklo_ps(r26, r37); // x2 x3 y2 y3 | x6 x7 y6 y7
            let t3 = _mm256_unpackhi_ps(r26, r37); // z2 z3 m2 m3 | z6 z7 m6 m7
            let x = _mm256_shuffle_ps::<0x44>(t0, t2);
            let y = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let z = _mm256_shuffle_ps::<0x44>(t1, t3);
            let mut m = _mm256_shuffle_ps::<0xEE>(t1, t3);
            if live < LANES {
                m = _mm256_and_ps(m, live_mask(live));
            }
            [F8(x), F8(y), F8(z), F8(m)]
        }
        #[inline(always)]
        unsafe fn hsum(self) -> f64 {
            // `hsum8`'s order, widened four lanes at a time.
            let half = |v: __m256d| {
                let mut a = [0.0f64; 4];
                _mm256_storeu_pd(a.as_mut_ptr(), v);
                (a[0] + a[1]) + (a[2] + a[3])
            };
            let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(self.0));
            let hi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(self.0));
            half(lo) + half(hi)
        }
    }

    // SAFETY: as `Lanes`.
    unsafe impl Lanes32 for F8 {
        type Wide = crate::solver::lanes::wide::avx2::A2;
        #[inline(always)]
        unsafe fn gather<I: Idx>(v: *const f32, j: *const I, live: usize) -> Self {
            let idx = if I::WIDE {
                _mm256_loadu_si256(j as *const __m256i)
            } else {
                _mm256_cvtepu16_epi32(_mm_loadu_si128(j as *const __m128i))
            };
            if live < LANES {
                let f = _mm256_setzero_ps();
                F8(_mm256_mask_i32gather_ps::<4>(f, v, idx, live_mask(live)))
            } else {
                F8(_mm256_i32gather_ps::<4>(v, idx))
            }
        }
    }
}
