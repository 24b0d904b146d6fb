//! The pair loops over the neighbour lists (density, forces, the
//! compensation term of transitions), LANES = 8 pairs at a time with one
//! partial sum per lane, added in a fixed order at the end. (The list
//! build's candidate scan, in f32, is `neighbours::scan`.)
//!
//! Fluid rows run in f32 (`single`: 8 lanes in one AVX2 register, 16-byte
//! records, positions relative to the container's centre); boundary rows
//! in f64 (`wide`), so that each pair term between the fluid and a tool is
//! the same f64 value the wrench pass sums, and the coupling stays
//! momentum-exact. The error this costs is bounded in the tests and
//! measured in docs/performance.md (issue 19).
//!
//! The loops are written once, generic over [`Lanes`], and compiled three
//! times: portable, AVX2 and AVX-512 (the AVX2 lanes, compiled with
//! AVX-512 enabled); the widest the CPU has is chosen at run time. Every
//! build performs the same IEEE operations in the same order with the same
//! lane assignment (no FMA contraction, no approximate instructions), so
//! all three give the same bits. `sqrt` and division are IEEE operations,
//! exactly rounded, so they too agree. (Replacing them by Newton iterations
//! from an f32 or a bit-pattern guess measured 15–30 % slower:
//! docs/performance.md.)

use super::compensation::{Comp, COMPENSATION_RATE_LIMIT};
use super::neighbours::pair_list::Row;
use super::neighbours::NbrChunk;
use super::records::{
    FluidRecs, ForceConsts, KernelConsts, R4f, Soa, BOUNDARY_PRESSURE_FACTOR, LANES, R4,
};
use super::{Isa, V3};
use crate::kernel::R_EPS;

mod portable;
mod single;
mod wide;

use single::Lanes32;

/// Eight lanes of f64 (`wide`) or f32 (`single`). Every method is one IEEE
/// operation per lane (or a data movement), so all implementations of one
/// precision agree bitwise.
///
/// # Safety
/// Implementations may use CPU features: call them only from code compiled
/// for (and running on) a CPU that has them.
pub(super) unsafe trait Lanes: Copy {
    /// The record type `load8` reads.
    type Rec;
    /// `x` in every lane, rounded to the lanes' precision.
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
    /// (the mass, Ψ or P/ρ²/K) +0 in the lanes l ≥ `live`. All eight
    /// entries and their records are readable.
    unsafe fn load8<I: Idx>(recs: *const Self::Rec, j: *const I, live: usize) -> [Self; 4];
    /// The lanes, in f64, added as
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
/// times w_c/ρ_i, the local gradient gain (−r·w' = 3·w_c·q²·(1 − q)). In
/// the lanes' precision (f32 for fluid rows, f64 for boundary rows), the
/// lanes added in f64.
#[inline(always)]
unsafe fn kernel_sum<T: Lanes, const GAIN: bool>(
    list: Row,
    recs: &[T::Rec],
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

#[inline(always)]
unsafe fn splat3<T: Lanes>(x: [f64; 3]) -> [T; 3] {
    [T::splat(x[0]), T::splat(x[1]), T::splat(x[2])]
}

/// What the density loop reads besides the lists and constants: the
/// fluid's position records and their mass scale S_m, its f64 positions and
/// masses (for the boundary rows and the self term), and the boundary's
/// records.
#[derive(Clone, Copy)]
pub(super) struct DensityInputs<'a> {
    pub(super) fa: &'a [R4f],
    pub(super) mass_scale: f64,
    pub(super) pos: &'a [V3],
    pub(super) mass: &'a [f64],
    pub(super) bnd: &'a Soa,
}

/// Summed density of one chunk, and with LG each particle's gain sum
/// (`kernel_sum`) into `g_c`: fluid rows from the f32 records, boundary
/// rows and the self term in f64.
#[inline(always)]
unsafe fn density<T: Lanes32, const LG: bool>(
    nc: &NbrChunk,
    inp: DensityInputs,
    k: &KernelConsts,
    w0: f64,
    rho_c: &mut [f64],
    g_c: &mut [f64],
) {
    let (fa, sm) = (inp.fa, inp.mass_scale);
    for (li, rho_out) in rho_c.iter_mut().enumerate() {
        let i = nc.start + li;
        let [xi, yi, zi, _] = fa[i].0.map(f64::from);
        let (fl, bl) = (nc.f.row(li), nc.b.row(li));
        let (s, g) = kernel_sum::<T, LG>(fl, fa, k, splat3([xi, yi, zi]));
        let (mut rho, mut g) = (inp.mass[i] * w0 + s * sm, g * sm);
        if bl.len() > 0 {
            let xw = splat3::<T::Wide>(inp.pos[i].into());
            let (sb, gb) = kernel_sum::<T::Wide, LG>(bl, &inp.bnd.a, k, xw);
            rho += sb;
            g += gb;
        }
        *rho_out = rho;
        if LG {
            g_c[li] = g;
        }
    }
}

/// The boundary rows' part of particle i's acceleration, in f64: boundary
/// pressure and, with BF, boundary friction. `xi`, `vi`: its position and
/// velocity; `pki` = P_i/ρ_i²/K; `ri` = ρ_i. The wrench pass sums the same
/// pair terms (`Solver::wrench_pass`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn boundary_force<W: Lanes<Rec = R4>, const BF: bool>(
    bl: Row,
    bs: &Soa,
    c: &ForceConsts,
    xi: V3,
    vi: V3,
    pki: f64,
    ri: f64,
) -> V3 {
    let k = &c.k;
    let (one, inv_h, dwc) = (W::splat(1.0), W::splat(k.inv_h), W::splat(k.dwc));
    let (reps2, eta2) = (W::splat(R_EPS * R_EPS), W::splat(c.eta2));
    let [xiv, yiv, ziv] = splat3::<W>(xi.into());
    let [vxiv, vyiv, vziv] = splat3::<W>(vi.into());
    let (mut bx, mut by, mut bz) = (zero::<W>(), zero::<W>(), zero::<W>());
    let pbf = W::splat(BOUNDARY_PRESSURE_FACTOR * pki);
    let neg_nu = W::splat(-(c.knu_b / ri));
    for_blocks!(bl, |blk, live, base| {
        let [x, y, z, psi] = W::load8(bs.a.as_ptr().add(base), blk, live);
        let (dx, dy, dz) = (xiv.sub(x), yiv.sub(y), ziv.sub(z));
        let r2 = dist2(dx, dy, dz);
        let r = r2.sqrt();
        let q = one.sub(r.mul(inv_h)).max(zero());
        let gs = dwc.mul(q).mul(q).div(r).keep_gt(r2, reps2);
        let mut coef = pbf;
        if BF {
            let [bvx, bvy, bvz, ab] = W::load8(bs.b.as_ptr().add(base), blk, LANES);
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
    V3::new(bx.hsum(), by.hsum(), bz.hsum())
}

/// What the force loop reads besides the lists and constants: the fluid's
/// f32 records, its f64 density, the chunk's own positions and velocities
/// (f64, for the boundary rows; not yet moved by the integration), and the
/// boundary's records.
#[derive(Clone, Copy)]
pub(super) struct ForceInputs<'a> {
    pub(super) fluid: &'a FluidRecs,
    pub(super) rho: &'a [f64],
    pub(super) pos_c: &'a [V3],
    pub(super) vel_c: &'a [V3],
    pub(super) bnd: &'a Soa,
}

/// One particle's sums over its fluid row.
struct FluidSums {
    /// Pressure and viscous acceleration [m/s²].
    a: V3,
    /// XSPH correction [m/s].
    xsph: V3,
    /// Unweighted compensation term, before its limit [m/s²], and its rate
    /// Σ|k_j| [1/s].
    comp: V3,
    rate: f64,
}

impl FluidSums {
    fn finite(&self) -> bool {
        let v = |x: &V3| x.iter().all(|e| e.is_finite());
        v(&self.a) && v(&self.xsph) && v(&self.comp) && self.rate.is_finite()
    }
}

/// `force`'s fluid row of particle i in scalar f64 from the same records,
/// with P/ρ²/K and ρ from their f64 copies: the fallback where an f32 value
/// overflowed. The same on every build.
#[cold]
fn fluid_row_f64<const VISC: bool, const XS: bool, const CP: bool>(
    nc: &NbrChunk,
    li: usize,
    inp: ForceInputs,
    c: &ForceConsts,
    cp: &Comp,
) -> FluidSums {
    let (fr, k, i) = (inp.fluid, &c.k, nc.start + li);
    let f64s = |r: &R4f| r.0.map(f64::from);
    let [xi, yi, zi, _] = f64s(&fr.a[i]);
    let [vxi, vyi, vzi, _] = f64s(&fr.b[i]);
    let (ri, pki) = (inp.rho[i], fr.pk[i]);
    let mut s = FluidSums {
        a: V3::zeros(),
        xsph: V3::zeros(),
        comp: V3::zeros(),
        rate: 0.0,
    };
    let n = inp.rho.len();
    nc.f.for_each(li, |j| {
        let j = j as usize;
        if j >= n {
            return;
        }
        let [x, y, z, ms] = f64s(&fr.a[j]);
        let [vx, vy, vz, _] = f64s(&fr.b[j]);
        let (d, v) = (
            V3::new(xi - x, yi - y, zi - z),
            V3::new(vxi - vx, vyi - vy, vzi - vz),
        );
        let (mj, rirj) = (ms * fr.mass_scale, ri + inp.rho[j]);
        let r2 = d.norm_squared();
        let r = r2.sqrt();
        let q = (1.0 - r * k.inv_h).max(0.0);
        let gs = if r2 > R_EPS * R_EPS {
            k.dwc * q * q / r
        } else {
            0.0
        };
        let mut coef = pki + fr.pk[j];
        if VISC {
            coef += -c.knu * v.dot(&d).min(0.0) / (rirj * (r2 + c.eta2));
        }
        s.a -= d * (gs * mj * coef);
        if XS {
            s.xsph -= v * (c.e2 * mj / rirj * k.wc * q * q * q);
        }
        if CP && r2 < cp.h2 {
            let kj = f64::from(cp.kj[j]);
            s.comp -= v * kj;
            s.rate += kj.abs();
        }
    });
    s
}

/// Accelerations and XSPH corrections of one chunk: fluid pressure (eq 4),
/// artificial viscosity (VISC), XSPH (XS), boundary pressure and boundary
/// friction (BF), gravity, and the unweighted compensation term (CP, during
/// transitions), summed over the same fluid list in the same pass.
///
/// One function of about 100 lines on purpose: every term of a pair shares
/// one walk of the row (its loads, r and q computed once), the per-lane
/// partial sums must be added in this fixed order for the bits to match
/// across builds, and the row walks are `for_blocks!` bodies (a macro:
/// closures do not inherit `#[target_feature]`).
#[inline(always)]
unsafe fn force<T: Lanes32, const VISC: bool, const XS: bool, const BF: bool, const CP: bool>(
    nc: &NbrChunk,
    inp: ForceInputs,
    c: &ForceConsts,
    cp: &Comp,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    let k = &c.k;
    let fr = inp.fluid;
    let (one, inv_h, wc, dwc) = (
        T::splat(1.0),
        T::splat(k.inv_h),
        T::splat(k.wc),
        T::splat(k.dwc),
    );
    let reps2 = T::splat(R_EPS * R_EPS);
    // The records hold m/S_m, P/ρ²/K/S_p and ρ/S_m: the pressure and
    // viscous sum comes out divided by S_m·S_p, so ν is too; XSPH's m/ρ
    // needs no scale.
    let scale = fr.mass_scale * fr.pk_scale;
    let neg_knu = T::splat(-c.knu / scale);
    let (eta2, e2) = (T::splat(c.eta2), T::splat(c.e2));
    let h2v = T::splat(cp.h2);
    let (fa, fb, frho) = (fr.a.as_ptr(), fr.b.as_ptr(), fr.rho.as_ptr());
    for li in 0..a_c.len() {
        let i = nc.start + li;
        let [xiv, yiv, ziv, _] = fr.a[i].0.map(|x| T::splat(x.into()));
        let [vxiv, vyiv, vziv, priv_] = fr.b[i].0.map(|x| T::splat(x.into()));
        let riv = T::splat(fr.rho[i].into());
        let (fl, bl) = (nc.f.row(li), nc.b.row(li));
        let (mut ax, mut ay, mut az) = (zero::<T>(), zero::<T>(), zero::<T>());
        let (mut ux, mut uy, mut uz) = (zero::<T>(), zero::<T>(), zero::<T>());
        let (mut cx, mut cy, mut cz) = (zero::<T>(), zero::<T>(), zero::<T>());
        let mut rate = zero::<T>();
        for_blocks!(fl, |blk, live, base| {
            let [x, y, z, mj] = T::load8(fa.add(base), blk, live);
            let [vx, vy, vz, ptj] = T::load8(fb.add(base), blk, LANES);
            let (dx, dy, dz) = (xiv.sub(x), yiv.sub(y), ziv.sub(z));
            let r2 = dist2(dx, dy, dz);
            let r = r2.sqrt();
            let q = one.sub(r.mul(inv_h)).max(zero());
            let dq2 = dwc.mul(q).mul(q);
            let mut coef = priv_.add(ptj);
            let (vx, vy, vz) = (vxiv.sub(vx), vyiv.sub(vy), vziv.sub(vz));
            let mut rirj = zero::<T>();
            if VISC || XS {
                rirj = riv.add(T::gather(frho.add(base), blk, LANES));
            }
            // dw/dr / r, zero for coincident particles.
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
        let mut sums = FluidSums {
            a: V3::new(ax.hsum(), ay.hsum(), az.hsum()) * scale,
            xsph: V3::new(ux.hsum(), uy.hsum(), uz.hsum()),
            comp: V3::new(cx.hsum(), cy.hsum(), cz.hsum()),
            rate: rate.hsum(),
        };
        if !sums.finite() {
            // An f32 product or sum overflowed (a pressure far out of
            // scale, as when ρ0 is changed by orders of magnitude): this
            // row again in f64, so the state stays what the f64 loop gave.
            sums = fluid_row_f64::<VISC, XS, CP>(nc, li, inp, c, cp);
        }
        let mut a = c.g + sums.a;
        if bl.len() > 0 {
            let (xi, vi) = (inp.pos_c[li], inp.vel_c[li]);
            let (pki, ri) = (fr.pk[i], inp.rho[i]);
            a += boundary_force::<T::Wide, BF>(bl, inp.bnd, c, xi, vi, pki, ri);
        }
        if CP {
            // Added to the summed rest, not lane by lane, after its
            // explicit limit on dt·Σ|k_j|.
            let (mut comp, rate) = (sums.comp, sums.rate);
            if rate * cp.dt > COMPENSATION_RATE_LIMIT {
                comp *= COMPENSATION_RATE_LIMIT / (rate * cp.dt);
            }
            a += comp;
        }
        a_c[li] = a;
        if XS {
            x_c[li] = sums.xsph;
        }
    }
}

// ----- dispatch ----------------------------------------------------------

/// Instantiates a generic loop for each build, behind `#[target_feature]`.
/// The AVX-512 build runs the AVX2 lanes (eight, in one register): the
/// same lanes, so the same bits, with the wider instruction set's registers
/// and encodings.
macro_rules! builds {
    ($name:ident < $($c:ident),* > ($($a:ident : $t:ty),*) => $body:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx2_build<$(const $c: bool),*>($($a: $t),*) {
            $body::<single::avx2::F8 $(, $c)*>($($a),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx512_build<$(const $c: bool),*>($($a: $t),*) {
            $body::<single::avx2::F8 $(, $c)*>($($a),*)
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
                _ => $body::<portable::Portable<f32> $(, $c)*>($($a),*),
            }
        }
    };
}

mod d {
    use super::*;
    builds!(run<LG>(nc: &NbrChunk, inp: DensityInputs, k: &KernelConsts, w0: f64, rho_c: &mut [f64], g_c: &mut [f64]) => density);
}

mod f {
    use super::*;
    builds!(run<VISC, XS, BF, CP>(nc: &NbrChunk, inp: ForceInputs, c: &ForceConsts, cp: &Comp, a_c: &mut [V3], x_c: &mut [V3]) => force);
}

/// The chunk's list indices decode below the bounds recorded at the
/// build, so the unchecked loads of `n` fluid records (the phantom
/// included) and of the boundary's stay in bounds.
fn check(nc: &NbrChunk, n: usize, bs: &Soa, chunk_len: usize) {
    assert!(nc.f.bound() as usize <= n && nc.b.bound() as usize <= bs.len());
    assert!(nc.start + chunk_len < n && nc.f.particles() == chunk_len);
}

/// Summed density of one chunk (before the floor and the EOS), and when
/// `g_c` is given, each particle's local gradient gain's sum
/// Σ_j m_j q²(1 − q) (`kernel_sum`).
pub(super) fn density_chunk(
    isa: Isa,
    nc: &NbrChunk,
    inp: DensityInputs,
    k: &KernelConsts,
    w0: f64,
    rho_c: &mut [f64],
    g_c: Option<&mut [f64]>,
) {
    let n = inp.fa.len();
    check(nc, n, inp.bnd, rho_c.len());
    assert!(inp.pos.len() + 1 == n && inp.mass.len() + 1 == n);
    // SAFETY: `isa` runs on this CPU; indices checked above.
    unsafe {
        match g_c {
            Some(g_c) => {
                assert!(g_c.len() == rho_c.len());
                d::run::<true>(isa, nc, inp, k, w0, rho_c, g_c)
            }
            None => d::run::<false>(isa, nc, inp, k, w0, rho_c, &mut []),
        }
    }
}

/// Accelerations and the XSPH correction of one chunk, with the unweighted
/// compensation term when `cp` is given. `x_c` is written only with XSPH
/// (`c.eps_xsph > 0`) and may be empty otherwise.
pub(super) fn force_chunk(
    isa: Isa,
    nc: &NbrChunk,
    inp: ForceInputs,
    c: &ForceConsts,
    cp: Option<&Comp>,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    let fr = inp.fluid;
    let n = fr.len();
    check(nc, n, inp.bnd, a_c.len());
    assert!(fr.b.len() == n && fr.rho.len() == n && fr.pk.len() + 1 == n);
    assert!(inp.rho.len() + 1 == n);
    assert!(inp.pos_c.len() == a_c.len() && inp.vel_c.len() == a_c.len());
    assert!(c.eps_xsph <= 0.0 || x_c.len() == a_c.len());
    // Boundary velocities exist only with boundary friction.
    assert!(c.alpha_b <= 0.0 || inp.bnd.b.len() >= inp.bnd.len());
    if let Some(cp) = cp {
        assert!(cp.kj.len() >= inp.fluid.len());
    }
    let none = Comp {
        kj: &[],
        h2: 0.0,
        dt: 0.0,
    };
    // SAFETY: `isa` runs on this CPU; indices checked above.
    unsafe {
        match cp {
            Some(cp) => force_with::<true>(isa, nc, inp, c, cp, a_c, x_c),
            None => force_with::<false>(isa, nc, inp, c, &none, a_c, x_c),
        }
    }
}

/// # Safety
/// As `f::run`.
unsafe fn force_with<const CP: bool>(
    isa: Isa,
    nc: &NbrChunk,
    inp: ForceInputs,
    c: &ForceConsts,
    cp: &Comp,
    a_c: &mut [V3],
    x_c: &mut [V3],
) {
    macro_rules! go {
        ($v:literal, $x:literal, $b:literal) => {
            f::run::<$v, $x, $b, CP>(isa, nc, inp, c, cp, a_c, x_c)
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

#[cfg(test)]
mod tests {
    use crate::scene::Scene;
    use crate::solver::Solver;

    /// Regression: a rest density changed by eight orders of magnitude at
    /// run time (as the parameter fuzz did) makes P/ρ² ≈ 1e42, beyond f32's
    /// 3.4e38, so the f32 fluid rows overflowed to ∞ and the particles were
    /// quarantined, where the f64 loop had given finite accelerations. The
    /// overflowing rows are summed again in f64: the step runs, nothing is
    /// quarantined, the state stays finite.
    #[test]
    fn an_f32_overflow_is_summed_again_in_f64_not_quarantined() {
        let text = "name: t\ncontainer: {min: [0,0,0], max: [0.6,0.4,0.6]}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {min: [0,0,0], max: [0.32,0.4,0.32]}\n";
        let mut s = Solver::new(&Scene::from_yaml(text, "t").unwrap()).unwrap();
        let mut p = s.params().clone();
        // c = √(βγ/ρ0) stays 26 m/s, so the CFL check lets the step run.
        (p.rest_density, p.stiffness) = (1e-5, 1e-3);
        s.set_params(p).unwrap();
        let r = s.step().unwrap();
        let big = s.fsoa.pk.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            big > f32::MAX as f64,
            "the case overflows f32: P/ρ²/K {big}"
        );
        assert_eq!(r.quarantined, 0);
        let f = &s.fluid;
        assert!(f
            .pos
            .iter()
            .chain(&f.vel)
            .all(|v| v.iter().all(|x| x.is_finite())));
    }
}
