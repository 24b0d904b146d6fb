//! The mass-change compensation term of transitions (method.md §4, eq
//! 14), beside the passes that add it: the kernel-weighted reading here,
//! the unweighted one inside the force loop (`lanes`).

use super::neighbours::NbrChunk;
use super::records::{Soa, R4};
use super::V3;
use crate::kernel;

/// The kernel-weighted reading of the velocity compensation (eq 14 with
/// w(r, h); the unweighted one runs in the force loop,
/// `lanes::force_chunk`), added to the chunk's accelerations `a_c`.
/// Positions and velocities come from the kernel records (the particles of
/// chunks already integrated have moved). `masses` = (m_start, m_target,
/// ramp rate): ṁ_j = rate·(m_target − m_start).
pub(super) fn kernel_weighted_compensation(
    nc: &NbrChunk,
    fs: &Soa,
    rho: &[f64],
    masses: (&[f64], &[f64], f64),
    h: f64,
    dt: f64,
    a_c: &mut [V3],
) {
    let (m_start, m_target, ramp) = masses;
    let n = rho.len();
    let h2 = h * h;
    let xyz = |r: &R4| V3::new(r.0[0], r.0[1], r.0[2]);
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
        // Explicit stability limit of the velocity compensation: its rate
        // Σ|k| times dt is kept ≤ 0.5.
        if comp_rate * dt > 0.5 {
            comp *= 0.5 / (comp_rate * dt);
        }
        *a += comp;
    }
}
