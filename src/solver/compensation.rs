//! The mass-change compensation term of transitions (method.md §4, eq
//! 14), beside the passes that add it: its readings (`VelocityTerm`), the
//! per-particle rates of the unweighted reading, which the force loop
//! (`lanes`) sums, and the kernel-weighted reading. Which reading runs, and
//! when, is the adaptation's choice (`crate::adapt::compensation`): it hands
//! the solver `TransitionTerms` for each step of a transition.

use super::neighbours::NbrChunk;
use super::particles::FluidParticles;
use super::records::{FluidRecs, R4f};
use super::V3;
use crate::kernel;

/// The velocity term of eq (14) in one of its readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VelocityTerm {
    None,
    /// Unweighted sum; `vanishing`: include neighbours with ṁ_j < 0.
    Unweighted {
        vanishing: bool,
    },
    KernelWeighted,
}

/// Floor of m_j in ṁ_j/m_j for the unweighted (paper) reading, as a fraction
/// of the particle's mass at the start of the transition.
pub const PAPER_MASS_FLOOR: f64 = 0.1;

/// Explicit stability limit of the velocity compensation, in both
/// readings: its rate Σ_j|k_j| times dt is kept at most this (the term is
/// scaled down where it would exceed it).
pub const COMPENSATION_RATE_LIMIT: f64 = 0.5;

/// What the passes add while a transition runs, as the adaptation's
/// compensation policy chose it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionTerms {
    /// The velocity term of eq (14), if any.
    pub velocity: VelocityTerm,
    /// Artificial-viscosity α added while a transition runs [-].
    pub extra_viscosity: f64,
}

/// A running transition, as the passes see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RunningTransition {
    pub(super) terms: TransitionTerms,
    /// Rate of the mass ramp [1/s]: particle j's ṁ_j is this times
    /// (m_target,j − m_start,j).
    pub(super) ramp_rate: f64,
}

/// Inputs of the unweighted velocity term of the mass-change compensation
/// (eq 14): a_i −= Σ_j k_j (v_i − v_j) over fluid neighbours closer than h,
/// with k_j = 2ṁ_j/m_j precomputed per particle (0 where the reading
/// ignores j; the phantom's entry is 0), then the explicit limit
/// Σ|k_j|·dt ≤ `COMPENSATION_RATE_LIMIT`.
pub(super) struct Comp<'a> {
    pub(super) kj: &'a [f32],
    pub(super) h2: f64,
    pub(super) dt: f64,
}

/// Fills `kj` with k_j = 2ṁ_j/m_j of eq 14 for every particle the
/// unweighted reading counts: growing ones always, shrinking ones only with
/// `vanishing` (`paper_all`: ṁ_j/m_j → −∞ as m_j → 0, so m_j is floored at
/// `PAPER_MASS_FLOOR` of its larger end mass); 0 for the rest, and a last 0
/// for the phantom.
pub(super) fn unweighted_rates(
    f: &FluidParticles,
    ramp_rate: f64,
    vanishing: bool,
    kj: &mut Vec<f32>,
) {
    kj.clear();
    kj.extend((0..f.len()).map(|j| {
        let m = f.mass[j].max(PAPER_MASS_FLOOR * f.mass_start[j].max(f.mass_target[j]));
        let mdot = ramp_rate * (f.mass_target[j] - f.mass_start[j]);
        if (mdot >= 0.0 || vanishing) && m > 0.0 {
            (2.0 * mdot / m) as f32
        } else {
            0.0
        }
    }));
    kj.push(0.0);
}

/// The kernel-weighted reading of the velocity compensation (eq 14 with
/// w(r, h); the unweighted one runs in the force loop,
/// `lanes::force_chunk`), added to the chunk's accelerations `a_c`.
/// Positions and velocities come from the kernel records (the particles of
/// chunks already integrated have moved), in f32: the term is a damping
/// that runs only through transitions, and 2⁻²⁴ of the container's size in
/// r moves w by far less than the mass ramp's own step. `masses` = (m_start, m_target,
/// ramp rate): ṁ_j = rate·(m_target − m_start).
pub(super) fn kernel_weighted_compensation(
    nc: &NbrChunk,
    fs: &FluidRecs,
    rho: &[f64],
    masses: (&[f64], &[f64], f64),
    h: f64,
    dt: f64,
    a_c: &mut [V3],
) {
    let (m_start, m_target, ramp) = masses;
    let n = rho.len();
    let h2 = h * h;
    let xyz = |r: &R4f| V3::new(r.0[0].into(), r.0[1].into(), r.0[2].into());
    for (li, a) in a_c.iter_mut().enumerate() {
        let i = nc.start + li;
        let (pi, vi) = (xyz(&fs.a[i]), xyz(&fs.b[i]));
        let mut comp = V3::zeros();
        let mut comp_rate = 0.0;
        nc.f.for_each(li, |j| {
            let j = j as usize;
            if j >= n {
                return;
            }
            let d = pi - xyz(&fs.a[j]);
            let r2 = d.norm_squared();
            if r2 >= h2 {
                return;
            }
            let r = r2.sqrt();
            let vij = vi - xyz(&fs.b[j]);
            let mdot = ramp * (m_target[j] - m_start[j]);
            let k = 2.0 * mdot / rho[j] * kernel::w(r, h);
            comp -= vij * k;
            comp_rate += k.abs();
        });
        if comp_rate * dt > COMPENSATION_RATE_LIMIT {
            comp *= COMPENSATION_RATE_LIMIT / (comp_rate * dt);
        }
        *a += comp;
    }
}
