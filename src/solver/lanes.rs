//! The pair loops over the neighbour lists (density, forces, the
//! compensation term of transitions), LANES = 8 pairs at a time with one
//! partial sum per lane, added in a fixed order at the end. (The list
//! build's candidate scan, in f32, is `neighbours::scan`.)
//!
//! The loops are written once, generic over [`Lanes`], and compiled three
//! times: portable (`[f64; 8]`), AVX2 (two 4-wide registers) and AVX-512
//! (one 8-wide register); the widest the CPU has is chosen at run time.
//! Every build performs the same IEEE operations in the same order with the
//! same lane assignment (no FMA contraction, no approximate instructions),
//! so all three give the same bits. `sqrt` and division are IEEE
//! operations, exactly rounded, so they too agree. (Replacing them by
//! Newton iterations from an f32 or a bit-pattern guess measured 15–30 %
//! slower: docs/performance.md.)

use super::compensation::{Comp, COMPENSATION_RATE_LIMIT};
use super::neighbours::pair_list::Row;
use super::neighbours::NbrChunk;
use super::records::{ForceConsts, KernelConsts, Soa, BOUNDARY_PRESSURE_FACTOR, LANES, R4};
use super::{Isa, V3};
use crate::kernel::R_EPS;

/// Eight f64 lanes. Every method is one IEEE operation per lane (or a data
/// movement), so all implementations agree bitwise.
///
/// # Safety
/// Implementations may use CPU features: call them only from code compiled
/// for (and running on) a CPU that has them.
pub(super) unsafe trait Lanes: Copy {
    unsafe fn splat(x: f64) -> Self;
    unsafe fn add(self, o: Self) -> Self;
    unsafe fn sub(self, o: Self) -> Self;
    unsafe fn mul(self, o: Self) -> Self;
    unsafe fn max(self, o: Self) -> Self;
    unsafe fn min(self, o: Self) -> Self;
    unsafe fn div(self, o: Self) -> Self;
    unsafe fn sqrt(self) -> Self;
    /// `self` where `a > b`, else +0.
    unsafe fn keep_gt(self, a: Self, b: Self) -> Self;
    /// Fields (0, 1, 2, 3) of the records at `recs + j[l]`, with field 3
    /// (the mass or Ψ) +0 in the lanes l ≥ `live`. All eight entries and
    /// their records are readable.
    unsafe fn load8<I: Idx>(recs: *const R4, j: *const I, live: usize) -> [Self; 4];
    /// `v[j[l]]` in the lanes l < `live`, +0 in the others (not read).
    unsafe fn gather<I: Idx>(v: *const f64, j: *const I, live: usize) -> Self;
    /// ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7)).
    unsafe fn hsum(self) -> f64;
}

#[inline(always)]
unsafe fn zero<T: Lanes>() -> T {
    T::splat(0.0)
}

#[inline(always)]
unsafe fn dist2<T: Lanes>(dx: T, dy: T, dz: T) -> T {
    dx.mul(dx).add(dy.mul(dy)).add(dz.mul(dz))
}

/// A list entry: a 32-bit index, or a 16-bit offset from a row's base.
pub(super) trait Idx: Copy {
    /// True for 32-bit entries.
    const WIDE: bool;
    fn get(self) -> usize;
}

impl Idx for u16 {
    const WIDE: bool = false;
    #[inline(always)]
    fn get(self) -> usize {
        self as usize
    }
}

impl Idx for u32 {
    const WIDE: bool = true;
    #[inline(always)]
    fn get(self) -> usize {
        self as usize
    }
}

/// Runs `$body` for each block of LANES entries of a list row, with `$j`
/// the block's entries, `$live` the number of them in the row (the
/// constant LANES in the full blocks, so their loads test nothing; fewer in
/// a last, partial block), and `$base` the index entry 0 stands for
/// (record pointers are offset by it). A macro rather than a function taking a
/// closure: closures do not inherit `#[target_feature]`, and the
/// intrinsics inside would not be inlined.
macro_rules! for_blocks {
    ($row:expr, |$j:ident, $live:ident, $base:ident| $body:block) => {
        match $row {
            Row::Wide { e, len } => for_blocks!(@run e, 0usize, len, $j, $live, $base, $body),
            Row::Narrow { e, base, len } => {
                for_blocks!(@run e, base as usize, len, $j, $live, $base, $body)
            }
        }
    };
    (@run $e:ident, $b:expr, $len:ident, $j:ident, $live:ident, $base:ident, $body:block) => {{
        let $base = $b;
        let full = $len / LANES * LANES;
        let mut k = 0;
        while k < full {
            let $j = $e.as_ptr().add(k);
            let $live = LANES;
            $body
            k += LANES;
        }
        if k < $len {
            let $j = $e.as_ptr().add(k);
            let $live = $len - k;
            $body
        }
    }};
}

/// Σ_j m_j w(r_ij) over one list row and, with GAIN, Σ_j m_j q²(1 − q):
/// times w_c/ρ_i, the local gradient gain (−r·w' = 3·w_c·q²·(1 − q)).
#[inline(always)]
unsafe fn kernel_sum<T: Lanes, const GAIN: bool>(
    list: Row,
    recs: &[R4],
    k: &KernelConsts,
    xi: [T; 3],
) -> (f64, f64) {
    let (one, inv_h, wc) = (T::splat(1.0), T::splat(k.inv_h), T::splat(k.wc));
    let (mut acc, mut gain) = (zero::<T>(), zero::<T>());
    for_blocks!(list, |j, live, base| {
        let [x, y, z, m] = T::load8(recs.as_ptr().add(base), j, live);
        let r2 = dist2(xi[0].sub(x), xi[1].sub(y), xi[2].sub(z));
        let r = r2.sqrt();
        let q = one.sub(r.mul(inv_h)).max(zero());
        acc = acc.add(m.mul(wc.mul(q).mul(q).mul(q)));
        if GAIN {
            gain = gain.add(m.mul(q).mul(q).mul(one.sub(q)));
        }
    });
    (acc.hsum(), if GAIN { gain.hsum() } else { 0.0 })
}

/// Summed density of one chunk, and with LG each particle's gain sum
/// (`kernel_sum`) into `g_c`.
#[inline(always)]
unsafe fn density<T: Lanes, const LG: bool>(
    nc: &NbrChunk,
    fa: &[R4],
    bs: &Soa,
    k: &KernelConsts,
    w0: f64,
    rho_c: &mut [f64],
    g_c: &mut [f64],
) {
    for (li, rho_out) in rho_c.iter_mut().enumerate() {
        let i = nc.start + li;
        let [xi, yi, zi, mi] = fa[i].0;
        let xv = [T::splat(xi), T::splat(yi), T::splat(zi)];
        let (fl, bl) = (nc.f.row(li), nc.b.row(li));
        let (s, mut g) = kernel_sum::<T, LG>(fl, fa, k, xv);
        let mut rho = mi * w0 + s;
        if bl.len() > 0 {
            let (sb, gb) = kernel_sum::<T, LG>(bl, &bs.a, k, xv);
            rho += sb;
            g += gb;
        }
        *rho_out = rho;
        if LG {
            g_c[li] = g;
        }
    }
}

/// Accelerations and XSPH corrections of one chunk: fluid pressure (eq 4),
/// artificial viscosity (VISC), XSPH (XS), boundary pressure and boundary
/// friction (BF), gravity, and the unweighted compensation term (CP, during
/// transitions), summed over the same fluid list in the same pass.
///
/// One function of about 120 lines on purpose: every term of a pair shares
/// one walk of the row (its loads, r and q computed once), the per-lane
/// partial sums must be added in this fixed order for the bits to match
/// across builds, and the row walks are `for_blocks!` bodies (a macro:
/// closures do not inherit `#[target_feature]`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn force<T: Lanes, const VISC: bool, const XS: bool, const BF: bool, const CP: bool>(
    nc: &NbrChunk,
    fs: &Soa,
    rho: &[f64],
    bs: &Soa,
    c: &ForceConsts,
    cp: &Comp,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    let k = &c.k;
    let (one, inv_h, wc, dwc) = (
        T::splat(1.0),
        T::splat(k.inv_h),
        T::splat(k.wc),
        T::splat(k.dwc),
    );
    let reps2 = T::splat(R_EPS * R_EPS);
    let (neg_knu, eta2, e2) = (T::splat(-c.knu), T::splat(c.eta2), T::splat(c.e2));
    let h2v = T::splat(cp.h2);
    for li in 0..a_c.len() {
        let i = nc.start + li;
        let [xi, yi, zi, _] = fs.a[i].0;
        let [vxi, vyi, vzi, pri] = fs.b[i].0;
        let ri = rho[i];
        let (xiv, yiv, ziv) = (T::splat(xi), T::splat(yi), T::splat(zi));
        let (vxiv, vyiv, vziv) = (T::splat(vxi), T::splat(vyi), T::splat(vzi));
        let (riv, priv_) = (T::splat(ri), T::splat(pri));
        let (fl, bl) = (nc.f.row(li), nc.b.row(li));
        let (mut ax, mut ay, mut az) = (zero::<T>(), zero::<T>(), zero::<T>());
        let (mut ux, mut uy, mut uz) = (zero::<T>(), zero::<T>(), zero::<T>());
        let (mut cx, mut cy, mut cz) = (zero::<T>(), zero::<T>(), zero::<T>());
        let mut rate = zero::<T>();
        for_blocks!(fl, |blk, live, base| {
            let [x, y, z, mj] = T::load8(fs.a.as_ptr().add(base), blk, live);
            let [vx, vy, vz, ptj] = T::load8(fs.b.as_ptr().add(base), blk, LANES);
            let (dx, dy, dz) = (xiv.sub(x), yiv.sub(y), ziv.sub(z));
            let r2 = dist2(dx, dy, dz);
            let r = r2.sqrt();
            let q = one.sub(r.mul(inv_h)).max(zero());
            let dq2 = dwc.mul(q).mul(q);
            let mut coef = priv_.add(ptj);
            let (vx, vy, vz) = (vxiv.sub(vx), vyiv.sub(vy), vziv.sub(vz));
            let mut rirj = zero::<T>();
            if VISC || XS {
                rirj = riv.add(T::gather(rho.as_ptr().add(base), blk, LANES));
            }
            // dw/dr / r, zero for coincident particles. (Sharing one
            // division between this quotient and the viscous one measured
            // 4 % faster on the AVX-512 VM, and no faster on the AVX2 EPYC
            // VM (forces 0.98, step 1.00): docs/performance.md.)
            let gs = dq2.div(r).keep_gt(r2, reps2);
            if VISC {
                // −ν·min(v·d, 0)/(r² + η²), ν = 2αhc/(ρi + ρj)
                let vr = vx.mul(dx).add(vy.mul(dy)).add(vz.mul(dz));
                let den = rirj.mul(r2.add(eta2));
                coef = coef.add(neg_knu.mul(vr.min(zero())).div(den));
            }
            let f = mj.mul(coef);
            ax = ax.sub(dx.mul(gs).mul(f));
            ay = ay.sub(dy.mul(gs).mul(f));
            az = az.sub(dz.mul(gs).mul(f));
            if XS {
                let w = wc.mul(q).mul(q).mul(q);
                let s = e2.mul(mj).div(rirj).mul(w);
                ux = ux.sub(vx.mul(s));
                uy = uy.sub(vy.mul(s));
                uz = uz.sub(vz.mul(s));
            }
            if CP {
                // eq 14, unweighted: −Σ_j k_j (v_i − v_j) over r < h
                let k = T::gather(cp.kj.as_ptr().add(base), blk, live).keep_gt(h2v, r2);
                cx = cx.sub(vx.mul(k));
                cy = cy.sub(vy.mul(k));
                cz = cz.sub(vz.mul(k));
                rate = rate.add(k.max(zero::<T>().sub(k)));
            }
        });
        let mut a = c.g + V3::new(ax.hsum(), ay.hsum(), az.hsum());
        if bl.len() > 0 {
            let (mut bx, mut by, mut bz) = (zero::<T>(), zero::<T>(), zero::<T>());
            let pbf = T::splat(BOUNDARY_PRESSURE_FACTOR * pri);
            let neg_nu = T::splat(-(c.knu_b / ri));
            for_blocks!(bl, |blk, live, base| {
                let [x, y, z, psi] = T::load8(bs.a.as_ptr().add(base), blk, live);
                let (dx, dy, dz) = (xiv.sub(x), yiv.sub(y), ziv.sub(z));
                let r2 = dist2(dx, dy, dz);
                let r = r2.sqrt();
                let q = one.sub(r.mul(inv_h)).max(zero());
                let gs = dwc.mul(q).mul(q).div(r).keep_gt(r2, reps2);
                let mut coef = pbf;
                if BF {
                    let [bvx, bvy, bvz, ab] = T::load8(bs.b.as_ptr().add(base), blk, LANES);
                    let vr = vxiv
                        .sub(bvx)
                        .mul(dx)
                        .add(vyiv.sub(bvy).mul(dy))
                        .add(vziv.sub(bvz).mul(dz));
                    let nu = neg_nu.mul(ab);
                    coef = coef.add(nu.mul(vr.min(zero())).div(r2.add(eta2)));
                }
                let f = psi.mul(coef);
                bx = bx.sub(dx.mul(gs).mul(f));
                by = by.sub(dy.mul(gs).mul(f));
                bz = bz.sub(dz.mul(gs).mul(f));
            });
            a += V3::new(bx.hsum(), by.hsum(), bz.hsum());
        }
        if CP {
            // Added to the summed rest, not lane by lane, after its
            // explicit limit on dt·Σ|k_j|.
            let mut comp = V3::new(cx.hsum(), cy.hsum(), cz.hsum());
            let rate = rate.hsum();
            if rate * cp.dt > COMPENSATION_RATE_LIMIT {
                comp *= COMPENSATION_RATE_LIMIT / (rate * cp.dt);
            }
            a += comp;
        }
        a_c[li] = a;
        if XS {
            x_c[li] = V3::new(ux.hsum(), uy.hsum(), uz.hsum());
        }
    }
}

// ----- portable build --------------------------------------------------

#[derive(Clone, Copy)]
struct P8([f64; LANES]);

impl P8 {
    #[inline(always)]
    fn map2(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = f(self.0[l], o.0[l]);
        }
        P8(r)
    }
}

// SAFETY: plain f64 arithmetic, no CPU features.
unsafe impl Lanes for P8 {
    #[inline(always)]
    unsafe fn splat(x: f64) -> Self {
        P8([x; LANES])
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
        self.map2(self, |a, _| a.sqrt())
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
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = if a.0[l] > b.0[l] { self.0[l] } else { 0.0 };
        }
        P8(r)
    }
    #[inline(always)]
    unsafe fn load8<I: Idx>(recs: *const R4, j: *const I, live: usize) -> [Self; 4] {
        let mut f = [[0.0; LANES]; 4];
        for l in 0..LANES {
            let r = &(*recs.add((*j.add(l)).get())).0;
            for (c, fc) in f.iter_mut().enumerate() {
                fc[l] = if c == 3 && l >= live { 0.0 } else { r[c] };
            }
        }
        [P8(f[0]), P8(f[1]), P8(f[2]), P8(f[3])]
    }
    #[inline(always)]
    unsafe fn gather<I: Idx>(v: *const f64, j: *const I, live: usize) -> Self {
        let mut r = [0.0; LANES];
        for (l, rl) in r.iter_mut().enumerate().take(live) {
            *rl = *v.add((*j.add(l)).get());
        }
        P8(r)
    }
    #[inline(always)]
    unsafe fn hsum(self) -> f64 {
        let a = self.0;
        ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
    }
}

// ----- AVX2 build: two 4-wide registers ---------------------------------

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Idx, Lanes, LANES, R4};
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(super) struct A2([__m256d; 2]);

    #[inline(always)]
    unsafe fn both(a: A2, b: A2, f: impl Fn(__m256d, __m256d) -> __m256d) -> A2 {
        A2([f(a.0[0], b.0[0]), f(a.0[1], b.0[1])])
    }

    /// Records at four pointers, transposed into (field 0, 1, 2, 3).
    #[inline(always)]
    pub(super) unsafe fn transpose4(p: [*const f64; 4]) -> [__m256d; 4] {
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

    /// Four entries as 32-bit indices.
    #[inline(always)]
    pub(super) unsafe fn idx4<I: Idx>(j: *const I) -> __m128i {
        if I::WIDE {
            _mm_loadu_si128(j as *const __m128i)
        } else {
            _mm_cvtepu16_epi32(_mm_loadl_epi64(j as *const __m128i))
        }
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
        unsafe fn gather<I: Idx>(v: *const f64, j: *const I, live: usize) -> Self {
            let (i0, i1) = (idx4(j), idx4(j.add(4)));
            if live < LANES {
                let f = _mm256_setzero_pd();
                A2([
                    _mm256_mask_i32gather_pd::<8>(f, v, i0, live_mask(live, 0)),
                    _mm256_mask_i32gather_pd::<8>(f, v, i1, live_mask(live, 1)),
                ])
            } else {
                A2([
                    _mm256_i32gather_pd::<8>(v, i0),
                    _mm256_i32gather_pd::<8>(v, i1),
                ])
            }
        }
        #[inline(always)]
        unsafe fn hsum(self) -> f64 {
            debug_assert_eq!(LANES, 8);
            hsum4(self.0[0]) + hsum4(self.0[1])
        }
    }
}

// ----- AVX-512 build: one 8-wide register -------------------------------

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{Idx, Lanes, LANES, R4};
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(super) struct A5(__m512d);

    /// Two 4-field records in one register.
    #[inline(always)]
    unsafe fn pair(p: *const f64, q: *const f64) -> __m512d {
        _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(_mm256_load_pd(p)), _mm256_load_pd(q))
    }

    /// Eight records, transposed into (field 0, 1, 2, 3), lanes in order.
    #[inline(always)]
    unsafe fn transpose8(p: [*const f64; 8]) -> [__m512d; 4] {
        let z0 = pair(p[0], p[1]); // x0 y0 z0 m0 x1 y1 z1 m1
        let z1 = pair(p[2], p[3]);
        let z2 = pair(p[4], p[5]);
        let z3 = pair(p[6], p[7]);
        let t0 = _mm512_unpacklo_pd(z0, z1); // x0 x2 z0 z2 x1 x3 z1 z3
        let t1 = _mm512_unpackhi_pd(z0, z1); // y0 y2 m0 m2 y1 y3 m1 m3
        let t2 = _mm512_unpacklo_pd(z2, z3); // x4 x6 z4 z6 x5 x7 z5 z7
        let t3 = _mm512_unpackhi_pd(z2, z3);
        let ia = _mm512_setr_epi64(0, 4, 1, 5, 8, 12, 9, 13);
        let ib = _mm512_setr_epi64(2, 6, 3, 7, 10, 14, 11, 15);
        [
            _mm512_permutex2var_pd(t0, ia, t2),
            _mm512_permutex2var_pd(t1, ia, t3),
            _mm512_permutex2var_pd(t0, ib, t2),
            _mm512_permutex2var_pd(t1, ib, t3),
        ]
    }

    #[inline(always)]
    unsafe fn hsum4(v: __m256d) -> f64 {
        let mut a = [0.0; 4];
        _mm256_storeu_pd(a.as_mut_ptr(), v);
        (a[0] + a[1]) + (a[2] + a[3])
    }

    // SAFETY: used only inside `#[target_feature(enable = "avx512f")]`
    // functions, which run only after AVX-512F was detected.
    unsafe impl Lanes for A5 {
        #[inline(always)]
        unsafe fn splat(x: f64) -> Self {
            A5(_mm512_set1_pd(x))
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            A5(_mm512_add_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self {
            A5(_mm512_sub_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            A5(_mm512_mul_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn max(self, o: Self) -> Self {
            A5(_mm512_max_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn min(self, o: Self) -> Self {
            A5(_mm512_min_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self {
            A5(_mm512_div_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self {
            A5(_mm512_sqrt_pd(self.0))
        }
        #[inline(always)]
        unsafe fn keep_gt(self, a: Self, b: Self) -> Self {
            let m = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(a.0, b.0);
            A5(_mm512_maskz_mov_pd(m, self.0))
        }
        #[inline(always)]
        unsafe fn load8<I: Idx>(recs: *const R4, j: *const I, live: usize) -> [Self; 4] {
            let p = |l: usize| recs.add((*j.add(l)).get()) as *const f64;
            let mut t = transpose8([p(0), p(1), p(2), p(3), p(4), p(5), p(6), p(7)]);
            if live < LANES {
                let m = ((1u32 << live) - 1) as __mmask8;
                t[3] = _mm512_maskz_mov_pd(m, t[3]);
            }
            [A5(t[0]), A5(t[1]), A5(t[2]), A5(t[3])]
        }
        #[inline(always)]
        unsafe fn gather<I: Idx>(v: *const f64, j: *const I, live: usize) -> Self {
            let idx = if I::WIDE {
                _mm256_loadu_si256(j as *const __m256i)
            } else {
                _mm256_cvtepu16_epi32(_mm_loadu_si128(j as *const __m128i))
            };
            if live < LANES {
                let m = ((1u32 << live) - 1) as __mmask8;
                A5(_mm512_mask_i32gather_pd::<8>(
                    _mm512_setzero_pd(),
                    m,
                    idx,
                    v,
                ))
            } else {
                A5(_mm512_i32gather_pd::<8>(idx, v))
            }
        }
        #[inline(always)]
        unsafe fn hsum(self) -> f64 {
            let lo = _mm512_castpd512_pd256(self.0);
            let hi = _mm512_extractf64x4_pd::<1>(self.0);
            hsum4(lo) + hsum4(hi)
        }
    }
}

// ----- dispatch ----------------------------------------------------------

fn check(nc: &NbrChunk, fs: &Soa, bs: &Soa) {
    // Every list index decodes below the bounds recorded at the build, so
    // the unchecked loads stay in bounds.
    assert!(nc.f.bound() as usize <= fs.len() && nc.b.bound() as usize <= bs.len());
    assert!(fs.b.len() >= fs.len());
    assert!(nc.start + nc.f.particles() <= fs.len());
}

/// Instantiates a generic loop for each build, behind `#[target_feature]`.
macro_rules! builds {
    ($name:ident < $($c:ident),* > ($($a:ident : $t:ty),*) => $body:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx2_build<$(const $c: bool),*>($($a: $t),*) {
            $body::<avx2::A2 $(, $c)*>($($a),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx512_build<$(const $c: bool),*>($($a: $t),*) {
            $body::<avx512::A5 $(, $c)*>($($a),*)
        }
        /// # Safety
        /// `isa` runs on this CPU; list indices are in bounds.
        #[allow(clippy::too_many_arguments)]
        pub(super) unsafe fn $name<$(const $c: bool),*>(isa: Isa, $($a: $t),*) {
            match isa {
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => avx512_build::<$($c),*>($($a),*),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => avx2_build::<$($c),*>($($a),*),
                _ => $body::<P8 $(, $c)*>($($a),*),
            }
        }
    };
}

mod d {
    use super::*;
    builds!(run<LG>(nc: &NbrChunk, fa: &[R4], bs: &Soa, k: &KernelConsts, w0: f64, rho_c: &mut [f64], g_c: &mut [f64]) => density);
}

mod f {
    use super::*;
    builds!(run<VISC, XS, BF, CP>(nc: &NbrChunk, fs: &Soa, rho: &[f64], bs: &Soa, c: &ForceConsts, cp: &Comp, a_c: &mut [V3], x_c: &mut [V3]) => force);
}

/// Summed density of one chunk (before the floor and the EOS), and when
/// `g_c` is given, each particle's local gradient gain's sum
/// Σ_j m_j q²(1 − q) (`kernel_sum`).
#[allow(clippy::too_many_arguments)]
pub(super) fn density_chunk(
    isa: Isa,
    nc: &NbrChunk,
    fa: &[R4],
    bs: &Soa,
    k: &KernelConsts,
    w0: f64,
    rho_c: &mut [f64],
    g_c: Option<&mut [f64]>,
) {
    // Every entry decodes below the bounds recorded at the build.
    assert!(nc.f.bound() as usize <= fa.len() && nc.b.bound() as usize <= bs.len());
    assert!(nc.start + rho_c.len() <= fa.len());
    // SAFETY: `isa` runs on this CPU; indices checked above.
    unsafe {
        match g_c {
            Some(g_c) => {
                assert!(g_c.len() == rho_c.len());
                d::run::<true>(isa, nc, fa, bs, k, w0, rho_c, g_c)
            }
            None => d::run::<false>(isa, nc, fa, bs, k, w0, rho_c, &mut []),
        }
    }
}

/// Accelerations and the XSPH correction of one chunk, with the unweighted
/// compensation term when `cp` is given. `rho` is the fluid's density;
/// `x_c` is written only with XSPH (`c.eps_xsph > 0`) and may be empty
/// otherwise.
#[allow(clippy::too_many_arguments)]
pub(super) fn force_chunk(
    isa: Isa,
    nc: &NbrChunk,
    fs: &Soa,
    rho: &[f64],
    bs: &Soa,
    c: &ForceConsts,
    cp: Option<&Comp>,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    check(nc, fs, bs);
    // Fluid indices (real ones: the lanes past a row's end gather nothing).
    assert!(nc.f.bound() as usize <= rho.len().max(1) && nc.start + a_c.len() <= rho.len());
    assert!(c.eps_xsph <= 0.0 || x_c.len() == a_c.len());
    // Boundary velocities exist only with boundary friction.
    assert!(c.alpha_b <= 0.0 || bs.b.len() >= bs.len());
    if let Some(cp) = cp {
        assert!(cp.kj.len() >= fs.len());
    }
    let none = Comp {
        kj: &[],
        h2: 0.0,
        dt: 0.0,
    };
    // SAFETY: `isa` runs on this CPU; indices checked above.
    unsafe {
        match cp {
            Some(cp) => force_with::<true>(isa, nc, fs, rho, bs, c, cp, a_c, x_c),
            None => force_with::<false>(isa, nc, fs, rho, bs, c, &none, a_c, x_c),
        }
    }
}

/// # Safety
/// As `f::run`.
#[allow(clippy::too_many_arguments)]
unsafe fn force_with<const CP: bool>(
    isa: Isa,
    nc: &NbrChunk,
    fs: &Soa,
    rho: &[f64],
    bs: &Soa,
    c: &ForceConsts,
    cp: &Comp,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    macro_rules! go {
        ($v:literal, $x:literal, $b:literal) => {
            f::run::<$v, $x, $b, CP>(isa, nc, fs, rho, bs, c, cp, a_c, x_c)
        };
    }
    match (c.alpha > 0.0, c.eps_xsph > 0.0, c.alpha_b > 0.0) {
        (false, false, false) => go!(false, false, false),
        (false, false, true) => go!(false, false, true),
        (false, true, false) => go!(false, true, false),
        (false, true, true) => go!(false, true, true),
        (true, false, false) => go!(true, false, false),
        (true, false, true) => go!(true, false, true),
        (true, true, false) => go!(true, true, false),
        (true, true, true) => go!(true, true, true),
    }
}
