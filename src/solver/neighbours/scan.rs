//! The list build's candidate scan in f32 (`scan32`): portable, AVX2 and
//! AVX-512 builds that return the same lists.

use crate::solver::{Isa, V3};

/// Positions rounded to f32, struct of arrays, for the list build's
/// candidate scan (16 candidates per AVX-512 instruction, 8 per AVX2 one).
#[derive(Debug, Clone, Default)]
pub(in crate::solver) struct Pos32 {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Pos32 {
    /// Replaces the contents by `pts` in order.
    pub(in crate::solver) fn set(&mut self, pts: impl Iterator<Item = V3>) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        for p in pts {
            self.x.push(p.x as f32);
            self.y.push(p.y as f32);
            self.z.push(p.z as f32);
        }
    }
    pub(in crate::solver) fn len(&self) -> usize {
        self.x.len().min(self.y.len()).min(self.z.len())
    }
    pub(in crate::solver) fn get(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }
}

/// One candidate, in the same f32 operations as every SIMD lane.
#[inline(always)]
fn d2_32(q: [f32; 3], x: f32, y: f32, z: f32) -> f32 {
    let (dx, dy, dz) = (q[0] - x, q[1] - y, q[2] - z);
    dx * dx + dy * dy + dz * dz
}

/// What a scan looks for: slots closer than √r2 to q (in f32), but `skip`.
#[derive(Clone, Copy)]
struct Query {
    q: [f32; 3],
    r2: f32,
    skip: usize,
}

/// Scalar scan of `s..end` from `k` on (the portable build); returns the
/// new count.
///
/// # Safety
/// `end <= p.len()`, and `dst` has room for `end - s` more entries.
#[inline(always)]
unsafe fn scan32_scalar(
    p: &Pos32,
    mut s: usize,
    end: usize,
    q: Query,
    dst: *mut u32,
    mut k: usize,
) -> usize {
    while s < end {
        let d2 = d2_32(
            q.q,
            *p.x.get_unchecked(s),
            *p.y.get_unchecked(s),
            *p.z.get_unchecked(s),
        );
        *dst.add(k) = s as u32;
        k += (d2 < q.r2 && s != q.skip) as usize;
        s += 1;
    }
    k
}

#[cfg(target_arch = "x86_64")]
mod scan_simd {
    use super::{Pos32, Query};
    use std::arch::x86_64::*;

    /// For each 8-bit lane mask, the positions of its set lanes in
    /// ascending order, one per byte from the lowest (the rest 0): the
    /// AVX2 scan's compress, 2 KiB.
    const COMPRESS8: [u64; 256] = {
        let mut t = [0u64; 256];
        let mut m = 0;
        while m < 256 {
            let (mut v, mut k, mut l) = (0u64, 0, 0);
            while l < 8 {
                if m & (1 << l) != 0 {
                    v |= (l as u64) << (8 * k);
                    k += 1;
                }
                l += 1;
            }
            t[m] = v;
            m += 1;
        }
        t
    };

    /// # Safety
    /// AVX2 and POPCNT present; every run within `p`; `dst` has room for
    /// the runs' total length + 8.
    #[target_feature(enable = "avx2,popcnt")]
    pub(super) unsafe fn avx2(
        p: &Pos32,
        runs: &[(usize, usize)],
        qq: Query,
        dst: *mut u32,
    ) -> usize {
        let Query { q, r2, skip } = qq;
        let (qx, qy, qz) = (
            _mm256_set1_ps(q[0]),
            _mm256_set1_ps(q[1]),
            _mm256_set1_ps(q[2]),
        );
        let r2v = _mm256_set1_ps(r2);
        let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let mut k = 0usize;
        for &(start, end) in runs {
            let mut s = start;
            while s < end {
                // The last block of a run loads only its live lanes (masked
                // lanes are not read, so nothing past the run is touched).
                let live = (end - s).min(8);
                let lm = _mm256_cmpgt_epi32(_mm256_set1_epi32(live as i32), iota);
                let ld = |v: &[f32]| {
                    if live == 8 {
                        _mm256_loadu_ps(v.as_ptr().add(s))
                    } else {
                        _mm256_maskload_ps(v.as_ptr().add(s), lm)
                    }
                };
                let dx = _mm256_sub_ps(qx, ld(&p.x));
                let dy = _mm256_sub_ps(qy, ld(&p.y));
                let dz = _mm256_sub_ps(qz, ld(&p.z));
                let d2 = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                    _mm256_mul_ps(dz, dz),
                );
                let mut m = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d2, r2v)) as u32;
                m &= (1u32 << live) - 1;
                if skip.wrapping_sub(s) < 8 {
                    m &= !(1u32 << (skip - s));
                }
                // The selected slots s + l, packed to the front and stored
                // whole: the 8 − popcount entries past them are overwritten
                // by the next block or lie in the reserved slack.
                let pos = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(COMPRESS8[m as usize] as i64));
                let idx = _mm256_add_epi32(_mm256_set1_epi32(s as i32), pos);
                _mm256_storeu_si256(dst.add(k) as *mut __m256i, idx);
                k += m.count_ones() as usize;
                s += 8;
            }
        }
        k
    }

    /// # Safety
    /// AVX-512F and POPCNT present; every run within `p`; `dst` has room
    /// for the runs' total length + 16.
    #[target_feature(enable = "avx512f,popcnt")]
    pub(super) unsafe fn avx512(
        p: &Pos32,
        runs: &[(usize, usize)],
        qq: Query,
        dst: *mut u32,
    ) -> usize {
        let Query { q, r2, skip } = qq;
        let (qx, qy, qz) = (
            _mm512_set1_ps(q[0]),
            _mm512_set1_ps(q[1]),
            _mm512_set1_ps(q[2]),
        );
        let r2v = _mm512_set1_ps(r2);
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let mut k = 0usize;
        for &(start, end) in runs {
            let mut s = start;
            while s < end {
                // The last block of a run loads only its live lanes.
                let live: u16 = if end - s >= 16 {
                    0xFFFF
                } else {
                    (1u16 << (end - s)) - 1
                };
                let ld = |v: &[f32]| _mm512_maskz_loadu_ps(live, v.as_ptr().add(s));
                let dx = _mm512_sub_ps(qx, ld(&p.x));
                let dy = _mm512_sub_ps(qy, ld(&p.y));
                let dz = _mm512_sub_ps(qz, ld(&p.z));
                let d2 = _mm512_add_ps(
                    _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                    _mm512_mul_ps(dz, dz),
                );
                let mut m = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(live, d2, r2v);
                if skip.wrapping_sub(s) < 16 {
                    m &= !(1u16 << (skip - s));
                }
                let idx = _mm512_add_epi32(_mm512_set1_epi32(s as i32), iota);
                _mm512_storeu_si512(dst.add(k) as *mut _, _mm512_maskz_compress_epi32(m, idx));
                k += m.count_ones() as usize;
                s += 16;
            }
        }
        k
    }
}

/// Makes room for `need` more entries in a neighbour list, growing it by
/// an eighth at a time instead of doubling: lists are rebuilt into the same
/// buffers, so the first build sets their size, and doubling would leave up
/// to half of that memory unused.
pub(super) fn reserve_list<T>(out: &mut Vec<T>, need: usize) {
    if out.capacity() - out.len() < need {
        out.reserve_exact(need.max(out.len() / 8));
    }
}

/// Appends to `out`, in order, the indices s in the `runs` (half-open
/// ranges of slots) with |q − p_s|² < r2 in f32 arithmetic, except `skip`.
/// Every build computes each candidate with the same f32 operations, so
/// the lists are the same on every build.
pub(super) fn scan32(
    isa: Isa,
    p: &Pos32,
    runs: &[(usize, usize)],
    q: [f32; 3],
    r2: f32,
    skip: usize,
    out: &mut Vec<u32>,
) {
    let mut total = 0;
    for &(a, b) in runs {
        assert!(a <= b && b <= p.len());
        total += b - a;
    }
    reserve_list(out, total + 16);
    let base = out.len();
    // SAFETY: room for total + 16 entries reserved; runs within p.
    unsafe {
        let dst = out.as_mut_ptr().add(base);
        let qq = Query { q, r2, skip };
        let k = match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => scan_simd::avx512(p, runs, qq, dst),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => scan_simd::avx2(p, runs, qq, dst),
            _ => runs
                .iter()
                .fold(0, |k, &(a, b)| scan32_scalar(p, a, b, qq, dst, k)),
        };
        out.set_len(base + k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every build's f32 scan returns the portable build's list, for runs
    /// of every length around the SIMD widths and a skip inside them.
    #[test]
    fn builds_agree_on_the_f32_scan() {
        let pts: Vec<V3> = (0..70)
            .map(|i| {
                let t = i as f64 * 0.37;
                V3::new(t.sin(), (2.0 * t).cos(), t * 0.01)
            })
            .collect();
        let mut p = Pos32::default();
        p.set(pts.iter().copied());
        for isa in Isa::available() {
            for start in [0, 3, 17] {
                for end in start..70 {
                    let (mut a, mut b) = (Vec::new(), Vec::new());
                    let runs = [(start, end), (end / 3, end / 2)];
                    scan32(Isa::Portable, &p, &runs, [0.1, 0.2, 0.3], 0.8, 20, &mut a);
                    scan32(isa, &p, &runs, [0.1, 0.2, 0.3], 0.8, 20, &mut b);
                    assert_eq!(a, b, "{isa:?} {start}..{end}");
                    assert!(!a.contains(&20));
                }
            }
        }
    }
}
