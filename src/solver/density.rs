//! The density pass: summed density (eq 3, with the boundary's Ψ), the
//! Tait pressure (eq 5), and the force pass's velocity records.

use super::lanes;
use super::records::{KernelConsts, R4};
use super::{Solver, CHUNK};
use crate::kernel;
use rayon::prelude::*;

impl Solver {
    /// Density (eq 3, with the boundary's Ψ) and pressure (eq 5).
    pub(super) fn density_pass(&mut self) {
        let h = self.h;
        let w0 = kernel::w(0.0, h);
        let rho0 = self.params.rest_density;
        let beta = self.stiffness;
        let gamma = self.params.exponent;
        let clamp = self.params.clamp_negative_pressure;
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        self.refresh_boundary_soa();
        if !std::mem::take(&mut self.records_fresh) || self.fsoa.a.len() != n + 1 {
            let s = &mut self.fsoa;
            s.resize(n + 1);
            let f = &self.fluid;
            self.pool.install(|| {
                s.a[..n]
                    .par_chunks_mut(CHUNK)
                    .zip(f.pos.par_chunks(CHUNK).zip(f.mass.par_chunks(CHUNK)))
                    .for_each(|(a, (p, m))| {
                        for ((r, p), m) in a.iter_mut().zip(p).zip(m) {
                            *r = R4([p.x, p.y, p.z, *m]);
                        }
                    })
            });
            s.set_phantom(n);
        }
        let kc = KernelConsts::new(h);
        let inv_k = 1.0 / self.grad_gain;
        let f = &mut self.fluid;
        let (fa, fb, bs) = (&self.fsoa.a, &mut self.fsoa.b, &self.bsoa);
        let nbrs = &self.nbrs;
        let isa = self.isa;
        let (density, pressure, vel) = (&mut f.density, &mut f.pressure, &f.vel);
        self.pool.install(|| {
            density
                .par_chunks_mut(CHUNK)
                .zip(pressure.par_chunks_mut(CHUNK))
                .zip(fb[..n].par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .for_each(|(((rho_c, p_c), b_c), nc)| {
                    lanes::density_chunk(isa, nc, fa, bs, &kc, w0, rho_c);
                    for li in 0..rho_c.len() {
                        // A particle of vanishing mass alone could have ρ → 0.
                        let rho = rho_c[li].max(1e-6 * rho0);
                        rho_c[li] = rho;
                        let mut p = beta * ((rho / rho0).powf(gamma) - 1.0);
                        if clamp && p < 0.0 {
                            p = 0.0;
                        }
                        p_c[li] = p;
                        // The force pass's velocity record (no pass of its own).
                        let v = vel[nc.start + li];
                        b_c[li] = R4([v.x, v.y, v.z, p / (rho * rho) * inv_k]);
                    }
                });
        });
    }
}
