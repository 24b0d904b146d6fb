//! The density pass: summed density (eq 3, with the boundary's Ψ), the
//! Tait pressure (eq 5), and the force pass's velocity records.

use super::lanes::{self, DensityInputs};
use super::neighbours::NbrChunk;
use super::records::{power_of_two_near, KernelConsts, R4f};
use super::{Solver, CHUNK};
use crate::kernel;
use crate::params::PressureGain;
use rayon::prelude::*;

/// The least local gain K_i, as a fraction of the lattice's K
/// (`PressureGain::Local`). A sparse neighbourhood (a splash, coincident
/// particles) sums few terms and its K_i falls towards 0; the floor keeps
/// 1/K_i bounded there. It is low on purpose: particles beside a wall or a
/// tool read K_i well under the lattice's, and a floor of 0.9 bent the
/// settled column's gradient from 1.002 to 1.024 ρ0·g (docs/forces.md).
pub(super) const LOCAL_GAIN_FLOOR: f64 = 0.5;
/// `PressureGain::Packing`: the bulk's particles, those with no boundary
/// neighbour and K_i within this fraction of the lattice's K (a surface
/// or splash particle reads far less).
const PACKING_BULK: f64 = 0.1;
/// `PressureGain::Packing`: the filter's weight of one density pass (a
/// time constant of 0.5 s at dt = 1 ms with one pass a step; CFL
/// sub-steps shorten it in simulated time).
const PACKING_RATE: f64 = 0.002;

/// x^γ of the Tait equation: by squaring when γ is a whole number (a fixed
/// chain of at most nine products, a few ulp from `powf`, which was about
/// 4 % of a step: docs/performance.md), else `powf`. `whole` is γ as an
/// integer when it is one (`whole_exponent`).
#[inline(always)]
fn tait_power(x: f64, gamma: f64, whole: Option<u32>) -> f64 {
    match whole {
        Some(mut e) => {
            let (mut acc, mut b) = (1.0, x);
            loop {
                if e & 1 == 1 {
                    acc *= b;
                }
                e >>= 1;
                if e == 0 {
                    return acc;
                }
                b *= b;
            }
        }
        None => x.powf(gamma),
    }
}

/// γ as an integer if it is a whole number (`SolverParams::validate` keeps
/// it in [1, 20]).
fn whole_exponent(gamma: f64) -> Option<u32> {
    (gamma.fract() == 0.0 && (1.0..=20.0).contains(&gamma)).then_some(gamma as u32)
}

impl Solver {
    /// Density (eq 3, with the boundary's Ψ) and pressure (eq 5).
    pub(super) fn density_pass(&mut self) {
        let h = self.h;
        let w0 = kernel::w(0.0, h);
        let rho0 = self.params.rest_density;
        let beta = self.stiffness;
        let gamma = self.params.exponent;
        let whole = whole_exponent(gamma);
        let clamp = self.params.clamp_negative_pressure;
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        self.refresh_boundary_soa();
        if !std::mem::take(&mut self.records_fresh) || self.fsoa.len() != n + 1 {
            let s = &mut self.fsoa;
            s.resize(n);
            let (f, o, inv_sm) = (&self.fluid, s.origin, 1.0 / s.mass_scale);
            self.pool.install(|| {
                s.a[..n]
                    .par_chunks_mut(CHUNK)
                    .zip(f.pos.par_chunks(CHUNK).zip(f.mass.par_chunks(CHUNK)))
                    .for_each(|(a, (p, m))| {
                        for ((r, p), m) in a.iter_mut().zip(p).zip(m) {
                            *r = R4f::position(o, p, m * inv_sm);
                        }
                    })
            });
        }
        let kc = KernelConsts::new(h);
        let (sum_gains, packing) = match self.params.pressure_gain {
            PressureGain::Lattice => (false, false),
            PressureGain::Local => (true, false),
            PressureGain::Packing => (true, true),
        };
        let inv_k = if packing {
            1.0 / (self.packing_ratio * self.grad_gain)
        } else {
            1.0 / self.grad_gain
        };
        let (gain_floor, wc) = (LOCAL_GAIN_FLOOR * self.grad_gain, kc.wc);
        if sum_gains {
            self.gain_scratch.resize(n, 0.0);
        }
        // The f32 records' P/ρ²/K scale: the pressure's (β) over ρ0² and K.
        self.fsoa.pk_scale = power_of_two_near(beta / (rho0 * rho0) / self.grad_gain);
        let f = &mut self.fluid;
        let fr = &mut self.fsoa;
        let (inv_sm, inv_sp) = (1.0 / fr.mass_scale, 1.0 / fr.pk_scale);
        let (fb, frho, pk) = (&mut fr.b, &mut fr.rho, &mut fr.pk);
        let inp = DensityInputs {
            fa: &fr.a,
            mass_scale: fr.mass_scale,
            pos: &f.pos,
            mass: &f.mass,
            bnd: &self.bsoa,
        };
        let nbrs = &self.nbrs;
        let isa = self.isa;
        let (density, pressure, vel) = (&mut f.density, &mut f.pressure, &f.vel);
        let gain = &mut self.gain_scratch;
        // The force pass's records of one chunk: velocity and P/ρ²/K, ρ, and
        // P/ρ²/K in f64.
        type Out<'a> = (&'a mut [R4f], &'a mut [f32], &'a mut [f64]);
        let body = |rho_c: &mut [f64],
                    p_c: &mut [f64],
                    (b_c, r32_c, pk_c): Out,
                    nc: &NbrChunk,
                    mut g_c: Option<&mut [f64]>| {
            lanes::density_chunk(isa, nc, inp, &kc, w0, rho_c, g_c.as_deref_mut());
            for li in 0..rho_c.len() {
                // A particle of vanishing mass alone could have ρ → 0.
                let rho = rho_c[li].max(1e-6 * rho0);
                rho_c[li] = rho;
                let mut p = beta * (tait_power(rho / rho0, gamma, whole) - 1.0);
                if clamp && p < 0.0 {
                    p = 0.0;
                }
                p_c[li] = p;
                let inv_k = match &g_c {
                    Some(g_c) if !packing => 1.0 / (wc * g_c[li] / rho).max(gain_floor),
                    _ => inv_k,
                };
                // The force pass's records (no pass of their own).
                let v = vel[nc.start + li];
                let pk = p / (rho * rho) * inv_k;
                let pk32 = (pk * inv_sp) as f32;
                b_c[li] = R4f([v.x as f32, v.y as f32, v.z as f32, pk32]);
                r32_c[li] = (rho * inv_sm) as f32;
                pk_c[li] = pk;
            }
        };
        self.pool.install(|| {
            let chunks = density
                .par_chunks_mut(CHUNK)
                .zip(pressure.par_chunks_mut(CHUNK))
                .zip(
                    fb[..n]
                        .par_chunks_mut(CHUNK)
                        .zip(frho[..n].par_chunks_mut(CHUNK))
                        .zip(pk.par_chunks_mut(CHUNK)),
                )
                .zip(nbrs.par_iter());
            if sum_gains {
                chunks.zip(gain[..n].par_chunks_mut(CHUNK)).for_each(
                    |((((rho_c, p_c), ((b_c, r_c), k_c)), nc), g_c)| {
                        body(rho_c, p_c, (b_c, r_c, k_c), nc, Some(g_c))
                    },
                );
            } else {
                chunks.for_each(|(((rho_c, p_c), ((b_c, r_c), k_c)), nc)| {
                    body(rho_c, p_c, (b_c, r_c, k_c), nc, None)
                });
            }
        });
        if packing {
            // The interior: no boundary neighbour (a wall's or a tool's
            // single layer sums less than the fluid it stands for), K_i
            // within PACKING_BULK (no surface or splash particle). In index
            // order: the same bits for any thread count.
            let (mut sum, mut count) = (0.0, 0usize);
            for nc in &self.nbrs {
                for li in 0..nc.b.particles() {
                    let i = nc.start + li;
                    if nc.b.row(li).len() > 0 {
                        continue;
                    }
                    let r = wc * self.gain_scratch[i] / self.fluid.density[i] / self.grad_gain;
                    if (r - 1.0).abs() <= PACKING_BULK {
                        sum += r;
                        count += 1;
                    }
                }
            }
            if count > 0 {
                let mean = sum / count as f64;
                self.packing_ratio += PACKING_RATE * (mean - self.packing_ratio);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use nalgebra::Vector3;

    fn solver(extra: &str) -> Solver {
        let text = format!(
            "name: t\ncontainer: {{min: [0,0,0], max: [0.6,0.4,0.6]}}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {{min: [0,0,0], max: [0.32,0.4,0.32]}}\nsolver: {{pressure_gain: local{extra}}}\n"
        );
        Solver::new(&Scene::from_yaml(&text, "t").unwrap()).unwrap()
    }

    /// On the initial cubic lattice, a particle whose support lies inside
    /// the block sums the lattice's own gain (`kernel::gradient_gain`): the
    /// same terms, but the fluid rows run in f32. Bound: positions relative
    /// to the centre round by ≤ 2⁻²⁴·0.3 m, so r by ≤ 6.2e-8 m and q by
    /// ≤ 7.8e-7 (h = 0.08 m); over the 26 neighbours the gain sum (1.60
    /// times m) and ρ each move by ≤ 5e-6 relative, plus f32
    /// rounding of ~1e-6: 1e-5. Measured 1.3e-7; a term lost or doubled
    /// by a lane would be ≥ 1 %.
    #[test]
    fn the_local_gain_of_an_interior_lattice_particle_is_the_lattice_gain() {
        let mut s = solver("");
        s.compute_density_only();
        let (h, wc) = (s.h, kernel::w_coefficient(s.h));
        let mut inside = 0;
        for i in 0..s.fluid.len() {
            let p = s.fluid.pos[i];
            let hi = Vector3::new(0.32, 0.4, 0.32);
            if (0..3).all(|a| p[a] > h && p[a] < hi[a] - h) {
                let k = wc * s.gain_scratch[i] / s.fluid.density[i];
                assert!(
                    (k / s.grad_gain - 1.0).abs() < 1e-5,
                    "K_i {k} vs {}",
                    s.grad_gain
                );
                inside += 1;
            }
        }
        assert!(inside >= 8, "{inside} interior particles");
    }

    /// The f32 fluid rows against an f64 sum over every pair, in a
    /// disordered state (0.15 s into the block's collapse), for every
    /// particle. Bound, first order per particle: each coordinate relative
    /// to the centre rounds by ≤ 2⁻²⁴·|x − c|, so r by δr ≤ 2·√3 of that
    /// with |x − c| at most the half-diagonal (0.47 m), q by δr/h, and a
    /// term m·w_c·q³ by 3·m·w_c·q²·δq; plus 1e-6 ρ_i for the f32 sums
    /// (about 30 roundings of 6e-8 on terms below ρ_i). The round-offs do
    /// not align, so the worst particle reads 0.07 of its bound; a lane
    /// that lost its mask or a row summed twice is off by whole terms,
    /// ≥ 1 % of ρ_i, hundreds of bounds.
    #[test]
    fn the_f32_fluid_rows_match_an_f64_sum_within_their_round_off() {
        let mut s = solver("");
        for _ in 0..150 {
            s.step().unwrap();
        }
        s.compute_density_only();
        let (h, wc) = (s.h, kernel::w_coefficient(s.h));
        let far = (0.5 * (s.hi - s.lo)).norm();
        let dq = 2.0 * 3f64.sqrt() * (f32::EPSILON as f64 / 2.0) * far / h;
        let f = &s.fluid;
        let n = f.len();
        let mut worst: f64 = 0.0;
        for i in 0..n {
            let (mut rho, mut bound) = (f.mass[i] * kernel::w(0.0, h), 0.0);
            for j in (0..n).filter(|&j| j != i) {
                let q = (1.0 - (f.pos[i] - f.pos[j]).norm() / h).max(0.0);
                rho += f.mass[j] * wc * q * q * q;
                bound += 3.0 * f.mass[j] * wc * q * q * dq;
            }
            for r in &s.bsoa.a {
                let [x, y, z, psi] = r.0;
                let q = (1.0 - (f.pos[i] - Vector3::new(x, y, z)).norm() / h).max(0.0);
                rho += psi * wc * q * q * q;
            }
            let err = (f.density[i] - rho).abs();
            let bound = bound + 1e-6 * rho;
            assert!(
                err <= bound,
                "particle {i}: ρ {} vs {rho}, bound {bound}",
                f.density[i]
            );
            worst = worst.max(err / bound);
        }
        // Not the f64 sums' bits: the rows did run in f32.
        assert!(worst > 0.0);
    }

    /// A particle with no neighbour sums no gain: it keeps the floor,
    /// half the lattice's K, in the record the force pass reads (tension on, so its
    /// pressure is not 0).
    #[test]
    fn a_lone_particle_keeps_the_gain_floor() {
        let mut s = solver(", clamp_negative_pressure: false");
        s.fluid.pos[0] = Vector3::new(0.45, 0.2, 0.45);
        s.nl.valid = false;
        s.compute_density_only();
        let i = (0..s.fluid.len())
            .find(|&i| s.fluid.pos[i] == Vector3::new(0.45, 0.2, 0.45))
            .unwrap();
        assert_eq!(s.gain_scratch[i], 0.0);
        let (p, rho) = (s.fluid.pressure[i], s.fluid.density[i]);
        assert!(p < 0.0);
        let want = p / (rho * rho) * (1.0 / (LOCAL_GAIN_FLOOR * s.grad_gain));
        assert_eq!(s.fsoa.pk[i], want);
        assert_eq!(s.fsoa.b[i].0[3], (want / s.fsoa.pk_scale) as f32);
    }

    /// The squaring chain agrees with `powf` to a few ulp for every whole γ
    /// the parameters allow. Bound: each product rounds by ≤ ε/2 relative,
    /// and a rounding in b^(2^k) is raised to the remaining power, so the
    /// error is at most about (γ + log2 γ)·ε/2 ≈ 1.4e-15 at γ = 20 (ε =
    /// 2.2e-16); 1e-14 leaves a factor 7 for `powf`'s own error.
    #[test]
    fn tait_power_by_squaring_matches_powf() {
        for g in 1..=20u32 {
            let gamma = g as f64;
            assert_eq!(whole_exponent(gamma), Some(g));
            for k in 0..=200 {
                let x = 0.5 + k as f64 / 200.0;
                let (a, b) = (tait_power(x, gamma, Some(g)), x.powf(gamma));
                assert!((a / b - 1.0).abs() < 1e-14, "{x}^{g}: {a} vs {b}");
            }
        }
        assert_eq!(whole_exponent(7.5), None);
        assert_eq!(tait_power(1.01, 7.5, None), 1.01f64.powf(7.5));
    }
}
