//! The force pass (pressure, viscosity, boundary, gravity, compensation;
//! XSPH) with the time integration of each chunk, and the fluid's wrench on
//! the tools.

use super::compensation::{kernel_weighted_compensation, unweighted_rates, Comp, VelocityTerm};
use super::lanes::{self, ForceInputs};
use super::neighbours::NbrChunk;
use super::records::{viscosity_eta2, ForceConsts, KernelConsts, BOUNDARY_PRESSURE_FACTOR};
use super::{Solver, Wrench, CHUNK, V3};
use crate::kernel;
use crate::params::{PressureGain, ViscosityModel};
use rayon::prelude::*;
use std::time::Instant;

/// What one chunk of the force pass reports.
#[derive(Debug, Clone, Copy, Default)]
struct ForceChunk {
    /// Largest finite |a|² [m²/s⁴].
    a2max: f64,
    quarantined: usize,
    clamped: usize,
}

impl ForceChunk {
    /// A count and a maximum: any reduction order gives the same result.
    fn merge(a: ForceChunk, b: ForceChunk) -> ForceChunk {
        ForceChunk {
            a2max: a.a2max.max(b.a2max),
            quarantined: a.quarantined + b.quarantined,
            clamped: a.clamped + b.clamped,
        }
    }
}

thread_local! {
    /// One worker's accelerations and XSPH corrections of the chunk it is
    /// integrating (CHUNK entries each, allocated once per thread).
    static FORCE_SCRATCH: std::cell::RefCell<(Vec<V3>, Vec<V3>)> = std::cell::RefCell::default();
}

impl Solver {
    /// α of the artificial viscosity between fluid particles this step
    /// (the model's, plus the running transition's extra).
    pub(super) fn artificial_alpha(&self) -> f64 {
        let mut alpha =
            if self.terms.viscosity && self.params.viscosity_model == ViscosityModel::Artificial {
                self.params.viscosity
            } else {
                0.0
            };
        if let Some(tr) = &self.transition {
            alpha += tr.terms.extra_viscosity;
        }
        alpha
    }

    /// The force loop's constants for the current h, c and terms.
    fn force_consts(&self) -> ForceConsts {
        let h = self.h;
        let c = self.sound_speed();
        let g = if self.terms.gravity {
            self.gravity
        } else {
            V3::zeros()
        };
        let alpha = self.artificial_alpha();
        let xsph = self.terms.viscosity && self.params.viscosity_model == ViscosityModel::Xsph;
        let eps_xsph = if xsph { self.params.viscosity } else { 0.0 };
        let alpha_b = self.params.boundary_friction.max(self.params.floor_alpha());
        ForceConsts {
            k: KernelConsts::new(h),
            g,
            alpha,
            knu: 2.0 * alpha * h * c,
            eps_xsph,
            e2: eps_xsph * 2.0,
            alpha_b,
            knu_b: h * c,
            eta2: viscosity_eta2(h),
        }
    }

    /// Accelerations: pressure (eq 4), boundary pressure (mirrored),
    /// viscosity, gravity, compensation; XSPH velocity correction; and, if
    /// `integrate`, the time integration of each chunk right after its
    /// accelerations (the pair loops read the kernel records, not the
    /// particles, so moving a chunk does not change what the others see).
    /// One parallel section per sub-step for forces and integration, and no
    /// acceleration array. Returns (quarantined, clamped, milliseconds of
    /// integration, summed over the chunks and divided by the threads).
    pub(super) fn force_pass(&mut self, dt: f64, integrate: bool) -> (usize, usize, f64) {
        let h = self.h;
        let n = self.fluid.len();
        debug_assert_eq!(self.nl.n, n);
        // (The records `fsoa.b`, `rho` and `pk` were written by the density
        // pass.)
        let fc = self.force_consts();
        // The mass ramp's rate and the velocity term, while a transition runs.
        let (ramp, vterm) = match self.transition {
            Some(tr) => (tr.ramp_rate, tr.terms.velocity),
            None => (0.0, VelocityTerm::None),
        };
        if let VelocityTerm::Unweighted { vanishing } = vterm {
            unweighted_rates(&self.fluid, ramp, vanishing, &mut self.comp_k);
        }
        let cp = Comp {
            kj: &self.comp_k,
            h2: h * h,
            dt,
        };
        let unweighted = matches!(vterm, VelocityTerm::Unweighted { .. }).then_some(&cp);
        let walls = self.terms.boundaries.then_some((self.lo, self.hi));
        let f = &mut self.fluid;
        let rho = &f.density;
        let (m_start, m_target) = (&f.mass_start, &f.mass_target);
        let (fs, bs) = (&self.fsoa, &self.bsoa);
        let nbrs = &self.nbrs;
        let isa = self.isa;
        let xsph = fc.eps_xsph > 0.0;
        let integrate_ns = std::sync::atomic::AtomicU64::new(0);
        let chunk = |p_c: &mut [V3], v_c: &mut [V3], nc: &NbrChunk| -> ForceChunk {
            FORCE_SCRATCH.with(|s| {
                let (a_c, x_c) = &mut *s.borrow_mut();
                a_c.clear();
                a_c.resize(p_c.len(), V3::zeros());
                x_c.clear();
                if xsph {
                    x_c.resize(p_c.len(), V3::zeros());
                }
                let inp = ForceInputs {
                    fluid: fs,
                    rho,
                    pos_c: p_c,
                    vel_c: v_c,
                    bnd: bs,
                };
                lanes::force_chunk(isa, nc, inp, &fc, unweighted, a_c, x_c);
                if matches!(vterm, VelocityTerm::KernelWeighted) {
                    let masses = (&m_start[..], &m_target[..], ramp);
                    kernel_weighted_compensation(nc, fs, rho, masses, h, dt, a_c);
                }
                let mut out = ForceChunk {
                    a2max: max_finite_norm2(a_c),
                    ..ForceChunk::default()
                };
                if integrate {
                    let t0 = Instant::now();
                    let xs = xsph.then_some(&x_c[..]);
                    (out.quarantined, out.clamped) = integrate_chunk(p_c, v_c, a_c, xs, dt, walls);
                    integrate_ns.fetch_add(
                        t0.elapsed().as_nanos() as u64,
                        std::sync::atomic::Ordering::Relaxed,
                    );
                }
                out
            })
        };
        let (pos, vel) = (&mut f.pos, &mut f.vel);
        let r = self.pool.install(|| {
            pos.par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .zip(nbrs.par_iter())
                .map(|((p_c, v_c), nc)| chunk(p_c, v_c, nc))
                .reduce(ForceChunk::default, ForceChunk::merge)
        });
        self.amax = r.a2max.sqrt();
        let threads = self.pool.current_num_threads().max(1);
        let integrate_ms = integrate_ns.into_inner() as f64 * 1e-6 / threads as f64;
        (r.quarantined, r.clamped, integrate_ms)
    }

    /// Fluid's wrench on each tool: minus the sum of the boundary forces the
    /// tool's particles exert on fluid (same pair terms as `force_pass`).
    /// Adds this sub-step's wrench, weighted by `weight` = sub-step / dt, so
    /// a step's wrench is the mean over its sub-steps (impulse / dt).
    /// Each list chunk sums its own part in parallel, and the parts are
    /// added in chunk order: the same bits for any thread count (a serial
    /// pass over every fluid–boundary pair was about a tenth of a
    /// two-thread step of the default scene).
    pub(super) fn wrench_pass(&mut self, weight: f64) {
        if self.tools.is_empty() {
            return;
        }
        let h = self.h;
        let h2 = h * h;
        let c = self.sound_speed();
        let alpha_b = self.params.boundary_friction;
        let eta2 = viscosity_eta2(h);
        let nw = self.bnd.n_walls as u32;
        let nb = self.bnd.pos.len() as u32;
        let nt = self.tools.len();
        // Resized only when the chunks or the tools change.
        self.wrench_parts
            .resize(self.nbrs.len() * nt, Wrench::default());
        let f = &self.fluid;
        let (bnd, tools, grad_gain) = (&self.bnd, &self.tools, self.grad_gain);
        // Local and packing gains: the density pass wrote P/ρ² over the
        // gain (K_i, or the packing's one K) in the record; read it there.
        let gain_in_record = self.params.pressure_gain != PressureGain::Lattice;
        let pk = &self.fsoa.pk;
        let (parts, nbrs) = (&mut self.wrench_parts, &self.nbrs);
        let chunk_part = |part: &mut [Wrench], nc: &NbrChunk| {
            part.fill(Wrench::default());
            for li in 0..nc.b.particles() {
                let i = nc.start + li;
                nc.b.for_each(li, |b| {
                    if b < nw || b >= nb {
                        return;
                    }
                    let b = b as usize;
                    let d = f.pos[i] - bnd.pos[b];
                    let r2 = d.norm_squared();
                    if r2 >= h2 {
                        return;
                    }
                    let r = r2.sqrt();
                    if r <= kernel::R_EPS {
                        return;
                    }
                    let ri = f.density[i];
                    let grad = d * (kernel::dw_dr(r, h) / r);
                    let mut coef = if gain_in_record {
                        BOUNDARY_PRESSURE_FACTOR * pk[i]
                    } else {
                        BOUNDARY_PRESSURE_FACTOR * f.pressure[i] / (ri * ri) / grad_gain
                    };
                    if alpha_b > 0.0 {
                        let vr = (f.vel[i] - bnd.vel[b - nw as usize]).dot(&d);
                        if vr < 0.0 {
                            coef += -(alpha_b * h * c / ri) * vr / (r2 + eta2);
                        }
                    }
                    // Force on fluid i from b: −m_i Ψ_b coef ∇w; on the tool: the opposite.
                    let force_on_tool =
                        grad * (f.mass[i] * bnd.psi[b - nw as usize] * coef * weight);
                    let k = bnd.owner[b - nw as usize] as usize;
                    let w = &mut part[k];
                    w.force += force_on_tool;
                    w.torque +=
                        (bnd.pos[b] - tools[k].pose.translation.vector).cross(&force_on_tool);
                });
            }
        };
        if self.pool.current_num_threads() == 1 {
            // The same parts in the same order, without rayon's splitting.
            for (part, nc) in parts.chunks_mut(nt).zip(nbrs) {
                chunk_part(part, nc);
            }
        } else {
            self.pool.install(|| {
                parts
                    .par_chunks_mut(nt)
                    .zip(nbrs.par_iter())
                    .for_each(|(part, nc)| chunk_part(part, nc))
            });
        }
        for part in self.wrench_parts.chunks(nt) {
            for (t, w) in self.tools.iter_mut().zip(part) {
                t.wrench.force += w.force;
                t.wrench.torque += w.torque;
            }
        }
    }
}

/// Largest finite |a|² of a chunk, for the next step's force criterion (a
/// non-finite one counts as 0: its particle is quarantined by the
/// integration).
fn max_finite_norm2(a_c: &[V3]) -> f64 {
    a_c.iter().fold(0.0f64, |m, a| {
        let a2 = a.norm_squared();
        if a2.is_finite() {
            m.max(a2)
        } else {
            m
        }
    })
}

/// Symplectic Euler over one chunk: v += dt·a (+ the XSPH correction
/// `x_c`), x += dt·v; clamped into the container `walls` (lo, hi) if given;
/// a particle that became non-finite is restored to its last position, at
/// rest. Returns (quarantined, clamped).
fn integrate_chunk(
    p_c: &mut [V3],
    v_c: &mut [V3],
    a_c: &[V3],
    x_c: Option<&[V3]>,
    dt: f64,
    walls: Option<(V3, V3)>,
) -> (usize, usize) {
    let (mut quarantined, mut clamped_n) = (0, 0);
    for li in 0..p_c.len() {
        // Without XSPH, +0 all the same: it turns a −0 component into +0,
        // as the XSPH sum does.
        let xs = match x_c {
            Some(x_c) => x_c[li],
            None => V3::zeros(),
        };
        let v = v_c[li] + a_c[li] * dt + xs;
        let mut x = p_c[li] + v * dt;
        let mut v = v;
        if !(x.iter().all(|e| e.is_finite()) && v.iter().all(|e| e.is_finite())) {
            x = p_c[li];
            v = V3::zeros();
            quarantined += 1;
        }
        if let Some((lo, hi)) = walls {
            let mut clamped = false;
            for a in 0..3 {
                if x[a] < lo[a] {
                    x[a] = lo[a];
                    v[a] = v[a].max(0.0);
                    clamped = true;
                } else if x[a] > hi[a] {
                    x[a] = hi[a];
                    v[a] = v[a].min(0.0);
                    clamped = true;
                }
            }
            clamped_n += clamped as usize;
        }
        p_c[li] = x;
        v_c[li] = v;
    }
    (quarantined, clamped_n)
}
